//! The original textures of a material (`--reference DIR`), laid out like decode on load's
//! textures so that the split view samples both the same way.
//! Loading them reads image files: native only (the web page has no reference view).

#[cfg(not(target_arch = "wasm32"))]
use std::path::Path;

#[cfg(not(target_arch = "wasm32"))]
use anyhow::{Context as _, Result, bail, ensure};
#[cfg(not(target_arch = "wasm32"))]
use ntc_wgpu::format::Material;
use ntc_wgpu::wgpu;
#[cfg(not(target_arch = "wasm32"))]
use ntc_wgpu::{DecodedMaterial, Runtime, TextureEncoding};
#[cfg(not(target_arch = "wasm32"))]
use wgpu::util::DeviceExt as _;

/// Reference textures, one per decoded texture.
#[derive(Debug)]
pub struct Reference {
    /// Views in the decoded textures' formats, all mips.
    pub views: Vec<wgpu::TextureView>,
}

/// One channel of the reference, `w x h` stored values.
#[cfg(not(target_arch = "wasm32"))]
fn channel_values(material: &Material, dir: &Path) -> Result<Vec<Vec<f32>>> {
    let t = &material.texture_set;
    let mut images: Vec<Option<image::Rgba32FImage>> = vec![None; t.sources.len()];
    let mut out = Vec::with_capacity(t.channels.len());
    for ch in &t.channels {
        let Some(s) = ch.source else {
            bail!("channel {} has no source file to compare with", ch.name);
        };
        let source = &t.sources[usize::from(s)];
        // Source names come from the file: only a plain file name inside `dir` is accepted.
        let name = Path::new(&source.name);
        ensure!(
            name.components().count() == 1 && name.file_name().is_some(),
            "source name {:?} is not a plain file name",
            source.name
        );
        let slot = &mut images[usize::from(s)];
        if slot.is_none() {
            let path = dir.join(name);
            let img = image::open(&path)
                .with_context(|| format!("reading {}", path.display()))?
                .into_rgba32f();
            ensure!(
                (img.width(), img.height()) == (t.width, t.height),
                "{} is {}x{}, the material {}x{}",
                path.display(),
                img.width(),
                img.height(),
                t.width,
                t.height
            );
            *slot = Some(img);
        }
        let img = slot.as_ref().expect("loaded");
        let c = usize::from(ch.component.min(3));
        let inverted = source.inverted >> ch.component & 1 == 1;
        out.push(
            img.pixels()
                .map(|p| {
                    let v = p[c].clamp(0.0, 1.0);
                    if inverted { 1.0 - v } else { v }
                })
                .collect(),
        );
    }
    Ok(out)
}

/// The next mip by a 2x2 box filter (edge texels repeat for odd sizes).
#[cfg(not(target_arch = "wasm32"))]
fn downsample(v: &[f32], w: u32, h: u32) -> (Vec<f32>, u32, u32) {
    let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
    let at = |x: u32, y: u32| v[(y.min(h - 1) * w + x.min(w - 1)) as usize];
    let mut out = Vec::with_capacity((nw * nh) as usize);
    for y in 0..nh {
        for x in 0..nw {
            let (x0, y0) = (2 * x, 2 * y);
            out.push(0.25 * (at(x0, y0) + at(x0 + 1, y0) + at(x0, y0 + 1) + at(x0 + 1, y0 + 1)));
        }
    }
    (out, nw, nh)
}

#[cfg(not(target_arch = "wasm32"))]
impl Reference {
    /// Loads the source files `material` names from `dir`.
    ///
    /// # Errors
    /// Missing or unreadable files, sizes that differ from the material, or a channel
    /// without a source.
    pub fn load(
        runtime: &Runtime,
        material: &Material,
        decoded: &DecodedMaterial,
        dir: &Path,
    ) -> Result<Self> {
        let t = &material.texture_set;
        let channels = channel_values(material, dir)?;
        // Every channel's mip chain.
        let chains: Vec<Vec<Vec<f32>>> = channels
            .into_iter()
            .map(|c| {
                let mut chain = vec![c];
                let (mut w, mut h) = (t.width, t.height);
                for _ in 1..t.mip_count {
                    let (next, nw, nh) = downsample(chain.last().expect("mip"), w, h);
                    chain.push(next);
                    (w, h) = (nw, nh);
                }
                chain
            })
            .collect();
        let device = runtime.device();
        let queue = runtime.queue();
        let mut views = Vec::new();
        for tex in &decoded.textures {
            let mut mips = Vec::new();
            for m in 0..t.mip_count {
                let (w, h) = t.mip_size(m);
                let texels = (w * h) as usize;
                let value = |i: usize, k: usize| match tex.channels.get(k) {
                    Some(&c) => chains[c][m as usize][i],
                    None if k == 3 => 1.0,
                    None => 0.0,
                };
                let bytes: Vec<u8> = match tex.encoding {
                    TextureEncoding::Float16 => (0..texels)
                        .flat_map(|i| (0..4).map(move |k| (i, k)))
                        .flat_map(|(i, k)| half::f16::from_f32(value(i, k)).to_le_bytes())
                        .collect(),
                    _ => (0..texels)
                        .flat_map(|i| (0..4).map(move |k| (i, k)))
                        .map(|(i, k)| (value(i, k) * 255.0 + 0.5) as u8)
                        .collect(),
                };
                mips.push(bytes);
            }
            let texture =
                texture_with_mips(device, queue, tex.encoding, (t.width, t.height), &mips);
            views.push(texture.create_view(&wgpu::TextureViewDescriptor {
                format: Some(tex.encoding.view_format()),
                ..Default::default()
            }));
        }
        Ok(Reference { views })
    }
}

/// A sampled texture of `encoding` with every mip of `mips` (mip-major bytes).
#[cfg(not(target_arch = "wasm32"))]
fn texture_with_mips(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    encoding: TextureEncoding,
    size: (u32, u32),
    mips: &[Vec<u8>],
) -> wgpu::Texture {
    let format = encoding.storage_format();
    let view_formats = [encoding.view_format()];
    device.create_texture_with_data(
        queue,
        &wgpu::TextureDescriptor {
            label: Some("viewer reference"),
            size: wgpu::Extent3d {
                width: size.0,
                height: size.1,
                depth_or_array_layers: 1,
            },
            mip_level_count: mips.len() as u32,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage: wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: if view_formats[0] == format {
                &[]
            } else {
                &view_formats
            },
        },
        wgpu::util::TextureDataOrder::MipMajor,
        &mips.concat(),
    )
}
