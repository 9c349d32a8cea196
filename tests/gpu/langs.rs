//! The decode library as engines outside wgpu get it (`ntc_wgpu::decode_kernel_for`):
//! GLSL compiled by glslang, HLSL by Slang, each to SPIR-V, validated by `spirv-val` and run
//! on the adapter through wgpu's SPIR-V passthrough. Every mip equals the WGSL path's
//! (`Runtime::read_mip`) within docs/FORMAT.md §6.6's GPU bounds; int8 bit for bit.
//!
//! The compilers are found on `PATH` (`glslangValidator`, `spirv-val`; `slangc`, or the
//! file `NTC_SLANGC` names); without them these tests are ignored with the reason, and
//! with `NTC_REQUIRE_SHADER_TOOLS=1` (set by `.ci/run`, which installs them) they fail.

use std::borrow::Cow;
use std::path::{Path, PathBuf};
use std::process::Command;

use libtest_mimic::Failed;
use ntc_format::Material;
use ntc_wgpu::{Bindings, Lang, Precision, Runtime, RuntimeOptions, UploadData};
use pollster::block_on;

use crate::decode::{F16_MAX, F16_MEAN, F32_MAX, F32_MEAN, derived_bound};
use crate::{gpu, materials};

pub const TESTS: &[(&str, crate::Test)] = &[
    ("glsl_kernel_decodes_as_the_wgsl_path", glsl),
    ("hlsl_kernel_decodes_as_the_wgsl_path", hlsl),
    ("spirv_kernel_decodes_as_the_wgsl_path", spirv),
];

/// The tools each test needs: `Err(reason)` when one is missing.
pub fn missing_tool(test: &str) -> Result<(), String> {
    match test {
        "glsl_kernel_decodes_as_the_wgsl_path" => tool("glslangValidator").and(tool("spirv-val")),
        "hlsl_kernel_decodes_as_the_wgsl_path" => slangc().and(tool("spirv-val")).map(|_| ()),
        "spirv_kernel_decodes_as_the_wgsl_path" => tool("spirv-val"),
        _ => Ok(()),
    }
}

fn tool(name: &str) -> Result<(), String> {
    match Command::new(name).arg("--version").output() {
        Ok(_) => Ok(()),
        Err(e) => Err(format!(
            "{name} not found ({e}); Debian: glslang-tools, spirv-tools"
        )),
    }
}

fn slangc() -> Result<PathBuf, String> {
    let path =
        std::env::var_os("NTC_SLANGC").map_or_else(|| PathBuf::from("slangc"), PathBuf::from);
    match Command::new(&path).arg("-v").output() {
        Ok(_) => Ok(path),
        Err(e) => Err(format!(
            "slangc not found at {} ({e}); `pip install --no-deps slangtorch` ships one, \
             NTC_SLANGC names it",
            path.display()
        )),
    }
}

/// The float material (with a derived normal z) and the int8 one, at their precisions.
fn cases() -> Vec<(&'static str, Material, Precision)> {
    let float = materials::label_pbr(materials::trained(40, 24, 7, "0.5", 60));
    vec![
        ("float 40x24, f32", float.clone(), Precision::F32),
        ("float 40x24, f16", float, Precision::F16),
        ("int8 40x24", materials::trained_int8(), Precision::Int8),
    ]
}

fn glsl() -> Result<(), Failed> {
    for (name, m, precision) in cases() {
        let dir = scratch(&format!("glsl-{precision:?}"));
        let source = dir.join("ntc.comp");
        let code = kernel(&m, precision, Lang::Glsl)?;
        std::fs::write(&source, code.to_bytes())?;
        let spv = dir.join("ntc.spv");
        run(Command::new("glslangValidator")
            .args(["-V", "--target-env", "vulkan1.1", "-o"])
            .arg(&spv)
            .arg(&source))?;
        check_on_gpu(
            name,
            &m,
            precision,
            &spv,
            "main",
            glsl_arithmetic(precision),
        )?;
        std::fs::remove_dir_all(&dir)?;
    }
    Ok(())
}

/// naga's own SPIR-V (`Lang::SpirV`), as an engine loads it without a compiler.
fn spirv() -> Result<(), Failed> {
    for (name, m, precision) in cases() {
        let dir = scratch(&format!("spirv-{precision:?}"));
        let spv = dir.join("ntc.spv");
        std::fs::write(&spv, kernel(&m, precision, Lang::SpirV)?.to_bytes())?;
        check_on_gpu(
            name,
            &m,
            precision,
            &spv,
            ntc_wgpu::DECODE_KERNEL_ENTRY,
            precision,
        )?;
        std::fs::remove_dir_all(&dir)?;
    }
    Ok(())
}

/// GLSL at f16 unpacks the f16 weights to f32 arithmetic (`Lang::Glsl`): it is compared
/// with the WGSL path at f32, within the f16 bounds (the weights' rounding).
fn glsl_arithmetic(precision: Precision) -> Precision {
    match precision {
        Precision::F16 => Precision::F32,
        other => other,
    }
}

fn hlsl() -> Result<(), Failed> {
    let slangc = slangc()?;
    for (name, m, precision) in cases() {
        let dir = scratch(&format!("hlsl-{precision:?}"));
        let source = dir.join("ntc.hlsl");
        std::fs::write(&source, kernel(&m, precision, Lang::Hlsl)?.to_bytes())?;
        let spv = dir.join("ntc.spv");
        slang(
            &slangc,
            &source,
            "compute",
            ntc_wgpu::DECODE_KERNEL_ENTRY,
            &spv,
        )?;
        check_on_gpu(
            name,
            &m,
            precision,
            &spv,
            ntc_wgpu::DECODE_KERNEL_ENTRY,
            precision,
        )?;
        material_shader_compiles(&slangc, &m, precision, &dir)?;
        std::fs::remove_dir_all(&dir)?;
    }
    Ok(())
}

/// docs/RUNTIME.md's worked material shader (`crates/ntc-capi/examples/material.hlsl`,
/// quoted there verbatim) after the library at space 1 compiles as a fragment shader.
fn material_shader_compiles(
    slangc: &Path,
    m: &Material,
    precision: Precision,
    dir: &Path,
) -> Result<(), Failed> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let example = std::fs::read_to_string(root.join("crates/ntc-capi/examples/material.hlsl"))?;
    let guide = std::fs::read_to_string(root.join("docs/RUNTIME.md"))?;
    if !guide.contains(&example) {
        return Err("docs/RUNTIME.md does not quote crates/ntc-capi/examples/material.hlsl".into());
    }
    let bindings = Bindings {
        group: 1,
        ..Bindings::default()
    };
    let shape = ntc_wgpu::NetworkShape::of(m)?;
    let library = ntc_wgpu::shader_library_for(&shape, precision, Lang::Hlsl, &bindings)?;
    let source = dir.join("material.hlsl");
    std::fs::write(&source, [library.to_bytes(), example.into_bytes()].concat())?;
    let spv = dir.join("material.spv");
    slang(slangc, &source, "fragment", "ps_main", &spv)?;
    run(Command::new("spirv-val")
        .args(["--target-env", "vulkan1.1"])
        .arg(&spv))
}

/// Compiles HLSL `source`'s `entry` for `stage` to Vulkan SPIR-V with Slang, registers
/// mapped to bindings unshifted (the default numbers differ across register classes),
/// without `OpSource` (see [`strip_op_source`]).
fn slang(slangc: &Path, source: &Path, stage: &str, entry: &str, spv: &Path) -> Result<(), Failed> {
    let shifts = ["-fvk-b-shift", "-fvk-t-shift", "-fvk-u-shift"]
        .into_iter()
        .flat_map(|s| [s, "0", "all"]);
    // -O0: the wheel's slangc lacks the glslang library its optimiser loads.
    run(Command::new(slangc)
        .arg(source)
        .args([
            "-target",
            "spirv",
            "-profile",
            "spirv_1_3",
            "-stage",
            stage,
            "-entry",
            entry,
        ])
        .args([
            "-fvk-use-entrypoint-name",
            "-O0",
            "-warnings-disable",
            "41012,30056",
        ])
        .args(shifts)
        .arg("-o")
        .arg(spv))?;
    strip_op_source(spv)
}

fn kernel(m: &Material, precision: Precision, lang: Lang) -> Result<ntc_wgpu::ShaderCode, Failed> {
    let shape = ntc_wgpu::NetworkShape::of(m)?;
    Ok(ntc_wgpu::decode_kernel_for(
        &shape,
        precision,
        lang,
        &Bindings::default(),
    )?)
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ntc-langs-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temporary folder");
    dir
}

fn run(cmd: &mut Command) -> Result<(), Failed> {
    let out = cmd.output()?;
    if !out.status.success() {
        return Err(format!(
            "{cmd:?} failed:\n{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        )
        .into());
    }
    Ok(())
}

/// Debian's spirv-val (2023.1) rejects `OpSource Slang` (a source language it predates);
/// the instruction is debug information, so it is dropped before validation.
fn strip_op_source(spv: &Path) -> Result<(), Failed> {
    let words = read_words(spv)?;
    let mut out = words[..5].to_vec();
    let mut at = 5;
    while at < words.len() {
        let count = (words[at] >> 16) as usize;
        if count == 0 || at + count > words.len() {
            return Err(format!("{}: malformed instruction at word {at}", spv.display()).into());
        }
        const OP_SOURCE: u32 = 3;
        if words[at] & 0xffff != OP_SOURCE {
            out.extend_from_slice(&words[at..at + count]);
        }
        at += count;
    }
    let bytes: Vec<u8> = out.iter().flat_map(|w| w.to_le_bytes()).collect();
    std::fs::write(spv, bytes)?;
    Ok(())
}

/// Validates `spv` (made for `precision`'s upload), runs it on every mip and compares with
/// the WGSL path at `against`, within `precision`'s bounds.
fn check_on_gpu(
    name: &str,
    m: &Material,
    precision: Precision,
    spv: &Path,
    entry: &str,
    against: Precision,
) -> Result<(), Failed> {
    run(Command::new("spirv-val")
        .args(["--target-env", "vulkan1.1"])
        .arg(spv))?;
    let g = gpu();
    if !g
        .device
        .features()
        .contains(wgpu::Features::PASSTHROUGH_SHADERS)
    {
        return Err(format!("{} has no SPIR-V passthrough", g.name).into());
    }
    if against == Precision::F16 && !g.device.features().contains(wgpu::Features::SHADER_F16) {
        eprintln!("{name}: {} has no SHADER_F16: not run", g.name);
        return Ok(());
    }
    let float = |p| match p {
        Precision::F16 => Precision::F16,
        _ => Precision::F32,
    };
    let rt = block_on(Runtime::new(
        &g.device,
        &g.queue,
        &RuntimeOptions {
            precision: Some(float(against)),
        },
    ))?;
    let wgsl = block_on(rt.upload(m))?;
    let upload = UploadData::new(m, float(precision))?;
    assert_eq!(upload.precision, precision);
    let words = read_words(spv)?;
    let kernel = SpirvKernel::new(&g.device, &words, entry, &upload);
    // docs/FORMAT.md §6.6's GPU bounds (as `decode.rs` states them); int8: bit for bit.
    let (bound, mean_bound) = match precision {
        Precision::F32 => (F32_MAX, F32_MEAN),
        Precision::F16 => (F16_MAX, F16_MEAN),
        Precision::Int8 => (0.0, 0.0),
    };
    let network = m.texture_set.network_channels();
    let channels = m.texture_set.channels.len();
    let (mut worst, mut sum, mut n) = (0f32, 0f64, 0usize);
    for mip in 0..m.texture_set.mip_count {
        let want = block_on(rt.read_mip(&wgsl, mip))?;
        let got = kernel.decode(g, mip, want.width, want.height, want.channels);
        for (i, (a, b)) in got.iter().zip(&want.data).enumerate() {
            let d = (a - b).abs();
            let limit = match i % channels >= network {
                true if precision != Precision::Int8 => derived_bound(bound, *b),
                _ => bound,
            };
            if d > limit {
                return Err(format!("{name}: mip {mip} value {i} is {a}, WGSL path {b}").into());
            }
            worst = worst.max(d);
            sum += f64::from(d);
            n += 1;
        }
    }
    let mean = sum / n as f64;
    eprintln!(
        "{name} from {} on {}: max |kernel - WGSL| {worst:.3e}, mean {mean:.3e} over {n} values",
        spv.display(),
        g.name
    );
    if mean > mean_bound {
        return Err(format!("{name}: mean difference {mean:e}").into());
    }
    Ok(())
}

fn read_words(spv: &Path) -> Result<Vec<u32>, Failed> {
    let bytes = std::fs::read(spv)?;
    Ok(bytes
        .chunks_exact(4)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect())
}

/// A passthrough SPIR-V decode kernel with the material's three buffers bound as
/// `Bindings::default()` puts them (set 0: material 0, latents 1, weights 2, pass 3,
/// output 4).
struct SpirvKernel {
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
    buffers: [wgpu::Buffer; 3],
}

impl SpirvKernel {
    fn new(device: &wgpu::Device, words: &[u32], entry: &str, upload: &UploadData) -> Self {
        // SAFETY: the module passed glslang or Slang and spirv-val; its resources are the
        // layout below (what `Bindings::default()` asked for).
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = unsafe {
            device.create_shader_module_passthrough(wgpu::ShaderModuleDescriptorPassthrough {
                label: Some("ntc generated kernel"),
                entry_points: Cow::Owned(vec![wgpu::PassthroughShaderEntryPoint {
                    name: Cow::Owned(entry.into()),
                    workgroup_size: (8, 8, 1),
                }]),
                spirv: Some(Cow::Borrowed(words)),
                ..Default::default()
            })
        };
        let entry_of = |binding, ty| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let storage = |read_only| wgpu::BufferBindingType::Storage { read_only };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: None,
            entries: &[
                entry_of(0, wgpu::BufferBindingType::Uniform),
                entry_of(1, storage(true)),
                entry_of(2, storage(true)),
                entry_of(3, wgpu::BufferBindingType::Uniform),
                entry_of(4, storage(false)),
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: None,
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("ntc generated kernel"),
            layout: Some(&pipeline_layout),
            module: &module,
            entry_point: Some(entry),
            compilation_options: Default::default(),
            cache: None,
        });
        if let Some(e) = block_on(scope.pop()) {
            panic!("the generated kernel does not load: {e}");
        }
        use wgpu::util::DeviceExt as _;
        let make = |contents: &[u8], usage| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: None,
                contents,
                usage,
            })
        };
        let buffers = [
            make(upload.uniform_bytes(), wgpu::BufferUsages::UNIFORM),
            make(upload.latent_bytes(), wgpu::BufferUsages::STORAGE),
            make(&upload.weights, wgpu::BufferUsages::STORAGE),
        ];
        SpirvKernel {
            pipeline,
            layout,
            buffers,
        }
    }

    fn decode(&self, g: &crate::Gpu, mip: u32, w: u32, h: u32, c: u32) -> Vec<f32> {
        use wgpu::util::DeviceExt as _;
        let device = &g.device;
        let pass = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: None,
            contents: bytemuck::cast_slice(&[mip, 0, 0, 0]),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let bytes = u64::from(w * h * c) * 4;
        let make = |usage| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: None,
                size: bytes,
                usage,
                mapped_at_creation: false,
            })
        };
        let out = make(wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC);
        let staging = make(wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST);
        let resources = [
            &self.buffers[0],
            &self.buffers[1],
            &self.buffers[2],
            &pass,
            &out,
        ];
        let entries: Vec<_> = (0u32..)
            .zip(resources)
            .map(|(binding, b)| wgpu::BindGroupEntry {
                binding,
                resource: b.as_entire_binding(),
            })
            .collect();
        let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &self.layout,
            entries: &entries,
        });
        let mut encoder = device.create_command_encoder(&Default::default());
        {
            let mut p = encoder.begin_compute_pass(&Default::default());
            p.set_pipeline(&self.pipeline);
            p.set_bind_group(0, &group, &[]);
            p.dispatch_workgroups(w.div_ceil(8), h.div_ceil(8), 1);
        }
        encoder.copy_buffer_to_buffer(&out, 0, &staging, 0, bytes);
        g.queue.submit([encoder.finish()]);
        let data = block_on(ntc_wgpu::low_level::read_buffer(device, &staging)).expect("readback");
        bytemuck::cast_slice(&data).to_vec()
    }
}
