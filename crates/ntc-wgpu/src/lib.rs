//! The wgpu runtime that engines link to use `.ntc` materials.
//!
//! Three ways to use a material, all first-class (see `docs/RUNTIME.md`):
//!
//! - **Decode on load**: [`Runtime::decode_to_textures`] runs a compute pass that writes
//!   every mip into ordinary `rgba8unorm` / `rgba8unorm-srgb` / `rgba16float` textures,
//!   channels grouped four per texture ([`DecodedMaterial`]); the engine keeps its samplers.
//! - **Transcode on load**: [`Runtime::transcode_to_bc`] decodes every mip and encodes it
//!   to BC1/BC3/BC4/BC5/BC7 on the GPU in the same submission ([`BcMaterial`]; formats from
//!   the table of `ntc_format::bc`, encoders from the `block_compression` crate), for
//!   engines whose material systems want block-compressed textures.
//! - **Decode on sample**: the material stays compressed in GPU memory ([`GpuMaterial`]:
//!   latents at their stored bit depth, weights in f16 or f32) and the engine's own shader
//!   starts with the WGSL library ([`GpuMaterial::shader_library`], from
//!   `shaders/ntc_decode.wgsl`) to call `ntc_decode_texel(mip, xy)` or
//!   `ntc_sample_stochastic(uv, ddx, ddy, noise)`.
//!
//! The engine owns the `wgpu::Device`; this crate never creates one. Calls that wait for
//! the device (error scopes, buffer mapping) are `async`, so they work on a browser's
//! WebGPU; native callers without an executor wrap them in `pollster::block_on`.
//!
//! ```no_run
//! # async fn demo(device: &wgpu::Device, queue: &wgpu::Queue, bytes: &[u8]) -> Result<(), ntc_wgpu::Error> {
//! use ntc_wgpu::{Runtime, RuntimeOptions, format::{Limits, Material}};
//! let material = Material::from_bytes(bytes, &Limits::default())?;
//! let runtime = Runtime::new(device, queue, &RuntimeOptions::default()).await?;
//! let gpu = runtime.upload(&material).await?;
//! // Decode on sample: put the library first in your shader, its bindings at group 1...
//! let wgsl = gpu.shader_library(1) + "/* your shader */";
//! // ...with runtime.bind_group_layout() at index 1 of your pipeline layout, and
//! // pass.set_bind_group(1, gpu.bind_group(), &[]) when drawing.
//! // Decode on load: ordinary textures.
//! let textures = runtime.decode_to_textures(&gpu).await?;
//! println!("{} bytes compressed, {} decoded", gpu.memory_bytes(), textures.memory_bytes());
//! # let _ = wgsl; Ok(()) }
//! ```

#![warn(missing_docs)]

mod bc_encoder;
mod decode;
mod error;
#[cfg(feature = "shader-langs")]
mod langs;
mod material;
mod pass;
mod readback;
mod runtime;
mod shader;
mod shape;
#[cfg(test)]
mod tests;
mod transcode;
mod uniform;

pub use decode::{ChannelLocation, DecodedMaterial, DecodedTexture, TextureEncoding};
pub use error::{Error, Result};
#[cfg(feature = "shader-langs")]
pub use langs::{
    Bindings, DECODE_KERNEL_ENTRY, Lang, ShaderCode, decode_kernel_for, shader_library_for,
};
pub use material::{GpuMaterial, UploadData};
pub use runtime::{Runtime, RuntimeOptions};
pub use shader::Precision;
pub use shape::NetworkShape;
pub use transcode::{BcMaterial, BcTexture, wgpu_format as bc_wgpu_format};

/// What tools, tests and benchmarks use beyond what an engine needs: the material uniform's
/// layout (the contract between the uploader and `shaders/ntc_decode.wgsl`), reading
/// buffers back, and the BC encoder's settings per preset. Engines should not need it; it
/// changes with the shaders.
pub mod low_level {
    pub use crate::bc_encoder::encoder_variant;
    pub use crate::readback::read_buffer;
    pub use crate::uniform::{LevelUniform, MATERIAL_UNIFORM_SIZE, MaterialUniform};
}

/// The `.ntc` format crate this runtime reads materials with.
pub use ntc_format as format;

/// The `wgpu` version the runtime is built against (engines must use the same).
pub use wgpu;
