//! One training pass over a tile: forward, the squared-error gradient, and the manual
//! backward pass into the layers' weight and bias gradients and, when the latents train,
//! the level's latent gradients (the bilinear weights of G1, the four G0 cells).

use ntc_format::Activation;

use super::gather::prefetch;
use super::{Grads, Model, TILE, TexelTaps, TileWork, TrainPass};
use crate::kernels::{Init, Product, padded, product};

#[inline(always)]
fn activation_grad(act: Activation, z: f32) -> f32 {
    match act {
        Activation::HardGelu => {
            let mid = (2.0 * z + 1.5) / 3.0;
            let d = if z > 1.5 { 1.0 } else { mid };
            if z < -1.5 { 0.0 } else { d }
        }
        _ => 1.0,
    }
}

impl Model {
    /// Backpropagates the output gradient already in `work.grads[last]` through the first
    /// `n` rows, accumulating into `grads`; with `level`, scatters the input gradient into
    /// that level's latent gradients.
    #[inline(always)]
    pub(super) fn backward_tile(
        &self,
        n: usize,
        work: &mut TileWork,
        grads: &mut Grads,
        level: Option<usize>,
    ) {
        let last = self.layers.len();
        for l in (0..last).rev() {
            let layer = &self.layers[l];
            let no = layer.outputs;
            let (ip, op) = (layer.in_stride(), layer.out_stride());
            let (gb, ga) = work.grads.split_at_mut(l + 1);
            let dz = &mut ga[0];
            let din = &mut gb[l];
            // Columns of dA needed: all of a hidden layer's; of the network's input only the
            // latent ones (the first 4 C0 + C1), and none when the latents are not trained.
            let din_cols = match (l, level) {
                (0, None) => None,
                (0, Some(j)) => {
                    let lv = &self.levels[j];
                    Some(padded(4 * lv.g0.channels as usize + lv.g1.channels as usize).min(ip))
                }
                _ => Some(ip),
            };
            let input = &work.acts[l];
            // dZ = dA * act'(Z), in place.
            if layer.activation == Activation::HardGelu {
                for (d, &zv) in dz[..n * op].iter_mut().zip(&work.zs[l][..n * op]) {
                    *d *= activation_grad(Activation::HardGelu, zv);
                }
            }
            let (dw, db) = (&mut grads.w[l], &mut grads.b[l]);
            for t in 0..n {
                for (b, &g) in db.iter_mut().zip(&dz[t * op..t * op + no]) {
                    *b += g;
                }
            }
            // dW += dZ^T A
            product(
                self.kernel,
                &mut Product {
                    a: dz,
                    a_row: 1,
                    a_k: op,
                    w: input,
                    w_row: ip,
                    out: dw,
                    out_row: ip,
                    rows: no,
                    cols: ip,
                    depth: n,
                    init: Init::Accumulate,
                    packed_w: None,
                },
            );
            // dA = dZ W
            if let Some(cols) = din_cols {
                product(
                    self.kernel,
                    &mut Product {
                        a: dz,
                        a_row: op,
                        a_k: 1,
                        w: &layer.w,
                        w_row: ip,
                        out: din,
                        out_row: ip,
                        rows: n,
                        cols,
                        depth: no,
                        init: Init::Zero,
                        packed_w: layer.packed.as_deref().map(|p| &p.1),
                    },
                );
            }
        }
        if let Some(j) = level {
            let kp = padded(self.input_len());
            self.scatter_latents(j, n, &work.grads[0], kp, work, grads);
        }
    }

    /// Adds the input gradient `d` (rows of `stride`, the first `4 C0 + C1` columns the
    /// latent ones) of the first `n` texels of the tile into level `j`'s latent gradients:
    /// each G0 cell its slice, each G1 corner its bilinear share.
    #[inline(always)]
    pub(super) fn scatter_latents(
        &self,
        j: usize,
        n: usize,
        d: &[f32],
        stride: usize,
        work: &TileWork,
        grads: &mut Grads,
    ) {
        let lv = &self.levels[j];
        let (c0, c1) = (lv.g0.channels as usize, lv.g1.channels as usize);
        let (g0, g1) = (&mut grads.g0[j], &mut grads.g1[j]);
        g0.ensure(&lv.g0);
        g1.ensure(&lv.g1);
        for t in 0..n {
            let d = &d[t * stride..t * stride + 4 * c0 + c1];
            let taps = &work.taps[t];
            for (corner, &base) in taps.g0.iter().enumerate() {
                g0.touch(base / c0);
                let dst = &mut g0.values[base..base + c0];
                for (g, &v) in dst.iter_mut().zip(&d[corner * c0..(corner + 1) * c0]) {
                    *g += v;
                }
            }
            let [fx, fy] = taps.g1_frac;
            let weights = [
                (1.0 - fx) * (1.0 - fy),
                fx * (1.0 - fy),
                (1.0 - fx) * fy,
                fx * fy,
            ];
            for (&base, &wgt) in taps.g1.iter().zip(&weights) {
                g1.touch(base / c1);
                let dst = &mut g1.values[base..base + c1];
                for (g, &v) in dst.iter_mut().zip(&d[4 * c0..4 * c0 + c1]) {
                    *g += wgt * v;
                }
            }
        }
    }

    /// Asks for the latent-gradient lines of `taps` (texels about to scatter), so they
    /// arrive while the layers run.
    #[inline(always)]
    pub(super) fn prefetch_latent_grads(&self, j: usize, taps: &[TexelTaps], grads: &mut Grads) {
        let lv = &self.levels[j];
        let (c0, c1) = (lv.g0.channels as usize, lv.g1.channels as usize);
        let (g0, g1) = (&mut grads.g0[j], &mut grads.g1[j]);
        g0.ensure(&lv.g0);
        g1.ensure(&lv.g1);
        for taps in taps {
            for &b in &taps.g0 {
                prefetch(&g0.values[b..b + c0], true);
            }
            for &b in &taps.g1 {
                prefetch(&g1.values[b..b + c1], true);
            }
        }
    }

    #[inline(always)]
    pub(super) fn train_pass_impl(
        &self,
        pass: &TrainPass<'_>,
        work: &mut TileWork,
        grads: &mut Grads,
    ) -> f64 {
        let TrainPass {
            mip,
            texels,
            target,
            noise,
            train_latents,
            loss,
        } = *pass;
        let c = self.channels();
        let last = self.layers.len();
        let level = train_latents.then(|| self.level_of(mip));
        let mut sse = 0.0f64;
        for (i, chunk) in texels.chunks(TILE).enumerate() {
            let n = chunk.len();
            let noise = noise.map(|r| &r[i * TILE..i * TILE + n]);
            self.gather(mip, chunk, noise, work);
            if let Some(j) = level {
                // The latent gradients this tile will scatter into, fetched while the
                // layers run.
                self.prefetch_latent_grads(j, &work.taps[..n], grads);
            }
            self.forward_tile(n, work);
            let y = &work.acts[last];
            let tgt = &target[i * TILE * c..(i * TILE + n) * c];
            let dy = &mut work.grads[last];
            let op = padded(c);
            for t in 0..n {
                let scale = loss.of(i * TILE + t);
                let rows = dy[t * op..t * op + c]
                    .iter_mut()
                    .zip(&y[t * op..t * op + c])
                    .zip(&tgt[t * c..(t + 1) * c]);
                for ((d, &yv), &tv) in rows {
                    let e = yv - tv;
                    sse += f64::from(e * e);
                    *d = 2.0 * e * scale;
                }
            }
            self.backward_tile(n, work, grads, level);
        }
        sse
    }
}
