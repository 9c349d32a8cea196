//! How far a run is, by steps or by the clock of a time budget, and where its tails (the
//! straight-through reads, the finetune, int8 training) start.

use std::time::Duration;

use super::config::TrainConfig;

/// How far a run is: by steps alone (a step run, deterministic), or by the clock of a
/// time budget with an optional cap on steps.
#[derive(Clone, Copy, Debug)]
pub(super) enum Schedule {
    Steps(u32),
    Budget { budget: Duration, cap: Option<u32> },
}

impl Schedule {
    pub(super) fn of(config: &TrainConfig, width: u32, height: u32) -> Schedule {
        match (config.budget(width, height), config.steps) {
            (Some(budget), cap) => Schedule::Budget { budget, cap },
            (None, steps) => Schedule::Steps(steps.expect("a run without a budget has steps")),
        }
    }

    /// Fraction of the run done after `step` steps and `elapsed`.
    pub(super) fn fraction(self, step: u32, elapsed: Duration) -> f32 {
        match self {
            Schedule::Steps(steps) => step as f32 / steps as f32,
            Schedule::Budget { budget, cap } => {
                let by_time = (elapsed.as_secs_f64() / budget.as_secs_f64()) as f32;
                let by_steps = cap.map_or(0.0, |n| step as f32 / n as f32);
                by_time.max(by_steps).min(1.0)
            }
        }
    }

    pub(super) fn done(self, step: u32, elapsed: Duration) -> bool {
        match self {
            Schedule::Steps(steps) => step >= steps,
            Schedule::Budget { .. } => self.fraction(step, elapsed) >= 1.0,
        }
    }

    /// Whether the run has reached the share `tail` of its end (the finetune, int8
    /// training); a step run, at the step `start_of(steps)`.
    pub(super) fn in_tail(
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
    pub(super) fn planned(self, step: u32, elapsed: Duration) -> u32 {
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

/// The first step of a run's last `fraction` of `steps` (at least one step before the
/// end; `steps` itself, never reached, for a fraction of 0).
pub(super) fn tail_start(steps: u32, fraction: f32) -> u32 {
    let tail = ((steps as f32 * fraction).ceil() as u32).min(steps.saturating_sub(1));
    steps - tail
}
