//! The Basis Universal baselines (`basis-uastc`, `basis-etc1s`; feature `basis`): each BC
//! texture of a profile's layout ([`ntc_format::bc::bc_layout`]) encoded as a `.basis` file
//! by basisu 1.16 (the `basis-universal` crate), transcoded at load to that texture's BC
//! format as a game would, and measured as the GPU then samples it, by the same definitions
//! as every other row (`docs/MODEL.md`).
//!
//! - `basis-uastc` follows bc-high's layout (UASTC transcoded to BC7, BC5 for two-channel
//!   maps, BC4 for one), at UASTC level [`UASTC_LEVEL`] with RDO at quality scalar
//!   [`UASTC_RDO`]; on disk its file after zstd at level [`ZSTD_LEVEL`], as studios ship it.
//! - `basis-etc1s` follows bc-medium's (BC1, BC3, BC4, BC5; BC7 for normal maps), at ETC1S
//!   quality [`ETC1S_QUALITY`]; on disk its file as it is (ETC1S is entropy-coded already).
//!
//! Every mip of the reference chain is given to the encoder (basisu generates none); sRGB
//! colour is flagged sRGB (perceptual metrics), linear maps are linear, normal maps use the
//! encoder's normal-map settings (basisu's `-normal_map`: linear metrics, no selector or
//! endpoint RDO). One-channel maps go in as grey (R = G = B); two-channel maps as
//! X in RGB and Y in alpha, where basisu's BC5 transcode reads them.

use std::time::Instant;

use anyhow::{Context as _, Result, bail, ensure};
use basis_universal::{
    BasisTextureFormat, ColorSpace, Compressor, CompressorParams, TranscodeParameters, Transcoder,
    TranscoderTextureFormat,
};
use block_compression::decode::decompress_blocks_as_rgba8;
use ntc_format::Semantic;
use ntc_format::bc::{BcChannel, BcEncoderPreset, BcFormat, BcTexturePlan, bc_layout};

use super::{BasisMode, BcTexture, encoder_variant, write_back};
use crate::eval::{self, Codec, Measurement, TextureBytes};
use crate::io::load::TextureSetData;

/// The basisu version the `basis-universal` crate builds.
pub const BASISU_VERSION: &str = "1.16";
/// UASTC pack level (0 fastest to 4 slowest; 2 is basisu's default).
pub const UASTC_LEVEL: u32 = basis_universal::UASTC_QUALITY_DEFAULT;
/// UASTC RDO quality scalar (basisu's `-uastc_rdo_l`; its default 1.0, with its default
/// dictionary of 4096 bytes): higher is smaller after zstd and lower in quality.
pub const UASTC_RDO: f32 = 1.0;
/// ETC1S quality (1 to 255; 128 is basisu's default).
pub const ETC1S_QUALITY: u32 = basis_universal::ETC1S_QUALITY_DEFAULT;
/// The zstd level a UASTC file is shipped at (as the KTX2 files' [`super::bcfile`]).
pub const ZSTD_LEVEL: i32 = 19;

/// The encoder's settings; [`Default`] is the module's constants, what `ntc report` runs
/// (`ntc eval --uastc-rdo`, `--etc1s-quality` choose others).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BasisSettings {
    /// UASTC pack level, 0 to 4.
    pub uastc_level: u32,
    /// UASTC RDO quality scalar (0.001 to 50), or `None` for no RDO.
    pub uastc_rdo: Option<f32>,
    /// ETC1S quality, 1 to 255.
    pub etc1s_quality: u32,
}

impl Default for BasisSettings {
    fn default() -> Self {
        BasisSettings {
            uastc_level: UASTC_LEVEL,
            uastc_rdo: Some(UASTC_RDO),
            etc1s_quality: ETC1S_QUALITY,
        }
    }
}

impl BasisSettings {
    /// Checks every setting against basisu's ranges (the crate asserts on them).
    ///
    /// # Errors
    /// The first setting out of its range, named.
    pub fn check(&self) -> Result<()> {
        ensure!(
            (basis_universal::UASTC_QUALITY_MIN..=basis_universal::UASTC_QUALITY_MAX)
                .contains(&self.uastc_level),
            "UASTC level {} is not in 0..=4",
            self.uastc_level
        );
        if let Some(r) = self.uastc_rdo {
            ensure!(
                (0.001..=50.0).contains(&r),
                "UASTC RDO quality scalar {r} is not in 0.001..=50"
            );
        }
        ensure!(
            (basis_universal::ETC1S_QUALITY_MIN..=basis_universal::ETC1S_QUALITY_MAX)
                .contains(&self.etc1s_quality),
            "ETC1S quality {} is not in 1..=255",
            self.etc1s_quality
        );
        Ok(())
    }
}

/// One texture: its `.basis` file, the bytes it ships as, and its transcode.
#[derive(Clone, Debug)]
pub struct BasisTexture {
    /// The `.basis` file.
    pub file: Vec<u8>,
    /// Bytes on disk: the file zstd'd for UASTC, as it is for ETC1S.
    pub disk_bytes: u64,
    /// The BC texture it transcodes to (what the GPU holds).
    pub bc: BcTexture,
}

/// A texture set encoded by a Basis mode, and what a GPU would sample after transcoding.
#[derive(Clone, Debug)]
pub struct BasisEncoded {
    /// The mode.
    pub mode: BasisMode,
    /// One texture per BC texture of the mode's layout.
    pub textures: Vec<BasisTexture>,
    /// The decoded mips, channel-interleaved like [`TextureSetData::mips`].
    pub decoded: Vec<Vec<f32>>,
}

/// Encodes `set` with `mode`, transcodes and measures it: on disk the `.basis` files (zstd'd
/// for UASTC), in memory the BC blocks, the encode time (with zstd; the transcode is not
/// in it). basisu runs on as many threads as the current rayon pool has.
///
/// # Errors
/// basisu failing to encode or transcode a texture.
pub fn measure(
    name: impl Into<String>,
    set: &TextureSetData,
    mode: BasisMode,
) -> Result<Measurement> {
    measure_with(name, set, mode, &BasisSettings::default())
}

/// [`measure`] with `settings`.
///
/// # Errors
/// A setting out of basisu's range, or basisu failing to encode or transcode a texture.
pub fn measure_with(
    name: impl Into<String>,
    set: &TextureSetData,
    mode: BasisMode,
    settings: &BasisSettings,
) -> Result<Measurement> {
    let start = Instant::now();
    let encoded = encode_with(set, mode, settings)?;
    let seconds = start.elapsed().as_secs_f64();
    let disk: u64 = encoded.textures.iter().map(|t| t.disk_bytes).sum();
    let memory: u64 = encoded.textures.iter().map(|t| t.bc.bytes()).sum();
    let codec = Codec::Basis {
        mode: mode.name().to_string(),
    };
    let quality = eval::quality(set, &encoded.decoded);
    let mut m = Measurement::new(name, codec, set, disk, &quality);
    m.set_rates(disk, memory);
    m.seconds = Some(seconds);
    m.textures = encoded
        .textures
        .iter()
        .map(|t| TextureBytes {
            map: t.bc.name.clone(),
            format: format!("{} {}", source_format(mode), t.bc.format.name()),
            bytes: t.bc.bytes(),
        })
        .collect();
    Ok(m)
}

/// `UASTC` or `ETC1S`.
fn source_format(mode: BasisMode) -> &'static str {
    match mode {
        BasisMode::Uastc => "UASTC",
        BasisMode::Etc1s => "ETC1S",
    }
}

/// Encodes every mip of `set` with `mode` and transcodes it (module docs).
///
/// # Errors
/// basisu failing to encode or transcode a texture.
pub fn encode(set: &TextureSetData, mode: BasisMode) -> Result<BasisEncoded> {
    encode_with(set, mode, &BasisSettings::default())
}

/// [`encode`] with `settings`.
///
/// # Errors
/// A setting out of basisu's range, a set too large for it, basisu failing to encode or
/// transcode a texture.
pub fn encode_with(
    set: &TextureSetData,
    mode: BasisMode,
    settings: &BasisSettings,
) -> Result<BasisEncoded> {
    settings.check()?;
    let most = basis_universal::TEXTURE_DIMENSION_MAX;
    ensure!(
        set.width <= most && set.height <= most,
        "Basis Universal encodes textures of at most {most} texels a side, not {}x{}",
        set.width,
        set.height
    );
    let t = crate::model::texture_set_of(set, set.mips.len() as u32, Default::default());
    let c = t.channels.len();
    let channels: Vec<BcChannel> = t.channels.iter().map(BcChannel::from).collect();
    let mut decoded: Vec<Vec<f32>> = set.mips.iter().map(|m| vec![0.0; m.data.len()]).collect();
    let mut textures = Vec::new();
    for plan in bc_layout(mode.layout(), &channels, &t.sources) {
        let normal = plan.channels.len() >= 2
            && plan
                .channels
                .iter()
                .all(|&i| channels[i].semantic == Semantic::Normal && !channels[i].srgb);
        let images: Vec<(u32, u32, Vec<u8>)> = set
            .mips
            .iter()
            .map(|m| (m.width, m.height, rgba8(&plan, &m.data, c)))
            .collect();
        let file = encode_file(&images, mode, settings, plan.srgb, normal)
            .with_context(|| format!("Basis Universal encoding {}", plan.name))?;
        let disk_bytes = match mode {
            BasisMode::Uastc => zstd::bulk::compress(&file, ZSTD_LEVEL)
                .context("zstd of a UASTC file")?
                .len() as u64,
            BasisMode::Etc1s => file.len() as u64,
        };
        let mips = transcode(&file, plan.format, &images)
            .with_context(|| format!("Basis Universal transcoding {}", plan.name))?;
        let variant = encoder_variant(BcEncoderPreset::of(plan.format, plan.channels.len()));
        for ((w, h, _), (blocks, out)) in images.iter().zip(mips.iter().zip(&mut decoded)) {
            let (pw, ph) = (w.div_ceil(4) * 4, h.div_ceil(4) * 4);
            let mut back = vec![0u8; pw as usize * ph as usize * 4];
            decompress_blocks_as_rgba8(variant, pw, ph, blocks, &mut back);
            write_back(&back, *w as usize, &plan.channels, c, out);
        }
        textures.push(BasisTexture {
            file,
            disk_bytes,
            bc: BcTexture {
                name: plan.name,
                format: plan.format,
                srgb: plan.srgb,
                channels: plan.channels,
                mips,
            },
        });
    }
    if t.channels.iter().any(|ch| ch.derived.is_some()) {
        for out in &mut decoded {
            out.chunks_exact_mut(c).for_each(|texel| t.derive(texel));
        }
    }
    Ok(BasisEncoded {
        mode,
        textures,
        decoded,
    })
}

/// RGBA8 of `plan`'s channels of one mip (`c` channels a texel): one channel as grey, two
/// as X in RGB and Y in alpha for BC5 (X, Y in R, G for BC7), three or four as they are.
fn rgba8(plan: &BcTexturePlan, data: &[f32], c: usize) -> Vec<u8> {
    let q = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    let k = plan.channels.len();
    data.chunks_exact(c)
        .flat_map(|texel| {
            let v = |i: usize| q(texel[plan.channels[i]]);
            match (k, plan.format) {
                (1, _) => [v(0), v(0), v(0), 255],
                (2, BcFormat::Bc5) => [v(0), v(0), v(0), v(1)],
                (2, _) => [v(0), v(1), 0, 255],
                (3, _) => [v(0), v(1), v(2), 255],
                _ => [v(0), v(1), v(2), v(3)],
            }
        })
        .collect()
}

/// A `.basis` file of `images` (mip 0 first, RGBA8) in `mode`.
fn encode_file(
    images: &[(u32, u32, Vec<u8>)],
    mode: BasisMode,
    settings: &BasisSettings,
    srgb: bool,
    normal: bool,
) -> Result<Vec<u8>> {
    let mut params = CompressorParams::new();
    match mode {
        BasisMode::Uastc => {
            params.set_basis_format(BasisTextureFormat::UASTC4x4);
            params.set_uastc_quality_level(settings.uastc_level);
            params.set_rdo_uastc(settings.uastc_rdo);
        }
        BasisMode::Etc1s => {
            params.set_basis_format(BasisTextureFormat::ETC1S);
            params.set_etc1s_quality_level(settings.etc1s_quality);
        }
    }
    params.set_color_space(if srgb {
        ColorSpace::Srgb
    } else {
        ColorSpace::Linear
    });
    if normal {
        params.tune_for_normal_maps();
    }
    params.set_generate_mipmaps(false);
    let Some(((w, h, first), rest)) = images.split_first() else {
        bail!("no mips to encode");
    };
    params.source_image_mut(0).init(first, *w, *h, 4);
    for (level, (w, h, data)) in rest.iter().enumerate() {
        params
            .source_mipmap_image_mut(0, level as u32)
            .init(data, *w, *h, 4);
    }
    let threads = rayon::current_num_threads().max(1) as u32;
    let mut compressor = Compressor::new(threads);
    // SAFETY: the parameters are the crate's own setters' values within their ranges, and
    // every image was initialised from a buffer of width x height RGBA8 texels.
    unsafe {
        ensure!(compressor.init(&params), "basisu rejected the parameters");
        compressor
            .process()
            .map_err(|e| anyhow::anyhow!("basisu failed: {e:?}"))?;
    }
    Ok(compressor.basis_file().to_vec())
}

/// The blocks of every level of `file` transcoded to `format`.
fn transcode(
    file: &[u8],
    format: BcFormat,
    images: &[(u32, u32, Vec<u8>)],
) -> Result<Vec<Vec<u8>>> {
    let target = match format {
        BcFormat::Bc1 => TranscoderTextureFormat::BC1_RGB,
        BcFormat::Bc3 => TranscoderTextureFormat::BC3_RGBA,
        BcFormat::Bc4 => TranscoderTextureFormat::BC4_R,
        BcFormat::Bc5 => TranscoderTextureFormat::BC5_RG,
        BcFormat::Bc7 => TranscoderTextureFormat::BC7_RGBA,
    };
    let mut transcoder = Transcoder::new();
    transcoder
        .prepare_transcoding(file)
        .map_err(|()| anyhow::anyhow!("basisu cannot read the file it wrote"))?;
    let mut mips = Vec::with_capacity(images.len());
    for (level, (w, h, _)) in images.iter().enumerate() {
        let params = TranscodeParameters {
            image_index: 0,
            level_index: level as u32,
            ..Default::default()
        };
        let blocks = transcoder
            .transcode_image_level(file, target, params)
            .map_err(|e| anyhow::anyhow!("level {level} to {}: {e:?}", format.name()))?;
        let expected = format.image_bytes(*w, *h);
        ensure!(
            blocks.len() as u64 == expected,
            "level {level} transcoded to {} bytes, not {expected}",
            blocks.len()
        );
        mips.push(blocks);
    }
    transcoder.end_transcoding();
    Ok(mips)
}

#[cfg(test)]
mod tests;
