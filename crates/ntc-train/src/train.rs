//! The training loop: LOD sampling, simulated quantization, Adam with cosine annealing,
//! the straight-through tail on rounded latents, the final rounding and the optional
//! network-only finetune (`docs/MODEL.md`, paper §4.2, §5.1).

use std::time::{Duration, Instant};

use anyhow::{Result, ensure};
use rayon::prelude::*;

use crate::kernels::Kernel;
use crate::load::TextureSetData;
use crate::model::{Grads, LatentGrad, LatentGrid, LossWeights, Model, ModelLevel, TileWork};
use crate::profile::{Shape, level_layout};
use crate::rng::Rng;

mod importance;
mod init;
mod sparse;

pub use init::latents_from_data;

/// How the latents start.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[non_exhaustive]
pub enum LatentInit {
    /// [`Self::Pca`] for a run short for its grids, [`Self::Uniform`] otherwise
    /// ([`starts_from_data`]): the head start paid in runs whose first-level latents each
    /// get few texel-samples (+0.3 to +0.5 dB at 3 to 10 samples a value) and tied or lost
    /// in longer ones (`docs/TRAINING.md`, "Latents initialised from the data").
    #[default]
    Auto,
    /// Uniform noise in +-0.1 ([`init_model`]).
    Uniform,
    /// The principal components of the texels each cell covers ([`latents_from_data`]).
    Pca,
}

/// Settings of one training run.
#[derive(Clone, Debug)]
pub struct TrainConfig {
    /// Most optimiser steps (the last `straight_through_fraction` of the run on rounded
    /// latents). `None`: as many as [`TrainConfig::time_budget`] allows.
    pub steps: Option<u32>,
    /// Texels per step, on average over the run (see [`TrainConfig::batch_growth`]).
    pub batch: usize,
    /// How many times larger the last step's batch is than the first's: the batch grows
    /// linearly over the run (by the schedule's fraction) from `2 / (1 + g)` to
    /// `2 g / (1 + g)` of `batch`, so the run draws as many texels as at a constant `batch`
    /// and its steps cost as much on average (1: constant). 3 measured best
    /// (`docs/TRAINING.md`, "Defaults, by measurement"): the late, low-rate steps average
    /// more texels, which is what an annealed rate wants.
    pub batch_growth: f32,
    /// Seed of every random draw.
    pub seed: u64,
    /// Worker threads (the result depends on it: each thread sums its own share).
    pub threads: usize,
    /// Adam learning rate of the latents.
    pub lr_latents: f32,
    /// Adam learning rate of the network.
    pub lr_network: f32,
    /// Share of steps, at the end, that train the network alone on the rounded, frozen
    /// latents. 0 by default: the straight-through tail does its work and more
    /// (`docs/TRAINING.md`, "Rounded reads at the end").
    pub finetune_fraction: f32,
    /// Share of steps, before the finetune, whose latent reads are rounded to their codes
    /// instead of noisy (simulated quantization), the gradient passing straight through the
    /// rounding: network and latents train together on the values the file will store, and
    /// a latent moves to another code when its gradient carries it over a rounding
    /// boundary. 0.15 measured best at equal wall time (`docs/TRAINING.md`, "Rounded reads
    /// at the end").
    pub straight_through_fraction: f32,
    /// Share of steps whose mip is drawn uniformly instead of by area.
    pub uniform_lod_fraction: f32,
    /// A level's latents take one Adam step per this many of its training steps (or more,
    /// on grids large for the batch: [`Self::latent_values_per_texel`]), on the sum of
    /// their gradients (1: every step). The update passes over the level's whole
    /// grids, so it is the one part of a step whose cost grows with the texture rather than
    /// the batch; spacing it out amortises it over more texel-samples. 4 measured best at
    /// equal wall time (`docs/TRAINING.md`, "The fused training step").
    pub latent_interval: u32,
    /// Spaces a level's latent updates out further where its grids are large for the batch:
    /// to one per `values / (batch x this)` of the level's steps (`values`: the level's G0
    /// and G1 latents together), where that is more than [`Self::latent_interval`]; 0:
    /// `latent_interval` alone. The dense pass costs about a step's worth of work per 1,100
    /// latent values per texel of the batch on this project's machine, so 150 holds it near
    /// an eighth of the run. It changes nothing on the 1024^2 shared sets at the default
    /// batch (every level under 4.5 x 150 values per texel) and gives the 2048^2 sets'
    /// first level 9 (profile 1.0) to 16 (2.25): +0.5 to +1.3 dB at equal wall time
    /// ([`level_latent_interval`], `docs/TRAINING.md`, "The latent pass on large grids").
    pub latent_values_per_texel: u32,
    /// The latents' Adam step visits only the cells the batch touched, catching the others
    /// up when next touched (`train/sparse.rs`: the dense pass's update, without the pass
    /// over the whole grid), on the grids large enough for it to pay (at most a quarter of
    /// their cells touched between updates; the others keep the dense pass). Off by
    /// default: it costs about what the dense pass does on this project's machine, and a
    /// skipped cell is read before it is caught up, which lost at equal wall time
    /// (`docs/TRAINING.md`, "A sparse latent update, tried").
    pub sparse_latents: bool,
    /// Train for this long. The schedule runs on the budget's clock: the learning rates'
    /// cosine decay, the straight-through tail, the finetune and int8 training follow the
    /// fraction of the budget spent (or of `steps`, when given, whichever is further), so a
    /// run of any length gets the whole schedule and ends on time, however unequal its steps
    /// are. `None` with `steps`: exactly `steps` steps, a function of the seed, the thread
    /// count and the kernel alone; `None` without `steps`: [`default_time_budget`] for the
    /// set's size.
    pub time_budget: Option<Duration>,
    /// Train for int8 weights: the last 20% of the run (the finetune included) is
    /// quantization-aware, with every layer's inputs and weights rounded to int8 in the
    /// forward pass ([`crate::model::Quant::Simulated`]), and the model exports as an int8
    /// network.
    pub int8: bool,
    /// How `compress` starts the latents (applied after [`init_model`]).
    pub latent_init: LatentInit,
    /// Share (0 to 0.9) of each step's texels drawn where the model's error is, measured
    /// now and then on tiles of each mip; every texel's loss is weighted so that the run
    /// still minimises the plain mean squared error (`train/importance.rs`). 0: uniform.
    pub error_sampling: f32,
    /// Level `j`'s latents learn at `lr_latents` times this to the power `j` (level 0 the
    /// finest; 1: one rate for all). 0.5 measured best at equal steps (`docs/TRAINING.md`,
    /// "Defaults, by measurement"): the coarse levels, whose cells each cover many texels,
    /// want smaller steps than the fine ones.
    pub latent_lr_level_ratio: f32,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            steps: None,
            batch: 8192,
            batch_growth: 3.0,
            seed: 0,
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
            lr_latents: 0.12,
            lr_network: 0.005,
            finetune_fraction: 0.0,
            straight_through_fraction: 0.15,
            uniform_lod_fraction: 0.05,
            latent_interval: 4,
            latent_values_per_texel: LATENT_VALUES_PER_TEXEL,
            sparse_latents: false,
            time_budget: None,
            int8: false,
            latent_init: LatentInit::Auto,
            error_sampling: 0.0,
            latent_lr_level_ratio: 0.5,
        }
    }
}

/// [`TrainConfig::latent_values_per_texel`]'s default.
pub const LATENT_VALUES_PER_TEXEL: u32 = 150;

/// The most steps [`TrainConfig::latent_values_per_texel`] spaces a level's latent updates
/// to (a tiny batch on a large set would otherwise leave its latents still for thousands of
/// steps).
pub const MAX_LATENT_SPACING: u32 = 64;

/// The steps of a level between its latent updates, for a level of `values` latents (G0
/// and G1 together): [`TrainConfig::latent_interval`], or more where the level's grids are
/// large for the batch ([`TrainConfig::latent_values_per_texel`], at most
/// [`MAX_LATENT_SPACING`] by that rule).
pub fn level_latent_interval(config: &TrainConfig, values: usize) -> u32 {
    let per_texel = config.latent_values_per_texel;
    if per_texel == 0 {
        return config.latent_interval;
    }
    let spaced = (values as f64 / (config.batch.max(1) as f64 * f64::from(per_texel))).round();
    config
        .latent_interval
        .max(spaced.min(f64::from(MAX_LATENT_SPACING)) as u32)
}

/// [`LatentInit::Auto`] starts the latents from the data in a run that gives each latent
/// value of the first level fewer texel-samples than this (the mean batch times the steps,
/// over the level's G0 and G1 values): measured, the head start gained at 3 to 10 and tied
/// or lost from 18 (`docs/TRAINING.md`, "Latents initialised from the data").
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

/// The batch of a step `fraction` of the way through a run of mean batch `batch` growing
/// `growth` times ([`TrainConfig::batch_growth`]), at least one texel.
pub fn batch_at(batch: usize, growth: f32, fraction: f32) -> usize {
    if growth == 1.0 {
        return batch;
    }
    let start = 2.0 / (1.0 + growth);
    let b = batch as f32 * start * (1.0 + (growth - 1.0) * fraction.clamp(0.0, 1.0));
    (b.round() as usize).max(1)
}

/// The training time of a run given neither steps nor a budget: 5 minutes for a 1024^2
/// set (about the best quality 2 cores reach in that time, `docs/TRAINING.md`), in
/// proportion to mip 0's texel count below that (at least 30 s), and 5 minutes for larger
/// sets too.
pub fn default_time_budget(width: u32, height: u32) -> Duration {
    const FULL: f64 = 300.0;
    let share = f64::from(width) * f64::from(height) / (1024.0 * 1024.0);
    Duration::from_secs_f64(FULL * share.clamp(0.1, 1.0))
}

impl TrainConfig {
    /// The time budget a run of this configuration trains for on a `width x height` set:
    /// its own, or [`default_time_budget`] when it gives neither a budget nor steps; `None`
    /// for a step run (steps alone).
    pub fn budget(&self, width: u32, height: u32) -> Option<Duration> {
        match (self.steps, self.time_budget) {
            (Some(_), None) => None,
            (_, budget) => Some(budget.unwrap_or_else(|| default_time_budget(width, height))),
        }
    }
}

/// How far a run is: by steps alone (a step run, deterministic), or by the clock of a
/// time budget with an optional cap on steps.
#[derive(Clone, Copy, Debug)]
enum Schedule {
    Steps(u32),
    Budget { budget: Duration, cap: Option<u32> },
}

impl Schedule {
    fn of(config: &TrainConfig, width: u32, height: u32) -> Schedule {
        match (config.budget(width, height), config.steps) {
            (Some(budget), cap) => Schedule::Budget { budget, cap },
            (None, steps) => Schedule::Steps(steps.expect("a run without a budget has steps")),
        }
    }

    /// Fraction of the run done after `step` steps and `elapsed`.
    fn fraction(self, step: u32, elapsed: Duration) -> f32 {
        match self {
            Schedule::Steps(steps) => step as f32 / steps as f32,
            Schedule::Budget { budget, cap } => {
                let by_time = (elapsed.as_secs_f64() / budget.as_secs_f64()) as f32;
                let by_steps = cap.map_or(0.0, |n| step as f32 / n as f32);
                by_time.max(by_steps).min(1.0)
            }
        }
    }

    fn done(self, step: u32, elapsed: Duration) -> bool {
        match self {
            Schedule::Steps(steps) => step >= steps,
            Schedule::Budget { .. } => self.fraction(step, elapsed) >= 1.0,
        }
    }

    /// Whether the run has reached the share `tail` of its end (the finetune, int8
    /// training); a step run, at the step `start_of(steps)`.
    fn in_tail(
        self,
        step: u32,
        elapsed: Duration,
        tail: f32,
        start_of: impl Fn(u32) -> u32,
    ) -> bool {
        match self {
            Schedule::Steps(steps) => step >= start_of(steps),
            Schedule::Budget { .. } => self.fraction(step, elapsed) >= 1.0 - tail,
        }
    }

    /// The steps the run will take, as far as can be told after `step` steps.
    fn planned(self, step: u32, elapsed: Duration) -> u32 {
        match self {
            Schedule::Steps(steps) => steps,
            Schedule::Budget { cap, .. } => {
                let f = self.fraction(step, elapsed);
                let estimate = if f > 0.0 {
                    (step as f32 / f).ceil() as u32
                } else {
                    step + 1
                };
                estimate.max(step).min(cap.unwrap_or(u32::MAX))
            }
        }
    }
}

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

/// Adam state for one parameter vector.
#[derive(Clone, Debug, Default)]
struct Adam {
    m: Vec<f32>,
    v: Vec<f32>,
    t: u32,
}

const BETA1: f32 = 0.9;
const BETA2: f32 = 0.999;
const EPS: f32 = 1e-8;

impl Adam {
    fn new(len: usize) -> Adam {
        Adam {
            m: vec![0.0; len],
            v: vec![0.0; len],
            t: 0,
        }
    }

    /// Bias-corrected step factors for the next update.
    fn advance(&mut self) -> (f32, f32) {
        self.t += 1;
        (
            1.0 / (1.0 - BETA1.powi(self.t as i32)),
            1.0 / (1.0 - BETA2.powi(self.t as i32)),
        )
    }
}

#[inline(always)]
fn adam_update(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], lr: f32, c1: f32, c2: f32) {
    for (((p, &g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
        *m = BETA1 * *m + (1.0 - BETA1) * g;
        *v = BETA2 * *v + (1.0 - BETA2) * g * g;
        *p -= lr * (*m * c1) / ((*v * c2).sqrt() + EPS);
    }
}

/// A fresh model of `shape` for `data`, initialised from `seed`: latents uniform in
/// `±1/4 Q`-ish small values, PyTorch-style network weights, and output biases at each
/// channel's mean so training starts from the average material. Its outputs are the set's
/// network channels (derived channels are not trained).
pub fn init_model(data: &TextureSetData, shape: &Shape, seed: u64) -> Model {
    let data = &*data.network_view();
    let mip_count = data.mips.len() as u32;
    let mut rng = Rng::stream(seed, 0x1417, 0);
    let init = 0.1f32;
    let levels = level_layout(data.width, data.height, mip_count, shape.g0_shift)
        .into_iter()
        .map(|l| {
            let mut grid = |(w, h): (u32, u32), channels: u32, bits: u8| {
                let mut g = LatentGrid {
                    width: w,
                    height: h,
                    channels,
                    bits,
                    values: Vec::new(),
                };
                let (lo, hi) = g.range();
                g.values = (0..w as usize * h as usize * channels as usize)
                    .map(|_| rng.uniform(-init, init).clamp(lo, hi))
                    .collect();
                g
            };
            ModelLevel {
                first_mip: l.first_mip,
                last_mip: l.last_mip,
                g0: grid(l.g0, shape.c0, shape.b0),
                g1: grid(l.g1, shape.c1, shape.b1),
            }
        })
        .collect();
    let c = data.channel_count();
    let mut model = Model::new(
        data.width,
        data.height,
        mip_count,
        levels,
        &shape.hidden,
        c,
        &mut rng,
    );
    let mip0 = &data.mips[0].data;
    let texels = (mip0.len() / c) as f64;
    let last = model.layers.last_mut().expect("at least one layer");
    for ch in 0..c {
        let mean: f64 = mip0.iter().skip(ch).step_by(c).map(|&v| f64::from(v)).sum();
        last.b[ch] = (mean / texels) as f32;
    }
    model.sync_transposed();
    model
}

/// Per-thread state.
struct Worker {
    work: TileWork,
    grads: Grads,
    texels: Vec<(u32, u32)>,
    targets: Vec<f32>,
    noise: Vec<Rng>,
    /// Loss weights of a pass's texels (error-driven sampling).
    weights: Vec<f32>,
    /// This step's draws, `(x, y, noise stream, loss weight)`, in drawing order.
    drawn: Vec<(u32, u32, Rng, f32)>,
    /// The same, sorted by row.
    sorted: Vec<(u32, u32, Rng, f32)>,
    /// Counting-sort buckets, one per row.
    rows: Vec<u32>,
}

impl Worker {
    /// Draws texels `range` of `step` (each from its own stream, so the draws do not depend
    /// on which thread makes them) and sorts them by row: consecutive texels then read
    /// neighbouring latent cells, targets and gradients, which the caches and the hardware
    /// prefetchers serve, instead of a cache miss each. The order is a stable counting sort,
    /// a function of the draws alone.
    /// With an error map, texels are drawn by it (with their importance weights).
    fn draw(
        &mut self,
        seed: u64,
        step: u32,
        range: std::ops::Range<usize>,
        (mip, w, h): (u32, u32, u32),
        errors: Option<&importance::ErrorMap>,
    ) {
        self.drawn.clear();
        for j in range {
            let mut r = Rng::stream(seed, u64::from(step), j as u64);
            let (x, y, weight) = match errors {
                Some(map) => map.draw(mip, (w, h), &mut r),
                None => (r.below(w), r.below(h), 1.0),
            };
            self.drawn.push((x, y, r, weight));
        }
        self.rows.clear();
        self.rows.resize(h as usize + 1, 0);
        for &(_, y, _, _) in &self.drawn {
            self.rows[y as usize + 1] += 1;
        }
        for y in 1..self.rows.len() {
            self.rows[y] += self.rows[y - 1];
        }
        self.sorted.clear();
        self.sorted
            .resize(self.drawn.len(), (0, 0, Rng::new(0), 1.0));
        for d in &self.drawn {
            let slot = &mut self.rows[d.1 as usize];
            self.sorted[*slot as usize] = d.clone();
            *slot += 1;
        }
    }
}

/// Texels per pass of a worker (bounds its scratch memory).
const PASS: usize = 1024;

/// Draws the mip of `step`: `floor(-log4 U)` (proportional to area), or uniform for a
/// `uniform_fraction` share of steps.
pub fn sample_mip(seed: u64, step: u32, mip_count: u32, uniform_fraction: f32) -> u32 {
    let mut rng = Rng::stream(seed, u64::from(step), 0x10D);
    if rng.unit() < uniform_fraction {
        return rng.below(mip_count);
    }
    let u = 1.0 - rng.unit(); // (0, 1]
    let lod = (-(u.ln()) / 4f32.ln()).floor() as u32;
    lod.min(mip_count - 1)
}

/// Trains `model` on `data`. `progress` is called after every step.
///
/// # Errors
/// A model that does not fit the data, or a thread pool that cannot start.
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
    ensure!(
        config.steps != Some(0),
        "at least one training step is needed"
    );
    if let Some(b) = config.time_budget {
        ensure!(!b.is_zero(), "the time budget must be longer than zero");
    }
    ensure!(
        config.latent_interval >= 1,
        "the latent update interval must be at least 1 step"
    );
    ensure!(
        (1..=1 << 24).contains(&config.batch),
        "the batch must hold 1 to 16777216 texels"
    );
    ensure!(
        (0.0..=0.9).contains(&config.error_sampling),
        "the error-driven share of the texels must be 0 to 0.9, not {}",
        config.error_sampling
    );
    ensure!(
        config.latent_lr_level_ratio.is_finite() && config.latent_lr_level_ratio > 0.0,
        "the latent learning rate's ratio between levels must be positive, not {}",
        config.latent_lr_level_ratio
    );
    let (st, ft) = (config.straight_through_fraction, config.finetune_fraction);
    ensure!(
        (0.0..=0.9).contains(&st) && (0.0..=0.9).contains(&ft) && st + ft <= 0.9,
        "the straight-through and finetune shares must be 0 to 0.9 and leave a tenth of the \
         run to noisy training, not {st} and {ft}"
    );
    ensure!(
        (1.0..=16.0).contains(&config.batch_growth),
        "the batch growth must be 1 to 16, not {}",
        config.batch_growth
    );
    let threads = config.threads.max(1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    train_in_pool(model, data, config, threads, &pool, &mut progress)
}

fn train_in_pool(
    model: &mut Model,
    data: &TextureSetData,
    config: &TrainConfig,
    threads: usize,
    pool: &rayon::ThreadPool,
    progress: &mut impl FnMut(&Progress),
) -> Result<TrainReport> {
    let c = model.channels();
    let mut workers: Vec<Worker> = (0..threads)
        .map(|_| Worker {
            work: model.tile_work(),
            grads: model.grads(),
            texels: Vec::with_capacity(PASS),
            targets: Vec::with_capacity(PASS * c),
            noise: Vec::with_capacity(PASS),
            weights: Vec::with_capacity(PASS),
            drawn: Vec::new(),
            sorted: Vec::new(),
            rows: Vec::new(),
        })
        .collect();
    let mut adam_w: Vec<Adam> = model.layers.iter().map(|l| Adam::new(l.w.len())).collect();
    let mut adam_b: Vec<Adam> = model.layers.iter().map(|l| Adam::new(l.b.len())).collect();
    let mut adam_g0: Vec<Adam> = model
        .levels
        .iter()
        .map(|l| Adam::new(l.g0.values.len()))
        .collect();
    let mut adam_g1: Vec<Adam> = model
        .levels
        .iter()
        .map(|l| Adam::new(l.g1.values.len()))
        .collect();

    // Each level's steps between latent updates.
    let intervals: Vec<u32> = model
        .levels
        .iter()
        .map(|l| level_latent_interval(config, l.latent_count()))
        .collect();
    // The grids whose latents take the sparse update (`None`: the dense pass).
    let sparse_for = |grid: &LatentGrid, interval: u32| {
        let touches = config.batch * interval as usize;
        (config.sparse_latents && sparse::pays(grid, touches)).then(sparse::Sparse::default)
    };
    let mut sparse_g0: Vec<_> = (model.levels.iter().zip(&intervals))
        .map(|(l, &i)| sparse_for(&l.g0, i))
        .collect();
    let mut sparse_g1: Vec<_> = (model.levels.iter().zip(&intervals))
        .map(|(l, &i)| sparse_for(&l.g1, i))
        .collect();
    let mut powers = sparse::Powers::default();
    // Steps of each level whose latent gradients await their Adam step.
    let mut pending = vec![0u32; model.levels.len()];
    let start = Instant::now();
    let schedule = Schedule::of(config, model.width, model.height);
    let mut frozen = false;
    let mut simulating = false;
    let mut smoothed = f64::NAN;
    let mut texel_samples = 0u64;
    let mut step = 0;
    let mut elapsed = Duration::ZERO;
    let mut errors: Option<importance::ErrorMap> = None;
    let mut refreshes = 0;
    while !schedule.done(step, elapsed) {
        let finetune = config.finetune_fraction;
        if !frozen && schedule.in_tail(step, elapsed, finetune, |n| tail_start(n, finetune)) {
            finish_sparse(
                model,
                &mut sparse_g0,
                &mut sparse_g1,
                &mut adam_g0,
                &mut adam_g1,
                &mut powers,
            );
            model.quantize_latents();
            frozen = true;
        }
        // The straight-through tail: from here the latents train on rounded reads.
        let rounded = config.straight_through_fraction + finetune;
        if config.straight_through_fraction > 0.0
            && !frozen
            && !model.rounded_reads
            && schedule.in_tail(step, elapsed, rounded, |n| tail_start(n, rounded))
        {
            model.rounded_reads = true;
        }
        if config.int8 && !simulating && schedule.in_tail(step, elapsed, INT8_FRACTION, int8_start)
        {
            let scales = int8_input_scales(model, config.seed);
            model.simulate_int8(&scales);
            simulating = true;
        }
        let progress_fraction = schedule.fraction(step, elapsed);
        if config.error_sampling > 0.0
            && refreshes < importance::REFRESHES
            && progress_fraction >= (refreshes + 1) as f32 / importance::REFRESHES as f32
        {
            refreshes += 1;
            let mut works: Vec<&mut TileWork> = workers.iter_mut().map(|w| &mut w.work).collect();
            let model_ref = &*model;
            errors = Some(pool.install(|| {
                importance::ErrorMap::measure(
                    model_ref,
                    data,
                    config.error_sampling,
                    config.seed,
                    refreshes,
                    &mut works,
                )
            }));
        }
        let anneal = 0.5 * (1.0 + (std::f32::consts::PI * progress_fraction).cos());
        let mip = sample_mip(
            config.seed,
            step,
            model.mip_count,
            config.uniform_lod_fraction,
        );
        let (w, h) = model.mip_size(mip);
        let grown = batch_at(config.batch, config.batch_growth, progress_fraction);
        let batch = grown.min((w as usize * h as usize).max(crate::model::TILE));
        let per_worker = batch.div_ceil(threads);
        let loss_scale = 1.0 / (batch * c) as f32;
        let target = &data.mips[mip as usize];
        let train_latents = !frozen;
        let model_ref = &*model;
        let errors = errors.as_ref();

        let sse: f64 = pool
            .install(|| {
                workers
                    .par_iter_mut()
                    .enumerate()
                    .map(|(k, worker)| {
                        let begin = (k * per_worker).min(batch);
                        let end = ((k + 1) * per_worker).min(batch);
                        worker.draw(config.seed, step, begin..end, (mip, w, h), errors);
                        let mut sse = 0.0;
                        let mut i = 0;
                        while i < worker.sorted.len() {
                            let n = PASS.min(worker.sorted.len() - i);
                            worker.texels.clear();
                            worker.targets.clear();
                            worker.noise.clear();
                            worker.weights.clear();
                            for (x, y, r, weight) in &worker.sorted[i..i + n] {
                                worker.texels.push((*x, *y));
                                if train_latents {
                                    worker.noise.push(r.clone());
                                }
                                worker.weights.push(*weight);
                            }
                            // The targets are mostly cache misses: each is asked for a
                            // few texels ahead, so that many are in flight at once.
                            const AHEAD: usize = 8;
                            let at =
                                |&(x, y): &(u32, u32)| (y as usize * w as usize + x as usize) * c;
                            for t in worker.texels.iter().take(AHEAD) {
                                crate::model::prefetch(&target.data[at(t)..at(t) + c]);
                            }
                            for (k, t) in worker.texels.iter().enumerate() {
                                if let Some(ahead) = worker.texels.get(k + AHEAD) {
                                    crate::model::prefetch(&target.data[at(ahead)..at(ahead) + c]);
                                }
                                worker
                                    .targets
                                    .extend_from_slice(&target.data[at(t)..at(t) + c]);
                            }
                            sse += model_ref.train_pass(
                                mip,
                                &worker.texels,
                                &worker.targets,
                                train_latents.then_some(&worker.noise[..]),
                                train_latents,
                                LossWeights {
                                    scale: loss_scale,
                                    per_texel: errors.is_some().then_some(&worker.weights[..]),
                                },
                                &mut worker.work,
                                &mut worker.grads,
                            );
                            i += n;
                        }
                        sse
                    })
                    .collect::<Vec<f64>>()
            })
            .into_iter()
            .sum();
        texel_samples += batch as u64;

        // Network: sum the workers' gradients in order, then Adam.
        let lr = config.lr_network * anneal;
        for l in 0..model.layers.len() {
            let (first, rest) = workers.split_at_mut(1);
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
            let (c1, c2) = adam_w[l].advance();
            let Adam { m, v, .. } = &mut adam_w[l];
            adam_update(&mut layer.w, &g.w[l], m, v, lr, c1, c2);
            let (c1, c2) = adam_b[l].advance();
            let Adam { m, v, .. } = &mut adam_b[l];
            adam_update(&mut layer.b, &g.b[l], m, v, lr, c1, c2);
            g.w[l].fill(0.0);
            g.b[l].fill(0.0);
        }
        model.sync_transposed();

        // Latents of the level this step used: reduce, Adam, clamp to the quantization range.
        let j = model.level_of(mip);
        if train_latents {
            pending[j] += 1;
        }
        if train_latents && pending[j] >= intervals[j] {
            pending[j] = 0;
            let lr = config.lr_latents * anneal * config.latent_lr_level_ratio.powi(j as i32);
            let kernel = model.kernel();
            let level = &mut model.levels[j];
            pool.install(|| {
                update_latents(
                    &mut level.g0,
                    sparse_g0[j].as_mut(),
                    &mut workers,
                    |g| &mut g.g0[j],
                    &mut adam_g0[j],
                    &mut powers,
                    lr,
                    kernel,
                );
                update_latents(
                    &mut level.g1,
                    sparse_g1[j].as_mut(),
                    &mut workers,
                    |g| &mut g.g1[j],
                    &mut adam_g1[j],
                    &mut powers,
                    lr,
                    kernel,
                );
            });
        }

        let mse = sse / (batch * c) as f64;
        smoothed = if smoothed.is_nan() {
            mse
        } else {
            0.95 * smoothed + 0.05 * mse
        };
        step += 1;

        elapsed = start.elapsed();
        progress(&Progress {
            step,
            steps: schedule.planned(step, elapsed),
            done: schedule.fraction(step, elapsed),
            loss: smoothed,
            psnr_estimate: 10.0 * (1.0 / smoothed).log10(),
            elapsed,
            rounded: frozen || model.rounded_reads,
        });
    }
    if !frozen {
        finish_sparse(
            model,
            &mut sparse_g0,
            &mut sparse_g1,
            &mut adam_g0,
            &mut adam_g1,
            &mut powers,
        );
        model.quantize_latents();
    }
    // The rounding is over: the latents now hold their codes, and a later run (rate
    // control's continued runs) starts on noisy reads again.
    model.rounded_reads = false;
    if config.int8 && !simulating {
        // No step trained for int8 (a run too short): int8 after training, unadapted.
        let scales = int8_input_scales(model, config.seed);
        model.simulate_int8(&scales);
    }
    Ok(TrainReport {
        steps: step,
        texel_samples,
        elapsed: start.elapsed(),
        loss: smoothed,
    })
}

/// Share of steps, at the end, that train for int8 (`TrainConfig::int8`): the network
/// adapts to its rounded inputs and weights while the latents still train (and through any
/// finetune).
const INT8_FRACTION: f32 = 0.2;

fn int8_start(steps: u32) -> u32 {
    steps - ((steps as f32 * INT8_FRACTION).ceil() as u32).min(steps)
}

/// Texels per mip (at most) that int8 input scales are measured on.
const CALIBRATION_TEXELS: u32 = 4096;

/// The int8 input scale, offset and float inputs of every layer (`docs/TRAINING.md`, "int8
/// weights"): for the network's input, whose values lie in `[-1, 1]`, scale 128 and offset 0
/// (so latent codes of up to 7 bits enter exactly: `k / 2^B * 128` is an integer), with its
/// last input, the LOD, kept f32 (its weights are far larger than the others, and would set
/// every row's step: measured, 1 dB of the int8 loss before training for it); for a hidden layer,
/// its inputs' range `[lo, hi]` over up to [`CALIBRATION_TEXELS`] random texels of every
/// mip, mapped onto `-127..=127`: scale `254 / (hi - lo)`, offset `-127 - round(lo *
/// scale)`.
fn int8_input_scales(model: &Model, seed: u64) -> Vec<(f32, i32, usize)> {
    let mut values = vec![Vec::new(); model.layers.len()];
    let mut work = model.tile_work();
    let mut rng = Rng::stream(seed, u64::MAX, 0x1D8);
    for mip in 0..model.mip_count {
        let (w, h) = model.mip_size(mip);
        let texels: Vec<(u32, u32)> = if w * h <= CALIBRATION_TEXELS {
            (0..h).flat_map(|y| (0..w).map(move |x| (x, y))).collect()
        } else {
            (0..CALIBRATION_TEXELS)
                .map(|_| (rng.below(w), rng.below(h)))
                .collect()
        };
        model.input_values(mip, &texels, &mut work, &mut values);
    }
    let max = ntc_format::INT8_MAX as f32;
    values
        .iter()
        .enumerate()
        .map(|(l, v)| {
            if l == 0 {
                return (128.0, 0, 1);
            }
            let lo = v.iter().copied().fold(f32::INFINITY, f32::min);
            let hi = v.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let span = hi - lo;
            if !(span > 0.0 && span.is_finite()) {
                return (1.0, 0, 0);
            }
            let scale = 2.0 * max / span;
            let offset = (-max - (lo * scale).round()).clamp(-max, max) as i32;
            (scale, offset, 0)
        })
        .collect()
}

/// Catches every cell of the sparse updates up to its grid's latest update.
fn finish_sparse(
    model: &mut Model,
    sparse_g0: &mut [Option<sparse::Sparse>],
    sparse_g1: &mut [Option<sparse::Sparse>],
    adam_g0: &mut [Adam],
    adam_g1: &mut [Adam],
    powers: &mut sparse::Powers,
) {
    for (j, level) in model.levels.iter_mut().enumerate() {
        if let Some(s) = &mut sparse_g0[j] {
            s.finish(&mut level.g0, &mut adam_g0[j], powers);
        }
        if let Some(s) = &mut sparse_g1[j] {
            s.finish(&mut level.g1, &mut adam_g1[j], powers);
        }
    }
}

/// The quantization-range clamp of every value, without `clamp`'s NaN branch so that the
/// loop vectorises (the same result for numbers).
#[inline(always)]
fn clamp_all(p: &mut [f32], lo: f32, hi: f32) {
    for x in p {
        let y = if *x < lo { lo } else { *x };
        *x = if y > hi { hi } else { y };
    }
}

/// One latent grid's Adam step: the sparse update where the grid has one, else the dense
/// pass.
#[allow(clippy::too_many_arguments)]
fn update_latents(
    grid: &mut LatentGrid,
    sparse: Option<&mut sparse::Sparse>,
    workers: &mut [Worker],
    select: impl Fn(&mut Grads) -> &mut LatentGrad,
    adam: &mut Adam,
    powers: &mut sparse::Powers,
    lr: f32,
    kernel: Kernel,
) {
    match sparse {
        Some(sparse) => {
            let grads = workers.iter_mut().map(|w| select(&mut w.grads)).collect();
            sparse.update(grid, grads, adam, powers, lr, kernel);
        }
        None => update_grid(grid, workers, select, adam, lr, kernel),
    }
}

/// The first step of a run's last `fraction` of `steps` (at least one step before the
/// end; `steps` itself, never reached, for a fraction of 0).
fn tail_start(steps: u32, fraction: f32) -> u32 {
    let tail = ((steps as f32 * fraction).ceil() as u32).min(steps.saturating_sub(1));
    steps - tail
}

/// Sums the workers' gradients for one grid (in worker order, so results do not depend on
/// scheduling), applies Adam and the quantization-range clamp, and zeroes the gradients:
/// one pass over the grid, in parallel chunks.
fn update_grid(
    grid: &mut LatentGrid,
    workers: &mut [Worker],
    select: impl Fn(&mut Grads) -> &mut LatentGrad,
    adam: &mut Adam,
    lr: f32,
    kernel: Kernel,
) {
    const CHUNK: usize = 1 << 13;
    let (c1, c2) = adam.advance();
    let (lo, hi) = grid.range();
    let mut per_worker: Vec<std::slice::ChunksMut<'_, f32>> = workers
        .iter_mut()
        .map(|w| {
            let g = select(&mut w.grads);
            g.ensure(grid);
            g.touched.fill(0);
            g.values.chunks_mut(CHUNK)
        })
        .collect();
    let jobs: Vec<_> = grid
        .values
        .chunks_mut(CHUNK)
        .zip(adam.m.chunks_mut(CHUNK))
        .zip(adam.v.chunks_mut(CHUNK))
        .map(|((p, m), v)| {
            let g: Vec<&mut [f32]> = per_worker
                .iter_mut()
                .map(|c| c.next().expect("gradients as long as the grid"))
                .collect();
            (p, m, v, g)
        })
        .collect();
    jobs.into_par_iter()
        .for_each(|(p, m, v, mut g)| grid_chunk(kernel, p, m, v, &mut g, lr, c1, c2, lo, hi));
}

/// One chunk of [`update_grid`], compiled for `kernel`.
#[allow(clippy::too_many_arguments)]
fn grid_chunk(
    kernel: Kernel,
    p: &mut [f32],
    m: &mut [f32],
    v: &mut [f32],
    g: &mut [&mut [f32]],
    lr: f32,
    c1: f32,
    c2: f32,
    lo: f32,
    hi: f32,
) {
    dispatch!(
        kernel,
        grid_chunk_impl / grid_chunk_avx512 / grid_chunk_avx2(p, m, v, g, lr, c1, c2, lo, hi)
    )
}

instantiate!(fn grid_chunk_impl => grid_chunk_avx512, grid_chunk_avx2 (
    p: &mut [f32],
    m: &mut [f32],
    v: &mut [f32],
    g: &mut [&mut [f32]],
    lr: f32,
    c1: f32,
    c2: f32,
    lo: f32,
    hi: f32,
));

/// One pass over the chunk, in blocks that stay in registers: sum the workers' gradients
/// in worker order (clearing them), Adam, clamp. The same arithmetic as the separate loops
/// it replaced, in one read of each array instead of four.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn grid_chunk_impl(
    p: &mut [f32],
    m: &mut [f32],
    v: &mut [f32],
    g: &mut [&mut [f32]],
    lr: f32,
    c1: f32,
    c2: f32,
    lo: f32,
    hi: f32,
) {
    const B: usize = 64;
    let mut sum = [0.0f32; B];
    let mut start = 0;
    while start < p.len() {
        let n = B.min(p.len() - start);
        let s = &mut sum[..n];
        let (first, rest) = g.split_first_mut().expect("at least one worker");
        let first = &mut first[start..start + n];
        s.copy_from_slice(first);
        first.fill(0.0);
        for other in rest.iter_mut() {
            for (a, b) in s.iter_mut().zip(other[start..start + n].iter_mut()) {
                *a += *b;
                *b = 0.0;
            }
        }
        let p = &mut p[start..start + n];
        adam_update(
            p,
            s,
            &mut m[start..start + n],
            &mut v[start..start + n],
            lr,
            c1,
            c2,
        );
        clamp_all(p, lo, hi);
        start += n;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn large_grids_space_their_latent_updates_out() {
        let config = TrainConfig::default();
        // The 1024^2 shared sets' largest first level (Chainmail004 at 2.25: 512^2 x 18 +
        // 256^2 x 12 values) keeps the interval; the 2048^2 sets' are spaced out.
        assert_eq!(
            level_latent_interval(&config, 512 * 512 * 18 + 256 * 256 * 12),
            4
        );
        assert_eq!(
            level_latent_interval(&config, 1024 * 1024 * 5 + 512 * 512 * 23),
            9
        );
        assert_eq!(
            level_latent_interval(&config, 1024 * 1024 * 11 + 512 * 512 * 31),
            16
        );
        // Twice the batch, half the spacing; never under the interval; 0 turns it off.
        let wide = TrainConfig {
            batch: 2 * config.batch,
            ..TrainConfig::default()
        };
        assert_eq!(
            level_latent_interval(&wide, 1024 * 1024 * 11 + 512 * 512 * 31),
            8
        );
        assert_eq!(level_latent_interval(&config, 0), 4);
        let off = TrainConfig {
            latent_values_per_texel: 0,
            ..TrainConfig::default()
        };
        assert_eq!(level_latent_interval(&off, usize::MAX), 4);
        let tiny = TrainConfig {
            batch: 0,
            latent_values_per_texel: 1,
            ..TrainConfig::default()
        };
        assert_eq!(level_latent_interval(&tiny, usize::MAX), MAX_LATENT_SPACING);
    }

    #[test]
    fn a_growing_batch_keeps_its_mean() {
        assert_eq!(batch_at(8192, 1.0, 0.3), 8192);
        assert_eq!(batch_at(8192, 3.0, 0.0), 4096);
        assert_eq!(batch_at(8192, 3.0, 1.0), 12288);
        assert_eq!(batch_at(8192, 3.0, 2.0), 12288);
        let n = 1000;
        let mean = (0..n)
            .map(|i| batch_at(8192, 3.0, (i as f32 + 0.5) / n as f32) as f64)
            .sum::<f64>()
            / f64::from(n);
        assert!((mean - 8192.0).abs() < 1.0, "{mean}");
        for w in (0..=10)
            .map(|i| batch_at(8192, 3.0, i as f32 / 10.0))
            .collect::<Vec<_>>()
            .windows(2)
        {
            assert!(w[1] > w[0]);
        }
        assert_eq!(batch_at(1, 3.0, 0.0), 1);
    }

    /// The fused grid update against the three separate loops it replaced (sum in worker
    /// order, Adam, clamp), bit for bit, in every instantiation this CPU runs; and the
    /// workers' gradients are cleared.
    #[test]
    fn fused_grid_update_matches_the_plain_loops() {
        let len = 1000; // not a multiple of the block
        let mut rng = Rng::new(9);
        let mut vec =
            |lo: f32, hi: f32| -> Vec<f32> { (0..len).map(|_| rng.uniform(lo, hi)).collect() };
        let p0 = vec(-1.0, 1.0);
        let m0 = vec(-0.1, 0.1);
        let v0 = vec(0.0, 0.01);
        let grads: Vec<Vec<f32>> = (0..3).map(|_| vec(-0.5, 0.5)).collect();
        let (lr, c1, c2, lo, hi) = (0.03, 1.2, 3.4, -0.6, 0.7);
        let mut p_ref = p0.clone();
        let (mut m_ref, mut v_ref) = (m0.clone(), v0.clone());
        let mut sum = grads[0].clone();
        for g in &grads[1..] {
            for (a, b) in sum.iter_mut().zip(g) {
                *a += *b;
            }
        }
        adam_update(&mut p_ref, &sum, &mut m_ref, &mut v_ref, lr, c1, c2);
        for x in &mut p_ref {
            *x = x.clamp(lo, hi);
        }
        assert!(p_ref.contains(&lo) && p_ref.contains(&hi));
        for isa in Kernel::ALL {
            if !isa.is_supported() {
                continue;
            }
            let (mut p, mut m, mut v) = (p0.clone(), m0.clone(), v0.clone());
            let mut g = grads.clone();
            let mut refs: Vec<&mut [f32]> = g.iter_mut().map(|g| &mut g[..]).collect();
            grid_chunk(isa, &mut p, &mut m, &mut v, &mut refs, lr, c1, c2, lo, hi);
            assert_eq!(p, p_ref, "{isa:?}");
            assert_eq!((&m, &v), (&m_ref, &v_ref), "{isa:?}");
            assert!(g.iter().flatten().all(|&x| x == 0.0));
        }
    }
}
