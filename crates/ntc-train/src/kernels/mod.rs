//! The matrix kernels of the MLP's forward and backward passes over a tile of texels, and
//! the [`Kernel`] that chooses them at run time: the reference-order scalar loops, the FP32
//! register-blocked products (`fp32`: portable, AVX2, AVX-512) and the bf16 products with
//! f32 accumulation (`bf16`: AVX512-BF16, and AMX through `amx`).
//!
//! Everything the MLP does per tile is one shape of product,
//! `out[r][j] (+)= sum_k a(r, k) * w[k][j]`, with `a` read through two strides (so the same
//! kernel computes `A W^T`, `dZ W` and `dZ^T A`), `w` and `out` row-major with rows padded
//! to a multiple of 16 floats. A block of `R` rows by `V` vectors of output stays in
//! registers for the whole `k` loop: each step loads `V` vectors of `w`, broadcasts `R`
//! values of `a` and issues `R * V` fused multiply-adds.

pub(crate) mod amx;
mod bf16;
mod fp32;

pub use bf16::PackedW;
#[cfg(test)]
pub(crate) use bf16::{bf16 as bf16_bits, round_bf16};
pub(crate) use fp32::PORTABLE_FUSES;
#[cfg(feature = "bench")]
pub(crate) use fp32::{Simd, x86};
use fp32::{product_avx2, product_avx512, product_portable};

/// Padded row length for `n` floats: a multiple of 16 (one AVX-512 vector).
#[inline]
pub const fn padded(n: usize) -> usize {
    n.div_ceil(16) * 16
}

/// Defines `$avx512` and `$avx2`: the `#[inline(always)]` function or method `$generic`
/// compiled with those instruction sets enabled, so that the compiler vectorises its plain
/// loops for them without changing their arithmetic. Callers check support first.
macro_rules! instantiate {
    (fn $generic:ident => $avx512:ident, $avx2:ident ($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)?) => {
        #[cfg(target_arch = "x86_64")]
        #[allow(clippy::too_many_arguments)]
        #[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
        fn $avx512($($arg: $ty),*) $(-> $ret)? {
            $generic($($arg),*)
        }

        #[cfg(target_arch = "x86_64")]
        #[allow(clippy::too_many_arguments)]
        #[target_feature(enable = "avx2,fma")]
        fn $avx2($($arg: $ty),*) $(-> $ret)? {
            $generic($($arg),*)
        }
    };
    (method $generic:ident => $avx512:ident, $avx2:ident (&self, $($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)?) => {
        #[cfg(target_arch = "x86_64")]
        #[allow(clippy::too_many_arguments)]
        #[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
        fn $avx512(&self, $($arg: $ty),*) $(-> $ret)? {
            self.$generic($($arg),*)
        }

        #[cfg(target_arch = "x86_64")]
        #[allow(clippy::too_many_arguments)]
        #[target_feature(enable = "avx2,fma")]
        fn $avx2(&self, $($arg: $ty),*) $(-> $ret)? {
            self.$generic($($arg),*)
        }
    };
}

/// Calls `$generic`, or its `instantiate!`d `$avx512` / `$avx2` form when `$kernel` (a
/// [`Kernel`]) names one; `$recv.` for methods. The kernel must be one this CPU supports:
/// it comes from a model's kernel, which `Kernel::detect` and `Model::set_kernel` check.
macro_rules! dispatch {
    ($kernel:expr, $recv:ident . $generic:ident / $avx512:ident / $avx2:ident ($($arg:expr),* $(,)?)) => {
        match $kernel {
            // SAFETY: the CPU supports the kernel (see above).
            #[cfg(target_arch = "x86_64")]
            $crate::kernels::Kernel::Avx512
            | $crate::kernels::Kernel::Avx512Bf16
            | $crate::kernels::Kernel::Amx => unsafe { $recv.$avx512($($arg),*) },
            // SAFETY: as above.
            #[cfg(target_arch = "x86_64")]
            $crate::kernels::Kernel::Avx2 => unsafe { $recv.$avx2($($arg),*) },
            _ => $recv.$generic($($arg),*),
        }
    };
    ($kernel:expr, $generic:ident / $avx512:ident / $avx2:ident ($($arg:expr),* $(,)?)) => {
        match $kernel {
            // SAFETY: the CPU supports the kernel (see above).
            #[cfg(target_arch = "x86_64")]
            $crate::kernels::Kernel::Avx512
            | $crate::kernels::Kernel::Avx512Bf16
            | $crate::kernels::Kernel::Amx => unsafe { $avx512($($arg),*) },
            // SAFETY: as above.
            #[cfg(target_arch = "x86_64")]
            $crate::kernels::Kernel::Avx2 => unsafe { $avx2($($arg),*) },
            _ => $generic($($arg),*),
        }
    };
}

/// How the output block starts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Init<'a> {
    /// From zero.
    Zero,
    /// From what `out` holds (accumulate).
    Accumulate,
    /// From a bias row (length at least the padded output width).
    Bias(&'a [f32]),
}

/// One matrix product: `out[r][j] (+)= sum_{k < depth} a[r * a_row + k * a_k] * w[k * w_row + j]`
/// for `r < rows`, `j < cols` (`cols` a multiple of 16).
#[derive(Debug)]
pub struct Product<'a> {
    /// Left operand.
    pub a: &'a [f32],
    /// Stride of `a` between rows of the output.
    pub a_row: usize,
    /// Stride of `a` along the reduction.
    pub a_k: usize,
    /// Right operand, row-major.
    pub w: &'a [f32],
    /// Row stride of `w`.
    pub w_row: usize,
    /// Output, row-major.
    pub out: &'a mut [f32],
    /// Row stride of `out`.
    pub out_row: usize,
    /// Output rows.
    pub rows: usize,
    /// Output columns (a multiple of 16, at most the strides).
    pub cols: usize,
    /// Reduction length.
    pub depth: usize,
    /// Initial value of the output.
    pub init: Init<'a>,
    /// `w` already packed for the bf16 kernels (the same values), if the caller keeps one;
    /// ignored by the others.
    pub packed_w: Option<&'a PackedW>,
}

impl Product<'_> {
    fn check(&self) {
        assert!(
            self.cols.is_multiple_of(16) && self.cols <= self.w_row && self.cols <= self.out_row
        );
        if self.rows == 0 || self.cols == 0 {
            return;
        }
        if self.depth > 0 {
            let last_a = (self.rows - 1) * self.a_row + (self.depth - 1) * self.a_k;
            assert!(last_a < self.a.len(), "a too short");
            assert!(
                (self.depth - 1) * self.w_row + self.cols <= self.w.len(),
                "w too short"
            );
        }
        assert!(
            (self.rows - 1) * self.out_row + self.cols <= self.out.len(),
            "out too short"
        );
        if let Init::Bias(b) = self.init {
            assert!(b.len() >= self.cols, "bias too short");
        }
    }
}

/// The kernels the model's tile loops and products run, chosen at run time: one choice
/// for everything a model computes.
///
/// `Scalar` computes exactly what `ntc_format::ReferenceDecoder` computes (same operations
/// in the same order, fused multiply-adds from the bias, inputs ascending): it is the
/// executable check of the others. `Portable`, `Avx2` and `Avx512` run FP32
/// register-blocked products in the same order, fused, so bit-exact with `Scalar`, and
/// the loops around them compiled for their instruction set; `Portable` multiplies and adds
/// unfused where the target has no fused instruction (x86-64 without the `fma` target
/// feature), for training only, like the bf16 kernels. `Avx512Bf16` and `Amx` round
/// each product's operands to bf16 and accumulate in f32 (on the vector units, or on the
/// matrix units), with the AVX-512 loops around them: for training only; a decoder runs
/// the [`Kernel::exact`] counterpart. Tests bound every kernel's distance to `Scalar`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kernel {
    /// Reference-order loops.
    Scalar,
    /// Blocked kernels in portable Rust.
    Portable,
    /// Blocked kernels, AVX2 + FMA.
    Avx2,
    /// Blocked kernels, AVX-512 + FMA.
    Avx512,
    /// bf16 products with f32 accumulation on AVX512-BF16 (`vdpbf16ps`).
    Avx512Bf16,
    /// bf16 products with f32 accumulation on the AMX matrix units (`tdpbf16ps`).
    Amx,
}

/// A kernel name that is not one of [`Kernel::ALL`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UnknownKernel(pub String);

impl std::fmt::Display for UnknownKernel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let names: Vec<&str> = Kernel::ALL.iter().map(|k| k.name()).collect();
        write!(
            f,
            "unknown kernel {:?}: expected one of {}",
            self.0,
            names.join(", ")
        )
    }
}

impl std::error::Error for UnknownKernel {}

impl std::str::FromStr for Kernel {
    type Err = UnknownKernel;

    fn from_str(s: &str) -> Result<Kernel, UnknownKernel> {
        Kernel::ALL
            .into_iter()
            .find(|k| k.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| UnknownKernel(s.to_string()))
    }
}

impl std::fmt::Display for Kernel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl Kernel {
    /// Every kernel, slowest first.
    pub const ALL: [Kernel; 6] = [
        Kernel::Scalar,
        Kernel::Portable,
        Kernel::Avx2,
        Kernel::Avx512,
        Kernel::Avx512Bf16,
        Kernel::Amx,
    ];

    /// The name `NTC_KERNEL` and `--kernel` take: `scalar`, `portable`, `avx2`, `avx512`,
    /// `avx512bf16`, `amx`.
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Scalar => "scalar",
            Kernel::Portable => "portable",
            Kernel::Avx2 => "avx2",
            Kernel::Avx512 => "avx512",
            Kernel::Avx512Bf16 => "avx512bf16",
            Kernel::Amx => "amx",
        }
    }

    /// Whether its products round their operands to bf16.
    pub fn is_bf16(self) -> bool {
        matches!(self, Kernel::Avx512Bf16 | Kernel::Amx)
    }

    /// The kernel of the same instruction set whose results are the reference decoder's
    /// bit for bit (itself for `Scalar`, `Avx2`, `Avx512`): what a decoder runs. The bf16
    /// kernels map to `Avx512`; `Portable` to itself where its multiply-adds are fused
    /// (aarch64, x86-64 built with `fma`), else to `Scalar`, whose speed it has there
    /// (`f32::mul_add` is a library call either way).
    pub fn exact(self) -> Kernel {
        match self {
            Kernel::Avx512Bf16 | Kernel::Amx => Kernel::Avx512,
            Kernel::Portable if !PORTABLE_FUSES => Kernel::Scalar,
            k => k,
        }
    }

    /// Whether it computes the reference decoder's values bit for bit (it is its own
    /// [`Kernel::exact`]).
    pub fn is_exact(self) -> bool {
        self.exact() == self
    }

    /// Whether this CPU runs it.
    pub fn is_supported(self) -> bool {
        match self {
            Kernel::Scalar | Kernel::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma"),
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => {
                is_x86_feature_detected!("avx512f")
                    && is_x86_feature_detected!("avx512vl")
                    && is_x86_feature_detected!("fma")
            }
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512Bf16 => {
                Kernel::Avx512.is_supported()
                    && is_x86_feature_detected!("avx512bw")
                    && is_x86_feature_detected!("avx512bf16")
            }
            #[cfg(target_arch = "x86_64")]
            Kernel::Amx => {
                Kernel::Avx512.is_supported()
                    && is_x86_feature_detected!("avx512bw")
                    && amx::usable()
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// The fastest kernel this CPU runs: AMX where the CPU and the OS allow it, then
    /// AVX512-BF16, AVX-512, AVX2, portable.
    pub fn fastest() -> Kernel {
        [
            Kernel::Amx,
            Kernel::Avx512Bf16,
            Kernel::Avx512,
            Kernel::Avx2,
        ]
        .into_iter()
        .find(|k| k.is_supported())
        .unwrap_or(Kernel::Portable)
    }

    /// The kernel `NTC_KERNEL` names, if it is set: an error for a name that is not a
    /// kernel or a kernel this CPU lacks.
    ///
    /// # Errors
    /// As above, naming the valid kernels.
    pub fn from_env() -> Result<Option<Kernel>, String> {
        let Ok(name) = std::env::var("NTC_KERNEL") else {
            return Ok(None);
        };
        let kernel: Kernel = name
            .parse()
            .map_err(|e: UnknownKernel| format!("NTC_KERNEL: {e}"))?;
        if !kernel.is_supported() {
            return Err(format!("NTC_KERNEL: this CPU does not support {kernel}"));
        }
        Ok(Some(kernel))
    }

    /// The fastest kernel this CPU runs, unless `NTC_KERNEL` names a supported other one
    /// (an invalid `NTC_KERNEL` is ignored here; [`Kernel::from_env`] reports it).
    pub fn detect() -> Kernel {
        Kernel::from_env()
            .ok()
            .flatten()
            .unwrap_or_else(Kernel::fastest)
    }
}

/// The CPU model, from `/proc/cpuinfo` where there is one, else the architecture.
pub fn cpu_name() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string())
}

/// The fastest FP32 kernel this CPU runs (for decoding).
pub fn fastest_exact() -> Kernel {
    Kernel::fastest().exact()
}

/// The reference order: for each output, the initial value, then the reduction ascending,
/// one unfused multiply and add at a time (what `ntc_format::ReferenceDecoder` does).
fn product_scalar(p: &mut Product<'_>) {
    for r in 0..p.rows {
        for j in 0..p.cols {
            let o = r * p.out_row + j;
            let mut acc = match p.init {
                Init::Zero => 0.0,
                Init::Accumulate => p.out[o],
                Init::Bias(b) => b[j],
            };
            // Fused multiply-add, ascending `k`: the order and rounding of docs/FORMAT.md §6.4.
            for k in 0..p.depth {
                acc = p.a[r * p.a_row + k * p.a_k].mul_add(p.w[k * p.w_row + j], acc);
            }
            p.out[o] = acc;
        }
    }
}

/// Computes `p` with `kernel`.
///
/// # Panics
/// If the operands are too short for the shape, or `kernel` is not supported by this CPU.
pub fn product(kernel: Kernel, p: &mut Product<'_>) {
    p.check();
    assert!(
        kernel.is_supported(),
        "{kernel:?} is not supported on this CPU"
    );
    match kernel {
        Kernel::Scalar => product_scalar(p),
        // SAFETY: support was just checked.
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx512 => unsafe { product_avx512(p) },
        // SAFETY: as above.
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx2 => unsafe { product_avx2(p) },
        // SAFETY: as above.
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx512Bf16 => unsafe { bf16::product_avx512bf16(p) },
        // SAFETY: as above (support includes the OS permission).
        #[cfg(target_arch = "x86_64")]
        Kernel::Amx => unsafe { bf16::product_amx(p) },
        _ => product_portable(p),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The product in f64, of the operands as given or (`bf16`) rounded to bf16 first.
    fn reference(p: &Product<'_>, before: &[f32], bf16: bool) -> Vec<f32> {
        let op = |x: f32| f64::from(if bf16 { round_bf16(x) } else { x });
        let mut out = before.to_vec();
        for r in 0..p.rows {
            for j in 0..p.cols {
                let mut acc = match p.init {
                    Init::Zero => 0.0f64,
                    Init::Accumulate => f64::from(before[r * p.out_row + j]),
                    Init::Bias(b) => f64::from(b[j]),
                };
                for k in 0..p.depth {
                    acc += op(p.a[r * p.a_row + k * p.a_k]) * op(p.w[k * p.w_row + j]);
                }
                out[r * p.out_row + j] = acc as f32;
            }
        }
        out
    }

    #[test]
    fn kernels_parse_by_name_and_list_the_names_when_misspelt() {
        for k in Kernel::ALL {
            assert_eq!(k.name().parse::<Kernel>(), Ok(k));
            assert_eq!(k.to_string(), k.name());
        }
        assert_eq!("AVX512".parse::<Kernel>(), Ok(Kernel::Avx512));
        let e = "avx3".parse::<Kernel>().unwrap_err().to_string();
        assert!(
            e.contains("\"avx3\"") && e.contains("scalar, portable, avx2, avx512, avx512bf16, amx"),
            "{e}"
        );
        assert!(Kernel::fastest().is_supported());
        assert!(fastest_exact().is_exact());
        assert_eq!(Kernel::Amx.exact(), Kernel::Avx512);
    }

    /// `Scalar` fuses its multiply-adds; `Portable` fuses exactly where the target has the
    /// instruction, and is its own exact kernel only there. (1 + 2^-12)^2 = 1 + 2^-11 +
    /// 2^-24 rounds to 1 + 2^-11 in f32: less that, the fused result is 2^-24, the unfused 0.
    #[test]
    fn portable_fuses_where_the_target_has_the_instruction() {
        let x = 1.0 + 2f32.powi(-12);
        let bias = [-(1.0 + 2f32.powi(-11)); 16];
        let run = |kernel| {
            let (a, w, mut out) = ([x], [x; 16], [0.0f32; 16]);
            product(
                kernel,
                &mut Product {
                    a: &a,
                    a_row: 1,
                    a_k: 1,
                    w: &w,
                    w_row: 16,
                    out: &mut out,
                    out_row: 16,
                    rows: 1,
                    cols: 16,
                    depth: 1,
                    init: Init::Bias(&bias),
                    packed_w: None,
                },
            );
            out[0]
        };
        assert_eq!(run(Kernel::Scalar), 2f32.powi(-24));
        let want = if PORTABLE_FUSES { 2f32.powi(-24) } else { 0.0 };
        assert_eq!(run(Kernel::Portable), want);
        assert_eq!(Kernel::Portable.is_exact(), PORTABLE_FUSES);
        assert!(Kernel::Scalar.is_exact() && Kernel::Portable.exact().is_exact());
    }

    /// Every kernel this CPU runs against the f64 product: the FP32 ones within f32
    /// rounding of the sum; the bf16 ones within f32 rounding of the product of the
    /// bf16-rounded operands (so the rounding is the only difference), and within the bf16
    /// bound (2^-7 of the sum of |a w|, two roundings of 2^-8) of the unrounded product.
    /// Shapes: every layer shape the profiles use (inputs 57, 71, 81, 89 before padding;
    /// hidden 64; 5-16 outputs; tiles of 64 texels and their tails) and odd ones (rows not a
    /// multiple of 16, reductions not a multiple of 32, five column vectors).

    #[test]
    fn every_kernel_matches_a_plain_product() {
        let mut rng = crate::rng::Rng::new(3);
        for isa in Kernel::ALL {
            if !isa.is_supported() {
                eprintln!("{isa:?} not supported here: skipped");
                continue;
            }
            for (rows, cols, depth) in [
                (1, 16, 1),
                (64, 64, 71),
                (64, 64, 57),
                (64, 64, 81),
                (64, 64, 89),
                (64, 16, 64),
                (9, 96, 64),
                (64, 96, 9),
                (37, 64, 64),
                (13, 48, 64),
                (7, 16, 5),
                (64, 80, 64),
                (69, 32, 33),
                (6, 32, 0),
            ] {
                for transposed in [false, true] {
                    let a: Vec<f32> = (0..rows * depth + 1)
                        .map(|_| rng.uniform(-1.0, 1.0))
                        .collect();
                    let w: Vec<f32> = (0..depth.max(1) * (cols + 16))
                        .map(|_| rng.uniform(-1.0, 1.0))
                        .collect();
                    let bias: Vec<f32> = (0..cols).map(|_| rng.uniform(-1.0, 1.0)).collect();
                    let before: Vec<f32> = (0..rows * (cols + 16))
                        .map(|_| rng.uniform(-1.0, 1.0))
                        .collect();
                    for init in [Init::Zero, Init::Accumulate, Init::Bias(&bias)] {
                        let mut out = before.clone();
                        let (a_row, a_k) = if transposed { (1, rows) } else { (depth, 1) };
                        let mut p = Product {
                            a: &a,
                            a_row,
                            a_k,
                            w: &w,
                            w_row: cols + 16,
                            out: &mut out,
                            out_row: cols + 16,
                            rows,
                            cols,
                            depth,
                            init,
                            packed_w: None,
                        };
                        let want = reference(&p, &before, isa.is_bf16());
                        let exact = reference(&p, &before, false);
                        product(isa, &mut p);
                        // Inputs in [-1, 1]: the sum of |a w| is at most `depth`.
                        let bound = 1e-5 * (1.0 + depth as f32);
                        let bf16_bound = depth as f32 / 128.0 + bound;
                        for (i, (g, e)) in out.iter().zip(&want).enumerate() {
                            assert!(
                                (g - e).abs() <= bound,
                                "{isa:?} {rows}x{cols}x{depth} {init:?} t={transposed} [{i}]: {g} vs {e}"
                            );
                            assert!((g - exact[i]).abs() <= bf16_bound);
                        }
                    }
                }
            }
        }
    }
}
