//! What a step trains on: the mip (by area, or uniformly for a share of steps) and the
//! texels of each worker's share of the batch, drawn from counter-based streams and sorted
//! by row.

use super::importance::ErrorMap;
use crate::rng::Rng;

/// Draws the mip of `step`: `floor(-log4 U)` (proportional to area), or uniform for a
/// `uniform_fraction` share of steps.
pub fn sample_mip(seed: u64, step: u32, mip_count: u32, uniform_fraction: f32) -> u32 {
    let mut rng = Rng::stream(seed, u64::from(step), 0x10D);
    if rng.unit() < uniform_fraction {
        return rng.below(mip_count);
    }
    let u = 1.0 - rng.unit(); // (0, 1]
    let lod = (-(u.ln()) / 4f32.ln()).floor() as u32;
    lod.min(mip_count - 1)
}

/// One draw: `(x, y, noise stream, loss weight)`.
pub(super) type Draw = (u32, u32, Rng, f32);

/// One worker's draws of a step, and the buffers that sort them.
#[derive(Default)]
pub(super) struct Draws {
    /// This step's draws, in drawing order.
    drawn: Vec<Draw>,
    /// The same, sorted by row.
    sorted: Vec<Draw>,
    /// Counting-sort buckets, one per row.
    rows: Vec<u32>,
}

impl Draws {
    /// Draws texels `range` of `step` (each from its own stream, so the draws do not depend
    /// on which thread makes them) and sorts them by row: consecutive texels then read
    /// neighbouring latent cells, targets and gradients, which the caches and the hardware
    /// prefetchers serve, instead of a cache miss each. The order is a stable counting sort,
    /// a function of the draws alone.
    /// With an error map, texels are drawn by it (with their importance weights).
    pub(super) fn draw(
        &mut self,
        seed: u64,
        step: u32,
        range: std::ops::Range<usize>,
        (mip, w, h): (u32, u32, u32),
        errors: Option<&ErrorMap>,
    ) -> &[Draw] {
        self.drawn.clear();
        for j in range {
            let mut r = Rng::stream(seed, u64::from(step), j as u64);
            let (x, y, weight) = match errors {
                Some(map) => map.draw(mip, (w, h), &mut r),
                None => (r.below(w), r.below(h), 1.0),
            };
            self.drawn.push((x, y, r, weight));
        }
        self.rows.clear();
        self.rows.resize(h as usize + 1, 0);
        for &(_, y, _, _) in &self.drawn {
            self.rows[y as usize + 1] += 1;
        }
        for y in 1..self.rows.len() {
            self.rows[y] += self.rows[y - 1];
        }
        self.sorted.clear();
        self.sorted
            .resize(self.drawn.len(), (0, 0, Rng::new(0), 1.0));
        for d in &self.drawn {
            let slot = &mut self.rows[d.1 as usize];
            self.sorted[*slot as usize] = d.clone();
            *slot += 1;
        }
        &self.sorted
    }
}
