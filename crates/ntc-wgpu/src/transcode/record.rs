//! Recording a transcode into one command encoder: the BC textures with their mips, the
//! padded `rgba8unorm` sources the encoder reads and the buffers it writes its blocks to
//! ([`BcTargets`]), then three steps: decode every mip into the sources
//! (`shaders/ntc_decode_to_bc.wgsl`), encode them, copy the blocks into the textures.

use block_compression::GpuBlockCompressor;
use ntc_format::bc::{BcFormat, BcTexturePlan};

use super::textures::{BcTexture, wgpu_format};
use crate::bc_encoder::encoder_variant;
use crate::error::{Result, scoped};
use crate::material::GpuMaterial;
use crate::pass::{PassUniform, PassUniforms, StorageDecode, StorageLabels, StorageOutput};
use crate::runtime::Runtime;

const BC_WGSL: &str = include_str!("../../../../shaders/ntc_decode_to_bc.wgsl");

/// A mip's size padded to whole 4x4 blocks.
fn padded(size: (u32, u32)) -> (u32, u32) {
    (size.0.div_ceil(4) * 4, size.1.div_ceil(4) * 4)
}

/// The GPU objects of one transcode, per texture of its plan.
#[derive(Debug)]
pub(super) struct BcTargets {
    /// The BC textures, in the plan's order.
    pub(super) textures: Vec<BcTexture>,
    /// The encoder's input: per texture and mip, the padded `rgba8unorm` decode.
    pub(super) sources: Vec<Vec<wgpu::TextureView>>,
    /// Per texture, the blocks of every mip.
    buffers: Vec<wgpu::Buffer>,
    /// Where each mip's blocks go in its texture's buffer.
    offsets: Vec<Vec<u64>>,
    /// Each mip's size in texels.
    sizes: Vec<(u32, u32)>,
}

impl BcTargets {
    /// The textures of `plan` for a material of mip 0 `size` with mips of `sizes`, their
    /// sources and their block buffers.
    fn new(
        device: &wgpu::Device,
        plan: &[BcTexturePlan],
        size: (u32, u32),
        sizes: Vec<(u32, u32)>,
    ) -> Self {
        let offsets = plan
            .iter()
            .map(|t| {
                sizes
                    .iter()
                    .scan(0, |at, &(mw, mh)| {
                        let here = *at;
                        *at += t.format.image_bytes(mw, mh);
                        Some(here)
                    })
                    .collect()
            })
            .collect();
        let mips = sizes.len() as u32;
        let textures = plan
            .iter()
            .map(|t| bc_texture(device, t, size, mips))
            .collect();
        let sources = plan
            .iter()
            .map(|_| {
                sizes
                    .iter()
                    .map(|&s| source_view(device, padded(s)))
                    .collect()
            })
            .collect();
        let buffers = plan
            .iter()
            .map(|t| block_buffer(device, t.format, &sizes))
            .collect();
        BcTargets {
            textures,
            sources,
            buffers,
            offsets,
            sizes,
        }
    }

    /// Step 1: decodes every mip into the padded sources, as many textures a pass as the
    /// device binds (`per_pass`).
    async fn record_decode(
        &self,
        runtime: &Runtime,
        encoder: &mut wgpu::CommandEncoder,
        material: &GpuMaterial,
        per_pass: usize,
    ) -> Result<()> {
        let texels: Vec<(u32, u32)> = self.sizes.iter().map(|&s| padded(s)).collect();
        let uniforms = PassUniforms::new(&runtime.device, texels.len() as u32, |m| {
            let (pw, ph) = texels[m as usize];
            PassUniform {
                mip: m,
                p0: pw,
                p1: ph,
                p2: 0,
            }
        });
        let outputs: Vec<StorageOutput> = self
            .textures
            .iter()
            .map(|t| (wgpu::TextureFormat::Rgba8Unorm, t.channels.clone()))
            .collect();
        let decode = StorageDecode {
            material,
            outputs: &outputs,
            kernel: BC_WGSL,
            entry: "ntc_decode_to_bc",
            uniforms: &uniforms,
            texels: &texels,
            per_pass,
            labels: StorageLabels {
                binding: "binding BC sources",
                group: "ntc BC decode pass",
                pass: "ntc decode for BC",
            },
        };
        runtime
            .record_storage_decode(encoder, &decode, |t, m| self.sources[t][m as usize].clone())
            .await
    }

    /// Step 2: encodes every mip of every texture into its buffer.
    fn record_encode(&self, bc: &mut GpuBlockCompressor, encoder: &mut wgpu::CommandEncoder) {
        for (t, texture) in self.textures.iter().enumerate() {
            let variant = encoder_variant(texture.preset);
            for (m, &size) in self.sizes.iter().enumerate() {
                let (pw, ph) = padded(size);
                bc.add_compression_task(
                    variant,
                    &self.sources[t][m],
                    pw,
                    ph,
                    &self.buffers[t],
                    None,
                    Some(self.offsets[t][m] as u32),
                );
            }
        }
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("ntc BC encode"),
            timestamp_writes: None,
        });
        bc.compress(&mut pass);
    }

    /// Step 3: copies the blocks into the textures: a mip at once where its rows of blocks
    /// are aligned as buffer copies need, else a row of blocks at a time.
    fn record_copies(&self, encoder: &mut wgpu::CommandEncoder) {
        for (t, texture) in self.textures.iter().enumerate() {
            let block = texture.format.block_bytes() as u32;
            for (m, &size) in self.sizes.iter().enumerate() {
                let (pw, ph) = padded(size);
                let pitch = pw / 4 * block;
                let rows = ph / 4;
                let runs: Vec<(u32, u32)> =
                    if pitch.is_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) || rows == 1 {
                        vec![(0, rows)]
                    } else {
                        (0..rows).map(|r| (r, 1)).collect()
                    };
                for (row, count) in runs {
                    encoder.copy_buffer_to_texture(
                        wgpu::TexelCopyBufferInfo {
                            buffer: &self.buffers[t],
                            layout: wgpu::TexelCopyBufferLayout {
                                offset: self.offsets[t][m] + u64::from(row * pitch),
                                bytes_per_row: (count > 1).then_some(pitch),
                                rows_per_image: None,
                            },
                        },
                        wgpu::TexelCopyTextureInfo {
                            texture: &texture.texture,
                            mip_level: m as u32,
                            origin: wgpu::Origin3d {
                                x: 0,
                                y: row * 4,
                                z: 0,
                            },
                            aspect: wgpu::TextureAspect::All,
                        },
                        wgpu::Extent3d {
                            width: pw,
                            height: count * 4,
                            depth_or_array_layers: 1,
                        },
                    );
                }
            }
        }
    }
}

/// The BC texture of `t`, `size` at mip 0 with `mips` levels, and a view of all of them.
fn bc_texture(device: &wgpu::Device, t: &BcTexturePlan, size: (u32, u32), mips: u32) -> BcTexture {
    let texture = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("ntc BC"),
        size: wgpu::Extent3d {
            width: size.0,
            height: size.1,
            depth_or_array_layers: 1,
        },
        mip_level_count: mips,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu_format(t.format, t.srgb),
        usage: wgpu::TextureUsages::TEXTURE_BINDING
            | wgpu::TextureUsages::COPY_DST
            | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    });
    let view = texture.create_view(&wgpu::TextureViewDescriptor {
        label: Some("ntc BC"),
        ..Default::default()
    });
    BcTexture {
        texture,
        view,
        format: t.format,
        preset: t.preset,
        srgb: t.srgb,
        channels: t.channels.clone(),
        name: t.name.clone(),
    }
}

/// A padded mip's source: an `rgba8unorm` texture of `size` that the decode writes and the
/// encoder reads.
fn source_view(device: &wgpu::Device, size: (u32, u32)) -> wgpu::TextureView {
    device
        .create_texture(&wgpu::TextureDescriptor {
            label: Some("ntc BC source"),
            size: wgpu::Extent3d {
                width: size.0,
                height: size.1,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba8Unorm,
            usage: wgpu::TextureUsages::STORAGE_BINDING | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        })
        .create_view(&Default::default())
}

/// The buffer of a texture's blocks in `format`, every mip of `sizes` one after another.
fn block_buffer(device: &wgpu::Device, format: BcFormat, sizes: &[(u32, u32)]) -> wgpu::Buffer {
    let bytes: u64 = sizes
        .iter()
        .map(|&(mw, mh)| format.image_bytes(mw, mh))
        .sum();
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("ntc BC blocks"),
        size: bytes,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    })
}

impl Runtime {
    /// Records the transcode of mips `0..mips` of `material` into `plan`'s textures (made
    /// here with `mips` levels): a decode pass per mip into padded `rgba8unorm` sources
    /// (returned, per texture and mip), the encoder's pass and the copies into the textures.
    pub(super) async fn record_bc(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        material: &GpuMaterial,
        plan: &[BcTexturePlan],
        mips: u32,
        per_pass: usize,
    ) -> Result<(Vec<BcTexture>, Vec<Vec<wgpu::TextureView>>)> {
        let sizes: Vec<(u32, u32)> = (0..mips).map(|m| material.mip_size(m)).collect();
        let device = &self.device;
        let targets = scoped(device, "creating BC textures", || {
            BcTargets::new(device, plan, material.size(), sizes)
        })
        .await?;
        targets
            .record_decode(self, encoder, material, per_pass)
            .await?;
        scoped(device, "encoding BC blocks", || {
            let mut slot = self.bc_encoder.lock();
            let Some(bc) = slot.as_mut() else {
                unreachable!("prepared above");
            };
            targets.record_encode(bc, encoder);
        })
        .await?;
        targets.record_copies(encoder);
        Ok((targets.textures, targets.sources))
    }
}
