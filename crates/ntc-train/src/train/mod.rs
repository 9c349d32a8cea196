//! Training: LOD sampling, simulated quantization, Adam with cosine annealing, the
//! straight-through tail on rounded latents, the final rounding and the optional
//! network-only finetune (`docs/MODEL.md`, paper §4.2, §5.1).
//!
//! - `config`: [`TrainConfig`], the settings of a run, and what they imply (the latent
//!   spacing per level, the growing batch, the default time budget);
//! - `schedule`: how far a run is, by steps or by its budget's clock;
//! - `trainer`: the loop, [`train`], as a `Trainer` that owns the run's state;
//! - `worker`: one thread's share of a step; `sampling`: the mip and the texels it draws;
//! - `adam`, `latents`, `sparse`: the optimiser, the latents' spaced updates (dense, or on
//!   the touched cells only);
//! - `importance`: error-driven texel sampling; `int8`: training for int8 weights;
//! - `init`, `auto_init`: how a model starts, and whether its latents start from the data.

mod adam;
mod auto_init;
mod config;
mod importance;
mod init;
mod int8;
mod latents;
mod sampling;
mod schedule;
mod sparse;
mod trainer;
mod worker;

pub use auto_init::{PCA_SAMPLES_PER_VALUE, starts_from_data};
pub use config::{
    LATENT_VALUES_PER_TEXEL, LatentInit, MAX_LATENT_SPACING, TrainConfig, batch_at,
    default_time_budget, level_latent_interval,
};
pub use init::{init_model, latents_from_data};
pub use sampling::sample_mip;
pub use trainer::{Progress, TrainReport, train};
