//! The block-compression baseline: a texture set encoded the way games ship textures in BCn, one
//! BCn texture per source map and per mip, so that NTC figures have a peer measured by the
//! same definitions (`docs/MODEL.md`).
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

mod aim;
#[cfg(feature = "basis")]
pub mod basis;
pub mod bcfile;
mod kind;

use crate::eval::{self, Codec, Measurement, TextureBytes};
use crate::io::load::TextureSetData;

pub use aim::BcAim;
pub use kind::{Baseline, BasisMode, measure_baseline};
pub use ntc_format::bc::{BcEncoderPreset, BcFormat, BcProfile};

/// The `block_compression` variant the baseline encodes `preset` with (the table's choice,
/// [`ntc_format::bc::BcEncoderPreset`]); `ntc-wgpu`'s transcode maps it the same way, and a
/// test holds the two to each other.
pub fn encoder_variant(preset: BcEncoderPreset) -> CompressionVariant {
    match preset {
        BcEncoderPreset::Bc1 => CompressionVariant::BC1,
        BcEncoderPreset::Bc3 => CompressionVariant::BC3,
        BcEncoderPreset::Bc4 => CompressionVariant::BC4,
        BcEncoderPreset::Bc5 => CompressionVariant::BC5,
        BcEncoderPreset::Bc7AlphaBasic => CompressionVariant::BC7(BC7Settings::alpha_basic()),
        BcEncoderPreset::Bc7OpaqueBasic => CompressionVariant::BC7(BC7Settings::opaque_basic()),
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
/// and bytes, the encode time), on the threads of the current rayon pool. On disk it is
/// the zstd-supercompressed KTX2 files `ntc decompress --format ktx2` writes
/// ([`bcfile::Supercompression::DEFAULT`]; their supercompression is in the time); in
/// memory its blocks.
pub fn measure(name: impl Into<String>, set: &TextureSetData, profile: BcProfile) -> Measurement {
    let start = std::time::Instant::now();
    let encoded = encode(set, profile);
    let disk = ktx2_bytes(&encoded, set.width, set.height);
    let seconds = start.elapsed().as_secs_f64();
    let codec = Codec::Bc {
        profile: profile.name().to_string(),
    };
    let quality = eval::quality(set, &encoded.decoded);
    let mut m = Measurement::new(name, codec, set, encoded.bytes(), &quality);
    m.set_rates(disk, encoded.bytes());
    m.seconds = Some(seconds);
    m.ntc_target_bppc = Some(m.bppc / BcAim::of(profile).divisor());
    m.textures = texture_bytes(&encoded);
    m
}

/// Bytes of `encoded`'s textures as zstd-supercompressed KTX2 files (mip 0 `width x
/// height`), compressed in parallel.
fn ktx2_bytes(encoded: &BcEncoded, width: u32, height: u32) -> u64 {
    let container = bcfile::Container::Ktx2(bcfile::Supercompression::DEFAULT);
    encoded
        .textures
        .par_iter()
        .map(|t| {
            let file = container
                .bytes(t, width, height)
                .expect("the encoder makes every mip of the chain");
            file.len() as u64
        })
        .sum()
}

/// Measures `material` (from the material folder or manifest `input`) as decoded, and as
/// transcoded to `profile`'s BC textures from its decode ([`transcoded`]): both against the
/// same source maps, so the difference is the cost of the second lossy step.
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
    let reference = crate::io::load::load_reference(material, input)?;
    let decoded = crate::decode(material, crate::Mips::All).mips;
    let ntc = eval::ntc_measurement(name, material, bytes, &reference, &decoded);
    let bc = transcoded_from(name, material, bytes, &reference, &decoded, profile);
    Ok((ntc, bc))
}

/// `material` (stored in `bytes` bytes) decoded and encoded again as `profile`'s BC
/// textures, as transcode on load does, measured against `reference`: its bytes are the
/// blocks (in memory; on disk it is the .ntc's `bytes`), its time the BC encode's.
pub fn transcoded(
    name: &str,
    material: &ntc_format::Material,
    bytes: u64,
    reference: &TextureSetData,
    profile: BcProfile,
) -> Measurement {
    let decoded = crate::decode(material, crate::Mips::All).mips;
    transcoded_from(name, material, bytes, reference, &decoded, profile)
}

fn transcoded_from(
    name: &str,
    material: &ntc_format::Material,
    bytes: u64,
    reference: &TextureSetData,
    decoded: &[Vec<f32>],
    profile: BcProfile,
) -> Measurement {
    let start = std::time::Instant::now();
    let encoded = encode_mips(&material.texture_set, decoded, profile);
    let seconds = start.elapsed().as_secs_f64();
    let mut bc = Measurement::new(
        format!("{name} -> {}", profile.name()),
        Codec::Transcoded {
            ntc: eval::profile_of(material),
            bc: profile.name().to_string(),
        },
        reference,
        encoded.bytes(),
        &eval::quality(reference, &encoded.decoded),
    );
    bc.set_rates(bytes, encoded.bytes());
    bc.seconds = Some(seconds);
    bc.textures = texture_bytes(&encoded);
    bc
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
                write_back(&e.back, e.width as usize, &plan.channels, c, out);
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

/// Writes decoded blocks `back` (RGBA8, padded to whole blocks) of a mip `width` texels wide
/// into `channels` of `out` (`c` channels a texel): component `k` into `channels[k]`.
fn write_back(back: &[u8], width: usize, channels: &[usize], c: usize, out: &mut [f32]) {
    let pw = width.div_ceil(4) * 4;
    out.par_chunks_mut(width * c)
        .enumerate()
        .for_each(|(y, row)| {
            for (x, texel) in row.chunks_exact_mut(c).enumerate() {
                let px = &back[(y * pw + x) * 4..][..4];
                for (k, &ch) in channels.iter().enumerate() {
                    texel[ch] = f32::from(px[k]) / 255.0;
                }
            }
        });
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
    let variant = encoder_variant(plan.preset);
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
mod tests;
