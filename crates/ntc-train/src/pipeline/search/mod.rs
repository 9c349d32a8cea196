//! Rate control: the smallest file that reaches a quality target, in at most twice the time
//! of one run (`ntc compress --target-psnr DB [--target-psnr-channel NAME=DB]`).
//!
//! A short run cannot tell what a full one will reach (the figures:
//! `docs/results/experiments/2026-12-25-rate-search-constants.md`), so the search measures finished files only, and
//! moves one trained model down in rate:
//!
//! 1. a run of [`FIRST`] of a run's length at the first rate (`--bppc`, or the profile's);
//! 2. if that file is short of the target, one fresh run of the same length at a rate a
//!    low slope ([`RESTART_SLOPE_DB`] per doubling) puts [`OVER_DB`] over it: channels
//!    added to a trained model gained little in a short continued run, and training it on
//!    as it is less, so the search only ever removes channels;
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

mod moves;
mod pricing;
mod rules;

use std::time::Instant;

use anyhow::Result;

use moves::{COARSE_STEP, Plan, plan_removal, plan_resize};
use pricing::Pricing;
pub use rules::{
    ACCEPT_DB, AIM_DB, CONTINUE_LR, FINETUNE_LR, FINETUNE_ROUNDED, FIRST, LARGE_CUT,
    LARGE_CUT_NEAR_DB, MOVE, OVER_DB, PRIOR_SLOPE_DB, RESTART_SLOPE_DB,
};
use rules::{TOTAL, continued_schedule, fresh_run_next, near_miss, run_seconds, share_of};

use super::options::Options;
use super::outcome::{Compressed, Event, Trial};
use super::rate::Rates;
use super::run::{fit_and_pack, fresh_model};
use super::target::QualityTarget;
use crate::io::load::TextureSetData;
use crate::model::{Grid, Model, Shape};

/// [`crate::compress_set`] with a quality target (see the module documentation).
pub(crate) fn compress_to_target(
    data: &TextureSetData,
    options: &Options,
    target: &QualityTarget,
    mut progress: impl FnMut(Event<'_>),
) -> Result<Compressed> {
    target.check(data)?;
    let mut search = Search::first_run(data, options, target, &mut progress)?;
    while search.next_trial()? {}
    Ok(search.finish())
}

/// A search's state between its trials.
struct Search<'a> {
    data: &'a TextureSetData,
    options: &'a Options,
    target: &'a QualityTarget,
    progress: &'a mut dyn FnMut(Event<'_>),
    rates: Rates<'a>,
    /// When the search started, and the seconds of one run (infinite: a step run).
    total: Instant,
    run_seconds: f64,
    /// The first run's options (the whole run's network, at the first run's length).
    first: Options,
    /// The model trained on, and its shape.
    model: Model,
    shape: Shape,
    /// Every trial and its file, in order.
    trials: Vec<Trial>,
    files: Vec<Compressed>,
    /// The latest trial.
    last: Trial,
    /// What a trial costs beyond its training (packing, decoding, measuring), seconds.
    overhead: f64,
    /// PSNR per doubling of the rate, dB: a prior, then what the moves measured.
    slope: f64,
    /// The smallest model that reached the targets so far, to go back to when a move takes
    /// out too much.
    best: Option<(Model, Shape, Trial)>,
    /// Whether the one fresh run at a higher rate was made.
    restarted: bool,
    /// The share of the rate the last trial took out, channels or cells (0: a fresh run,
    /// or a model trained on as it was).
    cut: f64,
    /// Runs' lengths spent, and the seed of the next move's draws.
    spent: f64,
    seed: u64,
}

/// How much time a search has left, and what it allows.
struct Budget {
    /// Runs' lengths left.
    left: f64,
    /// The next move's length (a fifth of a run, the last one what is left if that is at
    /// least half of it); `None`: no time for a move.
    move_length: Option<f64>,
    /// The highest rate seen to miss (and not reached there later): no move goes to it or
    /// below.
    miss: f64,
}

impl<'a> Search<'a> {
    /// Step 1 of the search: the first run, at the first rate (`--bppc`, or the profile's).
    fn first_run(
        data: &'a TextureSetData,
        options: &'a Options,
        target: &'a QualityTarget,
        progress: &'a mut dyn FnMut(Event<'_>),
    ) -> Result<Search<'a>> {
        let total = Instant::now();
        let run_seconds = run_seconds(options, data);
        // The whole run's network, not the shorter first trial's.
        let mut first = share_of(options, data, FIRST, 1.0);
        first.overrides.hidden = Some(options.hidden(data));
        let chosen = first.choose_shape(data)?;
        progress(Event::Shape(&chosen));
        let shape = chosen.shape.clone();
        let model = fresh_model(data, options, &shape);
        let placeholder = Trial {
            bppc: 0.0,
            length: 0.0,
            continued: false,
            channels: (0, 0),
            level0: [(0, 0); 2],
            psnr: 0.0,
            margin: 0.0,
            seconds: 0.0,
            chosen: false,
        };
        let mut search = Search {
            data,
            options,
            target,
            progress,
            rates: options.rates(data),
            total,
            run_seconds,
            first,
            model,
            shape,
            trials: Vec::new(),
            files: Vec::new(),
            last: placeholder,
            overhead: 0.0,
            slope: PRIOR_SLOPE_DB,
            best: None,
            restarted: false,
            cut: 0.0,
            spent: FIRST,
            seed: 0,
        };
        let before = Instant::now();
        let first = search.first.clone();
        search.last = search.measure(&first, FIRST, false)?;
        search.overhead = (before.elapsed().as_secs_f64() - search.last.seconds).max(0.0);
        search.keep();
        Ok(search)
    }

    /// Step 2: the next trial, a fresh run or a move between rates, each measured on its file.
    /// `false`: the search is over.
    fn next_trial(&mut self) -> Result<bool> {
        if (0.0..=ACCEPT_DB).contains(&self.last.margin) {
            return Ok(false);
        }
        self.seed += 1;
        let budget = self.budget();
        let fits = |length: f64| length <= budget.left + 1e-9;
        if fresh_run_next(self.last.margin, self.best.is_some(), self.restarted) && fits(FIRST) {
            return self.fresh_run();
        }
        let near_miss = near_miss(self.last.margin, self.cut, self.best.is_some());
        if self.last.margin < 0.0 && self.best.is_some() && !near_miss {
            // A move took out too much: back to the smallest model that reached, to take
            // out fewer (above the rate that missed).
            let (m, s, t) = self.best.clone().expect("checked");
            (self.model, self.shape, self.last) = (m, s, t);
        }
        let Some((plan, length)) = self.plan(near_miss, &budget) else {
            return Ok(false);
        };
        self.make_move(plan, length)?;
        Ok(true)
    }

    /// The time left for the next run, with its pricing and measuring: by its share of a
    /// run, and with a time budget by the clock too.
    fn budget(&self) -> Budget {
        let elapsed = self.total.elapsed().as_secs_f64();
        let left = if self.run_seconds.is_infinite() {
            TOTAL - self.spent
        } else {
            (TOTAL - self.spent)
                .min((TOTAL * self.run_seconds - elapsed - 2.0 * self.overhead) / self.run_seconds)
        };
        let trials = &self.trials;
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
        Budget {
            left,
            move_length: (left >= MOVE / 2.0).then(|| MOVE.min(left)),
            miss,
        }
    }

    /// The one fresh run, at a rate that should land over the target, which moves then
    /// trim: short, and no trial reached, where channels added to a trained model barely
    /// help in a short continued run, nor does training it on (`docs/results/experiments/2026-12-25-rate-search-constants.md`). A move that
    /// misses after one reached goes back to that one instead. `false`: no shape fits that
    /// rate, and the search is over.
    fn fresh_run(&mut self) -> Result<bool> {
        (self.restarted, self.spent) = (true, self.spent + FIRST);
        let last = &self.last;
        let aim = last.bppc * 2f64.powf((OVER_DB - last.margin) / RESTART_SLOPE_DB);
        let (_, highest) = self.rates.range(&self.shape.hidden);
        let aim = aim.min(last.bppc * 4.0).min(highest * 0.97);
        let Ok(fitted) = self.rates.fit(aim, 0.1, &self.shape.hidden) else {
            return Ok(false);
        };
        self.shape = fitted.shape;
        self.model = fresh_model(self.data, self.options, &self.shape);
        let mut o = self.first.clone();
        o.bppc = Some((fitted.bppc * 1000.0).round() / 1000.0);
        let t = self.measure(&o, FIRST, false)?;
        self.last = t;
        self.keep();
        Ok(true)
    }

    /// The next move's plan and length; `None`: no time for one, or no smaller step fits.
    fn plan(&self, near_miss: bool, budget: &Budget) -> Option<(Plan, f64)> {
        if near_miss {
            return Some((Plan::Remove(Vec::new()), budget.move_length?));
        }
        if self.last.margin < 0.0 {
            // Short after the fresh run: the model trains on as it is, for two moves' time
            // or what is left (a little is better than nothing).
            let length = budget.left.min(2.0 * MOVE);
            return (length >= MOVE / 2.0).then(|| (Plan::Remove(Vec::new()), length));
        }
        // No time for a move: no pricing of the channels either.
        let length = budget.move_length?;
        let (model, shape, rates) = (&self.model, &self.shape, &self.rates);
        let aim = self.last.bppc * 2f64.powf((AIM_DB - self.last.margin) / self.slope);
        let pricing = Pricing::new(model, self.data, self.options.train.seed + self.seed);
        let planned = plan_removal(model, shape, &pricing, rates, aim, budget.miss);
        // Where no channel can go (the next step would reach a rate seen to miss, or none
        // is left), or the one channel that would is a coarse step, a finer step: one grid
        // of level 0 resampled smaller.
        let coarse = planned.as_ref().is_some_and(|list| {
            let (c0, c1) = (shape.c0, shape.c1);
            let after = match list.as_slice() {
                [(Grid::G0, _)] => (c0 - 1, c1),
                [(Grid::G1, _)] => (c0, c1 - 1),
                _ => return false,
            };
            let rate_with = |c| rates.with_channels(model, &shape.hidden, c);
            1.0 - rate_with(after) / rate_with((c0, c1)) > COARSE_STEP
        });
        let finer = (planned.is_none() || coarse)
            .then(|| plan_resize(model, shape, &pricing, rates, aim, budget.miss))
            .flatten();
        match (planned, finer) {
            (_, Some((grid, w, h))) => Some((Plan::Resize(grid, w, h), length)),
            (Some(list), None) => Some((Plan::Remove(list), length)),
            (None, None) => None,
        }
    }

    /// Applies `plan` to the model, trains it on for `length` of a run on the schedule the
    /// cut calls for, and measures it.
    fn make_move(&mut self, plan: Plan, length: f64) -> Result<()> {
        self.spent += length;
        let removed = !plan.is_empty();
        match plan {
            Plan::Remove(list) => {
                for (grid, k) in list {
                    self.model.remove_channel(grid, k);
                }
            }
            Plan::Resize(grid, w, h) => self.model.resize_grid(0, grid, w, h),
        }
        self.shape.c0 = self.model.grid_channels(Grid::G0);
        self.shape.c1 = self.model.grid_channels(Grid::G1);
        let rate = self
            .rates
            .of_layout(&self.model.layout(), &self.shape.hidden);
        self.cut = if removed {
            1.0 - rate / self.last.bppc
        } else {
            0.0
        };
        let (lr, rounded) = continued_schedule(self.cut);
        let mut o = share_of(self.options, self.data, length, f64::from(lr));
        if let Some(share) = rounded {
            o.train.straight_through_fraction = share;
            o.train.finetune_fraction = 0.0;
        }
        // The metadata's profile: the rate the shape gives.
        o.bppc = Some((rate * 1000.0).round() / 1000.0);
        let before = Instant::now();
        let t = self.measure(&o, length, true)?;
        self.overhead = self
            .overhead
            .max(before.elapsed().as_secs_f64() - t.seconds);
        // The slope the move measured (the continued run's own gain makes it read low: it
        // is only a guide to the next move).
        let octaves = (t.bppc / self.last.bppc).log2();
        if octaves.abs() > 1e-3 {
            let measured = (t.margin - self.last.margin) / octaves;
            if measured.is_finite() {
                self.slope = measured.clamp(2.0, 12.0);
            }
        }
        self.last = t;
        self.keep();
        Ok(())
    }

    /// Trains the model under `o`, packs and measures it, and records the trial.
    fn measure(&mut self, o: &Options, length: f64, continued: bool) -> Result<Trial> {
        let (data, progress) = (self.data, &mut *self.progress);
        let c = fit_and_pack(data, o, &mut self.model, |p| progress(Event::Training(p)))?;
        let model = &self.model;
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
            margin: self.target.margin(data, &c),
            seconds: c.seconds,
            chosen: false,
        };
        (self.progress)(Event::Trial(&trial));
        self.trials.push(trial.clone());
        self.files.push(c);
        Ok(trial)
    }

    /// Keeps the model as the best when the latest trial reached the targets at a smaller
    /// rate.
    fn keep(&mut self) {
        let t = &self.last;
        if t.margin >= 0.0 && self.best.as_ref().is_none_or(|(_, _, b)| t.bppc < b.bppc) {
            self.best = Some((self.model.clone(), self.shape.clone(), t.clone()));
        }
    }

    /// Step 3: the smallest file that reached every target, or the best.
    fn finish(mut self) -> Compressed {
        let trials = &mut self.trials;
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
        let mut file = self.files.swap_remove(pick);
        file.trials = std::mem::take(&mut self.trials);
        file.seconds = self.total.elapsed().as_secs_f64();
        file
    }
}
