//! Transcode on load: a material decoded on the GPU and encoded to BCn there, in the same
//! submission, into ordinary block-compressed textures with every mip.
//!
//! The formats are the table of [`ntc_format::bc`] (the one the trainer's BC baseline and
//! `ntc decompress --format ktx2|dds` use); the encoder is `block_compression`'s compute
//! port of Intel's ISPC texture compressor (BC7 at its "basic" quality), which reads whole
//! 4x4 blocks of an `rgba8unorm` texture: each mip is first decoded into such a texture,
//! padded to whole blocks by repeating its last column and row
//! (`shaders/ntc_decode_to_bc.wgsl`), then encoded into a buffer and copied into the mip of
//! the BC texture.

use std::sync::{Arc, Mutex};

use block_compression::{BC7Settings, CompressionVariant, GpuBlockCompressor};
use ntc_format::Channel;
use ntc_format::bc::{
    BcChannel, BcFormat, BcProfile, BcTexturePlan, bc_layout, prefer_split, split_alternative,
};

use crate::decode::ChannelLocation;
use crate::error::{Error, Result, scoped};
use crate::material::GpuMaterial;
use crate::pass::{
    PASS_WGSL, PassUniform, PassUniforms, StorageDecode, StorageLabels, StorageOutput, WORKGROUP,
    pass_uniform_entry,
};
use crate::readback::read_buffer;
use crate::runtime::Runtime;

const BC_WGSL: &str = include_str!("../../../shaders/ntc_decode_to_bc.wgsl");
pub(crate) const ERROR_WGSL: &str = include_str!("../../../shaders/ntc_bc_error.wgsl");

/// One texture of a [`BcMaterial`], with every mip.
#[derive(Debug)]
pub struct BcTexture {
    /// The texture ([`BcTexture::wgpu_format`], all mips; `TEXTURE_BINDING | COPY_SRC`).
    pub texture: wgpu::Texture,
    /// A view of all its mips: bind it with a normal sampler.
    pub view: wgpu::TextureView,
    /// Its block format.
    pub format: BcFormat,
    /// Whether it is the format's sRGB form (samplers return linear colour).
    pub srgb: bool,
    /// The material's channels in its R, G, B, A (as many as it stores).
    pub channels: Vec<usize>,
    /// The source map it holds (`ntc_format::bc::BcTexturePlan::name`).
    pub name: String,
}

impl BcTexture {
    /// The `wgpu::TextureFormat` of the texture.
    pub fn wgpu_format(&self) -> wgpu::TextureFormat {
        wgpu_format(self.format, self.srgb)
    }
}

/// The `wgpu::TextureFormat` of a BC format (sRGB where `srgb` and it has one).
pub fn wgpu_format(format: BcFormat, srgb: bool) -> wgpu::TextureFormat {
    use wgpu::TextureFormat as F;
    match (format, srgb && format.has_srgb()) {
        (BcFormat::Bc1, false) => F::Bc1RgbaUnorm,
        (BcFormat::Bc1, true) => F::Bc1RgbaUnormSrgb,
        (BcFormat::Bc3, false) => F::Bc3RgbaUnorm,
        (BcFormat::Bc3, true) => F::Bc3RgbaUnormSrgb,
        (BcFormat::Bc4, _) => F::Bc4RUnorm,
        (BcFormat::Bc5, _) => F::Bc5RgUnorm,
        (BcFormat::Bc7, false) => F::Bc7RgbaUnorm,
        (BcFormat::Bc7, true) => F::Bc7RgbaUnormSrgb,
    }
}

/// A material transcoded to BC textures ([`Runtime::transcode_to_bc`]).
#[derive(Debug)]
pub struct BcMaterial {
    /// The profile that chose the formats.
    pub profile: BcProfile,
    /// The textures, in the order of `ntc_format::bc::bc_layout` (at
    /// [`BcProfile::HighAdaptive`], a normal map it stores as BC5 + BC4 is two textures in
    /// its BC7 texture's place).
    pub textures: Vec<BcTexture>,
    /// For each channel, its texture and component; `None` for a channel the material
    /// derives (a normal's z: the renderer computes it from x and y, `channels[c].derived`
    /// says how).
    pub locations: Vec<Option<ChannelLocation>>,
    /// The channels, in the material's order.
    pub channels: Vec<Channel>,
}

impl BcMaterial {
    /// Where channel `channel` is, `None` if it is derived.
    ///
    /// # Panics
    /// If `channel` is not below the channel count.
    pub fn location(&self, channel: usize) -> Option<ChannelLocation> {
        self.locations[channel]
    }

    /// GPU memory of all the textures and their mips, in bytes (whole blocks).
    pub fn memory_bytes(&self) -> u64 {
        self.textures
            .iter()
            .map(|t| {
                let size = t.texture.size();
                (0..t.texture.mip_level_count())
                    .map(|m| {
                        let (w, h) = ntc_format::mip_size(size.width, size.height, m);
                        t.format.image_bytes(w, h)
                    })
                    .sum::<u64>()
            })
            .sum()
    }
}

/// The runtime's BC encoder, made on first use and shared by clones of the runtime.
#[derive(Clone, Default)]
pub(crate) struct BcEncoder(Arc<Mutex<Option<GpuBlockCompressor>>>);

impl std::fmt::Debug for BcEncoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let ready = self.0.lock().is_ok_and(|e| e.is_some());
        f.debug_struct("BcEncoder").field("ready", &ready).finish()
    }
}

/// The encoder's variant for `format` storing `components` channels.
fn variant(format: BcFormat, components: usize) -> CompressionVariant {
    match format {
        BcFormat::Bc1 => CompressionVariant::BC1,
        BcFormat::Bc3 => CompressionVariant::BC3,
        BcFormat::Bc4 => CompressionVariant::BC4,
        BcFormat::Bc5 => CompressionVariant::BC5,
        BcFormat::Bc7 if components == 4 => CompressionVariant::BC7(BC7Settings::alpha_basic()),
        BcFormat::Bc7 => CompressionVariant::BC7(BC7Settings::opaque_basic()),
    }
}

/// A mip's size padded to whole 4x4 blocks.
fn padded(size: (u32, u32)) -> (u32, u32) {
    (size.0.div_ceil(4) * 4, size.1.div_ceil(4) * 4)
}

impl Runtime {
    fn check_bc(&self) -> Result<()> {
        if !self
            .device
            .features()
            .contains(wgpu::Features::TEXTURE_COMPRESSION_BC)
        {
            return Err(Error::MissingFeature {
                feature: wgpu::Features::TEXTURE_COMPRESSION_BC,
                needed_for: "transcoding to BC textures",
            });
        }
        Ok(())
    }

    /// Builds the BC encoder's pipelines now, rather than in the first
    /// [`Runtime::transcode_to_bc`]: every format's at once (BC7's is large: seconds on
    /// some drivers, minutes on CPU rasterisers such as llvmpipe). Later calls return at
    /// once; clones of the runtime share the encoder.
    ///
    /// # Errors
    /// [`Error::MissingFeature`] if the device was created without
    /// [`wgpu::Features::TEXTURE_COMPRESSION_BC`]; [`Error::Gpu`] if creating the pipelines
    /// fails.
    pub async fn prepare_bc_encoder(&self) -> Result<()> {
        self.check_bc()?;
        if self.bc_encoder.0.lock().is_ok_and(|e| e.is_some()) {
            return Ok(());
        }
        let (device, queue) = (self.device.clone(), self.queue.clone());
        let made = scoped(&self.device, "building the BC encoder", || {
            GpuBlockCompressor::new(device, queue)
        })
        .await?;
        let mut slot = self.bc_encoder.0.lock().unwrap_or_else(|e| e.into_inner());
        slot.get_or_insert(made);
        Ok(())
    }

    /// Transcodes every mip of `material` to the BC textures `profile` chooses (decode and
    /// encode on the GPU, no CPU round trip) and submits the work on the runtime's queue.
    /// The textures are ready for any later submission.
    ///
    /// At [`BcProfile::HighAdaptive`], a material with a three-channel normal map first
    /// submits a trial of that map's mip 0 (BC7 and BC5 + BC4, and the error of each) and
    /// waits for its error sums (8 bytes per 8x8 texels read back) to choose the layout
    /// ([`prefer_split`]).
    ///
    /// ```no_run
    /// # async fn demo(runtime: &ntc_wgpu::Runtime, gpu: &ntc_wgpu::GpuMaterial) -> ntc_wgpu::Result<()> {
    /// use ntc_wgpu::format::bc::BcProfile;
    /// let bc = runtime.transcode_to_bc(gpu, BcProfile::High).await?;
    /// for t in &bc.textures {
    ///     println!("{}: {:?}, channels {:?}", t.name, t.wgpu_format(), t.channels);
    /// }
    /// println!("{} bytes", bc.memory_bytes());
    /// # Ok(()) }
    /// ```
    ///
    /// # Errors
    /// [`Error::MissingFeature`] without [`wgpu::Features::TEXTURE_COMPRESSION_BC`];
    /// [`Error::Unsupported`] if the material's sides are not multiples of 4 (BC textures
    /// need whole blocks at mip 0; decode it to textures instead); [`Error::Limit`] if the
    /// device cannot hold or write the textures; otherwise as [`Runtime::prepare_bc_encoder`].
    pub async fn transcode_to_bc(
        &self,
        material: &GpuMaterial,
        profile: BcProfile,
    ) -> Result<BcMaterial> {
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("ntc transcode to BC"),
            });
        let bc = self
            .encode_transcode_to_bc(&mut encoder, material, profile)
            .await?;
        self.queue.submit([encoder.finish()]);
        Ok(bc)
    }

    /// Records [`Runtime::transcode_to_bc`] into `encoder`: creates the textures, a decode
    /// pass per mip, the encoder's pass and the copies into the textures. At
    /// [`BcProfile::HighAdaptive`] the trial that chooses a normal map's layout is submitted
    /// and awaited here, before anything is recorded into `encoder`.
    ///
    /// # Errors
    /// As [`Runtime::transcode_to_bc`].
    pub async fn encode_transcode_to_bc(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        material: &GpuMaterial,
        profile: BcProfile,
    ) -> Result<BcMaterial> {
        self.check_same_precision(material)?;
        self.check_bc()?;
        let (w, h) = material.size();
        if w % 4 != 0 || h % 4 != 0 {
            return Err(Error::Unsupported(format!(
                "BC textures need mip 0 sides that are multiples of 4, and this material is \
                 {w}x{h}: decode it to textures instead"
            )));
        }
        self.check_texture_size(w, h, || format!("transcoding a {w}x{h} material"))?;
        let per_pass = self.storage_textures_per_pass("transcode on load")?;
        self.prepare_bc_encoder().await?;
        let channels: Vec<BcChannel> = material.channels.iter().map(BcChannel::from).collect();
        let mut plan = bc_layout(profile, &channels, &material.sources);
        if profile == BcProfile::HighAdaptive {
            plan = self
                .choose_splits(material, plan, &channels, per_pass)
                .await?;
        }
        let (textures, _) = self
            .record_bc(encoder, material, &plan, material.mip_count, per_pass)
            .await?;
        let mut locations = vec![None; material.channels.len()];
        for (t, texture) in textures.iter().enumerate() {
            for (component, &c) in texture.channels.iter().enumerate() {
                locations[c] = Some(ChannelLocation {
                    texture: t,
                    component,
                });
            }
        }
        Ok(BcMaterial {
            profile,
            textures,
            locations,
            channels: material.channels.clone(),
        })
    }

    /// [`BcProfile::HighAdaptive`]'s choice: mip 0 of each three-channel normal map of
    /// `plan` encoded both ways ([`split_alternative`]) in a submission of its own, both
    /// errors measured on the GPU (`shaders/ntc_bc_error.wgsl`) and read back (8 bytes per
    /// 8x8 texels), and the BC7 texture replaced by the pair where [`prefer_split`] says
    /// so. The trial's textures are dropped; the caller encodes the chosen layout.
    async fn choose_splits(
        &self,
        material: &GpuMaterial,
        plan: Vec<BcTexturePlan>,
        channels: &[BcChannel],
        per_pass: usize,
    ) -> Result<Vec<BcTexturePlan>> {
        let splits: Vec<Option<[BcTexturePlan; 2]>> = plan
            .iter()
            .map(|t| split_alternative(BcProfile::HighAdaptive, t, channels))
            .collect();
        let trial: Vec<BcTexturePlan> = plan
            .iter()
            .zip(&splits)
            .filter_map(|(t, s)| s.as_ref().map(|[xy, z]| [t.clone(), xy.clone(), z.clone()]))
            .flatten()
            .collect();
        if trial.is_empty() {
            return Ok(plan);
        }
        let device = &self.device;
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("ntc bc-high-adaptive trial"),
        });
        let (textures, sources) = self
            .record_bc(&mut encoder, material, &trial, 1, per_pass)
            .await?;
        let (w, h) = material.size();
        let groups = (w.div_ceil(WORKGROUP), h.div_ceil(WORKGROUP));
        let sums_bytes = u64::from(groups.0) * u64::from(groups.1) * 8;
        let maps = trial.len() / 3;
        let mut entries = vec![pass_uniform_entry()];
        for binding in 1..=4 {
            entries.push(wgpu::BindGroupLayoutEntry {
                binding,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Float { filterable: true },
                    view_dimension: wgpu::TextureViewDimension::D2,
                    multisampled: false,
                },
                count: None,
            });
        }
        entries.push(wgpu::BindGroupLayoutEntry {
            binding: 5,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only: false },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        });
        let source = [PASS_WGSL, ERROR_WGSL].concat();
        let (pipeline, pass_layout) = self
            .compute_pipeline(source, "ntc_bc_error", &entries)
            .await?;
        let uniforms = PassUniforms::new(device, 1, |_| PassUniform {
            mip: 0,
            p0: w,
            p1: h,
            p2: groups.0,
        });
        let (sums, readback, binds) = scoped(device, "measuring bc-high-adaptive's choice", || {
            let sums: Vec<wgpu::Buffer> = (0..maps)
                .map(|_| {
                    device.create_buffer(&wgpu::BufferDescriptor {
                        label: Some("ntc BC error sums"),
                        size: sums_bytes,
                        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
                        mapped_at_creation: false,
                    })
                })
                .collect();
            let readback = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("ntc BC error readback"),
                size: sums_bytes * maps as u64,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let binds: Vec<wgpu::BindGroup> = (0..maps)
                .map(|n| {
                    let view = |binding, view| wgpu::BindGroupEntry {
                        binding,
                        resource: wgpu::BindingResource::TextureView(view),
                    };
                    device.create_bind_group(&wgpu::BindGroupDescriptor {
                        label: Some("ntc BC error pass"),
                        layout: &pass_layout,
                        entries: &[
                            uniforms.binding(0),
                            view(1, &sources[3 * n][0]),
                            view(2, &textures[3 * n].view),
                            view(3, &textures[3 * n + 1].view),
                            view(4, &textures[3 * n + 2].view),
                            wgpu::BindGroupEntry {
                                binding: 5,
                                resource: sums[n].as_entire_binding(),
                            },
                        ],
                    })
                })
                .collect();
            (sums, readback, binds)
        })
        .await?;
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("ntc BC error"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&pipeline);
            pass.set_bind_group(0, material.bind_group(), &[]);
            for group in &binds {
                pass.set_bind_group(1, group, &[]);
                pass.dispatch_workgroups(groups.0, groups.1, 1);
            }
        }
        for (n, buffer) in sums.iter().enumerate() {
            encoder.copy_buffer_to_buffer(buffer, 0, &readback, sums_bytes * n as u64, sums_bytes);
        }
        self.queue.submit([encoder.finish()]);
        let bytes = read_buffer(device, &readback).await?;
        let words: &[u32] = bytemuck::cast_slice(&bytes);
        let mut split = splits.into_iter();
        let mut measured = words.chunks_exact((sums_bytes / 4) as usize);
        let mut chosen = Vec::with_capacity(plan.len() + maps);
        for texture in plan {
            match split.next().flatten() {
                None => chosen.push(texture),
                Some(pair) => {
                    let sums = measured.next().expect("one measure per normal map");
                    let total =
                        |k: usize| -> u64 { sums.chunks_exact(2).map(|s| u64::from(s[k])).sum() };
                    if prefer_split(total(0), total(1), u64::from(w) * u64::from(h) * 3) {
                        chosen.extend(pair);
                    } else {
                        chosen.push(texture);
                    }
                }
            }
        }
        Ok(chosen)
    }

    /// Records the transcode of mips `0..mips` of `material` into `plan`'s textures (made
    /// here with `mips` levels): a decode pass per mip into padded `rgba8unorm` sources
    /// (returned, per texture and mip), the encoder's pass and the copies into the textures.
    async fn record_bc(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        material: &GpuMaterial,
        plan: &[BcTexturePlan],
        mips: u32,
        per_pass: usize,
    ) -> Result<(Vec<BcTexture>, Vec<Vec<wgpu::TextureView>>)> {
        let (w, h) = material.size();
        let sizes: Vec<(u32, u32)> = (0..mips).map(|m| material.mip_size(m)).collect();
        // Where each mip's blocks go in its texture's buffer.
        let offsets: Vec<Vec<u64>> = plan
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
        let device = &self.device;
        let (textures, sources, buffers) = scoped(device, "creating BC textures", || {
            let textures: Vec<BcTexture> = plan
                .iter()
                .map(|t| {
                    let format = wgpu_format(t.format, t.srgb);
                    let texture = device.create_texture(&wgpu::TextureDescriptor {
                        label: Some("ntc BC"),
                        size: wgpu::Extent3d {
                            width: w,
                            height: h,
                            depth_or_array_layers: 1,
                        },
                        mip_level_count: mips,
                        sample_count: 1,
                        dimension: wgpu::TextureDimension::D2,
                        format,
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
                        srgb: t.srgb,
                        channels: t.channels.clone(),
                        name: t.name.clone(),
                    }
                })
                .collect();
            // The encoder's input: per texture and mip, the padded rgba8unorm decode.
            let sources: Vec<Vec<wgpu::TextureView>> = plan
                .iter()
                .map(|_| {
                    sizes
                        .iter()
                        .map(|&size| {
                            let (pw, ph) = padded(size);
                            device
                                .create_texture(&wgpu::TextureDescriptor {
                                    label: Some("ntc BC source"),
                                    size: wgpu::Extent3d {
                                        width: pw,
                                        height: ph,
                                        depth_or_array_layers: 1,
                                    },
                                    mip_level_count: 1,
                                    sample_count: 1,
                                    dimension: wgpu::TextureDimension::D2,
                                    format: wgpu::TextureFormat::Rgba8Unorm,
                                    usage: wgpu::TextureUsages::STORAGE_BINDING
                                        | wgpu::TextureUsages::TEXTURE_BINDING,
                                    view_formats: &[],
                                })
                                .create_view(&Default::default())
                        })
                        .collect()
                })
                .collect();
            let buffers: Vec<wgpu::Buffer> = plan
                .iter()
                .map(|t| {
                    let bytes: u64 = sizes
                        .iter()
                        .map(|&(mw, mh)| t.format.image_bytes(mw, mh))
                        .sum();
                    device.create_buffer(&wgpu::BufferDescriptor {
                        label: Some("ntc BC blocks"),
                        size: bytes,
                        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
                        mapped_at_creation: false,
                    })
                })
                .collect();
            (textures, sources, buffers)
        })
        .await?;

        // 1. Decode every mip into the padded sources, as many textures a pass as bind.
        let texels: Vec<(u32, u32)> = sizes.iter().map(|&s| padded(s)).collect();
        let uniforms = PassUniforms::new(device, mips, |m| {
            let (pw, ph) = texels[m as usize];
            PassUniform {
                mip: m,
                p0: pw,
                p1: ph,
                p2: 0,
            }
        });
        let outputs: Vec<StorageOutput> = plan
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
        self.record_storage_decode(encoder, &decode, |t, m| sources[t][m as usize].clone())
            .await?;

        // 2. Encode every mip of every texture into its buffer.
        scoped(device, "encoding BC blocks", || {
            let mut slot = self.bc_encoder.0.lock().unwrap_or_else(|e| e.into_inner());
            let Some(bc) = slot.as_mut() else {
                unreachable!("prepared above");
            };
            for (t, texture) in plan.iter().enumerate() {
                let variant = variant(texture.format, texture.channels.len());
                for (m, &size) in sizes.iter().enumerate() {
                    let (pw, ph) = padded(size);
                    bc.add_compression_task(
                        variant,
                        &sources[t][m],
                        pw,
                        ph,
                        &buffers[t],
                        None,
                        Some(offsets[t][m] as u32),
                    );
                }
            }
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("ntc BC encode"),
                timestamp_writes: None,
            });
            bc.compress(&mut pass);
        })
        .await?;

        // 3. Copy the blocks into the textures: a mip at once where its rows of blocks are
        // aligned as buffer copies need, else a row of blocks at a time.
        for (t, texture) in textures.iter().enumerate() {
            let block = texture.format.block_bytes() as u32;
            for (m, &size) in sizes.iter().enumerate() {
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
                            buffer: &buffers[t],
                            layout: wgpu::TexelCopyBufferLayout {
                                offset: offsets[t][m] + u64::from(row * pitch),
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
        Ok((textures, sources))
    }
}
