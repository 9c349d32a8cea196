//! The one compression pipeline, shared by `ntc compress`, `ntc report` and any asset
//! pipeline that links the trainer: find and load a material's maps, lay out and train the
//! model, pack it as a `.ntc` material, and measure it against the loaded maps.

use std::path::Path;
use std::time::Instant;

use anyhow::{Context as _, Result, bail, ensure};

use super::options::Options;
use super::outcome::{Compressed, Event};
use super::run::train_and_pack;
use crate::io::absolute;
use crate::io::load::{self, TextureSetData};

/// Compresses the material folder or manifest `input`.
///
/// # Errors
/// Bad options, maps that cannot be found or loaded, or a training failure.
pub fn compress(
    input: &Path,
    options: &Options,
    mut progress: impl FnMut(Event<'_>),
) -> Result<Compressed> {
    options.check()?;
    let specs = load::discover(input, &options.load)?;
    let data = load_specs(&specs, options, &mut progress)?;
    compress_set(&data, options, progress)
}

/// [`compress`], then writes the material to `output` atomically. The output may not be
/// one of the inputs (checked before anything is loaded).
///
/// # Errors
/// As [`compress`]; an output that is an input; a failed write (nothing already at
/// `output` is lost).
pub fn compress_to_path(
    input: &Path,
    output: &Path,
    options: &Options,
    mut progress: impl FnMut(Event<'_>),
) -> Result<(Compressed, TextureSetData)> {
    options.check()?;
    let specs = load::discover(input, &options.load)?;
    let out = absolute(output);
    for spec in &specs {
        ensure!(
            absolute(&spec.path) != out,
            "the output {} is one of the input maps; choose another file name",
            output.display()
        );
    }
    if absolute(input) == out {
        bail!("the output {} is the input manifest", output.display());
    }
    let data = load_specs(&specs, options, &mut progress)?;
    let compressed = compress_set(&data, options, progress)?;
    compressed
        .material
        .write_to_path(output)
        .with_context(|| format!("cannot write {}", output.display()))?;
    Ok((compressed, data))
}

fn load_specs(
    specs: &[load::MapSpec],
    options: &Options,
    progress: &mut impl FnMut(Event<'_>),
) -> Result<TextureSetData> {
    let start = Instant::now();
    let data = load::load(specs, &options.load)?;
    progress(Event::Loaded {
        maps: specs.len(),
        data: &data,
        seconds: start.elapsed().as_secs_f64(),
    });
    Ok(data)
}

/// Trains, packs and measures a material for the loaded set `data`. Its metadata records
/// the encoder, profile, steps, batch, seed, threads, weight precision and PSNR. With a
/// quality target ([`Options::target`]), the smallest file that reaches it
/// ([`super::search`]: short trial runs, then one run at the predicted rate).
///
/// # Errors
/// Bad options or a training failure.
pub fn compress_set(
    data: &TextureSetData,
    options: &Options,
    mut progress: impl FnMut(Event<'_>),
) -> Result<Compressed> {
    options.check()?;
    match &options.target {
        Some(target) => super::search::compress_to_target(data, options, target, progress),
        None => {
            let chosen = options.choose_shape(data)?;
            progress(Event::Shape(&chosen));
            train_and_pack(data, options, &chosen.shape, |p| {
                progress(Event::Training(p))
            })
        }
    }
}
