//! Rate control: the smallest file that reaches a quality target, in at most twice the time
//! of one run (`ntc compress --target-psnr DB [--target-psnr-channel NAME=DB]`).
//!
//! PSNR grows about linearly with the logarithm of the rate, and with the logarithm of the
//! training time. So three short trials measure the two slopes on this set, and one full run
//! is made at the rate they predict:
//!
//! 1. the first rate (`--bppc`, or the profile's) for 1/8 of the run's length, then
//! 2. the same rate for 1/4: the gain of doubling the time, from which the gain of the full
//!    length over 1/4 is extrapolated (two more doublings, the second worth 3/4 of the
//!    first, since returns diminish);
//! 3. a second rate for 1/4, chosen by a prior slope (5 dB per doubling of the rate) to land
//!    near the target: the slope of PSNR in the rate, on this set;
//! 4. the full run at the rate where the line through the trials, plus the time gain, meets
//!    the target with a margin of [`MARGIN_DB`] (at most two octaves from the trial nearer
//!    the target, within the rates the set's shapes reach).
//!
//! In all, 1/8 + 1/4 + 1/4 + 1 = 1.625 times one run. Each trial is a whole run (schedule and
//! finetune) at its length; the margin of a trial is its worst shortfall over the targets
//! (pooled PSNR, and each named channel). The full run's file is the result, whether or not
//! it reaches the target: every trial is reported, so a miss is visible.

use anyhow::{Result, bail, ensure};

use crate::compress::{Compressed, Event, Options, train_and_pack};
use crate::load::TextureSetData;
use crate::profile::rate_range;

/// What a file must reach: a pooled PSNR, and PSNRs of channels that matter.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct QualityTarget {
    /// Pooled PSNR over every channel and mip that counts, in dB.
    pub psnr: Option<f64>,
    /// `(name, dB)`: a channel by its name (`normal.x`), or every channel of a map by the
    /// map's name (`normal`: `normal.x`, `normal.y`, `normal.z`), each at least `dB`.
    pub channels: Vec<(String, f64)>,
}

/// The margin the full run aims above the target, in dB (the prediction's error is about
/// that size).
pub const MARGIN_DB: f64 = 0.1;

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
    /// Its pooled PSNR, dB.
    pub psnr: f64,
    /// Its worst shortfall over the targets, dB (positive: every target reached).
    pub margin: f64,
    /// Its wall time, seconds.
    pub seconds: f64,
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
    let hidden = options.shape()?.hidden;
    let (lo, hi) = rate_range(&hidden, options.rate_of(data));
    ensure!(
        lo < hi,
        "the set is too small for a rate search: no shape lands on a rate of its own"
    );
    // Rates a little inside the reachable range, so that each lands within its tolerance.
    let clamp = |r: f64| r.clamp(lo * 1.03, hi * 0.97);
    let mut trials: Vec<Trial> = Vec::new();
    let mut run = |rate: f64, length: f64, progress: &mut dyn FnMut(Event<'_>)| {
        let o = shortened(options, data, rate, length);
        let chosen = o.choose_shape(data)?;
        progress(Event::Shape(&chosen));
        let c = train_and_pack(data, &o, &chosen.shape, |p| progress(Event::Training(p)))?;
        let trial = Trial {
            bppc: ntc_format::bppc(c.bytes, data.width, data.height, data.channel_count()),
            length,
            psnr: c.quality.psnr,
            margin: target.margin(data, &c),
            seconds: c.seconds,
        };
        progress(Event::Trial(&trial));
        trials.push(trial.clone());
        anyhow::Ok((c, trial))
    };
    let r0 = clamp(options.bppc.unwrap_or(options.profile.bppc()));
    let (_, a) = run(r0, 0.125, &mut progress)?;
    let (_, b) = run(r0, 0.25, &mut progress)?;
    // What the full length adds to a quarter's margin: two doublings of the time.
    let doubling = (b.margin - a.margin).max(0.0);
    let gain = 1.75 * doubling;
    // The second rate: where the prior slope says the full run would meet the target.
    let mut r1 = clamp(r0 * 2f64.powf((MARGIN_DB - (b.margin + gain)) / PRIOR_SLOPE_DB));
    if (r1 / r0).log2().abs() < 0.2 {
        // Too close to measure a slope: a fifth of an octave away, inside the range.
        r1 = clamp(if r0 * 1.15 < hi * 0.97 {
            r0 * 1.15
        } else {
            r0 / 1.15
        });
    }
    let (_, c) = run(r1, 0.25, &mut progress)?;
    let octaves = (c.bppc / b.bppc).log2();
    // Short trials understate the slope (a larger shape is further from trained at a
    // quarter of the time): no less than 3 dB per doubling.
    let slope = ((c.margin - b.margin) / octaves).clamp(3.0, 15.0);
    let slope = if slope.is_finite() {
        slope
    } else {
        PRIOR_SLOPE_DB
    };
    // From the trial nearer the target (the line is most accurate there).
    let anchor = if (c.margin + gain).abs() < (b.margin + gain).abs() {
        &c
    } else {
        &b
    };
    // At most two octaves from the anchor: further, the line is a guess (and a set whose
    // PSNR barely moves with the rate at this length would be sent to the largest file).
    let octaves = ((MARGIN_DB - (anchor.margin + gain)) / slope).clamp(-2.0, 2.0);
    let rate = clamp(anchor.bppc * 2f64.powf(octaves));
    let (mut full, _) = run(rate, 1.0, &mut progress)?;
    full.trials = trials;
    full.seconds = total.elapsed().as_secs_f64();
    Ok(full)
}

/// `options` aimed at `rate`, for `length` of a full run (its time budget, or its steps
/// when it has no budget).
fn shortened(options: &Options, data: &TextureSetData, rate: f64, length: f64) -> Options {
    let mut o = options.clone();
    o.target = None;
    o.bppc = Some(rate);
    let t = &mut o.train;
    match (t.steps, t.time_budget) {
        (Some(n), None) => t.steps = Some(((f64::from(n) * length).ceil() as u32).max(1)),
        (steps, budget) => {
            let budget = budget
                .unwrap_or_else(|| crate::train::default_time_budget(data.width, data.height));
            t.time_budget = Some(budget.mul_f64(length));
            t.steps = steps.map(|n| ((f64::from(n) * length).ceil() as u32).max(1));
        }
    }
    o
}
