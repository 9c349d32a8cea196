//! The sparse update against the dense pass it stands for.

use super::*;
use crate::rng::Rng;

/// The sparse update with catch-up against the dense pass it replaces: a 64-cell grid,
/// 50 updates touching every cell, then 250 touching a random fifth (two workers,
/// repeats), at a learning rate that falls over the run, gradients biased to one side so
/// that the skipped moves add up and cells reach the clamp and move back from it. Run at
/// gradients of 1 (`sqrt(v)` far above `eps`) and of 1e-8 (`eps` as large as `sqrt(v)`,
/// as for latent gradients in training), with 3, 12 and 20 channels (20: more than the
/// AVX-512 path's one vector). The latents end within 1e-5 of the dense result
/// (measured 3e-7: f32 rounding) where `sqrt(v)` dominates, within 1e-4 where `eps`
/// is comparable (measured 1.7e-5: the closed form's error over 250 gaps), the moments
/// within 1e-4 relative; the lazy
/// update without catch-up ends far further off, which the test also checks; and every
/// kernel this CPU runs gives the scalar path's result bit for bit.
#[test]
fn sparse_update_matches_the_dense_pass() {
    for (c, scale) in [(3, 1.0), (12, 1e-8), (20, 1e-7)] {
        check_against_dense(c, scale);
    }
}

fn check_against_dense(c: usize, scale: f32) {
    let cells = 64usize;
    let mut rng = Rng::new(4);
    let grid = LatentGrid {
        width: 8,
        height: 8,
        channels: c as u32,
        bits: 4,
        values: (0..cells * c).map(|_| rng.uniform(-0.2, 0.2)).collect(),
    };
    let (lo, hi) = grid.range();
    let mut dense = (grid.clone(), Adam::new(cells * c));
    let mut lazy = (grid.clone(), Adam::new(cells * c));
    let kernels: Vec<Kernel> = Kernel::ALL
        .into_iter()
        .filter(|k| k.is_supported())
        .collect();
    let mut sparse: Vec<_> = kernels
        .iter()
        .map(|_| (grid.clone(), Adam::new(cells * c), Sparse::default()))
        .collect();
    let mut powers = Powers::default();
    let mut workers = [LatentGrad::default(), LatentGrad::default()];
    for update in 0..300 {
        let lr = 0.01 * (1.0 - update as f32 / 400.0);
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
            w.touch(cell);
            touched[cell] = true;
            for i in 0..c {
                let x = (rng.uniform(-1.0, 1.0) + 0.3) * scale;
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
        for (&kernel, (grid, adam, state)) in kernels.iter().zip(&mut sparse) {
            let mut mine = workers.clone();
            let [a, b] = &mut mine;
            state.update(grid, vec![a, b], adam, &mut powers, lr, kernel);
            assert!(mine.iter().all(|w| w.touched.iter().all(|&b| b == 0)));
            assert!(mine.iter().all(|w| w.values.iter().all(|&x| x == 0.0)));
        }
        workers = Default::default();
    }
    for (grid, adam, state) in &mut sparse {
        state.finish(grid, adam, &mut powers);
    }
    let worst = |a: &[f32], b: &[f32]| {
        a.iter()
            .zip(b)
            .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()))
    };
    let (reference, adam, _) = &sparse[0];
    let sparse_err = worst(&reference.values, &dense.0.values);
    let lazy_err = worst(&lazy.0.values, &dense.0.values);
    eprintln!(
        "{c} channels, gradients x{scale:e}: latents off the dense pass: sparse {sparse_err:e}, lazy {lazy_err:e}"
    );
    // Where eps is comparable to sqrt(v) the closed form is within 0.3% of each gap's
    // moves, and without a restoring force those offsets add up.
    let bound = if scale < 1e-3 { 1e-4 } else { 1e-5 };
    assert!(sparse_err <= bound, "sparse {sparse_err:e}");
    assert!(lazy_err > 100.0 * sparse_err.max(1e-6), "lazy {lazy_err:e}");
    let rel = |a: &[f32], b: &[f32]| {
        let scale = b.iter().fold(f32::MIN_POSITIVE, |m, x| m.max(x.abs()));
        worst(a, b) / scale
    };
    assert!(rel(&adam.m, &dense.1.m) <= 1e-4);
    assert!(rel(&adam.v, &dense.1.v) <= 1e-4);
    for (kernel, (grid, adam, _)) in kernels.iter().zip(&sparse).skip(1) {
        assert_eq!(grid.values, reference.values, "{kernel:?}");
        assert_eq!(
            (&adam.m, &adam.v),
            (&sparse[0].1.m, &sparse[0].1.v),
            "{kernel:?}"
        );
    }
}
