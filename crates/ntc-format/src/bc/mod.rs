//! Block compression choices: which BCn format each map of a texture set becomes.
//!
//! One table, shared by the trainer's BC baseline (`ntc eval --baseline`), the runtime's
//! transcode on load (`ntc-wgpu`) and the files `ntc decompress --format ktx2|dds` writes,
//! so that what is measured is what ships. The two profiles are the paper's (section 6.1),
//! plus two rules of our own:
//!
//! | map | [`BcProfile::Medium`] | [`BcProfile::High`] |
//! |---|---|---|
//! | 1 channel (roughness, AO, height...) | BC4 | BC4 |
//! | 2 channels (and a normal whose z is derived) | BC5 | BC5 |
//! | 3 channels, normal | BC7 | BC7 |
//! | 3 channels, colour or packed | BC1 | BC7 |
//! | 4 channels | BC3 | BC7 |
//! | 1-2 channels of sRGB colour | BC7 | BC7 |
//!
//! Two more profiles serve transcoding, where BC7's error on noisy normal maps adds to NTC's
//! (`docs/results/experiments/2026-12-17-transcoded-to-bc.md`):
//!
//! - [`BcProfile::HighNormals`] is [`BcProfile::High`] with every three-channel normal map
//!   stored as BC5 (x, y) plus BC4 (z): 24 bytes a block instead of BC7's 16.
//! - [`BcProfile::HighAdaptive`] chooses per normal map by measured error: [`bc_layout`]
//!   gives BC7 as [`BcProfile::High`] does, [`split_alternative`] the BC5 + BC4 pair, and
//!   the encoder keeps the pair where [`prefer_split`] says its error at mip 0 is at most
//!   half of BC7's. Smooth normals stay BC7 (its 4-bit indices fit gradients better);
//!   noisy ones get the pair's independent endpoints. The choice holds for every mip.
//!
//! - A channel the material derives ([`crate::Derivation`], a normal's z) is not stored: the
//!   map keeps its other channels, so a normal map whose z is derived becomes BC5 (x, y) and
//!   the renderer reconstructs z, as engines do with BC5 normals.
//! - BC4 and BC5 have no sRGB form, so sRGB maps of one or two channels use BC7 (sampled
//!   through its sRGB view) rather than handing a renderer sRGB-encoded values as linear.
//!
//! Maps are grouped as the files were: the channels of one source map, in component order,
//! at most four per texture (a map of more channels is split); channels without a source map
//! are grouped four at a time.

use crate::{Channel, ColorSpace, Semantic, SourceMap};

/// One of the paper's two BC profiles.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BcProfile {
    /// BC1 for colour and packed maps, BC7 for normals, BC4 for single channels.
    Medium,
    /// BC7 for three- and four-channel maps, BC4 for single channels.
    High,
    /// As [`BcProfile::High`], with three-channel normal maps as two textures: BC5 (x, y)
    /// and BC4 (z). Not one of the paper's baselines.
    HighNormals,
    /// As [`BcProfile::High`], with each three-channel normal map as BC7 or as BC5 + BC4,
    /// whichever [`prefer_split`] chooses from the two encodes' error at mip 0. Not one of
    /// the paper's baselines.
    HighAdaptive,
}

impl std::str::FromStr for BcProfile {
    type Err = String;

    /// `bc-medium`, `bc-high`, `bc-high-normals` or `bc-high-adaptive` (or without `bc-`).
    fn from_str(s: &str) -> Result<BcProfile, String> {
        BcProfile::EVERY
            .into_iter()
            .find(|p| p.name() == s || p.name().strip_prefix("bc-") == Some(s))
            .ok_or_else(|| {
                format!(
                    "unknown BC profile {s:?}: choose bc-medium, bc-high, bc-high-normals or \
                     bc-high-adaptive"
                )
            })
    }
}

impl std::fmt::Display for BcProfile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl BcProfile {
    /// The paper's two profiles (the baselines), cheaper first.
    pub const ALL: [BcProfile; 2] = [BcProfile::Medium, BcProfile::High];

    /// Every profile.
    pub const EVERY: [BcProfile; 4] = [
        BcProfile::Medium,
        BcProfile::High,
        BcProfile::HighNormals,
        BcProfile::HighAdaptive,
    ];

    /// `bc-medium`, `bc-high`, `bc-high-normals` or `bc-high-adaptive`, as the command line
    /// spells it.
    pub fn name(self) -> &'static str {
        match self {
            BcProfile::Medium => "bc-medium",
            BcProfile::High => "bc-high",
            BcProfile::HighNormals => "bc-high-normals",
            BcProfile::HighAdaptive => "bc-high-adaptive",
        }
    }

    /// The format this profile gives a map of `components` stored channels (1..=4) that
    /// means `semantic`, sRGB-encoded if `srgb`.
    pub fn format_for(self, semantic: Semantic, components: usize, srgb: bool) -> BcFormat {
        match (components, self) {
            (1 | 2, _) if srgb => BcFormat::Bc7,
            (1, _) => BcFormat::Bc4,
            (2, _) => BcFormat::Bc5,
            (3, BcProfile::Medium) if semantic != Semantic::Normal => BcFormat::Bc1,
            (3, _) => BcFormat::Bc7,
            (_, BcProfile::Medium) => BcFormat::Bc3,
            (_, BcProfile::High | BcProfile::HighNormals | BcProfile::HighAdaptive) => {
                BcFormat::Bc7
            }
        }
    }
}

/// A block format of the table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BcFormat {
    /// RGB endpoints 5:6:5, 2-bit indices, no alpha: 4 bits per texel.
    Bc1,
    /// BC1 colour plus a BC4 alpha: 8 bits per texel.
    Bc3,
    /// One channel, 8-bit endpoints, 3-bit indices: 4 bits per texel.
    Bc4,
    /// Two BC4 channels: 8 bits per texel.
    Bc5,
    /// Eight modes, partitions, up to 7-bit endpoints: 8 bits per texel.
    Bc7,
}

impl BcFormat {
    /// Bytes per 4x4 block.
    pub fn block_bytes(self) -> usize {
        match self {
            BcFormat::Bc1 | BcFormat::Bc4 => 8,
            BcFormat::Bc3 | BcFormat::Bc5 | BcFormat::Bc7 => 16,
        }
    }

    /// Bytes of a `width x height` image: whole 4x4 blocks, rows of blocks top to bottom.
    pub fn image_bytes(self, width: u32, height: u32) -> u64 {
        u64::from(width.div_ceil(4)) * u64::from(height.div_ceil(4)) * self.block_bytes() as u64
    }

    /// Components it stores (BC1 without alpha).
    pub fn components(self) -> usize {
        match self {
            BcFormat::Bc4 => 1,
            BcFormat::Bc5 => 2,
            BcFormat::Bc1 => 3,
            BcFormat::Bc3 | BcFormat::Bc7 => 4,
        }
    }

    /// Whether it has an sRGB form (BC1, BC3, BC7).
    pub fn has_srgb(self) -> bool {
        !matches!(self, BcFormat::Bc4 | BcFormat::Bc5)
    }

    /// `BC1` ... `BC7`.
    pub fn name(self) -> &'static str {
        match self {
            BcFormat::Bc1 => "BC1",
            BcFormat::Bc3 => "BC3",
            BcFormat::Bc4 => "BC4",
            BcFormat::Bc5 => "BC5",
            BcFormat::Bc7 => "BC7",
        }
    }

    /// Its `VkFormat` (the value KTX2 files name), sRGB where `srgb` and the format has one.
    pub fn vk_format(self, srgb: bool) -> u32 {
        let srgb = srgb && self.has_srgb();
        match self {
            // VK_FORMAT_BC1_RGB_UNORM_BLOCK = 131, _SRGB_BLOCK = 132.
            BcFormat::Bc1 => 131 + u32::from(srgb),
            // VK_FORMAT_BC3_UNORM_BLOCK = 137, _SRGB_BLOCK = 138.
            BcFormat::Bc3 => 137 + u32::from(srgb),
            // VK_FORMAT_BC4_UNORM_BLOCK = 139.
            BcFormat::Bc4 => 139,
            // VK_FORMAT_BC5_UNORM_BLOCK = 141.
            BcFormat::Bc5 => 141,
            // VK_FORMAT_BC7_UNORM_BLOCK = 145, _SRGB_BLOCK = 146.
            BcFormat::Bc7 => 145 + u32::from(srgb),
        }
    }

    /// Its `DXGI_FORMAT` (the value DDS files name), sRGB where `srgb` and the format has
    /// one.
    pub fn dxgi_format(self, srgb: bool) -> u32 {
        let srgb = srgb && self.has_srgb();
        match self {
            // DXGI_FORMAT_BC1_UNORM = 71, _SRGB = 72.
            BcFormat::Bc1 => 71 + u32::from(srgb),
            // DXGI_FORMAT_BC3_UNORM = 77, _SRGB = 78.
            BcFormat::Bc3 => 77 + u32::from(srgb),
            // DXGI_FORMAT_BC4_UNORM = 80.
            BcFormat::Bc4 => 80,
            // DXGI_FORMAT_BC5_UNORM = 83.
            BcFormat::Bc5 => 83,
            // DXGI_FORMAT_BC7_UNORM = 98, _SRGB = 99.
            BcFormat::Bc7 => 98 + u32::from(srgb),
        }
    }
}

/// The encoder setting a texture of the table is encoded with: its format and, for BC7, the
/// quality preset (every encoder of this workspace runs BC7 at its "basic" quality, opaque
/// for textures of up to three channels, with alpha for four). Plain data: each crate that
/// encodes (the trainer's baseline, the runtime's transcode) maps it to its own encoder's
/// settings, one arm per variant, so that what is measured is what ships.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BcEncoderPreset {
    /// BC1.
    Bc1,
    /// BC3.
    Bc3,
    /// BC4.
    Bc4,
    /// BC5.
    Bc5,
    /// BC7, opaque, basic quality.
    Bc7OpaqueBasic,
    /// BC7 with alpha, basic quality.
    Bc7AlphaBasic,
}

impl BcEncoderPreset {
    /// Every preset.
    pub const ALL: [BcEncoderPreset; 6] = [
        BcEncoderPreset::Bc1,
        BcEncoderPreset::Bc3,
        BcEncoderPreset::Bc4,
        BcEncoderPreset::Bc5,
        BcEncoderPreset::Bc7OpaqueBasic,
        BcEncoderPreset::Bc7AlphaBasic,
    ];

    /// The preset of a texture of `format` storing `components` channels.
    pub fn of(format: BcFormat, components: usize) -> BcEncoderPreset {
        match format {
            BcFormat::Bc1 => BcEncoderPreset::Bc1,
            BcFormat::Bc3 => BcEncoderPreset::Bc3,
            BcFormat::Bc4 => BcEncoderPreset::Bc4,
            BcFormat::Bc5 => BcEncoderPreset::Bc5,
            BcFormat::Bc7 if components == 4 => BcEncoderPreset::Bc7AlphaBasic,
            BcFormat::Bc7 => BcEncoderPreset::Bc7OpaqueBasic,
        }
    }

    /// The block format it writes.
    pub fn format(self) -> BcFormat {
        match self {
            BcEncoderPreset::Bc1 => BcFormat::Bc1,
            BcEncoderPreset::Bc3 => BcFormat::Bc3,
            BcEncoderPreset::Bc4 => BcFormat::Bc4,
            BcEncoderPreset::Bc5 => BcFormat::Bc5,
            BcEncoderPreset::Bc7OpaqueBasic | BcEncoderPreset::Bc7AlphaBasic => BcFormat::Bc7,
        }
    }
}

/// What the table needs to know of a channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BcChannel {
    /// Index of its source map, if it has one.
    pub source: Option<usize>,
    /// Component of that source map.
    pub component: u8,
    /// What it means.
    pub semantic: Semantic,
    /// Whether it is sRGB-encoded colour.
    pub srgb: bool,
    /// Whether the material derives it from other channels (then it is not stored).
    pub derived: bool,
}

impl From<&Channel> for BcChannel {
    fn from(c: &Channel) -> BcChannel {
        BcChannel {
            source: c.source.map(usize::from),
            component: c.component,
            semantic: c.semantic,
            srgb: c.color_space == ColorSpace::Srgb,
            derived: c.derived.is_some(),
        }
    }
}

/// One BC texture of a [`bc_layout`]: some channels of one source map.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BcTexturePlan {
    /// The source map's file name (`source N` without one, `channels k..` for channels
    /// without a source map), with `[k..]` when a map of more than four channels is split.
    pub name: String,
    /// Its format.
    pub format: BcFormat,
    /// The encoder setting it is encoded with (its format's, for its channel count).
    pub preset: BcEncoderPreset,
    /// Whether it is sRGB colour: created, sampled and written to files as the format's
    /// sRGB form (always `false` for BC4 and BC5).
    pub srgb: bool,
    /// The channels it stores, in component order (R, G, B, A).
    pub channels: Vec<usize>,
}

/// The BC textures `profile` makes of `channels` (read from `sources`), in source-map order
/// then channels without a source map; derived channels are left out (module docs).
pub fn bc_layout(
    profile: BcProfile,
    channels: &[BcChannel],
    sources: &[SourceMap],
) -> Vec<BcTexturePlan> {
    let mut keys: Vec<Option<usize>> = channels
        .iter()
        .filter(|c| !c.derived)
        .map(|c| c.source)
        .collect();
    // Source maps in order, channels without one last.
    keys.sort_unstable_by_key(|k| k.unwrap_or(usize::MAX));
    keys.dedup();
    let mut out = Vec::new();
    for key in keys {
        let mut members: Vec<usize> = (0..channels.len())
            .filter(|&i| channels[i].source == key && !channels[i].derived)
            .collect();
        members.sort_by_key(|&i| (channels[i].component, i));
        let name = match key {
            Some(s) => sources
                .get(s)
                .map_or_else(|| format!("source {s}"), |m| m.name.clone()),
            None => "channels".to_string(),
        };
        let split = members.len() > 4 || key.is_none();
        for (k, group) in members.chunks(4).enumerate() {
            let first_component = 4 * k;
            let name = if split {
                format!("{name}[{first_component}..]")
            } else {
                name.clone()
            };
            let first = channels[group[0]];
            let srgb = group.iter().all(|&i| channels[i].srgb);
            let format = profile.format_for(first.semantic, group.len(), srgb);
            let plan = BcTexturePlan {
                name,
                format,
                preset: BcEncoderPreset::of(format, group.len()),
                srgb: srgb && format.has_srgb(),
                channels: group.to_vec(),
            };
            // HighNormals: a three-channel normal map's x, y and z apart.
            match split_normal_map(&plan, channels) {
                Some(pair) if profile == BcProfile::HighNormals => out.extend(pair),
                _ => out.push(plan),
            }
        }
    }
    out
}

/// Whether `members` are the three channels of a linear normal map.
fn is_normal_map(channels: &[BcChannel], members: &[usize]) -> bool {
    members.len() == 3
        && members.iter().all(|&i| {
            channels
                .get(i)
                .is_some_and(|c| c.semantic == Semantic::Normal && !c.srgb)
        })
}

/// At [`BcProfile::HighAdaptive`], the other way to store `plan` (a texture of
/// [`bc_layout`]) if it is a three-channel normal map: BC5 (x, y) and BC4 (z), as
/// [`BcProfile::HighNormals`] stores it. `None` for every other texture and profile.
pub fn split_alternative(
    profile: BcProfile,
    plan: &BcTexturePlan,
    channels: &[BcChannel],
) -> Option<[BcTexturePlan; 2]> {
    if profile != BcProfile::HighAdaptive {
        return None;
    }
    split_normal_map(plan, channels)
}

/// A BC7 texture of a three-channel normal map as BC5 (x, y) and BC4 (z), named
/// `NAME[0..]` and `NAME[2..]`; `None` for any other texture.
fn split_normal_map(plan: &BcTexturePlan, channels: &[BcChannel]) -> Option<[BcTexturePlan; 2]> {
    if plan.format != BcFormat::Bc7 || !is_normal_map(channels, &plan.channels) {
        return None;
    }
    // Channels without a source map are already named `channels[0..]`.
    let base = plan.name.strip_suffix("[0..]").unwrap_or(&plan.name);
    let part = |first: usize, members: &[usize], format| BcTexturePlan {
        name: format!("{base}[{first}..]"),
        format,
        preset: BcEncoderPreset::of(format, members.len()),
        srgb: false,
        channels: members.to_vec(),
    };
    Some([
        part(0, &plan.channels[..2], BcFormat::Bc5),
        part(2, &plan.channels[2..], BcFormat::Bc4),
    ])
}

/// [`BcProfile::HighAdaptive`]'s rule: whether a normal map is stored as BC5 + BC4 rather
/// than BC7, given each encode's summed squared error at mip 0 over its `values` (the mip's
/// texels, not the padding of its last blocks, times the map's three channels), in 8-bit
/// steps: the decoded block's `0..=255` value minus the `0..=255` value the encoder was
/// given.
///
/// The pair costs half as much memory again, so it must at least halve the error (3 dB of
/// that map's PSNR), and BC7's own error must be above one step squared per value: below
/// that both are within 8-bit rounding of their input and the pair's gain does not show
/// against the source maps (`docs/results/experiments/2026-12-17-transcoded-to-bc.md`).
pub fn prefer_split(bc7_squared_error: u64, split_squared_error: u64, values: u64) -> bool {
    bc7_squared_error > values
        && u128::from(split_squared_error) * 2 <= u128::from(bc7_squared_error)
}

#[cfg(test)]
mod tests;
