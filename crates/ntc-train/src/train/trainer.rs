//! The training loop as a [`Trainer`] that owns its state: each step draws a mip and its
//! texels, runs the workers' passes in parallel, and takes the network's Adam step and, per
//! level interval, the latents'; the run's phases (the straight-through tail, the finetune,
//! int8 training) start as the schedule reaches them.

use std::time::{Duration, Instant};

use anyhow::{Result, ensure};
use rayon::prelude::*;

use super::adam::{Adam, adam_update};
use super::config::{TrainConfig, batch_at};
use super::importance::{self, ErrorMap};
use super::int8::{INT8_FRACTION, int8_input_scales, int8_start};
use super::latents::LatentUpdates;
use super::sampling::sample_mip;
use super::schedule::{Schedule, tail_start};
use super::worker::{StepJob, Worker};
use crate::io::load::TextureSetData;
use crate::model::{Model, TileWork};

/// What the progress callback sees.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    /// Steps done.
    pub step: u32,
    /// Steps planned: with a time budget, an estimate from the steps so far.
    pub steps: u32,
    /// Fraction of the run done, 0 to 1 (of the steps, or of the time budget).
    pub done: f32,
    /// Smoothed training MSE over recent steps.
    pub loss: f64,
    /// `10 log10(1 / loss)`: a rough PSNR estimate (noisy or rounded latents, sampled mips).
    pub psnr_estimate: f64,
    /// Time since training started.
    pub elapsed: Duration,
    /// True once the latents are read rounded, as the file stores them (the
    /// straight-through tail, then any finetune).
    pub rounded: bool,
}

/// The result of a training run.
#[derive(Clone, Debug)]
pub struct TrainReport {
    /// Steps done.
    pub steps: u32,
    /// Texel-samples processed.
    pub texel_samples: u64,
    /// Wall time of the loop.
    pub elapsed: Duration,
    /// Last smoothed loss.
    pub loss: f64,
}

/// Trains `model` on `data`. `progress` is called after every step.
///
/// # Errors
/// A model that does not fit the data, a configuration [`TrainConfig::check`] refuses, or
/// a thread pool that cannot start.
pub fn train(
    model: &mut Model,
    data: &TextureSetData,
    config: &TrainConfig,
    mut progress: impl FnMut(&Progress),
) -> Result<TrainReport> {
    // Derived channels are the decoder's: the network is fitted to the others.
    let data = &*data.network_view();
    ensure!(
        model.channels() == data.channel_count(),
        "model has {} outputs, the texture set {} network channels",
        model.channels(),
        data.channel_count()
    );
    config.check()?;
    let threads = config.threads.max(1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    let mut trainer = Trainer::new(model, data, config, &pool);
    while !trainer.schedule.done(trainer.step, trainer.elapsed) {
        trainer.step();
        progress(&trainer.progress());
    }
    Ok(trainer.finish())
}

/// One run's state.
struct Trainer<'a> {
    model: &'a mut Model,
    data: &'a TextureSetData,
    config: &'a TrainConfig,
    pool: &'a rayon::ThreadPool,
    workers: Vec<Worker>,
    /// Per layer, the weights' and the biases' Adam state.
    adam_w: Vec<Adam>,
    adam_b: Vec<Adam>,
    latents: LatentUpdates,
    schedule: Schedule,
    start: Instant,
    /// Whether the latents are rounded and frozen (the finetune).
    frozen: bool,
    /// Whether the forward pass simulates int8.
    simulating: bool,
    /// Where error-driven sampling draws, and how many times it was measured.
    errors: Option<ErrorMap>,
    refreshes: u32,
    smoothed: f64,
    texel_samples: u64,
    step: u32,
    elapsed: Duration,
}

impl<'a> Trainer<'a> {
    fn new(
        model: &'a mut Model,
        data: &'a TextureSetData,
        config: &'a TrainConfig,
        pool: &'a rayon::ThreadPool,
    ) -> Trainer<'a> {
        let workers = (0..config.threads.max(1))
            .map(|_| Worker::new(model))
            .collect();
        let adam_w = model.layers.iter().map(|l| Adam::new(l.w.len())).collect();
        let adam_b = model.layers.iter().map(|l| Adam::new(l.b.len())).collect();
        let latents = LatentUpdates::new(model, config);
        let start = Instant::now();
        let schedule = Schedule::of(config, model.width, model.height);
        Trainer {
            model,
            data,
            config,
            pool,
            workers,
            adam_w,
            adam_b,
            latents,
            schedule,
            start,
            frozen: false,
            simulating: false,
            errors: None,
            refreshes: 0,
            smoothed: f64::NAN,
            texel_samples: 0,
            step: 0,
            elapsed: Duration::ZERO,
        }
    }

    /// One optimiser step.
    fn step(&mut self) {
        self.enter_phases();
        let fraction = self.schedule.fraction(self.step, self.elapsed);
        self.refresh_errors(fraction);
        let config = self.config;
        let anneal = 0.5 * (1.0 + (std::f32::consts::PI * fraction).cos());
        let mip = sample_mip(
            config.seed,
            self.step,
            self.model.mip_count,
            config.uniform_lod_fraction,
        );
        let (sse, batch) = self.passes(mip, fraction);
        self.texel_samples += batch as u64;
        self.update_network(config.lr_network * anneal);
        // Latents of the level this step used: reduce, Adam, clamp to the quantization range.
        if !self.frozen {
            let j = self.model.level_of(mip);
            let lr = config.lr_latents * anneal * config.latent_lr_level_ratio.powi(j as i32);
            let (model, workers) = (&mut *self.model, &mut self.workers);
            self.latents.after_step(model, j, lr, workers, self.pool);
        }
        let mse = sse / (batch * self.model.channels()) as f64;
        self.smoothed = if self.smoothed.is_nan() {
            mse
        } else {
            0.95 * self.smoothed + 0.05 * mse
        };
        self.step += 1;
        self.elapsed = self.start.elapsed();
    }

    /// Starts the phases the schedule has reached: the finetune on rounded, frozen latents;
    /// the straight-through tail (latent reads rounded); int8 training.
    fn enter_phases(&mut self) {
        let (config, schedule) = (self.config, self.schedule);
        let (step, elapsed) = (self.step, self.elapsed);
        let finetune = config.finetune_fraction;
        if !self.frozen && schedule.in_tail(step, elapsed, finetune, |n| tail_start(n, finetune)) {
            self.latents.finish(self.model);
            self.model.quantize_latents();
            self.frozen = true;
        }
        // The straight-through tail: from here the latents train on rounded reads.
        let rounded = config.straight_through_fraction + finetune;
        if config.straight_through_fraction > 0.0
            && !self.frozen
            && !self.model.rounded_reads
            && schedule.in_tail(step, elapsed, rounded, |n| tail_start(n, rounded))
        {
            self.model.rounded_reads = true;
        }
        if config.int8
            && !self.simulating
            && schedule.in_tail(step, elapsed, INT8_FRACTION, int8_start)
        {
            let scales = int8_input_scales(self.model, config.seed);
            self.model.simulate_int8(&scales);
            self.simulating = true;
        }
    }

    /// With error-driven sampling, measures the error map again at each of its
    /// [`importance::REFRESHES`] points of the run.
    fn refresh_errors(&mut self, fraction: f32) {
        let config = self.config;
        if config.error_sampling > 0.0
            && self.refreshes < importance::REFRESHES
            && fraction >= (self.refreshes + 1) as f32 / importance::REFRESHES as f32
        {
            self.refreshes += 1;
            let mut works: Vec<&mut TileWork> =
                self.workers.iter_mut().map(|w| &mut w.work).collect();
            let (model, data, refreshes) = (&*self.model, self.data, self.refreshes);
            self.errors = Some(self.pool.install(|| {
                ErrorMap::measure(
                    model,
                    data,
                    config.error_sampling,
                    config.seed,
                    refreshes,
                    &mut works,
                )
            }));
        }
    }

    /// The workers' passes over this step's batch of `mip`, in parallel: the summed squared
    /// error (in worker order) and the batch.
    fn passes(&mut self, mip: u32, fraction: f32) -> (f64, usize) {
        let config = self.config;
        let model = &*self.model;
        let (w, h) = model.mip_size(mip);
        let grown = batch_at(config.batch, config.batch_growth, fraction);
        let batch = grown.min((w as usize * h as usize).max(crate::model::TILE));
        let per_worker = batch.div_ceil(self.workers.len());
        let job = StepJob {
            seed: config.seed,
            step: self.step,
            mip,
            size: (w, h),
            target: &self.data.mips[mip as usize],
            errors: self.errors.as_ref(),
            train_latents: !self.frozen,
            loss_scale: 1.0 / (batch * model.channels()) as f32,
        };
        let workers = &mut self.workers;
        let sse: f64 = self
            .pool
            .install(|| {
                workers
                    .par_iter_mut()
                    .enumerate()
                    .map(|(k, worker)| {
                        let begin = (k * per_worker).min(batch);
                        let end = ((k + 1) * per_worker).min(batch);
                        worker.run(model, &job, begin..end)
                    })
                    .collect::<Vec<f64>>()
            })
            .into_iter()
            .sum();
        (sse, batch)
    }

    /// The network's step: the workers' gradients summed in order (and cleared), then Adam
    /// at rate `lr`.
    fn update_network(&mut self, lr: f32) {
        let model = &mut *self.model;
        for l in 0..model.layers.len() {
            let (first, rest) = self.workers.split_at_mut(1);
            let g = &mut first[0].grads;
            for other in rest.iter_mut() {
                for (a, b) in g.w[l].iter_mut().zip(other.grads.w[l].iter_mut()) {
                    *a += *b;
                    *b = 0.0;
                }
                for (a, b) in g.b[l].iter_mut().zip(other.grads.b[l].iter_mut()) {
                    *a += *b;
                    *b = 0.0;
                }
            }
            let layer = &mut model.layers[l];
            let (c1, c2) = self.adam_w[l].advance();
            let Adam { m, v, .. } = &mut self.adam_w[l];
            adam_update(&mut layer.w, &g.w[l], m, v, lr, c1, c2);
            let (c1, c2) = self.adam_b[l].advance();
            let Adam { m, v, .. } = &mut self.adam_b[l];
            adam_update(&mut layer.b, &g.b[l], m, v, lr, c1, c2);
            g.w[l].fill(0.0);
            g.b[l].fill(0.0);
        }
        model.sync_transposed();
    }

    /// What the progress callback sees after the latest step.
    fn progress(&self) -> Progress {
        let (step, elapsed) = (self.step, self.elapsed);
        Progress {
            step,
            steps: self.schedule.planned(step, elapsed),
            done: self.schedule.fraction(step, elapsed),
            loss: self.smoothed,
            psnr_estimate: 10.0 * (1.0 / self.smoothed).log10(),
            elapsed,
            rounded: self.frozen || self.model.rounded_reads,
        }
    }

    /// Ends the run: the latents rounded to their codes (unless the finetune did it), and
    /// int8 applied to a run too short to have trained for it.
    fn finish(mut self) -> TrainReport {
        if !self.frozen {
            self.latents.finish(self.model);
            self.model.quantize_latents();
        }
        // The rounding is over: the latents now hold their codes, and a later run (rate
        // control's continued runs) starts on noisy reads again.
        self.model.rounded_reads = false;
        if self.config.int8 && !self.simulating {
            // No step trained for int8 (a run too short): int8 after training, unadapted.
            let scales = int8_input_scales(self.model, self.config.seed);
            self.model.simulate_int8(&scales);
        }
        TrainReport {
            steps: self.step,
            texel_samples: self.texel_samples,
            elapsed: self.start.elapsed(),
            loss: self.smoothed,
        }
    }
}
