//! The viewer's renderer: a GGX-lit quad decoded per pixel with `ntc-wgpu`, accumulated
//! over frames while nothing changes, resolved (tone mapped) into an RGBA8 image. Used by the
//! window and by the headless `--screenshot` mode alike.

use std::collections::HashMap;
use std::fmt::Write as _;

use anyhow::{Context as _, Result};
use ntc_wgpu::format::{Addressing, Material};
use ntc_wgpu::{DecodedMaterial, GpuMaterial, Runtime, TextureEncoding, wgpu};
use wgpu::util::DeviceExt as _;

use crate::reference::Reference;
use crate::scene::{ChannelMap, Filter, SCENE_UNIFORM_SIZE, Scene, uniform_words};

const VIEWER_WGSL: &str = include_str!("../../../shaders/viewer.wgsl");
/// The accumulation target's format (linear HDR).
const ACCUMULATION: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;
/// The resolved image's format: sRGB-encoded values in an `Rgba8Unorm` texture (also
/// viewable as `Rgba8UnormSrgb`, which is how the window shows it).
pub const OUTPUT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

/// A material ready to draw: compressed on the GPU, decoded into textures (for the
/// hardware-filtered comparison), and the reference textures if any.
#[derive(Debug)]
pub struct LoadedMaterial {
    /// The material as read.
    pub material: Material,
    /// The compressed GPU copy.
    pub gpu: GpuMaterial,
    /// Decode on load's textures.
    pub decoded: DecodedMaterial,
    /// The original textures, laid out like `decoded`, if a reference folder was given.
    pub reference: Option<Reference>,
    /// Which channel is what.
    pub map: ChannelMap,
    /// Size of the file in bytes (0 if not from a file).
    pub file_bytes: u64,
    textures_group: wgpu::BindGroup,
    textures_layout: wgpu::BindGroupLayout,
}

/// GPU time of the frame pass, from timestamp queries when the device has them.
#[derive(Debug)]
struct GpuTimer {
    queries: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    readback: wgpu::Buffer,
    /// 0 idle, 1 recorded in a command buffer, 2 mapping.
    state: u8,
    mapped: std::sync::Arc<std::sync::atomic::AtomicBool>,
    period_ns: f32,
    last_ms: Option<f32>,
}

impl GpuTimer {
    fn new(device: &wgpu::Device, queue: &wgpu::Queue) -> Option<Self> {
        if !device.features().contains(wgpu::Features::TIMESTAMP_QUERY) {
            return None;
        }
        let buffer = |usage| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("viewer timestamps"),
                size: 16,
                usage,
                mapped_at_creation: false,
            })
        };
        Some(GpuTimer {
            queries: device.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("viewer frame time"),
                ty: wgpu::QueryType::Timestamp,
                count: 2,
            }),
            resolve: buffer(wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC),
            readback: buffer(wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST),
            state: 0,
            mapped: Default::default(),
            period_ns: queue.get_timestamp_period(),
            last_ms: None,
        })
    }

    /// Picks up a finished readback without blocking.
    fn collect(&mut self, device: &wgpu::Device) {
        if self.state != 2 {
            return;
        }
        let _ = device.poll(wgpu::PollType::Poll);
        if !self.mapped.swap(false, std::sync::atomic::Ordering::AcqRel) {
            return;
        }
        if let Ok(view) = self.readback.get_mapped_range(..) {
            let t: [u64; 2] = bytemuck::pod_read_unaligned(&view[..16]);
            self.last_ms = Some(t[1].saturating_sub(t[0]) as f32 * self.period_ns * 1e-6);
        }
        self.readback.unmap();
        self.state = 0;
    }
}

/// Renders one material at one size.
#[derive(Debug)]
pub struct Renderer {
    runtime: Runtime,
    queue: wgpu::Queue,
    scene_layout: wgpu::BindGroupLayout,
    resolve_layout: wgpu::BindGroupLayout,
    scene_buffer: wgpu::Buffer,
    pipelines: HashMap<Filter, wgpu::RenderPipeline>,
    resolve_pipeline: Option<wgpu::RenderPipeline>,
    size: (u32, u32),
    accumulation: Option<wgpu::Texture>,
    output: Option<wgpu::Texture>,
    /// Frames accumulated into the current picture.
    pub frames: u32,
    last_scene: Option<Scene>,
    /// Number of frames rendered in all (the noise seed).
    frame_counter: u32,
    timer: Option<GpuTimer>,
}

fn texture_entries(count: usize) -> Vec<wgpu::BindGroupLayoutEntry> {
    let mut entries = vec![wgpu::BindGroupLayoutEntry {
        binding: 0,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
        count: None,
    }];
    for i in 0..2 * count {
        entries.push(wgpu::BindGroupLayoutEntry {
            binding: 1 + i as u32,
            visibility: wgpu::ShaderStages::FRAGMENT,
            ty: wgpu::BindingType::Texture {
                sample_type: wgpu::TextureSampleType::Float { filterable: true },
                view_dimension: wgpu::TextureViewDimension::D2,
                multisampled: false,
            },
            count: None,
        });
    }
    entries
}

/// WGSL for the texture bindings and the two functions that read them into an `NtcTexel`.
fn textures_wgsl(decoded: &DecodedMaterial) -> String {
    let n = decoded.textures.len();
    let mut s = String::from("@group(2) @binding(0) var viewer_sampler: sampler;\n");
    for (prefix, first) in [("decoded", 1), ("reference", 1 + n)] {
        for k in 0..n {
            let _ = writeln!(
                s,
                "@group(2) @binding({}) var {prefix}_{k}: texture_2d<f32>;",
                first + k
            );
        }
        let name = if prefix == "decoded" {
            "viewer_sample_textures"
        } else {
            "viewer_sample_reference"
        };
        let _ = writeln!(
            s,
            "fn {name}(uv: vec2<f32>, ddx: vec2<f32>, ddy: vec2<f32>) -> NtcTexel {{\n    var t: NtcTexel;"
        );
        for (k, tex) in decoded.textures.iter().enumerate() {
            let _ = writeln!(
                s,
                "    let s{k} = textureSampleGrad({prefix}_{k}, viewer_sampler, uv, ddx, ddy);"
            );
            for (component, &c) in tex.channels.iter().enumerate() {
                let value = format!("s{k}[{component}]");
                // sRGB views return linear values; NtcTexel holds stored (encoded) ones.
                let value = if tex.encoding == TextureEncoding::Srgb8 {
                    format!("linear_to_srgb1({value})")
                } else {
                    value
                };
                let _ = writeln!(s, "    t.v[{}][{}] = {value};", c / 4, c % 4);
            }
        }
        s.push_str("    return t;\n}\n");
    }
    s
}

fn sample_wgsl(filter: Filter) -> &'static str {
    match filter {
        Filter::Nearest => {
            "fn viewer_sample(uv: vec2<f32>, ddx: vec2<f32>, ddy: vec2<f32>, noise: vec4<f32>) -> NtcTexel {
    let loc = ntc_stochastic_location(uv, ddx, ddy, vec2<f32>(0.0), 1.0);
    return ntc_decode_texel(loc.mip, loc.texel);
}\n"
        }
        Filter::Stochastic => {
            "fn viewer_sample(uv: vec2<f32>, ddx: vec2<f32>, ddy: vec2<f32>, noise: vec4<f32>) -> NtcTexel {
    return ntc_sample_stochastic(uv, ddx, ddy, noise);
}\n"
        }
        Filter::Gaussian => {
            "fn viewer_sample(uv: vec2<f32>, ddx: vec2<f32>, ddy: vec2<f32>, noise: vec4<f32>) -> NtcTexel {
    return ntc_sample_stochastic_gaussian(uv, ddx, ddy, noise, 0.5);
}\n"
        }
        Filter::Trilinear => {
            "fn viewer_sample(uv: vec2<f32>, ddx: vec2<f32>, ddy: vec2<f32>, noise: vec4<f32>) -> NtcTexel {
    return ntc_sample_trilinear(uv, ddx, ddy);
}\n"
        }
        Filter::Textures => {
            "fn viewer_sample(uv: vec2<f32>, ddx: vec2<f32>, ddy: vec2<f32>, noise: vec4<f32>) -> NtcTexel {
    return viewer_sample_textures(uv, ddx, ddy);
}\n"
        }
    }
}

/// The viewer's complete WGSL for `filter` (public for the naga validation test).
pub fn shader_source(runtime: &Runtime, loaded: &LoadedMaterial, filter: Filter) -> String {
    runtime.shader_library(loaded.gpu.shape(), 1)
        + sample_wgsl(filter)
        + &textures_wgsl(&loaded.decoded)
        + VIEWER_WGSL
}

impl Renderer {
    /// A renderer on `runtime`'s device.
    pub fn new(runtime: &Runtime, queue: &wgpu::Queue) -> Self {
        let device = runtime.device();
        let uniform = |binding| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: wgpu::BufferSize::new(SCENE_UNIFORM_SIZE),
            },
            count: None,
        };
        let scene_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("viewer scene"),
            entries: &[uniform(0)],
        });
        let resolve_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("viewer resolve"),
            entries: &[
                uniform(0),
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: false },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
            ],
        });
        let scene_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("viewer scene"),
            size: SCENE_UNIFORM_SIZE,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Renderer {
            runtime: runtime.clone(),
            queue: queue.clone(),
            scene_layout,
            resolve_layout,
            scene_buffer,
            pipelines: HashMap::new(),
            resolve_pipeline: None,
            size: (0, 0),
            accumulation: None,
            output: None,
            frames: 0,
            last_scene: None,
            frame_counter: 0,
            timer: GpuTimer::new(device, queue),
        }
    }

    /// GPU time of the last measured frame pass in milliseconds (timestamp queries), if the
    /// device has `TIMESTAMP_QUERY`.
    pub fn gpu_frame_ms(&self) -> Option<f32> {
        self.timer.as_ref().and_then(|t| t.last_ms)
    }

    /// Picks up finished timestamp readbacks (non-blocking; `render` does it too).
    pub fn poll_timing(&mut self) {
        if let Some(t) = &mut self.timer {
            t.collect(self.runtime.device());
        }
    }

    /// Call after submitting the encoder given to [`Renderer::render`]: starts reading the
    /// frame's timestamps back (they are picked up, without blocking, on a later frame).
    pub fn after_submit(&mut self) {
        if let Some(t) = &mut self.timer
            && t.state == 1
        {
            let mapped = t.mapped.clone();
            t.readback.map_async(wgpu::MapMode::Read, .., move |r| {
                if r.is_ok() {
                    mapped.store(true, std::sync::atomic::Ordering::Release);
                }
            });
            t.state = 2;
        }
    }

    /// The runtime.
    pub fn runtime(&self) -> &Runtime {
        &self.runtime
    }

    /// Reads, uploads and decodes `material` (and loads `reference` textures if given).
    ///
    /// # Errors
    /// What the runtime refuses, and unreadable or mismatched reference images.
    pub fn load(
        &mut self,
        material: Material,
        file_bytes: u64,
        reference: Option<&std::path::Path>,
    ) -> Result<LoadedMaterial> {
        let gpu = self.runtime.upload(&material)?;
        let decoded = self.runtime.decode_to_textures(&gpu)?;
        let reference = match reference {
            Some(dir) => Some(
                Reference::load(&self.runtime, &material, &decoded, dir)
                    .with_context(|| format!("reference textures in {}", dir.display()))?,
            ),
            None => None,
        };
        let device = self.runtime.device();
        let n = decoded.textures.len();
        let textures_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("viewer textures"),
            entries: &texture_entries(n),
        });
        let address = match material.texture_set.addressing {
            Addressing::Clamp => wgpu::AddressMode::ClampToEdge,
            _ => wgpu::AddressMode::Repeat,
        };
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("viewer trilinear"),
            address_mode_u: address,
            address_mode_v: address,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            ..Default::default()
        });
        let mut entries = vec![wgpu::BindGroupEntry {
            binding: 0,
            resource: wgpu::BindingResource::Sampler(&sampler),
        }];
        let reference_views: Vec<&wgpu::TextureView> = match &reference {
            Some(r) => r.views.iter().collect(),
            None => decoded.textures.iter().map(|t| &t.view).collect(),
        };
        for (i, view) in decoded
            .textures
            .iter()
            .map(|t| &t.view)
            .chain(reference_views)
            .enumerate()
        {
            entries.push(wgpu::BindGroupEntry {
                binding: 1 + i as u32,
                resource: wgpu::BindingResource::TextureView(view),
            });
        }
        let textures_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("viewer textures"),
            layout: &textures_layout,
            entries: &entries,
        });
        let t = &material.texture_set;
        let map = ChannelMap::new(
            &t.channels
                .iter()
                .map(|c| (c.semantic, c.color_space))
                .collect::<Vec<_>>(),
        );
        self.pipelines.clear();
        self.last_scene = None;
        Ok(LoadedMaterial {
            material,
            gpu,
            decoded,
            reference,
            map,
            file_bytes,
            textures_group,
            textures_layout,
        })
    }

    fn pipeline(&mut self, loaded: &LoadedMaterial, filter: Filter) -> &wgpu::RenderPipeline {
        let device = self.runtime.device().clone();
        let runtime = &self.runtime;
        let layouts = [
            Some(&self.scene_layout),
            Some(self.runtime.bind_group_layout()),
            Some(&loaded.textures_layout),
        ];
        self.pipelines.entry(filter).or_insert_with(|| {
            let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("viewer"),
                // Generated only when the filter's pipeline is first needed, not per frame.
                source: wgpu::ShaderSource::Wgsl(shader_source(runtime, loaded, filter).into()),
            });
            let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("viewer"),
                bind_group_layouts: &layouts,
                immediate_size: 0,
            });
            let blend = wgpu::BlendComponent {
                src_factor: wgpu::BlendFactor::Constant,
                dst_factor: wgpu::BlendFactor::OneMinusConstant,
                operation: wgpu::BlendOperation::Add,
            };
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("viewer"),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some("vs_main"),
                    compilation_options: Default::default(),
                    buffers: &[],
                },
                primitive: wgpu::PrimitiveState::default(),
                depth_stencil: None,
                multisample: wgpu::MultisampleState::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some("fs_main"),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: ACCUMULATION,
                        blend: Some(wgpu::BlendState {
                            color: blend,
                            alpha: blend,
                        }),
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        })
    }

    fn resolve_pipeline(&mut self, loaded: &LoadedMaterial) -> wgpu::RenderPipeline {
        if let Some(p) = &self.resolve_pipeline {
            return p.clone();
        }
        let device = self.runtime.device();
        // The resolve entry points live in the same file; any filter's source declares
        // everything they use.
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("viewer resolve"),
            source: wgpu::ShaderSource::Wgsl(
                shader_source(&self.runtime, loaded, Filter::Textures).into(),
            ),
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("viewer resolve"),
            bind_group_layouts: &[Some(&self.resolve_layout)],
            immediate_size: 0,
        });
        let p = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("viewer resolve"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_fullscreen"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: None,
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_resolve"),
                compilation_options: Default::default(),
                targets: &[Some(OUTPUT.into())],
            }),
            multiview_mask: None,
            cache: None,
        });
        self.resolve_pipeline = Some(p.clone());
        p
    }

    fn ensure_size(&mut self, size: (u32, u32)) {
        if self.size == size && self.accumulation.is_some() {
            return;
        }
        let device = self.runtime.device();
        let make = |format, usage, view_formats: &[wgpu::TextureFormat]| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some("viewer target"),
                size: wgpu::Extent3d {
                    width: size.0,
                    height: size.1,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats,
            })
        };
        self.accumulation = Some(make(
            ACCUMULATION,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            &[],
        ));
        self.output = Some(make(
            OUTPUT,
            wgpu::TextureUsages::RENDER_ATTACHMENT
                | wgpu::TextureUsages::TEXTURE_BINDING
                | wgpu::TextureUsages::COPY_SRC,
            &[wgpu::TextureFormat::Rgba8UnormSrgb],
        ));
        self.size = size;
        self.last_scene = None;
    }

    /// The resolved image (`OUTPUT` format, viewable as `Rgba8UnormSrgb`).
    pub fn output(&self) -> Option<&wgpu::Texture> {
        self.output.as_ref()
    }

    /// Renders one more frame of `scene` at `size` into `encoder`: restarts accumulation
    /// when the scene or size changed (or `accumulate` is off), then resolves into the
    /// output texture. Returns the number of frames in the picture.
    pub fn render(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        loaded: &LoadedMaterial,
        scene: &Scene,
        size: (u32, u32),
        accumulate: bool,
    ) -> u32 {
        let size = (size.0.max(1), size.1.max(1));
        self.ensure_size(size);
        if !accumulate || self.last_scene.as_ref() != Some(scene) {
            self.frames = 0;
        }
        self.last_scene = Some(*scene);
        // Only the stochastic filters change from frame to frame; the others converge in one.
        if self.frames > 0 && !scene.filter.is_stochastic() && scene.view != crate::scene::View::Mip
        {
            return self.frames;
        }
        let words = uniform_words(scene, &loaded.map, size, self.frame_counter);
        self.frame_counter = self.frame_counter.wrapping_add(1);
        self.queue
            .write_buffer(&self.scene_buffer, 0, bytemuck::cast_slice(&words));
        let pipeline = self.pipeline(loaded, scene.filter).clone();
        let resolve = self.resolve_pipeline(loaded);
        let device = self.runtime.device();
        let scene_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("viewer scene"),
            layout: &self.scene_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: self.scene_buffer.as_entire_binding(),
            }],
        });
        let accumulation = self
            .accumulation
            .as_ref()
            .expect("sized")
            .create_view(&Default::default());
        let weight = 1.0 / f64::from(self.frames + 1);
        if let Some(t) = &mut self.timer {
            t.collect(device);
        }
        let timed = self.timer.as_ref().filter(|t| t.state == 0);
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("viewer frame"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &accumulation,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: if self.frames == 0 {
                            wgpu::LoadOp::Clear(wgpu::Color {
                                r: 0.02,
                                g: 0.025,
                                b: 0.03,
                                a: 1.0,
                            })
                        } else {
                            wgpu::LoadOp::Load
                        },
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: None,
                timestamp_writes: timed.map(|t| wgpu::RenderPassTimestampWrites {
                    query_set: &t.queries,
                    beginning_of_pass_write_index: Some(0),
                    end_of_pass_write_index: Some(1),
                }),
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&pipeline);
            pass.set_blend_constant(wgpu::Color {
                r: weight,
                g: weight,
                b: weight,
                a: weight,
            });
            pass.set_bind_group(0, &scene_group, &[]);
            pass.set_bind_group(1, loaded.gpu.bind_group(), &[]);
            pass.set_bind_group(2, &loaded.textures_group, &[]);
            pass.draw(0..6, 0..1);
        }
        self.frames += 1;
        if let Some(t) = &mut self.timer
            && t.state == 0
        {
            encoder.resolve_query_set(&t.queries, 0..2, &t.resolve, 0);
            encoder.copy_buffer_to_buffer(&t.resolve, 0, &t.readback, 0, 16);
            t.state = 1;
        }
        let resolve_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("viewer resolve"),
            layout: &self.resolve_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: self.scene_buffer.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&accumulation),
                },
            ],
        });
        let output = self
            .output
            .as_ref()
            .expect("sized")
            .create_view(&Default::default());
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("viewer resolve"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &output,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&resolve);
            pass.set_bind_group(0, &resolve_group, &[]);
            pass.draw(0..3, 0..1);
        }
        self.frames
    }

    /// Copies the output image back (blocking).
    ///
    /// # Errors
    /// If nothing was rendered yet, or reading back fails.
    pub fn read_output(&self) -> Result<image::RgbaImage> {
        let texture = self.output.as_ref().context("nothing rendered yet")?;
        let device = self.runtime.device();
        let (w, h) = self.size;
        let row = (w * 4).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("viewer readback"),
            size: u64::from(row) * u64::from(h),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut encoder = device.create_command_encoder(&Default::default());
        encoder.copy_texture_to_buffer(
            texture.as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(row),
                    rows_per_image: None,
                },
            },
            texture.size(),
        );
        self.queue.submit([encoder.finish()]);
        let bytes = ntc_wgpu::read_buffer(device, &buffer)?;
        let mut image = image::RgbaImage::new(w, h);
        for (y, r) in bytes.chunks_exact(row as usize).enumerate() {
            for x in 0..w as usize {
                let p = &r[4 * x..4 * x + 4];
                image.put_pixel(x as u32, y as u32, image::Rgba([p[0], p[1], p[2], p[3]]));
            }
        }
        Ok(image)
    }
}

/// A buffer with `contents`, for the reference loader.
pub(crate) fn texture_with_mips(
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
