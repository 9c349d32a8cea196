//! The latents' Adam step on the cells a step touched only, with the skipped updates of
//! every other cell caught up when it is next touched (or when training freezes the
//! latents): what the dense pass over the whole grid computes, without passing over it.
//!
//! A cell untouched for `s` updates had a zero gradient in each: dense Adam decays its
//! moments, `m <- beta1^s m`, `v <- beta2^s v`, and moves it `s` times, the `k`-th skipped
//! update `u = last + k` by `lr(u) m_k c1(u) / (sqrt(v_k c2(u)) + eps)` with `m_k = beta1^k
//! m`, `v_k = beta2^k v`, that update's learning rate and bias corrections `c1(u)`,
//! `c2(u)`. [`catch_up`] makes those moves (the first 64: `m_k` has decayed to 0.1% by then),
//! one by one while the bias corrections change fast, then in a closed form. Latent
//! gradients are small enough that `eps` is comparable to `sqrt(v)`, so `eps` cannot be
//! taken out of the sum: that, or holding the first skipped update's corrections over the
//! gap, moved cells by up to 80% (9%) off the dense pass. The moves all have `m`'s sign, so
//! clamping each to the quantization range or only their sum is the same; the sum is
//! clamped before the touched update's own step (a step back from the bound starts at it).
//!
//! What this does not reproduce: the forward pass reads a skipped cell before it is caught
//! up, at its stale position (`docs/results/experiments/2026-12-17-sparse-latent-update.md`).

use rayon::prelude::*;

use super::adam::{Adam, BETA1, BETA2, EPS, adam_update, clamp_all};
use crate::kernels::Kernel;
use crate::model::{LatentGrad, LatentGrid};

/// Per grid: the update count at which each cell was last updated, and the powers the
/// catch-up reads.
#[derive(Clone, Debug, Default)]
pub(super) struct Sparse {
    /// Per cell, the Adam step count (`Adam::t`) of its last update (0: never).
    last: Vec<u32>,
    /// The learning rate of each update so far (`lr[u]` of update `u`; 0 unused): a
    /// skipped update's move is made at its own rate.
    lr: Vec<f32>,
}

/// What the catch-up reads, for gaps and update counts up to the latest update count,
/// grown as needed: `beta1^s`, `beta2^s` and each update's bias corrections.
#[derive(Clone, Debug, Default)]
pub(super) struct Powers {
    b1: Vec<f32>,
    b2: Vec<f32>,
    /// `c1(u) = 1 / (1 - beta1^u)`, as `Adam::advance` computes it (unused at 0).
    c1: Vec<f32>,
    /// `c2(u) = 1 / (1 - beta2^u)`, likewise.
    c2: Vec<f32>,
    /// `1 / sqrt(c2(u))`.
    rsqrt_c2: Vec<f32>,
    /// `1 / sqrt(beta2^k)` for `k <= HORIZON`.
    rsqrt_b2: Vec<f32>,
}

/// Skipped updates whose moves the catch-up counts (one by one, or in its closed form):
/// after them a move weighs under `beta1^64 = 1.2e-3` of the first (the first moment decays
/// by `beta1` per update), and the remaining ones, about as much again in all, are left out.
const HORIZON: usize = 64;

impl Powers {
    fn reach(&mut self, s: usize) {
        let s = s.max(HORIZON);
        while self.b1.len() <= s {
            let n = self.b1.len() as i32;
            self.b1.push(f64::from(BETA1).powi(n) as f32);
            self.b2.push(f64::from(BETA2).powi(n) as f32);
            let c = |b: f32| if n == 0 { 0.0 } else { 1.0 / (1.0 - b.powi(n)) };
            self.c1.push(c(BETA1));
            self.c2.push(c(BETA2));
            self.rsqrt_c2.push(1.0 / c(BETA2).sqrt());
            if n as usize <= HORIZON {
                self.rsqrt_b2
                    .push((1.0 / f64::from(BETA2).powi(n).sqrt()) as f32);
            }
        }
    }
}

/// Cells per parallel job (a multiple of the 64 a bitmap word holds).
const JOB_CELLS: usize = 64 * 64;

/// Lanes of the catch-up's vector loops (one AVX-512 register of f32).
const LANES: usize = 16;

/// Updates after which the catch-up uses its closed form (before, while the bias
/// corrections change fast, it adds the skipped moves one by one).
const EXACT_UNTIL: usize = 32;

/// Catches a cell's values up over the `s` updates skipped after update `last` (the
/// module's comment says what the dense pass does over them), then decays its moments by
/// `beta^s`.
///
/// A skipped update `u = last + k` moves a value by `w_k m / (sqrt(v) a_k + eps)` with
/// `w_k = lr(u) beta1^k c1(u)` and `a_k = sqrt(beta2^k c2(u))`. Up to update
/// [`EXACT_UNTIL`] the moves are added one by one (one vector loop over the cell's channels
/// per skipped update). After it the `a_k` of a gap differ by under 3%, and the sum is taken
/// as `m W / (sqrt(v) A + eps)` with `W = sum w_k` and `A = W / sum (w_k / a_k)`, which is
/// exact both where `eps` dominates and where `sqrt(v)` does, and measured within 0.3% of
/// the sum between (0.04% after 100 updates); so a cell costs one square root and one
/// division per value whatever its gap.
#[inline(always)]
fn catch_up(
    p: &mut [f32],
    m: &mut [f32],
    v: &mut [f32],
    last: u32,
    s: usize,
    pw: &Powers,
    lr: &[f32],
) {
    if s == 0 {
        return;
    }
    let first = last as usize + 1;
    let (b1, b2) = (pw.b1[s], pw.b2[s]);
    if first > EXACT_UNTIL {
        let (w, h) = closed_form(last, s, pw, lr);
        if w > 0.0 {
            let num = w * h;
            for ((p, m), v) in p.iter_mut().zip(m.iter_mut()).zip(v.iter()) {
                *p -= *m * num / (v.sqrt() * w + EPS * h);
            }
        }
        for (m, v) in m.iter_mut().zip(v.iter_mut()) {
            *m *= b1;
            *v *= b2;
        }
        return;
    }
    let n = s.min(HORIZON);
    let (c1, c2) = (&pw.c1[first..first + n], &pw.c2[first..first + n]);
    let lr = &lr[first..first + n];
    for ((p, m), v) in p
        .chunks_mut(LANES)
        .zip(m.chunks_mut(LANES))
        .zip(v.chunks_mut(LANES))
    {
        let len = p.len();
        let (mut mk, mut vk, mut moved) = ([0.0f32; LANES], [0.0f32; LANES], [0.0f32; LANES]);
        mk[..len].copy_from_slice(m);
        vk[..len].copy_from_slice(v);
        for ((&c1, &c2), &lr) in c1.iter().zip(c2).zip(lr) {
            for i in 0..LANES {
                mk[i] *= BETA1;
                vk[i] *= BETA2;
                moved[i] += lr * (mk[i] * c1) / ((vk[i] * c2).sqrt() + EPS);
            }
        }
        for i in 0..len {
            p[i] -= moved[i];
            m[i] *= b1;
            v[i] *= b2;
        }
    }
}

/// The closed form's `W = sum w_k` and `sum w_k / a_k` over the gap of `s` updates after
/// update `last` (see [`catch_up`]).
#[inline(always)]
fn closed_form(last: u32, s: usize, pw: &Powers, lr: &[f32]) -> (f32, f32) {
    let first = last as usize + 1;
    let (mut w, mut h) = (0.0f32, 0.0f32);
    for k in 1..=s.min(HORIZON) {
        let u = first + k - 1;
        let wk = lr[u] * pw.b1[k] * pw.c1[u];
        w += wk;
        h += wk * pw.rsqrt_b2[k] * pw.rsqrt_c2[u];
    }
    (w, h)
}

/// One job's cells: their parameters, moments and last-update counts, and each worker's
/// gradient values and touched bitmap words over the same cells.
struct Job<'a> {
    p: &'a mut [f32],
    m: &'a mut [f32],
    v: &'a mut [f32],
    last: &'a mut [u32],
    workers: Vec<(&'a mut [f32], &'a mut [u64])>,
}

/// What every job of one update shares.
#[derive(Clone, Copy)]
struct Step<'a> {
    channels: usize,
    t: u32,
    /// Every update's learning rate, this one's last.
    lrs: &'a [f32],
    c1: f32,
    c2: f32,
    lo: f32,
    hi: f32,
    powers: &'a Powers,
}

/// Whether the sparse update pays for `grid` when `touches` texels scatter into it between
/// updates (each into 4 cells): where at most a quarter of its cells can be touched. (Where
/// more are, the dense pass's streaming over all of them costs less than visiting the
/// touched ones in bitmap order.)
pub(super) fn pays(grid: &LatentGrid, touches: usize) -> bool {
    grid.cells() >= 16 * touches
}

impl Sparse {
    /// The Adam step of `grid` on the cells the workers' gradients `grads` touched since the
    /// last one (their bitmaps are cleared, their gradients zeroed), each first caught up.
    /// The touched cells are visited in memory order, in parallel jobs of [`JOB_CELLS`]
    /// cells; every cell's arithmetic is its own, so the result does not depend on how the
    /// jobs run.
    pub(super) fn update(
        &mut self,
        grid: &mut LatentGrid,
        mut grads: Vec<&mut LatentGrad>,
        adam: &mut Adam,
        powers: &mut Powers,
        lr: f32,
        kernel: Kernel,
    ) {
        let c = grid.channels as usize;
        if c == 0 {
            return;
        }
        if self.last.len() != grid.cells() {
            self.last = crate::mem::zeros(grid.cells());
        }
        let (c1, c2) = adam.advance();
        let t = adam.t;
        self.lr.resize(t as usize, 0.0);
        self.lr.push(lr);
        powers.reach(t as usize);
        let (lo, hi) = grid.range();
        let step = Step {
            channels: c,
            t,
            lrs: &self.lr,
            c1,
            c2,
            lo,
            hi,
            powers,
        };
        let mut per_worker: Vec<_> = grads
            .iter_mut()
            .map(|g| {
                g.ensure(grid);
                let LatentGrad { values, touched } = &mut **g;
                values
                    .chunks_mut(JOB_CELLS * c)
                    .zip(touched.chunks_mut(JOB_CELLS / 64))
            })
            .collect();
        let jobs: Vec<Job<'_>> = grid
            .values
            .chunks_mut(JOB_CELLS * c)
            .zip(adam.m.chunks_mut(JOB_CELLS * c))
            .zip(adam.v.chunks_mut(JOB_CELLS * c))
            .zip(self.last.chunks_mut(JOB_CELLS))
            .map(|(((p, m), v), last)| Job {
                p,
                m,
                v,
                last,
                workers: per_worker
                    .iter_mut()
                    .map(|w| w.next().expect("gradients as long as the grid"))
                    .collect(),
            })
            .collect();
        jobs.into_par_iter()
            .for_each(|mut job| update_job(kernel, &mut job, step));
    }

    /// Brings every cell up to the latest update (before the latents are rounded and
    /// frozen).
    pub(super) fn finish(&mut self, grid: &mut LatentGrid, adam: &mut Adam, powers: &mut Powers) {
        let c = grid.channels as usize;
        if self.last.is_empty() || adam.t == 0 || c == 0 {
            return;
        }
        let t = adam.t;
        powers.reach(t as usize + 1);
        let (lo, hi) = grid.range();
        let lr = &self.lr[..];
        let pw = &*powers;
        grid.values
            .par_chunks_mut(c * JOB_CELLS)
            .zip(adam.m.par_chunks_mut(c * JOB_CELLS))
            .zip(adam.v.par_chunks_mut(c * JOB_CELLS))
            .zip(self.last.par_chunks_mut(JOB_CELLS))
            .for_each(|(((p, m), v), last)| {
                for (k, l) in last.iter_mut().enumerate() {
                    let r = k * c..(k + 1) * c;
                    let (p, m, v) = (&mut p[r.clone()], &mut m[r.clone()], &mut v[r]);
                    catch_up(p, m, v, *l, (t - *l) as usize, pw, lr);
                    clamp_all(p, lo, hi);
                    *l = t;
                }
            });
    }
}

fn update_job(kernel: Kernel, job: &mut Job<'_>, step: Step<'_>) {
    // The AVX-512 kernels take a cell of up to 16 channels as one masked vector.
    let masked = cfg!(target_arch = "x86_64")
        && step.channels <= LANES
        && matches!(kernel, Kernel::Avx512 | Kernel::Avx512Bf16 | Kernel::Amx);
    dispatch!(
        kernel,
        update_job_impl / update_job_avx512 / update_job_avx2(job, step, masked)
    )
}

instantiate!(fn update_job_impl => update_job_avx512, update_job_avx2 (
    job: &mut Job<'_>,
    step: Step<'_>,
    masked: bool,
));

/// The touched cells of one job, in memory order: the workers' bitmap words OR-ed (and
/// cleared), then for each set cell the gradients summed in worker order (and zeroed), the
/// catch-up, Adam and the clamp. The cells are random-access into six arrays that do not
/// fit in the caches, so each cell's lines are asked for [`AHEAD`] cells before its turn.
#[inline(always)]
fn update_job_impl(job: &mut Job<'_>, step: Step<'_>, masked: bool) {
    let Step {
        channels: c,
        t,
        lrs,
        c1,
        c2,
        lo,
        hi,
        powers,
    } = step;
    let lr = lrs[t as usize];
    let mut cells = Vec::new();
    for w in 0..job.last.len().div_ceil(64) {
        let mut bits = 0u64;
        for (_, touched) in job.workers.iter_mut() {
            bits |= touched[w];
            touched[w] = 0;
        }
        while bits != 0 {
            cells.push(w * 64 + bits.trailing_zeros() as usize);
            bits &= bits - 1;
        }
    }
    let fetch = |job: &Job<'_>, cell: usize| {
        let r = cell * c..(cell + 1) * c;
        prefetch(&job.p[r.clone()]);
        prefetch(&job.m[r.clone()]);
        prefetch(&job.v[r.clone()]);
        prefetch(&job.last[cell..cell + 1]);
        for (values, _) in &job.workers {
            prefetch(&values[r.clone()]);
        }
    };
    for &cell in cells.iter().take(AHEAD) {
        fetch(job, cell);
    }
    let mut sum = vec![0.0f32; c];
    for (i, &cell) in cells.iter().enumerate() {
        if let Some(&ahead) = cells.get(i + AHEAD) {
            fetch(job, ahead);
        }
        let last = job.last[cell];
        #[cfg(target_arch = "x86_64")]
        if masked && last as usize >= EXACT_UNTIL {
            // SAFETY: `masked` is set only for kernels whose CPU has AVX-512F, and for cells
            // of at most 16 channels.
            unsafe { cell_avx512(job, cell, step) };
            continue;
        }
        let r = cell * c..(cell + 1) * c;
        let (first, rest) = job.workers.split_first_mut().expect("at least one worker");
        for (a, b) in sum.iter_mut().zip(first.0[r.clone()].iter_mut()) {
            *a = *b;
            *b = 0.0;
        }
        for (values, _) in rest.iter_mut() {
            for (a, b) in sum.iter_mut().zip(values[r.clone()].iter_mut()) {
                *a += *b;
                *b = 0.0;
            }
        }
        let last = std::mem::replace(&mut job.last[cell], t);
        let (p, m, v) = (&mut job.p[r.clone()], &mut job.m[r.clone()], &mut job.v[r]);
        catch_up(p, m, v, last, (t - 1 - last) as usize, powers, lrs);
        // The dense pass clamps after every skipped move, so this update starts from the
        // clamped position (a move back from the bound must start at the bound).
        clamp_all(p, lo, hi);
        adam_update(p, &sum, m, v, lr, c1, c2);
        clamp_all(p, lo, hi);
    }
}

/// One touched cell (at most 16 channels, its last update at least [`EXACT_UNTIL`]), as
/// one masked AVX-512 vector per array: what the plain loops of [`update_job_impl`]
/// compute, bit for bit (the same operations in the same order, no fused multiply-adds).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn cell_avx512(job: &mut Job<'_>, cell: usize, step: Step<'_>) {
    use core::arch::x86_64::*;
    let Step {
        channels: c,
        t,
        lrs,
        c1,
        c2,
        lo,
        hi,
        powers: pw,
    } = step;
    let r = cell * c..(cell + 1) * c;
    let mask: __mmask16 = ((1u32 << c) - 1) as u16;
    let splat = _mm512_set1_ps;
    let zero = _mm512_setzero_ps();
    let last = std::mem::replace(&mut job.last[cell], t);
    let s = (t - 1 - last) as usize;
    // SAFETY (every load and store below): `r` is inside every array (each holds the job's
    // cells times `c`), and the mask covers its `c` values only.
    unsafe {
        let mut g = zero;
        for (values, _) in job.workers.iter_mut() {
            let at = values[r.clone()].as_mut_ptr();
            g = _mm512_add_ps(g, _mm512_maskz_loadu_ps(mask, at));
            _mm512_mask_storeu_ps(at, mask, zero);
        }
        let (pp, mp, vp) = (
            job.p[r.clone()].as_mut_ptr(),
            job.m[r.clone()].as_mut_ptr(),
            job.v[r].as_mut_ptr(),
        );
        let mut p = _mm512_maskz_loadu_ps(mask, pp);
        let mut m = _mm512_maskz_loadu_ps(mask, mp);
        let mut v = _mm512_maskz_loadu_ps(mask, vp);
        if s > 0 {
            let (w, h) = closed_form(last, s, pw, lrs);
            if w > 0.0 {
                let den = _mm512_add_ps(_mm512_mul_ps(_mm512_sqrt_ps(v), splat(w)), splat(EPS * h));
                p = _mm512_sub_ps(p, _mm512_div_ps(_mm512_mul_ps(m, splat(w * h)), den));
                p = _mm512_min_ps(_mm512_max_ps(p, splat(lo)), splat(hi));
            }
            m = _mm512_mul_ps(m, splat(pw.b1[s]));
            v = _mm512_mul_ps(v, splat(pw.b2[s]));
        }
        let lr = lrs[t as usize];
        m = _mm512_add_ps(
            _mm512_mul_ps(splat(BETA1), m),
            _mm512_mul_ps(splat(1.0 - BETA1), g),
        );
        v = _mm512_add_ps(
            _mm512_mul_ps(splat(BETA2), v),
            _mm512_mul_ps(_mm512_mul_ps(splat(1.0 - BETA2), g), g),
        );
        let num = _mm512_mul_ps(splat(lr), _mm512_mul_ps(m, splat(c1)));
        let den = _mm512_add_ps(_mm512_sqrt_ps(_mm512_mul_ps(v, splat(c2))), splat(EPS));
        p = _mm512_sub_ps(p, _mm512_div_ps(num, den));
        p = _mm512_min_ps(_mm512_max_ps(p, splat(lo)), splat(hi));
        _mm512_mask_storeu_ps(pp, mask, p);
        _mm512_mask_storeu_ps(mp, mask, m);
        _mm512_mask_storeu_ps(vp, mask, v);
    }
}

/// Cells ahead whose lines the sparse update asks for.
const AHEAD: usize = 8;

/// Asks for the first and last cache line of `values` (a hint: no effect on results).
#[inline(always)]
fn prefetch<T>(values: &[T]) {
    #[cfg(target_arch = "x86_64")]
    {
        use core::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        let first = values.as_ptr();
        let last = first.wrapping_add(values.len().saturating_sub(1));
        // SAFETY: a prefetch is a hint: it never faults and changes no state but caches.
        unsafe {
            _mm_prefetch::<_MM_HINT_T0>(first.cast());
            _mm_prefetch::<_MM_HINT_T0>(last.cast());
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = values;
}

#[cfg(test)]
mod tests;
