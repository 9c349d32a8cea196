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
    /// KTX2 of BCn blocks, every mip in one file (`tools::baseline::bcfile::bc_files`).
    Ktx2,
    /// DDS of BCn blocks, every mip in one file (`tools::baseline::bcfile::bc_files`).
    Dds,
}

impl OutputFormat {
    /// Whether it is a block-compressed container (written by
    /// `tools::baseline::bcfile::bc_files`, not [`images`]).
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

/// Writes `images` atomically, after checking all of them first: none may be `input` (the
/// file they were decoded from), and none may exist unless `force`.
///
/// # Errors
/// As above, or a failed write.
pub fn write_images(images: &[OutputImage], input: &Path, force: bool) -> Result<()> {
    let input_abs = super::path::absolute(input);
    for (i, image) in images.iter().enumerate() {
        // Two sources whose names differ only in the extension (`a.png`, `a.exr`).
        ensure!(
            !images[..i].iter().any(|o| o.path == image.path),
            "two source maps would both be written to {}",
            image.path.display()
        );
        ensure!(
            super::path::absolute(&image.path) != input_abs,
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
/// (`decoded[m]` channel-interleaved, mips `0..decoded.len()`). Mip 0 is named like the
/// source (`Set_color.png`), other mips get `_mipN` before the extension.
///
/// # Errors
/// A material without source maps, or an encoder failure.
pub fn images(
    material: &Material,
    decoded: &[Vec<f32>],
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
