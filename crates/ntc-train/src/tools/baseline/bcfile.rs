//! Block-compressed texture files engines already load: KTX2 and DDS, one per BC texture,
//! with its whole mip chain ([`bc_files`]: what `ntc decompress --format ktx2|dds` writes).
//!
//! - **DDS** through the `ddsfile` crate: a `DX10` header naming the `DXGI_FORMAT`
//!   ([`BcFormat::dxgi_format`]), mips largest first.
//! - **KTX2** after the Khronos KTX 2.0 specification, with the `ktx2` crate's header,
//!   level index and data format descriptor (its DFD tables know every BC format): one
//!   2D image, no supercompression, the `VkFormat` of [`BcFormat::vk_format`], a `KTXwriter`
//!   key, and the mips stored smallest first at offsets aligned to the block size, as the
//!   specification orders them.

use std::path::Path;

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
/// # Errors
/// A `format` that is not KTX2 or DDS, mips missing from `decoded`.
pub fn bc_files(
    material: &Material,
    decoded: &[Vec<f32>],
    dir: &Path,
    format: OutputFormat,
    profile: BcProfile,
) -> Result<(Vec<OutputImage>, BcEncoded)> {
    let container = match format {
        OutputFormat::Ktx2 => Container::Ktx2,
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

/// A container for block-compressed textures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Container {
    /// Khronos KTX 2.0 (`.ktx2`).
    Ktx2,
    /// DirectDraw Surface with a `DX10` header (`.dds`).
    Dds,
}

impl Container {
    /// The file extension, without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            Container::Ktx2 => "ktx2",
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
            Container::Ktx2 => ktx2_bytes(texture, width, height),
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

fn ktx2_bytes(texture: &BcTexture, width: u32, height: u32) -> Result<Vec<u8>> {
    use ktx2::{Header, Index, LevelIndex, dfd};
    let vk = texture.format.vk_format(texture.srgb);
    let format = ktx2::Format::new(vk).context("VkFormat value")?;
    let (basic, type_size) = dfd::Basic::from_format(format)
        .map_err(|e| anyhow::anyhow!("no data format descriptor for VkFormat {vk}: {e:?}"))?;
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
    // Level data: smallest mip first, each at a multiple of lcm(block bytes, 4).
    let align = texture.format.block_bytes();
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
        let len = texture.mips[m].len();
        index[m] = LevelIndex {
            byte_offset: at as u64,
            byte_length: len as u64,
            uncompressed_byte_length: len as u64,
        };
        at += len;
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
        supercompression_scheme: None,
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
        out.extend_from_slice(&texture.mips[m]);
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
mod tests {
    use super::*;
    use crate::tools::baseline::encode_mips as encode;
    use ntc_format::{
        Addressing, Channel, ColorSpace, Derivation, OutputMapping, SampleFormat, Semantic,
        SourceMap, TextureSet,
    };

    /// A 20x12 set (mips 10x6, 5x3, 2x1, 1x1: padding on every mip but the first): sRGB
    /// colour, a normal map (z derived when `derived`) and a mask.
    fn set(derived: bool) -> (TextureSet, Vec<Vec<f32>>) {
        let channel = |name: &str, semantic, srgb: bool, source: u8, component: u8| Channel {
            name: name.into(),
            semantic,
            color_space: if srgb {
                ColorSpace::Srgb
            } else {
                ColorSpace::Linear
            },
            source: Some(source),
            component,
            mapping: OutputMapping::default(),
            derived: None,
        };
        let mut channels = vec![
            channel("color.r", Semantic::Albedo, true, 0, 0),
            channel("color.g", Semantic::Albedo, true, 0, 1),
            channel("color.b", Semantic::Albedo, true, 0, 2),
            channel("normal.x", Semantic::Normal, false, 1, 0),
            channel("normal.y", Semantic::Normal, false, 1, 1),
            channel("mask", Semantic::Mask, false, 2, 0),
            channel("normal.z", Semantic::Normal, false, 1, 2),
        ];
        if derived {
            channels[6].derived = Some(Derivation::NormalZ { x: 3, y: 4 });
            channels[6].mapping = OutputMapping {
                scale: 0.5,
                offset: 0.5,
            };
        }
        let source = |name: &str, components| SourceMap {
            name: name.into(),
            components,
            sample_format: SampleFormat::U8,
            inverted: 0,
        };
        let t = TextureSet {
            width: 20,
            height: 12,
            mip_count: 5,
            addressing: Addressing::Wrap,
            channels,
            sources: vec![
                source("m_color.png", 3),
                source("m_normal.png", 3),
                source("m_mask.png", 1),
            ],
        };
        let mips = (0..5)
            .map(|m| {
                let (w, h) = t.mip_size(m);
                let mut data = Vec::new();
                for y in 0..h {
                    for x in 0..w {
                        let f = |k: u32| ((x * 7 + y * 13 + k * 31 + m) % 17) as f32 / 16.0;
                        let mut texel = [f(0), f(1), f(2), 0.3 + 0.4 * f(3), 0.5, f(5), 0.0];
                        texel[6] = 0.9;
                        t.derive(&mut texel);
                        data.extend(texel);
                    }
                }
                data
            })
            .collect();
        (t, mips)
    }

    #[test]
    fn ktx2_files_read_back_with_their_format_size_and_every_mip() {
        for (profile, derived) in [
            (BcProfile::Medium, false),
            (BcProfile::High, true),
            (BcProfile::HighNormals, false),
        ] {
            let (t, mips) = set(derived);
            let e = encode(&t, &mips, profile);
            let expect: &[(BcFormat, bool)] = match profile {
                BcProfile::Medium => &[
                    (BcFormat::Bc1, true),
                    (BcFormat::Bc7, false),
                    (BcFormat::Bc4, false),
                ],
                BcProfile::High => &[
                    (BcFormat::Bc7, true),
                    (BcFormat::Bc5, false),
                    (BcFormat::Bc4, false),
                ],
                BcProfile::HighNormals => &[
                    (BcFormat::Bc7, true),
                    (BcFormat::Bc5, false),
                    (BcFormat::Bc4, false),
                    (BcFormat::Bc4, false),
                ],
                BcProfile::HighAdaptive => unreachable!("not in the list above"),
            };
            assert_eq!(e.textures.len(), expect.len());
            for (texture, &(format, srgb)) in e.textures.iter().zip(expect) {
                assert_eq!(
                    (texture.format, texture.srgb),
                    (format, srgb),
                    "{}",
                    texture.name
                );
                let bytes = Container::Ktx2.bytes(texture, 20, 12).unwrap();
                let r = ktx2::Reader::new(&bytes[..]).expect("a valid KTX2 file");
                let h = r.header();
                assert_eq!(h.format.map(|f| f.value()), Some(format.vk_format(srgb)));
                assert_eq!((h.pixel_width, h.pixel_height, h.level_count), (20, 12, 5));
                assert_eq!((h.pixel_depth, h.layer_count, h.face_count), (0, 0, 1));
                assert!(h.supercompression_scheme.is_none());
                let model = match format {
                    BcFormat::Bc1 => ktx2::ColorModel::BC1A,
                    BcFormat::Bc3 => ktx2::ColorModel::BC3,
                    BcFormat::Bc4 => ktx2::ColorModel::BC4,
                    BcFormat::Bc5 => ktx2::ColorModel::BC5,
                    BcFormat::Bc7 => ktx2::ColorModel::BC7,
                };
                assert_eq!(r.color_model(), Some(model));
                let tf = if srgb {
                    ktx2::TransferFunction::SRGB
                } else {
                    ktx2::TransferFunction::Linear
                };
                assert_eq!(r.transfer_function(), Some(tf));
                assert!(r.writer().is_some_and(|w| w.starts_with("ntc-rs")));
                let levels: Vec<&[u8]> = r.levels().map(|l| l.data).collect();
                assert_eq!(levels.len(), 5);
                for (m, level) in levels.iter().enumerate() {
                    assert_eq!(*level, &texture.mips[m][..], "{} mip {m}", texture.name);
                    let (w, h) = t.mip_size(m as u32);
                    assert_eq!(level.len() as u64, format.image_bytes(w, h));
                }
                // Smallest mip first in the file, each at a multiple of the block size.
                let offset = |l: &[u8]| l.as_ptr() as usize - bytes.as_ptr() as usize;
                for m in 1..5 {
                    assert!(offset(levels[m]) < offset(levels[m - 1]));
                }
                assert!(levels.iter().all(|l| offset(l) % format.block_bytes() == 0));
                assert_eq!(offset(levels[0]) + levels[0].len(), bytes.len());
            }
        }
    }

    #[test]
    fn dds_files_read_back_with_their_format_size_and_every_mip() {
        let (t, mips) = set(false);
        for profile in BcProfile::ALL {
            let e = encode(&t, &mips, profile);
            for texture in &e.textures {
                let bytes = Container::Dds.bytes(texture, 20, 12).unwrap();
                let dds = ddsfile::Dds::read(&bytes[..]).expect("a valid DDS file");
                let format = dds.get_dxgi_format().expect("a DX10 header");
                assert_eq!(format as u32, texture.format.dxgi_format(texture.srgb));
                assert_eq!((dds.get_width(), dds.get_height()), (20, 12));
                assert_eq!(dds.get_num_mipmap_levels(), 5);
                assert_eq!(dds.get_data(0).unwrap(), &texture.mips.concat()[..]);
            }
        }
    }

    #[test]
    fn wrong_mip_sizes_are_refused() {
        let (t, mips) = set(false);
        let mut e = encode(&t, &mips, BcProfile::High);
        let texture = &mut e.textures[0];
        texture.mips[2].pop();
        for c in [Container::Ktx2, Container::Dds] {
            let err = c.bytes(texture, 20, 12).unwrap_err().to_string();
            assert!(err.contains("mip 2 (5x3)"), "{err}");
        }
        texture.mips.clear();
        assert!(Container::Ktx2.bytes(texture, 20, 12).is_err());
    }
}
