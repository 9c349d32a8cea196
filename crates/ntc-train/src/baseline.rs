//! The block-compression baseline: a texture set encoded the way games ship it today, one
//! BCn texture per source map and per mip, so that NTC figures have a peer measured by the
//! same definitions (`docs/MODEL.md`, "How we measure").
//!
//! The two profiles are the paper's (section 6.1):
//!
//! | map | [`BcProfile::Medium`] | [`BcProfile::High`] |
//! |---|---|---|
//! | 1 channel (roughness, AO, height...) | BC4 | BC4 |
//! | 2 channels | BC5 | BC5 |
//! | 3 channels, normal | BC7 | BC7 |
//! | 3 channels, colour or packed | BC1 | BC7 |
//! | 4 channels | BC3 | BC7 |
//!
//! The encoder is the pure-Rust `block_compression` crate (a port of Intel's ISPC texture
//! compressor; BC7 at its "basic" quality). Every mip of the reference chain is encoded on
//! its own, as a DDS or KTX2 file would carry it; mips whose sides are not multiples of 4
//! are padded by repeating the edge texels and cropped after decoding. Values go in as
//! 8-bit stored values (sRGB colour stays sRGB-encoded, as authored) and are measured as
//! the 8-bit results of a standard decoder, against the full-precision reference.

use block_compression::decode::decompress_blocks_as_rgba8;
use block_compression::encode::compress_rgba8;
use block_compression::{BC7Settings, CompressionVariant};
use ntc_format::Semantic;
use rayon::prelude::*;

use crate::eval::{self, Codec, Measurement, TextureBytes};
use crate::load::TextureSetData;

/// One of the paper's two BC baselines.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BcProfile {
    /// BC1 for colour and packed maps, BC7 for normals, BC4 for single channels.
    Medium,
    /// BC7 for three- and four-channel maps, BC4 for single channels.
    High,
}

impl std::str::FromStr for BcProfile {
    type Err = anyhow::Error;

    fn from_str(s: &str) -> anyhow::Result<BcProfile> {
        BcProfile::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| anyhow::anyhow!("unknown baseline {s:?}: choose bc-medium or bc-high"))
    }
}

impl std::fmt::Display for BcProfile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl BcProfile {
    /// Both profiles, cheaper first.
    pub const ALL: [BcProfile; 2] = [BcProfile::Medium, BcProfile::High];

    /// `bc-medium` or `bc-high`, as the command line spells it.
    pub fn name(self) -> &'static str {
        match self {
            BcProfile::Medium => "bc-medium",
            BcProfile::High => "bc-high",
        }
    }

    /// The format this profile gives a map of `components` channels (1..=4) that means
    /// `semantic`.
    pub fn format_for(self, semantic: Semantic, components: usize) -> BcFormat {
        match (components, self) {
            (1, _) => BcFormat::Bc4,
            (2, _) => BcFormat::Bc5,
            (3, BcProfile::Medium) if semantic != Semantic::Normal => BcFormat::Bc1,
            (3, _) => BcFormat::Bc7,
            (_, BcProfile::Medium) => BcFormat::Bc3,
            (_, BcProfile::High) => BcFormat::Bc7,
        }
    }
}

/// A block format the baseline uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BcFormat {
    /// RGB endpoints 5:6:5, 2-bit indices: 4 bits per texel.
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

    fn variant(self, components: usize) -> CompressionVariant {
        match self {
            BcFormat::Bc1 => CompressionVariant::BC1,
            BcFormat::Bc3 => CompressionVariant::BC3,
            BcFormat::Bc4 => CompressionVariant::BC4,
            BcFormat::Bc5 => CompressionVariant::BC5,
            BcFormat::Bc7 if components == 4 => CompressionVariant::BC7(BC7Settings::alpha_basic()),
            BcFormat::Bc7 => CompressionVariant::BC7(BC7Settings::opaque_basic()),
        }
    }
}

/// One BC texture of the baseline: the channels of one source map (at most four).
#[derive(Clone, Debug)]
pub struct BcTexture {
    /// The source map's file name, with `[k..]` when a map of more than four channels is
    /// split.
    pub name: String,
    /// Its format.
    pub format: BcFormat,
    /// The set's channels it stores, in component order.
    pub channels: Vec<usize>,
    /// The encoded blocks of each mip, mip 0 first, rows of blocks top to bottom.
    pub mips: Vec<Vec<u8>>,
}

impl BcTexture {
    /// Bytes of all its mips.
    pub fn bytes(&self) -> u64 {
        self.mips.iter().map(|m| m.len() as u64).sum()
    }
}

/// A texture set encoded by a BC profile, and what a GPU would read back from it.
#[derive(Clone, Debug)]
pub struct BcEncoded {
    /// The profile.
    pub profile: BcProfile,
    /// One texture per source map.
    pub textures: Vec<BcTexture>,
    /// The decoded mips, channel-interleaved like [`TextureSetData::mips`].
    pub decoded: Vec<Vec<f32>>,
}

impl BcEncoded {
    /// Bytes of every block of every texture and mip (no container headers).
    pub fn bytes(&self) -> u64 {
        self.textures.iter().map(BcTexture::bytes).sum()
    }

    /// Bits per texel per channel of mip 0, the project's BPPC.
    pub fn bppc(&self, set: &TextureSetData) -> f64 {
        ntc_format::bppc(self.bytes(), set.width, set.height, set.channel_count())
    }
}

/// Groups the set's channels into BC textures: by source map, in component order, at most
/// four per texture.
fn texture_layout(set: &TextureSetData) -> Vec<(String, Vec<usize>)> {
    let mut sources: Vec<usize> = set.channels.iter().map(|c| c.source).collect();
    sources.sort_unstable();
    sources.dedup();
    let mut out = Vec::new();
    for s in sources {
        let mut channels: Vec<usize> = (0..set.channel_count())
            .filter(|&i| set.channels[i].source == s)
            .collect();
        channels.sort_by_key(|&i| set.channels[i].component);
        let name = set
            .sources
            .get(s)
            .map_or_else(|| format!("source {s}"), |m| m.name.clone());
        let split = channels.len() > 4;
        for (k, group) in channels.chunks(4).enumerate() {
            let name = if split {
                format!("{name}[{}..]", 4 * k)
            } else {
                name.clone()
            };
            out.push((name, group.to_vec()));
        }
    }
    out
}

/// Encodes `set` with `profile` and measures it (PSNR, bytes, BPPC, each texture's format
/// and bytes, the encode time), on the threads of the current rayon pool.
pub fn measure(name: impl Into<String>, set: &TextureSetData, profile: BcProfile) -> Measurement {
    let start = std::time::Instant::now();
    let encoded = encode(set, profile);
    let seconds = start.elapsed().as_secs_f64();
    let codec = Codec::Bc {
        profile: profile.name().to_string(),
    };
    let quality = eval::quality(set, &encoded.decoded);
    let mut m = Measurement::new(name, codec, set, encoded.bytes(), &quality);
    m.seconds = Some(seconds);
    m.ntc_target_bppc = Some(m.bppc / 3.0);
    m.textures = encoded
        .textures
        .iter()
        .map(|t| TextureBytes {
            map: t.name.clone(),
            format: t.format.name().to_string(),
            bytes: t.bytes(),
        })
        .collect();
    m
}

/// Encodes every mip of `set` with `profile`, on the threads of the current rayon pool.
pub fn encode(set: &TextureSetData, profile: BcProfile) -> BcEncoded {
    let c = set.channel_count();
    let mut decoded: Vec<Vec<f32>> = set.mips.iter().map(|m| vec![0.0; m.data.len()]).collect();
    let mut textures = Vec::new();
    for (name, channels) in texture_layout(set) {
        let semantic = set.channels[channels[0]].semantic;
        let format = profile.format_for(semantic, channels.len());
        let variant = format.variant(channels.len());
        let mut mips = Vec::with_capacity(set.mips.len());
        for (mip, out) in set.mips.iter().zip(&mut decoded) {
            let (w, h) = (mip.width as usize, mip.height as usize);
            let (pw, ph) = (w.div_ceil(4) * 4, h.div_ceil(4) * 4);
            // RGBA8 of this texture's channels, edge texels repeated into the padding;
            // absent components are 0 (alpha 255).
            let mut rgba = vec![0u8; pw * ph * 4];
            rgba.par_chunks_mut(pw * 4)
                .enumerate()
                .for_each(|(y, row)| {
                    let src_row = y.min(h - 1) * w;
                    for (x, px) in row.chunks_exact_mut(4).enumerate() {
                        let texel = &mip.data[(src_row + x.min(w - 1)) * c..][..c];
                        px[3] = 255;
                        for (k, &ch) in channels.iter().enumerate() {
                            px[k] = (texel[ch].clamp(0.0, 1.0) * 255.0).round() as u8;
                        }
                    }
                });
            let blocks = encode_rgba8(variant, &rgba, pw, ph);
            let mut back = vec![0u8; pw * ph * 4];
            decompress_blocks_as_rgba8(variant, pw as u32, ph as u32, &blocks, &mut back);
            out.par_chunks_mut(w * c).enumerate().for_each(|(y, row)| {
                for (x, texel) in row.chunks_exact_mut(c).enumerate() {
                    let px = &back[(y * pw + x) * 4..][..4];
                    for (k, &ch) in channels.iter().enumerate() {
                        texel[ch] = f32::from(px[k]) / 255.0;
                    }
                }
            });
            mips.push(blocks);
        }
        textures.push(BcTexture {
            name,
            format,
            channels,
            mips,
        });
    }
    BcEncoded {
        profile,
        textures,
        decoded,
    }
}

/// Block rows per parallel task: 16 texel rows.
const BLOCK_ROWS_PER_TASK: usize = 4;

/// Encodes a `w x h` RGBA8 image (sides multiples of 4) in parallel strips of block rows.
fn encode_rgba8(variant: CompressionVariant, rgba: &[u8], w: usize, h: usize) -> Vec<u8> {
    let row_bytes = variant.blocks_byte_size(w as u32, 4);
    let mut blocks = vec![0u8; row_bytes * (h / 4)];
    blocks
        .par_chunks_mut(row_bytes * BLOCK_ROWS_PER_TASK)
        .enumerate()
        .for_each(|(task, out)| {
            let rows = out.len() / row_bytes;
            let first = task * BLOCK_ROWS_PER_TASK * 4;
            let texels = &rgba[first * w * 4..(first + rows * 4) * w * 4];
            compress_rgba8(
                variant,
                texels,
                out,
                w as u32,
                rows as u32 * 4,
                w as u32 * 4,
            );
        });
    blocks
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bench::synthetic_set;
    use crate::eval;
    use crate::load::{ChannelInfo, Mip, mip_chain};
    use ntc_format::{ColorSpace, SampleFormat, SourceMap};

    /// A `w x h` set like a real material: correlated colour (3), the normal map of a
    /// smooth height field (3), and roughness (1).
    fn material(w: u32, h: u32) -> TextureSetData {
        use std::f32::consts::TAU;
        let mut data = Vec::new();
        for y in 0..h {
            for x in 0..w {
                let (u, v) = (x as f32 / w as f32, y as f32 / h as f32);
                let f = 0.5 + 0.3 * (TAU * (u + 0.5 * v)).sin() * (TAU * v).cos();
                let (dx, dy) = ((TAU * u).cos() * 0.4, (TAU * 2.0 * v).sin() * 0.4);
                let n = (dx * dx + dy * dy + 1.0).sqrt();
                data.extend([f, 0.8 * f + 0.1, 0.6 * f + 0.2]);
                data.extend([0.5 + 0.5 * dx / n, 0.5 + 0.5 * dy / n, 0.5 + 0.5 / n]);
                data.push(0.3 + 0.4 * (TAU * (2.0 * u - v)).sin().abs());
            }
        }
        let base = TextureSetData {
            width: w,
            height: h,
            channels: vec![],
            sources: vec![],
            mips: mip_chain(
                Mip {
                    width: w,
                    height: h,
                    data,
                },
                7,
            ),
        };
        let kinds = [
            (Semantic::Albedo, 0, 0),
            (Semantic::Albedo, 0, 1),
            (Semantic::Albedo, 0, 2),
            (Semantic::Normal, 1, 0),
            (Semantic::Normal, 1, 1),
            (Semantic::Normal, 1, 2),
            (Semantic::Roughness, 2, 0),
        ];
        let channels = kinds
            .iter()
            .enumerate()
            .map(|(i, &(semantic, source, component))| ChannelInfo {
                name: format!("c{i}"),
                semantic,
                color_space: ColorSpace::Linear,
                source,
                component,
                derived: None,
            })
            .collect();
        let source = |name: &str, components| SourceMap {
            name: name.into(),
            components,
            sample_format: SampleFormat::U8,
            inverted: 0,
        };
        TextureSetData {
            channels,
            sources: vec![
                source("t_color.png", 3),
                source("t_normal.png", 3),
                source("t_roughness.png", 1),
            ],
            ..base
        }
    }

    fn blocks(w: u32, h: u32) -> u64 {
        u64::from(w.div_ceil(4) * h.div_ceil(4))
    }

    #[test]
    fn profiles_choose_the_papers_formats() {
        use BcFormat::*;
        let m = BcProfile::Medium;
        let h = BcProfile::High;
        assert_eq!(m.format_for(Semantic::Albedo, 3), Bc1);
        assert_eq!(m.format_for(Semantic::Normal, 3), Bc7);
        assert_eq!(m.format_for(Semantic::Roughness, 1), Bc4);
        assert_eq!(m.format_for(Semantic::Albedo, 4), Bc3);
        assert_eq!(h.format_for(Semantic::Albedo, 3), Bc7);
        assert_eq!(h.format_for(Semantic::Normal, 3), Bc7);
        assert_eq!(h.format_for(Semantic::Albedo, 4), Bc7);
        assert_eq!(h.format_for(Semantic::Height, 1), Bc4);
        assert_eq!(h.format_for(Semantic::Other, 2), Bc5);
    }

    #[test]
    fn sizes_count_every_block_of_every_mip() {
        let set = material(16, 8);
        for profile in BcProfile::ALL {
            let e = encode(&set, profile);
            assert_eq!(e.textures.len(), 3);
            let per_texel: u64 = e
                .textures
                .iter()
                .map(|t| t.format.block_bytes() as u64)
                .sum();
            let blocks_all: u64 = set.mips.iter().map(|m| blocks(m.width, m.height)).sum();
            // 16x8, 8x4, 4x2, 2x1, 1x1: 8 + 2 + 1 + 1 + 1 blocks.
            assert_eq!(blocks_all, 13);
            assert_eq!(e.bytes(), per_texel * blocks_all);
            let bppc = e.bytes() as f64 * 8.0 / (16.0 * 8.0 * 7.0);
            assert_eq!(e.bppc(&set), bppc);
        }
        // Medium: BC1 + BC7 + BC4 = 8 + 16 + 8 bytes a block; high: 16 + 16 + 8.
        assert_eq!(encode(&set, BcProfile::Medium).bytes(), 32 * 13);
        assert_eq!(encode(&set, BcProfile::High).bytes(), 40 * 13);
    }

    #[test]
    fn decoded_values_are_close_and_padding_is_cropped() {
        // Odd sizes: every mip but 1x1 needs padding on some side.
        let set = material(37, 21);
        for profile in BcProfile::ALL {
            let e = encode(&set, profile);
            assert_eq!(e.decoded.len(), set.mips.len());
            for (mip, d) in set.mips.iter().zip(&e.decoded) {
                assert_eq!(mip.data.len(), d.len());
            }
            let q = eval::quality(&set, &e.decoded);
            // Smooth content: every format is well above 35 dB, and none is lossless.
            assert!(
                q.psnr > 35.0 && q.psnr.is_finite(),
                "{profile:?}: {}",
                q.psnr
            );
            for (i, p) in q.psnr_per_channel.iter().enumerate() {
                assert!(*p > 33.0 && p.is_finite(), "{profile:?} channel {i}: {p}");
            }
        }
        let medium = eval::quality(&set, &encode(&set, BcProfile::Medium).decoded);
        let high = eval::quality(&set, &encode(&set, BcProfile::High).decoded);
        // BC7 colour beats BC1 colour; the other maps have the same formats.
        let colour = |q: &eval::Quality| q.psnr_per_channel[..3].iter().sum::<f64>() / 3.0;
        assert!(colour(&high) > colour(&medium) + 1.0, "{high:?} {medium:?}");
        assert_eq!(high.psnr_per_channel[3..], medium.psnr_per_channel[3..]);
    }

    #[test]
    fn flat_maps_decode_exactly() {
        // A constant 8-bit value is representable by BC1 endpoints only if it is on the
        // 5:6:5 grid; BC4 and BC7 hold any 8-bit constant.
        let (w, h) = (12, 8);
        let value = 100.0 / 255.0;
        let data = vec![value; (w * h) as usize];
        let set = TextureSetData {
            width: w,
            height: h,
            channels: vec![ChannelInfo {
                name: "mask".into(),
                semantic: Semantic::Mask,
                color_space: ColorSpace::Linear,
                source: 0,
                component: 0,
                derived: None,
            }],
            sources: vec![],
            mips: mip_chain(
                Mip {
                    width: w,
                    height: h,
                    data,
                },
                1,
            ),
        };
        let e = encode(&set, BcProfile::High);
        assert_eq!(e.textures[0].format, BcFormat::Bc4);
        assert_eq!(e.textures[0].name, "source 0");
        for d in &e.decoded {
            for v in d {
                assert!((v - value).abs() < 1e-6, "{v}");
            }
        }
    }

    #[test]
    fn maps_of_more_than_four_channels_are_split() {
        let set = synthetic_set(8, 8, 9);
        let e = encode(&set, BcProfile::Medium);
        let layout: Vec<(usize, BcFormat)> = e
            .textures
            .iter()
            .map(|t| (t.channels.len(), t.format))
            .collect();
        assert_eq!(
            layout,
            [(4, BcFormat::Bc3), (4, BcFormat::Bc3), (1, BcFormat::Bc4)]
        );
        assert_eq!(e.textures[1].name, "synthetic.png[4..]");
    }
}
