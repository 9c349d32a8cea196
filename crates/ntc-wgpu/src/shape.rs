//! The network shape a decoding shader is specialised for.

use ntc_format::{Activation, MAX_GPU_LAYERS, Material};

use crate::error::{Error, Result};

/// One layer of a [`NetworkShape`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) struct LayerShape {
    /// Inputs.
    pub inputs: u32,
    /// Outputs.
    pub outputs: u32,
    /// Whether hardGELU follows (otherwise none).
    pub hard_gelu: bool,
    /// int8 layers: the last inputs that stay f32 (0 otherwise).
    pub float_inputs: u32,
}

/// Everything about a material that its decoding shader is compiled for: grid channel
/// counts, the channel count and the layers. Materials trained with the same profile and the
/// same channel count share a shape, and so share shaders and pipelines: key an engine's
/// pipeline cache on it.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct NetworkShape {
    /// Channels of every level's G0 grid.
    pub(crate) g0_channels: u32,
    /// Channels of every level's G1 grid.
    pub(crate) g1_channels: u32,
    /// Texture channels (network outputs).
    pub(crate) channels: u32,
    /// The layers, input first.
    pub(crate) layers: Vec<LayerShape>,
}

/// Where one layer's weights and biases sit in the weight buffer, in `vec4` units.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct LayerPlacement {
    pub in4: u32,
    pub out4: u32,
    pub weights: u32,
    pub biases: u32,
}

/// Where one int8 layer sits in the weight buffer, in `vec4<u32>` units
/// (`shaders/ntc_mlp_int8.wgsl`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Int8Placement {
    pub in16: u32,
    pub out4: u32,
    pub weights: u32,
    pub scales: u32,
}

impl NetworkShape {
    /// The shape of `material`'s network.
    ///
    /// # Errors
    /// [`Error::Unsupported`] if the material exceeds the GPU decoder's limits
    /// ([`ntc_format::check_gpu_limits`]: layers, layer width, feature levels) or has an
    /// activation the shader does not know.
    pub fn of(material: &Material) -> Result<Self> {
        ntc_format::check_gpu_limits(material).map_err(|e| Error::Unsupported(e.to_string()))?;
        let levels = &material.latents.levels;
        let layers = &material.network.layers;
        if layers.is_empty() {
            return Err(Error::Unsupported(format!(
                "{} network layers (1..={MAX_GPU_LAYERS})",
                layers.len()
            )));
        }
        let mut shapes = Vec::with_capacity(layers.len());
        for (i, l) in layers.iter().enumerate() {
            let hard_gelu = match l.activation {
                Activation::Identity => false,
                Activation::HardGelu => true,
                other => {
                    return Err(Error::Unsupported(format!(
                        "activation {other:?} of layer {i}"
                    )));
                }
            };
            shapes.push(LayerShape {
                inputs: l.inputs,
                outputs: l.outputs,
                hard_gelu,
                float_inputs: l.int8.as_ref().map_or(0, |q| q.float_inputs),
            });
        }
        Ok(NetworkShape {
            g0_channels: levels[0].g0.channels,
            g1_channels: levels[0].g1.channels,
            channels: material.texture_set.channels.len() as u32,
            layers: shapes,
        })
    }

    /// Texture channels: the network's outputs, `NTC_CHANNELS` in the library.
    pub fn channels(&self) -> u32 {
        self.channels
    }

    /// Network inputs: `4*C0 + C1 + 13`.
    pub fn inputs(&self) -> u32 {
        ntc_format::input_len(self.g0_channels, self.g1_channels)
    }

    /// `vec4`s of the widest activation vector.
    pub(crate) fn max4(&self) -> u32 {
        self.layers
            .iter()
            .map(|l| l.inputs.max(l.outputs))
            .chain(std::iter::once(self.channels))
            .max()
            .unwrap_or(1)
            .div_ceil(4)
    }

    /// Placement of every layer in the weight buffer, and the buffer's length in `vec4`s.
    ///
    /// Layer `l` stores `4 * out4` rows of `in4` vec4s (inputs zero-padded to a multiple of 4,
    /// rows zero-padded to a multiple of 4), then `out4` vec4s of biases.
    pub(crate) fn placements(&self) -> (Vec<LayerPlacement>, u32) {
        let mut at = 0;
        let mut out = Vec::with_capacity(self.layers.len());
        for l in &self.layers {
            let in4 = l.inputs.div_ceil(4);
            let out4 = l.outputs.div_ceil(4);
            let weights = at;
            let biases = weights + 4 * out4 * in4;
            at = biases + out4;
            out.push(LayerPlacement {
                in4,
                out4,
                weights,
                biases,
            });
        }
        (out, at)
    }

    /// Placement of every int8 layer in the weight buffer, and its length in `vec4<u32>`s:
    /// `4 * out4` rows of `in16` vec4s (16 weights each), then `3 * out4 + 1` vec4s of row
    /// scales, biases, corrections and the input scale and offset, then `out4 x float_inputs`
    /// vec4s of the float inputs' weights (four outputs each).
    pub(crate) fn int8_placements(&self) -> (Vec<Int8Placement>, u32) {
        let mut at = 0;
        let mut out = Vec::with_capacity(self.layers.len());
        for l in &self.layers {
            let in16 = l.inputs.div_ceil(16);
            let out4 = l.outputs.div_ceil(4);
            let weights = at;
            let scales = weights + 4 * out4 * in16;
            at = scales + 3 * out4 + 1 + out4 * l.float_inputs;
            out.push(Int8Placement {
                in16,
                out4,
                weights,
                scales,
            });
        }
        (out, at)
    }

    /// Multiply-adds per decoded texel (the network only, unpadded).
    pub fn macs_per_texel(&self) -> u64 {
        self.layers
            .iter()
            .map(|l| u64::from(l.inputs) * u64::from(l.outputs))
            .sum()
    }
}
