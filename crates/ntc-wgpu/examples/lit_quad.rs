//! A minimal headless "engine" that integrates ntc-wgpu: it loads a `.ntc` material, draws
//! a GGX-lit quad whose fragment shader decodes the material per pixel with stochastic
//! filtering (decode on sample), accumulates a few jittered frames, and writes a PNG.
//!
//! ```text
//! cargo run --release -p ntc-wgpu --example lit_quad -- material.ntc out.png [--size 640x480] [--frames 16]
//! ```
//!
//! Read it as the integration guide. The steps an engine takes are numbered.

use std::error::Error;
use std::path::{Path, PathBuf};

use ntc_wgpu::format::{ColorSpace, Limits, Material, Semantic};
use ntc_wgpu::{GpuMaterial, Runtime, RuntimeOptions, wgpu};

/// What to render.
#[derive(Clone, Debug)]
pub struct Options {
    /// The `.ntc` file.
    pub material: PathBuf,
    /// The PNG to write.
    pub output: PathBuf,
    /// Image size.
    pub width: u32,
    /// Image size.
    pub height: u32,
    /// Jittered frames averaged (temporal accumulation resolves the stochastic filter).
    pub frames: u32,
}

/// What the render did.
#[derive(Debug)]
pub struct Rendered {
    /// The adapter that rendered it.
    pub adapter: String,
    /// The RGBA8 (sRGB) image written.
    pub image: image::RgbaImage,
    /// GPU memory of the compressed material.
    pub material_bytes: u64,
}

#[allow(dead_code)]
fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match parse(&args).and_then(|o| run(&o)) {
        Ok(r) => println!(
            "rendered {}x{} on {} ({} bytes of material in GPU memory)",
            r.image.width(),
            r.image.height(),
            r.adapter,
            r.material_bytes
        ),
        Err(e) => {
            eprintln!("error: {e}");
            eprintln!("usage: lit_quad <material.ntc> <out.png> [--size WxH] [--frames N]");
            std::process::exit(1);
        }
    }
}

fn parse(args: &[String]) -> Result<Options, Box<dyn Error>> {
    let mut positional = Vec::new();
    let (mut width, mut height, mut frames) = (640, 480, 16);
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--size" => {
                let v = it.next().ok_or("--size needs WxH")?;
                let (w, h) = v.split_once('x').ok_or("--size needs WxH, e.g. 640x480")?;
                (width, height) = (w.parse()?, h.parse()?);
            }
            "--frames" => frames = it.next().ok_or("--frames needs a number")?.parse()?,
            _ => positional.push(PathBuf::from(a)),
        }
    }
    let [material, output] = <[PathBuf; 2]>::try_from(positional)
        .map_err(|_| "expected a material and an output path")?;
    if !(1..=8192).contains(&width) || !(1..=8192).contains(&height) || frames == 0 {
        return Err("size must be 1..=8192 each way and frames at least 1".into());
    }
    Ok(Options {
        material,
        output,
        width,
        height,
        frames,
    })
}

/// The engine's own shader. The NTC library comes first (it may start with `enable f16;`)
/// and its bindings sit at group 1; the engine's camera is group 0. `CHANNELS` is generated
/// from the material's channel semantics.
const ENGINE_WGSL: &str = r#"
struct Camera {
    view_proj: mat4x4<f32>,
    eye: vec4<f32>,
    light_dir: vec4<f32>,
    // (1 / frames, 0, 0, 0)
    params: vec4<f32>,
}
@group(0) @binding(0) var<uniform> camera: Camera;

struct VertexOut {
    @builtin(position) position: vec4<f32>,
    @location(0) uv: vec2<f32>,
    @location(1) world: vec3<f32>,
    @location(2) @interpolate(flat) frame: u32,
}

@vertex
fn vs_main(@builtin(vertex_index) v: u32, @builtin(instance_index) frame: u32) -> VertexOut {
    // Two triangles of a 2x2 quad on the y = 0 plane, its texture tiled twice.
    let corners = array<vec2<f32>, 6>(
        vec2(-1.0, -1.0), vec2(1.0, -1.0), vec2(1.0, 1.0),
        vec2(-1.0, -1.0), vec2(1.0, 1.0), vec2(-1.0, 1.0));
    let c = corners[v];
    var out: VertexOut;
    out.world = vec3<f32>(c.x, 0.0, c.y);
    out.position = camera.view_proj * vec4<f32>(out.world, 1.0);
    out.uv = (c * vec2<f32>(1.0, -1.0) + 1.0);
    out.frame = frame;
    return out;
}

fn channel_or(t: NtcTexel, c: u32, fallback: f32) -> f32 {
    if c == NONE { return fallback; }
    return ntc_channel(t, c);
}

fn srgb_to_linear(c: vec3<f32>) -> vec3<f32> {
    return select(pow((c + 0.055) / 1.055, vec3(2.4)), c / 12.92, c <= vec3(0.04045));
}

@fragment
fn fs_main(in: VertexOut) -> @location(0) vec4<f32> {
    // Derivatives first, in uniform control flow; then one stochastic decode per pixel.
    let ddx_uv = dpdx(in.uv);
    let ddy_uv = dpdy(in.uv);
    let noise = ntc_noise(vec2<u32>(in.position.xy), in.frame, 0u);
    let t = ntc_sample_stochastic(in.uv, ddx_uv, ddy_uv, noise);

    var albedo = vec3(channel_or(t, ALBEDO.x, 0.5), channel_or(t, ALBEDO.y, 0.5), channel_or(t, ALBEDO.z, 0.5));
    if ALBEDO_SRGB { albedo = srgb_to_linear(albedo); }
    let nt = vec3(channel_or(t, NORMAL.x, 0.5), channel_or(t, NORMAL.y, 0.5), channel_or(t, NORMAL.z, 1.0)) * 2.0 - 1.0;
    let roughness = clamp(channel_or(t, ROUGHNESS, 0.5), 0.04, 1.0);
    let ao = channel_or(t, AO, 1.0);
    let metal = channel_or(t, METALNESS, 0.0);

    // Tangent frame of the quad: u along +x, v along -z, normal +y.
    let n = normalize(nt.x * vec3(1.0, 0.0, 0.0) + nt.y * vec3(0.0, 0.0, -1.0) + max(nt.z, 0.05) * vec3(0.0, 1.0, 0.0));
    let v = normalize(camera.eye.xyz - in.world);
    let l = normalize(camera.light_dir.xyz);
    let h = normalize(v + l);
    let nl = max(dot(n, l), 0.0);
    let nv = max(dot(n, v), 1e-4);
    let nh = max(dot(n, h), 0.0);
    let a2 = roughness * roughness * roughness * roughness;
    let d = a2 / (3.14159265 * pow(nh * nh * (a2 - 1.0) + 1.0, 2.0));
    let k = (roughness + 1.0) * (roughness + 1.0) / 8.0;
    let g = nl / (nl * (1.0 - k) + k) * nv / (nv * (1.0 - k) + k);
    let f0 = mix(vec3(0.04), albedo, metal);
    let f = f0 + (1.0 - f0) * pow(1.0 - max(dot(h, v), 0.0), 5.0);
    let specular = d * g * f / (4.0 * nv * max(nl, 1e-4));
    let diffuse = (1.0 - f) * (1.0 - metal) * albedo / 3.14159265;
    let color = (diffuse + specular) * nl * 3.0 + albedo * ao * 0.03;
    // Additive blending of `frames` instances, each weighted 1 / frames.
    return vec4<f32>(color * camera.params.x, camera.params.x);
}
"#;

/// The engine-side constants: which channel holds what (`NONE` if absent).
fn channel_constants(gpu: &GpuMaterial) -> String {
    let find = |s: Semantic, k: usize| {
        gpu.channels()
            .iter()
            .enumerate()
            .filter(|(_, c)| c.semantic == s)
            .nth(k)
            .map_or(u32::MAX, |(i, _)| i as u32)
    };
    let srgb = gpu
        .channels()
        .iter()
        .any(|c| c.semantic == Semantic::Albedo && c.color_space == ColorSpace::Srgb);
    let vec3 = |s| {
        let (a, b, c) = (find(s, 0), find(s, 1), find(s, 2));
        // A single albedo channel is grey.
        let (b, c) = if s == Semantic::Albedo && b == u32::MAX {
            (a, a)
        } else {
            (b, c)
        };
        format!("vec3<u32>({a}u, {b}u, {c}u)")
    };
    format!(
        "const NONE: u32 = {}u;\nconst ALBEDO = {};\nconst ALBEDO_SRGB = {srgb};\nconst NORMAL = {};\nconst ROUGHNESS: u32 = {}u;\nconst AO: u32 = {}u;\nconst METALNESS: u32 = {}u;\n",
        u32::MAX,
        vec3(Semantic::Albedo),
        vec3(Semantic::Normal),
        find(Semantic::Roughness, 0),
        find(Semantic::Ao, 0),
        find(Semantic::Metalness, 0),
    )
}

/// Renders `options.material` and writes `options.output`.
pub fn run(options: &Options) -> Result<Rendered, Box<dyn Error>> {
    // 0. Read the material: untrusted bytes, bounded by `Limits`.
    let material = Material::read_from_path(&options.material, &Limits::default())?;

    // 1. The engine creates its device as usual, asking for SHADER_F16 when the adapter
    //    has it (the runtime then decodes in f16).
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapter = pollster::block_on(wgpu::util::initialize_adapter_from_env_or_default(
        &instance, None,
    ))?;
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("lit_quad"),
        required_features: adapter.features() & wgpu::Features::SHADER_F16,
        required_limits: wgpu::Limits::default().using_resolution(adapter.limits()),
        ..Default::default()
    }))?;

    // 2. One runtime per device; upload the material (stays compressed in GPU memory).
    //    The runtime's calls that wait for the device are async (WebGPU needs that); a
    //    native program without an executor blocks on them.
    let runtime = pollster::block_on(Runtime::new(&device, &queue, &RuntimeOptions::default()))?;
    let gpu = pollster::block_on(runtime.upload(&material))?;

    // 3. The engine's shader: the library for this material's shape and precision at
    //    group 1, then the engine's own code calling ntc_sample_stochastic.
    let source = gpu.shader_library(1) + &channel_constants(&gpu) + ENGINE_WGSL;
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("lit_quad"),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });

    // 4. The pipeline layout: the engine's group 0, the runtime's layout at group 1.
    let camera_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("camera"),
        entries: &[wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        }],
    });
    let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("lit_quad"),
        bind_group_layouts: &[Some(&camera_layout), Some(runtime.bind_group_layout())],
        immediate_size: 0,
    });
    let format = wgpu::TextureFormat::Rgba16Float;
    let additive = wgpu::BlendComponent {
        src_factor: wgpu::BlendFactor::One,
        dst_factor: wgpu::BlendFactor::One,
        operation: wgpu::BlendOperation::Add,
    };
    let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("lit_quad"),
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
                format,
                blend: Some(wgpu::BlendState {
                    color: additive,
                    alpha: additive,
                }),
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    });

    // A camera looking down the quad at a grazing angle, so the LOD varies across it.
    let (w, h) = (options.width, options.height);
    let eye = glam::Vec3::new(0.0, 0.55, 1.9);
    let view =
        glam::camera::rh::view::look_at_mat4(eye, glam::Vec3::new(0.0, 0.0, -0.2), glam::Vec3::Y);
    let proj = glam::camera::rh::proj::directx::perspective(
        45f32.to_radians(),
        w as f32 / h as f32,
        0.05,
        20.0,
    );
    let mut camera = Vec::new();
    camera.extend_from_slice(&(proj * view).to_cols_array());
    camera.extend_from_slice(&[eye.x, eye.y, eye.z, 1.0]);
    camera.extend_from_slice(&[0.4, 0.8, 0.5, 0.0]);
    camera.extend_from_slice(&[1.0 / options.frames as f32, 0.0, 0.0, 0.0]);
    let camera_buffer = wgpu::util::DeviceExt::create_buffer_init(
        &device,
        &wgpu::util::BufferInitDescriptor {
            label: Some("camera"),
            contents: bytemuck::cast_slice(&camera),
            usage: wgpu::BufferUsages::UNIFORM,
        },
    );
    let camera_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("camera"),
        layout: &camera_layout,
        entries: &[wgpu::BindGroupEntry {
            binding: 0,
            resource: camera_buffer.as_entire_binding(),
        }],
    });

    let target = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("accumulation"),
        size: wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    });
    let row_bytes = (w * 8).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
    let readback = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("readback"),
        size: u64::from(row_bytes) * u64::from(h),
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });

    // 5. Draw: bind the material's bind group at group 1. Each instance is one jittered
    //    frame; additive blending averages them (a stand-in for temporal accumulation).
    let mut encoder = device.create_command_encoder(&Default::default());
    {
        let view = target.create_view(&Default::default());
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("lit_quad"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color {
                        r: 0.02,
                        g: 0.025,
                        b: 0.03,
                        a: 0.0,
                    }),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &camera_group, &[]);
        pass.set_bind_group(1, gpu.bind_group(), &[]);
        pass.draw(0..6, 0..options.frames);
    }
    encoder.copy_texture_to_buffer(
        target.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &readback,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(row_bytes),
                rows_per_image: None,
            },
        },
        target.size(),
    );
    queue.submit([encoder.finish()]);
    let bytes = pollster::block_on(ntc_wgpu::low_level::read_buffer(&device, &readback))?;

    // Tone map (clamp) and encode sRGB.
    let encode = |v: f32| {
        let v = v.clamp(0.0, 1.0);
        let s = if v <= 0.003_130_8 {
            v * 12.92
        } else {
            1.055 * v.powf(1.0 / 2.4) - 0.055
        };
        (s * 255.0 + 0.5) as u8
    };
    let mut image = image::RgbaImage::new(w, h);
    for (y, row) in bytes.chunks_exact(row_bytes as usize).enumerate() {
        for x in 0..w as usize {
            let px: [half::f16; 4] = bytemuck::pod_read_unaligned(&row[x * 8..x * 8 + 8]);
            image.put_pixel(
                x as u32,
                y as u32,
                image::Rgba([
                    encode(px[0].to_f32()),
                    encode(px[1].to_f32()),
                    encode(px[2].to_f32()),
                    255,
                ]),
            );
        }
    }
    write_png(&options.output, &image)?;
    Ok(Rendered {
        adapter: adapter.get_info().name,
        image,
        material_bytes: gpu.memory_bytes(),
    })
}

/// Writes a PNG without ever leaving a half-written file at `path`.
fn write_png(path: &Path, image: &image::RgbaImage) -> Result<(), Box<dyn Error>> {
    let mut bytes = Vec::new();
    image.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )?;
    ntc_wgpu::format::write_atomic(path, &bytes)?;
    Ok(())
}
