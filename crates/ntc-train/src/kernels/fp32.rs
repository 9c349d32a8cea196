//! The FP32 register-blocked products: a block of `R` rows by `V` vectors of output stays in
//! registers for the whole reduction; each step loads `V` vectors of `w`, broadcasts `R`
//! values of `a` and issues `R * V` fused multiply-adds. Portable, AVX2 and AVX-512
//! instantiations of one generic body (the portable one unfused where the target has no
//! fused instruction: [`PORTABLE_FUSES`]).

use super::{Init, Product};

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

/// Whether the portable kernel's multiply-adds are fused: where the build's target has a
/// fused multiply-add instruction (aarch64; x86-64 built with the `fma` target feature), so
/// that `f32::mul_add` is one instruction rather than a library call.
pub(crate) const PORTABLE_FUSES: bool = cfg!(any(target_arch = "aarch64", target_feature = "fma"));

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
            out[i] = if PORTABLE_FUSES {
                // One instruction where the build's target has it, and the rounding of
                // `docs/FORMAT.md` §6.4, so decoding may run this kernel.
                a[i].mul_add(b[i], out[i])
            } else {
                // Elsewhere `mul_add` is a library call per product: training multiplies
                // and adds, and decoding runs `Kernel::Scalar` (`Kernel::exact`).
                a[i] * b[i] + out[i]
            };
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
        pub(super) fn $name(p: &mut Product<'_>) {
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

/// Rows per block of the portable product: x86-64's baseline has 16 vector registers of 4
/// floats, which 2 rows of 16 outputs (8) plus the loaded weights (4) fit; aarch64's 32
/// fit 4 rows.
const PORTABLE_ROWS: usize = if cfg!(target_arch = "x86_64") { 2 } else { 4 };

pub(super) fn product_portable(p: &mut Product<'_>) {
    let mut c0 = 0;
    while c0 < p.cols {
        // SAFETY: `check` passed; portable code has no CPU requirement.
        unsafe { column::<Portable, PORTABLE_ROWS, 2>(p, c0) };
        c0 += 16;
    }
}
