//! The model to and from a `.ntc` material: latents rounded to their codes, weights to
//! the stored precision; and back, for the fast batched decode of `eval` and `decompress`.

use ntc_format::{
    Addressing, Architecture, Channel, FeatureLevel, Grid as FileGrid, LatentLayout, Latents,
    Layer, Material, Network, OutputMapping, TextureSet, WeightPrecision, dequantize, quantize,
};

use super::{Dense, Kernel, LatentGrid, Model, ModelLevel, Quant};
use crate::io::load::TextureSetData;

impl Model {
    /// Rounds all latents to their quantization levels.
    pub fn quantize_latents(&mut self) {
        for l in &mut self.levels {
            l.g0.quantize_in_place();
            l.g1.quantize_in_place();
        }
    }

    /// The model as a `.ntc` material's latents and network: weights stored in f16, or in
    /// int8 when its layers were trained for it ([`Model::simulate_int8`]).
    pub fn to_parts(&self) -> (Latents, Network) {
        let grid = |g: &LatentGrid| FileGrid {
            width: g.width,
            height: g.height,
            channels: g.channels,
            bits: g.bits,
            codes: g.values.iter().map(|&v| quantize(v, g.bits)).collect(),
        };
        let latents = Latents {
            layout: LatentLayout::TwoGridPyramid,
            levels: self
                .levels
                .iter()
                .map(|l| FeatureLevel {
                    first_mip: l.first_mip,
                    last_mip: l.last_mip,
                    g0: grid(&l.g0),
                    g1: grid(&l.g1),
                })
                .collect(),
        };
        let int8 = self
            .layers
            .iter()
            .all(|l| matches!(l.quant, Some(Quant::Simulated { .. })));
        let precision = if int8 {
            WeightPrecision::Int8
        } else {
            WeightPrecision::F16
        };
        let network = Network {
            architecture: Architecture::Mlp,
            precision,
            layers: self
                .layers
                .iter()
                .map(|l| {
                    let layer = Layer {
                        inputs: l.inputs as u32,
                        outputs: l.outputs as u32,
                        activation: l.activation,
                        weights: l
                            .weights_unpadded()
                            .iter()
                            .map(|&v| precision.round(v))
                            .collect(),
                        biases: l.b[..l.outputs]
                            .iter()
                            .map(|&v| precision.round(v))
                            .collect(),
                        int8: None,
                    };
                    match l.quant {
                        Some(Quant::Simulated {
                            input_scale,
                            input_offset,
                            float_inputs,
                        }) if int8 => layer.to_int8(input_scale, input_offset, float_inputs as u32),
                        _ => layer,
                    }
                })
                .collect(),
        };
        (latents, network)
    }

    /// The model that decodes `material` (dequantized latents, weights as stored), for the
    /// fast batched decode of `eval` and `decompress`.
    pub fn from_material(material: &Material) -> Model {
        let t = &material.texture_set;
        let grid = |g: &FileGrid| LatentGrid {
            width: g.width,
            height: g.height,
            channels: g.channels,
            bits: g.bits,
            values: g.codes.iter().map(|&c| dequantize(c, g.bits)).collect(),
        };
        let mut model = Model {
            width: t.width,
            height: t.height,
            mip_count: t.mip_count,
            addressing: t.addressing,
            levels: material
                .latents
                .levels
                .iter()
                .map(|l| ModelLevel {
                    first_mip: l.first_mip,
                    last_mip: l.last_mip,
                    g0: grid(&l.g0),
                    g1: grid(&l.g1),
                })
                .collect(),
            layers: material
                .network
                .layers
                .iter()
                .map(|l| {
                    let mut dense = Dense::from_rows(
                        l.inputs as usize,
                        l.outputs as usize,
                        l.activation,
                        &l.weights,
                        &l.biases,
                    );
                    dense.quant = l.int8.as_ref().map(|q| {
                        let mut row_scales = vec![0.0; dense.out_stride()];
                        row_scales[..q.row_scales.len()].copy_from_slice(&q.row_scales);
                        // The float inputs' weights leave the integer product for the
                        // epilogue, which sums them in f32 as the reference does.
                        let (n, f) = (l.inputs as usize, q.float_inputs as usize);
                        let ip = dense.in_stride();
                        let mut float_weights = Vec::with_capacity(l.outputs as usize * f);
                        for o in 0..l.outputs as usize {
                            float_weights.extend_from_slice(&l.weights[o * n + n - f..(o + 1) * n]);
                            dense.w[o * ip + n - f..o * ip + n].fill(0.0);
                        }
                        Quant::Int8 {
                            input_scale: q.input_scale,
                            input_offset: q.input_offset,
                            row_scales,
                            float_inputs: f,
                            float_weights,
                        }
                    });
                    dense
                })
                .collect(),
            mapping: t
                .channels
                .iter()
                .filter(|c| c.derived.is_none())
                .map(|c| c.mapping)
                .collect(),
            derived: t
                .channels
                .iter()
                .filter_map(|c| Some((c.derived?, c.mapping)))
                .collect(),
            // Decoding must match the reference decoder: an FP32 kernel, never a bf16 one.
            kernel: Kernel::detect().exact(),
            rounded_reads: false,
        };
        model.sync_transposed();
        model
    }
}

/// Packs a trained model and the texture set it was trained on as a `.ntc` material
/// (latents rounded to their codes, weights to f16).
pub fn material_from_model(
    model: &Model,
    data: &TextureSetData,
    metadata: Vec<(String, String)>,
) -> Material {
    let (latents, network) = model.to_parts();
    Material {
        texture_set: texture_set_of(data, model.mip_count, model.addressing),
        latents,
        network,
        metadata,
    }
}

/// The `TSET` of a material made from `data`: its size, channels and sources, `mip_count`
/// mips, `addressing`.
pub fn texture_set_of(data: &TextureSetData, mip_count: u32, addressing: Addressing) -> TextureSet {
    TextureSet {
        width: data.width,
        height: data.height,
        mip_count,
        addressing,
        channels: data
            .channels
            .iter()
            .map(|c| Channel {
                name: c.name.clone(),
                semantic: c.semantic,
                color_space: c.color_space,
                source: Some(c.source as u8),
                component: c.component,
                // The network learns stored values (identity); a derived normal z is a
                // unit-vector component, stored as normals are.
                mapping: match c.derived {
                    None => OutputMapping::default(),
                    Some(_) => OutputMapping {
                        scale: 0.5,
                        offset: 0.5,
                    },
                },
                derived: c.derived,
            })
            .collect(),
        sources: data.sources.clone(),
    }
}
