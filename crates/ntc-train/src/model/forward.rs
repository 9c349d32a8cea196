//! The forward pass over a tile (products, then activations), the batched forward of a
//! list of texels, and the decode of a whole mip on all threads.

use ntc_format::Activation;

use super::{Model, TILE, TileWork};
use crate::kernels::{Init, Product, padded, product};

/// hardGELU, written with selects so loops over it vectorise; the same value as
/// `ntc_format::hard_gelu` (same expression).
#[inline(always)]
fn hard_gelu_select(x: f32) -> f32 {
    let mid = x / 3.0 * (x + 1.5);
    let y = if x > 1.5 { x } else { mid };
    if x < -1.5 { 0.0 } else { y }
}

impl Model {
    /// Runs the layers on the first `n` rows of the tile.
    #[inline(always)]
    pub(super) fn forward_tile(&self, n: usize, work: &mut TileWork) {
        for (l, layer) in self.layers.iter().enumerate() {
            let (before, after) = work.acts.split_at_mut(l + 1);
            let input = &before[l];
            let output = &mut after[0];
            let z = &mut work.zs[l];
            let ni = layer.inputs;
            let (ip, op) = (layer.in_stride(), layer.out_stride());
            product(
                self.kernel,
                &mut Product {
                    a: input,
                    a_row: ip,
                    a_k: 1,
                    w: &layer.wt,
                    w_row: op,
                    out: z,
                    out_row: op,
                    rows: n,
                    cols: op,
                    depth: ni,
                    init: Init::Bias(&layer.b),
                    packed_w: layer.packed.as_deref().map(|p| &p.0),
                },
            );
            match layer.activation {
                Activation::HardGelu => {
                    for (o, &zv) in output[..n * op].iter_mut().zip(&z[..n * op]) {
                        *o = hard_gelu_select(zv);
                    }
                }
                act => {
                    for (o, &zv) in output[..n * op].iter_mut().zip(&z[..n * op]) {
                        *o = act.apply(zv);
                    }
                }
            }
        }
    }

    #[inline(always)]
    pub(super) fn forward_impl(
        &self,
        mip: u32,
        texels: &[(u32, u32)],
        work: &mut TileWork,
        out: &mut [f32],
    ) {
        let c = self.channels();
        for (chunk, out) in texels.chunks(TILE).zip(out.chunks_mut(TILE * c)) {
            self.gather(mip, chunk, None, work);
            self.forward_tile(chunk.len(), work);
            let y = &work.acts[self.layers.len()];
            let op = padded(c);
            for (t, o) in out[..chunk.len() * c].chunks_exact_mut(c).enumerate() {
                o.copy_from_slice(&y[t * op..t * op + c]);
            }
        }
    }

    /// Decodes every texel of `mip` (stored values, mapped and clamped), on all threads of
    /// the current rayon pool.
    pub fn decode_mip(&self, mip: u32) -> Vec<f32> {
        use rayon::prelude::*;
        let (w, h) = self.mip_size(mip);
        let c = self.channels();
        let mut out = vec![0.0f32; w as usize * h as usize * c];
        out.par_chunks_mut(w as usize * c)
            .enumerate()
            .for_each_init(
                || (self.tile_work(), Vec::with_capacity(w as usize)),
                |(work, texels), (y, row)| {
                    texels.clear();
                    texels.extend((0..w).map(|x| (x, y as u32)));
                    self.forward(mip, texels, work, row);
                    for texel in row.chunks_exact_mut(c) {
                        for (v, m) in texel.iter_mut().zip(&self.mapping) {
                            *v = m.apply(*v);
                        }
                    }
                },
            );
        out
    }
}
