//! What a compression reports: the shape it chose ([`ChosenShape`]), its progress
//! ([`Event`]), a quality target's trials ([`Trial`]) and the result ([`Compressed`]).

use ntc_format::Material;

use crate::eval::{self, Codec, Measurement, Quality};
use crate::io::load::TextureSetData;
use crate::model::Shape;
use crate::train::{Progress, TrainReport};

/// The shape [`super::compress_set`] trains for a set, and how it came about.
#[derive(Clone, Debug, PartialEq)]
pub struct ChosenShape {
    /// The shape.
    pub shape: Shape,
    /// The rate of the file it makes, in BPPC (exact but for the few bytes of metadata
    /// values not known before training).
    pub bppc: f64,
    /// The rate aimed at, when the shape was fitted to one.
    pub target: Option<f64>,
    /// Why the shape was not fitted to a rate, when it was not.
    pub note: Option<String>,
}

/// One run made to find the rate.
#[derive(Clone, Debug, PartialEq)]
pub struct Trial {
    /// The rate of its file, BPPC.
    pub bppc: f64,
    /// Its length, as a share of a full run.
    pub length: f64,
    /// Whether it continued the previous trial's model (with channels taken out or added)
    /// rather than starting afresh.
    pub continued: bool,
    /// Latent channels per G0 and G1 cell.
    pub channels: (u32, u32),
    /// The cells across and down of level 0's G0 and G1 (smaller than the profile's layout
    /// after a move that resized one, [`crate::model::Model::resize_grid`]).
    pub level0: [(u32, u32); 2],
    /// Its pooled PSNR, dB.
    pub psnr: f64,
    /// Its worst shortfall over the targets, dB (positive: every target reached).
    pub margin: f64,
    /// Its wall time, seconds.
    pub seconds: f64,
    /// Whether its file is the result.
    pub chosen: bool,
}

/// What [`super::compress`] reports while it works (more kinds may come: match with a `_` arm).
#[derive(Clone, Copy, Debug)]
#[non_exhaustive]
pub enum Event<'a> {
    /// The maps are loaded: `maps` files, in `seconds`.
    Loaded {
        /// Files read.
        maps: usize,
        /// The loaded set.
        data: &'a TextureSetData,
        /// Time the loading took.
        seconds: f64,
    },
    /// The shape to train is chosen (after loading, before training).
    Shape(&'a ChosenShape),
    /// A quality target's trial run finished (the last one is the file's).
    Trial(&'a Trial),
    /// A training step finished (a few times a second at most is what a reporter shows).
    Training(&'a Progress),
}

/// A compressed material with what it took and how good it is.
#[derive(Clone, Debug)]
pub struct Compressed {
    /// The material, ready to write ([`Material::write_to_path`] writes it atomically).
    pub material: Material,
    /// Its encoded size in bytes.
    pub bytes: u64,
    /// Its quality against the loaded maps (also stored in its metadata as `psnr`).
    pub quality: Quality,
    /// The training run.
    pub training: TrainReport,
    /// Wall time of training and packing (with a quality target: of every trial).
    pub seconds: f64,
    /// With a quality target: every run made to find the rate, the last one this file.
    pub trials: Vec<Trial>,
}

impl Compressed {
    /// The measurement record of this material against `data`, the set it was made from.
    pub fn measurement(&self, set: impl Into<String>, data: &TextureSetData) -> Measurement {
        let codec = Codec::Ntc {
            profile: eval::profile_of(&self.material),
        };
        let mut m = Measurement::new(set, codec, data, self.bytes, &self.quality);
        m.set_rates(self.bytes, self.material.resident_len());
        m.seconds = Some(self.seconds);
        m.steps = Some(self.training.steps);
        m
    }
}
