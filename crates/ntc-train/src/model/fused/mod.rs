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

use simd::{bf16x16, gelu_grad, to_rows_and_pairs, transpose16};

use super::{Grads, LossWeights, Model, TILE, TexelTaps, TileWork, TrainPass};
use crate::kernels::amx::{self, Start};
use crate::kernels::padded;

mod simd;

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

    /// The pass's weight and bias gradients added into the caller's, and cleared.
    fn add_gradients(&mut self, grads: &mut Grads) {
        for (l, lb) in self.layers.iter_mut().enumerate() {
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

impl Model {
    /// [`Model::train_pass`] on the matrix units, fused (see the module documentation).
    /// `None` if the layers are not packed for it or wider than 256 (then the caller takes
    /// the product path).
    ///
    /// # Safety
    /// The `Amx` kernel is supported (AVX-512 F/BW/VL and the matrix units).
    #[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq,avx2,fma")]
    pub(super) unsafe fn train_pass_fused(
        &self,
        pass: &TrainPass<'_>,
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
        let TrainPass {
            mip,
            texels,
            target,
            noise,
            train_latents,
            loss,
        } = *pass;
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
        fw.add_gradients(grads);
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
        // SAFETY: as the caller guarantees; shapes as in the module documentation.
        unsafe {
            self.fused_forward(fw, work);
            let sse = self.fused_loss(fw, n, target, loss);
            for l in (0..self.layers.len()).rev() {
                self.fused_backward(fw, l, latents);
            }
            sse
        }
    }

    /// The forward pass of a block: the network input as bf16 rows and texel pairs, then
    /// each layer's product, bias and activation into the next layer's rows and pairs.
    ///
    /// # Safety
    /// As [`Model::fused_block`].
    #[inline]
    #[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq,avx2,fma")]
    unsafe fn fused_forward(&self, fw: &mut FusedWork, work: &TileWork) {
        // SAFETY: as the caller guarantees.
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
            for l in 0..self.layers.len() {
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
        }
    }

    /// The loss gradient of the block's outputs (rows `n..` zero) into the last layer's
    /// `d`; returns the block's summed squared error.
    ///
    /// # Safety
    /// As [`Model::fused_block`], after [`Model::fused_forward`].
    #[inline]
    #[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq,avx2,fma")]
    unsafe fn fused_loss(
        &self,
        fw: &mut FusedWork,
        n: usize,
        target: &[f32],
        loss: LossWeights<'_>,
    ) -> f64 {
        let c = self.channels();
        let mut sse = 0.0f64;
        let lb = fw.layers.last_mut().expect("at least one layer");
        let op = lb.dims.op;
        // SAFETY: the buffers hold `op` (bias) and `TILE x op` (z, d) floats.
        let (bias, z, dy) = unsafe {
            (
                std::slice::from_raw_parts(lb.bias.f32(), op),
                std::slice::from_raw_parts(lb.z.f32(), TILE * op),
                std::slice::from_raw_parts_mut(lb.d.f32(), TILE * op),
            )
        };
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
        sse
    }

    /// Layer `l`'s backward pass: `dZ`, its column sums into the bias gradient, `dW += dZ^T
    /// X`, and the gradient of its input (the previous layer's `d`, or with `latents` the
    /// network input's, `fw.dx`).
    ///
    /// # Safety
    /// As [`Model::fused_block`], after the layers above `l` went back.
    #[inline]
    #[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq,avx2,fma")]
    unsafe fn fused_backward(&self, fw: &mut FusedWork, l: usize, latents: bool) {
        let layer = &self.layers[l];
        let packed = &layer.packed.as_deref().expect("packed").1;
        let (before, after) = fw.layers.split_at_mut(l);
        let lb = &mut after[0];
        let d = lb.dims;
        // SAFETY: as the caller guarantees.
        unsafe {
            let dp = lb.d.f32();
            // dZ = dA * act'(Z), and its column sums.
            d_pre_activation(lb, layer.activation == Activation::HardGelu);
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
                None => return,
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
}

/// `dZ = dA * act'(Z)` in place in `lb.d` (`hidden`: hardGELU, else the identity), its
/// column sums added to the bias gradient, and `dZ` as bf16 rows (zero padded to `ok`).
///
/// # Safety
/// AVX-512 F/BW/VL; `lb`'s buffers sized by [`FusedWork::new`], `op <= 256`.
#[inline]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq,avx2,fma")]
unsafe fn d_pre_activation(lb: &mut LayerBufs, hidden: bool) {
    let d = lb.dims;
    let (dp, zp) = (lb.d.f32(), lb.z.f32().cast_const());
    // SAFETY: inside the buffers' shapes, as the caller guarantees.
    unsafe {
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
                _mm256_store_si256(lb.dz_rows.u16().add(t * d.ok + 16 * v).cast(), bf16x16(g));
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
    }
}
#[cfg(test)]
mod tests;
