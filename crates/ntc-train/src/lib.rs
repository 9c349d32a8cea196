//! The pure-Rust CPU trainer for neural texture compression (and, with the `cli` feature,
//! the `ntc` command-line tool).
//!
//! The crate by role:
//!
//! - [`pipeline`]: [`compress`], the one pipeline that `ntc compress`, `ntc report`,
//!   `ntc batch` and any asset pipeline call, with its [`Options`], the reference
//!   [`profile`](pipeline::profile)s, every rate fit ([`pipeline::Rates`]) and the rate
//!   search for a quality target ([`pipeline::search`]);
//! - [`io`]: the maps a material is made from ([`io::load`]: folders, manifests, the mip
//!   chain), the images a material is written back as ([`io::decompress`]), a file's
//!   description ([`io::info`]);
//! - [`train`]: the training loop ([`train::train`]: LOD sampling, simulated quantization,
//!   Adam, cosine annealing, a straight-through tail on rounded latents) and how a model
//!   starts ([`train::init_model`]);
//! - [`model`]: the trainable model ([`model::Model`]: latent grids and the MLP), its
//!   forward and backward passes, its [`model::Shape`], the packing as an
//!   `ntc_format::Material` ([`material_from_model`]) and the one CPU decode entry point
//!   ([`decode`]);
//! - [`kernels`]: the products, per instruction set ([`Kernel`]);
//! - [`eval`]: the quality definitions and the one record of a measurement
//!   ([`eval::Measurement`]);
//! - [`tools`]: the tooling, each behind its feature: `baseline` (the BC1/BC3/BC4/BC5/BC7
//!   baseline, and the KTX2/DDS files it writes), `report` (the rate-distortion report and its
//!   plot), `batch` (a whole library of materials, sharded, resumable and cached), `bench`
//!   (training throughput against the peak of the unit); `cli` (the `ntc` binary, all of
//!   them; on by default). With `default-features = false` the library compiles none of
//!   their dependencies.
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
//! The steps one by one, on a set made in memory:
//!
//! ```
//! use ntc_train::io::load::{ChannelInfo, Mip, TextureSetData, mip_chain};
//! use ntc_train::{model::Shape, train};
//! # fn main() -> anyhow::Result<()> {
//! // A tiny 16x16 two-channel gradient, trained for a few steps.
//! let data: Vec<f32> = (0..16 * 16).flat_map(|i| [(i % 16) as f32 / 15.0, 0.5]).collect();
//! let channel = |i: u8| ChannelInfo {
//!     name: format!("c{i}"), semantic: ntc_format::Semantic::Other,
//!     color_space: ntc_format::ColorSpace::Linear, source: 0, component: i, derived: None,
//! };
//! let set = TextureSetData {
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

#[macro_use]
pub mod kernels;
pub mod eval;
pub mod io;
mod mem;
pub mod model;
pub mod pipeline;
pub mod rng;
pub mod tools;
pub mod train;

pub use kernels::Kernel;
pub use model::decode::{Decoded, Mips, decode};
pub use model::material_from_model;
pub use pipeline::{
    ChosenShape, Compressed, Event, Options, QualityTarget, Trial, compress, compress_set,
    compress_to_path,
};
