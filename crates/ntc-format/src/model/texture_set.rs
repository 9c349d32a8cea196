//! The texture set a material reproduces: its size and mips, its channels (what each means,
//! its colour space, the source file and component it came from, its output mapping, and
//! how a derived channel is computed), and the source files.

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
