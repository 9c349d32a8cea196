//! The pure-Rust CPU trainer for neural texture compression, and the `ntc` command-line tool.
//!
//! The pipeline: [`load`] reads a material folder or manifest into stored values and their
//! mip chain; [`train::init_model`] lays out the feature levels of a [`profile::Shape`];
//! [`train::train`] optimises latents and network (simulated quantization, Adam, cosine
//! annealing, rounding and a network-only finetune); [`material_from_model`] packs the
//! result as an `ntc_format::Material`. [`eval`] measures it and [`decompress`] writes the
//! maps back as images.
//!
//! The forward pass ([`model::Model`]) computes what `ntc_format::ReferenceDecoder`
//! computes, with the same summation order; tests check it, and check every gradient
//! against finite differences.
//!
//! ```
//! use ntc_train::{load::{Mip, mip_chain}, profile::Shape, train};
//! # fn main() -> anyhow::Result<()> {
//! // A tiny 16x16 two-channel gradient, trained for a few steps.
//! let data: Vec<f32> = (0..16 * 16).flat_map(|i| [(i % 16) as f32 / 15.0, 0.5]).collect();
//! let channel = |i: u8| ntc_train::load::ChannelInfo {
//!     name: format!("c{i}"), semantic: ntc_format::Semantic::Other,
//!     color_space: ntc_format::ColorSpace::Linear, source: 0, component: i,
//! };
//! let set = ntc_train::load::TextureSetData {
//!     width: 16, height: 16, channels: vec![channel(0), channel(1)], sources: vec![],
//!     mips: mip_chain(Mip { width: 16, height: 16, data }, 2),
//! };
//! let mut model = train::init_model(&set, &Shape::profile("0.5")?, 1);
//! let config = train::TrainConfig { steps: 5, batch: 256, threads: 1, ..Default::default() };
//! let report = train::train(&mut model, &set, &config, |_| {})?;
//! assert_eq!(report.steps, 5);
//! # Ok(()) }
//! ```

#![warn(missing_docs)]

#[cfg(feature = "baseline")]
pub mod baseline;
pub mod bench;
pub mod compress;
pub mod decompress;
pub mod eval;
pub mod info;
#[macro_use]
pub mod kernels;
pub mod load;
pub mod model;
pub mod profile;
#[cfg(feature = "report")]
pub mod report;
pub mod rng;
pub mod train;

pub use compress::{Compressed, Event, Options, compress, compress_set, compress_to_path};
pub use kernels::Kernel;
pub use model::material_from_model;

use ntc_format::Material;

/// Decodes every mip of `material` with the fast batched path on all threads of the
/// current rayon pool.
pub fn decode_all(material: &Material) -> Vec<Vec<f32>> {
    let model = model::Model::from_material(material);
    (0..model.mip_count).map(|m| model.decode_mip(m)).collect()
}
