//! What transcode on load returns: a [`BcMaterial`], its [`BcTexture`]s, and the
//! `wgpu::TextureFormat` of each BC format.

use ntc_format::Channel;
use ntc_format::bc::{BcEncoderPreset, BcFormat, BcProfile};

use crate::decode::ChannelLocation;

/// One texture of a [`BcMaterial`], with every mip.
#[derive(Debug)]
pub struct BcTexture {
    /// The texture ([`BcTexture::wgpu_format`], all mips; `TEXTURE_BINDING | COPY_SRC`).
    pub texture: wgpu::Texture,
    /// A view of all its mips: bind it with a normal sampler.
    pub view: wgpu::TextureView,
    /// Its block format.
    pub format: BcFormat,
    /// The encoder preset it was encoded with (`ntc_format::bc::BcTexturePlan::preset`).
    pub preset: BcEncoderPreset,
    /// Whether it is the format's sRGB form (samplers return linear colour).
    pub srgb: bool,
    /// The material's channels in its R, G, B, A (as many as it stores).
    pub channels: Vec<usize>,
    /// The source map it holds (`ntc_format::bc::BcTexturePlan::name`).
    pub name: String,
}

impl BcTexture {
    /// The `wgpu::TextureFormat` of the texture.
    pub fn wgpu_format(&self) -> wgpu::TextureFormat {
        wgpu_format(self.format, self.srgb)
    }
}

/// The `wgpu::TextureFormat` of a BC format (sRGB where `srgb` and it has one).
pub fn wgpu_format(format: BcFormat, srgb: bool) -> wgpu::TextureFormat {
    use wgpu::TextureFormat as F;
    match (format, srgb && format.has_srgb()) {
        (BcFormat::Bc1, false) => F::Bc1RgbaUnorm,
        (BcFormat::Bc1, true) => F::Bc1RgbaUnormSrgb,
        (BcFormat::Bc3, false) => F::Bc3RgbaUnorm,
        (BcFormat::Bc3, true) => F::Bc3RgbaUnormSrgb,
        (BcFormat::Bc4, _) => F::Bc4RUnorm,
        (BcFormat::Bc5, _) => F::Bc5RgUnorm,
        (BcFormat::Bc7, false) => F::Bc7RgbaUnorm,
        (BcFormat::Bc7, true) => F::Bc7RgbaUnormSrgb,
    }
}

/// A material transcoded to BC textures
/// ([`Runtime::transcode_to_bc`](crate::Runtime::transcode_to_bc)).
#[derive(Debug)]
pub struct BcMaterial {
    /// The profile that chose the formats.
    pub profile: BcProfile,
    /// The textures, in the order of `ntc_format::bc::bc_layout` (at
    /// [`BcProfile::HighAdaptive`], a normal map it stores as BC5 + BC4 is two textures in
    /// its BC7 texture's place).
    pub textures: Vec<BcTexture>,
    /// For each channel, its texture and component; `None` for a channel the material
    /// derives (a normal's z: the renderer computes it from x and y, `channels[c].derived`
    /// says how).
    pub locations: Vec<Option<ChannelLocation>>,
    /// The channels, in the material's order.
    pub channels: Vec<Channel>,
}

impl BcMaterial {
    /// Where channel `channel` is, `None` if it is derived.
    ///
    /// # Panics
    /// If `channel` is not below the channel count.
    pub fn location(&self, channel: usize) -> Option<ChannelLocation> {
        self.locations[channel]
    }

    /// GPU memory of all the textures and their mips, in bytes (whole blocks).
    pub fn memory_bytes(&self) -> u64 {
        self.textures
            .iter()
            .map(|t| {
                let size = t.texture.size();
                (0..t.texture.mip_level_count())
                    .map(|m| {
                        let (w, h) = ntc_format::mip_size(size.width, size.height, m);
                        t.format.image_bytes(w, h)
                    })
                    .sum::<u64>()
            })
            .sum()
    }
}

impl BcMaterial {
    /// The material of `textures`, transcoded with `profile` from a material of `channels`:
    /// each channel's location is the texture and component that holds it.
    pub(crate) fn new(profile: BcProfile, textures: Vec<BcTexture>, channels: &[Channel]) -> Self {
        let mut locations = vec![None; channels.len()];
        for (t, texture) in textures.iter().enumerate() {
            for (component, &c) in texture.channels.iter().enumerate() {
                locations[c] = Some(ChannelLocation {
                    texture: t,
                    component,
                });
            }
        }
        BcMaterial {
            profile,
            textures,
            locations,
            channels: channels.to_vec(),
        }
    }
}
