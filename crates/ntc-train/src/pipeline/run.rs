//! One training run of a shape, from a fresh model or from one trained before, packed as
//! a `.ntc` material and measured: the step every compression, and every trial of a
//! quality target's search, is made of.

use std::time::{Duration, Instant};

use anyhow::Result;

use super::options::Options;
use super::outcome::Compressed;
use crate::eval;
use crate::io::load::TextureSetData;
use crate::model::{Model, Shape};
use crate::train::{self, Progress};

/// One training run of `shape`, packed and measured.
pub(crate) fn train_and_pack(
    data: &TextureSetData,
    options: &Options,
    shape: &Shape,
    progress: impl FnMut(&Progress),
) -> Result<Compressed> {
    let mut model = fresh_model(data, options, shape);
    fit_and_pack(data, options, &mut model, progress)
}

/// An untrained model of `shape` for `data`, as `options` start one (seed, addressing,
/// latent initialisation).
pub(crate) fn fresh_model(data: &TextureSetData, options: &Options, shape: &Shape) -> Model {
    let fit = data.network_view();
    let mut model = train::init_model(&fit, shape, options.train.seed);
    model.addressing = options.addressing;
    // A probe that fails fails the same way in the run itself, which reports it.
    let (from_data, _) =
        train::starts_from_data(&model, &fit, &options.train).unwrap_or((false, Duration::ZERO));
    if from_data {
        train::latents_from_data(&mut model, &fit);
    }
    model
}

/// Trains `model` as it is (fresh, or trained before: rate control continues a model
/// whose channels it changed), then packs and measures it.
pub(crate) fn fit_and_pack(
    data: &TextureSetData,
    options: &Options,
    model: &mut Model,
    progress: impl FnMut(&Progress),
) -> Result<Compressed> {
    let config = &options.train;
    let start = Instant::now();
    // The network's channels, copied once when some are derived (the calls below then
    // borrow it as it is).
    let fit = data.network_view();
    let training = train::train(model, &fit, config, progress)?;
    let metadata = options.metadata(training.steps);
    let mut material = crate::material_from_model(model, data, metadata);
    // The shape was checked before training; this also covers the level count.
    ntc_format::check_gpu_limits(&material)?;
    let seconds = start.elapsed().as_secs_f64();
    let decoded = rayon::ThreadPoolBuilder::new()
        .num_threads(config.threads)
        .build()?
        .install(|| crate::decode(&material, crate::Mips::All).mips);
    let quality = eval::quality(data, &decoded);
    material
        .metadata
        .push(("psnr".to_string(), format!("{:.3}", quality.psnr)));
    let bytes = material.to_bytes()?.len() as u64;
    Ok(Compressed {
        material,
        bytes,
        quality,
        training,
        seconds,
        trials: Vec::new(),
    })
}
