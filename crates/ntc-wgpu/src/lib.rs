//! The wgpu runtime that engines link to use `.ntc` materials.
//!
//! Two ways to use a material, both first-class (see `docs/RUNTIME.md`):
//!
//! - **Decode on load**: [`Runtime::decode_to_textures`] runs a compute pass that writes
//!   every mip into ordinary `rgba8unorm` / `rgba8unorm-srgb` / `rgba16float` textures,
//!   channels grouped four per texture ([`TexturePlan`]); the engine keeps its samplers.
//! - **Decode on sample**: the material stays compressed in GPU memory ([`GpuMaterial`]:
//!   latents at their stored bit depth, weights in f16 or f32) and the engine's own shader
//!   includes the WGSL library ([`shader_library`], from `shaders/ntc_decode.wgsl`) to call
//!   `ntc_decode_texel(mip, xy)` or `ntc_sample_stochastic(uv, ddx, ddy, noise)`.
//!
//! The engine owns the `wgpu::Device`; this crate never creates one.
//!
//! ```no_run
//! # fn demo(device: &wgpu::Device, queue: &wgpu::Queue, bytes: &[u8]) -> Result<(), ntc_wgpu::Error> {
//! use ntc_wgpu::{Runtime, RuntimeOptions, format::{Limits, Material}};
//! let material = Material::from_bytes(bytes, &Limits::default())?;
//! let runtime = Runtime::new(device, queue, &RuntimeOptions::default())?;
//! let gpu = runtime.upload(&material)?;
//! // Decode on sample: put the library first in your shader, its bindings at group 1...
//! let wgsl = runtime.shader_library(gpu.shape(), 1) + "/* your shader */";
//! // ...with runtime.bind_group_layout() at index 1 of your pipeline layout, and
//! // pass.set_bind_group(1, gpu.bind_group(), &[]) when drawing.
//! // Decode on load: ordinary textures.
//! let textures = runtime.decode_to_textures(&gpu)?;
//! println!("{} bytes compressed, {} decoded", gpu.memory_bytes(), textures.memory_bytes());
//! # let _ = wgsl; Ok(()) }
//! ```

#![warn(missing_docs)]

mod decode;
mod error;
mod material;
mod runtime;
mod shader;
mod shape;
#[cfg(test)]
mod tests;

pub use decode::{
    ChannelLocation, DecodedMaterial, DecodedTexture, TextureEncoding, TexturePlan, read_buffer,
};
pub use error::{Error, Result};
pub use material::{GpuMaterial, MaterialUniform};
pub use runtime::{Runtime, RuntimeOptions};
pub use shader::{
    LIBRARY_WGSL, MATERIAL_UNIFORM_SIZE, Precision, bind_group_layout_entries, binding,
    shader_library,
};
pub use shape::{LayerShape, MAX_GPU_LAYER_WIDTH, MAX_GPU_LAYERS, MAX_GPU_LEVELS, NetworkShape};

/// The `.ntc` format crate this runtime reads materials with.
pub use ntc_format as format;

/// The `wgpu` version the runtime is built against (engines must use the same).
pub use wgpu;
