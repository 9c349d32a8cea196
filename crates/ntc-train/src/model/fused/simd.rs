//! The fused pass's register-level helpers: bf16 rounding and packing, hardGELU and its
//! derivative on 16 lanes, the 16 x 16 transpose, and the conversion of a tile's rows into
//! the bf16 rows and texel pairs the matrix units read.

use std::arch::x86_64::*;

use super::TILE;

/// The bits of `v` rounded to bf16 (nearest even) in the upper half of each lane.
#[inline]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq,avx2,fma")]
pub(super) fn round_bits(v: __m512) -> __m512i {
    let b = _mm512_castps_si512(v);
    let lsb = _mm512_and_si512(_mm512_srli_epi32::<16>(b), _mm512_set1_epi32(1));
    _mm512_add_epi32(b, _mm512_add_epi32(lsb, _mm512_set1_epi32(0x7fff)))
}

/// 16 floats as 16 bf16.
#[inline]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq,avx2,fma")]
pub(super) fn bf16x16(v: __m512) -> __m256i {
    _mm512_cvtepi32_epi16(_mm512_srli_epi32::<16>(round_bits(v)))
}

/// Two rows' 16 floats as 16 bf16 pairs `(lo[i], hi[i])`.
#[inline]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq,avx2,fma")]
pub(super) fn bf16_pairs(lo: __m512, hi: __m512) -> __m512i {
    _mm512_or_si512(
        _mm512_srli_epi32::<16>(round_bits(lo)),
        _mm512_and_si512(round_bits(hi), _mm512_set1_epi32(0xffff_0000u32 as i32)),
    )
}

/// hardGELU (with a multiply by 1/3 where the decoder divides: training rounds to bf16).
#[inline]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq,avx2,fma")]
pub(super) fn gelu(x: __m512) -> __m512 {
    let mid = _mm512_mul_ps(
        _mm512_mul_ps(x, _mm512_set1_ps(1.0 / 3.0)),
        _mm512_add_ps(x, _mm512_set1_ps(1.5)),
    );
    let y = _mm512_mask_blend_ps(
        _mm512_cmp_ps_mask::<_CMP_GT_OQ>(x, _mm512_set1_ps(1.5)),
        mid,
        x,
    );
    _mm512_mask_blend_ps(
        _mm512_cmp_ps_mask::<_CMP_LT_OQ>(x, _mm512_set1_ps(-1.5)),
        y,
        _mm512_setzero_ps(),
    )
}

/// hardGELU's derivative.
#[inline]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq,avx2,fma")]
pub(super) fn gelu_grad(z: __m512) -> __m512 {
    let mid = _mm512_fmadd_ps(z, _mm512_set1_ps(2.0 / 3.0), _mm512_set1_ps(0.5));
    let y = _mm512_mask_blend_ps(
        _mm512_cmp_ps_mask::<_CMP_GT_OQ>(z, _mm512_set1_ps(1.5)),
        mid,
        _mm512_set1_ps(1.0),
    );
    _mm512_mask_blend_ps(
        _mm512_cmp_ps_mask::<_CMP_LT_OQ>(z, _mm512_set1_ps(-1.5)),
        y,
        _mm512_setzero_ps(),
    )
}

/// Transposes 16 rows of 16 floats in registers.
#[inline]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq,avx2,fma")]
pub(super) fn transpose16(r: &mut [__m512; 16]) {
    let mut t = [_mm512_setzero_ps(); 16];
    for i in 0..8 {
        t[2 * i] = _mm512_unpacklo_ps(r[2 * i], r[2 * i + 1]);
        t[2 * i + 1] = _mm512_unpackhi_ps(r[2 * i], r[2 * i + 1]);
    }
    let pd = _mm512_castps_pd;
    let ps = _mm512_castpd_ps;
    let mut s = [_mm512_setzero_ps(); 16];
    for i in 0..4 {
        s[4 * i] = ps(_mm512_unpacklo_pd(pd(t[4 * i]), pd(t[4 * i + 2])));
        s[4 * i + 1] = ps(_mm512_unpackhi_pd(pd(t[4 * i]), pd(t[4 * i + 2])));
        s[4 * i + 2] = ps(_mm512_unpacklo_pd(pd(t[4 * i + 1]), pd(t[4 * i + 3])));
        s[4 * i + 3] = ps(_mm512_unpackhi_pd(pd(t[4 * i + 1]), pd(t[4 * i + 3])));
    }
    // s[4i + j], 128-bit lane q: column 4q + j of rows 4i..4i+4. A 4 x 4 transpose of
    // lanes for each j.
    for j in 0..4 {
        let u0 = _mm512_shuffle_f32x4::<0x44>(s[j], s[4 + j]);
        let u1 = _mm512_shuffle_f32x4::<0xEE>(s[j], s[4 + j]);
        let u2 = _mm512_shuffle_f32x4::<0x44>(s[8 + j], s[12 + j]);
        let u3 = _mm512_shuffle_f32x4::<0xEE>(s[8 + j], s[12 + j]);
        r[j] = _mm512_shuffle_f32x4::<0x88>(u0, u2);
        r[4 + j] = _mm512_shuffle_f32x4::<0xDD>(u0, u2);
        r[8 + j] = _mm512_shuffle_f32x4::<0x88>(u1, u3);
        r[12 + j] = _mm512_shuffle_f32x4::<0xDD>(u1, u3);
    }
}

/// `TILE` rows of `16 vecs` floats (stride `stride`) as bf16 rows (`ik` each, zero padded)
/// and as texel pairs (`32 vecs` u16 each). With `LAYER`, the rows are a layer's products:
/// `bias` is added first (and the sum written back: the pre-activation the backward pass
/// reads), then hardGELU. With `quant` (scale, offset, integer inputs), the values of the
/// first `integer inputs` columns are rounded to that int8
/// grid first, `(clamp(round(x * scale) + offset) - offset) / scale` (training for int8).
///
/// # Safety
/// The buffers hold those shapes (`bias`, with `LAYER`, `16 vecs` floats); `16 vecs <= ik`.
#[inline]
#[allow(clippy::too_many_arguments)]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq,avx2,fma")]
pub(super) unsafe fn to_rows_and_pairs<const LAYER: bool>(
    src: *mut f32,
    bias: *const f32,
    stride: usize,
    vecs: usize,
    rows: *mut u16,
    ik: usize,
    pairs: *mut u16,
    quant: Option<(f32, f32, usize)>,
) {
    // SAFETY: inside the shapes the caller vouches for.
    unsafe {
        let round_to_grid = |x: __m512, (s, z): (__m512, __m512)| {
            let max = _mm512_set1_ps(ntc_format::INT8_MAX as f32);
            let q = _mm512_add_ps(
                _mm512_roundscale_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(
                    _mm512_mul_ps(x, s),
                ),
                z,
            );
            let q = _mm512_max_ps(
                _mm512_min_ps(q, max),
                _mm512_sub_ps(_mm512_setzero_ps(), max),
            );
            _mm512_div_ps(_mm512_sub_ps(q, z), s)
        };
        let ints = quant.map_or(0, |q| q.2);
        let quant = quant.map(|(s, z, _)| (_mm512_set1_ps(s), _mm512_set1_ps(z)));
        for r in 0..TILE / 2 {
            let (t0, t1) = (2 * r, 2 * r + 1);
            for v in 0..vecs {
                let (p0, p1) = (src.add(t0 * stride + 16 * v), src.add(t1 * stride + 16 * v));
                let mut x0 = _mm512_loadu_ps(p0);
                let mut x1 = _mm512_loadu_ps(p1);
                if LAYER {
                    let b = _mm512_loadu_ps(bias.add(16 * v));
                    x0 = _mm512_add_ps(x0, b);
                    x1 = _mm512_add_ps(x1, b);
                    _mm512_storeu_ps(p0, x0);
                    _mm512_storeu_ps(p1, x1);
                    x0 = gelu(x0);
                    x1 = gelu(x1);
                }
                if let Some(q) = quant {
                    // Columns 16 v.. of the integer inputs: the float ones stay as they are.
                    let lanes = ints.saturating_sub(16 * v).min(16);
                    let mask = ((1u32 << lanes) - 1) as __mmask16;
                    x0 = _mm512_mask_blend_ps(mask, x0, round_to_grid(x0, q));
                    x1 = _mm512_mask_blend_ps(mask, x1, round_to_grid(x1, q));
                }
                _mm256_store_si256(rows.add(t0 * ik + 16 * v).cast(), bf16x16(x0));
                _mm256_store_si256(rows.add(t1 * ik + 16 * v).cast(), bf16x16(x1));
                _mm512_store_si512(pairs.add(r * 32 * vecs + 32 * v).cast(), bf16_pairs(x0, x1));
            }
            for t in [t0, t1] {
                for k in (16 * vecs..ik).step_by(16) {
                    _mm256_store_si256(rows.add(t * ik + k).cast(), _mm256_setzero_si256());
                }
            }
        }
    }
}
