//! A move's plan: which latent channels to take out, or which grid of level 0 to resample
//! smaller, so that the rate falls to where the search aims, priced by what each costs.

use super::pricing::Pricing;
use crate::model::{Grid, Model, Shape};
use crate::pipeline::rate::Rates;

/// What a move does to the model before it trains on.
pub(super) enum Plan {
    /// Takes out these channels (none: trains on as it is).
    Remove(Vec<(Grid, u32)>),
    /// Resamples level 0's grid to this many cells across and down.
    Resize(Grid, u32, u32),
}

impl Plan {
    pub(super) fn is_empty(&self) -> bool {
        matches!(self, Plan::Remove(list) if list.is_empty())
    }
}

/// The channels to take out so that the rate falls to `aim` (at least one, and never to a
/// rate at or below `miss`): the ones whose loss per bit saved is least. `None`: none can go.
pub(super) fn plan_removal(
    model: &Model,
    shape: &Shape,
    pricing: &Pricing,
    rates: &Rates<'_>,
    aim: f64,
    miss: f64,
) -> Option<Vec<(Grid, u32)>> {
    let costs = pricing.channel_costs(model);
    let rate_of = |s: &Shape| rates.with_channels(model, &s.hidden, (s.c0, s.c1));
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
/// (`docs/results/experiments/2026-12-25-rate-search-constants.md`). `None`: no removal at all.
pub(super) fn nearest_to_aim(rates: &[f64], aim: f64) -> Option<usize> {
    let far = |r: f64| (r / aim).ln().abs();
    (1..=rates.len()).min_by(|&a, &b| far(rates[a - 1]).total_cmp(&far(rates[b - 1])))
}

/// A single channel's removal that takes out more than this share of the rate is a coarse
/// step, and a resize goes instead where one fits (`docs/results/experiments/2026-12-25-rate-search-constants.md`).
pub(super) const COARSE_STEP: f64 = 0.10;

/// The smallest ratio of the present rate to one seen to miss for which a resize is tried.
pub(super) const RESIZE_MIN_RATIO: f64 = 1.02;

/// The smallest share of its cells a resize leaves a grid (per move): below it, taking a
/// channel out is the coarser step no longer.
pub(super) const RESIZE_MIN_CELLS: f64 = 0.5;

/// A step finer than a channel, for when no channel can go (`plan_removal` gave `None`) or
/// the one that would is a coarse step ([`COARSE_STEP`]):
/// level 0's G0 or G1, whichever loses least per bit saved (priced by resampling it), at
/// the size (both axes scaled alike) whose rate is nearest `aim`, above `miss`, and at
/// least [`RESIZE_MIN_CELLS`] of its cells. Level 0 holds 15/16 of each grid's cells, so its
/// size sets the rate almost alone, in steps of a cell row. `None`: no smaller size fits.
pub(super) fn plan_resize(
    model: &Model,
    shape: &Shape,
    pricing: &Pricing,
    rates: &Rates<'_>,
    aim: f64,
    miss: f64,
) -> Option<(Grid, u32, u32)> {
    let layout = model.layout();
    let rate = rates.of_layout(&layout, &shape.hidden);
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
            (size, rates.of_layout(&l, &shape.hidden))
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
}
