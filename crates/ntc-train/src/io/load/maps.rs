//! What to load: the kinds of map a material has ([`MapKind`]), one map's file and how to
//! read it ([`MapSpec`]), and the loader's options.

use std::path::PathBuf;

use ntc_format::{ColorSpace, Semantic};

/// What a map of a material is, as recognised from its file name or declared in a manifest.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum MapKind {
    /// Base colour, 3 sRGB channels.
    Color,
    /// Tangent-space normal, 3 linear channels.
    Normal,
    /// Roughness, 1 channel.
    Roughness,
    /// Ambient occlusion, 1 channel.
    Ao,
    /// Height / displacement, 1 channel.
    Height,
    /// Metalness, 1 channel.
    Metalness,
    /// Opacity, 1 channel.
    Opacity,
    /// Emissive colour, 3 sRGB channels.
    Emissive,
    /// Specular level, 1 channel.
    Specular,
    /// A mask, 1 channel.
    Mask,
    /// Glossiness (kept as-is, not converted to roughness), 1 channel.
    Gloss,
}

impl MapKind {
    /// All kinds, in the order channels are laid out.
    pub const ALL: [MapKind; 11] = [
        MapKind::Color,
        MapKind::Normal,
        MapKind::Roughness,
        MapKind::Ao,
        MapKind::Height,
        MapKind::Metalness,
        MapKind::Opacity,
        MapKind::Emissive,
        MapKind::Specular,
        MapKind::Mask,
        MapKind::Gloss,
    ];

    /// The kind a lowercase file-name token or manifest word stands for.
    pub fn from_word(word: &str) -> Option<MapKind> {
        Some(match word {
            "color" | "colour" | "albedo" | "basecolor" | "base_color" | "diffuse" | "diff"
            | "col" => MapKind::Color,
            "normal" | "normalgl" | "normal_gl" | "normaldx" | "normal_dx" | "nrm" | "nor"
            | "norm" => MapKind::Normal,
            "roughness" | "rough" | "rgh" => MapKind::Roughness,
            "ao" | "occlusion" | "ambientocclusion" | "ambient_occlusion" => MapKind::Ao,
            "height" | "displacement" | "disp" | "bump" => MapKind::Height,
            "metalness" | "metallic" | "metal" => MapKind::Metalness,
            "opacity" | "alpha" | "transparency" => MapKind::Opacity,
            "emissive" | "emission" | "emit" => MapKind::Emissive,
            "specular" | "spec" => MapKind::Specular,
            "mask" => MapKind::Mask,
            "gloss" | "glossiness" => MapKind::Gloss,
            _ => return None,
        })
    }

    /// Short lowercase name used in channel names (`color.r`, `roughness`).
    pub fn name(self) -> &'static str {
        match self {
            MapKind::Color => "color",
            MapKind::Normal => "normal",
            MapKind::Roughness => "roughness",
            MapKind::Ao => "ao",
            MapKind::Height => "height",
            MapKind::Metalness => "metalness",
            MapKind::Opacity => "opacity",
            MapKind::Emissive => "emissive",
            MapKind::Specular => "specular",
            MapKind::Mask => "mask",
            MapKind::Gloss => "gloss",
        }
    }

    /// The semantic written to the file.
    pub fn semantic(self) -> Semantic {
        match self {
            MapKind::Color => Semantic::Albedo,
            MapKind::Normal => Semantic::Normal,
            MapKind::Roughness => Semantic::Roughness,
            MapKind::Ao => Semantic::Ao,
            MapKind::Height => Semantic::Height,
            MapKind::Metalness => Semantic::Metalness,
            MapKind::Opacity => Semantic::Opacity,
            MapKind::Emissive => Semantic::Emissive,
            MapKind::Specular => Semantic::Specular,
            MapKind::Mask => Semantic::Mask,
            MapKind::Gloss => Semantic::Other,
        }
    }

    /// Channels the map contributes by default: a property of its meaning, not of the file.
    pub fn default_channels(self) -> usize {
        match self {
            MapKind::Color | MapKind::Normal | MapKind::Emissive => 3,
            _ => 1,
        }
    }

    /// Only colour maps are sRGB-encoded; everything else is linear data.
    pub fn default_color_space(self) -> ColorSpace {
        match self {
            MapKind::Color | MapKind::Emissive => ColorSpace::Srgb,
            _ => ColorSpace::Linear,
        }
    }
}

/// Options of the loader that the user sets.
#[derive(Clone, Debug, Default)]
pub struct LoadOptions {
    /// Normal maps are DirectX convention (green = -Y): flip them to the OpenGL convention
    /// stored in the file (the file records the flip so `decompress` restores it).
    pub normal_y_down: bool,
    /// Resample maps of other sizes to the largest one instead of failing.
    pub resize: bool,
    /// Downsample the set (Lanczos 3, aspect kept) so that its longer side is at most this.
    pub max_size: Option<u32>,
    /// Whether a normal map's z is a network channel or derived from its x and y.
    pub normal_z: NormalZ,
}

/// Whether the z of a three-component normal map is trained as a channel or derived from x
/// and y by the decoder (`sqrt(1 - x^2 - y^2)`, format 1.2). Either way z stays a channel of
/// the texture set: BPPC counts it and `eval` scores it.
///
/// Stored is the default because it scores higher at equal training time: the box-filtered
/// mips that `eval` scores hold shorter normals whose z a unit vector misses
/// (`docs/results/experiments/2026-12-16-derived-normal-z.md`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[non_exhaustive]
pub enum NormalZ {
    /// A network channel, trained like any other.
    #[default]
    Stored,
    /// Derived by the decoder from the decoded x and y, as engines do with two-channel
    /// (BC5) normal maps; the network has one output fewer (an error for a set without a
    /// three-component normal map).
    Derived,
}

/// One map to load: where it is and how to read it.
#[derive(Clone, Debug, PartialEq)]
pub struct MapSpec {
    /// The image file.
    pub path: PathBuf,
    /// What it is.
    pub kind: MapKind,
    /// Channels to take from it (1..=4).
    pub channels: usize,
    /// Colour space of its values.
    pub color_space: ColorSpace,
    /// Bit `c` set: the file stores `1 - v` for component `c` (bit 1 for a DirectX normal
    /// map, whose green is flipped to the OpenGL convention on load).
    pub inverted: u8,
}
