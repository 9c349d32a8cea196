//! The pure-Rust CPU trainer for neural texture compression (and, with the `cli` feature,
//! the `ntc` command-line tool).
//!
//! [`compress`] is the one pipeline that `ntc compress`, `ntc report` and any asset
//! pipeline call: [`load`] reads a material folder or manifest into stored values and their
//! mip chain; [`train::init_model`] lays out the feature levels of a [`profile::Shape`];
//! [`train::train`] optimises latents and network (simulated quantization, Adam, cosine
//! annealing, a straight-through tail on rounded latents); [`material_from_model`] packs the
//! result as an `ntc_format::Material`; [`eval`] measures it ([`eval::Measurement`] is the
//! one record of a measurement) and [`decompress`] writes the maps back as images.
//! [`batch`] runs a whole library of materials, sharded, resumable and cached (`ntc batch`).
//!
//! ```no_run
//! # fn main() -> anyhow::Result<()> {
//! let options = ntc_train::Options::default(); // profile 1.0, the default time budget, all cores
//! let compressed = ntc_train::compress("materials/Rock029".as_ref(), &options, |_event| {})?;
//! compressed.material.write_to_path("Rock029.ntc")?;
//! println!("{:.2} dB in {} bytes", compressed.quality.psnr, compressed.bytes);
//! # Ok(()) }
//! ```
//!
//! The forward pass ([`model::Model`]) computes what `ntc_format::ReferenceDecoder`
//! computes, with the same summation order, on the [`Kernel`] chosen at run time; tests
//! check it, and check every gradient against finite differences.
//!
//! Features: `baseline` (the BC1/BC3/BC4/BC5/BC7 baseline, [`baseline`], and KTX2/DDS files,
//! [`bcfile`]), `report` (the
//! rate-distortion report and its plot), `cli` (the `ntc` binary; on by default). With
//! `default-features = false` the library compiles none of their dependencies.
//!
//! The steps one by one, on a set made in memory:
//!
//! ```
//! use ntc_train::{load::{Mip, mip_chain}, profile::Shape, train};
//! # fn main() -> anyhow::Result<()> {
//! // A tiny 16x16 two-channel gradient, trained for a few steps.
//! let data: Vec<f32> = (0..16 * 16).flat_map(|i| [(i % 16) as f32 / 15.0, 0.5]).collect();
//! let channel = |i: u8| ntc_train::load::ChannelInfo {
//!     name: format!("c{i}"), semantic: ntc_format::Semantic::Other,
//!     color_space: ntc_format::ColorSpace::Linear, source: 0, component: i, derived: None,
//! };
//! let set = ntc_train::load::TextureSetData {
//!     width: 16, height: 16, channels: vec![channel(0), channel(1)], sources: vec![],
//!     mips: mip_chain(Mip { width: 16, height: 16, data }, 2),
//! };
//! let mut model = train::init_model(&set, &Shape::profile("0.5")?, 1);
//! let config = train::TrainConfig { steps: Some(5), batch: 256, threads: 1, ..Default::default() };
//! let report = train::train(&mut model, &set, &config, |_| {})?;
//! assert_eq!(report.steps, 5);
//! # Ok(()) }
//! ```

#![warn(missing_docs)]

#[cfg(feature = "baseline")]
pub mod baseline;
pub mod batch;
#[cfg(feature = "baseline")]
pub mod bcfile;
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
pub mod target;
pub mod train;

pub use compress::{
    ChosenShape, Compressed, Event, Options, PROFILE_RATE_TOLERANCE, RATE_TOLERANCE, compress,
    compress_set, compress_to_path,
};
pub use kernels::Kernel;
pub use model::material_from_model;

use ntc_format::Material;

/// Decodes every mip of `material` with the fast batched path on all threads of the
/// current rayon pool.
pub fn decode_all(material: &Material) -> Vec<Vec<f32>> {
    let model = model::Model::from_material(material);
    (0..model.mip_count).map(|m| model.decode_mip(m)).collect()
}
