//! bf16 products with f32 accumulation: the operands rounded to bf16 (round to nearest
//! even) and packed, then multiplied on the CPU's matrix units (AMX `tdpbf16ps`) or with
//! AVX512-BF16 (`vdpbf16ps`). Master weights, gradients, Adam state and latents stay f32;
//! only the inputs of each product are rounded, so a product differs from the f32 one by
//! the operands' rounding (relative 2^-8 each), not by its sums.
//!
//! The packed layouts are the matrix units' own:
//! - `A` (`rows x depth`): row-major bf16, rows padded to a multiple of 16, the reduction
//!   padded with zeros to a multiple of 32 (one tile row of 64 bytes per 32 values);
//! - `W` (`depth x cols`): "VNNI" pairs, row `k / 2` holding `(w[k][j], w[k + 1][j])` for
//!   every column `j`, so a 64-byte tile row is 16 columns of one pair;
//! - the output in an aligned f32 scratch block, copied to `out` at the end.
//!
//! Buffers are per thread and aligned to 64 bytes (unaligned tile rows run at a third of
//! the speed).

use std::cell::RefCell;

use super::{Init, Product};

/// The bf16 bits of `x`, rounded to nearest even (the rounding `vcvtne2ps2bf16` does for
/// normal numbers).
#[inline(always)]
pub(crate) fn bf16(x: f32) -> u16 {
    let b = x.to_bits();
    (b.wrapping_add(0x7fff + ((b >> 16) & 1)) >> 16) as u16
}

/// `x` rounded to bf16 and back.
#[inline(always)]
#[cfg(test)]
pub(crate) fn round_bf16(x: f32) -> f32 {
    f32::from_bits(u32::from(bf16(x)) << 16)
}

/// 64 bytes, 64-byte aligned: the unit of the scratch buffers.
#[derive(Clone, Copy, PartialEq, Eq)]
#[repr(C, align(64))]
struct Line([u8; 64]);

/// A growable 64-byte-aligned buffer.
#[derive(Clone, Default, PartialEq, Eq)]
struct Aligned(Vec<Line>);

/// A weight matrix packed once for many products (the layers' weights between two
/// optimiser steps): VNNI pairs in an aligned buffer, the reduction padded with zeros to a
/// multiple of 32.
#[derive(Clone, Default, PartialEq, Eq)]
pub struct PackedW {
    buf: Aligned,
    /// u16 between consecutive pair rows (twice the packed columns).
    row: usize,
    /// Pair rows (half the padded reduction).
    pairs: usize,
}

impl std::fmt::Debug for PackedW {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "PackedW({} pair rows x {} u16)", self.pairs, self.row)
    }
}

impl PackedW {
    /// Packs `w` (`depth` rows of `cols` values, row stride `w_row`; `cols` a multiple of
    /// 16) for the bf16 kernels.
    ///
    /// # Panics
    /// If `w` is too short.
    pub fn new(w: &[f32], w_row: usize, depth: usize, cols: usize) -> PackedW {
        assert!(cols.is_multiple_of(16) && cols <= w_row);
        assert!(
            depth == 0 || (depth - 1) * w_row + cols <= w.len(),
            "w too short"
        );
        let kp = depth.div_ceil(32) * 32;
        let mut buf = Aligned::default();
        let dst = buf.bytes(kp * cols * 2).cast::<u16>();
        // SAFETY: `dst` holds `kp * cols` u16; the rows read are inside `w` (checked above).
        unsafe { pack_rows(w, w_row, depth, cols, kp, dst) };
        PackedW {
            buf,
            row: 2 * cols,
            pairs: kp / 2,
        }
    }

    /// Whether it can serve a product of `depth` and `cols`.
    fn fits(&self, depth: usize, cols: usize) -> bool {
        self.pairs * 2 >= depth.div_ceil(32) * 32 && self.row >= 2 * cols
    }

    pub(crate) fn ptr(&self) -> *const u16 {
        self.buf.0.as_ptr().cast()
    }

    /// Bytes between consecutive pair rows.
    pub(crate) fn row_bytes(&self) -> usize {
        2 * self.row
    }

    /// Pair rows (half the padded reduction).
    pub(crate) fn pairs(&self) -> usize {
        self.pairs
    }
}

impl Aligned {
    /// At least `bytes` bytes, aligned, contents unspecified.
    fn bytes(&mut self, bytes: usize) -> *mut u8 {
        let lines = bytes.div_ceil(64);
        if self.0.len() < lines {
            self.0.resize(lines, Line([0; 64]));
        }
        self.0.as_mut_ptr().cast()
    }
}

#[derive(Default)]
struct Scratch {
    a: Aligned,
    w: Aligned,
    c: Aligned,
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}

/// Packs `a` as `mp x kp` bf16 (zero padding).
///
/// # Safety
/// `dst` holds `mp * kp` u16; `p.check()` passed.
#[inline(always)]
unsafe fn pack_a(p: &Product<'_>, mp: usize, kp: usize, dst: *mut u16) {
    // SAFETY: as the caller guarantees.
    unsafe {
        let (m, k) = (p.rows, p.depth);
        if p.a_k == 1 {
            for r in 0..mp {
                let row = std::slice::from_raw_parts_mut(dst.add(r * kp), kp);
                if r < m {
                    let src = &p.a[r * p.a_row..r * p.a_row + k];
                    for (d, &s) in row.iter_mut().zip(src) {
                        *d = bf16(s);
                    }
                    row[k..].fill(0);
                } else {
                    row.fill(0);
                }
            }
        } else {
            // A transposed read (`a_row == 1` for dW = dZ^T A): each packed row gathers
            // one value from each of the source's rows.
            for r in 0..mp {
                let row = std::slice::from_raw_parts_mut(dst.add(r * kp), kp);
                if r >= m {
                    row.fill(0);
                    continue;
                }
                let mut kk = 0;
                #[cfg(target_arch = "x86_64")]
                if p.a_k <= (i32::MAX as usize) / 16 {
                    use std::arch::x86_64::*;
                    let step = p.a_k as i32;
                    let index = _mm512_mullo_epi32(
                        _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15),
                        _mm512_set1_epi32(step),
                    );
                    while kk + 16 <= k {
                        let base = p.a.as_ptr().add(kk * p.a_k + r * p.a_row);
                        let v = _mm512_i32gather_ps::<4>(index, base.cast());
                        let b = _mm512_castps_si512(v);
                        let lsb =
                            _mm512_and_si512(_mm512_srli_epi32::<16>(b), _mm512_set1_epi32(1));
                        let rounded = _mm512_srli_epi32::<16>(_mm512_add_epi32(
                            b,
                            _mm512_add_epi32(lsb, _mm512_set1_epi32(0x7fff)),
                        ));
                        _mm256_storeu_si256(
                            row.as_mut_ptr().add(kk).cast(),
                            _mm512_cvtepi32_epi16(rounded),
                        );
                        kk += 16;
                    }
                }
                for (j, d) in row.iter_mut().enumerate().take(k).skip(kk) {
                    *d = bf16(p.a[j * p.a_k + r * p.a_row]);
                }
                row[k..].fill(0);
            }
        }
    }
}

/// Packs `w` (`depth x cols`) as `kp / 2` rows of VNNI pairs, `2 * cols` u16 each.
///
/// # Safety
/// `dst` holds `kp * cols` u16; `p.check()` passed; `kp` is even.
#[inline(always)]
unsafe fn pack_w(p: &Product<'_>, kp: usize, dst: *mut u16) {
    // SAFETY: as the caller guarantees.
    unsafe { pack_rows(p.w, p.w_row, p.depth, p.cols, kp, dst) }
}

/// [`pack_w`] of a plain matrix.
///
/// # Safety
/// `dst` holds `kp * n` u16; rows `0..k` of `w` (stride `w_row`) hold `n` values each.
#[inline(always)]
unsafe fn pack_rows(w: &[f32], w_row: usize, k: usize, n: usize, kp: usize, dst: *mut u16) {
    // SAFETY: as the caller guarantees.
    unsafe {
        for k2 in 0..kp / 2 {
            let row = std::slice::from_raw_parts_mut(dst.add(k2 * 2 * n), 2 * n);
            let (k0, k1) = (2 * k2, 2 * k2 + 1);
            let w0 = (k0 < k).then(|| &w[k0 * w_row..k0 * w_row + n]);
            let w1 = (k1 < k).then(|| &w[k1 * w_row..k1 * w_row + n]);
            match (w0, w1) {
                (Some(w0), Some(w1)) => {
                    for ((d, &x), &y) in row.chunks_exact_mut(2).zip(w0).zip(w1) {
                        d[0] = bf16(x);
                        d[1] = bf16(y);
                    }
                }
                (Some(w0), None) => {
                    for (d, &x) in row.chunks_exact_mut(2).zip(w0) {
                        d[0] = bf16(x);
                        d[1] = 0;
                    }
                }
                _ => row.fill(0),
            }
        }
    }
}

/// The product with AVX512-BF16: the FP32 kernels' register blocking, with one
/// `vdpbf16ps` (two reduction steps) where they issue one FMA.
///
/// # Safety
/// The CPU supports AVX512-BF16 (and AVX512F/BW/VL); `p.check()` passed.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512bf16,avx2,fma")]
pub(super) unsafe fn product_avx512bf16(p: &mut Product<'_>) {
    let (m, n) = (p.rows, p.cols);
    if m == 0 || n == 0 {
        return;
    }
    let kp = p.depth.div_ceil(2) * 2;
    SCRATCH.with(|s| {
        let s = &mut *s.borrow_mut();
        let a = s.a.bytes(m * kp * 2).cast::<u16>();
        // SAFETY: the buffers hold what the packers write; the blocks lie inside the shape.
        unsafe {
            pack_a(p, m, kp, a);
            let (w, wrow) = match p.packed_w.filter(|w| w.fits(p.depth, n)) {
                Some(pw) => (pw.ptr(), pw.row),
                None => {
                    let w = s.w.bytes(kp * n * 2).cast::<u16>();
                    pack_w(p, kp, w);
                    (w.cast_const(), 2 * n)
                }
            };
            // Register budget as the FP32 AVX-512 kernel: R x V accumulators, V loads, one
            // broadcast, within 32 vector registers.
            let mut c0 = 0;
            while c0 < n {
                let vectors = match (n - c0) / 16 {
                    1 => 1,
                    2 | 3 => 2,
                    _ => 4,
                };
                match vectors {
                    1 => dp_column::<12, 1>(p, a, w, wrow, kp, c0),
                    2 => dp_column::<8, 2>(p, a, w, wrow, kp, c0),
                    _ => dp_column::<6, 4>(p, a, w, wrow, kp, c0),
                }
                c0 += 16 * vectors;
            }
        }
    });
}

/// All rows of one column block of `V` vectors: blocks of `R` rows, then single rows.
///
/// # Safety
/// As [`product_avx512bf16`], with `a` and `w` packed for `p`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn dp_column<const R: usize, const V: usize>(
    p: &mut Product<'_>,
    a: *const u16,
    w: *const u16,
    wrow: usize,
    kp: usize,
    c0: usize,
) {
    let mut r = 0;
    while r + R <= p.rows {
        // SAFETY: rows r..r+R exist.
        unsafe { dp_block::<R, V>(p, a, w, wrow, kp, r, c0) };
        r += R;
    }
    while r < p.rows {
        // SAFETY: row r exists.
        unsafe { dp_block::<1, V>(p, a, w, wrow, kp, r, c0) };
        r += 1;
    }
}

/// One `R x 16 V` block of the output.
///
/// # Safety
/// As [`dp_column`]; the block lies inside the output.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn dp_block<const R: usize, const V: usize>(
    p: &mut Product<'_>,
    a: *const u16,
    w: *const u16,
    wrow: usize,
    kp: usize,
    r0: usize,
    c0: usize,
) {
    use std::arch::x86_64::*;
    let out = p.out.as_mut_ptr();
    // SAFETY: every offset is inside the packed buffers or the output, as the caller
    // established; the intrinsics need AVX512F/BF16, which the caller's features enable.
    unsafe {
        let mut acc = [[_mm512_setzero_ps(); V]; R];
        for (r, row) in acc.iter_mut().enumerate() {
            for (v, x) in row.iter_mut().enumerate() {
                let col = c0 + 16 * v;
                *x = match p.init {
                    Init::Zero => _mm512_setzero_ps(),
                    Init::Accumulate => _mm512_loadu_ps(out.add((r0 + r) * p.out_row + col)),
                    Init::Bias(b) => _mm512_loadu_ps(b.as_ptr().add(col)),
                };
            }
        }
        for k2 in 0..kp / 2 {
            let mut wv = [_mm512_setzero_si512(); V];
            for (v, x) in wv.iter_mut().enumerate() {
                *x = _mm512_loadu_si512(w.add(k2 * wrow + 2 * (c0 + 16 * v)).cast());
            }
            for (r, row) in acc.iter_mut().enumerate() {
                let pair = a.add((r0 + r) * kp + 2 * k2).cast::<i32>().read_unaligned();
                let x: __m512bh = std::mem::transmute(_mm512_set1_epi32(pair));
                for v in 0..V {
                    let y: __m512bh = std::mem::transmute(wv[v]);
                    row[v] = _mm512_dpbf16_ps(row[v], x, y);
                }
            }
        }
        for (r, row) in acc.iter().enumerate() {
            for (v, x) in row.iter().enumerate() {
                _mm512_storeu_ps(out.add((r0 + r) * p.out_row + c0 + 16 * v), *x);
            }
        }
    }
}

/// The product on AMX: 2 x 2 blocks of 16 x 16 output tiles, each accumulating `tdpbf16ps`
/// over the reduction in steps of 32 inside one `asm!` block (tile contents do not survive
/// between blocks), starting from the product's initial value written into the output.
///
/// # Safety
/// [`super::amx::usable`] returned true; `p.check()` passed.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx2,fma")]
pub(super) unsafe fn product_amx(p: &mut Product<'_>) {
    let (m, n, k) = (p.rows, p.cols, p.depth);
    if m == 0 || n == 0 {
        return;
    }
    let mp = m.div_ceil(16) * 16;
    let kp = k.div_ceil(32) * 32;
    SCRATCH.with(|s| {
        let s = &mut *s.borrow_mut();
        let a = s.a.bytes(mp * kp * 2).cast::<u16>();
        // With whole tiles of rows the tiles work on `out` itself (its rows are not 64-byte
        // aligned, which costs less than copying the block in and out); otherwise on an
        // aligned scratch block that is copied back.
        let direct = m == mp;
        let (c, cstride) = if direct {
            (p.out.as_mut_ptr(), p.out_row)
        } else {
            (s.c.bytes(mp * n * 4).cast::<f32>(), n)
        };
        // SAFETY: the buffers hold what is written; tiles read and write inside them (the
        // output's rows `0..m` hold `cols` values at its row stride, `check` established).
        unsafe {
            for r in 0..mp {
                let row = std::slice::from_raw_parts_mut(c.add(r * cstride), n);
                match p.init {
                    Init::Zero => row.fill(0.0),
                    Init::Accumulate if direct => {}
                    Init::Accumulate if r < m => {
                        row.copy_from_slice(&p.out[r * p.out_row..r * p.out_row + n]);
                    }
                    Init::Accumulate => row.fill(0.0),
                    Init::Bias(b) => row.copy_from_slice(&b[..n]),
                }
            }
            if k > 0 {
                pack_a(p, mp, kp, a);
                let (w, wrow) = match p.packed_w.filter(|w| w.fits(k, n)) {
                    Some(pw) => (pw.ptr(), pw.row),
                    None => {
                        let w = s.w.bytes(kp * n * 2).cast::<u16>();
                        pack_w(p, kp, w);
                        (w.cast_const(), 2 * n)
                    }
                };
                super::amx::configure();
                let (sa, sw, sc) = (kp * 2, wrow * 2, cstride * 4);
                // 2 x 2 blocks of tiles where they fit, single tiles at the edges.
                let (rbs, cbs) = (mp / 16, n / 16);
                for rb in (0..rbs).step_by(2) {
                    for cb in (0..cbs).step_by(2) {
                        let (cp, ap, wp) = (
                            c.add(rb * 16 * cstride + cb * 16),
                            a.add(rb * 16 * kp),
                            w.add(cb * 32),
                        );
                        if rb + 1 < rbs && cb + 1 < cbs {
                            super::amx::tile_product_2x2(cp, sc, ap, sa, wp, sw, kp / 32);
                            continue;
                        }
                        for (dr, dc) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                            if rb + dr < rbs && cb + dc < cbs {
                                super::amx::tile_product(
                                    cp.add(dr * 16 * cstride + dc * 16),
                                    sc,
                                    ap.add(dr * 16 * kp),
                                    sa,
                                    wp.add(dc * 32),
                                    sw,
                                    kp / 32,
                                );
                            }
                        }
                    }
                }
                super::amx::release();
            }
            if !direct {
                let cs = std::slice::from_raw_parts(c, mp * n);
                for (r, row) in cs.chunks_exact(n).take(m).enumerate() {
                    p.out[r * p.out_row..r * p.out_row + n].copy_from_slice(row);
                }
            }
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bf16_rounds_to_nearest_even() {
        assert_eq!(bf16(1.0), 0x3f80);
        // 1 + 2^-8 is a tie between 1 and 1 + 2^-7: even (1.0) wins.
        assert_eq!(bf16(1.0 + 1.0 / 256.0), 0x3f80);
        // Just above the tie rounds up.
        assert_eq!(bf16(f32::from_bits(0x3f80_8001)), 0x3f81);
        // 1 + 3 * 2^-8 is a tie between odd 0x3f81 and even 0x3f82.
        assert_eq!(bf16(1.0 + 3.0 / 256.0), 0x3f82);
        assert_eq!(bf16(-2.5), 0xc020);
        assert_eq!(round_bf16(0.1), f32::from_bits(0x3dcd_0000));
        for x in [0.0f32, -0.0, 1e-3, 12345.678, -0.333] {
            let r = round_bf16(x);
            assert!((r - x).abs() <= x.abs() / 256.0, "{x} -> {r}");
        }
    }
}
