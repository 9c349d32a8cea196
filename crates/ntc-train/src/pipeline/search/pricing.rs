//! Prices changes to a trained model by its pooled MSE on a fixed sample of texels of
//! every mip: what each latent channel is worth, and what a resize costs.

use crate::io::load::TextureSetData;
use crate::model::{Grid, Model};
use crate::rng::Rng;

/// A mip's sampled texels, their targets, and each texel's weight in the pooled MSE.
type Sample = (u32, Vec<(u32, u32)>, Vec<f32>, f64);

/// Texels of mip 0 sampled to price the channels (fewer on each coarser mip, in
/// proportion to its area, at least 64).
const COST_TEXELS: u32 = 16384;

/// Prices changes to a model: its pooled MSE on a fixed sample of texels of every mip.
pub(super) struct Pricing {
    /// Per mip: the texels, their targets, and each texel's weight in the pooled MSE.
    samples: Vec<Sample>,
    /// The network's channels per texel.
    channels: usize,
}

impl Pricing {
    /// [`COST_TEXELS`] texels of mip 0 of `data` and fewer of the others, drawn from `seed`.
    pub(super) fn new(model: &Model, data: &TextureSetData, seed: u64) -> Pricing {
        let fit = data.network_view();
        let c = model.channels();
        let mut rng = Rng::stream(seed, 0xC057, 0);
        let area = |m: u32| {
            let (w, h) = model.mip_size(m);
            f64::from(w) * f64::from(h)
        };
        let samples = (0..model.mip_count)
            .map(|m| {
                let (w, h) = model.mip_size(m);
                let n = (COST_TEXELS >> (2 * m).min(31)).max(64).min(w * h);
                let texels: Vec<(u32, u32)> =
                    (0..n).map(|_| (rng.below(w), rng.below(h))).collect();
                let target = &fit.mips[m as usize].data;
                let targets = texels
                    .iter()
                    .flat_map(|&(x, y)| {
                        let at = (y as usize * w as usize + x as usize) * c;
                        target[at..at + c].iter().copied()
                    })
                    .collect();
                (m, texels, targets, area(m) / f64::from(n))
            })
            .collect();
        Pricing {
            samples,
            channels: c,
        }
    }

    /// The pooled MSE of `model` on the sample.
    pub(super) fn mse(&self, model: &Model) -> f64 {
        let c = self.channels;
        let mut work = model.tile_work();
        let mut out = vec![0.0f32; crate::model::TILE * c];
        let (mut sum, mut weight) = (0.0f64, 0.0f64);
        for (m, texels, targets, w) in &self.samples {
            for (t, y) in texels
                .chunks(crate::model::TILE)
                .zip(targets.chunks(crate::model::TILE * c))
            {
                let out = &mut out[..t.len() * c];
                model.forward(*m, t, &mut work, out);
                let e: f64 = out
                    .iter()
                    .zip(y)
                    .map(|(a, b)| f64::from(a - b).powi(2))
                    .sum();
                sum += e * w;
                weight += t.len() as f64 * w;
            }
        }
        sum / weight / c as f64
    }

    /// What each latent channel is worth: the rise of the pooled MSE when the channel is
    /// set to its mean ([`Model::flatten_channel`]).
    pub(super) fn channel_costs(&self, model: &Model) -> Vec<(Grid, u32, f64)> {
        use rayon::prelude::*;
        let base = self.mse(model);
        let candidates: Vec<(Grid, u32)> = [Grid::G0, Grid::G1]
            .into_iter()
            .flat_map(|g| (0..model.grid_channels(g)).map(move |k| (g, k)))
            .collect();
        candidates
            .into_par_iter()
            .map(|(g, k)| {
                let mut m = model.clone();
                m.flatten_channel(g, k);
                (g, k, (self.mse(&m) - base).max(0.0))
            })
            .collect()
    }
}
