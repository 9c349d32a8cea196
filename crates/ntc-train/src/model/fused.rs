//! The training pass fused around the matrix units (the `Amx` kernel): each block of
//! [`TILE`] texels goes gather -> layers -> loss -> backward -> latent scatter while its
//! activations stay in this thread's cache, in the layouts the tiles read, so no product
//! packs or copies its operands.
//!
//! Per layer `l` (inputs `I`, outputs `O`; `Ip`, `Op` padded to 16, `Ik`, `Ok` to 32):
//! - forward: `Z = X W^T` with `X` as bf16 rows (`TILE x Ik`) and `W^T` the layer's
//!   packed VNNI weights (tiles start at zero); the pass that adds the bias and applies the
//!   activation writes the next layer's bf16 rows and, for the
//!   weight gradient, the same values as *texel pairs* (`TILE/2` rows of `(x[2t][i],
//!   x[2t+1][i])`, the B layout whose reduction runs over texels);
//! - backward: `dZ = dA * act'(Z)` in f32, its column sums the bias gradient, then `dZ` as
//!   bf16 rows (for `dA_prev = dZ W`, on the packed `W`) and transposed (`Op x TILE`, by
//!   16 x 16 register transposes, for `dW += dZ^T X` over the texel pairs).
//!
//! The weight gradient accumulates in an aligned per-thread block over the whole pass and
//! is added to the caller's [`Grads`] once at its end. What it computes is the product path's
//! gradient (`backward.rs`) with every product's operands rounded to bf16, as there; the
//! trainer tests hold both to the scalar path.

use std::arch::x86_64::*;

use ntc_format::Activation;

use super::{Grads, LossWeights, Model, TILE, TexelTaps, TileWork};
use crate::kernels::amx::{self, Start};
use crate::kernels::padded;
use crate::rng::Rng;

/// A 64-byte aligned unit of the buffers.
#[derive(Clone, Copy)]
#[repr(C, align(64))]
struct Line([u8; 64]);

/// A zeroed, 64-byte aligned buffer of `bytes`.
#[derive(Clone)]
struct Buf(Vec<Line>);

impl Buf {
    fn new(bytes: usize) -> Buf {
        Buf(vec![Line([0; 64]); bytes.div_ceil(64).max(1)])
    }

    fn f32(&mut self) -> *mut f32 {
        self.0.as_mut_ptr().cast()
    }

    fn u16(&mut self) -> *mut u16 {
        self.0.as_mut_ptr().cast()
    }

    fn floats(&mut self) -> &mut [f32] {
        let n = self.0.len() * 16;
        // SAFETY: the lines are plain bytes, any bit pattern is an f32, and the length is
        // the buffer's.
        unsafe { std::slice::from_raw_parts_mut(self.f32(), n) }
    }
}

/// The padded sizes of one layer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Dims {
    inputs: usize,
    outputs: usize,
    /// Inputs padded to 16 (the weights' row stride).
    ip: usize,
    /// Outputs padded to 16.
    op: usize,
    /// Inputs padded to 32 (the reduction of the forward product).
    ik: usize,
    /// Outputs padded to 32 (the reduction of the input-gradient product).
    ok: usize,
}

impl Dims {
    fn of(inputs: usize, outputs: usize) -> Dims {
        Dims {
            inputs,
            outputs,
            ip: padded(inputs),
            op: padded(outputs),
            ik: inputs.div_ceil(32) * 32,
            ok: outputs.div_ceil(32) * 32,
        }
    }
}

/// One layer's buffers.
#[derive(Clone)]
struct LayerBufs {
    dims: Dims,
    /// The layer's input as bf16 rows, `TILE x ik`.
    x_rows: Buf,
    /// The layer's input as texel pairs, `TILE/2 x 2 ip`.
    x_pairs: Buf,
    /// Pre-activations, `TILE x op` f32.
    z: Buf,
    /// Gradient of the output, then of the pre-activation, `TILE x op` f32.
    d: Buf,
    /// `dZ` as bf16 rows, `TILE x ok`.
    dz_rows: Buf,
    /// `dZ` transposed, `op x TILE` bf16.
    dz_t: Buf,
    /// The bias, aligned, `op`.
    bias: Buf,
    /// Weight gradient of the pass, `op x ip` f32.
    dw: Buf,
    /// Bias gradient of the pass, `op`.
    db: Vec<f32>,
}

/// Per-thread buffers of the fused pass.
#[derive(Clone)]
pub(crate) struct FusedWork {
    layers: Vec<LayerBufs>,
    /// Gradient of the network input, `TILE x ip` of the first layer, f32.
    dx: Buf,
    /// Where the next tile's texels read (located a tile ahead).
    taps_next: Vec<TexelTaps>,
}

impl std::fmt::Debug for FusedWork {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let dims: Vec<Dims> = self.layers.iter().map(|l| l.dims).collect();
        f.debug_struct("FusedWork").field("layers", &dims).finish()
    }
}

impl FusedWork {
    pub(crate) fn new(model: &Model) -> FusedWork {
        let layers = model
            .layers
            .iter()
            .map(|l| {
                let d = Dims::of(l.inputs, l.outputs);
                LayerBufs {
                    dims: d,
                    x_rows: Buf::new(TILE * d.ik * 2),
                    x_pairs: Buf::new(TILE * d.ip * 2),
                    z: Buf::new(TILE * d.op * 4),
                    d: Buf::new(TILE * d.op * 4),
                    dz_rows: Buf::new(TILE * d.ok * 2),
                    dz_t: Buf::new(d.op * TILE * 2),
                    bias: Buf::new(d.op * 4),
                    dw: Buf::new(d.op * d.ip * 4),
                    db: vec![0.0; d.op],
                }
            })
            .collect();
        FusedWork {
            layers,
            dx: Buf::new(TILE * padded(model.input_len()) * 4),
            taps_next: vec![TexelTaps::default(); TILE],
        }
    }

    fn fits(&self, model: &Model) -> bool {
        self.layers.len() == model.layers.len()
            && self
                .layers
                .iter()
                .zip(&model.layers)
                .all(|(b, l)| b.dims == Dims::of(l.inputs, l.outputs))
    }
}

/// The bits of `v` rounded to bf16 (nearest even) in the upper half of each lane.
#[inline]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq,avx2,fma")]
fn round_bits(v: __m512) -> __m512i {
    let b = _mm512_castps_si512(v);
    let lsb = _mm512_and_si512(_mm512_srli_epi32::<16>(b), _mm512_set1_epi32(1));
    _mm512_add_epi32(b, _mm512_add_epi32(lsb, _mm512_set1_epi32(0x7fff)))
}

/// 16 floats as 16 bf16.
#[inline]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq,avx2,fma")]
fn bf16x16(v: __m512) -> __m256i {
    _mm512_cvtepi32_epi16(_mm512_srli_epi32::<16>(round_bits(v)))
}

/// Two rows' 16 floats as 16 bf16 pairs `(lo[i], hi[i])`.
#[inline]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq,avx2,fma")]
fn bf16_pairs(lo: __m512, hi: __m512) -> __m512i {
    _mm512_or_si512(
        _mm512_srli_epi32::<16>(round_bits(lo)),
        _mm512_and_si512(round_bits(hi), _mm512_set1_epi32(0xffff_0000u32 as i32)),
    )
}

/// hardGELU (with a multiply by 1/3 where the decoder divides: training rounds to bf16).
#[inline]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq,avx2,fma")]
fn gelu(x: __m512) -> __m512 {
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
fn gelu_grad(z: __m512) -> __m512 {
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
pub(crate) fn transpose16(r: &mut [__m512; 16]) {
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
unsafe fn to_rows_and_pairs<const LAYER: bool>(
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

impl Model {
    /// [`Model::train_pass`] on the matrix units, fused (see the module documentation).
    /// `None` if the layers are not packed for it or wider than 256 (then the caller takes
    /// the product path).
    ///
    /// # Safety
    /// The `Amx` kernel is supported (AVX-512 F/BW/VL and the matrix units).
    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq,avx2,fma")]
    pub(super) unsafe fn train_pass_fused(
        &self,
        mip: u32,
        texels: &[(u32, u32)],
        target: &[f32],
        noise: Option<&[Rng]>,
        train_latents: bool,
        loss: LossWeights<'_>,
        work: &mut TileWork,
        grads: &mut Grads,
    ) -> Option<f64> {
        // The column sums of `dZ` keep 16 vectors in registers: layers up to 256 wide (the
        // format's GPU limit, which every profile and checked shape respects). A decoding model
        // (int8 weights) never trains.
        if self.layers.iter().any(|l| {
            l.packed.is_none()
                || l.out_stride() > 256
                || matches!(l.quant, Some(super::Quant::Int8 { .. }))
        }) {
            return None;
        }
        let mut fw = match work.fused.take() {
            Some(f) if f.fits(self) => f,
            _ => Box::new(FusedWork::new(self)),
        };
        let c = self.channels();
        let level = train_latents.then(|| self.level_of(mip));
        let kp = padded(self.input_len());
        for (lb, layer) in fw.layers.iter_mut().zip(&self.layers) {
            lb.bias.floats()[..lb.dims.op].copy_from_slice(&layer.b[..lb.dims.op]);
        }
        let mut sse = 0.0f64;
        // SAFETY: AMX is usable (the caller's promise); every buffer below was sized by
        // `FusedWork::new` for these layers (`fits`), and every product's shapes are the
        // layers' padded ones.
        unsafe {
            amx::configure();
            // Software pipelined by one tile: while tile `i` runs, the latent cells and
            // gradients of tile `i + 1` are located and requested.
            let block = |i: usize| texels.get(i * TILE..texels.len().min((i + 1) * TILE));
            if let Some(first) = block(0).filter(|b| !b.is_empty()) {
                self.locate(mip, first, &mut work.taps);
                if let Some(j) = level {
                    self.prefetch_latent_grads(j, &work.taps[..first.len()], grads);
                }
            }
            for (i, chunk) in texels.chunks(TILE).enumerate() {
                let n = chunk.len();
                if let Some(next) = block(i + 1).filter(|b| !b.is_empty()) {
                    self.locate(mip, next, &mut fw.taps_next);
                    if let Some(j) = level {
                        self.prefetch_latent_grads(j, &fw.taps_next[..next.len()], grads);
                    }
                }
                let noise = noise.map(|r| &r[i * TILE..i * TILE + n]);
                self.gather_located(mip, chunk, noise, work);
                if n < TILE {
                    work.acts[0][n * kp..TILE * kp].fill(0.0);
                }
                let tgt = &target[i * TILE * c..(i * TILE + n) * c];
                let block_loss = loss.block(i * TILE, n);
                sse += self.fused_block(&mut fw, work, n, tgt, block_loss, level.is_some());
                if let Some(j) = level {
                    let d = &fw.dx.floats()[..TILE * kp];
                    self.scatter_latents(j, n, d, kp, work, grads);
                }
                std::mem::swap(&mut work.taps, &mut fw.taps_next);
            }
            amx::release();
        }
        // The pass's weight and bias gradients into the caller's.
        for (l, lb) in fw.layers.iter_mut().enumerate() {
            let Dims { outputs, ip, .. } = lb.dims;
            let dw = lb.dw.floats();
            for (g, d) in grads.w[l].iter_mut().zip(&mut dw[..outputs * ip]) {
                *g += *d;
                *d = 0.0;
            }
            for (g, d) in grads.b[l].iter_mut().zip(&mut lb.db) {
                *g += *d;
                *d = 0.0;
            }
        }
        work.fused = Some(fw);
        Some(sse)
    }

    /// One block: the gathered inputs in `work.acts[0]` (rows `n..` zero) through the
    /// layers and back; leaves the input gradient in `fw.dx` when `latents`.
    ///
    /// # Safety
    /// As [`Model::train_pass_fused`], after `amx::configure`.
    #[inline]
    #[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq,avx2,fma")]
    unsafe fn fused_block(
        &self,
        fw: &mut FusedWork,
        work: &TileWork,
        n: usize,
        target: &[f32],
        loss: LossWeights<'_>,
        latents: bool,
    ) -> f64 {
        let c = self.channels();
        let count = self.layers.len();
        let mut sse = 0.0f64;
        // SAFETY: as the caller guarantees; shapes as in the module documentation.
        unsafe {
            // The network input as bf16 rows and texel pairs.
            {
                let l0 = &mut fw.layers[0];
                let d = l0.dims;
                to_rows_and_pairs::<false>(
                    work.acts[0].as_ptr().cast_mut(),
                    std::ptr::null(),
                    d.ip,
                    d.ip / 16,
                    l0.x_rows.u16(),
                    d.ik,
                    l0.x_pairs.u16(),
                    self.layers[0].simulated_int8(),
                );
            }
            // Forward.
            for l in 0..count {
                let packed = &self.layers[l].packed.as_deref().expect("packed").0;
                let (before, after) = fw.layers.split_at_mut(l + 1);
                let lb = &mut before[l];
                let d = lb.dims;
                debug_assert_eq!(packed.pairs() * 2, d.ik);
                amx::gemm(
                    Start::Zero,
                    lb.z.f32(),
                    4 * d.op,
                    lb.x_rows.u16(),
                    2 * d.ik,
                    packed.ptr(),
                    packed.row_bytes(),
                    TILE / 16,
                    d.op / 16,
                    d.ik / 32,
                );
                if let Some(next) = after.first_mut() {
                    let nd = next.dims;
                    debug_assert_eq!(nd.ip, d.op);
                    to_rows_and_pairs::<true>(
                        lb.z.f32(),
                        lb.bias.f32(),
                        d.op,
                        d.op / 16,
                        next.x_rows.u16(),
                        nd.ik,
                        next.x_pairs.u16(),
                        self.layers[l + 1].simulated_int8(),
                    );
                }
            }
            // Loss gradient of the outputs.
            {
                let lb = &mut fw.layers[count - 1];
                let op = lb.dims.op;
                let bias = std::slice::from_raw_parts(lb.bias.f32(), op);
                let z = std::slice::from_raw_parts(lb.z.f32(), TILE * op);
                let dy = std::slice::from_raw_parts_mut(lb.d.f32(), TILE * op);
                dy.fill(0.0);
                for t in 0..n {
                    let scale = loss.of(t);
                    let rows = dy[t * op..t * op + c]
                        .iter_mut()
                        .zip(&z[t * op..t * op + c])
                        .zip(&bias[..c])
                        .zip(&target[t * c..(t + 1) * c]);
                    for (((d, &zv), &b), &tv) in rows {
                        let e = (zv + b) - tv;
                        sse += f64::from(e * e);
                        *d = 2.0 * e * scale;
                    }
                }
            }
            // Backward.
            for l in (0..count).rev() {
                let layer = &self.layers[l];
                let packed = &layer.packed.as_deref().expect("packed").1;
                let (before, after) = fw.layers.split_at_mut(l);
                let lb = &mut after[0];
                let d = lb.dims;
                let (dp, zp) = (lb.d.f32(), lb.z.f32().cast_const());
                // dZ = dA * act'(Z), and its column sums.
                let hidden = layer.activation == Activation::HardGelu;
                let mut sums = [_mm512_setzero_ps(); 16];
                for t in 0..TILE {
                    for (v, sum) in sums.iter_mut().enumerate().take(d.op / 16) {
                        let at = t * d.op + 16 * v;
                        let mut g = _mm512_loadu_ps(dp.add(at));
                        if hidden {
                            g = _mm512_mul_ps(g, gelu_grad(_mm512_loadu_ps(zp.add(at))));
                            _mm512_storeu_ps(dp.add(at), g);
                        }
                        *sum = _mm512_add_ps(*sum, g);
                        _mm256_store_si256(
                            lb.dz_rows.u16().add(t * d.ok + 16 * v).cast(),
                            bf16x16(g),
                        );
                    }
                    for k in (d.op..d.ok).step_by(16) {
                        _mm256_store_si256(
                            lb.dz_rows.u16().add(t * d.ok + k).cast(),
                            _mm256_setzero_si256(),
                        );
                    }
                }
                for (v, sum) in sums.iter().enumerate().take(d.op / 16) {
                    let db = lb.db.as_mut_ptr().add(16 * v);
                    _mm512_storeu_ps(db, _mm512_add_ps(_mm512_loadu_ps(db), *sum));
                }
                // dZ transposed, 16 x 16 blocks.
                for ct in 0..d.op / 16 {
                    for rt in 0..TILE / 16 {
                        let mut r = [_mm512_setzero_ps(); 16];
                        for (k, row) in r.iter_mut().enumerate() {
                            *row = _mm512_loadu_ps(dp.add((rt * 16 + k) * d.op + ct * 16));
                        }
                        transpose16(&mut r);
                        for (k, col) in r.iter().enumerate() {
                            _mm256_store_si256(
                                lb.dz_t.u16().add((ct * 16 + k) * TILE + rt * 16).cast(),
                                bf16x16(*col),
                            );
                        }
                    }
                }
                // dW += dZ^T X, the reduction over texel pairs.
                amx::gemm(
                    Start::Accumulate,
                    lb.dw.f32(),
                    4 * d.ip,
                    lb.dz_t.u16(),
                    2 * TILE,
                    lb.x_pairs.u16(),
                    4 * d.ip,
                    d.op / 16,
                    d.ip / 16,
                    TILE / 32,
                );
                // dA of the layer's input = dZ W.
                let (out, cols) = match before.last_mut() {
                    Some(prev) => (prev.d.f32(), d.ip),
                    None if latents => {
                        let lv = &self.levels[0];
                        let cols = padded(4 * lv.g0.channels as usize + lv.g1.channels as usize);
                        (fw.dx.f32(), cols.min(d.ip))
                    }
                    None => continue,
                };
                debug_assert_eq!(packed.pairs() * 2, d.ok);
                amx::gemm(
                    Start::Zero,
                    out,
                    4 * d.ip,
                    lb.dz_rows.u16(),
                    2 * d.ok,
                    packed.ptr(),
                    packed.row_bytes(),
                    TILE / 16,
                    cols / 16,
                    d.ok / 32,
                );
            }
        }
        sse
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernels::Kernel;
    use crate::profile::Profile;

    /// The fused pass against the product path on the same kernel: both round the same
    /// operands to bf16, so they differ only by f32 summation order and hardGELU's `/ 3` as
    /// `* 1/3`, which can flip an activation's bf16 rounding (2^-8 relative) here and there:
    /// measured up to 1.1e-3 of a tensor's largest value. A wrong layout, stride or padding
    /// is off by the size of the values, so the bound is 1e-2. Shapes
    /// of every profile (inputs 57 to 89: one to three reductions of 32; 9 outputs), a
    /// partial last tile, with noise and latents, at mips of two levels.
    #[test]
    fn fused_pass_matches_the_product_path() {
        if !Kernel::Amx.is_supported() {
            eprintln!("no AMX here: the fused pass is not checked");
            return;
        }
        let data = crate::bench::synthetic_set(64, 48, 9);
        let mut rng = Rng::new(5);
        for profile in Profile::ALL {
            let mut model = crate::train::init_model(&data, &profile.shape(), 3);
            assert!(model.set_kernel(Kernel::Amx));
            for l in &mut model.layers {
                let ip = l.in_stride();
                for o in 0..l.outputs {
                    for i in 0..l.inputs {
                        l.w[o * ip + i] = rng.uniform(-0.3, 0.3);
                    }
                }
            }
            model.sync_transposed();
            for mip in [0u32, 2] {
                let (w, h) = model.mip_size(mip);
                let texels: Vec<(u32, u32)> =
                    (0..150).map(|_| (rng.below(w), rng.below(h))).collect();
                let noise: Vec<Rng> = (0..150).map(|j| Rng::stream(1, 2, j)).collect();
                let m = &data.mips[mip as usize];
                let target: Vec<f32> = texels
                    .iter()
                    .flat_map(|&(x, y)| {
                        let at = (y * m.width + x) as usize * 9;
                        m.data[at..at + 9].to_vec()
                    })
                    .collect();
                let run = |fused: bool| {
                    let mut work = model.tile_work();
                    let mut grads = model.grads();
                    let args = (mip, &texels[..], &target[..], Some(&noise[..]));
                    // SAFETY: AMX (and so AVX-512) is supported, checked above.
                    let sse = unsafe {
                        if fused {
                            model
                                .train_pass_fused(
                                    args.0,
                                    args.1,
                                    args.2,
                                    args.3,
                                    true,
                                    LossWeights::uniform(1.0),
                                    &mut work,
                                    &mut grads,
                                )
                                .expect("packed layers")
                        } else {
                            model.train_pass_avx512(
                                args.0,
                                args.1,
                                args.2,
                                args.3,
                                true,
                                LossWeights::uniform(1.0),
                                &mut work,
                                &mut grads,
                            )
                        }
                    };
                    (sse, grads)
                };
                let ((sse_f, gf), (sse_p, gp)) = (run(true), run(false));
                assert!(((sse_f - sse_p) / sse_p).abs() < 1e-5, "{profile} loss");
                let pairs = gf.w.iter().zip(&gp.w).chain(gf.b.iter().zip(&gp.b)).chain(
                    gf.g0
                        .iter()
                        .zip(&gp.g0)
                        .chain(gf.g1.iter().zip(&gp.g1))
                        .map(|(a, b)| (&a.values, &b.values)),
                );
                for (k, (a, b)) in pairs.enumerate() {
                    assert_eq!(a.len(), b.len());
                    let scale = b.iter().fold(1e-6f32, |m, v| m.max(v.abs()));
                    let worst = a
                        .iter()
                        .zip(b)
                        .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()));
                    assert!(
                        worst <= 1e-2 * scale,
                        "profile {profile} mip {mip} tensor {k}: {worst:e} of {scale:e}"
                    );
                }
            }
        }
    }

    #[test]
    fn transpose_and_bf16_layouts() {
        if !crate::kernels::Kernel::Amx.is_supported() {
            eprintln!("no AMX here: the fused pass's helpers are not checked");
            return;
        }
        let m: Vec<f32> = (0..256).map(|i| i as f32 * 0.37 - 11.0).collect();
        // SAFETY: AVX-512 is present (AMX implies it here).
        unsafe {
            let mut r = [_mm512_setzero_ps(); 16];
            for (k, row) in r.iter_mut().enumerate() {
                *row = _mm512_loadu_ps(m.as_ptr().add(16 * k));
            }
            transpose16(&mut r);
            let mut out = [0.0f32; 256];
            for (k, row) in r.iter().enumerate() {
                _mm512_storeu_ps(out.as_mut_ptr().add(16 * k), *row);
            }
            for i in 0..16 {
                for j in 0..16 {
                    assert_eq!(out[16 * j + i], m[16 * i + j], "({i}, {j})");
                }
            }
            let lo = _mm512_loadu_ps(m.as_ptr());
            let hi = _mm512_loadu_ps(m.as_ptr().add(16));
            let mut pairs = [0u16; 32];
            _mm512_storeu_si512(pairs.as_mut_ptr().cast(), bf16_pairs(lo, hi));
            let mut rows = [0u16; 16];
            _mm256_storeu_si256(rows.as_mut_ptr().cast(), bf16x16(lo));
            for i in 0..16 {
                assert_eq!(pairs[2 * i], crate::kernels::bf16_bits(m[i]));
                assert_eq!(pairs[2 * i + 1], crate::kernels::bf16_bits(m[16 + i]));
                assert_eq!(rows[i], crate::kernels::bf16_bits(m[i]));
            }
        }
    }
}
