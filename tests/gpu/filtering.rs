//! Stochastic filtering, statistically: the mean of many jittered one-texel decodes
//! converges to the software filter of the reference texels, and the LOD jitter picks mip
//! m + 1 with probability fract(lod). Also the 8-decode software trilinear against the CPU.

use libtest_mimic::Failed;
use ntc_format::{Addressing, Limits, Material, MipImage, ReferenceDecoder};
use ntc_wgpu::{GpuMaterial, Precision, Runtime, RuntimeOptions};
use pollster::block_on;
use wgpu::util::DeviceExt as _;

use crate::{gpu, materials};

pub const TESTS: &[(&str, crate::Test)] = &[
    (
        "stochastic_uniform_mean_converges_to_trilinear_and_lod_jitter_is_fract",
        stochastic_uniform,
    ),
    (
        "stochastic_gaussian_mean_converges_to_the_gaussian_filter",
        stochastic_gaussian,
    ),
    (
        "software_trilinear_matches_the_cpu_filter",
        software_trilinear,
    ),
];

/// Samples per probe.
const N: u32 = 16384;

const KERNEL: &str = "
struct Probe { uv: vec2<f32>, ddx: vec2<f32>, ddy: vec2<f32>, pad: vec2<f32> }
@group(1) @binding(0) var<storage, read> probes: array<Probe>;
@group(1) @binding(1) var<storage, read_write> out: array<f32>;
const STRIDE: u32 = 3u + NTC_CHANNELS;

fn write(base: u32, loc: NtcLocation, t: NtcTexel) {
    out[base] = f32(loc.mip);
    out[base + 1u] = f32(loc.texel.x);
    out[base + 2u] = f32(loc.texel.y);
    for (var c = 0u; c < NTC_CHANNELS; c++) {
        out[base + 3u + c] = ntc_channel(t, c);
    }
}

@compute @workgroup_size(64)
fn uniform_samples(@builtin(global_invocation_id) id: vec3<u32>) {
    let p = probes[id.y];
    let noise = ntc_noise(vec2<u32>(id.x, id.y), 7u, 1u);
    let loc = ntc_stochastic_location(p.uv, p.ddx, p.ddy, noise.xy - 0.5, noise.z);
    let t = ntc_sample_stochastic(p.uv, p.ddx, p.ddy, noise);
    write((id.y * N + id.x) * STRIDE, loc, t);
}

@compute @workgroup_size(64)
fn gaussian_samples(@builtin(global_invocation_id) id: vec3<u32>) {
    let p = probes[id.y];
    let noise = ntc_noise(vec2<u32>(id.x, id.y), 9u, 2u);
    let t = ntc_sample_stochastic_gaussian(p.uv, p.ddx, p.ddy, noise, SIGMA);
    var loc: NtcLocation;
    write((id.y * N + id.x) * STRIDE, loc, t);
}

@compute @workgroup_size(1)
fn trilinear(@builtin(global_invocation_id) id: vec3<u32>) {
    let p = probes[id.x];
    var loc: NtcLocation;
    write(id.x * STRIDE, loc, ntc_sample_trilinear(p.uv, p.ddx, p.ddy));
}
";

const SIGMA: f32 = 0.6;

/// A probe: a UV and derivatives that give LOD `lod` (isotropic footprint).
#[derive(Clone, Copy, Debug)]
struct Probe {
    uv: [f32; 2],
    lod: f32,
}

fn probes() -> Vec<Probe> {
    [
        ([0.31, 0.77], -1.0),
        ([0.52, 0.13], 0.0),
        ([0.123, 0.456], 0.3),
        ([0.9, 0.05], 1.5),
        ([0.66, 0.41], 2.75),
        ([0.015, 0.985], 9.0),
    ]
    .into_iter()
    .map(|(uv, lod)| Probe { uv, lod })
    .collect()
}

fn probe_words(m: &Material, probes: &[Probe]) -> Vec<f32> {
    let (w, h) = (m.texture_set.width as f32, m.texture_set.height as f32);
    probes
        .iter()
        .flat_map(|p| {
            let s = p.lod.exp2();
            // The longer axis of the footprint is s texels: x on the wider side.
            [p.uv[0], p.uv[1], s / w, 0.0, 0.0, 0.5 * s / h, 0.0, 0.0]
        })
        .collect()
}

/// Runs entry point `entry` over `probes` (`per_probe` invocations each) and returns the
/// output: per invocation, (mip, x, y, channels...).
fn run(
    rt: &Runtime,
    gpu_material: &GpuMaterial,
    m: &Material,
    probes: &[Probe],
    entry: &str,
    per_probe: u32,
) -> Vec<f32> {
    let g = gpu();
    let device = &g.device;
    let source = gpu_material.shader_library(0)
        + &format!("const N: u32 = {N}u;\nconst SIGMA: f32 = {SIGMA:?};\n")
        + KERNEL;
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("filtering test"),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });
    let storage = |read_only| wgpu::BindingType::Buffer {
        ty: wgpu::BufferBindingType::Storage { read_only },
        has_dynamic_offset: false,
        min_binding_size: None,
    };
    let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: None,
        entries: &[
            wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: storage(true),
                count: None,
            },
            wgpu::BindGroupLayoutEntry {
                binding: 1,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: storage(false),
                count: None,
            },
        ],
    });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(entry),
        layout: Some(
            &device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: None,
                bind_group_layouts: &[Some(rt.bind_group_layout()), Some(&layout)],
                immediate_size: 0,
            }),
        ),
        module: &module,
        entry_point: Some(entry),
        compilation_options: Default::default(),
        cache: None,
    });
    let probe_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: None,
        contents: bytemuck::cast_slice(&probe_words(m, probes)),
        usage: wgpu::BufferUsages::STORAGE,
    });
    let stride = 3 + m.texture_set.channels.len() as u64;
    let size = 4 * stride * u64::from(per_probe) * probes.len() as u64;
    let out = device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let readback = device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &layout,
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: probe_buffer.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: out.as_entire_binding(),
            },
        ],
    });
    let mut encoder = device.create_command_encoder(&Default::default());
    {
        let mut pass = encoder.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, gpu_material.bind_group(), &[]);
        pass.set_bind_group(1, &group, &[]);
        if per_probe == 1 {
            pass.dispatch_workgroups(probes.len() as u32, 1, 1);
        } else {
            pass.dispatch_workgroups(per_probe / 64, probes.len() as u32, 1);
        }
    }
    encoder.copy_buffer_to_buffer(&out, 0, &readback, 0, size);
    g.queue.submit([encoder.finish()]);
    bytemuck::cast_slice(&block_on(ntc_wgpu::low_level::read_buffer(device, &readback)).unwrap())
        .to_vec()
}

fn wrap(i: i64, n: u32, addressing: Addressing) -> usize {
    match addressing {
        Addressing::Wrap => i.rem_euclid(i64::from(n)) as usize,
        _ => i.clamp(0, i64::from(n) - 1) as usize,
    }
}

/// Texel weights of a filter footprint on one mip: (x, y, weight).
type Footprint = Vec<(usize, usize, f64)>;

fn bilinear(img: &MipImage, uv: [f32; 2], addressing: Addressing) -> Footprint {
    let px = f64::from(uv[0]) * f64::from(img.width) - 0.5;
    let py = f64::from(uv[1]) * f64::from(img.height) - 0.5;
    let (bx, by) = (px.floor(), py.floor());
    let (fx, fy) = (px - bx, py - by);
    let mut out = Vec::new();
    for (dy, wy) in [(0, 1.0 - fy), (1, fy)] {
        for (dx, wx) in [(0, 1.0 - fx), (1, fx)] {
            out.push((
                wrap(bx as i64 + dx, img.width, addressing),
                wrap(by as i64 + dy, img.height, addressing),
                wx * wy,
            ));
        }
    }
    out
}

/// erf, Abramowitz and Stegun 7.1.26 (|error| < 1.5e-7).
fn erf(x: f64) -> f64 {
    let t = 1.0 / (1.0 + 0.327_591_1 * x.abs());
    let y = 1.0
        - (((((1.061_405_429 * t - 1.453_152_027) * t) + 1.421_413_741) * t - 0.284_496_736) * t
            + 0.254_829_592)
            * t
            * (-x * x).exp();
    y.copysign(x)
}

fn gaussian(img: &MipImage, uv: [f32; 2], sigma: f64, addressing: Addressing) -> Footprint {
    let cdf = |x: f64| 0.5 * (1.0 + erf(x / (sigma * std::f64::consts::SQRT_2)));
    // Texel i covers [i, i + 1) in texel units.
    let axis = |p: f64, n: u32| {
        let r = (6.0 * sigma).ceil() as i64 + 1;
        let c = p.floor() as i64;
        (c - r..=c + r)
            .map(|i| {
                (
                    wrap(i, n, addressing),
                    cdf(i as f64 + 1.0 - p) - cdf(i as f64 - p),
                )
            })
            .collect::<Vec<_>>()
    };
    let xs = axis(f64::from(uv[0]) * f64::from(img.width), img.width);
    let ys = axis(f64::from(uv[1]) * f64::from(img.height), img.height);
    let mut out = Vec::new();
    for &(y, wy) in &ys {
        for &(x, wx) in &xs {
            out.push((x, y, wx * wy));
        }
    }
    out
}

fn apply(img: &MipImage, f: &Footprint, c: usize) -> f64 {
    f.iter()
        .map(|&(x, y, w)| w * f64::from(img.texel(x as u32, y as u32)[c]))
        .sum()
}

/// The LOD as the probe sets it, clamped to the chain; (m0, fract).
fn mip_split(p: &Probe, mip_count: u32) -> (u32, f64) {
    let lod = f64::from(p.lod).clamp(0.0, f64::from(mip_count - 1));
    (lod.floor() as u32, lod.fract())
}

fn setup() -> (Runtime, Material, GpuMaterial, Vec<MipImage>) {
    let g = gpu();
    let rt = block_on(Runtime::new(
        &g.device,
        &g.queue,
        &RuntimeOptions {
            precision: Some(Precision::F32),
        },
    ))
    .unwrap();
    let m = materials::trained(40, 24, 3, "0.5", 60);
    let gm = block_on(rt.upload(&m)).unwrap();
    let r = ReferenceDecoder::new(&m).unwrap();
    let mips = (0..m.texture_set.mip_count)
        .map(|i| r.decode_mip(i, &Limits::default()).unwrap())
        .collect();
    (rt, m, gm, mips)
}

/// Checks the sample means of every probe against `expected` weights per mip, within 5
/// standard errors of the samples (plus 1e-4 for the decode itself).
fn check_means(
    name: &str,
    out: &[f32],
    m: &Material,
    probes: &[Probe],
    mips: &[MipImage],
    footprint: impl Fn(&MipImage, [f32; 2]) -> Footprint,
) {
    let c = m.texture_set.channels.len();
    let stride = 3 + c;
    for (pi, p) in probes.iter().enumerate() {
        let samples = &out[pi * N as usize * stride..][..N as usize * stride];
        let (m0, f) = mip_split(p, m.texture_set.mip_count);
        let m1 = (m0 + 1).min(m.texture_set.mip_count - 1);
        for ch in 0..c {
            let values = samples.chunks_exact(stride).map(|s| f64::from(s[3 + ch]));
            let (sum, sq) = values.fold((0.0, 0.0), |(a, b), v| (a + v, b + v * v));
            let mean = sum / f64::from(N);
            let var = (sq / f64::from(N) - mean * mean).max(0.0);
            let se = (var / f64::from(N)).sqrt();
            let want = (1.0 - f)
                * apply(&mips[m0 as usize], &footprint(&mips[m0 as usize], p.uv), ch)
                + f * apply(&mips[m1 as usize], &footprint(&mips[m1 as usize], p.uv), ch);
            let err = (mean - want).abs();
            let ratio = if se > 0.0 {
                format!("{:.2} standard errors", err / se)
            } else {
                "every sample equal".to_string()
            };
            eprintln!(
                "{name}: lod {:5.2} channel {ch}: mean {mean:.5}, filter {want:.5}, |diff| {err:.2e} = {ratio}",
                p.lod
            );
            assert!(
                err <= 5.0 * se + 1e-4,
                "{name}: probe {p:?} channel {ch}: mean {mean} vs filter {want} (standard error {se:e})"
            );
        }
    }
}

fn stochastic_uniform() -> Result<(), Failed> {
    let (rt, m, gm, mips) = setup();
    let probes = probes();
    let out = run(&rt, &gm, &m, &probes, "uniform_samples", N);
    let stride = 3 + m.texture_set.channels.len();
    for (pi, p) in probes.iter().enumerate() {
        let samples = &out[pi * N as usize * stride..][..N as usize * stride];
        let (m0, f) = mip_split(p, m.texture_set.mip_count);
        let mut upper = 0u32;
        for s in samples.chunks_exact(stride) {
            let mip = s[0] as u32;
            assert!(mip == m0 || mip == m0 + 1, "probe {p:?}: mip {mip}");
            if mip == m0 + 1 {
                upper += 1;
            }
            // One of the four bilinear neighbours of that mip.
            let img = &mips[mip as usize];
            let (x, y) = (s[1] as usize, s[2] as usize);
            let near = bilinear(img, p.uv, m.texture_set.addressing);
            assert!(
                near.iter().any(|&(nx, ny, _)| (nx, ny) == (x, y)),
                "probe {p:?}: texel ({x}, {y}) of mip {mip} is not under the footprint {near:?}"
            );
        }
        let rate = f64::from(upper) / f64::from(N);
        let se = (f * (1.0 - f) / f64::from(N)).sqrt();
        eprintln!(
            "lod {:5.2}: mip {} picked {rate:.4} of the time, fract(lod) {f:.4}",
            p.lod,
            m0 + 1
        );
        assert!(
            (rate - f).abs() <= 5.0 * se + 1e-9,
            "probe {p:?}: mip m+1 picked {rate}, expected {f}"
        );
    }
    check_means("uniform", &out, &m, &probes, &mips, |img, uv| {
        bilinear(img, uv, m.texture_set.addressing)
    });
    Ok(())
}

fn stochastic_gaussian() -> Result<(), Failed> {
    let (rt, m, gm, mips) = setup();
    let probes = probes();
    let out = run(&rt, &gm, &m, &probes, "gaussian_samples", N);
    check_means("gaussian", &out, &m, &probes, &mips, |img, uv| {
        gaussian(img, uv, f64::from(SIGMA), m.texture_set.addressing)
    });
    Ok(())
}

fn software_trilinear() -> Result<(), Failed> {
    let (rt, m, gm, mips) = setup();
    let probes = probes();
    let out = run(&rt, &gm, &m, &probes, "trilinear", 1);
    let c = m.texture_set.channels.len();
    for (pi, p) in probes.iter().enumerate() {
        let (m0, f) = mip_split(p, m.texture_set.mip_count);
        let m1 = (m0 + 1).min(m.texture_set.mip_count - 1);
        for ch in 0..c {
            let got = f64::from(out[pi * (3 + c) + 3 + ch]);
            let want = (1.0 - f)
                * apply(
                    &mips[m0 as usize],
                    &bilinear(&mips[m0 as usize], p.uv, m.texture_set.addressing),
                    ch,
                )
                + f * apply(
                    &mips[m1 as usize],
                    &bilinear(&mips[m1 as usize], p.uv, m.texture_set.addressing),
                    ch,
                );
            assert!(
                (got - want).abs() <= 1e-4,
                "probe {p:?} channel {ch}: GPU trilinear {got}, CPU {want}"
            );
        }
    }
    Ok(())
}
