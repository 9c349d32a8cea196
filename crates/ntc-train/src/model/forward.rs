//! The forward pass over a tile (products, then activations), the batched forward of a
//! list of texels, and the decode of a whole mip on all threads.

use ntc_format::Activation;

use super::{Model, Quant, TILE, TileWork};
use crate::kernels::{Init, Product, padded, product};

/// hardGELU, written with selects so loops over it vectorise; the same value as
/// `ntc_format::hard_gelu` (same expression).
#[inline(always)]
fn hard_gelu_select(x: f32) -> f32 {
    let mid = x / 3.0 * (x + 1.5);
    let y = if x > 1.5 { x } else { mid };
    if x < -1.5 { 0.0 } else { y }
}

/// `ntc_format::quantize_input(x, scale, offset) - offset` as an f32, the value an int8
/// layer's input enters its integer sum with; written with selects so loops over it
/// vectorise (the same value: a NaN gives 0).
#[inline(always)]
fn quantize_input_select(x: f32, input_scale: f32, input_offset: f32) -> f32 {
    let v = (x * input_scale).round_ties_even() + input_offset;
    let max = ntc_format::INT8_MAX as f32;
    let v = if v > max { max } else { v };
    let v = if v < -max { -max } else { v };
    if v.is_nan() { 0.0 } else { v - input_offset }
}

impl Model {
    /// Runs the layers on the first `n` rows of the tile.
    #[inline(always)]
    pub(super) fn forward_tile(&self, n: usize, work: &mut TileWork) {
        for (l, layer) in self.layers.iter().enumerate() {
            let (before, after) = work.acts.split_at_mut(l + 1);
            let input = &mut before[l];
            let output = &mut after[0];
            let z = &mut work.zs[l];
            let ni = layer.inputs;
            let (ip, op) = (layer.in_stride(), layer.out_stride());
            // int8: the inputs on the layer's integer grid, in place (padding stays 0).
            let mut init = Init::Bias(&layer.b);
            // Simulated (quantization-aware training) keeps the rounded inputs in the float
            // domain; the int8 file's layers take the integer codes and no bias up front.
            let grid = match &layer.quant {
                Some(Quant::Int8 {
                    input_scale,
                    input_offset,
                    float_inputs,
                    ..
                }) => {
                    init = Init::Zero;
                    Some((*input_scale, *input_offset, *float_inputs, 1.0))
                }
                Some(Quant::Simulated {
                    input_scale,
                    input_offset,
                    float_inputs,
                }) => Some((*input_scale, *input_offset, *float_inputs, *input_scale)),
                None => None,
            };
            if let Some((s, z, float_inputs, divisor)) = grid {
                let z = z as f32;
                for row in input[..n * ip].chunks_exact_mut(ip) {
                    for x in &mut row[..ni - float_inputs] {
                        *x = quantize_input_select(*x, s, z) / divisor;
                    }
                }
            }
            let input = &*input;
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
                    init,
                    packed_w: layer.packed.as_deref().map(|p| &p.0),
                },
            );
            if let Some(Quant::Int8 {
                row_scales,
                float_inputs,
                float_weights,
                ..
            }) = &layer.quant
            {
                // docs/FORMAT.md §6.4: the float inputs summed onto the bias (fused, inputs
                // ascending), then the exact integer sum times the row's scale plus that.
                let f = *float_inputs;
                for (row, x) in z[..n * op].chunks_exact_mut(op).zip(input.chunks_exact(ip)) {
                    let xf = &x[ni - f..ni];
                    for (o, (v, &s)) in row[..layer.outputs].iter_mut().zip(row_scales).enumerate()
                    {
                        let mut t = layer.b[o];
                        for (w, x) in float_weights[o * f..(o + 1) * f].iter().zip(xf) {
                            t = w.mul_add(*x, t);
                        }
                        *v = *v * s + t;
                    }
                }
            }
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

    /// Every value each layer's inputs take over `texels` of `mip`, appended to `values`
    /// (one list per layer): what int8 input scales are chosen from.
    pub fn input_values(
        &self,
        mip: u32,
        texels: &[(u32, u32)],
        work: &mut TileWork,
        values: &mut [Vec<f32>],
    ) {
        for chunk in texels.chunks(TILE) {
            self.gather(mip, chunk, None, work);
            self.forward_tile(chunk.len(), work);
            for ((values, layer), acts) in values.iter_mut().zip(&self.layers).zip(&work.acts) {
                let ip = layer.in_stride();
                for row in acts[..chunk.len() * ip].chunks_exact(ip) {
                    values.extend_from_slice(&row[..layer.inputs]);
                }
            }
        }
    }

    /// Trains for int8 from now on: each layer's forward pass sees its inputs quantized at
    /// `inputs[l]` (scale, offset, and how many last inputs stay f32) and its weights
    /// rounded per row ([`Quant::Simulated`]).
    pub fn simulate_int8(&mut self, inputs: &[(f32, i32, usize)]) {
        for (l, &(input_scale, input_offset, float_inputs)) in self.layers.iter_mut().zip(inputs) {
            l.quant = Some(Quant::Simulated {
                input_scale,
                input_offset,
                float_inputs: float_inputs.min(l.inputs),
            });
        }
        self.sync_transposed();
    }

    /// Decodes every texel of `mip` (stored values, mapped and clamped, then the derived
    /// channels), on all threads of the current rayon pool.
    pub fn decode_mip(&self, mip: u32) -> Vec<f32> {
        use rayon::prelude::*;
        let (w, h) = self.mip_size(mip);
        let n = self.channels();
        let c = n + self.derived.len();
        let mut out = vec![0.0f32; w as usize * h as usize * c];
        out.par_chunks_mut(w as usize * c)
            .enumerate()
            .for_each_init(
                || {
                    let outputs = vec![0.0f32; if c == n { 0 } else { w as usize * n }];
                    (self.tile_work(), Vec::with_capacity(w as usize), outputs)
                },
                |(work, texels, outputs), (y, row)| {
                    texels.clear();
                    texels.extend((0..w).map(|x| (x, y as u32)));
                    if c == n {
                        self.forward(mip, texels, work, row);
                    } else {
                        self.forward(mip, texels, work, outputs);
                        for (texel, o) in row.chunks_exact_mut(c).zip(outputs.chunks_exact(n)) {
                            texel[..n].copy_from_slice(o);
                        }
                    }
                    for texel in row.chunks_exact_mut(c) {
                        for (v, m) in texel.iter_mut().zip(&self.mapping) {
                            *v = m.apply(*v);
                        }
                        // The same scalar step as the reference decoder (`TextureSet::derive`).
                        for (k, (d, m)) in self.derived.iter().enumerate() {
                            texel[n + k] = m.apply(d.value(texel));
                        }
                    }
                },
            );
        out
    }
}
