//! Reading the maps into a texture set: each image decoded (within limits), resampled to
//! one size where asked, its channels laid side by side, and the mip chain built.

use std::path::Path;

use anyhow::{Context as _, Result, bail, ensure};
use ntc_format::{SampleFormat, SourceMap};

use super::maps::{LoadOptions, MapKind, MapSpec};
use super::normals::derive_normal_z;
use super::set::{ChannelInfo, Mip, TextureSetData, mip_chain};

/// Image decoding limits: generous for real textures, bounded for hostile files.
fn image_limits() -> image::Limits {
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(ntc_format::MAX_DIMENSION);
    limits.max_image_height = Some(ntc_format::MAX_DIMENSION);
    // Under the fuzzer, small enough that the f32 copy fits libFuzzer's memory limit.
    limits.max_alloc = Some(if cfg!(fuzzing) { 4 << 20 } else { 4 << 30 });
    limits
}

struct Decoded {
    width: u32,
    height: u32,
    /// RGBA f32 in [0, 1], row-major.
    rgba: Vec<f32>,
    sample_format: SampleFormat,
}

fn decode_image(path: &Path) -> Result<Decoded> {
    let mut reader = image::ImageReader::open(path)
        .with_context(|| format!("cannot open {}", path.display()))?
        .with_guessed_format()
        .with_context(|| format!("cannot read {}", path.display()))?;
    reader.limits(image_limits());
    let img = reader
        .decode()
        .with_context(|| format!("cannot decode image {}", path.display()))?;
    let color = img.color();
    let sample_format = match color.bytes_per_pixel() / color.channel_count() {
        1 => SampleFormat::U8,
        2 => SampleFormat::U16,
        _ => SampleFormat::F32,
    };
    let (width, height) = (img.width(), img.height());
    let rgba = img.into_rgba32f().into_raw();
    Ok(Decoded {
        width,
        height,
        rgba,
        sample_format,
    })
}

/// Loads the maps into a texture set with its full mip chain.
///
/// # Errors
/// Unreadable or undecodable images, maps of different sizes (unless `options.resize`), or
/// more than 16 channels in all.
pub fn load(specs: &[MapSpec], options: &LoadOptions) -> Result<TextureSetData> {
    let mut decoded = Vec::with_capacity(specs.len());
    for spec in specs {
        decoded.push(decode_image(&spec.path)?);
    }
    let (width, height) = common_size(specs, &mut decoded, options)?;
    let channel_count: usize = specs.iter().map(|s| s.channels).sum();
    ensure!(
        channel_count <= ntc_format::MAX_CHANNELS,
        "the maps have {channel_count} channels in all, at most {} fit one material",
        ntc_format::MAX_CHANNELS
    );
    let (channels, sources) = describe(specs, &decoded);
    let data = interleave(
        specs,
        &decoded,
        width as usize * height as usize,
        channel_count,
    );
    let mips = mip_chain(
        Mip {
            width,
            height,
            data,
        },
        channel_count,
    );
    let mut set = TextureSetData {
        width,
        height,
        channels,
        sources,
        mips,
    };
    derive_normal_z(&mut set, specs, options.normal_z)?;
    Ok(set)
}

/// The size every map is brought to: the largest map's, or within `options.max_size`;
/// maps of another size are resampled (Lanczos 3, clamped to the stored range) where the
/// options allow it.
///
/// # Errors
/// Maps of different sizes without `resize` or `max_size`; a `max_size` of 0.
fn common_size(
    specs: &[MapSpec],
    decoded: &mut [Decoded],
    options: &LoadOptions,
) -> Result<(u32, u32)> {
    let (mut width, mut height) = decoded
        .iter()
        .map(|d| (d.width, d.height))
        .max_by_key(|&(w, h)| u64::from(w) * u64::from(h))
        .context("no maps to load")?;
    let mut downsample = false;
    if let Some(max) = options.max_size {
        ensure!(max >= 1, "the maximum size must be at least 1");
        let longest = width.max(height);
        if longest > max {
            let scale =
                |v: u32| ((u64::from(v) * u64::from(max)) / u64::from(longest)).max(1) as u32;
            (width, height) = (scale(width), scale(height));
            downsample = true;
        }
    }
    let sizes: Vec<String> = specs
        .iter()
        .zip(decoded.iter())
        .map(|(s, d)| format!("{} is {}x{}", s.path.display(), d.width, d.height))
        .collect();
    for (spec, d) in specs.iter().zip(decoded.iter_mut()) {
        if (d.width, d.height) == (width, height) {
            continue;
        }
        if !options.resize && !downsample {
            bail!(
                "the maps have different sizes ({}); pass --resize to resample them to {width}x{height}",
                sizes.join(", ")
            );
        }
        let buffer = image::Rgba32FImage::from_raw(d.width, d.height, std::mem::take(&mut d.rgba))
            .with_context(|| format!("bad image buffer for {}", spec.path.display()))?;
        let resized = image::imageops::resize(
            &buffer,
            width,
            height,
            image::imageops::FilterType::Lanczos3,
        );
        // Lanczos rings: keep values in the stored range.
        d.rgba = resized
            .into_raw()
            .into_iter()
            .map(|v| v.clamp(0.0, 1.0))
            .collect();
        d.width = width;
        d.height = height;
    }
    Ok((width, height))
}

/// The set's channels (named by map kind and component) and its source maps.
fn describe(specs: &[MapSpec], decoded: &[Decoded]) -> (Vec<ChannelInfo>, Vec<SourceMap>) {
    let mut channels = Vec::new();
    let mut sources = Vec::new();
    for (s, (spec, d)) in specs.iter().zip(decoded).enumerate() {
        let file_name = spec
            .path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        // The decompressed file gets the components the map means (a grey map stored as
        // RGBA comes back grey), keeping the source's sample format.
        sources.push(SourceMap {
            name: file_name,
            components: spec.channels as u8,
            sample_format: d.sample_format,
            inverted: spec.inverted,
        });
        for c in 0..spec.channels {
            let name = if spec.channels == 1 {
                spec.kind.name().to_string()
            } else {
                let suffix = match spec.kind {
                    MapKind::Normal => ["x", "y", "z", "w"][c],
                    _ => ["r", "g", "b", "a"][c],
                };
                format!("{}.{suffix}", spec.kind.name())
            };
            channels.push(ChannelInfo {
                name,
                semantic: spec.kind.semantic(),
                color_space: spec.color_space,
                source: s,
                component: c as u8,
                derived: None,
            });
        }
    }
    (channels, sources)
}

/// The maps' channels side by side, `texels x channel_count` stored values (NaN as 0,
/// inverted components flipped).
fn interleave(
    specs: &[MapSpec],
    decoded: &[Decoded],
    texels: usize,
    channel_count: usize,
) -> Vec<f32> {
    let mut data = vec![0.0f32; texels * channel_count];
    let mut offset = 0;
    for (spec, d) in specs.iter().zip(decoded) {
        for (t, texel) in data.chunks_exact_mut(channel_count).enumerate() {
            let px = &d.rgba[t * 4..t * 4 + 4];
            for c in 0..spec.channels {
                // A float file may hold NaN: stored as 0, as a decoder stores a NaN output.
                let mut v = if px[c].is_nan() {
                    0.0
                } else {
                    px[c].clamp(0.0, 1.0)
                };
                if spec.inverted >> c & 1 == 1 {
                    v = 1.0 - v;
                }
                texel[offset + c] = v;
            }
        }
        offset += spec.channels;
    }
    data
}
