//! Adam (with bias correction) and the dense latent update: the workers' gradients of a
//! grid summed in worker order, Adam and the quantization-range clamp in one pass.

use rayon::prelude::*;

use crate::kernels::Kernel;
use crate::model::{LatentGrad, LatentGrid};

/// Adam state for one parameter vector.
#[derive(Clone, Debug, Default)]
pub(super) struct Adam {
    pub(super) m: Vec<f32>,
    pub(super) v: Vec<f32>,
    pub(super) t: u32,
}

pub(super) const BETA1: f32 = 0.9;
pub(super) const BETA2: f32 = 0.999;
pub(super) const EPS: f32 = 1e-8;

impl Adam {
    pub(super) fn new(len: usize) -> Adam {
        Adam {
            m: crate::mem::zeros(len),
            v: crate::mem::zeros(len),
            t: 0,
        }
    }

    /// Bias-corrected step factors for the next update.
    pub(super) fn advance(&mut self) -> (f32, f32) {
        self.t += 1;
        (
            1.0 / (1.0 - BETA1.powi(self.t as i32)),
            1.0 / (1.0 - BETA2.powi(self.t as i32)),
        )
    }
}

#[inline(always)]
pub(super) fn adam_update(
    p: &mut [f32],
    g: &[f32],
    m: &mut [f32],
    v: &mut [f32],
    lr: f32,
    c1: f32,
    c2: f32,
) {
    for (((p, &g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
        *m = BETA1 * *m + (1.0 - BETA1) * g;
        *v = BETA2 * *v + (1.0 - BETA2) * g * g;
        *p -= lr * (*m * c1) / ((*v * c2).sqrt() + EPS);
    }
}

/// The quantization-range clamp of every value, without `clamp`'s NaN branch so that the
/// loop vectorises (the same result for numbers).
#[inline(always)]
pub(super) fn clamp_all(p: &mut [f32], lo: f32, hi: f32) {
    for x in p {
        let y = if *x < lo { lo } else { *x };
        *x = if y > hi { hi } else { y };
    }
}

/// Sums the workers' gradients for one grid (in worker order, so results do not depend on
/// scheduling), applies Adam and the quantization-range clamp, and zeroes the gradients:
/// one pass over the grid, in parallel chunks.
pub(super) fn update_grid(
    grid: &mut LatentGrid,
    grads: Vec<&mut LatentGrad>,
    adam: &mut Adam,
    lr: f32,
    kernel: Kernel,
) {
    const CHUNK: usize = 1 << 13;
    let (c1, c2) = adam.advance();
    let (lo, hi) = grid.range();
    let mut per_worker: Vec<std::slice::ChunksMut<'_, f32>> = grads
        .into_iter()
        .map(|g| {
            g.ensure(grid);
            g.touched.fill(0);
            g.values.chunks_mut(CHUNK)
        })
        .collect();
    let jobs: Vec<_> = grid
        .values
        .chunks_mut(CHUNK)
        .zip(adam.m.chunks_mut(CHUNK))
        .zip(adam.v.chunks_mut(CHUNK))
        .map(|((p, m), v)| {
            let g: Vec<&mut [f32]> = per_worker
                .iter_mut()
                .map(|c| c.next().expect("gradients as long as the grid"))
                .collect();
            (p, m, v, g)
        })
        .collect();
    jobs.into_par_iter()
        .for_each(|(p, m, v, mut g)| grid_chunk(kernel, p, m, v, &mut g, lr, c1, c2, lo, hi));
}

/// One chunk of [`update_grid`], compiled for `kernel`.
#[allow(clippy::too_many_arguments)]
fn grid_chunk(
    kernel: Kernel,
    p: &mut [f32],
    m: &mut [f32],
    v: &mut [f32],
    g: &mut [&mut [f32]],
    lr: f32,
    c1: f32,
    c2: f32,
    lo: f32,
    hi: f32,
) {
    dispatch!(
        kernel,
        grid_chunk_impl / grid_chunk_avx512 / grid_chunk_avx2(p, m, v, g, lr, c1, c2, lo, hi)
    )
}

instantiate!(fn grid_chunk_impl => grid_chunk_avx512, grid_chunk_avx2 (
    p: &mut [f32],
    m: &mut [f32],
    v: &mut [f32],
    g: &mut [&mut [f32]],
    lr: f32,
    c1: f32,
    c2: f32,
    lo: f32,
    hi: f32,
));

/// One pass over the chunk, in blocks that stay in registers: sum the workers' gradients
/// in worker order (clearing them), Adam, clamp. The same arithmetic as the separate loops
/// it replaced, in one read of each array instead of four.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn grid_chunk_impl(
    p: &mut [f32],
    m: &mut [f32],
    v: &mut [f32],
    g: &mut [&mut [f32]],
    lr: f32,
    c1: f32,
    c2: f32,
    lo: f32,
    hi: f32,
) {
    const B: usize = 64;
    let mut sum = [0.0f32; B];
    let mut start = 0;
    while start < p.len() {
        let n = B.min(p.len() - start);
        let s = &mut sum[..n];
        let (first, rest) = g.split_first_mut().expect("at least one worker");
        let first = &mut first[start..start + n];
        s.copy_from_slice(first);
        first.fill(0.0);
        for other in rest.iter_mut() {
            for (a, b) in s.iter_mut().zip(other[start..start + n].iter_mut()) {
                *a += *b;
                *b = 0.0;
            }
        }
        let p = &mut p[start..start + n];
        adam_update(
            p,
            s,
            &mut m[start..start + n],
            &mut v[start..start + n],
            lr,
            c1,
            c2,
        );
        clamp_all(p, lo, hi);
        start += n;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// The fused grid update against the three separate loops it replaced (sum in worker
    /// order, Adam, clamp), bit for bit, in every instantiation this CPU runs; and the
    /// workers' gradients are cleared.
    #[test]
    fn fused_grid_update_matches_the_plain_loops() {
        let len = 1000; // not a multiple of the block
        let mut rng = Rng::new(9);
        let mut vec =
            |lo: f32, hi: f32| -> Vec<f32> { (0..len).map(|_| rng.uniform(lo, hi)).collect() };
        let p0 = vec(-1.0, 1.0);
        let m0 = vec(-0.1, 0.1);
        let v0 = vec(0.0, 0.01);
        let grads: Vec<Vec<f32>> = (0..3).map(|_| vec(-0.5, 0.5)).collect();
        let (lr, c1, c2, lo, hi) = (0.03, 1.2, 3.4, -0.6, 0.7);
        let mut p_ref = p0.clone();
        let (mut m_ref, mut v_ref) = (m0.clone(), v0.clone());
        let mut sum = grads[0].clone();
        for g in &grads[1..] {
            for (a, b) in sum.iter_mut().zip(g) {
                *a += *b;
            }
        }
        adam_update(&mut p_ref, &sum, &mut m_ref, &mut v_ref, lr, c1, c2);
        for x in &mut p_ref {
            *x = x.clamp(lo, hi);
        }
        assert!(p_ref.contains(&lo) && p_ref.contains(&hi));
        for isa in Kernel::ALL {
            if !isa.is_supported() {
                continue;
            }
            let (mut p, mut m, mut v) = (p0.clone(), m0.clone(), v0.clone());
            let mut g = grads.clone();
            let mut refs: Vec<&mut [f32]> = g.iter_mut().map(|g| &mut g[..]).collect();
            grid_chunk(isa, &mut p, &mut m, &mut v, &mut refs, lr, c1, c2, lo, hi);
            assert_eq!(p, p_ref, "{isa:?}");
            assert_eq!((&m, &v), (&m_ref, &v_ref), "{isa:?}");
            assert!(g.iter().flatten().all(|&x| x == 0.0));
        }
    }
}
