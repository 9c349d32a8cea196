//! The model's parameters: latent grids with continuous values, the f32 layers (rows
//! padded for the kernels), and the [`Model`] that holds them with its shape.

use ntc_format::{Activation, Addressing, OutputMapping, dequantize, quantize};

use crate::kernels::{Kernel, PackedW, padded};

/// A latent grid with continuous values during training.
#[derive(Clone, Debug, PartialEq)]
pub struct LatentGrid {
    /// Cells across.
    pub width: u32,
    /// Cells down.
    pub height: u32,
    /// Values per cell.
    pub channels: u32,
    /// Quantization bits.
    pub bits: u8,
    /// `width * height * channels` values, cell-major as in the file.
    pub values: Vec<f32>,
}

impl LatentGrid {
    /// Quantization step `1 / 2^bits`.
    pub fn step(&self) -> f32 {
        1.0 / (1u32 << self.bits) as f32
    }

    /// Cells (`width * height`).
    pub fn cells(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// The training clamp range `[-(N-1)/2 Q, N/2 Q]`.
    pub fn range(&self) -> (f32, f32) {
        let n = (1u32 << self.bits) as f32;
        (-(n - 1.0) / 2.0 / n, 0.5)
    }

    /// Rounds every value to its quantization level (the values the file will store).
    pub fn quantize_in_place(&mut self) {
        let bits = self.bits;
        for v in &mut self.values {
            *v = dequantize(quantize(*v, bits), bits);
        }
    }
}

/// A feature level of the model.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelLevel {
    /// First mip predicted.
    pub first_mip: u32,
    /// Last mip predicted.
    pub last_mip: u32,
    /// High-resolution grid.
    pub g0: LatentGrid,
    /// Low-resolution grid.
    pub g1: LatentGrid,
}

impl ModelLevel {
    /// The level's latent values, G0's and G1's together (what the spacing of its latent
    /// updates and the choice of its start are measured against).
    pub fn latent_count(&self) -> usize {
        self.g0.values.len() + self.g1.values.len()
    }
}

/// A fully connected layer in f32, stored with rows padded to a multiple of 16 floats
/// (padding is zero and stays zero: it has no gradient).
#[derive(Clone, Debug, PartialEq)]
pub struct Dense {
    /// Inputs.
    pub inputs: usize,
    /// Outputs.
    pub outputs: usize,
    /// Activation.
    pub activation: Activation,
    /// Weights, `outputs x padded(inputs)`: weight `(o, i)` at `o * padded(inputs) + i`.
    pub w: Vec<f32>,
    /// Biases, `padded(outputs)`.
    pub b: Vec<f32>,
    /// Weights transposed for the forward pass, `inputs x padded(outputs)`; rebuilt by
    /// [`Model::sync_transposed`].
    pub wt: Vec<f32>,
    /// `wt` and `w` packed for the bf16 kernels (empty for the others); rebuilt by
    /// [`Model::sync_transposed`].
    pub packed: Option<Box<(PackedW, PackedW)>>,
    /// int8 quantization of the layer, if any.
    pub quant: Option<Quant>,
}

/// How a layer is quantized to int8 (`docs/FORMAT.md` §6.4).
#[derive(Clone, Debug, PartialEq)]
pub enum Quant {
    /// Decoding an int8 material, exactly as the reference decoder does: `w` holds the
    /// integer weights, the inputs are quantized to integers ([`ntc_format::quantize_input`], less
    /// the offset) in place, the product starts from zero (exact: every partial sum is an integer below
    /// 2^24) and `out = act(sum * row_scales[o] + b[o])`.
    Int8 {
        /// The layer's input scale.
        input_scale: f32,
        /// The layer's input offset (zero point).
        input_offset: i32,
        /// Per output (padded), the scale of the integer sum.
        row_scales: Vec<f32>,
        /// The last inputs, kept f32 (their columns of `w` are zero).
        float_inputs: usize,
        /// Their weights, `outputs x float_inputs`, summed onto the bias with fused
        /// multiply-adds.
        float_weights: Vec<f32>,
    },
    /// Training for int8 (quantization-aware finetuning): the forward pass sees the inputs
    /// on the int8 grid (`(q - offset) / input_scale`) and the weights rounded per row
    /// ([`ntc_format::quantize_row_int8`], in `wt` and `packed`); `w` stays float and takes
    /// the gradients as they come (straight through the rounding).
    Simulated {
        /// The layer's input scale.
        input_scale: f32,
        /// The layer's input offset (zero point).
        input_offset: i32,
        /// The last inputs, kept f32: neither they nor their weights are rounded.
        float_inputs: usize,
    },
}

impl Dense {
    /// Padded input stride.
    pub fn in_stride(&self) -> usize {
        padded(self.inputs)
    }

    /// Padded output stride.
    pub fn out_stride(&self) -> usize {
        padded(self.outputs)
    }

    pub(crate) fn from_rows(
        inputs: usize,
        outputs: usize,
        activation: Activation,
        w: &[f32],
        b: &[f32],
    ) -> Dense {
        let (ip, op) = (padded(inputs), padded(outputs));
        let mut wp = vec![0.0; outputs * ip];
        for o in 0..outputs {
            wp[o * ip..o * ip + inputs].copy_from_slice(&w[o * inputs..(o + 1) * inputs]);
        }
        let mut bp = vec![0.0; op];
        bp[..outputs].copy_from_slice(b);
        Dense {
            inputs,
            outputs,
            activation,
            w: wp,
            b: bp,
            wt: vec![0.0; inputs * op],
            packed: None,
            quant: None,
        }
    }

    /// The input scale and offset (as f32) and the number of integer inputs while training
    /// for int8 ([`Quant::Simulated`]).
    pub(crate) fn simulated_int8(&self) -> Option<(f32, f32, usize)> {
        match self.quant {
            Some(Quant::Simulated {
                input_scale,
                input_offset,
                float_inputs,
            }) => Some((input_scale, input_offset as f32, self.inputs - float_inputs)),
            _ => None,
        }
    }

    /// Weights without padding, `outputs x inputs`.
    pub fn weights_unpadded(&self) -> Vec<f32> {
        let ip = self.in_stride();
        (0..self.outputs)
            .flat_map(|o| self.w[o * ip..o * ip + self.inputs].iter().copied())
            .collect()
    }
}

/// The whole model.
#[derive(Clone, Debug, PartialEq)]
pub struct Model {
    /// Width of mip 0.
    pub width: u32,
    /// Height of mip 0.
    pub height: u32,
    /// Mips.
    pub mip_count: u32,
    /// Addressing.
    pub addressing: Addressing,
    /// Feature levels.
    pub levels: Vec<ModelLevel>,
    /// The MLP.
    pub layers: Vec<Dense>,
    /// Per-channel output mapping (identity while training).
    pub mapping: Vec<OutputMapping>,
    /// The derived channels that follow the network's outputs in a decoded texel (format
    /// 1.2), with their mappings; empty while training (the trainer fits network channels).
    pub derived: Vec<(ntc_format::Derivation, OutputMapping)>,
    pub(super) kernel: Kernel,
    /// Whether training reads see each latent rounded to its grid's codes (straight-through:
    /// the gradient flows to the unrounded value) instead of with uniform noise.
    pub(crate) rounded_reads: bool,
}
