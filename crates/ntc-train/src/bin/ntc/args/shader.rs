//! `ntc shader`'s arguments.

use std::path::PathBuf;

use clap::Args;

#[derive(Args, Debug)]
pub struct ShaderArgs {
    /// The shading language: wgsl, hlsl, glsl, msl or spirv (SPIR-V: the decode kernel,
    /// as naga writes whole SPIR-V shaders only).
    #[arg(long)]
    pub lang: String,
    /// The .ntc file whose network shape (and int8 or float weights) the library decodes.
    /// Materials of an equal shape share one library.
    #[arg(long = "for", value_name = "FILE")]
    pub material: PathBuf,
    /// Precision of float weights (an int8 material's library is always int8). GLSL at f16:
    /// f16 weights, f32 arithmetic.
    #[arg(long, value_enum, default_value_t = ShaderPrecision::F32)]
    pub precision: ShaderPrecision,
    /// Bind group (WGSL), register space (HLSL) or descriptor set (SPIR-V) of every resource.
    #[arg(long, default_value_t = 0)]
    pub group: u32,
    /// Binding numbers over the defaults material=0,latents=1,weights=2,pass=3,output=4 and
    /// MSL's sizes=5, e.g. `--bindings material=4,latents=5,weights=6` (HLSL registers b, t,
    /// t, b, u; MSL buffer indices).
    #[arg(long, value_name = "NAME=N,...")]
    pub bindings: Option<String>,
    /// Add the compute kernel `ntc_decode_to_buffer` (one mip into an f32 buffer): a whole
    /// shader an engine can dispatch for decode on load.
    #[arg(long)]
    pub kernel: bool,
    /// The file to write (atomically).
    #[arg(short, long)]
    pub output: PathBuf,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ShaderPrecision {
    F32,
    F16,
}
