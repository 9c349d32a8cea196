//! Register-blocked matrix kernels for the MLP's forward and backward passes over a tile of
//! texels, with AVX-512, AVX2 and portable instantiations chosen at run time.
//!
//! Everything the MLP does per tile is one shape of product,
//! `out[r][j] (+)= sum_k a(r, k) * w[k][j]`, with `a` read through two strides (so the same
//! kernel computes `A W^T`, `dZ W` and `dZ^T A`), `w` and `out` row-major with rows padded
//! to a multiple of 16 floats. A block of `R` rows by `V` vectors of output stays in
//! registers for the whole `k` loop: each step loads `V` vectors of `w`, broadcasts `R`
//! values of `a` and issues `R * V` fused multiply-adds.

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
            $crate::kernels::Kernel::Avx512 => unsafe { $recv.$avx512($($arg),*) },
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
            $crate::kernels::Kernel::Avx512 => unsafe { $avx512($($arg),*) },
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

/// A SIMD vector type the kernels are written over.
pub(crate) trait Simd {
    const LANES: usize;
    type V: Copy;
    /// # Safety
    /// The CPU supports the instruction set.
    unsafe fn zero() -> Self::V;
    /// # Safety
    /// As `zero`.
    unsafe fn splat(x: f32) -> Self::V;
    /// # Safety
    /// `p` points to `LANES` readable floats.
    unsafe fn load(p: *const f32) -> Self::V;
    /// # Safety
    /// `p` points to `LANES` writable floats.
    unsafe fn store(p: *mut f32, v: Self::V);
    /// # Safety
    /// As `zero`.
    unsafe fn fma(a: Self::V, b: Self::V, c: Self::V) -> Self::V;
}

/// Plain Rust: eight-float arrays, which the compiler vectorises for the target it has.
pub(crate) struct Portable;

impl Simd for Portable {
    const LANES: usize = 8;
    type V = [f32; 8];
    #[inline(always)]
    unsafe fn zero() -> [f32; 8] {
        [0.0; 8]
    }
    #[inline(always)]
    unsafe fn splat(x: f32) -> [f32; 8] {
        [x; 8]
    }
    #[inline(always)]
    unsafe fn load(p: *const f32) -> [f32; 8] {
        // SAFETY: the caller guarantees 8 readable floats.
        unsafe { p.cast::<[f32; 8]>().read_unaligned() }
    }
    #[inline(always)]
    unsafe fn store(p: *mut f32, v: [f32; 8]) {
        // SAFETY: the caller guarantees 8 writable floats.
        unsafe { p.cast::<[f32; 8]>().write_unaligned(v) }
    }
    #[inline(always)]
    unsafe fn fma(a: [f32; 8], b: [f32; 8], c: [f32; 8]) -> [f32; 8] {
        let mut out = c;
        for i in 0..8 {
            out[i] += a[i] * b[i];
        }
        out
    }
}

#[cfg(target_arch = "x86_64")]
pub(crate) mod x86 {
    use super::Simd;
    use std::arch::x86_64::*;

    pub struct Avx2;
    impl Simd for Avx2 {
        const LANES: usize = 8;
        type V = __m256;
        #[inline(always)]
        unsafe fn zero() -> __m256 {
            // SAFETY: the caller runs with AVX.
            unsafe { _mm256_setzero_ps() }
        }
        #[inline(always)]
        unsafe fn splat(x: f32) -> __m256 {
            // SAFETY: as above.
            unsafe { _mm256_set1_ps(x) }
        }
        #[inline(always)]
        unsafe fn load(p: *const f32) -> __m256 {
            // SAFETY: the caller guarantees 8 readable floats.
            unsafe { _mm256_loadu_ps(p) }
        }
        #[inline(always)]
        unsafe fn store(p: *mut f32, v: __m256) {
            // SAFETY: the caller guarantees 8 writable floats.
            unsafe { _mm256_storeu_ps(p, v) }
        }
        #[inline(always)]
        unsafe fn fma(a: __m256, b: __m256, c: __m256) -> __m256 {
            // SAFETY: the caller runs with FMA.
            unsafe { _mm256_fmadd_ps(a, b, c) }
        }
    }

    pub struct Avx512;
    impl Simd for Avx512 {
        const LANES: usize = 16;
        type V = __m512;
        #[inline(always)]
        unsafe fn zero() -> __m512 {
            // SAFETY: the caller runs with AVX-512F.
            unsafe { _mm512_setzero_ps() }
        }
        #[inline(always)]
        unsafe fn splat(x: f32) -> __m512 {
            // SAFETY: as above.
            unsafe { _mm512_set1_ps(x) }
        }
        #[inline(always)]
        unsafe fn load(p: *const f32) -> __m512 {
            // SAFETY: the caller guarantees 16 readable floats.
            unsafe { _mm512_loadu_ps(p) }
        }
        #[inline(always)]
        unsafe fn store(p: *mut f32, v: __m512) {
            // SAFETY: the caller guarantees 16 writable floats.
            unsafe { _mm512_storeu_ps(p, v) }
        }
        #[inline(always)]
        unsafe fn fma(a: __m512, b: __m512, c: __m512) -> __m512 {
            // SAFETY: the caller runs with AVX-512F.
            unsafe { _mm512_fmadd_ps(a, b, c) }
        }
    }
}

/// One `R x (V * LANES)` block of the product at row `r0`, column `c0`.
///
/// # Safety
/// The CPU supports `S`; `p.check()` passed and the block lies inside `rows x cols`.
#[inline(always)]
unsafe fn block<S: Simd, const R: usize, const V: usize>(
    p: &mut Product<'_>,
    r0: usize,
    c0: usize,
) {
    let l = S::LANES;
    let a = p.a.as_ptr();
    let w = p.w.as_ptr();
    let out = p.out.as_mut_ptr();
    // SAFETY: all offsets are inside the slices, as `check` and the caller established.
    unsafe {
        let mut acc = [[S::zero(); V]; R];
        for (r, row) in acc.iter_mut().enumerate() {
            for (v, x) in row.iter_mut().enumerate() {
                let col = c0 + v * l;
                *x = match p.init {
                    Init::Zero => S::zero(),
                    Init::Accumulate => S::load(out.add((r0 + r) * p.out_row + col)),
                    Init::Bias(b) => S::load(b.as_ptr().add(col)),
                };
            }
        }
        for k in 0..p.depth {
            let wk = w.add(k * p.w_row + c0);
            let mut wv = [S::zero(); V];
            for (v, x) in wv.iter_mut().enumerate() {
                *x = S::load(wk.add(v * l));
            }
            let ak = a.add(r0 * p.a_row + k * p.a_k);
            for (r, row) in acc.iter_mut().enumerate() {
                let x = S::splat(*ak.add(r * p.a_row));
                for v in 0..V {
                    row[v] = S::fma(x, wv[v], row[v]);
                }
            }
        }
        for (r, row) in acc.iter().enumerate() {
            for (v, x) in row.iter().enumerate() {
                S::store(out.add((r0 + r) * p.out_row + c0 + v * l), *x);
            }
        }
    }
}

/// All rows of one column block of `V` vectors: blocks of `R` rows, then single rows.
///
/// # Safety
/// As [`block`].
#[inline(always)]
unsafe fn column<S: Simd, const R: usize, const V: usize>(p: &mut Product<'_>, c0: usize) {
    let mut r = 0;
    while r + R <= p.rows {
        // SAFETY: rows r..r+R exist.
        unsafe { block::<S, R, V>(p, r, c0) };
        r += R;
    }
    while r < p.rows {
        // SAFETY: row r exists.
        unsafe { block::<S, 1, V>(p, r, c0) };
        r += 1;
    }
}

macro_rules! product_for {
    ($name:ident, $simd:ty, $feature:literal, $r4:literal, $r2:literal, $r1:literal) => {
        #[cfg_attr(target_arch = "x86_64", target_feature(enable = $feature))]
        fn $name(p: &mut Product<'_>) {
            let lanes = <$simd as Simd>::LANES;
            let mut c0 = 0;
            while c0 < p.cols {
                let vectors = match (p.cols - c0) / lanes {
                    1 => 1,
                    2 | 3 => 2,
                    _ => 4,
                };
                // SAFETY: `check` passed (see `product`), the column block is inside `cols`,
                // and this function only runs where its instruction set was detected.
                unsafe {
                    match vectors {
                        1 => column::<$simd, $r1, 1>(p, c0),
                        2 => column::<$simd, $r2, 2>(p, c0),
                        _ => column::<$simd, $r4, 4>(p, c0),
                    }
                }
                c0 += vectors * lanes;
            }
        }
    };
}

// Register budgets: AVX-512 has 32 vector registers (6x4 + 4 + 1), AVX2 16 (2x4 + 4 + 1).
#[cfg(target_arch = "x86_64")]
product_for!(
    product_avx512,
    x86::Avx512,
    "avx512f,avx512vl,fma",
    6,
    8,
    12
);
#[cfg(target_arch = "x86_64")]
product_for!(product_avx2, x86::Avx2, "avx2,fma", 2, 4, 8);

fn product_portable(p: &mut Product<'_>) {
    let mut c0 = 0;
    while c0 < p.cols {
        // SAFETY: `check` passed; portable code has no CPU requirement.
        unsafe { column::<Portable, 4, 2>(p, c0) };
        c0 += 16;
    }
}

/// The kernels the model's tile loops and products run, chosen at run time: one choice
/// for everything a model computes.
///
/// `Scalar` computes exactly what `ntc_format::ReferenceDecoder` computes (same operations
/// in the same order, no fused multiply-add): it is the executable check of the others.
/// The rest run register-blocked products, which sum in another order and with fused
/// multiply-adds, and the loops around them compiled for their instruction set; tests bound
/// their distance to `Scalar`.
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
    pub const ALL: [Kernel; 4] = [
        Kernel::Scalar,
        Kernel::Portable,
        Kernel::Avx2,
        Kernel::Avx512,
    ];

    /// The name `NTC_KERNEL` and `--kernel` take: `scalar`, `portable`, `avx2`, `avx512`.
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Scalar => "scalar",
            Kernel::Portable => "portable",
            Kernel::Avx2 => "avx2",
            Kernel::Avx512 => "avx512",
        }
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
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// The fastest kernel this CPU runs.
    pub fn fastest() -> Kernel {
        [Kernel::Avx512, Kernel::Avx2]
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
        _ => product_portable(p),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reference(p: &Product<'_>, before: &[f32]) -> Vec<f32> {
        let mut out = before.to_vec();
        for r in 0..p.rows {
            for j in 0..p.cols {
                let mut acc = match p.init {
                    Init::Zero => 0.0f64,
                    Init::Accumulate => f64::from(before[r * p.out_row + j]),
                    Init::Bias(b) => f64::from(b[j]),
                };
                for k in 0..p.depth {
                    acc +=
                        f64::from(p.a[r * p.a_row + k * p.a_k]) * f64::from(p.w[k * p.w_row + j]);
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
            e.contains("\"avx3\"") && e.contains("scalar, portable, avx2, avx512"),
            "{e}"
        );
        assert!(Kernel::fastest().is_supported());
    }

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
                (13, 48, 64),
                (7, 16, 5),
                (64, 80, 64),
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
                        };
                        let want = reference(&p, &before);
                        product(isa, &mut p);
                        for (i, (g, e)) in out.iter().zip(&want).enumerate() {
                            assert!(
                                (g - e).abs() <= 1e-5 * (1.0 + depth as f32),
                                "{isa:?} {rows}x{cols}x{depth} {init:?} t={transposed} [{i}]: {g} vs {e}"
                            );
                        }
                    }
                }
            }
        }
    }
}
