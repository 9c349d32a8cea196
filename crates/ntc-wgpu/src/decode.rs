//! Decode on load: every mip of a material into ordinary textures, and mips into buffers.

use ntc_format::{Channel, ColorSpace, MipImage, SampleFormat, SourceMap};

use crate::error::{Error, Result, scoped};
use crate::material::GpuMaterial;
use crate::pass::{
    PASS_WGSL, PassUniform, PassUniforms, StorageDecode, StorageLabels, StorageOutput, WORKGROUP,
    pass_uniform_entry,
};
use crate::readback::read_buffer;
use crate::runtime::Runtime;

/// How a decoded texture stores its four components.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TextureEncoding {
    /// `Rgba8Unorm`: linear 8-bit data (roughness, AO, normals from 8-bit sources...).
    Unorm8,
    /// sRGB-encoded 8-bit colour: an `Rgba8Unorm` texture (so that compute can write it)
    /// whose view, and any view an engine makes, is `Rgba8UnormSrgb` (declared in
    /// `view_formats`), so samplers return linear colour.
    Srgb8,
    /// `Rgba16Float`: channels whose sources had more than 8 bits (height from 16-bit or
    /// float files) or no source file.
    Float16,
}

impl TextureEncoding {
    /// The encoding a channel needs: sRGB colour, 8-bit data, or 16-bit float.
    pub fn for_channel(channel: &Channel, sources: &[SourceMap]) -> Self {
        if channel.color_space == ColorSpace::Srgb {
            return TextureEncoding::Srgb8;
        }
        let source = channel.source.and_then(|s| sources.get(usize::from(s)));
        match source.map(|s| s.sample_format) {
            Some(SampleFormat::U8) => TextureEncoding::Unorm8,
            _ => TextureEncoding::Float16,
        }
    }

    /// The format the texture is created with (and written by compute shaders in).
    pub fn storage_format(self) -> wgpu::TextureFormat {
        match self {
            TextureEncoding::Unorm8 | TextureEncoding::Srgb8 => wgpu::TextureFormat::Rgba8Unorm,
            TextureEncoding::Float16 => wgpu::TextureFormat::Rgba16Float,
        }
    }

    /// The format to sample it through.
    pub fn view_format(self) -> wgpu::TextureFormat {
        match self {
            TextureEncoding::Srgb8 => wgpu::TextureFormat::Rgba8UnormSrgb,
            other => other.storage_format(),
        }
    }

    fn bytes_per_texel(self) -> u64 {
        match self {
            TextureEncoding::Float16 => 8,
            _ => 4,
        }
    }
}

/// Which texture and component holds one channel after decode on load.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ChannelLocation {
    /// Index into [`DecodedMaterial::textures`].
    pub texture: usize,
    /// Component, 0 = R ... 3 = A.
    pub component: usize,
}

/// The textures a material decodes into: channels grouped four per texture, in channel
/// order within each [`TextureEncoding`] (sRGB textures first, then 8-bit, then 16-bit).
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct TexturePlan {
    /// For each texture, its encoding and the channels in its R, G, B, A (at most four;
    /// missing components decode as 0, alpha as 1).
    pub textures: Vec<(TextureEncoding, Vec<usize>)>,
    /// For each channel, where it lands.
    pub locations: Vec<ChannelLocation>,
}

impl TexturePlan {
    /// The plan for channels read from `sources`.
    pub fn new(channels: &[Channel], sources: &[SourceMap]) -> Self {
        let mut textures: Vec<(TextureEncoding, Vec<usize>)> = Vec::new();
        let mut locations = vec![
            ChannelLocation {
                texture: 0,
                component: 0
            };
            channels.len()
        ];
        for encoding in [
            TextureEncoding::Srgb8,
            TextureEncoding::Unorm8,
            TextureEncoding::Float16,
        ] {
            let members = (0..channels.len())
                .filter(|&c| TextureEncoding::for_channel(&channels[c], sources) == encoding);
            for c in members {
                match textures.last_mut() {
                    Some((e, list)) if *e == encoding && list.len() < 4 => list.push(c),
                    _ => textures.push((encoding, vec![c])),
                }
                let (texture, list) = (textures.len() - 1, &textures[textures.len() - 1].1);
                locations[c] = ChannelLocation {
                    texture,
                    component: list.len() - 1,
                };
            }
        }
        TexturePlan {
            textures,
            locations,
        }
    }
}

/// One texture of a [`DecodedMaterial`], with every mip decoded.
#[derive(Debug)]
pub struct DecodedTexture {
    /// The texture (`encoding.storage_format()`, all mips).
    pub texture: wgpu::Texture,
    /// A view of all mips in `encoding.view_format()`: bind it with a normal sampler.
    pub view: wgpu::TextureView,
    /// How it stores its components.
    pub encoding: TextureEncoding,
    /// The channels in R, G, B, A.
    pub channels: Vec<usize>,
}

impl DecodedTexture {
    /// A texture of `size` with `mips` levels in `encoding`, holding `channels`, and its view.
    fn new(
        device: &wgpu::Device,
        encoding: TextureEncoding,
        channels: &[usize],
        size: (u32, u32),
        mips: u32,
    ) -> Self {
        let format = encoding.storage_format();
        let view_formats = [encoding.view_format()];
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("ntc decoded"),
            size: wgpu::Extent3d {
                width: size.0,
                height: size.1,
                depth_or_array_layers: 1,
            },
            mip_level_count: mips,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage: wgpu::TextureUsages::STORAGE_BINDING
                | wgpu::TextureUsages::TEXTURE_BINDING
                | wgpu::TextureUsages::COPY_SRC
                | wgpu::TextureUsages::COPY_DST,
            view_formats: if view_formats[0] == format {
                &[]
            } else {
                &view_formats
            },
        });
        let view = texture.create_view(&wgpu::TextureViewDescriptor {
            label: Some("ntc decoded"),
            format: Some(encoding.view_format()),
            usage: Some(wgpu::TextureUsages::TEXTURE_BINDING),
            ..Default::default()
        });
        DecodedTexture {
            texture,
            view,
            encoding,
            channels: channels.to_vec(),
        }
    }

    /// The view that decode on load writes mip `mip` through.
    fn target(&self, mip: u32) -> wgpu::TextureView {
        self.texture.create_view(&wgpu::TextureViewDescriptor {
            label: Some("ntc decode target"),
            format: Some(self.encoding.storage_format()),
            base_mip_level: mip,
            mip_level_count: Some(1),
            ..Default::default()
        })
    }
}

/// A material decoded into ordinary textures (decode on load).
#[derive(Debug)]
pub struct DecodedMaterial {
    /// The textures, as decode on load groups the channels into them (`TexturePlan`).
    pub textures: Vec<DecodedTexture>,
    /// For each channel, its texture and component.
    pub locations: Vec<ChannelLocation>,
    /// The channels, in the material's order.
    pub channels: Vec<Channel>,
}

impl DecodedMaterial {
    /// Where channel `channel` is.
    ///
    /// # Panics
    /// If `channel` is not below the channel count.
    pub fn location(&self, channel: usize) -> ChannelLocation {
        self.locations[channel]
    }

    /// GPU memory of all the textures and their mips, in bytes.
    pub fn memory_bytes(&self) -> u64 {
        self.textures
            .iter()
            .map(|t| {
                let size = t.texture.size();
                (0..t.texture.mip_level_count())
                    .map(|m| {
                        let (w, h) = ntc_format::mip_size(size.width, size.height, m);
                        u64::from(w) * u64::from(h) * t.encoding.bytes_per_texel()
                    })
                    .sum::<u64>()
            })
            .sum()
    }
}

pub(crate) const BUFFER_WGSL: &str = include_str!("../../../shaders/ntc_decode_to_buffer.wgsl");

/// Source of the decode-to-buffer kernel: the library, the pass uniform and
/// `shaders/ntc_decode_to_buffer.wgsl`.
pub(crate) fn buffer_kernel(library: &str) -> String {
    [library, PASS_WGSL, BUFFER_WGSL].concat()
}

impl Runtime {
    /// Decodes every mip of `material` into new textures (decode on load) and submits the
    /// work on the runtime's queue. The textures are ready for any later submission.
    ///
    /// # Errors
    /// [`Error::Limit`] if the device has no storage textures in compute shaders.
    pub async fn decode_to_textures(&self, material: &GpuMaterial) -> Result<DecodedMaterial> {
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("ntc decode to textures"),
            });
        let decoded = self
            .encode_decode_to_textures(&mut encoder, material)
            .await?;
        self.queue.submit([encoder.finish()]);
        Ok(decoded)
    }

    /// Records decode on load into `encoder`: creates the textures and one compute pass per
    /// mip (and per group of storage textures the device can bind at once).
    ///
    /// # Errors
    /// As [`Runtime::decode_to_textures`].
    pub async fn encode_decode_to_textures(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        material: &GpuMaterial,
    ) -> Result<DecodedMaterial> {
        self.check_same_precision(material)?;
        let per_pass = self.storage_textures_per_pass("decode on load")?;
        let plan = TexturePlan::new(&material.channels, &material.sources);
        let (w, h) = material.size();
        self.check_texture_size(w, h, || {
            format!("decoding a {w}x{h} material into textures")
        })?;
        let mips = material.mip_count;
        let device = &self.device;
        let textures = scoped(device, "creating decoded textures", || {
            plan.textures
                .iter()
                .map(|(encoding, channels)| {
                    DecodedTexture::new(device, *encoding, channels, (w, h), mips)
                })
                .collect::<Vec<_>>()
        })
        .await?;
        let uniforms = PassUniforms::new(device, mips, PassUniform::mip);
        let outputs: Vec<StorageOutput> = plan
            .textures
            .iter()
            .map(|(encoding, channels)| (encoding.storage_format(), channels.clone()))
            .collect();
        let texels: Vec<(u32, u32)> = (0..mips).map(|m| material.mip_size(m)).collect();
        let decode = StorageDecode {
            material,
            outputs: &outputs,
            kernel: "",
            entry: "ntc_decode_to_textures",
            uniforms: &uniforms,
            texels: &texels,
            per_pass,
            labels: StorageLabels {
                binding: "binding decoded textures",
                group: "ntc decode pass",
                pass: "ntc decode to textures",
            },
        };
        self.record_storage_decode(encoder, &decode, |t, m| textures[t].target(m))
            .await?;
        Ok(DecodedMaterial {
            textures,
            locations: plan.locations,
            channels: material.channels.clone(),
        })
    }

    /// Records a decode of every texel of `mip` into `out` as f32 values, row-major with
    /// channels interleaved (the layout of [`MipImage`]), starting at byte 0.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] if `mip` is out of range or `out` is too small or lacks
    /// `STORAGE` usage.
    pub async fn encode_decode_mip_to_buffer(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        material: &GpuMaterial,
        mip: u32,
        out: &wgpu::Buffer,
    ) -> Result<()> {
        self.check_same_precision(material)?;
        if mip >= material.mip_count {
            return Err(Error::InvalidArgument(format!(
                "mip {mip} of a material with {} mips",
                material.mip_count
            )));
        }
        let (w, h) = material.mip_size(mip);
        let bytes = u64::from(w) * u64::from(h) * u64::from(material.shape.channels) * 4;
        if out.size() < bytes || !out.usage().contains(wgpu::BufferUsages::STORAGE) {
            return Err(Error::InvalidArgument(format!(
                "the output buffer must be a STORAGE buffer of at least {bytes} bytes"
            )));
        }
        let entries = [
            pass_uniform_entry(),
            wgpu::BindGroupLayoutEntry {
                binding: 1,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Storage { read_only: false },
                    has_dynamic_offset: false,
                    min_binding_size: wgpu::BufferSize::new(4),
                },
                count: None,
            },
        ];
        let (pipeline, pass_layout) = self
            .compute_pipeline(
                buffer_kernel(&material.shader_library(0)),
                "ntc_decode_to_buffer",
                &entries,
            )
            .await?;
        let uniforms = PassUniforms::new(&self.device, mip + 1, PassUniform::mip);
        let device = &self.device;
        let group = scoped(device, "binding a decode buffer", || {
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("ntc decode to buffer"),
                layout: &pass_layout,
                entries: &[
                    uniforms.binding(mip),
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                            buffer: out,
                            offset: 0,
                            size: wgpu::BufferSize::new(bytes),
                        }),
                    },
                ],
            })
        })
        .await?;
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("ntc decode to buffer"),
            timestamp_writes: None,
        });
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, material.bind_group(), &[]);
        pass.set_bind_group(1, &group, &[]);
        pass.dispatch_workgroups(w.div_ceil(WORKGROUP), h.div_ceil(WORKGROUP), 1);
        Ok(())
    }

    /// Decodes `mip` on the GPU and reads it back: for tools and tests. See
    /// [`crate::low_level::read_buffer`] for how the wait works.
    ///
    /// # Errors
    /// As [`Runtime::encode_decode_mip_to_buffer`]; [`Error::Limit`] if the mip exceeds the
    /// device's storage binding size; [`Error::Gpu`] if reading back fails.
    pub async fn read_mip(&self, material: &GpuMaterial, mip: u32) -> Result<MipImage> {
        let (w, h) = material.mip_size(mip.min(material.mip_count.saturating_sub(1)));
        let c = material.shape.channels;
        let bytes = u64::from(w) * u64::from(h) * u64::from(c) * 4;
        self.check_storage_size(bytes, || format!("reading back mip {mip}"))?;
        let device = &self.device;
        let (storage, staging) = scoped(device, "creating readback buffers", || {
            let make = |label, usage| {
                device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some(label),
                    size: bytes,
                    usage,
                    mapped_at_creation: false,
                })
            };
            (
                make(
                    "ntc decoded mip",
                    wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
                ),
                make(
                    "ntc readback",
                    wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                ),
            )
        })
        .await?;
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("ntc read mip"),
        });
        self.encode_decode_mip_to_buffer(&mut encoder, material, mip, &storage)
            .await?;
        encoder.copy_buffer_to_buffer(&storage, 0, &staging, 0, bytes);
        self.queue.submit([encoder.finish()]);
        let data = read_buffer(device, &staging).await?;
        Ok(MipImage {
            width: w,
            height: h,
            channels: c,
            data: bytemuck::cast_slice(&data).to_vec(),
        })
    }
}
