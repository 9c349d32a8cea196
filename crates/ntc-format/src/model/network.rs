//! The decoder network: its architecture and weight precision, the layers and their
//! activations, and the int8 quantization of weights and inputs.

/// The decoder network, named by an architecture value.
#[derive(Clone, Debug, PartialEq)]
pub struct Network {
    /// What the network's input vector holds and how layers combine.
    pub architecture: Architecture,
    /// How weights and biases are stored in the file.
    pub precision: WeightPrecision,
    /// The layers, input first. Layer 0 takes [`crate::input_len`] inputs; the last layer has
    /// one output per channel.
    pub layers: Vec<Layer>,
}

impl Network {
    /// This network with int8 weights: layer `l` quantized by [`Layer::to_int8`] at
    /// `inputs[l]` (input scale, input offset), the last entry serving any layers beyond,
    /// with layer 0's last input (the LOD, `docs/FORMAT.md` §6.3) kept in f32 as `ntc`
    /// keeps it.
    ///
    /// # Panics
    /// If `inputs` is empty.
    pub fn to_int8(&self, inputs: &[(f32, i32)]) -> Network {
        let last = *inputs.last().expect("at least one input scale");
        Network {
            architecture: self.architecture,
            precision: WeightPrecision::Int8,
            layers: self
                .layers
                .iter()
                .enumerate()
                .map(|(l, layer)| {
                    let (scale, offset) = inputs.get(l).copied().unwrap_or(last);
                    layer.to_int8(scale, offset, u32::from(l == 0))
                })
                .collect(),
        }
    }
}

/// The network architecture.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Architecture {
    /// Code 1: fully connected layers over the input vector of layout 1
    /// (`4*C0 + C1 + 12 + 1` values).
    Mlp,
}

impl Architecture {
    pub(crate) fn code(self) -> u8 {
        match self {
            Architecture::Mlp => 1,
        }
    }
}

/// Storage precision of the network's weights and biases.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum WeightPrecision {
    /// Code 1: IEEE binary16 (the default, required of every decoder).
    F16,
    /// Code 2: IEEE binary32.
    F32,
    /// Code 3 (format 1.1): symmetric 8-bit integer weights with an f32 scale per output and
    /// f32 biases; each layer quantizes its inputs to 8 bits and sums the products in
    /// integers (see [`Int8Scales`] and `docs/FORMAT.md` §4.1, §6.4).
    Int8,
}

impl WeightPrecision {
    pub(crate) fn code(self) -> u8 {
        match self {
            WeightPrecision::F16 => 1,
            WeightPrecision::F32 => 2,
            WeightPrecision::Int8 => 3,
        }
    }

    /// Bytes per stored weight (an int8 layer's biases and scales are f32).
    pub fn size(self) -> usize {
        match self {
            WeightPrecision::F16 => 2,
            WeightPrecision::F32 => 4,
            WeightPrecision::Int8 => 1,
        }
    }

    /// Bytes a layer of `inputs` x `outputs` takes in the file at this precision: weights
    /// and biases, and for int8 the input scale and offset, the per-output scales, and 4
    /// bytes per weight of its `float_inputs` (ignored by the float precisions).
    pub fn layer_bytes(self, inputs: u32, outputs: u32, float_inputs: u32) -> u64 {
        let (i, o, f) = (
            u64::from(inputs),
            u64::from(outputs),
            u64::from(float_inputs),
        );
        match self {
            WeightPrecision::F16 | WeightPrecision::F32 => (i * o + o) * self.size() as u64,
            WeightPrecision::Int8 => 8 + (i - f.min(i)) * o + 4 * f.min(i) * o + 8 * o,
        }
    }

    /// `value` as it reads back after being stored at this precision. Int8 keeps it (its
    /// biases are f32; its weights are integers made by [`Layer::to_int8`]).
    pub fn round(self, value: f32) -> f32 {
        match self {
            WeightPrecision::F16 => half::f16::from_f32(value).to_f32(),
            WeightPrecision::F32 | WeightPrecision::Int8 => value,
        }
    }
}

/// The largest magnitude of an int8 weight and of a quantized layer input: the range is
/// symmetric, `-127..=127` (-128 is not used, so negation never overflows).
pub const INT8_MAX: i32 = 127;

/// The most integer inputs an int8 layer may have: with weights and offset inputs of at
/// most 127 and 254 in magnitude, every partial sum stays below 2^24, so it is exact in f32
/// too.
pub const INT8_MAX_INPUTS: u32 = 512;

/// What an int8 layer adds to its integer weights (`docs/FORMAT.md` §6.4).
#[derive(Clone, Debug, PartialEq)]
pub struct Int8Scales {
    /// Multiplies the layer's inputs before rounding (see [`quantize_input`]). Finite and
    /// positive.
    pub input_scale: f32,
    /// Added to the rounded input (the zero point), `-127..=127`: input `x` is stored as
    /// `q = `[`quantize_input`]`(x, input_scale, input_offset)` and enters the sum as
    /// `q - input_offset`, which stands for `x * input_scale`. It lets an input range that
    /// is not centred on 0 (after hardGELU, `[-0.19, max]`) use all 255 levels.
    pub input_offset: i32,
    /// Per output `o`, the f32 that turns the integer sum into the layer's units:
    /// `out[o] = act(f32(sum) * row_scales[o] + t[o])`. Finite.
    pub row_scales: Vec<f32>,
    /// The layer's last `float_inputs` inputs are not quantized: their weights (in
    /// [`Layer::weights`], as they are) are f32 and they are summed in f32 onto the bias,
    /// `t[o] = bias[o] + w x` with fused multiply-adds as a float layer does. `ntc` keeps
    /// layer 0's last input, the LOD, so: it is constant over a mip and its weights are two
    /// orders of magnitude above the others, so in the integer rows it would set every row's
    /// step (`docs/FORMAT.md` §4.1).
    pub float_inputs: u32,
}

/// Input `x` of an int8 layer as its 8-bit value: `clamp(round(x * input_scale) +
/// input_offset, -127, 127)`, the product in f32, `round` taking ties to even (WGSL's
/// `round`), and `input_offset` for a NaN product. It enters the integer sum as
/// `q - input_offset`.
///
/// ```
/// use ntc_format::quantize_input;
/// assert_eq!(quantize_input(0.25, 128.0, 0), 32);
/// assert_eq!(quantize_input(1.0, 128.0, 0), 127);      // clamped
/// assert_eq!(quantize_input(2.5 / 128.0, 128.0, 0), 2); // a tie goes to the even integer
/// assert_eq!(quantize_input(0.0, 100.0, -120), -120);
/// assert_eq!(quantize_input(f32::NAN, 128.0, 5), 5);
/// ```
#[inline]
pub fn quantize_input(x: f32, input_scale: f32, input_offset: i32) -> i32 {
    let v = (x * input_scale).round_ties_even();
    if v.is_nan() {
        input_offset
    } else {
        (v + input_offset as f32).clamp(-(INT8_MAX as f32), INT8_MAX as f32) as i32
    }
}

/// The int8 step of one row of weights: `max |w| / 127` (0 for a row of zeros), and each
/// weight's integer `round(w / step)` (ties away from zero), in `-127..=127`. This is how
/// `ntc` quantizes (informative: a decoder only reads the integers and scales).
pub fn quantize_row_int8(row: &[f32]) -> (f32, impl Iterator<Item = f32> + '_) {
    let max = row.iter().fold(0.0f32, |m, w| m.max(w.abs()));
    let step = max / INT8_MAX as f32;
    let ints = row.iter().map(move |&w| {
        if step > 0.0 {
            // `+ 0.0` makes a rounded -0 a plain 0.
            (w / step)
                .round()
                .clamp(-(INT8_MAX as f32), INT8_MAX as f32)
                + 0.0
        } else {
            0.0
        }
    });
    (step, ints)
}

/// An activation function applied to a layer's outputs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Activation {
    /// Code 0: none (the output layer).
    Identity,
    /// Code 1: [`hard_gelu`].
    HardGelu,
}

impl Activation {
    pub(crate) fn code(self) -> u8 {
        match self {
            Activation::Identity => 0,
            Activation::HardGelu => 1,
        }
    }

    pub(crate) fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(Activation::Identity),
            1 => Some(Activation::HardGelu),
            _ => None,
        }
    }

    /// Applies the activation to `x`.
    #[inline]
    pub fn apply(self, x: f32) -> f32 {
        match self {
            Activation::Identity => x,
            Activation::HardGelu => hard_gelu(x),
        }
    }
}

/// The paper's hardGELU: `0` for `x < -3/2`, `x` for `x > 3/2`, `x/3 * (x + 3/2)` between.
///
/// ```
/// use ntc_format::hard_gelu;
/// assert_eq!(hard_gelu(-2.0), 0.0);
/// assert_eq!(hard_gelu(2.0), 2.0);
/// assert_eq!(hard_gelu(0.0), 0.0);
/// ```
#[inline]
pub fn hard_gelu(x: f32) -> f32 {
    if x < -1.5 {
        0.0
    } else if x > 1.5 {
        x
    } else {
        x / 3.0 * (x + 1.5)
    }
}

/// One fully connected layer: `out[o] = act(bias[o] + sum_i weights[o * inputs + i] * in[i])`.
#[derive(Clone, Debug, PartialEq)]
pub struct Layer {
    /// Number of inputs, `1..=1024`.
    pub inputs: u32,
    /// Number of outputs, `1..=1024`.
    pub outputs: u32,
    /// Activation applied to the outputs.
    pub activation: Activation,
    /// `outputs x inputs` weights, row-major (one row per output).
    pub weights: Vec<f32>,
    /// `outputs` biases.
    pub biases: Vec<f32>,
    /// Set exactly when the network's precision is [`WeightPrecision::Int8`]: then
    /// `weights` hold the integers `-127..=127` (as f32, exactly) and this their scales.
    pub int8: Option<Int8Scales>,
}

impl Layer {
    /// This layer with its weights quantized to int8 ([`quantize_row_int8`], one step per
    /// output, over the integer inputs) and inputs quantized at `input_scale` and
    /// `input_offset`, except the last `float_inputs`, which keep their f32 weights: the
    /// row scale is `step / input_scale`, so that `f32(sum of w_int * (q - offset)) *
    /// row_scale` approximates the integer inputs' `sum of w * x`. Biases stay.
    pub fn to_int8(&self, input_scale: f32, input_offset: i32, float_inputs: u32) -> Layer {
        let inputs = self.inputs.max(1) as usize;
        let ints_len = inputs - (float_inputs as usize).min(inputs);
        let mut weights = Vec::with_capacity(self.weights.len());
        let mut row_scales = Vec::with_capacity(self.outputs as usize);
        for row in self.weights.chunks(inputs) {
            let (step, ints) = quantize_row_int8(&row[..ints_len]);
            weights.extend(ints);
            weights.extend_from_slice(&row[ints_len..]);
            row_scales.push(step / input_scale);
        }
        Layer {
            inputs: self.inputs,
            outputs: self.outputs,
            activation: self.activation,
            weights,
            biases: self.biases.clone(),
            int8: Some(Int8Scales {
                input_scale,
                input_offset,
                row_scales,
                float_inputs: float_inputs.min(self.inputs),
            }),
        }
    }
}
