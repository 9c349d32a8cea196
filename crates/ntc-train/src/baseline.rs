//! The block-compression baseline: a texture set encoded the way games ship it today, one
//! BCn texture per source map and per mip, so that NTC figures have a peer measured by the
//! same definitions (`docs/MODEL.md`, "How we measure").
//!
//! The profiles and the format each map gets are the table in [`ntc_format::bc`], shared
//! with the runtime's transcode on load and the files `ntc decompress --format ktx2|dds`
//! writes.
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
use ntc_format::TextureSet;
use ntc_format::bc::{BcChannel, BcTexturePlan, bc_layout, prefer_split, split_alternative};
use rayon::prelude::*;

use crate::eval::{self, Codec, Measurement, TextureBytes};
use crate::load::TextureSetData;

pub use ntc_format::bc::{BcFormat, BcProfile};

/// The `block_compression` variant (and BC7 preset) the baseline encodes `format` with for
/// a texture of `components` channels; `ntc-wgpu`'s transcode uses the same.
pub fn encoder_variant(format: BcFormat, components: usize) -> CompressionVariant {
    match format {
        BcFormat::Bc1 => CompressionVariant::BC1,
        BcFormat::Bc3 => CompressionVariant::BC3,
        BcFormat::Bc4 => CompressionVariant::BC4,
        BcFormat::Bc5 => CompressionVariant::BC5,
        BcFormat::Bc7 if components == 4 => CompressionVariant::BC7(BC7Settings::alpha_basic()),
        BcFormat::Bc7 => CompressionVariant::BC7(BC7Settings::opaque_basic()),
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
    /// Whether it is sRGB colour (the format's sRGB form).
    pub srgb: bool,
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
    m.textures = texture_bytes(&encoded);
    m
}

/// Measures `material` (from the material folder or manifest `input`) as decoded, and as
/// transcoded to `profile`'s BC textures from its decode: both against the same source maps,
/// so the difference is the cost of the second lossy step. The transcode's bytes are its
/// blocks.
///
/// # Errors
/// As [`eval::measure_material`].
pub fn measure_transcoded(
    name: &str,
    material: &ntc_format::Material,
    bytes: u64,
    input: &std::path::Path,
    profile: BcProfile,
) -> anyhow::Result<(Measurement, Measurement)> {
    let reference = crate::load::load_reference(material, input)?;
    let decoded = crate::decode_all(material);
    let ntc_profile = eval::profile_of(material);
    let ntc = Measurement::new(
        name,
        Codec::Ntc {
            profile: ntc_profile.clone(),
        },
        &reference,
        bytes,
        &eval::quality(&reference, &decoded),
    );
    let start = std::time::Instant::now();
    let encoded = encode_mips(&material.texture_set, &decoded, profile);
    let seconds = start.elapsed().as_secs_f64();
    let mut bc = Measurement::new(
        format!("{name} -> {}", profile.name()),
        Codec::Transcoded {
            ntc: ntc_profile,
            bc: profile.name().to_string(),
        },
        &reference,
        encoded.bytes(),
        &eval::quality(&reference, &encoded.decoded),
    );
    bc.seconds = Some(seconds);
    bc.textures = texture_bytes(&encoded);
    Ok((ntc, bc))
}

fn texture_bytes(encoded: &BcEncoded) -> Vec<TextureBytes> {
    encoded
        .textures
        .iter()
        .map(|t| TextureBytes {
            map: t.name.clone(),
            format: t.format.name().to_string(),
            bytes: t.bytes(),
        })
        .collect()
}

/// Encodes every mip of `set` with `profile`, on the threads of the current rayon pool.
pub fn encode(set: &TextureSetData, profile: BcProfile) -> BcEncoded {
    let texture_set = crate::model::texture_set_of(set, set.mips.len() as u32, Default::default());
    let mips: Vec<&[f32]> = set.mips.iter().map(|m| &m.data[..]).collect();
    encode_mips(&texture_set, &mips, profile)
}

/// Encodes mips `0..mips.len()` of `texture_set`'s channels (texels channel-interleaved, mip
/// `m` of [`TextureSet::mip_size`]: a source set's reference chain or a material's decoded
/// one) as `profile`'s textures ([`ntc_format::bc::bc_layout`]), on the threads of the
/// current rayon pool. The decoded values recompute derived channels from the decoded ones
/// they derive from, as a renderer sampling the BC textures would.
///
/// # Panics
/// If a mip does not hold `width * height * channels` values.
pub fn encode_mips(
    texture_set: &TextureSet,
    mips: &[impl AsRef<[f32]>],
    profile: BcProfile,
) -> BcEncoded {
    let c = texture_set.channels.len();
    let mips: Vec<(u32, u32, &[f32])> = mips
        .iter()
        .enumerate()
        .map(|(m, data)| {
            let (w, h) = texture_set.mip_size(m as u32);
            let data = data.as_ref();
            assert_eq!(
                data.len(),
                w as usize * h as usize * c,
                "mip {m} of {w}x{h}"
            );
            (w, h, data)
        })
        .collect();
    let channels: Vec<BcChannel> = texture_set.channels.iter().map(BcChannel::from).collect();
    let mut decoded: Vec<Vec<f32>> = mips.iter().map(|m| vec![0.0; m.2.len()]).collect();
    let mut textures = Vec::new();
    for plan in bc_layout(profile, &channels, &texture_set.sources) {
        // HighAdaptive's normal maps: encode mip 0 both ways, keep the rule's choice.
        let chosen = match split_alternative(profile, &plan, &channels) {
            None => vec![(plan, Vec::new())],
            Some(split) => {
                let bc7 = encode_texture(&plan, &mips[..1], c, true);
                let pair: Vec<_> = split
                    .iter()
                    .map(|t| encode_texture(t, &mips[..1], c, true))
                    .collect();
                let error = |encoded: &[EncodedMip]| -> u64 {
                    encoded.iter().filter_map(|e| e.squared_error).sum()
                };
                let pair_error: u64 = pair.iter().map(|e| error(e)).sum();
                let (w, h) = texture_set.mip_size(0);
                let values = u64::from(w) * u64::from(h) * 3;
                if prefer_split(error(&bc7), pair_error, values) {
                    split.into_iter().zip(pair).collect()
                } else {
                    vec![(plan, bc7)]
                }
            }
        };
        for (plan, first) in chosen {
            let mut encoded = first;
            let rest = encode_texture(&plan, &mips[encoded.len()..], c, false);
            encoded.extend(rest);
            for (e, out) in encoded.iter().zip(&mut decoded) {
                let w = e.width as usize;
                let pw = w.div_ceil(4) * 4;
                out.par_chunks_mut(w * c).enumerate().for_each(|(y, row)| {
                    for (x, texel) in row.chunks_exact_mut(c).enumerate() {
                        let px = &e.back[(y * pw + x) * 4..][..4];
                        for (k, &ch) in plan.channels.iter().enumerate() {
                            texel[ch] = f32::from(px[k]) / 255.0;
                        }
                    }
                });
            }
            textures.push(BcTexture {
                name: plan.name,
                format: plan.format,
                srgb: plan.srgb,
                channels: plan.channels,
                mips: encoded.into_iter().map(|e| e.blocks).collect(),
            });
        }
    }
    if texture_set.channels.iter().any(|ch| ch.derived.is_some()) {
        for out in &mut decoded {
            out.par_chunks_mut(c)
                .for_each(|texel| texture_set.derive(texel));
        }
    }
    BcEncoded {
        profile,
        textures,
        decoded,
    }
}

/// One mip of one BC texture, encoded and decoded back.
struct EncodedMip {
    width: u32,
    blocks: Vec<u8>,
    /// The blocks decoded, RGBA8, padded to whole blocks.
    back: Vec<u8>,
    /// If measured: the summed squared error of the texture's channels over the mip's
    /// texels, in 8-bit steps against the values the encoder was given
    /// ([`ntc_format::bc::prefer_split`]'s measure).
    squared_error: Option<u64>,
}

/// Encodes `plan`'s channels of each of `mips` (`(width, height, texels)`, `c` channels a
/// texel), measuring each mip's error if `measure`.
fn encode_texture(
    plan: &BcTexturePlan,
    mips: &[(u32, u32, &[f32])],
    c: usize,
    measure: bool,
) -> Vec<EncodedMip> {
    let variant = encoder_variant(plan.format, plan.channels.len());
    mips.iter()
        .map(|&(w, h, data)| {
            let (w, h) = (w as usize, h as usize);
            let (pw, ph) = (w.div_ceil(4) * 4, h.div_ceil(4) * 4);
            // RGBA8 of this texture's channels, edge texels repeated into the padding;
            // absent components are 0 (alpha 255).
            let mut rgba = vec![0u8; pw * ph * 4];
            rgba.par_chunks_mut(pw * 4)
                .enumerate()
                .for_each(|(y, row)| {
                    let src_row = y.min(h - 1) * w;
                    for (x, px) in row.chunks_exact_mut(4).enumerate() {
                        let texel = &data[(src_row + x.min(w - 1)) * c..][..c];
                        px[3] = 255;
                        for (k, &ch) in plan.channels.iter().enumerate() {
                            px[k] = (texel[ch].clamp(0.0, 1.0) * 255.0).round() as u8;
                        }
                    }
                });
            let blocks = encode_rgba8(variant, &rgba, pw, ph);
            let mut back = vec![0u8; pw * ph * 4];
            decompress_blocks_as_rgba8(variant, pw as u32, ph as u32, &blocks, &mut back);
            let k = plan.channels.len();
            let squared_error = measure.then(|| {
                (0..h)
                    .into_par_iter()
                    .map(|y| {
                        let row = y * pw * 4..(y * pw + w) * 4;
                        rgba[row.clone()]
                            .chunks_exact(4)
                            .zip(back[row].chunks_exact(4))
                            .map(|(a, b)| {
                                (0..k)
                                    .map(|i| (i64::from(a[i]) - i64::from(b[i])).pow(2) as u64)
                                    .sum::<u64>()
                            })
                            .sum::<u64>()
                    })
                    .sum()
            });
            EncodedMip {
                width: w as u32,
                blocks,
                back,
                squared_error,
            }
        })
        .collect()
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
    use ntc_format::{ColorSpace, SampleFormat, Semantic, SourceMap};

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

    #[test]
    fn adaptive_keeps_bc7_for_steep_gradients_and_splits_noise() {
        // Steep, smooth normals: x, y and z move together through 16 values in every 4x4
        // block, which BC7's 4-bit indices along one line hold and BC4's 3-bit ones do not.
        let mut steep = material(32, 16);
        for (i, texel) in steep.mips[0].data.chunks_exact_mut(7).enumerate() {
            let (x, y) = (i % 32, i / 32);
            let ramp = ((x % 4) + 4 * (y % 4)) as f32 / 15.0;
            texel[3..6].copy_from_slice(&[0.2 + 0.6 * ramp, 0.7 - 0.4 * ramp, 0.6 + 0.3 * ramp]);
        }
        steep.mips = mip_chain(steep.mips[0].clone(), 7);
        // Independent noise in x, y and z: what BC7's shared endpoints hold worst.
        let mut noisy = material(32, 16);
        let mut seed = 0x9e37_79b9_u32;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 17;
            seed ^= seed << 5;
            (seed >> 8) as f32 / (1u32 << 24) as f32
        };
        for texel in noisy.mips[0].data.chunks_exact_mut(7) {
            for v in &mut texel[3..6] {
                *v = (*v + 0.25 * (next() - 0.5)).clamp(0.0, 1.0);
            }
        }
        noisy.mips = mip_chain(noisy.mips[0].clone(), 7);
        for (set, split) in [(&steep, false), (&noisy, true)] {
            let adaptive = encode(set, BcProfile::HighAdaptive);
            let like = if split {
                BcProfile::HighNormals
            } else {
                BcProfile::High
            };
            let expected = encode(set, like);
            let formats = |e: &BcEncoded| -> Vec<(String, BcFormat, Vec<usize>)> {
                e.textures
                    .iter()
                    .map(|t| (t.name.clone(), t.format, t.channels.clone()))
                    .collect()
            };
            // The rule, checked from the outside: the normal map's error at mip 0 both
            // ways.
            let normal_error = |e: &BcEncoded| {
                let (w, c) = (set.width as usize, 7);
                set.mips[0]
                    .data
                    .chunks_exact(c)
                    .zip(e.decoded[0].chunks_exact(c))
                    .take(w * set.height as usize)
                    .map(|(a, b)| {
                        (3..6)
                            .map(|k| {
                                let q = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as i64;
                                (q(a[k]) - q(b[k])).pow(2) as u64
                            })
                            .sum::<u64>()
                    })
                    .sum::<u64>()
            };
            let bc7 = normal_error(&encode(set, BcProfile::High));
            let pair = normal_error(&encode(set, BcProfile::HighNormals));
            assert_eq!(
                ntc_format::bc::prefer_split(bc7, pair, u64::from(set.width * set.height) * 3),
                split,
                "BC7 {bc7}, BC5 + BC4 {pair}"
            );
            assert_eq!(formats(&adaptive), formats(&expected), "split {split}");
            assert_eq!(adaptive.decoded, expected.decoded);
            assert_eq!(adaptive.profile, BcProfile::HighAdaptive);
        }
    }
}
