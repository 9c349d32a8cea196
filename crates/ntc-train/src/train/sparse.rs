//! The latents' Adam step on the cells a step touched only, with the skipped updates of
//! every other cell caught up when it is next touched (or when training freezes the
//! latents): what the dense pass over the whole grid computes, without passing over it.
//!
//! A cell untouched for `s` updates had a zero gradient in each: dense Adam decays its
//! moments, `m <- beta1^s m`, `v <- beta2^s v`, and moves it `s` times by
//! `lr m_i c1 / (sqrt(v_i c2) + eps)` with `m_i = beta1^i m`, `v_i = beta2^i v`. With the
//! current learning rate and the bias corrections of the first skipped update for all of
//! them (the terms that matter are the first few tens: `beta1^i` falls fast) the moves sum
//! to `lr m c1 / (sqrt(v c2) + eps) * sum_{i=1..s} (beta1 / sqrt(beta2))^i`. The clamp to
//! the quantization range is applied after the sum: the moves all have `m`'s sign, so
//! clamping each or the last is the same.

use rayon::prelude::*;

use super::{Adam, BETA1, BETA2, EPS, adam_update};
use crate::model::{LatentGrad, LatentGrid};

/// Per grid: the update count at which each cell was last updated, and the powers the
/// catch-up reads.
#[derive(Clone, Debug, Default)]
pub(super) struct Sparse {
    /// Per cell, the Adam step count (`Adam::t`) of its last update (0: never).
    last: Vec<u32>,
    /// The learning rate of the latest update (for the final catch-up).
    last_lr: f32,
}

/// `beta1^s`, `beta2^s` and `sum_{i=1..s} (beta1 / sqrt(beta2))^i` for `s` up to the
/// latest update count (gaps and bias corrections read them), grown as needed.
#[derive(Clone, Debug, Default)]
pub(super) struct Powers {
    b1: Vec<f32>,
    b2: Vec<f32>,
    sum: Vec<f32>,
}

impl Powers {
    fn reach(&mut self, s: usize) {
        if self.b1.is_empty() {
            self.b1.push(1.0);
            self.b2.push(1.0);
            self.sum.push(0.0);
        }
        let r = f64::from(BETA1) / f64::from(BETA2).sqrt();
        while self.b1.len() <= s {
            let n = self.b1.len() as i32;
            self.b1.push(f64::from(BETA1).powi(n) as f32);
            self.b2.push(f64::from(BETA2).powi(n) as f32);
            // r + r^2 + ... + r^n
            self.sum.push((r * (1.0 - r.powi(n)) / (1.0 - r)) as f32);
        }
    }
}

/// A pointer shared by the parallel chunks of one update; every chunk writes other cells.
#[derive(Clone, Copy)]
struct Shared(*mut f32);
// SAFETY: used only for disjoint cells (each appears once in the update's list).
unsafe impl Send for Shared {}
// SAFETY: as above.
unsafe impl Sync for Shared {}

impl Shared {
    /// The pointer (a method, so closures capture the `Send` wrapper, not its field).
    fn ptr(&self) -> *mut f32 {
        self.0
    }
}

/// Catches a value's moments and position up over the `s` updates skipped after update
/// `last`.
#[inline(always)]
fn catch_up(p: &mut f32, m: &mut f32, v: &mut f32, last: u32, s: usize, pw: &Powers, lr: f32) {
    if s == 0 {
        return;
    }
    if *v > 0.0 {
        let first = last as usize + 1;
        let (c1, c2) = (1.0 / (1.0 - pw.b1[first]), 1.0 / (1.0 - pw.b2[first]));
        *p -= lr * (*m * c1) / ((*v * c2).sqrt() + EPS) * pw.sum[s];
    }
    *m *= pw.b1[s];
    *v *= pw.b2[s];
}

impl Sparse {
    /// The Adam step of `grid` on the cells the workers' gradients `grads` touched since the
    /// last one (their lists are cleared, their gradients zeroed), each first caught up.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn update(
        &mut self,
        grid: &mut LatentGrid,
        mut grads: Vec<&mut LatentGrad>,
        adam: &mut Adam,
        powers: &mut Powers,
        lr: f32,
    ) {
        let c = grid.channels as usize;
        let cells = grid.values.len() / c.max(1);
        if self.last.len() != cells {
            self.last = vec![0; cells];
        }
        let (c1, c2) = adam.advance();
        let t = adam.t;
        self.last_lr = lr;
        // The touched cells, once each, with the update they last had.
        let mut cellsets: Vec<(u32, u32)> = Vec::new();
        for g in &mut grads {
            g.ensure(grid);
        }
        for g in &grads {
            for &cell in &g.touched {
                let last = &mut self.last[cell as usize];
                if *last != t {
                    cellsets.push((cell, *last));
                    *last = t;
                }
            }
        }
        powers.reach(t as usize);
        let (lo, hi) = grid.range();
        let p = Shared(grid.values.as_mut_ptr());
        let m = Shared(adam.m.as_mut_ptr());
        let v = Shared(adam.v.as_mut_ptr());
        let gs: Vec<Shared> = grads
            .iter()
            .map(|g| Shared(g.values.as_ptr().cast_mut()))
            .collect();
        let pw = &*powers;
        cellsets.par_chunks(512).for_each(|chunk| {
            let mut sum = vec![0.0f32; c];
            for &(cell, last) in chunk {
                let base = cell as usize * c;
                let s = (t - 1 - last) as usize;
                // SAFETY: `base..base + c` is inside every array (all the grid's length),
                // and this cell appears once in the list, so no other chunk touches it.
                unsafe {
                    let sum = &mut sum[..c];
                    sum.fill(0.0);
                    for g in &gs {
                        let g = std::slice::from_raw_parts_mut(g.ptr().add(base), c);
                        for (a, b) in sum.iter_mut().zip(g.iter_mut()) {
                            *a += *b;
                            *b = 0.0;
                        }
                    }
                    let p = std::slice::from_raw_parts_mut(p.ptr().add(base), c);
                    let m = std::slice::from_raw_parts_mut(m.ptr().add(base), c);
                    let v = std::slice::from_raw_parts_mut(v.ptr().add(base), c);
                    for i in 0..c {
                        catch_up(&mut p[i], &mut m[i], &mut v[i], last, s, pw, lr);
                    }
                    adam_update(p, sum, m, v, lr, c1, c2);
                    for x in p.iter_mut() {
                        *x = x.clamp(lo, hi);
                    }
                }
            }
        });
        for g in grads {
            g.touched.clear();
        }
    }

    /// Brings every cell up to the latest update (before the latents are rounded and
    /// frozen).
    pub(super) fn finish(&mut self, grid: &mut LatentGrid, adam: &mut Adam, powers: &mut Powers) {
        let c = grid.channels as usize;
        if self.last.is_empty() || adam.t == 0 {
            return;
        }
        let t = adam.t;
        powers.reach(t as usize + 1);
        let (lo, hi) = grid.range();
        let lr = self.last_lr;
        let pw = &*powers;
        grid.values
            .par_chunks_mut(c * 1024)
            .zip(adam.m.par_chunks_mut(c * 1024))
            .zip(adam.v.par_chunks_mut(c * 1024))
            .zip(self.last.par_chunks_mut(1024))
            .for_each(|(((p, m), v), last)| {
                for (k, l) in last.iter_mut().enumerate() {
                    let s = (t - *l) as usize;
                    for i in k * c..(k + 1) * c {
                        catch_up(&mut p[i], &mut m[i], &mut v[i], *l, s, pw, lr);
                        p[i] = p[i].clamp(lo, hi);
                    }
                    *l = t;
                }
            });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// The sparse update with catch-up against the dense pass it replaces: a 64-cell grid,
    /// 50 updates touching every cell, then 250 touching a random fifth (two workers,
    /// repeats in their lists), at a constant learning rate, gradients biased to one side
    /// so that the skipped moves add up. The latents end within 1e-2 of the dense result
    /// (measured 3.8e-3: 6% of a 4-bit quantization step)
    /// (the catch-up holds one bias correction over a gap, and the test's gradients have
    /// no restoring force, so any offset stays), the moments within 2%; the lazy update
    /// without catch-up ends far further off, which the test also checks.
    #[test]
    fn sparse_update_matches_the_dense_pass() {
        let (cells, c) = (64usize, 3usize);
        let mut rng = Rng::new(4);
        let grid = LatentGrid {
            width: 8,
            height: 8,
            channels: c as u32,
            bits: 4,
            values: (0..cells * c).map(|_| rng.uniform(-0.2, 0.2)).collect(),
        };
        let (lo, hi) = grid.range();
        let lr = 0.01;
        let mut dense = (grid.clone(), Adam::new(cells * c));
        let mut lazy = (grid.clone(), Adam::new(cells * c));
        let mut sparse = (grid.clone(), Adam::new(cells * c), Sparse::default());
        let mut powers = Powers::default();
        let mut workers = [LatentGrad::default(), LatentGrad::default()];
        for update in 0..300 {
            let mut g = vec![0.0f32; cells * c];
            let mut touched = vec![false; cells];
            for w in &mut workers {
                w.ensure(&grid);
            }
            // The first 50 updates touch every cell (a warm-up, identical in all three),
            // then a random fifth of them.
            let draws = if update < 50 { cells } else { cells / 5 };
            for d in 0..draws {
                let cell = if update < 50 {
                    d
                } else {
                    rng.below(cells as u32) as usize
                };
                let w = &mut workers[rng.below(2) as usize];
                w.touched.push(cell as u32);
                touched[cell] = true;
                for i in 0..c {
                    let x = rng.uniform(-1.0, 1.0) + 0.3;
                    w.values[cell * c + i] += x;
                    g[cell * c + i] += x;
                }
            }
            let (c1, c2) = dense.1.advance();
            let Adam { m, v, .. } = &mut dense.1;
            adam_update(&mut dense.0.values, &g, m, v, lr, c1, c2);
            for x in &mut dense.0.values {
                *x = x.clamp(lo, hi);
            }
            let (c1, c2) = lazy.1.advance();
            for cell in (0..cells).filter(|&k| touched[k]) {
                let r = cell * c..(cell + 1) * c;
                let Adam { m, v, .. } = &mut lazy.1;
                let p = &mut lazy.0.values[r.clone()];
                adam_update(
                    p,
                    &g[r.clone()],
                    &mut m[r.clone()],
                    &mut v[r.clone()],
                    lr,
                    c1,
                    c2,
                );
                for x in p {
                    *x = x.clamp(lo, hi);
                }
            }
            let [a, b] = &mut workers;
            sparse
                .2
                .update(&mut sparse.0, vec![a, b], &mut sparse.1, &mut powers, lr);
            assert!(workers.iter().all(|w| w.touched.is_empty()));
            assert!(workers.iter().all(|w| w.values.iter().all(|&x| x == 0.0)));
        }
        sparse.2.finish(&mut sparse.0, &mut sparse.1, &mut powers);
        let worst = |a: &[f32], b: &[f32]| {
            a.iter()
                .zip(b)
                .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()))
        };
        let sparse_err = worst(&sparse.0.values, &dense.0.values);
        let lazy_err = worst(&lazy.0.values, &dense.0.values);
        eprintln!("latents off the dense pass: sparse {sparse_err:e}, lazy {lazy_err:e}");
        assert!(sparse_err <= 1e-2, "sparse {sparse_err:e}");
        assert!(lazy_err > 10.0 * sparse_err, "lazy {lazy_err:e}");
        let rel = |a: &[f32], b: &[f32]| {
            let scale = b.iter().fold(1e-12f32, |m, x| m.max(x.abs()));
            worst(a, b) / scale
        };
        assert!(rel(&sparse.1.m, &dense.1.m) <= 2e-2);
        assert!(rel(&sparse.1.v, &dense.1.v) <= 2e-2);
    }
}
