//! Decode on load: every mip of a material into ordinary textures, and mips into buffers.

use std::fmt::Write as _;

use ntc_format::{Channel, ColorSpace, MipImage, SampleFormat, Semantic, SourceMap};
use wgpu::util::DeviceExt as _;

use crate::error::{Error, Result, scoped};
use crate::material::GpuMaterial;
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

    fn wgsl(self) -> &'static str {
        match self {
            TextureEncoding::Unorm8 | TextureEncoding::Srgb8 => "rgba8unorm",
            TextureEncoding::Float16 => "rgba16float",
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
pub struct TexturePlan {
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

/// A material decoded into ordinary textures (decode on load).
#[derive(Debug)]
pub struct DecodedMaterial {
    /// The textures, as [`TexturePlan`] groups them.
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

    /// The locations of every channel with `semantic`, in channel order (e.g. the three
    /// albedo channels).
    pub fn find(&self, semantic: Semantic) -> Vec<ChannelLocation> {
        self.channels
            .iter()
            .zip(&self.locations)
            .filter(|(c, _)| c.semantic == semantic)
            .map(|(_, &l)| l)
            .collect()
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

const WORKGROUP: u32 = 8;
const PASS_UNIFORM_STRIDE: u64 = 256;

fn pass_uniform_entry() -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding: 0,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: wgpu::BufferSize::new(16),
        },
        count: None,
    }
}

const PASS_WGSL: &str = "
struct NtcPass { mip: u32, p0: u32, p1: u32, p2: u32 }
@group(1) @binding(0) var<uniform> ntc_pass: NtcPass;
";

/// Source of the decode-to-textures kernel for `textures` (encoding, channels).
pub(crate) fn textures_kernel(library: &str, textures: &[(TextureEncoding, Vec<usize>)]) -> String {
    let mut s = String::from(library);
    s.push_str(PASS_WGSL);
    for (k, (e, _)) in textures.iter().enumerate() {
        let _ = writeln!(
            s,
            "@group(1) @binding({}) var ntc_out{k}: texture_storage_2d<{}, write>;",
            k + 1,
            e.wgsl()
        );
    }
    let _ = writeln!(
        s,
        "
@compute @workgroup_size({WORKGROUP}, {WORKGROUP}, 1)
fn ntc_decode_to_textures(@builtin(global_invocation_id) id: vec3<u32>) {{
    let size = ntc_mip_size(ntc_pass.mip);
    if id.x >= size.x || id.y >= size.y {{
        return;
    }}
    var t = ntc_decode_texel(ntc_pass.mip, id.xy);"
    );
    for (k, (_, channels)) in textures.iter().enumerate() {
        let comp = |i: usize| match channels.get(i) {
            Some(&c) => format!("t.v[{}][{}]", c / 4, c % 4),
            None if i == 3 => "1.0".to_string(),
            None => "0.0".to_string(),
        };
        let _ = writeln!(
            s,
            "    textureStore(ntc_out{k}, id.xy, vec4<f32>({}, {}, {}, {}));",
            comp(0),
            comp(1),
            comp(2),
            comp(3)
        );
    }
    s.push_str("}\n");
    s
}

/// Source of the decode-to-buffer kernel.
pub(crate) fn buffer_kernel(library: &str) -> String {
    format!(
        "{library}{PASS_WGSL}
@group(1) @binding(1) var<storage, read_write> ntc_out: array<f32>;

@compute @workgroup_size({WORKGROUP}, {WORKGROUP}, 1)
fn ntc_decode_to_buffer(@builtin(global_invocation_id) id: vec3<u32>) {{
    let size = ntc_mip_size(ntc_pass.mip);
    if id.x >= size.x || id.y >= size.y {{
        return;
    }}
    var t = ntc_decode_texel(ntc_pass.mip, id.xy);
    let base = (id.y * size.x + id.x) * NTC_CHANNELS;
    for (var c = 0u; c < NTC_CHANNELS; c++) {{
        ntc_out[base + c] = t.v[c / 4u][c % 4u];
    }}
}}
"
    )
}

impl Runtime {
    fn pass_uniforms(&self, mips: u32) -> wgpu::Buffer {
        let mut bytes = vec![0u8; (PASS_UNIFORM_STRIDE * u64::from(mips)) as usize];
        for m in 0..mips {
            let at = (PASS_UNIFORM_STRIDE * u64::from(m)) as usize;
            bytes[at..at + 4].copy_from_slice(&m.to_le_bytes());
        }
        self.device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("ntc decode passes"),
                contents: &bytes,
                usage: wgpu::BufferUsages::UNIFORM,
            })
    }

    fn check_same_precision(&self, material: &GpuMaterial) -> Result<()> {
        if material.precision != self.precision {
            return Err(Error::InvalidArgument(format!(
                "material uploaded at {:?}, runtime decodes at {:?}",
                material.precision, self.precision
            )));
        }
        Ok(())
    }

    /// Decodes every mip of `material` into new textures (decode on load) and submits the
    /// work on the runtime's queue. The textures are ready for any later submission.
    ///
    /// # Errors
    /// [`Error::Limit`] if the device has no storage textures in compute shaders.
    pub fn decode_to_textures(&self, material: &GpuMaterial) -> Result<DecodedMaterial> {
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("ntc decode to textures"),
            });
        let decoded = self.encode_decode_to_textures(&mut encoder, material)?;
        self.queue.submit([encoder.finish()]);
        Ok(decoded)
    }

    /// Records decode on load into `encoder`: creates the textures and one compute pass per
    /// mip (and per group of storage textures the device can bind at once).
    ///
    /// # Errors
    /// As [`Runtime::decode_to_textures`].
    pub fn encode_decode_to_textures(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        material: &GpuMaterial,
    ) -> Result<DecodedMaterial> {
        self.check_same_precision(material)?;
        let per_pass = self.device.limits().max_storage_textures_per_shader_stage as usize;
        if per_pass == 0 {
            return Err(Error::Limit {
                limit: "max_storage_textures_per_shader_stage",
                what: "decode on load".into(),
                required: 1,
                available: 0,
            });
        }
        let plan = TexturePlan::new(&material.channels, &material.sources);
        let (w, h) = material.size();
        let max_dim = self.device.limits().max_texture_dimension_2d;
        if w.max(h) > max_dim {
            return Err(Error::Limit {
                limit: "max_texture_dimension_2d",
                what: format!("decoding a {w}x{h} material into textures"),
                required: w.max(h).into(),
                available: max_dim.into(),
            });
        }
        let mips = material.mip_count;
        let device = &self.device;
        let textures = scoped(device, "creating decoded textures", || {
            plan.textures
                .iter()
                .map(|(encoding, channels)| {
                    let format = encoding.storage_format();
                    let view_formats = [encoding.view_format()];
                    let texture = device.create_texture(&wgpu::TextureDescriptor {
                        label: Some("ntc decoded"),
                        size: wgpu::Extent3d {
                            width: w,
                            height: h,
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
                        encoding: *encoding,
                        channels: channels.clone(),
                    }
                })
                .collect::<Vec<_>>()
        })?;
        let uniforms = self.pass_uniforms(mips);
        let library = self.shader_library(&material.shape, 0);
        for (chunk_index, chunk) in plan.textures.chunks(per_pass).enumerate() {
            let first = chunk_index * per_pass;
            let mut entries = vec![pass_uniform_entry()];
            for (k, (e, _)) in chunk.iter().enumerate() {
                entries.push(wgpu::BindGroupLayoutEntry {
                    binding: k as u32 + 1,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::StorageTexture {
                        access: wgpu::StorageTextureAccess::WriteOnly,
                        format: e.storage_format(),
                        view_dimension: wgpu::TextureViewDimension::D2,
                    },
                    count: None,
                });
            }
            let (pipeline, pass_layout) = self.compute_pipeline(
                textures_kernel(&library, chunk),
                "ntc_decode_to_textures",
                &entries,
            )?;
            let groups = scoped(device, "binding decoded textures", || {
                (0..mips)
                    .map(|m| {
                        let views: Vec<_> = textures[first..first + chunk.len()]
                            .iter()
                            .map(|t| {
                                t.texture.create_view(&wgpu::TextureViewDescriptor {
                                    label: Some("ntc decode target"),
                                    format: Some(t.encoding.storage_format()),
                                    base_mip_level: m,
                                    mip_level_count: Some(1),
                                    ..Default::default()
                                })
                            })
                            .collect();
                        let mut entries = vec![wgpu::BindGroupEntry {
                            binding: 0,
                            resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                                buffer: &uniforms,
                                offset: PASS_UNIFORM_STRIDE * u64::from(m),
                                size: wgpu::BufferSize::new(16),
                            }),
                        }];
                        for (k, v) in views.iter().enumerate() {
                            entries.push(wgpu::BindGroupEntry {
                                binding: k as u32 + 1,
                                resource: wgpu::BindingResource::TextureView(v),
                            });
                        }
                        device.create_bind_group(&wgpu::BindGroupDescriptor {
                            label: Some("ntc decode pass"),
                            layout: &pass_layout,
                            entries: &entries,
                        })
                    })
                    .collect::<Vec<_>>()
            })?;
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("ntc decode to textures"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&pipeline);
            pass.set_bind_group(0, material.bind_group(), &[]);
            for (m, group) in groups.iter().enumerate() {
                let (mw, mh) = material.mip_size(m as u32);
                pass.set_bind_group(1, group, &[]);
                pass.dispatch_workgroups(mw.div_ceil(WORKGROUP), mh.div_ceil(WORKGROUP), 1);
            }
        }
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
    pub fn encode_decode_mip_to_buffer(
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
        let (pipeline, pass_layout) = self.compute_pipeline(
            buffer_kernel(&self.shader_library(&material.shape, 0)),
            "ntc_decode_to_buffer",
            &entries,
        )?;
        let uniforms = self.pass_uniforms(mip + 1);
        let device = &self.device;
        let group = scoped(device, "binding a decode buffer", || {
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("ntc decode to buffer"),
                layout: &pass_layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                            buffer: &uniforms,
                            offset: PASS_UNIFORM_STRIDE * u64::from(mip),
                            size: wgpu::BufferSize::new(16),
                        }),
                    },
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
        })?;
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

    /// Decodes `mip` on the GPU and reads it back (blocking): for tools and tests.
    ///
    /// # Errors
    /// As [`Runtime::encode_decode_mip_to_buffer`]; [`Error::Limit`] if the mip exceeds the
    /// device's storage binding size; [`Error::Gpu`] if reading back fails.
    pub fn read_mip(&self, material: &GpuMaterial, mip: u32) -> Result<MipImage> {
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
        })?;
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("ntc read mip"),
        });
        self.encode_decode_mip_to_buffer(&mut encoder, material, mip, &storage)?;
        encoder.copy_buffer_to_buffer(&storage, 0, &staging, 0, bytes);
        self.queue.submit([encoder.finish()]);
        let data = read_buffer(device, &staging)?;
        Ok(MipImage {
            width: w,
            height: h,
            channels: c,
            data: bytemuck::cast_slice(&data).to_vec(),
        })
    }
}

/// Maps a `MAP_READ` buffer whose copies are submitted, waits, and returns its bytes.
///
/// # Errors
/// [`Error::Gpu`] if mapping or waiting fails (device lost).
pub fn read_buffer(device: &wgpu::Device, buffer: &wgpu::Buffer) -> Result<Vec<u8>> {
    let (tx, rx) = std::sync::mpsc::channel();
    buffer.map_async(wgpu::MapMode::Read, .., move |r| {
        let _ = tx.send(r);
    });
    let gpu = |message: String| Error::Gpu {
        context: "reading back a buffer",
        message,
    };
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| gpu(e.to_string()))?;
    rx.recv()
        .map_err(|e| gpu(e.to_string()))?
        .map_err(|e| gpu(e.to_string()))?;
    let bytes = buffer
        .get_mapped_range(..)
        .map_err(|e| gpu(e.to_string()))?
        .to_vec();
    buffer.unmap();
    Ok(bytes)
}
