//! One thread's share of a step: its texels drawn, their targets gathered, and the
//! training passes over them, accumulating into the thread's own gradients.

use super::importance::ErrorMap;
use super::sampling::Draws;
use crate::io::load::Mip;
use crate::model::{Grads, LossWeights, Model, TileWork, TrainPass};
use crate::rng::Rng;

/// Texels per pass of a worker (bounds its scratch memory).
const PASS: usize = 1024;

/// What every worker of one step shares.
#[derive(Clone, Copy)]
pub(super) struct StepJob<'a> {
    /// The run's seed and this step's index (the draws' streams).
    pub(super) seed: u64,
    pub(super) step: u32,
    /// The mip trained on and its size.
    pub(super) mip: u32,
    pub(super) size: (u32, u32),
    /// Its target values, channel-interleaved.
    pub(super) target: &'a Mip,
    /// Where texels are drawn, with error-driven sampling.
    pub(super) errors: Option<&'a ErrorMap>,
    /// Whether the latents train (noisy or rounded reads and their gradients).
    pub(super) train_latents: bool,
    /// Every texel's factor in the loss (`1 / (batch x channels)`).
    pub(super) loss_scale: f32,
}

/// Per-thread state.
pub(super) struct Worker {
    pub(super) work: TileWork,
    pub(super) grads: Grads,
    texels: Vec<(u32, u32)>,
    targets: Vec<f32>,
    noise: Vec<Rng>,
    /// Loss weights of a pass's texels (error-driven sampling).
    weights: Vec<f32>,
    draws: Draws,
}

impl Worker {
    /// A worker with empty gradients and scratch buffers for `model`.
    pub(super) fn new(model: &Model) -> Worker {
        let c = model.channels();
        Worker {
            work: model.tile_work(),
            grads: model.grads(),
            texels: Vec::with_capacity(PASS),
            targets: Vec::with_capacity(PASS * c),
            noise: Vec::with_capacity(PASS),
            weights: Vec::with_capacity(PASS),
            draws: Draws::default(),
        }
    }

    /// Draws texels `range` of the step and trains on them, [`PASS`] at a time, into this
    /// worker's gradients. Returns their summed squared error.
    pub(super) fn run(
        &mut self,
        model: &Model,
        job: &StepJob<'_>,
        range: std::ops::Range<usize>,
    ) -> f64 {
        let (w, h) = job.size;
        let c = model.channels();
        let target = job.target;
        let sorted = self
            .draws
            .draw(job.seed, job.step, range, (job.mip, w, h), job.errors);
        let mut sse = 0.0;
        let mut i = 0;
        while i < sorted.len() {
            let n = PASS.min(sorted.len() - i);
            self.texels.clear();
            self.targets.clear();
            self.noise.clear();
            self.weights.clear();
            for (x, y, r, weight) in &sorted[i..i + n] {
                self.texels.push((*x, *y));
                if job.train_latents {
                    self.noise.push(r.clone());
                }
                self.weights.push(*weight);
            }
            // The targets are mostly cache misses: each is asked for a few texels ahead,
            // so that many are in flight at once.
            const AHEAD: usize = 8;
            let at = |&(x, y): &(u32, u32)| (y as usize * w as usize + x as usize) * c;
            for t in self.texels.iter().take(AHEAD) {
                crate::model::prefetch(&target.data[at(t)..at(t) + c]);
            }
            for (k, t) in self.texels.iter().enumerate() {
                if let Some(ahead) = self.texels.get(k + AHEAD) {
                    crate::model::prefetch(&target.data[at(ahead)..at(ahead) + c]);
                }
                self.targets
                    .extend_from_slice(&target.data[at(t)..at(t) + c]);
            }
            let pass = TrainPass {
                mip: job.mip,
                texels: &self.texels,
                target: &self.targets,
                noise: job.train_latents.then_some(&self.noise[..]),
                train_latents: job.train_latents,
                loss: LossWeights {
                    scale: job.loss_scale,
                    per_texel: job.errors.is_some().then_some(&self.weights[..]),
                },
            };
            sse += model.train_pass(&pass, &mut self.work, &mut self.grads);
            i += n;
        }
        sse
    }
}
