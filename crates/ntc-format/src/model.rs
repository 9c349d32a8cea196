//! The in-memory form of a `.ntc` material.
//!
//! Field meanings are normative in `docs/FORMAT.md`; the doc comments here summarise them.

/// A whole compressed material: what the texture set is, its latent grids and its network.
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    /// Dimensions, mips, channels and where each channel came from.
    pub texture_set: TextureSet,
    /// The feature levels and their quantized grids.
    pub latents: Latents,
    /// The decoder network.
    pub network: Network,
    /// Free-form UTF-8 key/value pairs (encoder name, training settings...). Optional in the
    /// file; ignored by decoders.
    pub metadata: Vec<(String, String)>,
}

/// The texture set a material reproduces.
#[derive(Clone, Debug, PartialEq)]
pub struct TextureSet {
    /// Width of mip 0 in texels, `1..=32768`.
    pub width: u32,
    /// Height of mip 0 in texels, `1..=32768`.
    pub height: u32,
    /// Number of mips, `1..=` [`full_mip_count`]`(width, height)`.
    pub mip_count: u32,
    /// How texel addresses outside the texture are resolved when sampling the grids.
    pub addressing: Addressing,
    /// The channels, `1..=16`: the network's outputs in order, then the derived channels
    /// ([`Channel::derived`], version 1.2), which always come last.
    pub channels: Vec<Channel>,
    /// The source image files the channels were taken from, `0..=16`.
    pub sources: Vec<SourceMap>,
}

impl TextureSet {
    /// Width and height of `mip`: `max(1, width >> mip)` by `max(1, height >> mip)`.
    pub fn mip_size(&self, mip: u32) -> (u32, u32) {
        mip_size(self.width, self.height, mip)
    }

    /// Channels the network outputs: those not [derived](Channel::derived), which come
    /// first.
    pub fn network_channels(&self) -> usize {
        self.channels.iter().filter(|c| c.derived.is_none()).count()
    }

    /// Fills the derived channels of one decoded texel (`texel.len()` is the channel count)
    /// from its network channels, which must already hold their stored values
    /// (`docs/FORMAT.md` §6.5).
    #[inline]
    pub fn derive(&self, texel: &mut [f32]) {
        for (c, ch) in self.channels.iter().enumerate() {
            if let Some(d) = ch.derived {
                texel[c] = ch.mapping.apply(d.value(texel));
            }
        }
    }
}

/// Width and height of mip `mip` of a `width` x `height` texture: each halves, rounding
/// down, and stops at 1.
pub fn mip_size(width: u32, height: u32, mip: u32) -> (u32, u32) {
    let shift = mip.min(31);
    ((width >> shift).max(1), (height >> shift).max(1))
}

/// Number of mips in a full chain down to 1x1: `floor(log2(max(width, height))) + 1`.
pub fn full_mip_count(width: u32, height: u32) -> u32 {
    32 - width.max(height).max(1).leading_zeros()
}

/// Texel addressing at the edges of the grids.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum Addressing {
    /// The material tiles: coordinates wrap around (the default; code 0).
    #[default]
    Wrap,
    /// Coordinates clamp to the edge (code 1).
    Clamp,
}

impl Addressing {
    pub(crate) fn code(self) -> u8 {
        match self {
            Addressing::Wrap => 0,
            Addressing::Clamp => 1,
        }
    }

    pub(crate) fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(Addressing::Wrap),
            1 => Some(Addressing::Clamp),
            _ => None,
        }
    }
}

macro_rules! pseudo_enum {
    (
        $(#[$meta:meta])*
        $name:ident { $($(#[$vmeta:meta])* $variant:ident = $code:literal,)* }
    ) => {
        $(#[$meta])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
        #[non_exhaustive]
        pub enum $name {
            $($(#[$vmeta])* $variant,)*
            /// A code this version does not know (written by a newer tool); kept as read.
            Unknown(u8),
        }

        impl $name {
            /// The code stored in the file.
            pub fn code(self) -> u8 {
                match self {
                    $($name::$variant => $code,)*
                    $name::Unknown(code) => code,
                }
            }

            /// The value for a stored code; unknown codes stay representable.
            pub fn from_code(code: u8) -> Self {
                match code {
                    $($code => $name::$variant,)*
                    other => $name::Unknown(other),
                }
            }
        }
    };
}

pseudo_enum! {
    /// What a channel means to a renderer. Informational: decoding does not depend on it.
    Semantic {
        /// Base colour / albedo / diffuse.
        Albedo = 0,
        /// A tangent-space normal component, stored as `n * 0.5 + 0.5`.
        Normal = 1,
        /// Roughness.
        Roughness = 2,
        /// Ambient occlusion.
        Ao = 3,
        /// Height / displacement.
        Height = 4,
        /// Metalness.
        Metalness = 5,
        /// Opacity / alpha.
        Opacity = 6,
        /// Emissive colour.
        Emissive = 7,
        /// Specular colour or level.
        Specular = 8,
        /// A generic mask.
        Mask = 9,
        /// Anything else.
        Other = 10,
    }
}

pseudo_enum! {
    /// How a channel's stored values encode colour.
    ColorSpace {
        /// Linear data.
        Linear = 0,
        /// sRGB-encoded colour (stored as authored; a renderer decodes it).
        Srgb = 1,
    }
}

/// One channel of the texture set: one output of the network.
#[derive(Clone, Debug, PartialEq)]
pub struct Channel {
    /// Display name, e.g. `"albedo.r"`.
    pub name: String,
    /// What the channel means.
    pub semantic: Semantic,
    /// The channel's colour encoding.
    pub color_space: ColorSpace,
    /// Index into [`TextureSet::sources`] of the file it came from, or `None` if it has no
    /// source file (stored as 255).
    pub source: Option<u8>,
    /// Component (0 = R ... 3 = A) of that source file.
    pub component: u8,
    /// Maps the network output `y` to the stored value `clamp(y * scale + offset, 0, 1)`;
    /// for a derived channel, maps the derived value the same way.
    pub mapping: OutputMapping,
    /// `Some` for a channel that is not a network output but computed from other channels
    /// of the same texel (version 1.2, section `DERV`): e.g. a normal map's z from its x
    /// and y. Derived channels come after every network channel.
    pub derived: Option<Derivation>,
}

/// How a derived channel is computed from the stored values of network channels
/// (`docs/FORMAT.md` §2.1, §6.5).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Derivation {
    /// The z of a unit tangent-space normal from its x and y (kind 1):
    /// `sqrt(max(0, 1 - X^2 - Y^2))` with `X = 2 v_x - 1`, `Y = 2 v_y - 1` from the stored
    /// values `v_x`, `v_y` of channels `x` and `y`. With mapping `(0.5, 0.5)` it is stored
    /// as normals are, `z * 0.5 + 0.5`.
    NormalZ {
        /// Index of the channel holding the normal's x (a network channel).
        x: u8,
        /// Index of the channel holding the normal's y (a network channel).
        y: u8,
    },
}

impl Derivation {
    /// The code of the kind in the `DERV` section.
    pub fn code(self) -> u8 {
        match self {
            Derivation::NormalZ { .. } => 1,
        }
    }

    /// The channels it reads.
    pub fn inputs(self) -> [u8; 2] {
        match self {
            Derivation::NormalZ { x, y } => [x, y],
        }
    }

    /// The derived value, before the channel's mapping, from the stored values of `texel`
    /// (indexed by channel), in the f32 order `docs/FORMAT.md` §6.5 fixes.
    ///
    /// ```
    /// use ntc_format::Derivation;
    /// let d = Derivation::NormalZ { x: 0, y: 1 };
    /// assert_eq!(d.value(&[0.5, 0.5]), 1.0); // a flat normal
    /// assert_eq!(d.value(&[1.0, 0.5]), 0.0); // lying in the surface
    /// assert_eq!(d.value(&[1.0, 1.0]), 0.0); // past the unit circle: clamped
    /// ```
    #[inline]
    pub fn value(self, texel: &[f32]) -> f32 {
        match self {
            Derivation::NormalZ { x, y } => {
                let u = texel[usize::from(x)] * 2.0 - 1.0;
                let w = texel[usize::from(y)] * 2.0 - 1.0;
                let t = u * u + w * w;
                (1.0 - t).max(0.0).sqrt()
            }
        }
    }
}

/// The affine map from a network output to a channel's stored value in `[0, 1]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OutputMapping {
    /// Multiplier applied to the network output.
    pub scale: f32,
    /// Added after scaling.
    pub offset: f32,
}

impl Default for OutputMapping {
    fn default() -> Self {
        OutputMapping {
            scale: 1.0,
            offset: 0.0,
        }
    }
}

impl OutputMapping {
    /// The stored value for network output `y`: `clamp(y * scale + offset, 0, 1)`, and 0
    /// where that is NaN (a valid network can overflow to infinities; `docs/FORMAT.md` §6.5).
    ///
    /// ```
    /// let m = ntc_format::OutputMapping { scale: 0.5, offset: 0.5 };
    /// assert_eq!(m.apply(3.0), 1.0);
    /// assert_eq!(m.apply(f32::NAN), 0.0);
    /// assert_eq!(m.apply(f32::NEG_INFINITY), 0.0);
    /// ```
    #[inline]
    pub fn apply(self, y: f32) -> f32 {
        let v = y * self.scale + self.offset;
        if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) }
    }
}

pseudo_enum! {
    /// How a source file stores its samples.
    SampleFormat {
        /// 8-bit unsigned normalised.
        U8 = 0,
        /// 16-bit unsigned normalised.
        U16 = 1,
        /// 16-bit float.
        F16 = 2,
        /// 32-bit float.
        F32 = 3,
    }
}

/// A source image file of the texture set, so that a decompressor can rebuild it.
#[derive(Clone, Debug, PartialEq)]
pub struct SourceMap {
    /// File name it had, e.g. `"Bricks075B_color.png"` (a name, not a path).
    pub name: String,
    /// Components the file had, `1..=4`. Components no channel maps to are written as 1.0.
    pub components: u8,
    /// Sample format of the file.
    pub sample_format: SampleFormat,
    /// Bit `c` set: the file stores `1 - v` for component `c` of the stored value `v` (a
    /// DirectX normal map's green channel relative to the OpenGL convention stored).
    pub inverted: u8,
}

/// The latent representation: feature levels in a named layout.
#[derive(Clone, Debug, PartialEq)]
pub struct Latents {
    /// The layout, named by a value in the file so that later layouts are new values.
    pub layout: LatentLayout,
    /// The feature levels, finest first, together covering mips `0..mip_count` in order.
    pub levels: Vec<FeatureLevel>,
}

/// The arrangement of the latent grids.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum LatentLayout {
    /// Code 1: feature levels of two grids each, G0 (four nearest cells concatenated) and G1
    /// (bilinear), as in Vaidyanathan et al. 2023.
    TwoGridPyramid,
}

impl LatentLayout {
    pub(crate) fn code(self) -> u8 {
        match self {
            LatentLayout::TwoGridPyramid => 1,
        }
    }
}

/// One feature level: two grids and the mips they predict.
#[derive(Clone, Debug, PartialEq)]
pub struct FeatureLevel {
    /// First mip this level predicts.
    pub first_mip: u32,
    /// Last mip this level predicts (inclusive).
    pub last_mip: u32,
    /// The high-resolution grid G0 (learned interpolation).
    pub g0: Grid,
    /// The low-resolution grid G1 (bilinear interpolation).
    pub g1: Grid,
}

/// A grid of quantized feature vectors.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    /// Cells across, `1..=32768`.
    pub width: u32,
    /// Cells down, `1..=32768`.
    pub height: u32,
    /// Feature channels per cell, `1..=64`.
    pub channels: u32,
    /// Bits per value: 1, 2, 4 or 8.
    pub bits: u8,
    /// One code in `0..2^bits` per value, cell-major: index `(y * width + x) * channels + c`.
    pub codes: Vec<u8>,
}

impl Grid {
    /// Number of values, `width * height * channels` (exact for every grid within the
    /// format's limits).
    pub fn len(&self) -> u64 {
        u64::from(self.width) * u64::from(self.height) * u64::from(self.channels)
    }

    /// True if the grid holds no values (never the case in a valid material).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The feature value of `code` at this grid's bit depth (see [`dequantize`]).
    #[inline]
    pub fn value(&self, code: u8) -> f32 {
        dequantize(code, self.bits)
    }

    /// Packs the codes `bits` at a time, least significant bits first, as stored in the file.
    pub fn packed(&self) -> Vec<u8> {
        let bits = usize::from(self.bits.clamp(1, 8));
        let per_byte = 8 / bits;
        let mask = ((1u16 << bits) - 1) as u8;
        let mut out = vec![0u8; self.codes.len().div_ceil(per_byte)];
        for (i, &code) in self.codes.iter().enumerate() {
            out[i / per_byte] |= (code & mask) << ((i % per_byte) * bits);
        }
        out
    }
}

/// The feature value of quantized `code` at `bits` bits per value.
///
/// With `N = 2^bits` levels and step `Q = 1/N`, code `c` in `0..N` stands for
/// `k = c - (N/2 - 1)` and the value `k * Q`; the representable range is
/// `[-(N/2 - 1) Q, N/2 Q]` and zero is exact (code `N/2 - 1`).
///
/// ```
/// use ntc_format::dequantize;
/// assert_eq!(dequantize(1, 2), 0.0);   // 2 bits: codes 0..4 are -1/4, 0, 1/4, 2/4
/// assert_eq!(dequantize(3, 2), 0.5);
/// assert_eq!(dequantize(0, 4), -7.0 / 16.0);
/// ```
#[inline]
pub fn dequantize(code: u8, bits: u8) -> f32 {
    let n = 1u32 << bits;
    let k = i32::from(code) - (n / 2) as i32 + 1;
    k as f32 / n as f32
}

/// The code nearest to `value` at `bits` bits per value, clamped to the representable range:
/// `clamp(round(value * N), -(N/2 - 1), N/2) + N/2 - 1`, ties away from zero.
///
/// ```
/// use ntc_format::{dequantize, quantize};
/// assert_eq!(dequantize(quantize(0.3, 2), 2), 0.25);
/// assert_eq!(dequantize(quantize(9.0, 2), 2), 0.5);
/// ```
#[inline]
pub fn quantize(value: f32, bits: u8) -> u8 {
    let n = (1u32 << bits) as f32;
    let k = (value * n).round().clamp(-(n / 2.0 - 1.0), n / 2.0);
    (k + n / 2.0 - 1.0) as u8
}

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
