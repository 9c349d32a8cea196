//! Rate control: the smallest file that reaches a quality target, in at most twice the time
//! of one run (`ntc compress --target-psnr DB [--target-psnr-channel NAME=DB]`).
//!
//! A short run cannot tell what a full one will reach (on this project's machine the gain
//! of a run's last three quarters was 1 to 4 times that of the doubling before, and a
//! larger shape scores no better than a smaller one early on), so the search measures
//! finished files only, and moves one trained model down in rate:
//!
//! 1. a run of [`FIRST`] of a run's length at the first rate (`--bppc`, or the profile's);
//! 2. if that file is short of the target, one fresh run of the same length at a rate a
//!    low slope ([`RESTART_SLOPE_DB`] per doubling) puts [`OVER_DB`] over it: channels
//!    added to a trained model gained little in a short continued run (measured: +0.2 dB
//!    for 30% more rate), and training it on as it is less (+0.06 dB for 0.4 of a run), so
//!    the search only ever removes channels;
//! 3. while the file is more than [`ACCEPT_DB`] over the target: latent channels are taken
//!    out of the model (those whose loss per bit saved is least, priced by setting each to
//!    its mean on a sample of texels), as many as bring the rate nearest the one the slope
//!    says will leave [`AIM_DB`] over it (a prior of [`PRIOR_SLOPE_DB`] per doubling, then
//!    the slope the moves measured), and the model is trained on for [`MOVE`] of a run's
//!    length (the last move, for what is left if that is at least half of it) at
//!    [`CONTINUE_LR`] of the learning rates on a fresh run's schedule after a cut of more
//!    than [`LARGE_CUT`] of the rate, else at [`FINETUNE_LR`] of them with all but a tenth
//!    on rounded reads ([`FINETUNE_ROUNDED`]), packed and measured; a move that misses by
//!    less than [`ACCEPT_DB`] (after a large cut, [`LARGE_CUT_NEAR_DB`]) trains on as it is
//!    for one move, and one that misses by more (or still misses) goes back to the smallest
//!    model that reached and takes out fewer; no move goes to a rate at or below one seen
//!    to miss; where no channel can go without that (or none is left), the move resamples
//!    level 0's G0 or G1 to fewer cells instead (whichever loses least per bit saved, at
//!    the size nearest the aimed rate: a step of a cell row, where one channel can be 17%
//!    of the rate); a fresh run still short trains on as it is for the time left;
//! 4. the file is the smallest that reached every target, or, if none did, the best.
//!
//! A file's quality is measured on the finished file, so the result reaches the target
//! unless no trial did; what is left over it is what the last moves' steps leave (a channel,
//! 3 to 17% of the rate, then a resize between the rates that reached and missed) and what
//! the continued runs gain besides. The trials stop before they would pass twice one run's
//! length (and, with a time budget, twice its time). Every trial is reported.

use anyhow::{Result, bail, ensure};
use ntc_format::GridShape;

use crate::compress::{Compressed, Event, Options, fit_and_pack, fresh_model};
use crate::load::TextureSetData;
use crate::model::{Grid, Model};
use crate::profile::Shape;
use crate::rng::Rng;

/// What a file must reach: a pooled PSNR, and PSNRs of channels that matter.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct QualityTarget {
    /// Pooled PSNR over every channel and mip that counts, in dB.
    pub psnr: Option<f64>,
    /// `(name, dB)`: a channel by its name (`normal.x`), or every channel of a map by the
    /// map's name (`normal`: `normal.x`, `normal.y`, `normal.z`), each at least `dB`.
    pub channels: Vec<(String, f64)>,
}

/// A file this far over its target (or less) ends the search, in dB.
pub const ACCEPT_DB: f64 = 0.2;

/// Where a move aims, over the target, in dB (inside `0..=ACCEPT_DB`).
const AIM_DB: f64 = 0.1;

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
/// already ends on rounded reads, and a small cut needs a tenth of noisy reads at most.
/// Measured on Ground048 at 32.93 dB (120 s, seed 1): its first move, 0.995 to 0.935 BPPC,
/// lost 1.13 dB with a fresh run's schedule at half the learning rates, 0.60 dB with this
/// share at half, 0.50 dB at a quarter, and the near miss after it then gained 0.07 dB
/// where MetalPlates006's had lost 0.60 on a fresh run's schedule.
pub const FINETUNE_ROUNDED: f32 = 0.9;

/// A move that takes out more than this share of the rate is a large cut, which needs the
/// noisy reads and the higher learning rates to recover: MetalPlates006's move from 0.507
/// to 0.181 BPPC (64%) scored 42.41 dB on a fresh run's schedule at half the rates and 40.52
/// on the small cut's.
pub const LARGE_CUT: f64 = 0.25;

/// How far short a trial after a large cut ([`LARGE_CUT`]) may be and still train on
/// (finetune) rather than go back, dB: its run has a fresh run's schedule, which ends
/// short of what the finetune after it gains. On MetalPlates006 (120 s), the finetunes
/// after large cuts gained 0.85 dB (0.181 BPPC at 42 dB, trained on as it was) and 1.14 dB
/// (0.507 to 0.477 BPPC at 44 dB, taking out one more channel); its 0.299 BPPC at 44 dB,
/// 0.27 dB short after a 37% cut, went back and the search ended at 0.477 BPPC, 1.43 dB
/// over.
pub const LARGE_CUT_NEAR_DB: f64 = 0.5;

/// The whole search's time, in runs.
const TOTAL: f64 = 2.0;

/// Where a fresh run after a first one short of the target aims, over the target, in dB
/// (moves then take channels out).
const OVER_DB: f64 = 0.5;

/// The slope of PSNR in the rate that sets a fresh run's rate, dB per doubling: between
/// runs of equal time, lower than between converged ones (measured on Rock029 at 96 s:
/// 2 dB for 1.024 against 1.262 BPPC; at 32 s, under 1), and a fresh run that lands short
/// leaves only a continued run to close the gap.
const RESTART_SLOPE_DB: f64 = 2.5;

/// Prior slope of PSNR in the rate, dB per doubling (the shared sets: 4 to 6 dB from 0.5
/// to 1.0 BPPC).
const PRIOR_SLOPE_DB: f64 = 5.0;

/// One run made to find the rate.
#[derive(Clone, Debug, PartialEq)]
pub struct Trial {
    /// The rate of its file, BPPC.
    pub bppc: f64,
    /// Its length, as a share of a full run.
    pub length: f64,
    /// Whether it continued the previous trial's model (with channels taken out or added)
    /// rather than starting afresh.
    pub continued: bool,
    /// Latent channels per G0 and G1 cell.
    pub channels: (u32, u32),
    /// The cells across and down of level 0's G0 and G1 (smaller than the profile's layout
    /// after a move that resized one, [`Model::resize_grid`]).
    pub level0: [(u32, u32); 2],
    /// Its pooled PSNR, dB.
    pub psnr: f64,
    /// Its worst shortfall over the targets, dB (positive: every target reached).
    pub margin: f64,
    /// Its wall time, seconds.
    pub seconds: f64,
    /// Whether its file is the result.
    pub chosen: bool,
}

impl QualityTarget {
    /// Checks the target against `data`'s channels.
    ///
    /// # Errors
    /// No target at all, a PSNR that is not a finite positive number, or a name that is
    /// neither a channel nor a map (naming the channels there are).
    pub fn check(&self, data: &TextureSetData) -> Result<()> {
        ensure!(
            self.psnr.is_some() || !self.channels.is_empty(),
            "a quality target needs --target-psnr or --target-psnr-channel"
        );
        for db in self.psnr.iter().chain(self.channels.iter().map(|(_, d)| d)) {
            ensure!(
                db.is_finite() && *db > 0.0,
                "a target PSNR must be a positive number of dB, not {db}"
            );
        }
        for (name, _) in &self.channels {
            if self.indices(data, name).is_empty() {
                let names: Vec<&str> = data.channels.iter().map(|c| c.name.as_str()).collect();
                bail!(
                    "--target-psnr-channel {name:?}: the set has no such channel or map (its channels: {})",
                    names.join(", ")
                );
            }
        }
        Ok(())
    }

    fn indices(&self, data: &TextureSetData, name: &str) -> Vec<usize> {
        let prefix = format!("{name}.");
        data.channels
            .iter()
            .enumerate()
            .filter(|(_, c)| c.name == name || c.name.starts_with(&prefix))
            .map(|(i, _)| i)
            .collect()
    }

    /// The worst shortfall of `c` over the targets, dB (positive: all reached).
    pub fn margin(&self, data: &TextureSetData, c: &Compressed) -> f64 {
        let mut m = self.psnr.map_or(f64::INFINITY, |t| c.quality.psnr - t);
        for (name, t) in &self.channels {
            for i in self.indices(data, name) {
                m = m.min(c.quality.psnr_per_channel[i] - t);
            }
        }
        m
    }
}

/// [`crate::compress_set`] with a quality target (see the module documentation).
pub(crate) fn compress_to_target(
    data: &TextureSetData,
    options: &Options,
    target: &QualityTarget,
    mut progress: impl FnMut(Event<'_>),
) -> Result<Compressed> {
    target.check(data)?;
    let total = std::time::Instant::now();
    let run_seconds = run_seconds(options, data);
    let rate_of = options.rate_of(data);
    let layout_rate = options.layout_rate(data);

    // 1. The first run.
    // The whole run's network, not the shorter first trial's.
    let mut first = share_of(options, data, FIRST, 1.0);
    first.overrides.hidden = Some(options.hidden(data));
    let chosen = first.choose_shape(data)?;
    progress(Event::Shape(&chosen));
    let mut shape = chosen.shape.clone();
    let mut model = fresh_model(data, options, &shape);
    // Every trial and its file, in order.
    let mut trials: Vec<Trial> = Vec::new();
    let mut files: Vec<Compressed> = Vec::new();
    let measure = |trials: &mut Vec<Trial>,
                   files: &mut Vec<Compressed>,
                   model: &mut Model,
                   o: &Options,
                   length: f64,
                   continued: bool,
                   progress: &mut dyn FnMut(Event<'_>)|
     -> Result<Trial> {
        let c = fit_and_pack(data, o, model, |p| progress(Event::Training(p)))?;
        let trial = Trial {
            bppc: ntc_format::bppc(c.bytes, data.width, data.height, data.channel_count()),
            length,
            continued,
            channels: (model.grid_channels(Grid::G0), model.grid_channels(Grid::G1)),
            level0: {
                let l = &model.levels[0];
                [(l.g0.width, l.g0.height), (l.g1.width, l.g1.height)]
            },
            psnr: c.quality.psnr,
            margin: target.margin(data, &c),
            seconds: c.seconds,
            chosen: false,
        };
        progress(Event::Trial(&trial));
        trials.push(trial.clone());
        files.push(c);
        Ok(trial)
    };
    let before = std::time::Instant::now();
    let mut last = measure(
        &mut trials,
        &mut files,
        &mut model,
        &first,
        FIRST,
        false,
        &mut progress,
    )?;
    // What a trial costs beyond its training (packing, decoding, measuring).
    let mut overhead = (before.elapsed().as_secs_f64() - last.seconds).max(0.0);

    // 2. Moves between rates, each measured on its file.
    let mut slope = PRIOR_SLOPE_DB;
    // The smallest model that reached the targets so far, to go back to when a move takes
    // out too much.
    let mut best: Option<(Model, Shape, Trial)> = None;
    keep(&mut best, &model, &shape, &last);
    let mut restarted = false;
    // The share of the rate the last trial took out, channels or cells (0: a fresh run, or
    // a model trained on as it was).
    let mut cut = 0.0;
    // Runs' lengths spent, and the seed of the next move's draws.
    let (mut spent, mut seed) = (FIRST, 0u64);
    loop {
        if (0.0..=ACCEPT_DB).contains(&last.margin) {
            break;
        }
        seed += 1;
        // The next run, with its pricing and measuring, must end within the total: by its
        // share of a run, and with a time budget by the clock too.
        let elapsed = total.elapsed().as_secs_f64();
        let left = if run_seconds.is_infinite() {
            TOTAL - spent
        } else {
            (TOTAL - spent).min((TOTAL * run_seconds - elapsed - 2.0 * overhead) / run_seconds)
        };
        let fits = |length: f64| length <= left + 1e-9;
        // A move's length: a fifth of a run, the last one what is left if that is at least
        // half of it (so that the rest is not lost to the trials' overhead).
        let move_length = (left >= MOVE / 2.0).then(|| MOVE.min(left));
        // A move never goes to a rate at or below one seen to miss (and not reached there
        // later).
        let miss = trials
            .iter()
            .filter(|t| {
                t.margin < 0.0
                    && !trials
                        .iter()
                        .any(|u| u.margin >= 0.0 && (u.bppc - t.bppc).abs() < 1e-9)
            })
            .map(|t| t.bppc)
            .fold(0.0, f64::max);
        if fresh_run_next(last.margin, best.is_some(), restarted) && fits(FIRST) {
            // Short, and no trial reached: channels added to a trained model barely help in
            // a short continued run (measured: a quarter of a dB for 30% more rate), nor does
            // training it on (0.06 dB for 0.4 of a run), so a fresh run at a rate that should
            // land over the target, which moves then trim. (A move that misses after one
            // reached goes back to that one instead, below: Rock029 at 35 dB once spent 0.8
            // of a run on a fresh run at 1.084 BPPC after 0.995 had reached and 0.875 missed.)
            (restarted, spent) = (true, spent + FIRST);
            let aim = last.bppc * 2f64.powf((OVER_DB - last.margin) / RESTART_SLOPE_DB);
            let (_, highest) = crate::profile::rate_range(&shape.hidden, &rate_of);
            let aim = aim.min(last.bppc * 4.0).min(highest * 0.97);
            let Ok(fitted) = options.fit_rate(data, aim, 0.1, &shape.hidden) else {
                break;
            };
            shape = fitted.shape;
            model = fresh_model(data, options, &shape);
            let mut o = first.clone();
            o.bppc = Some((fitted.bppc * 1000.0).round() / 1000.0);
            let t = measure(
                &mut trials,
                &mut files,
                &mut model,
                &o,
                FIRST,
                false,
                &mut progress,
            )?;
            keep(&mut best, &model, &shape, &t);
            last = t;
            continue;
        }
        let near_miss = near_miss(last.margin, cut, best.is_some());
        if last.margin < 0.0 && best.is_some() && !near_miss {
            // A move took out too much: back to the smallest model that reached, to take
            // out fewer (above the rate that missed).
            let (m, s, t) = best.clone().expect("checked");
            (model, shape, last) = (m, s, t);
        }
        let (plan, length) = if near_miss {
            let Some(length) = move_length else { break };
            (Plan::Remove(Vec::new()), length)
        } else if last.margin < 0.0 {
            // Short after the fresh run: the model trains on as it is, for two moves' time
            // or what is left (a little is better than nothing).
            let length = left.min(2.0 * MOVE);
            if length < MOVE / 2.0 {
                break;
            }
            (Plan::Remove(Vec::new()), length)
        } else {
            // No time for a move: no pricing of the channels either.
            let Some(length) = move_length else { break };
            let aim = last.bppc * 2f64.powf((AIM_DB - last.margin) / slope);
            let pricing = Pricing::new(&model, data, options.train.seed + seed);
            let planned = plan_removal(&model, &shape, &pricing, &layout_rate, aim, miss);
            // Where no channel can go (the next step would reach a rate seen to miss, or
            // none is left), or the one channel that would is a coarse step, a finer step:
            // one grid of level 0 resampled smaller.
            let coarse = planned.as_ref().is_some_and(|list| {
                let (c0, c1) = (shape.c0, shape.c1);
                let after = match list.as_slice() {
                    [(Grid::G0, _)] => (c0 - 1, c1),
                    [(Grid::G1, _)] => (c0, c1 - 1),
                    _ => return false,
                };
                let rate_with = |c| rate_with_channels(&model, &layout_rate, &shape.hidden, c);
                1.0 - rate_with(after) / rate_with((c0, c1)) > COARSE_STEP
            });
            let finer = (planned.is_none() || coarse)
                .then(|| plan_resize(&model, &shape, &pricing, &layout_rate, aim, miss))
                .flatten();
            match (planned, finer) {
                (_, Some((grid, w, h))) => (Plan::Resize(grid, w, h), length),
                (Some(list), None) => (Plan::Remove(list), length),
                (None, None) => break,
            }
        };
        spent += length;
        let removed = !plan.is_empty();
        match plan {
            Plan::Remove(list) => {
                for (grid, k) in list {
                    model.remove_channel(grid, k);
                }
            }
            Plan::Resize(grid, w, h) => model.resize_grid(0, grid, w, h),
        }
        shape.c0 = model.grid_channels(Grid::G0);
        shape.c1 = model.grid_channels(Grid::G1);
        let rate = layout_rate(&model.layout(), &shape.hidden);
        cut = if removed { 1.0 - rate / last.bppc } else { 0.0 };
        let (lr, rounded) = continued_schedule(cut);
        let mut o = share_of(options, data, length, f64::from(lr));
        if let Some(share) = rounded {
            o.train.straight_through_fraction = share;
            o.train.finetune_fraction = 0.0;
        }
        // The metadata's profile: the rate the shape gives.
        o.bppc = Some((rate * 1000.0).round() / 1000.0);
        let before = std::time::Instant::now();
        let t = measure(
            &mut trials,
            &mut files,
            &mut model,
            &o,
            length,
            true,
            &mut progress,
        )?;
        overhead = overhead.max(before.elapsed().as_secs_f64() - t.seconds);
        // The slope the move measured (the continued run's own gain makes it read low: it
        // is only a guide to the next move).
        let octaves = (t.bppc / last.bppc).log2();
        if octaves.abs() > 1e-3 {
            let measured = (t.margin - last.margin) / octaves;
            if measured.is_finite() {
                slope = measured.clamp(2.0, 12.0);
            }
        }
        keep(&mut best, &model, &shape, &t);
        last = t;
    }

    // 3. The smallest file that reached every target, or the best.
    let pick = trials
        .iter()
        .enumerate()
        .filter(|(_, t)| t.margin >= 0.0)
        .min_by(|a, b| a.1.bppc.total_cmp(&b.1.bppc))
        .or_else(|| {
            trials
                .iter()
                .enumerate()
                .max_by(|a, b| a.1.margin.total_cmp(&b.1.margin))
        })
        .map(|(i, _)| i)
        .expect("at least the first trial");
    trials[pick].chosen = true;
    let mut file = files.swap_remove(pick);
    file.trials = trials;
    file.seconds = total.elapsed().as_secs_f64();
    Ok(file)
}

/// A continued run's learning rates (as a share of a fresh run's) and, when it differs from
/// the run's own, its share on rounded reads, after a move that took out `cut` of the rate
/// (0: trained on as it is).
fn continued_schedule(cut: f64) -> (f32, Option<f32>) {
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
fn fresh_run_next(margin: f64, reached: bool, restarted: bool) -> bool {
    margin < 0.0 && !reached && !restarted
}

/// Whether a trial `margin` dB from the target (short: negative) trains on as it is for one
/// move rather than going back to the smallest model that reached: when it missed by less
/// than [`ACCEPT_DB`] (after a large cut, [`LARGE_CUT_NEAR_DB`]) just after a move took out
/// `cut` of the rate (0: none, it was trained on as it was), and a model reached before
/// (`reached`). Each continued run gains back some of what its removals cost:
/// MetalPlates006 at 42 dB missed by 0.02 dB at 0.151 BPPC, and going back ended at 0.181
/// BPPC, 1.32 dB over.
fn near_miss(margin: f64, cut: f64, reached: bool) -> bool {
    let window = if cut > LARGE_CUT {
        LARGE_CUT_NEAR_DB
    } else {
        ACCEPT_DB
    };
    cut > 0.0 && reached && (-window..0.0).contains(&margin)
}

/// Keeps `model` as `best` when its trial reached the targets at a smaller rate.
fn keep(best: &mut Option<(Model, Shape, Trial)>, model: &Model, shape: &Shape, t: &Trial) {
    if t.margin >= 0.0 && best.as_ref().is_none_or(|(_, _, b)| t.bppc < b.bppc) {
        *best = Some((model.clone(), shape.clone(), t.clone()));
    }
}

/// What a move does to the model before it trains on.
enum Plan {
    /// Takes out these channels (none: trains on as it is).
    Remove(Vec<(Grid, u32)>),
    /// Resamples level 0's grid to this many cells across and down.
    Resize(Grid, u32, u32),
}

impl Plan {
    fn is_empty(&self) -> bool {
        matches!(self, Plan::Remove(list) if list.is_empty())
    }
}

/// The rate of `model`'s layout with `c0`, `c1` channels.
fn rate_with_channels(
    model: &Model,
    layout_rate: &impl Fn(&[[GridShape; 2]], &[usize]) -> f64,
    hidden: &[usize],
    (c0, c1): (u32, u32),
) -> f64 {
    let mut layout = model.layout();
    for [g0, g1] in &mut layout {
        (g0.channels, g1.channels) = (c0, c1);
    }
    layout_rate(&layout, hidden)
}

/// The channels to take out so that the rate falls to `aim` (at least one, and never to a
/// rate at or below `miss`): the ones whose loss per bit saved is least. `None`: none can go.
fn plan_removal(
    model: &Model,
    shape: &Shape,
    pricing: &Pricing,
    layout_rate: &impl Fn(&[[GridShape; 2]], &[usize]) -> f64,
    aim: f64,
    miss: f64,
) -> Option<Vec<(Grid, u32)>> {
    let costs = pricing.channel_costs(model);
    let rate_of = |s: &Shape| rate_with_channels(model, layout_rate, &s.hidden, (s.c0, s.c1));
    let rate = rate_of(shape);
    let step = |grid: Grid| {
        let mut s = shape.clone();
        match grid {
            Grid::G0 => s.c0 -= 1,
            Grid::G1 => s.c1 -= 1,
        }
        rate - rate_of(&s)
    };
    let (bits0, bits1) = (step(Grid::G0), step(Grid::G1));
    let mut order: Vec<(Grid, u32, f64)> = costs
        .into_iter()
        .map(|(g, k, c)| (g, k, c / if g == Grid::G0 { bits0 } else { bits1 }))
        .collect();
    order.sort_by(|a, b| a.2.total_cmp(&b.2));
    let mut s = shape.clone();
    // The channels in the order they go, and the rate after each.
    let mut chosen: Vec<(Grid, u32)> = Vec::new();
    let mut rates: Vec<f64> = Vec::new();
    for (grid, k, _) in order {
        let mut next = s.clone();
        match grid {
            Grid::G0 if next.c0 > 1 => next.c0 -= 1,
            Grid::G1 if next.c1 > 1 => next.c1 -= 1,
            _ => continue,
        }
        let r = rate_of(&next);
        if r <= miss * 1.0005 || next.check().is_err() {
            continue;
        }
        s = next;
        chosen.push((grid, k));
        rates.push(r);
        if r <= aim {
            break;
        }
    }
    chosen.truncate(nearest_to_aim(&rates, aim)?);
    // Highest index first, so that each index still names its channel.
    chosen.sort_by_key(|&(_, k)| std::cmp::Reverse(k));
    Some(chosen)
}

/// How many of the removals whose rates (falling, one after each) are `rates` to make: the
/// count whose rate is nearest `aim` by ratio, at least one. A channel's step is 3 to 17% of
/// the rate, so always going to or below the aim would overshoot it by up to a whole step
/// (measured: Bricks075B at 36.57 dB went from +1.45 to -0.55 dB in one move, with no time
/// left to go back). `None`: no removal at all.
fn nearest_to_aim(rates: &[f64], aim: f64) -> Option<usize> {
    let far = |r: f64| (r / aim).ln().abs();
    (1..=rates.len()).min_by(|&a, &b| far(rates[a - 1]).total_cmp(&far(rates[b - 1])))
}

/// A mip's sampled texels, their targets, and each texel's weight in the pooled MSE.
type Sample = (u32, Vec<(u32, u32)>, Vec<f32>, f64);

/// Texels of mip 0 sampled to price the channels (fewer on each coarser mip, in
/// proportion to its area, at least 64).
const COST_TEXELS: u32 = 16384;

/// Prices changes to a model: its pooled MSE on a fixed sample of texels of every mip.
struct Pricing {
    /// Per mip: the texels, their targets, and each texel's weight in the pooled MSE.
    samples: Vec<Sample>,
    /// The network's channels per texel.
    channels: usize,
}

impl Pricing {
    /// [`COST_TEXELS`] texels of mip 0 of `data` and fewer of the others, drawn from `seed`.
    fn new(model: &Model, data: &TextureSetData, seed: u64) -> Pricing {
        let fit = data.network_view();
        let c = model.channels();
        let mut rng = Rng::stream(seed, 0xC057, 0);
        let area = |m: u32| {
            let (w, h) = model.mip_size(m);
            f64::from(w) * f64::from(h)
        };
        let samples = (0..model.mip_count)
            .map(|m| {
                let (w, h) = model.mip_size(m);
                let n = (COST_TEXELS >> (2 * m).min(31)).max(64).min(w * h);
                let texels: Vec<(u32, u32)> =
                    (0..n).map(|_| (rng.below(w), rng.below(h))).collect();
                let target = &fit.mips[m as usize].data;
                let targets = texels
                    .iter()
                    .flat_map(|&(x, y)| {
                        let at = (y as usize * w as usize + x as usize) * c;
                        target[at..at + c].iter().copied()
                    })
                    .collect();
                (m, texels, targets, area(m) / f64::from(n))
            })
            .collect();
        Pricing {
            samples,
            channels: c,
        }
    }

    /// The pooled MSE of `model` on the sample.
    fn mse(&self, model: &Model) -> f64 {
        let c = self.channels;
        let mut work = model.tile_work();
        let mut out = vec![0.0f32; crate::model::TILE * c];
        let (mut sum, mut weight) = (0.0f64, 0.0f64);
        for (m, texels, targets, w) in &self.samples {
            for (t, y) in texels
                .chunks(crate::model::TILE)
                .zip(targets.chunks(crate::model::TILE * c))
            {
                let out = &mut out[..t.len() * c];
                model.forward(*m, t, &mut work, out);
                let e: f64 = out
                    .iter()
                    .zip(y)
                    .map(|(a, b)| f64::from(a - b).powi(2))
                    .sum();
                sum += e * w;
                weight += t.len() as f64 * w;
            }
        }
        sum / weight / c as f64
    }

    /// What each latent channel is worth: the rise of the pooled MSE when the channel is
    /// set to its mean ([`Model::flatten_channel`]).
    fn channel_costs(&self, model: &Model) -> Vec<(Grid, u32, f64)> {
        use rayon::prelude::*;
        let base = self.mse(model);
        let candidates: Vec<(Grid, u32)> = [Grid::G0, Grid::G1]
            .into_iter()
            .flat_map(|g| (0..model.grid_channels(g)).map(move |k| (g, k)))
            .collect();
        candidates
            .into_par_iter()
            .map(|(g, k)| {
                let mut m = model.clone();
                m.flatten_channel(g, k);
                (g, k, (self.mse(&m) - base).max(0.0))
            })
            .collect()
    }
}

/// A single channel's removal that takes out more than this share of the rate is a coarse
/// step, and a resize goes instead where one fits: on MetalPlates006 at 42 dB, four runs
/// took (1, 4) to (1, 3) channels at 0.151 BPPC and missed by 0.17 to 0.43 dB, where (1, 4)
/// with G1 resampled to the same 0.151 reached, +0.13 dB.
const COARSE_STEP: f64 = 0.10;

/// The smallest ratio of the present rate to one seen to miss for which a resize is tried.
const RESIZE_MIN_RATIO: f64 = 1.02;

/// The smallest share of its cells a resize leaves a grid (per move): below it, taking a
/// channel out is the coarser step no longer.
const RESIZE_MIN_CELLS: f64 = 0.5;

/// A step finer than a channel, for when no channel can go (`plan_removal` gave `None`) or
/// the one that would is a coarse step ([`COARSE_STEP`]):
/// level 0's G0 or G1, whichever loses least per bit saved (priced by resampling it), at
/// the size (both axes scaled alike) whose rate is nearest `aim`, above `miss`, and at
/// least [`RESIZE_MIN_CELLS`] of its cells. Level 0 holds 15/16 of each grid's cells, so its
/// size sets the rate almost alone, in steps of a cell row. `None`: no smaller size fits.
fn plan_resize(
    model: &Model,
    shape: &Shape,
    pricing: &Pricing,
    layout_rate: &impl Fn(&[[GridShape; 2]], &[usize]) -> f64,
    aim: f64,
    miss: f64,
) -> Option<(Grid, u32, u32)> {
    let layout = model.layout();
    let rate = layout_rate(&layout, &shape.hidden);
    // Between a rate that reached and one that missed, closer than this says nothing the
    // continued run's own noise does not.
    if rate < miss * RESIZE_MIN_RATIO {
        return None;
    }
    // An aim at or below a rate seen to miss (the moves cost more than the slope says):
    // halfway, by ratio, between it and the present rate.
    let aim = if aim <= miss * 1.0005 {
        (rate * miss).sqrt()
    } else {
        aim
    };
    let base = pricing.mse(model);
    let mut best: Option<(f64, (Grid, u32, u32))> = None;
    for (i, grid) in [Grid::G0, Grid::G1].into_iter().enumerate() {
        let (w, h) = (layout[0][i].width, layout[0][i].height);
        let rate_at = |f: f64| {
            let size = (
                ((f64::from(w) * f).round() as u32).clamp(1, w),
                ((f64::from(h) * f).round() as u32).clamp(1, h),
            );
            let mut l = layout.clone();
            (l[0][i].width, l[0][i].height) = size;
            (size, layout_rate(&l, &shape.hidden))
        };
        // The sizes a row apart, from the present one down to the smallest allowed: the
        // one nearest the aim by ratio, above the miss.
        let floor = RESIZE_MIN_CELLS.sqrt();
        let rows = f64::from(w.max(h));
        let pick = (1..)
            .map(|k| 1.0 - f64::from(k) / rows)
            .take_while(|&f| f >= floor)
            .map(rate_at)
            .filter(|&((sw, sh), r)| {
                (sw, sh) != (w, h)
                    && f64::from(sw * sh) >= RESIZE_MIN_CELLS * f64::from(w * h)
                    && r > miss * 1.0005
                    && r < rate
            })
            .min_by(|a, b| (a.1 / aim).ln().abs().total_cmp(&(b.1 / aim).ln().abs()));
        let Some(((sw, sh), r)) = pick else { continue };
        let mut m = model.clone();
        m.resize_grid(0, grid, sw, sh);
        let cost = (pricing.mse(&m) - base).max(0.0) / (rate - r);
        if best.as_ref().is_none_or(|(c, _)| cost < *c) {
            best = Some((cost, (grid, sw, sh)));
        }
    }
    best.map(|(_, plan)| plan)
}

/// The seconds of one run: its time budget (or the default one for the set's size); a
/// step run's, as it comes (no bound: the moves are then bounded by their count).
fn run_seconds(options: &Options, data: &TextureSetData) -> f64 {
    options
        .train
        .budget(data.width, data.height)
        .map_or(f64::INFINITY, |b| b.as_secs_f64())
}

/// `options` for `length` of a run (its time budget, or its steps when it has no budget),
/// learning rates times `lr`, with no target.
fn share_of(options: &Options, data: &TextureSetData, length: f64, lr: f64) -> Options {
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
    use super::nearest_to_aim;

    #[test]
    fn a_move_stops_at_the_count_nearest_its_aim() {
        // Bricks075B's move: 1.543 BPPC, aim 1.279; one, two, three G0 channels out.
        let rates = [1.423, 1.303, 1.184];
        assert_eq!(nearest_to_aim(&rates, 1.279), Some(2));
        // Nearer the lower rate: all three.
        assert_eq!(nearest_to_aim(&rates, 1.2), Some(3));
        // The aim above the first removal's rate: still one out.
        assert_eq!(nearest_to_aim(&rates, 1.5), Some(1));
        assert_eq!(nearest_to_aim(&[], 1.0), None);
    }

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
