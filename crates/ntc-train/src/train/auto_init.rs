//! [`LatentInit::Auto`]'s choice: whether a run starts its latents from the data, decided
//! by the texel-samples the run will give each first-level latent value.

use std::time::{Duration, Instant};

use anyhow::Result;

use super::config::{LatentInit, TrainConfig, level_latent_interval};
use super::trainer::train;
use crate::io::load::TextureSetData;
use crate::model::Model;

/// [`LatentInit::Auto`] starts the latents from the data in a run that gives each latent
/// value of the first level fewer texel-samples than this (the mean batch times the steps,
/// over the level's G0 and G1 values): the head start gained below it and tied or lost
/// above (`docs/results/experiments/2026-12-25-latent-init-auto.md`).
pub const PCA_SAMPLES_PER_VALUE: f64 = 14.0;

/// The least steps [`starts_from_data`]'s probe times (after as many untimed).
const PROBE_STEPS: u32 = 32;

/// Whether [`LatentInit::Auto`] starts `model` (untrained, `data` its network's channels)
/// from the data for a run of `config`: whether the run's texel-samples per first-level
/// latent value are under [`PCA_SAMPLES_PER_VALUE`]. A step run knows its steps; a
/// budgeted run's are its budget at the step rate of a probe, a few steps of a copy of the
/// model timed after its first latent updates (a fraction of a second; the probe is
/// discarded). Also returns the time the probe took. An explicit `Uniform` or `Pca` is
/// taken as it is.
///
/// # Errors
/// The probe's (the same as the run's: a configuration [`train`] refuses).
pub fn starts_from_data(
    model: &Model,
    data: &TextureSetData,
    config: &TrainConfig,
) -> Result<(bool, Duration)> {
    match config.latent_init {
        LatentInit::Uniform => return Ok((false, Duration::ZERO)),
        LatentInit::Pca => return Ok((true, Duration::ZERO)),
        LatentInit::Auto => {}
    }
    let Some(first) = model.levels.first() else {
        return Ok((false, Duration::ZERO));
    };
    let values = first.latent_count().max(1) as f64;
    let start = Instant::now();
    let (steps, probe_time) = match config.budget(model.width, model.height) {
        None => (f64::from(config.steps.unwrap_or(0)), Duration::ZERO),
        Some(budget) => {
            // Whole latent intervals of the first level, at least 32 steps, then as many
            // again timed (a hiccup in a few steps would miscount a short run), at the
            // run's mean batch.
            let interval = level_latent_interval(config, values as usize);
            let half = interval * PROBE_STEPS.div_ceil(interval).max(2);
            let probe_config = TrainConfig {
                steps: Some(2 * half),
                time_budget: None,
                batch_growth: 1.0,
                error_sampling: 0.0,
                int8: false,
                latent_init: LatentInit::Uniform,
                ..config.clone()
            };
            let mut probe = model.clone();
            let mut at_half = Duration::ZERO;
            let report = train(&mut probe, data, &probe_config, |p| {
                if p.step == half {
                    at_half = p.elapsed;
                }
            })?;
            let per_step = (report.elapsed.saturating_sub(at_half)).as_secs_f64() / f64::from(half);
            let by_time = budget.as_secs_f64() / per_step.max(1e-9);
            let steps = config
                .steps
                .map_or(by_time, |cap| by_time.min(f64::from(cap)));
            (steps, start.elapsed())
        }
    };
    let samples = steps * config.batch as f64 / values;
    Ok((samples < PCA_SAMPLES_PER_VALUE, probe_time))
}
