//! The decode library in the shading languages engines write (feature `shader-langs`):
//! WGSL as the runtime uses it, and HLSL, GLSL, MSL and SPIR-V written by naga's backends
//! from that same WGSL (`shaders/`), never from a second copy. What each language's output
//! needs: docs/RUNTIME.md, "In another engine".

use std::fmt;
use std::str::FromStr;

use naga::back::{glsl, hlsl, msl, spv};
use naga::valid::{Capabilities, ValidationFlags, Validator};

use crate::decode::BUFFER_WGSL;
use crate::error::{Error, Result};
use crate::pass::PASS_WGSL;
use crate::shader::{Precision, library_source_with};
use crate::shape::NetworkShape;

/// A shading language the decode library is written in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Lang {
    /// WGSL, as [`crate::GpuMaterial::shader_library`] gives it (wgpu, WebGPU).
    Wgsl,
    /// HLSL for DXC: shader model 5.1 (f32), 6.2 (f16, `-enable-16bit-types`), 6.4 (int8).
    Hlsl,
    /// GLSL 4.50 core (OpenGL; Vulkan through glslang). At f16 the weights stay f16 in
    /// memory and are unpacked to f32 (naga's GLSL backend writes no 16-bit floats).
    Glsl,
    /// Metal Shading Language 2.1. Metal has no global resources: library functions take
    /// the three buffers as trailing arguments (see docs/RUNTIME.md).
    Msl,
    /// SPIR-V 1.0 for Vulkan: whole shaders only (the decode kernel), as naga writes no
    /// linkable library.
    SpirV,
}

impl Lang {
    /// Every language, in the order the docs list them.
    pub const ALL: [Lang; 5] = [Lang::Wgsl, Lang::Hlsl, Lang::Glsl, Lang::Msl, Lang::SpirV];

    /// The name the command line takes: `wgsl`, `hlsl`, `glsl`, `msl` or `spirv`.
    pub fn name(self) -> &'static str {
        match self {
            Lang::Wgsl => "wgsl",
            Lang::Hlsl => "hlsl",
            Lang::Glsl => "glsl",
            Lang::Msl => "msl",
            Lang::SpirV => "spirv",
        }
    }

    /// The usual file extension (without the dot).
    pub fn extension(self) -> &'static str {
        match self {
            Lang::Msl => "metal",
            Lang::SpirV => "spv",
            other => other.name(),
        }
    }
}

impl fmt::Display for Lang {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Lang {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        Lang::ALL
            .into_iter()
            .find(|l| l.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| {
                Error::InvalidArgument(format!(
                    "unknown shading language {s:?} (wgsl, hlsl, glsl, msl or spirv)"
                ))
            })
    }
}

/// Where the library's resources go, in each language's terms. The three library resources
/// (and the decode kernel's two) need distinct numbers.
///
/// | field | WGSL | HLSL | GLSL | SPIR-V | MSL |
/// |---|---|---|---|---|---|
/// | `group` | `@group` | `space` | (none: OpenGL has no sets) | `DescriptorSet` | (none) |
/// | `material` (uniform) | `@binding` | `register(bN)` | `binding` | `Binding` | `[[buffer(N)]]` |
/// | `latents`, `weights` (read-only storage) | `@binding` | `register(tN)` | `binding` | `Binding` | `[[buffer(N)]]` |
/// | `pass` (kernel uniform) | `@binding` | `register(bN)` | `binding` | `Binding` | `[[buffer(N)]]` |
/// | `output` (kernel, read-write storage) | `@binding` | `register(uN)` | `binding` | `Binding` | `[[buffer(N)]]` |
///
/// MSL's indices apply to the kernel's entry point (the library's functions take the
/// buffers as arguments); the kernel's buffer of array sizes goes at `buffer(sizes)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Bindings {
    /// Bind group, register space or descriptor set of every resource.
    pub group: u32,
    /// The material uniform, `NtcMaterial` (`MATERIAL_UNIFORM_SIZE` bytes).
    pub material: u32,
    /// The latent codes, `array<u32>`.
    pub latents: u32,
    /// The network weights, `array<vec4<NtcFloat>>` (`array<vec4<u32>>` for int8).
    pub weights: u32,
    /// The decode kernel's pass uniform, `NtcPass` (the mip to decode; 16 bytes).
    pub pass: u32,
    /// The decode kernel's output, `array<f32>`: the mip's texels row-major, channels
    /// interleaved.
    pub output: u32,
    /// MSL only: the buffer index of the kernel's array sizes (`_mslBufferSizes`).
    pub sizes: u32,
}

impl Default for Bindings {
    /// Group 0; material 0, latents 1, weights 2, pass 3, output 4; MSL sizes 5.
    fn default() -> Self {
        Bindings {
            group: 0,
            material: 0,
            latents: 1,
            weights: 2,
            pass: 3,
            output: 4,
            sizes: 5,
        }
    }
}

impl Bindings {
    fn numbers(&self, kernel: bool) -> Vec<u32> {
        let mut n = vec![self.material, self.latents, self.weights];
        if kernel {
            n.extend([self.pass, self.output]);
        }
        n
    }

    fn check(&self, lang: Lang, kernel: bool) -> Result<()> {
        let mut n = self.numbers(kernel);
        if lang == Lang::Msl && kernel {
            n.push(self.sizes);
        }
        let count = n.len();
        n.sort_unstable();
        n.dedup();
        if n.len() != count {
            return Err(Error::InvalidArgument(format!(
                "binding numbers must differ: {self:?}"
            )));
        }
        let max = |what: &str, v: u32, limit: u32| match v > limit {
            true => Err(Error::InvalidArgument(format!(
                "{what} {v} is over {lang}'s {limit}"
            ))),
            false => Ok(()),
        };
        match lang {
            Lang::Hlsl => max("the register space", self.group, 255),
            Lang::Glsl => max("a binding", *n.last().unwrap_or(&0), 255),
            Lang::Msl => max("a buffer index", *n.last().unwrap_or(&0), 30),
            Lang::Wgsl | Lang::SpirV => Ok(()),
        }
    }
}

/// Generated shader code: text, or SPIR-V words.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ShaderCode {
    /// WGSL, HLSL, GLSL or MSL source.
    Text(String),
    /// A SPIR-V module.
    SpirV(Vec<u32>),
}

impl ShaderCode {
    /// The bytes of a file holding it (SPIR-V little-endian).
    pub fn to_bytes(&self) -> Vec<u8> {
        match self {
            ShaderCode::Text(s) => s.as_bytes().to_vec(),
            ShaderCode::SpirV(words) => words.iter().flat_map(|w| w.to_le_bytes()).collect(),
        }
    }

    /// The source text (`None` for SPIR-V).
    pub fn text(&self) -> Option<&str> {
        match self {
            ShaderCode::Text(s) => Some(s),
            ShaderCode::SpirV(_) => None,
        }
    }
}

/// The decode library for `shape` at `precision` in `lang`, its resources where `bindings`
/// puts them, with the public functions of `shaders/ntc_decode.wgsl` under their WGSL names
/// (`ntc_decode_texel`, `ntc_sample_stochastic`, ...). The engine's own shader follows it.
///
/// # Errors
/// [`Error::InvalidArgument`] for clashing or out-of-range bindings;
/// [`Error::Unsupported`] for SPIR-V (whole shaders only: [`decode_kernel_for`]);
/// [`Error::Shader`] if naga cannot write the language.
pub fn shader_library_for(
    shape: &NetworkShape,
    precision: Precision,
    lang: Lang,
    bindings: &Bindings,
) -> Result<ShaderCode> {
    if lang == Lang::SpirV {
        return Err(Error::Unsupported(
            "a SPIR-V library: naga writes whole SPIR-V shaders only (the decode kernel, \
             decode_kernel_for / `ntc shader --kernel`); for a library use GLSL or HLSL"
                .into(),
        ));
    }
    translate(shape, precision, lang, bindings, false)
}

/// A whole compute shader in `lang`: the library and the kernel `ntc_decode_to_buffer`
/// (`shaders/ntc_decode_to_buffer.wgsl`, workgroup 8x8), which decodes the mip in the pass
/// uniform's first word into the output buffer as f32 values, row-major with channels
/// interleaved: what the runtime's `read_mip` runs, for an engine's own decode on load.
/// In GLSL the entry point is `main`.
///
/// # Errors
/// As [`shader_library_for`] (SPIR-V is allowed).
pub fn decode_kernel_for(
    shape: &NetworkShape,
    precision: Precision,
    lang: Lang,
    bindings: &Bindings,
) -> Result<ShaderCode> {
    translate(shape, precision, lang, bindings, true)
}

/// The entry point of the decode kernel (WGSL, HLSL, MSL, SPIR-V).
pub const DECODE_KERNEL_ENTRY: &str = "ntc_decode_to_buffer";

/// An empty fragment entry point, so that naga's GLSL backend (which writes one entry point
/// per file) writes the library; its `main` is cut from the output.
const GLSL_STUB: &str = "\n@fragment\nfn ntc_library_stub() {}\n";

fn translate(
    shape: &NetworkShape,
    precision: Precision,
    lang: Lang,
    bindings: &Bindings,
    kernel: bool,
) -> Result<ShaderCode> {
    bindings.check(lang, kernel)?;
    // naga's GLSL has no 16-bit floats: f16 weights are unpacked to f32 there.
    let f16_as_u32 = lang == Lang::Glsl;
    let wgsl = wgsl_source(shape, precision, bindings, kernel, f16_as_u32);
    if lang == Lang::Wgsl {
        return Ok(ShaderCode::Text(wgsl));
    }
    let stubbed = lang == Lang::Glsl && !kernel;
    let source = if stubbed { wgsl + GLSL_STUB } else { wgsl };
    let fail = |message: String| Error::Shader {
        lang: lang.name(),
        message,
    };
    let module =
        naga::front::wgsl::parse_str(&source).map_err(|e| fail(e.emit_to_string(&source)))?;
    let caps = match precision {
        // `unpack2x16float`, core in GLSL 4.20 (`unpackHalf2x16`).
        Precision::F16 if f16_as_u32 => Capabilities::SHADER_FLOAT16_IN_FLOAT32,
        Precision::F16 => Capabilities::SHADER_FLOAT16,
        Precision::F32 | Precision::Int8 => Capabilities::empty(),
    };
    let info = Validator::new(ValidationFlags::all(), caps)
        .validate(&module)
        .map_err(|e| fail(e.emit_to_string(&source)))?;
    let out = Backend {
        module: &module,
        info: &info,
        bindings,
        precision,
        kernel,
    };
    match lang {
        Lang::Hlsl => out.hlsl().map(ShaderCode::Text),
        Lang::Glsl => out.glsl(stubbed).map(ShaderCode::Text),
        Lang::Msl => out.msl().map(ShaderCode::Text),
        Lang::SpirV => out.spirv().map(ShaderCode::SpirV),
        Lang::Wgsl => unreachable!("returned above"),
    }
    .map_err(fail)
}

/// The WGSL that every language is written from: the library at `bindings`, and with
/// `kernel` the pass uniform and the decode kernel, whose resources (at group 1, bindings 0
/// and 1, in `shaders/` as the runtime binds them) move to `bindings`; `f16_as_u32` as in
/// [`library_source_with`].
fn wgsl_source(
    shape: &NetworkShape,
    precision: Precision,
    b: &Bindings,
    kernel: bool,
    f16_as_u32: bool,
) -> String {
    let numbers = [b.material, b.latents, b.weights];
    let library = library_source_with(shape, precision, b.group, numbers, f16_as_u32);
    if !kernel {
        return library;
    }
    let at = |n: u32| format!("@group({}) @binding({n})", b.group);
    let pass = PASS_WGSL.replace("@group(1) @binding(0)", &at(b.pass));
    let buffer = BUFFER_WGSL.replace("@group(1) @binding(1)", &at(b.output));
    debug_assert!(pass != PASS_WGSL && buffer != BUFFER_WGSL);
    [library, pass, buffer].concat()
}

/// naga's HLSL initialises a constant array through a generated constructor function
/// (`static const uint A[3] = Constructarray3_uint_(1u, 2u, 3u);`), which DXC accepts and
/// Slang rejects ("initializer ... does not evaluate to a compile-time constant"); a brace
/// list (`= {1u, 2u, 3u};`) means the same to every HLSL compiler.
fn brace_initialized_constants(hlsl: &str) -> String {
    let mut out = String::with_capacity(hlsl.len());
    for line in hlsl.lines() {
        let braced = line
            .strip_prefix("static const ")
            .and_then(|_| line.split_once(" = Constructarray"))
            .and_then(|(head, call)| {
                let (_, args) = call.split_once('(')?;
                let args = args.strip_suffix(");")?;
                // Scalars only: a nested call or array would need its own braces.
                (!args.contains(['(', '{'])).then(|| format!("{head} = {{{args}}};"))
            });
        out.push_str(braced.as_deref().unwrap_or(line));
        out.push('\n');
    }
    out
}

/// One validated module and what the backends need to write it.
struct Backend<'a> {
    module: &'a naga::Module,
    info: &'a naga::valid::ModuleInfo,
    bindings: &'a Bindings,
    precision: Precision,
    kernel: bool,
}

impl Backend<'_> {
    /// Every resource of the module with its binding number.
    fn resources(&self) -> Vec<naga::ResourceBinding> {
        self.module
            .global_variables
            .iter()
            .filter_map(|(_, v)| v.binding)
            .collect()
    }

    fn hlsl(&self) -> Result<String, String> {
        let shader_model = match self.precision {
            Precision::F32 => hlsl::ShaderModel::V5_1,
            Precision::F16 => hlsl::ShaderModel::V6_2,
            Precision::Int8 => hlsl::ShaderModel::V6_4,
        };
        let binding_map = self
            .resources()
            .into_iter()
            .map(|rb| {
                let target = hlsl::BindTarget {
                    space: self.bindings.group as u8,
                    register: rb.binding,
                    ..Default::default()
                };
                (rb, target)
            })
            .collect();
        let options = hlsl::Options {
            shader_model,
            binding_map,
            ..Default::default()
        };
        let pipeline = hlsl::PipelineOptions { entry_point: None };
        let mut out = String::new();
        hlsl::Writer::new(&mut out, &options, &pipeline)
            .write(self.module, self.info, None)
            .map_err(|e| e.to_string())?;
        Ok(brace_initialized_constants(&out))
    }

    fn glsl(&self, stubbed: bool) -> Result<String, String> {
        let binding_map = self
            .resources()
            .into_iter()
            .map(|rb| (rb, rb.binding as u8))
            .collect();
        let options = glsl::Options {
            version: glsl::Version::Desktop(450),
            writer_flags: glsl::WriterFlags::INCLUDE_UNUSED_ITEMS,
            binding_map,
            zero_initialize_workgroup_memory: false,
        };
        let (shader_stage, entry_point) = match stubbed {
            true => (naga::ShaderStage::Fragment, "ntc_library_stub"),
            false => (naga::ShaderStage::Compute, DECODE_KERNEL_ENTRY),
        };
        let pipeline = glsl::PipelineOptions {
            shader_stage,
            entry_point: entry_point.into(),
            multiview: None,
        };
        let mut out = String::new();
        let policies = naga::proc::BoundsCheckPolicies::default();
        glsl::Writer::new(
            &mut out,
            self.module,
            self.info,
            &options,
            &pipeline,
            policies,
        )
        .and_then(|mut w| w.write())
        .map_err(|e| e.to_string())?;
        if stubbed {
            // The stub's `void main()` is the file's last function: cut it.
            let at = out
                .rfind("\nvoid main()")
                .ok_or("naga's GLSL has no stub main to cut")?;
            out.truncate(at + 1);
        }
        Ok(out)
    }

    fn msl(&self) -> Result<String, String> {
        let mut per_entry_point_map = msl::EntryPointResourceMap::new();
        if self.kernel {
            let resources = self
                .resources()
                .into_iter()
                .map(|rb| {
                    let target = msl::BindTarget {
                        buffer: Some(rb.binding as u8),
                        mutable: rb.binding == self.bindings.output,
                        ..Default::default()
                    };
                    (rb, target)
                })
                .collect();
            let entry = msl::EntryPointResources {
                resources,
                sizes_buffer: Some(self.bindings.sizes as u8),
                ..Default::default()
            };
            per_entry_point_map.insert(DECODE_KERNEL_ENTRY.into(), entry);
        }
        let options = msl::Options {
            lang_version: (2, 1),
            per_entry_point_map,
            fake_missing_bindings: !self.kernel,
            zero_initialize_workgroup_memory: false,
            ..Default::default()
        };
        let pipeline = msl::PipelineOptions::default();
        msl::write_string(self.module, self.info, &options, &pipeline)
            .map(|(s, _)| s)
            .map_err(|e| e.to_string())
    }

    fn spirv(&self) -> Result<Vec<u32>, String> {
        let options = spv::Options {
            flags: spv::WriterFlags::empty(),
            ..Default::default()
        };
        spv::write_vec(self.module, self.info, &options, None).map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests;
