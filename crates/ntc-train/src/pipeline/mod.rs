//! The compression pipeline that `ntc compress`, `ntc report`, `ntc batch` and any asset
//! pipeline call: [`compress`] (a folder or manifest), [`compress_to_path`] (and write the
//! file), [`compress_set`] (an already loaded set).
//!
//! - `options`: [`Options`], everything that decides what a compression makes;
//! - [`profile`]: the reference profiles a shape is fitted from, and the manual-shape
//!   options;
//! - `rate`: every rate fit ([`Rates`]: the exact rate of a shape's or a layout's file, and
//!   the shape fitted to a rate);
//! - `run`: one training run, packed and measured;
//! - `target` and [`search`]: a quality target, and the rate search that finds the
//!   smallest file that reaches it;
//! - `outcome`: what a compression reports ([`Event`], [`Compressed`], [`Trial`]).

mod compress;
mod options;
mod outcome;
pub mod profile;
mod rate;
pub(crate) mod run;
pub mod search;
mod target;

pub use compress::{compress, compress_set, compress_to_path};
pub use options::{ENCODER, Options, time_budget};
pub use outcome::{ChosenShape, Compressed, Event, Trial};
pub use rate::{Fitted, PROFILE_RATE_TOLERANCE, RATE_TOLERANCE, Rates};
pub use target::QualityTarget;
