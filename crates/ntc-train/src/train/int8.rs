//! Training for int8 weights: when it starts, and the input scales each layer's inputs are
//! rounded with (measured on the model's own activations).

use crate::model::Model;
use crate::rng::Rng;

/// Share of steps, at the end, that train for int8 (`TrainConfig::int8`): the network
/// adapts to its rounded inputs and weights while the latents still train (and through any
/// finetune).
pub(super) const INT8_FRACTION: f32 = 0.2;

pub(super) fn int8_start(steps: u32) -> u32 {
    steps - ((steps as f32 * INT8_FRACTION).ceil() as u32).min(steps)
}

/// Texels per mip (at most) that int8 input scales are measured on.
const CALIBRATION_TEXELS: u32 = 4096;

/// The int8 input scale, offset and float inputs of every layer (`docs/TRAINING.md`): for
/// the network's input, whose values lie in `[-1, 1]`, scale 128 and offset 0
/// (so latent codes of up to 7 bits enter exactly: `k / 2^B * 128` is an integer), with its
/// last input, the LOD, kept f32 (its weights are far larger than the others, and would set
/// every row's step); for a hidden layer,
/// its inputs' range `[lo, hi]` over up to [`CALIBRATION_TEXELS`] random texels of every
/// mip, mapped onto `-127..=127`: scale `254 / (hi - lo)`, offset `-127 - round(lo *
/// scale)`.
pub(super) fn int8_input_scales(model: &Model, seed: u64) -> Vec<(f32, i32, usize)> {
    let mut values = vec![Vec::new(); model.layers.len()];
    let mut work = model.tile_work();
    let mut rng = Rng::stream(seed, u64::MAX, 0x1D8);
    for mip in 0..model.mip_count {
        let (w, h) = model.mip_size(mip);
        let texels: Vec<(u32, u32)> = if w * h <= CALIBRATION_TEXELS {
            (0..h).flat_map(|y| (0..w).map(move |x| (x, y))).collect()
        } else {
            (0..CALIBRATION_TEXELS)
                .map(|_| (rng.below(w), rng.below(h)))
                .collect()
        };
        model.input_values(mip, &texels, &mut work, &mut values);
    }
    let max = ntc_format::INT8_MAX as f32;
    values
        .iter()
        .enumerate()
        .map(|(l, v)| {
            if l == 0 {
                return (128.0, 0, 1);
            }
            let lo = v.iter().copied().fold(f32::INFINITY, f32::min);
            let hi = v.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let span = hi - lo;
            if !(span > 0.0 && span.is_finite()) {
                return (1.0, 0, 0);
            }
            let scale = 2.0 * max / span;
            let offset = (-max - (lo * scale).round()).clamp(-max, max) as i32;
            (scale, offset, 0)
        })
        .collect()
}
