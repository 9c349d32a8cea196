//! GPU decode benchmarks, on whichever adapter wgpu picks (`WGPU_ADAPTER_NAME`,
//! `WGPU_BACKEND` choose one):
//!
//! - decode on load: every mip of a 1024^2 (f16/f32 and int8 weights) and a 2048^2
//!   material into textures;
//! - decode on sample: a full-screen pass (3840x2160; `NTC_BENCH_SCREEN=WxH` changes it,
//!   and on llvmpipe it defaults to 960x540) whose fragment shader calls
//!   `ntc_sample_stochastic` once per pixel, for profiles 0.2, 0.5 and 1.0, each with the
//!   runtime's float precision and with int8 weights, against the same pass sampling the
//!   decoded RGBA8 textures and, where the device has `texture-compression-bc`, BC7 textures
//!   of the same sizes, with a hardware trilinear sampler. The ratios, measured in
//!   alternation in one run, are the figures (printed as a table with the adapter's name).
//!
//! `cargo bench -p ntc-benches --bench gpu`. The materials are synthetic (random latents and
//! weights, values do not change the cost) with a profile's shape on 9 channels: 3 sRGB
//! albedo channels and 6 linear 8-bit ones (three decoded textures).

use std::time::{Duration, Instant};

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use ntc_format::bc::BcProfile;
use ntc_format::{ColorSpace, Material, SampleFormat, Semantic, SourceMap};
use ntc_wgpu::{GpuMaterial, Runtime, RuntimeOptions};
use pollster::block_on;

const TARGET: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

/// The profiles measured: name, G0 and G1 channels (`ntc_train::pipeline::profile`).
const PROFILES: [(&str, u32, u32); 3] = [("0.2", 8, 12), ("0.5", 12, 20), ("1.0", 12, 10)];

/// The full-screen pass's size: `NTC_BENCH_SCREEN=WxH`, else 3840x2160 (960x540 on a CPU
/// rasterizer, where a 4K frame of decodes takes minutes).
fn screen(software: bool) -> (u32, u32) {
    if let Ok(s) = std::env::var("NTC_BENCH_SCREEN") {
        let parsed = s
            .split_once('x')
            .and_then(|(w, h)| Some((w.parse().ok()?, h.parse().ok()?)));
        match parsed {
            Some((w, h)) if w > 0 && h > 0 => return (w, h),
            _ => panic!("NTC_BENCH_SCREEN={s:?}: expected WIDTHxHEIGHT, e.g. 3840x2160"),
        }
    }
    if software { (960, 540) } else { (3840, 2160) }
}

/// A synthetic 9-channel material of `size`^2 with `c0` and `c1` grid channels, its weights
/// quantized to int8 (at input scales of the trainer's kind) when `int8`.
fn material_of(size: u32, c0: u32, c1: u32, int8: bool) -> Material {
    let mut m = ntc_benches::synthetic_material(size, size, 9, c0, c1);
    if int8 {
        m.network = ntc_benches::int8_network(&m.network);
    }
    let t = &mut m.texture_set;
    t.sources = (0..3)
        .map(|i| SourceMap {
            name: format!("map{i}.png"),
            components: 3,
            sample_format: SampleFormat::U8,
            inverted: 0,
        })
        .collect();
    for (i, ch) in t.channels.iter_mut().enumerate() {
        ch.source = Some((i / 3) as u8);
        ch.component = (i % 3) as u8;
        if i < 3 {
            ch.semantic = Semantic::Albedo;
            ch.color_space = ColorSpace::Srgb;
        }
    }
    m
}

/// Whether the command line's filter (criterion's positional argument, matched as a
/// substring here) can select benchmarks of `group`: the llvmpipe paths time single runs
/// outside criterion (minutes each), so groups skip their set-up when filtered out.
fn wanted(group: &str) -> bool {
    let filters: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    filters.is_empty()
        || filters
            .iter()
            .any(|f| group.contains(f.as_str()) || f.contains(group))
}

struct Gpu {
    device: wgpu::Device,
    queue: wgpu::Queue,
    name: String,
}

fn open() -> Option<Gpu> {
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapter = match pollster::block_on(wgpu::util::initialize_adapter_from_env_or_default(
        &instance, None,
    )) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("gpu benchmarks skipped: no wgpu adapter ({e})");
            return None;
        }
    };
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("ntc benches"),
        required_features: adapter.features()
            & (wgpu::Features::SHADER_F16 | wgpu::Features::TEXTURE_COMPRESSION_BC),
        required_limits: wgpu::Limits::default().using_resolution(adapter.limits()),
        ..Default::default()
    }))
    .expect("request_device");
    let info = adapter.get_info();
    Some(Gpu {
        device,
        queue,
        name: format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type),
    })
}

fn wait(gpu: &Gpu) {
    gpu.device
        .poll(wgpu::PollType::wait_indefinitely())
        .expect("device lost");
}

fn decode_on_load(c: &mut Criterion) {
    if !wanted("gpu_decode_on_load") {
        return;
    }
    let Some(gpu) = open() else { return };
    let runtime = block_on(Runtime::new(
        &gpu.device,
        &gpu.queue,
        &RuntimeOptions::default(),
    ))
    .unwrap();
    eprintln!(
        "adapter: {}, decoder precision {:?}",
        gpu.name,
        runtime.precision()
    );
    let mut group = c.benchmark_group("gpu_decode_on_load");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(10));
    for (size, int8) in [(1024u32, false), (1024, true), (2048, false)] {
        let m = material_of(size, 12, 20, int8);
        let label = format!(
            "{size}x{size}_profile0.5_9ch_{:?}_all_mips",
            if int8 {
                ntc_wgpu::Precision::Int8
            } else {
                runtime.precision()
            }
        );
        let gm = block_on(runtime.upload(&m)).unwrap();
        let texels: u64 = (0..m.texture_set.mip_count)
            .map(|i| {
                let (w, h) = m.texture_set.mip_size(i);
                u64::from(w) * u64::from(h)
            })
            .sum();
        group.throughput(Throughput::Elements(texels));
        let decoded = block_on(runtime.decode_to_textures(&gm)).unwrap();
        wait(&gpu);
        eprintln!(
            "{label}: {} bytes compressed in GPU memory, {} decoded",
            gm.memory_bytes(),
            decoded.memory_bytes()
        );
        if gpu.name.contains("llvmpipe") {
            // About a minute per decode on a CPU rasterizer: time one instead of criterion's
            // minimum of ten.
            let start = Instant::now();
            drop(block_on(runtime.decode_to_textures(&gm)).unwrap());
            wait(&gpu);
            let t = start.elapsed();
            eprintln!(
                "{label} decode on load on {}: {:.2} s for {texels} texels ({:.3} Mtexel/s), one run",
                gpu.name,
                t.as_secs_f64(),
                texels as f64 / t.as_secs_f64() / 1e6
            );
            continue;
        }
        group.bench_function(label, |b| {
            b.iter_custom(|iters| {
                let start = Instant::now();
                for _ in 0..iters {
                    let d = block_on(runtime.decode_to_textures(&gm)).unwrap();
                    wait(&gpu);
                    drop(d);
                }
                start.elapsed()
            })
        });
    }
    group.finish();
}

/// Transcode on load (decode + BC encode on the GPU) of a 1024^2 material, beside decode on
/// load of the same material in the same run (the ratio), with the GPU memory of each form.
/// On llvmpipe BC7 takes minutes a dispatch, so there only bc-medium (three BC1 maps here)
/// is timed, once.
fn transcode_on_load(c: &mut Criterion) {
    if !wanted("gpu_transcode_on_load") {
        return;
    }
    let Some(gpu) = open() else { return };
    if !gpu
        .device
        .features()
        .contains(wgpu::Features::TEXTURE_COMPRESSION_BC)
    {
        eprintln!(
            "transcode benchmarks skipped: {} has no TEXTURE_COMPRESSION_BC",
            gpu.name
        );
        return;
    }
    let runtime = block_on(Runtime::new(
        &gpu.device,
        &gpu.queue,
        &RuntimeOptions::default(),
    ))
    .unwrap();
    let start = Instant::now();
    block_on(runtime.prepare_bc_encoder()).unwrap();
    eprintln!(
        "BC encoder pipelines built in {:.1} s on {}",
        start.elapsed().as_secs_f64(),
        gpu.name
    );
    let software = gpu.name.contains("llvmpipe");
    let m = material_of(1024, 12, 20, false);
    let gm = block_on(runtime.upload(&m)).unwrap();
    let time = |f: &dyn Fn()| {
        let start = Instant::now();
        f();
        wait(&gpu);
        start.elapsed()
    };
    // Warm: pipelines compiled, first-use costs paid.
    drop(block_on(runtime.decode_to_textures(&gm)).unwrap());
    wait(&gpu);
    let profiles: &[BcProfile] = if software {
        &[BcProfile::Medium]
    } else {
        &BcProfile::ALL
    };
    let mut group = c.benchmark_group("gpu_transcode_on_load");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(10));
    for &profile in profiles {
        let bc = block_on(runtime.transcode_to_bc(&gm, profile)).unwrap();
        wait(&gpu);
        let decoded = block_on(runtime.decode_to_textures(&gm)).unwrap();
        wait(&gpu);
        let formats: Vec<&str> = bc.textures.iter().map(|t| t.format.name()).collect();
        eprintln!(
            "1024x1024 9ch {profile} ({}): GPU memory {} bytes NTC, {} BC, {} decoded (RGBA8)",
            formats.join("+"),
            gm.memory_bytes(),
            bc.memory_bytes(),
            decoded.memory_bytes()
        );
        if software {
            let t_decode = time(&|| drop(block_on(runtime.decode_to_textures(&gm)).unwrap()));
            let t_bc = time(&|| drop(block_on(runtime.transcode_to_bc(&gm, profile)).unwrap()));
            eprintln!(
                "1024x1024 9ch {profile} on {}: transcode {:.2} s, decode on load {:.2} s ({:.2}x), one run each",
                gpu.name,
                t_bc.as_secs_f64(),
                t_decode.as_secs_f64(),
                t_bc.as_secs_f64() / t_decode.as_secs_f64()
            );
            continue;
        }
        group.bench_function(format!("1024x1024_9ch_{profile}"), |b| {
            b.iter_custom(|iters| {
                let start = Instant::now();
                for _ in 0..iters {
                    drop(block_on(runtime.transcode_to_bc(&gm, profile)).unwrap());
                    wait(&gpu);
                }
                start.elapsed()
            })
        });
    }
    if !software {
        group.bench_function("1024x1024_9ch_decode_on_load", |b| {
            b.iter_custom(|iters| {
                let start = Instant::now();
                for _ in 0..iters {
                    drop(block_on(runtime.decode_to_textures(&gm)).unwrap());
                    wait(&gpu);
                }
                start.elapsed()
            })
        });
    }
    group.finish();
}

/// A full-screen pass, either decoding per pixel or sampling ordinary textures.
struct Pass {
    pipeline: wgpu::RenderPipeline,
    groups: Vec<(u32, wgpu::BindGroup)>,
}

const FULLSCREEN_VS: &str = "
@vertex
fn vs(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    let p = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u));
    return vec4<f32>(p * 2.0 - 1.0, 0.0, 1.0);
}
";

fn pipeline(
    gpu: &Gpu,
    source: String,
    layouts: &[Option<&wgpu::BindGroupLayout>],
) -> wgpu::RenderPipeline {
    let device = &gpu.device;
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: None,
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });
    let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: None,
        bind_group_layouts: layouts,
        immediate_size: 0,
    });
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: None,
        layout: Some(&layout),
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs"),
            compilation_options: Default::default(),
            buffers: &[],
        },
        primitive: Default::default(),
        depth_stencil: None,
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some("fs"),
            compilation_options: Default::default(),
            targets: &[Some(TARGET.into())],
        }),
        multiview_mask: None,
        cache: None,
    })
}

fn ntc_pass(gpu: &Gpu, runtime: &Runtime, gm: &GpuMaterial) -> Pass {
    let (w, _) = gm.size();
    let source = gm.shader_library(0)
        + FULLSCREEN_VS
        + &format!(
            "
@fragment
fn fs(@builtin(position) p: vec4<f32>) -> @location(0) vec4<f32> {{
    // One texel per pixel (LOD 0), the material tiled across the screen.
    let uv = p.xy / {w}.0;
    let t = ntc_sample_stochastic(uv, dpdx(uv), dpdy(uv), ntc_noise(vec2<u32>(p.xy), 0u, 0u));
    return vec4<f32>(t.v[0].xyz, (t.v[0].w + t.v[1].x + t.v[1].y + t.v[1].z + t.v[1].w + t.v[2].x) / 6.0);
}}
"
        );
    Pass {
        pipeline: pipeline(gpu, source, &[Some(runtime.bind_group_layout())]),
        groups: vec![(0, gm.bind_group().clone())],
    }
}

/// The plain-texture baseline's textures: the material's three decoded RGBA8 textures.
fn rgba8_textures(runtime: &Runtime, gm: &GpuMaterial) -> Vec<wgpu::TextureView> {
    let decoded = block_on(runtime.decode_to_textures(gm)).unwrap();
    assert_eq!(decoded.textures.len(), 3);
    decoded.textures.iter().map(|t| t.view.clone()).collect()
}

/// Three BC7 textures of `size`^2 with full mip chains, as engines ship the same maps
/// in BCn (the paper's baseline). Their blocks are random mode-6 blocks: a GPU decodes BC7 at
/// a fixed rate, so what they hold does not change the cost.
fn bc7_textures(gpu: &Gpu, size: u32) -> Vec<wgpu::TextureView> {
    use wgpu::util::DeviceExt;
    let mips = size.ilog2() + 1;
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    (0..3)
        .map(|_| {
            let mut data = Vec::new();
            for mip in 0..mips {
                let blocks = (size >> mip).max(1).div_ceil(4).pow(2);
                for _ in 0..blocks {
                    let mut block = [0u8; 16];
                    for chunk in block.chunks_exact_mut(8) {
                        state ^= state << 13;
                        state ^= state >> 7;
                        state ^= state << 17;
                        chunk.copy_from_slice(&state.to_le_bytes());
                    }
                    block[0] = 0x40 | (block[0] & 0x80); // mode 6
                    data.extend_from_slice(&block);
                }
            }
            gpu.device
                .create_texture_with_data(
                    &gpu.queue,
                    &wgpu::TextureDescriptor {
                        label: Some("bc7 baseline"),
                        size: wgpu::Extent3d {
                            width: size,
                            height: size,
                            depth_or_array_layers: 1,
                        },
                        mip_level_count: mips,
                        sample_count: 1,
                        dimension: wgpu::TextureDimension::D2,
                        format: wgpu::TextureFormat::Bc7RgbaUnormSrgb,
                        usage: wgpu::TextureUsages::TEXTURE_BINDING,
                        view_formats: &[],
                    },
                    wgpu::util::TextureDataOrder::MipMajor,
                    &data,
                )
                .create_view(&Default::default())
        })
        .collect()
}

/// The same full-screen pass as [`ntc_pass`], sampling three ordinary textures (`views`) of
/// `size`^2 with a trilinear sampler instead of decoding.
fn texture_pass(gpu: &Gpu, views: &[wgpu::TextureView], w: u32) -> Pass {
    let device = &gpu.device;
    let mut entries: Vec<wgpu::BindGroupLayoutEntry> = (0..3)
        .map(|i| wgpu::BindGroupLayoutEntry {
            binding: i,
            visibility: wgpu::ShaderStages::FRAGMENT,
            ty: wgpu::BindingType::Texture {
                sample_type: wgpu::TextureSampleType::Float { filterable: true },
                view_dimension: wgpu::TextureViewDimension::D2,
                multisampled: false,
            },
            count: None,
        })
        .collect();
    entries.push(wgpu::BindGroupLayoutEntry {
        binding: 3,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
        count: None,
    });
    let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: None,
        entries: &entries,
    });
    let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
        address_mode_u: wgpu::AddressMode::Repeat,
        address_mode_v: wgpu::AddressMode::Repeat,
        mag_filter: wgpu::FilterMode::Linear,
        min_filter: wgpu::FilterMode::Linear,
        mipmap_filter: wgpu::MipmapFilterMode::Linear,
        ..Default::default()
    });
    let mut group_entries: Vec<wgpu::BindGroupEntry<'_>> = views
        .iter()
        .enumerate()
        .map(|(i, view)| wgpu::BindGroupEntry {
            binding: i as u32,
            resource: wgpu::BindingResource::TextureView(view),
        })
        .collect();
    group_entries.push(wgpu::BindGroupEntry {
        binding: 3,
        resource: wgpu::BindingResource::Sampler(&sampler),
    });
    let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &layout,
        entries: &group_entries,
    });
    let source = FULLSCREEN_VS.to_string()
        + &format!(
            "
@group(0) @binding(0) var t0: texture_2d<f32>;
@group(0) @binding(1) var t1: texture_2d<f32>;
@group(0) @binding(2) var t2: texture_2d<f32>;
@group(0) @binding(3) var s: sampler;
@fragment
fn fs(@builtin(position) p: vec4<f32>) -> @location(0) vec4<f32> {{
    let uv = p.xy / {w}.0;
    let a = textureSample(t0, s, uv);
    let b = textureSample(t1, s, uv);
    let c = textureSample(t2, s, uv);
    return vec4<f32>(a.xyz, (b.x + b.y + b.z + b.w + c.x + c.y) / 6.0);
}}
"
        );
    Pass {
        pipeline: pipeline(gpu, source, &[Some(&layout)]),
        groups: vec![(0, group)],
    }
}

fn draw(gpu: &Gpu, pass: &Pass, target: &wgpu::TextureView) {
    let mut encoder = gpu.device.create_command_encoder(&Default::default());
    {
        let mut rp = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: None,
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: target,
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
        rp.set_pipeline(&pass.pipeline);
        for (i, g) in &pass.groups {
            rp.set_bind_group(*i, g, &[]);
        }
        rp.draw(0..3, 0..1);
    }
    gpu.queue.submit([encoder.finish()]);
}

fn frame_time(gpu: &Gpu, pass: &Pass, target: &wgpu::TextureView, frames: u32) -> Duration {
    let start = Instant::now();
    for _ in 0..frames {
        draw(gpu, pass, target);
        wait(gpu);
    }
    start.elapsed() / frames.max(1)
}

fn decode_on_sample(c: &mut Criterion) {
    if !wanted("gpu_decode_on_sample gpu_fullscreen") {
        return;
    }
    let Some(gpu) = open() else { return };
    let runtime = block_on(Runtime::new(
        &gpu.device,
        &gpu.queue,
        &RuntimeOptions::default(),
    ))
    .unwrap();
    let software = gpu.name.contains("llvmpipe");
    let screen = screen(software);
    let make_target = |(width, height): (u32, u32)| {
        gpu.device
            .create_texture(&wgpu::TextureDescriptor {
                label: None,
                size: wgpu::Extent3d {
                    width,
                    height,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: TARGET,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
                view_formats: &[],
            })
            .create_view(&Default::default())
    };
    let target = make_target(screen);
    // Warm-up frames (pipeline compilation, first use) go to a small target.
    let small = make_target((64, 64));
    // A CPU rasterizer takes minutes per 4K frame of decodes: one round of one frame there.
    let pixels = u64::from(screen.0) * u64::from(screen.1);
    let (rounds, frames) = match (software, pixels > 1 << 20) {
        (true, true) => (1, 1),
        (true, false) => (3, 1),
        (false, _) => (7, 20),
    };
    let mut table = Vec::new();
    let mut passes = Vec::new();
    // The BC7 baseline, where the device samples BC textures: the same pass for every profile.
    let bc7 = gpu
        .device
        .features()
        .contains(wgpu::Features::TEXTURE_COMPRESSION_BC)
        .then(|| texture_pass(&gpu, &bc7_textures(&gpu, 1024), 1024));
    if let Some(bc7) = &bc7 {
        frame_time(&gpu, bc7, &small, 1);
    } else {
        eprintln!(
            "{}: no texture-compression-bc, the BC7 baseline is not run",
            gpu.name
        );
    }
    for (profile, c0, c1) in PROFILES {
        // The RGBA8 baseline samples the decoded textures of the float material: the same
        // three textures whatever the weights.
        let float = block_on(runtime.upload(&material_of(1024, c0, c1, false))).unwrap();
        let textured = texture_pass(&gpu, &rgba8_textures(&runtime, &float), 1024);
        for int8 in [false, true] {
            let uploaded;
            let gm = if int8 {
                uploaded = block_on(runtime.upload(&material_of(1024, c0, c1, true))).unwrap();
                &uploaded
            } else {
                &float
            };
            let ntc = ntc_pass(&gpu, &runtime, gm);
            // Warm up every pass, then the paired measurement: alternate so all see the
            // same load.
            let baselines: Vec<&Pass> = std::iter::once(&textured).chain(bc7.as_ref()).collect();
            for pass in std::iter::once(&ntc).chain(baselines.iter().copied()) {
                frame_time(&gpu, pass, &small, 1);
                frame_time(&gpu, pass, &target, u32::from(!software));
            }
            let mut ratios = vec![Vec::new(); baselines.len()];
            let mut t_ntc = Duration::ZERO;
            let mut t_base = vec![Duration::ZERO; baselines.len()];
            for _ in 0..rounds {
                let a = frame_time(&gpu, &ntc, &target, frames);
                t_ntc += a;
                for (k, base) in baselines.iter().enumerate() {
                    let b = frame_time(&gpu, base, &target, frames);
                    ratios[k].push(a.as_secs_f64() / b.as_secs_f64());
                    t_base[k] += b;
                }
            }
            let ms = |t: Duration| t.as_secs_f64() * 1e3 / f64::from(rounds);
            let mut row = format!(
                "| {profile} | {:?} | {} | {:.3} |",
                gm.precision(),
                gm.shape().macs_per_texel(),
                ms(t_ntc),
            );
            for (r, t) in ratios.iter_mut().zip(&t_base) {
                r.sort_by(f64::total_cmp);
                row += &format!(" {:.3} | {:.1} |", ms(*t), r[r.len() / 2]);
            }
            if bc7.is_none() {
                row += " - | - |";
            }
            table.push(row);
            passes.push((format!("profile{profile}_{:?}", gm.precision()), ntc));
        }
        passes.push((format!("profile{profile}_rgba8_trilinear"), textured));
    }
    if let Some(bc7) = bc7 {
        passes.push(("bc7_trilinear".to_string(), bc7));
    }
    eprintln!(
        "decode on sample, {}x{} full screen on {}: ntc_sample_stochastic once per pixel vs the \
         same pass sampling three 1024^2 textures with mips (trilinear), the decoded RGBA8 ones \
         and BC7 ones; ratio = median of {rounds} alternating rounds\n\
         | profile | weights | multiply-adds per pixel | ms per frame | ms sampling RGBA8 | ratio to RGBA8 | ms sampling BC7 | ratio to BC7 |\n\
         |---|---|---|---|---|---|---|---|\n{}",
        screen.0,
        screen.1,
        gpu.name,
        table.join("\n")
    );
    if software {
        return; // criterion's ten samples of each would take most of an hour here
    }
    let mut group = c.benchmark_group(format!("gpu_fullscreen_{}x{}", screen.0, screen.1));
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(5));
    group.throughput(Throughput::Elements(u64::from(screen.0 * screen.1)));
    for (name, pass) in &passes {
        group.bench_function(name.as_str(), |b| {
            b.iter_custom(|iters| {
                let start = Instant::now();
                for _ in 0..iters {
                    draw(&gpu, pass, &target);
                }
                wait(&gpu);
                start.elapsed()
            })
        });
    }
    group.finish();
}

criterion_group!(benches, decode_on_sample, decode_on_load, transcode_on_load);
criterion_main!(benches);
