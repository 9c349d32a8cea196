//! The latents' Adam steps: each level's update spaced by its interval
//! ([`super::level_latent_interval`]), on the gradients its steps summed, by the dense pass
//! or, where it is on and pays, the sparse update.

use super::adam::{Adam, update_grid};
use super::config::{TrainConfig, level_latent_interval};
use super::sparse::{self, Powers, Sparse};
use super::worker::Worker;
use crate::kernels::Kernel;
use crate::model::{Grads, LatentGrad, LatentGrid, Model};

/// The optimiser state of every level's latent grids.
pub(super) struct LatentUpdates {
    adam_g0: Vec<Adam>,
    adam_g1: Vec<Adam>,
    /// The grids whose latents take the sparse update (`None`: the dense pass).
    sparse_g0: Vec<Option<Sparse>>,
    sparse_g1: Vec<Option<Sparse>>,
    powers: Powers,
    /// Each level's steps between latent updates.
    intervals: Vec<u32>,
    /// Steps of each level whose latent gradients await their Adam step.
    pending: Vec<u32>,
}

impl LatentUpdates {
    /// Fresh state for `model`'s grids under `config`.
    pub(super) fn new(model: &Model, config: &TrainConfig) -> LatentUpdates {
        let intervals: Vec<u32> = model
            .levels
            .iter()
            .map(|l| level_latent_interval(config, l.latent_count()))
            .collect();
        let sparse_for = |grid: &LatentGrid, interval: u32| {
            let touches = config.batch * interval as usize;
            (config.sparse_latents && sparse::pays(grid, touches)).then(Sparse::default)
        };
        LatentUpdates {
            adam_g0: model
                .levels
                .iter()
                .map(|l| Adam::new(l.g0.values.len()))
                .collect(),
            adam_g1: model
                .levels
                .iter()
                .map(|l| Adam::new(l.g1.values.len()))
                .collect(),
            sparse_g0: (model.levels.iter().zip(&intervals))
                .map(|(l, &i)| sparse_for(&l.g0, i))
                .collect(),
            sparse_g1: (model.levels.iter().zip(&intervals))
                .map(|(l, &i)| sparse_for(&l.g1, i))
                .collect(),
            powers: Powers::default(),
            pending: vec![0; model.levels.len()],
            intervals,
        }
    }

    /// After a step of level `j` that trained the latents: once per interval, the level's
    /// Adam step at rate `lr` on the workers' summed gradients (which it clears).
    pub(super) fn after_step(
        &mut self,
        model: &mut Model,
        j: usize,
        lr: f32,
        workers: &mut [Worker],
        pool: &rayon::ThreadPool,
    ) {
        self.pending[j] += 1;
        if self.pending[j] < self.intervals[j] {
            return;
        }
        self.pending[j] = 0;
        let kernel = model.kernel();
        let level = &mut model.levels[j];
        let powers = &mut self.powers;
        pool.install(|| {
            update_latents(
                &mut level.g0,
                self.sparse_g0[j].as_mut(),
                gradients(workers, |g| &mut g.g0[j]),
                &mut self.adam_g0[j],
                powers,
                lr,
                kernel,
            );
            update_latents(
                &mut level.g1,
                self.sparse_g1[j].as_mut(),
                gradients(workers, |g| &mut g.g1[j]),
                &mut self.adam_g1[j],
                powers,
                lr,
                kernel,
            );
        });
    }

    /// Catches every cell of the sparse updates up to its grid's latest update (before
    /// the latents are rounded).
    pub(super) fn finish(&mut self, model: &mut Model) {
        for (j, level) in model.levels.iter_mut().enumerate() {
            if let Some(s) = &mut self.sparse_g0[j] {
                s.finish(&mut level.g0, &mut self.adam_g0[j], &mut self.powers);
            }
            if let Some(s) = &mut self.sparse_g1[j] {
                s.finish(&mut level.g1, &mut self.adam_g1[j], &mut self.powers);
            }
        }
    }
}

/// One grid's gradient from each worker, in worker order.
fn gradients(
    workers: &mut [Worker],
    select: impl Fn(&mut Grads) -> &mut LatentGrad,
) -> Vec<&mut LatentGrad> {
    workers.iter_mut().map(|w| select(&mut w.grads)).collect()
}

/// One latent grid's Adam step: the sparse update where the grid has one, else the dense
/// pass.
fn update_latents(
    grid: &mut LatentGrid,
    sparse: Option<&mut Sparse>,
    grads: Vec<&mut LatentGrad>,
    adam: &mut Adam,
    powers: &mut Powers,
    lr: f32,
    kernel: Kernel,
) {
    match sparse {
        Some(sparse) => sparse.update(grid, grads, adam, powers, lr, kernel),
        None => update_grid(grid, grads, adam, lr, kernel),
    }
}
