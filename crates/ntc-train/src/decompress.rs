//! Writing a material's decoded channels back as the image files they came from.

use std::io::Cursor;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result, bail, ensure};
use image::{DynamicImage, ImageBuffer, ImageFormat};
use ntc_format::{Material, SampleFormat};

/// Output image format of `ntc decompress`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutputFormat {
    /// PNG: 8-bit where the source was 8-bit, 16-bit otherwise.
    Png,
    /// OpenEXR, 32-bit float RGB(A); grey maps are written as RGB with equal components.
    Exr,
    /// KTX2 of BCn blocks, every mip in one file ([`bc_files`]).
    Ktx2,
    /// DDS of BCn blocks, every mip in one file ([`bc_files`]).
    Dds,
}

impl OutputFormat {
    /// Whether it is a block-compressed container (written by [`bc_files`], not [`images`]).
    pub fn is_block_compressed(self) -> bool {
        matches!(self, OutputFormat::Ktx2 | OutputFormat::Dds)
    }
}

impl std::str::FromStr for OutputFormat {
    type Err = anyhow::Error;

    fn from_str(s: &str) -> Result<OutputFormat> {
        match s {
            "png" => Ok(OutputFormat::Png),
            "exr" => Ok(OutputFormat::Exr),
            "ktx2" => Ok(OutputFormat::Ktx2),
            "dds" => Ok(OutputFormat::Dds),
            _ => bail!("unknown image format {s:?}: choose png, exr, ktx2 or dds"),
        }
    }
}

impl std::fmt::Display for OutputFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            OutputFormat::Png => "png",
            OutputFormat::Exr => "exr",
            OutputFormat::Ktx2 => "ktx2",
            OutputFormat::Dds => "dds",
        })
    }
}

/// How a decode went: what `ntc decompress` reports.
#[derive(Clone, Copy, Debug)]
pub struct DecodeStats {
    /// Texels decoded (every channel of each).
    pub texels: u64,
    /// Mips decoded.
    pub mips: u32,
    /// Wall time.
    pub seconds: f64,
    /// The kernel that ran.
    pub kernel: crate::Kernel,
    /// Threads of the pool it ran on.
    pub threads: usize,
}

/// Decodes mip 0, or every mip with `all_mips`, with the fast batched path on the current
/// rayon pool: one entry per mip, `None` for those not decoded.
pub fn decode(material: &Material, all_mips: bool) -> (Vec<Option<Vec<f32>>>, DecodeStats) {
    let model = crate::model::Model::from_material(material);
    let mips = if all_mips { model.mip_count } else { 1 };
    let start = std::time::Instant::now();
    let decoded = (0..model.mip_count)
        .map(|m| (m < mips).then(|| model.decode_mip(m)))
        .collect();
    let seconds = start.elapsed().as_secs_f64();
    let texels = (0..mips)
        .map(|m| {
            let (w, h) = model.mip_size(m);
            u64::from(w) * u64::from(h)
        })
        .sum();
    let stats = DecodeStats {
        texels,
        mips,
        seconds,
        kernel: model.kernel(),
        threads: rayon::current_num_threads(),
    };
    (decoded, stats)
}

/// Writes `images` atomically, after checking all of them first: none may be `input` (the
/// file they were decoded from), and none may exist unless `force`.
///
/// # Errors
/// As above, or a failed write.
pub fn write_images(images: &[OutputImage], input: &Path, force: bool) -> Result<()> {
    let input_abs = crate::compress::absolute(input);
    for (i, image) in images.iter().enumerate() {
        // Two sources whose names differ only in the extension (`a.png`, `a.exr`).
        ensure!(
            !images[..i].iter().any(|o| o.path == image.path),
            "two source maps would both be written to {}",
            image.path.display()
        );
        ensure!(
            crate::compress::absolute(&image.path) != input_abs,
            "refusing to overwrite the input {}",
            input.display()
        );
        if image.path.exists() && !force {
            bail!(
                "{} already exists; pass --force to replace it",
                image.path.display()
            );
        }
    }
    for image in images {
        ntc_format::write_atomic(&image.path, &image.bytes)?;
    }
    Ok(())
}

/// One image to write: its path and encoded bytes.
#[derive(Debug)]
pub struct OutputImage {
    /// Where it goes.
    pub path: PathBuf,
    /// The encoded file.
    pub bytes: Vec<u8>,
}

/// Builds the images of every source map of `material` for the given decoded mips
/// (`decoded[m]` channel-interleaved, `None` for mips not wanted). Mip 0 is named like the
/// source (`Set_color.png`), other mips get `_mipN` before the extension.
///
/// # Errors
/// A material without source maps, or an encoder failure.
pub fn images(
    material: &Material,
    decoded: &[Option<Vec<f32>>],
    dir: &Path,
    format: OutputFormat,
) -> Result<Vec<OutputImage>> {
    let t = &material.texture_set;
    ensure!(
        !t.sources.is_empty(),
        "the material records no source maps, so there are no files to rebuild"
    );
    ensure!(
        !format.is_block_compressed(),
        "{format} files are written by bc_files"
    );
    let c = t.channels.len();
    let mut out = Vec::new();
    for (s, source) in t.sources.iter().enumerate() {
        let n = usize::from(source.components);
        // Channel feeding each component of this source, if any.
        let mut feed = vec![None; n];
        for (i, ch) in t.channels.iter().enumerate() {
            if ch.source == Some(s as u8) {
                feed[usize::from(ch.component)] = Some(i);
            }
        }
        let stem = Path::new(&source.name)
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| format!("source{s}"));
        for (m, data) in decoded.iter().enumerate() {
            let Some(data) = data else { continue };
            let (w, h) = t.mip_size(m as u32);
            let mut values = Vec::with_capacity(w as usize * h as usize * n);
            for texel in data.chunks_exact(c) {
                // docs/FORMAT.md §6.5: a mapped component is its stored value, inverted
                // if the mask says so; a component no channel maps to is 1.0 as written,
                // whatever its inverted bit.
                for (k, f) in feed.iter().enumerate() {
                    let v = match f {
                        Some(i) if source.inverted >> k & 1 == 1 => 1.0 - texel[*i],
                        Some(i) => texel[*i],
                        None => 1.0,
                    };
                    values.push(v.clamp(0.0, 1.0));
                }
            }
            let image = to_image(w, h, n, &values, source.sample_format, format)?;
            let ext = format.to_string();
            let name = if m == 0 {
                format!("{stem}.{ext}")
            } else {
                format!("{stem}_mip{m}.{ext}")
            };
            let mut bytes = Cursor::new(Vec::new());
            let image_format = match format {
                OutputFormat::Png => ImageFormat::Png,
                _ => ImageFormat::OpenExr,
            };
            image
                .write_to(&mut bytes, image_format)
                .with_context(|| format!("cannot encode {name}"))?;
            out.push(OutputImage {
                path: dir.join(name),
                bytes: bytes.into_inner(),
            });
        }
    }
    Ok(out)
}

/// The block-compressed files of `material` for its decoded mips (`decoded[m]`
/// channel-interleaved, every mip): one `<map>.ktx2` or `.dds` per BC texture of `profile`'s
/// layout ([`ntc_format::bc::bc_layout`]), with its whole mip chain, in the sRGB form of its
/// format where the map is sRGB colour. Components are written as the source map stored
/// them (inverted where its mask says so, as [`images`] does); a derived channel is not
/// written (a normal map whose z is derived becomes a BC5 file of x and y). Returns the
/// files and the encoded textures.
///
/// # Errors
/// A `format` that is not KTX2 or DDS, mips missing from `decoded`.
#[cfg(feature = "baseline")]
pub fn bc_files(
    material: &Material,
    decoded: &[Vec<f32>],
    dir: &Path,
    format: OutputFormat,
    profile: ntc_format::bc::BcProfile,
) -> Result<(Vec<OutputImage>, crate::baseline::BcEncoded)> {
    use crate::bcfile::Container;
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
        crate::baseline::encode_mips(t, decoded, profile)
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
        crate::baseline::encode_mips(t, &values, profile)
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

fn to_image(
    w: u32,
    h: u32,
    n: usize,
    values: &[f32],
    sample: SampleFormat,
    format: OutputFormat,
) -> Result<DynamicImage> {
    let q8 = |v: &f32| (v * 255.0).round() as u8;
    let q16 = |v: &f32| (v * 65535.0).round() as u16;
    let bad = || anyhow::anyhow!("internal error: image buffer size");
    Ok(match format {
        OutputFormat::Ktx2 | OutputFormat::Dds => bail!("{format} is block-compressed"),
        OutputFormat::Exr => {
            let rgba: Vec<f32> = values
                .chunks_exact(n)
                .flat_map(|p| match n {
                    1 => [p[0], p[0], p[0], 1.0],
                    2 => [p[0], p[0], p[0], p[1]],
                    3 => [p[0], p[1], p[2], 1.0],
                    _ => [p[0], p[1], p[2], p[3]],
                })
                .collect();
            let img = ImageBuffer::<image::Rgba<f32>, _>::from_raw(w, h, rgba).ok_or_else(bad)?;
            if n == 2 || n == 4 {
                DynamicImage::ImageRgba32F(img)
            } else {
                DynamicImage::ImageRgba32F(img).to_rgb32f().into()
            }
        }
        OutputFormat::Png if sample == SampleFormat::U8 => {
            let v: Vec<u8> = values.iter().map(q8).collect();
            match n {
                1 => DynamicImage::ImageLuma8(ImageBuffer::from_raw(w, h, v).ok_or_else(bad)?),
                2 => DynamicImage::ImageLumaA8(ImageBuffer::from_raw(w, h, v).ok_or_else(bad)?),
                3 => DynamicImage::ImageRgb8(ImageBuffer::from_raw(w, h, v).ok_or_else(bad)?),
                4 => DynamicImage::ImageRgba8(ImageBuffer::from_raw(w, h, v).ok_or_else(bad)?),
                _ => bail!("{n} components"),
            }
        }
        OutputFormat::Png => {
            let v: Vec<u16> = values.iter().map(q16).collect();
            match n {
                1 => DynamicImage::ImageLuma16(ImageBuffer::from_raw(w, h, v).ok_or_else(bad)?),
                2 => DynamicImage::ImageLumaA16(ImageBuffer::from_raw(w, h, v).ok_or_else(bad)?),
                3 => DynamicImage::ImageRgb16(ImageBuffer::from_raw(w, h, v).ok_or_else(bad)?),
                4 => DynamicImage::ImageRgba16(ImageBuffer::from_raw(w, h, v).ok_or_else(bad)?),
                _ => bail!("{n} components"),
            }
        }
    })
}
