//! The search's numbers and decisions: how long its runs are, where it aims, and after a
//! trial whether it trains on, goes back, or starts afresh.

use crate::io::load::TextureSetData;
use crate::pipeline::options::Options;

/// A file this far over its target (or less) ends the search, in dB.
pub const ACCEPT_DB: f64 = 0.2;

/// Where a move aims, over the target, in dB (inside `0..=ACCEPT_DB`).
pub const AIM_DB: f64 = 0.1;

/// The first run's share of a run's length.
pub const FIRST: f64 = 0.8;

/// Each move's continued run, as a share of a run's length.
pub const MOVE: f64 = 0.2;

/// The learning rates of a continued run after a large cut ([`LARGE_CUT`]), as a share of
/// a fresh run's; its schedule is otherwise a fresh run's (noisy reads, then the rounded
/// tail).
pub const CONTINUE_LR: f32 = 0.5;

/// The learning rates of a continued run after a small cut (or none: a near miss trained
/// on), as a share of a fresh run's.
pub const FINETUNE_LR: f32 = 0.25;

/// The share of a continued run after a small cut on rounded latent reads (straight-through,
/// `TrainConfig::straight_through_fraction`; a fresh run has 0.15): the model it continues
/// already ends on rounded reads, and a small cut needs a tenth of noisy reads at most
/// (`docs/results/experiments/2026-12-25-rate-search-constants.md`).
pub const FINETUNE_ROUNDED: f32 = 0.9;

/// A move that takes out more than this share of the rate is a large cut, which needs the
/// noisy reads and the higher learning rates to recover (`docs/results/experiments/2026-12-25-rate-search-constants.md`).
pub const LARGE_CUT: f64 = 0.25;

/// How far short a trial after a large cut ([`LARGE_CUT`]) may be and still train on
/// (finetune) rather than go back, dB: its run has a fresh run's schedule, which ends
/// short of what the finetune after it gains
/// (`docs/results/experiments/2026-12-24-rate-control-large-cut-near-miss.md`).
pub const LARGE_CUT_NEAR_DB: f64 = 0.5;

/// The whole search's time, in runs.
pub(super) const TOTAL: f64 = 2.0;

/// Where a fresh run after a first one short of the target aims, over the target, in dB
/// (moves then take channels out).
pub const OVER_DB: f64 = 0.5;

/// The slope of PSNR in the rate that sets a fresh run's rate, dB per doubling: between
/// runs of equal time, lower than between converged ones (`docs/results/experiments/2026-12-25-rate-search-constants.md`), and a fresh run that
/// lands short leaves only a continued run to close the gap.
pub const RESTART_SLOPE_DB: f64 = 2.5;

/// Prior slope of PSNR in the rate, dB per doubling (the shared sets' slope from 0.5 to
/// 1.0 BPPC).
pub const PRIOR_SLOPE_DB: f64 = 5.0;

/// A continued run's learning rates (as a share of a fresh run's) and, when it differs from
/// the run's own, its share on rounded reads, after a move that took out `cut` of the rate
/// (0: trained on as it is).
pub(super) fn continued_schedule(cut: f64) -> (f32, Option<f32>) {
    if cut > LARGE_CUT {
        (CONTINUE_LR, None)
    } else {
        (FINETUNE_LR, Some(FINETUNE_ROUNDED))
    }
}

/// Whether the search's next trial is the one fresh run at a higher rate: after a trial
/// short of the target (`margin` negative) when none has reached it (`reached`) and no
/// fresh run was made yet (`restarted`). A move that misses after a trial reached goes back
/// to that trial's model instead.
pub(super) fn fresh_run_next(margin: f64, reached: bool, restarted: bool) -> bool {
    margin < 0.0 && !reached && !restarted
}

/// Whether a trial `margin` dB from the target (short: negative) trains on as it is for one
/// move rather than going back to the smallest model that reached: when it missed by less
/// than [`ACCEPT_DB`] (after a large cut, [`LARGE_CUT_NEAR_DB`]) just after a move took out
/// `cut` of the rate (0: none, it was trained on as it was), and a model reached before
/// (`reached`). Each continued run gains back some of what its removals cost
/// (`docs/results/experiments/2026-12-25-rate-search-constants.md`).
pub(super) fn near_miss(margin: f64, cut: f64, reached: bool) -> bool {
    let window = if cut > LARGE_CUT {
        LARGE_CUT_NEAR_DB
    } else {
        ACCEPT_DB
    };
    cut > 0.0 && reached && (-window..0.0).contains(&margin)
}

/// The seconds of one run: its time budget (or the default one for the set's size); a
/// step run's, as it comes (no bound: the moves are then bounded by their count).
pub(super) fn run_seconds(options: &Options, data: &TextureSetData) -> f64 {
    options
        .train
        .budget(data.width, data.height)
        .map_or(f64::INFINITY, |b| b.as_secs_f64())
}

/// `options` for `length` of a run (its time budget, or its steps when it has no budget),
/// learning rates times `lr`, with no target.
pub(super) fn share_of(options: &Options, data: &TextureSetData, length: f64, lr: f64) -> Options {
    let mut o = options.clone();
    o.target = None;
    let t = &mut o.train;
    t.lr_latents *= lr as f32;
    t.lr_network *= lr as f32;
    if let Some(budget) = t.budget(data.width, data.height) {
        t.time_budget = Some(budget.mul_f64(length));
    }
    t.steps = t
        .steps
        .map(|n| ((f64::from(n) * length).ceil() as u32).max(1));
    o
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_small_cut_finetunes_on_rounded_reads_and_a_large_one_trains_as_a_fresh_run() {
        use super::{CONTINUE_LR, FINETUNE_LR, FINETUNE_ROUNDED, continued_schedule};
        assert_eq!(
            continued_schedule(0.0),
            (FINETUNE_LR, Some(FINETUNE_ROUNDED))
        );
        assert_eq!(
            continued_schedule(0.06),
            (FINETUNE_LR, Some(FINETUNE_ROUNDED))
        );
        assert_eq!(continued_schedule(0.64), (CONTINUE_LR, None));
        const { assert!(FINETUNE_LR < CONTINUE_LR && FINETUNE_ROUNDED <= 0.9) };
    }

    #[test]
    fn only_a_search_that_never_reached_restarts_afresh() {
        use super::fresh_run_next;
        assert!(fresh_run_next(-0.5, false, false));
        // A move missed after a trial reached: back to that one, not a fresh run.
        assert!(!fresh_run_next(-0.31, true, false));
        assert!(!fresh_run_next(-0.5, false, true));
        assert!(!fresh_run_next(0.3, false, false));
    }

    #[test]
    fn a_near_miss_trains_on_once_and_a_far_one_goes_back() {
        use super::{ACCEPT_DB, LARGE_CUT, LARGE_CUT_NEAR_DB, near_miss};
        assert!(near_miss(-0.02, 0.06, true));
        // Missed by more than the window, or after training on already, or nothing to go
        // back to (then the search's other rules apply), or not short at all.
        assert!(!near_miss(-0.55, 0.06, true));
        assert!(!near_miss(-0.02, 0.0, true));
        assert!(!near_miss(-0.02, 0.06, false));
        assert!(!near_miss(0.05, 0.06, true));
        // After a large cut the window is wider: MetalPlates006's 0.299 BPPC at 44 dB,
        // 0.27 dB short after a 37% cut, trains on; the same miss after a small cut goes
        // back.
        assert!(near_miss(-0.27, 0.37, true));
        assert!(!near_miss(-0.27, 0.06, true));
        assert!(!near_miss(-0.55, 0.37, true));
        assert!(!near_miss(-0.27, 0.37, false));
        const { assert!(LARGE_CUT_NEAR_DB > ACCEPT_DB && LARGE_CUT < 0.37) };
    }
}
