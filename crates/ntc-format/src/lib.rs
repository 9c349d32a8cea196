//! The `.ntc` neural texture compression file format, and its scalar reference decoder.
//!
//! A `.ntc` file holds a whole material (albedo, normal, roughness... and their mip chain)
//! as a pyramid of quantized latent grids plus a small MLP, after Vaidyanathan et al.,
//! "Random-Access Neural Compression of Material Textures" (2023). This crate is the leaf
//! of the workspace:
//!
//! - [`Material`] and its parts are the file's contents in memory;
//! - [`Material::from_bytes`] reads and validates a file once, within [`Limits`], and
//!   [`Material::to_bytes`] writes one; [`Material::read_from_path`] and
//!   [`Material::write_to_path`] do the same on files, writing atomically;
//! - [`validate`] checks a material against every rule of the format: the reader runs it on
//!   what it parsed, the writer before writing, and [`ReferenceDecoder::new`] on materials
//!   built in memory;
//! - [`ReferenceDecoder`] decodes any texel: it is the executable specification that the
//!   trainer, the SIMD decoders and the WGSL decoder are tested against.
//!
//! The byte layout and every decoding convention are specified in `docs/FORMAT.md`.
//!
//! ```
//! use ntc_format::*;
//!
//! // A 4x4 single-channel material with one feature level and a one-layer network.
//! let grid = |w, h, ch| Grid { width: w, height: h, channels: ch, bits: 2, codes: vec![1; (w * h * ch) as usize] };
//! let material = Material {
//!     texture_set: TextureSet {
//!         width: 4, height: 4, mip_count: 3, addressing: Addressing::Wrap,
//!         channels: vec![Channel {
//!             name: "height".into(), semantic: Semantic::Height, color_space: ColorSpace::Linear,
//!             source: None, component: 0, mapping: OutputMapping { scale: 1.0, offset: 0.5 }, derived: None,
//!         }],
//!         sources: vec![],
//!     },
//!     latents: Latents {
//!         layout: LatentLayout::TwoGridPyramid,
//!         levels: vec![FeatureLevel { first_mip: 0, last_mip: 2, g0: grid(2, 2, 2), g1: grid(1, 1, 2) }],
//!     },
//!     network: Network {
//!         architecture: Architecture::Mlp,
//!         precision: WeightPrecision::F16,
//!         layers: vec![Layer {
//!             inputs: input_len(2, 2), outputs: 1, activation: Activation::Identity,
//!             weights: vec![0.0; input_len(2, 2) as usize], biases: vec![0.25],
//!             int8: None,
//!         }],
//!     },
//!     metadata: vec![],
//! };
//! let bytes = material.to_bytes()?;
//! let back = Material::from_bytes(&bytes, &Limits::default())?;
//! assert_eq!(back, material);
//!
//! let decoder = ReferenceDecoder::new(&back)?;
//! let mut texel = [0.0];
//! decoder.decode_texel(0, 3, 1, &mut texel);
//! assert_eq!(texel, [0.75]); // bias 0.25, mapped by scale 1 and offset 0.5
//! # Ok::<(), ntc_format::Error>(())
//! ```

#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod bc;
mod codec;
mod decode;
mod error;
mod io;
mod limits;
mod model;

pub use codec::{
    GridShape, LayerShape, MAGIC, MAX_CHANNELS, MAX_GRID_CHANNELS, MAX_LAYER_WIDTH, MAX_LAYERS,
    MAX_LEVELS, MAX_SOURCES, POSITIONAL_INPUTS, VERSION_MAJOR, VERSION_MINOR, encoded_len,
    input_len, resident_len, validate,
};
pub use decode::{
    AxisSample, MipImage, ReferenceDecoder, grid_axis, lod_input, positional_encoding,
    triangle_wave,
};
pub use error::{Error, Result, Tag};
pub use io::{read_bounded, write_atomic};
pub use limits::{
    Limits, MAX_DIMENSION, MAX_GPU_LAYER_WIDTH, MAX_GPU_LAYERS, MAX_GPU_LEVELS, check_gpu_limits,
};
pub use model::*;

impl Material {
    /// Bits per pixel per channel: the encoded file's bits over `width * height * channels`
    /// of mip 0 (the definition every figure in the project uses).
    ///
    /// # Errors
    /// As [`Material::to_bytes`].
    pub fn bppc(&self) -> Result<f64> {
        let t = &self.texture_set;
        Ok(bppc(
            self.to_bytes()?.len() as u64,
            t.width,
            t.height,
            t.channels.len(),
        ))
    }
}

/// Bits per pixel per channel of `bytes` stored for a `width x height` set of `channels`
/// channels: `8 * bytes / (width * height * channels)` of mip 0, whatever the bytes hold
/// (every mip, latents, network and headers for NTC; every block of every mip for BC). The
/// one definition every figure in the project uses.
pub fn bppc(bytes: u64, width: u32, height: u32, channels: usize) -> f64 {
    bytes as f64 * 8.0 / (f64::from(width) * f64::from(height) * channels as f64)
}
