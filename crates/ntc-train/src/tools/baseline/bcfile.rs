//! Block-compressed texture files engines already load: KTX2 and DDS, one per BC texture,
//! with its whole mip chain ([`bc_files`]: what `ntc decompress --format ktx2|dds` writes).
//!
//! - **DDS** through the `ddsfile` crate: a `DX10` header naming the `DXGI_FORMAT`
//!   ([`BcFormat::dxgi_format`]), mips largest first.
//! - **KTX2** after the Khronos KTX 2.0 specification, with the `ktx2` crate's header,
//!   level index and data format descriptor (its DFD tables know every BC format): one
//!   2D image, the `VkFormat` of [`BcFormat::vk_format`], a `KTXwriter` key, and the mips
//!   stored smallest first, as the specification orders them. Each level is Zstandard
//!   supercompressed ([`Supercompression`]: `supercompressionScheme` 2, the level's
//!   `byteLength` compressed and `uncompressedByteLength` its blocks, the DFD's
//!   `bytesPlane0` 0 as the specification asks of supercompressed data, levels unpadded),
//!   or stored as they are at offsets aligned to the block size.

use std::fmt;
use std::path::Path;
use std::str::FromStr;

use anyhow::{Context as _, Result, bail, ensure};
use ntc_format::Material;
use ntc_format::bc::{BcFormat, BcProfile};

use super::{BcEncoded, BcTexture, encode_mips};
use crate::io::decompress::{OutputFormat, OutputImage};

/// The block-compressed files of `material` for its decoded mips (`decoded[m]`
/// channel-interleaved, every mip): one `<map>.ktx2` or `.dds` per BC texture of `profile`'s
/// layout ([`ntc_format::bc::bc_layout`]), with its whole mip chain, in the sRGB form of its
/// format where the map is sRGB colour. Components are written as the source map stored
/// them (inverted where its mask says so, as [`crate::io::decompress::images`] does); a derived channel is not
/// written (a normal map whose z is derived becomes a BC5 file of x and y). Returns the
/// files and the encoded textures.
///
/// KTX2 files are supercompressed as `supercompression` says (DDS has no such thing).
///
/// # Errors
/// A `format` that is not KTX2 or DDS, mips missing from `decoded`.
pub fn bc_files(
    material: &Material,
    decoded: &[Vec<f32>],
    dir: &Path,
    format: OutputFormat,
    profile: BcProfile,
    supercompression: Supercompression,
) -> Result<(Vec<OutputImage>, BcEncoded)> {
    let container = match format {
        OutputFormat::Ktx2 => Container::Ktx2(supercompression),
        OutputFormat::Dds => Container::Dds,
        _ => bail!("{format} is not a block-compressed container: choose ktx2 or dds"),
    };
    let t = &material.texture_set;
    ensure!(
        decoded.len() == t.mip_count as usize,
        "{} of {} mips decoded: block-compressed files hold every mip",
        decoded.len(),
        t.mip_count
    );
    // Stored values, inverted back where the source map stored 1 - v.
    let c = t.channels.len();
    let flips: Vec<usize> = (0..c)
        .filter(|&i| {
            let ch = &t.channels[i];
            ch.derived.is_none()
                && ch
                    .source
                    .and_then(|s| t.sources.get(usize::from(s)))
                    .is_some_and(|s| s.inverted >> ch.component & 1 == 1)
        })
        .collect();
    let encoded = if flips.is_empty() {
        encode_mips(t, decoded, profile)
    } else {
        let values: Vec<Vec<f32>> = decoded
            .iter()
            .map(|m| {
                let mut m = m.clone();
                for texel in m.chunks_exact_mut(c) {
                    for &i in &flips {
                        texel[i] = 1.0 - texel[i];
                    }
                }
                m
            })
            .collect();
        encode_mips(t, &values, profile)
    };
    let mut out = Vec::new();
    for texture in &encoded.textures {
        // "Bricks_color.png" -> "Bricks_color"; a split map "set.png[4..]" -> "set_4".
        let (file, part) = match texture.name.split_once('[') {
            Some((file, rest)) => (file, Some(rest.trim_end_matches("..]"))),
            None => (texture.name.as_str(), None),
        };
        let stem = Path::new(file).file_stem().map_or_else(
            || "channels".to_string(),
            |s| s.to_string_lossy().into_owned(),
        );
        let name = match part {
            Some(k) => format!("{stem}_{k}.{}", container.extension()),
            None => format!("{stem}.{}", container.extension()),
        };
        out.push(OutputImage {
            path: dir.join(name),
            bytes: container.bytes(texture, t.width, t.height)?,
        });
    }
    Ok((out, encoded))
}

/// How a KTX2 file stores its levels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Supercompression {
    /// The blocks as they are.
    None,
    /// Each level compressed with Zstandard at this level (zstd's 0 is its own default).
    Zstd(i32),
}

impl Supercompression {
    /// What `ntc decompress --format ktx2` writes unless told otherwise (docs/RESULTS.md has
    /// what it saves).
    pub const DEFAULT: Supercompression = Supercompression::Zstd(19);
}

impl Default for Supercompression {
    fn default() -> Self {
        Supercompression::DEFAULT
    }
}

impl fmt::Display for Supercompression {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Supercompression::None => f.write_str("none"),
            Supercompression::Zstd(level) => write!(f, "zstd level {level}"),
        }
    }
}

impl FromStr for Supercompression {
    type Err = String;

    /// `none`, or a zstd level (`1` to `22`, `0` for zstd's default, negative for its
    /// fastest modes).
    fn from_str(s: &str) -> Result<Self, String> {
        if s.eq_ignore_ascii_case("none") {
            return Ok(Supercompression::None);
        }
        let range = zstd::compression_level_range();
        match s.trim().parse::<i32>() {
            Ok(level) if range.contains(&level) => Ok(Supercompression::Zstd(level)),
            _ => Err(format!(
                "{s:?} is not a zstd level ({} to {}, 0 for zstd's default) or none",
                range.start(),
                range.end()
            )),
        }
    }
}

/// A container for block-compressed textures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Container {
    /// Khronos KTX 2.0 (`.ktx2`), its levels supercompressed or not.
    Ktx2(Supercompression),
    /// DirectDraw Surface with a `DX10` header (`.dds`).
    Dds,
}

impl Container {
    /// The file extension, without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            Container::Ktx2(_) => "ktx2",
            Container::Dds => "dds",
        }
    }

    /// The file of `texture` (mip 0 is `width x height`) in this container.
    ///
    /// # Errors
    /// A texture whose mips do not have the sizes of a full chain from `width x height`.
    pub fn bytes(self, texture: &BcTexture, width: u32, height: u32) -> Result<Vec<u8>> {
        check_mips(texture, width, height)?;
        match self {
            Container::Ktx2(sc) => ktx2_bytes(texture, width, height, sc),
            Container::Dds => dds_bytes(texture, width, height),
        }
    }
}

fn check_mips(texture: &BcTexture, width: u32, height: u32) -> Result<()> {
    ensure!(
        !texture.mips.is_empty(),
        "{}: no mips to write",
        texture.name
    );
    for (m, blocks) in texture.mips.iter().enumerate() {
        let (w, h) = ntc_format::mip_size(width, height, m as u32);
        ensure!(
            blocks.len() as u64 == texture.format.image_bytes(w, h),
            "{}: mip {m} ({w}x{h}) has {} bytes of {}, not {}",
            texture.name,
            blocks.len(),
            texture.format.name(),
            texture.format.image_bytes(w, h)
        );
    }
    Ok(())
}

fn ktx2_bytes(
    texture: &BcTexture,
    width: u32,
    height: u32,
    supercompression: Supercompression,
) -> Result<Vec<u8>> {
    use ktx2::{Header, Index, LevelIndex, dfd};
    let vk = texture.format.vk_format(texture.srgb);
    let format = ktx2::Format::new(vk).context("VkFormat value")?;
    let (mut basic, type_size) = dfd::Basic::from_format(format)
        .map_err(|e| anyhow::anyhow!("no data format descriptor for VkFormat {vk}: {e:?}"))?;
    // Each level's bytes as stored: the blocks, or their zstd frame.
    let (levels_data, scheme): (Vec<std::borrow::Cow<'_, [u8]>>, _) = match supercompression {
        Supercompression::None => (texture.mips.iter().map(|m| m[..].into()).collect(), None),
        Supercompression::Zstd(level) => {
            let frames = texture
                .mips
                .iter()
                .map(|m| zstd::bulk::compress(m, level).map(Into::into))
                .collect::<std::io::Result<_>>()
                .with_context(|| format!("{}: zstd level {level}", texture.name))?;
            // Supercompressed data is unsized: bytesPlane0 is 0 (KTX 2.0, 3.10.2).
            basic.bytes_planes = [0; 8];
            (frames, Some(ktx2::SupercompressionScheme::Zstandard))
        }
    };
    let block = dfd::Block::Basic(basic).to_vec();
    let mut dfd = Vec::with_capacity(4 + block.len());
    dfd.extend_from_slice(&(4 + block.len() as u32).to_le_bytes());
    dfd.extend_from_slice(&block);

    // One key/value pair: length, "KTXwriter\0", the writer's name and NUL, padded to 4.
    let mut kvd = Vec::new();
    let pair = format!("KTXwriter\0ntc-rs {}\0", env!("CARGO_PKG_VERSION"));
    kvd.extend_from_slice(&(pair.len() as u32).to_le_bytes());
    kvd.extend_from_slice(pair.as_bytes());
    kvd.resize(kvd.len().next_multiple_of(4), 0);

    let levels = texture.mips.len();
    let dfd_offset = Header::LENGTH + levels * LevelIndex::LENGTH;
    let kvd_offset = dfd_offset + dfd.len();
    // Level data: smallest mip first, each at a multiple of lcm(block bytes, 4), or
    // unpadded when supercompressed.
    let align = match scheme {
        None => texture.format.block_bytes(),
        Some(_) => 1,
    };
    let mut at = (kvd_offset + kvd.len()).next_multiple_of(align);
    let mut index = vec![
        LevelIndex {
            byte_offset: 0,
            byte_length: 0,
            uncompressed_byte_length: 0,
        };
        levels
    ];
    for m in (0..levels).rev() {
        let len = levels_data[m].len();
        index[m] = LevelIndex {
            byte_offset: at as u64,
            byte_length: len as u64,
            uncompressed_byte_length: texture.mips[m].len() as u64,
        };
        at = (at + len).next_multiple_of(align);
    }
    let header = Header {
        format: Some(format),
        type_size,
        pixel_width: width,
        pixel_height: height,
        pixel_depth: 0,
        layer_count: 0,
        face_count: 1,
        level_count: levels as u32,
        supercompression_scheme: scheme,
        index: Index {
            dfd_byte_offset: dfd_offset as u32,
            dfd_byte_length: dfd.len() as u32,
            kvd_byte_offset: kvd_offset as u32,
            kvd_byte_length: kvd.len() as u32,
            sgd_byte_offset: 0,
            sgd_byte_length: 0,
        },
    };
    let mut out = Vec::with_capacity(at);
    out.extend_from_slice(&header.as_bytes());
    for level in &index {
        out.extend_from_slice(&level.as_bytes());
    }
    out.extend_from_slice(&dfd);
    out.extend_from_slice(&kvd);
    for m in (0..levels).rev() {
        out.resize(index[m].byte_offset as usize, 0);
        out.extend_from_slice(&levels_data[m]);
    }
    Ok(out)
}

fn dds_bytes(texture: &BcTexture, width: u32, height: u32) -> Result<Vec<u8>> {
    use ddsfile::{AlphaMode, D3D10ResourceDimension, Dds, DxgiFormat, NewDxgiParams};
    let srgb = texture.srgb;
    let format = match texture.format {
        BcFormat::Bc1 if srgb => DxgiFormat::BC1_UNorm_sRGB,
        BcFormat::Bc1 => DxgiFormat::BC1_UNorm,
        BcFormat::Bc3 if srgb => DxgiFormat::BC3_UNorm_sRGB,
        BcFormat::Bc3 => DxgiFormat::BC3_UNorm,
        BcFormat::Bc4 => DxgiFormat::BC4_UNorm,
        BcFormat::Bc5 => DxgiFormat::BC5_UNorm,
        BcFormat::Bc7 if srgb => DxgiFormat::BC7_UNorm_sRGB,
        BcFormat::Bc7 => DxgiFormat::BC7_UNorm,
    };
    debug_assert_eq!(format as u32, texture.format.dxgi_format(srgb));
    let alpha_mode = if texture.format.components() == 4 && texture.channels.len() == 4 {
        AlphaMode::Straight
    } else {
        AlphaMode::Opaque
    };
    let mut dds = Dds::new_dxgi(NewDxgiParams {
        height,
        width,
        depth: None,
        format,
        mipmap_levels: Some(texture.mips.len() as u32),
        array_layers: None,
        caps2: None,
        is_cubemap: false,
        resource_dimension: D3D10ResourceDimension::Texture2D,
        alpha_mode,
    })
    .with_context(|| format!("{}: cannot make a DDS header", texture.name))?;
    let data: Vec<u8> = texture.mips.concat();
    ensure!(
        data.len() == dds.data.len(),
        "{}: {} bytes of blocks, DDS expects {}",
        texture.name,
        data.len(),
        dds.data.len()
    );
    dds.data = data;
    let mut out = Vec::new();
    dds.write(&mut out)
        .with_context(|| format!("{}: cannot write DDS", texture.name))?;
    Ok(out)
}

#[cfg(test)]
mod tests;
