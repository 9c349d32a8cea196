//! The settings of a training run ([`TrainConfig`]) and the quantities they imply: the
//! latent update spacing per level, the batch at each point of the run, the default time
//! budget.

use std::time::Duration;

use anyhow::{Result, ensure};

/// How the latents start.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[non_exhaustive]
pub enum LatentInit {
    /// [`Self::Pca`] for a run short for its grids, [`Self::Uniform`] otherwise
    /// ([`super::starts_from_data`]): the head start pays where the first level's latents each get
    /// few texel-samples (`docs/results/experiments/2026-12-25-latent-init-auto.md`).
    #[default]
    Auto,
    /// Uniform noise in +-0.1 ([`super::init_model`]).
    Uniform,
    /// The principal components of the texels each cell covers ([`super::latents_from_data`]).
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
    /// and its steps cost as much on average (1: constant). Default 3
    /// (`docs/results/experiments/2026-12-21-batch-growth.md`).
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
    /// latents. 0 by default: the straight-through tail does its work
    /// (`docs/results/experiments/2026-12-22-rounded-reads-at-the-end.md`).
    pub finetune_fraction: f32,
    /// Share of steps, before the finetune, whose latent reads are rounded to their codes
    /// instead of noisy (simulated quantization), the gradient passing straight through the
    /// rounding: network and latents train together on the values the file will store, and
    /// a latent moves to another code when its gradient carries it over a rounding
    /// boundary. Default 0.15
    /// (`docs/results/experiments/2026-12-22-rounded-reads-at-the-end.md`).
    pub straight_through_fraction: f32,
    /// Share of steps whose mip is drawn uniformly instead of by area.
    pub uniform_lod_fraction: f32,
    /// A level's latents take one Adam step per this many of its training steps (or more,
    /// on grids large for the batch: [`Self::latent_values_per_texel`]), on the sum of
    /// their gradients (1: every step). The update passes over the level's whole
    /// grids, so it is the one part of a step whose cost grows with the texture rather than
    /// the batch; spacing it out amortises it over more texel-samples. Default 4
    /// (`docs/results/experiments/2026-12-16-fused-training-step.md`).
    pub latent_interval: u32,
    /// Spaces a level's latent updates out further where its grids are large for the batch:
    /// to one per `values / (batch x this)` of the level's steps (`values`: the level's G0
    /// and G1 latents together), where that is more than [`Self::latent_interval`]; 0:
    /// `latent_interval` alone ([`level_latent_interval`]). Default 150, which holds the
    /// dense pass near an eighth of the run
    /// (`docs/results/experiments/2026-12-24-latent-pass-large-grids.md`).
    pub latent_values_per_texel: u32,
    /// The latents' Adam step visits only the cells the batch touched, catching the others
    /// up when next touched (`train/sparse`: the dense pass's update, without the pass
    /// over the whole grid), on the grids large enough for it to pay (at most a quarter of
    /// their cells touched between updates; the others keep the dense pass). Off by
    /// default: a skipped cell is read before it is caught up
    /// (`docs/results/experiments/2026-12-17-sparse-latent-update.md`).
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
    /// How `compress` starts the latents (applied after [`super::init_model`]).
    pub latent_init: LatentInit,
    /// Share (0 to 0.9) of each step's texels drawn where the model's error is, measured
    /// now and then on tiles of each mip; every texel's loss is weighted so that the run
    /// still minimises the plain mean squared error (`train/importance`). 0: uniform.
    pub error_sampling: f32,
    /// Level `j`'s latents learn at `lr_latents` times this to the power `j` (level 0 the
    /// finest; 1: one rate for all). Default 0.5: the coarse levels, whose cells each cover
    /// many texels, want smaller steps
    /// (`docs/results/experiments/2026-12-21-latent-lr-per-level.md`).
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
/// set, in proportion to mip 0's texel count below that (at least 30 s), and 5 minutes for
/// larger sets too.
pub fn default_time_budget(width: u32, height: u32) -> Duration {
    const FULL: f64 = 300.0;
    let share = f64::from(width) * f64::from(height) / (1024.0 * 1024.0);
    Duration::from_secs_f64(FULL * share.clamp(0.1, 1.0))
}

impl TrainConfig {
    /// Checks the settings [`super::train`] needs.
    ///
    /// # Errors
    /// Naming the setting: zero steps or time budget, a latent interval under 1, a batch
    /// outside 1..=2^24, an error-driven share outside 0..=0.9, a latent learning-rate ratio
    /// that is not positive, straight-through and finetune shares that leave less than a
    /// tenth of the run to noisy training, a batch growth outside 1..=16.
    pub fn check(&self) -> Result<()> {
        ensure!(
            self.steps != Some(0),
            "at least one training step is needed"
        );
        if let Some(b) = self.time_budget {
            ensure!(!b.is_zero(), "the time budget must be longer than zero");
        }
        ensure!(
            self.latent_interval >= 1,
            "the latent update interval must be at least 1 step"
        );
        ensure!(
            (1..=1 << 24).contains(&self.batch),
            "the batch must hold 1 to 16777216 texels"
        );
        ensure!(
            (0.0..=0.9).contains(&self.error_sampling),
            "the error-driven share of the texels must be 0 to 0.9, not {}",
            self.error_sampling
        );
        ensure!(
            self.latent_lr_level_ratio.is_finite() && self.latent_lr_level_ratio > 0.0,
            "the latent learning rate's ratio between levels must be positive, not {}",
            self.latent_lr_level_ratio
        );
        let (st, ft) = (self.straight_through_fraction, self.finetune_fraction);
        ensure!(
            (0.0..=0.9).contains(&st) && (0.0..=0.9).contains(&ft) && st + ft <= 0.9,
            "the straight-through and finetune shares must be 0 to 0.9 and leave a tenth of the \
             run to noisy training, not {st} and {ft}"
        );
        ensure!(
            (1.0..=16.0).contains(&self.batch_growth),
            "the batch growth must be 1 to 16, not {}",
            self.batch_growth
        );
        Ok(())
    }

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
}
