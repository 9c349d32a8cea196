//! How a model starts: [`init_model`] lays out the feature levels of a shape with latents
//! of small uniform noise and PyTorch-style weights; [`latents_from_data`]
//! (`--latent-init pca`) starts each grid cell at the principal components of the texels
//! it covers instead, so the network starts from features that already separate the
//! material's texels.

use crate::io::load::TextureSetData;
use crate::model::{LatentGrid, Model, ModelLevel, Shape, level_layout};
use crate::rng::Rng;

/// A fresh model of `shape` for `data`, initialised from `seed`: latents uniform in
/// `±1/4 Q`-ish small values, PyTorch-style network weights, and output biases at each
/// channel's mean so training starts from the average material. Its outputs are the set's
/// network channels (derived channels are not trained).
pub fn init_model(data: &TextureSetData, shape: &Shape, seed: u64) -> Model {
    let data = &*data.network_view();
    let mip_count = data.mips.len() as u32;
    let mut rng = Rng::stream(seed, 0x1417, 0);
    let init = 0.1f32;
    let levels = level_layout(data.width, data.height, mip_count, shape.g0_shift)
        .into_iter()
        .map(|l| {
            let mut grid = |(w, h): (u32, u32), channels: u32, bits: u8| {
                let mut g = LatentGrid {
                    width: w,
                    height: h,
                    channels,
                    bits,
                    values: Vec::new(),
                };
                let (lo, hi) = g.range();
                g.values = crate::mem::zeros(w as usize * h as usize * channels as usize);
                for v in &mut g.values {
                    *v = rng.uniform(-init, init).clamp(lo, hi);
                }
                g
            };
            ModelLevel {
                first_mip: l.first_mip,
                last_mip: l.last_mip,
                g0: grid(l.g0, shape.c0, shape.b0),
                g1: grid(l.g1, shape.c1, shape.b1),
            }
        })
        .collect();
    let c = data.channel_count();
    let mut model = Model::new(
        data.width,
        data.height,
        mip_count,
        levels,
        &shape.hidden,
        c,
        &mut rng,
    );
    let mip0 = &data.mips[0].data;
    let texels = (mip0.len() / c) as f64;
    let last = model.layers.last_mut().expect("at least one layer");
    for ch in 0..c {
        let mean: f64 = mip0.iter().skip(ch).step_by(c).map(|&v| f64::from(v)).sum();
        last.b[ch] = (mean / texels) as f32;
    }
    model.sync_transposed();
    model
}

/// The size of one principal component in latent units: its standard deviation maps to
/// this, so that +-1.25 sigma fills the training range `[-(N-1)/2N, 1/2]` and the tails
/// clamp (chosen at 1500 steps: `docs/results/experiments/2026-12-16-latent-init-pca.md`).
const SIGMA_SCALE: f32 = 0.4;

/// Sets the first `min(channels, C)` features of every cell of every grid to the projection
/// of the mean of the texels the cell covers (in the level's first mip) on the data's
/// principal components, largest first, scaled by `SIGMA_SCALE` and clamped to the
/// grid's range. Features past the set's channel count keep their values.
pub fn latents_from_data(model: &mut Model, data: &TextureSetData) {
    let c = data.channel_count();
    let (mean, components) = principal_components(data);
    for level in &mut model.levels {
        let mip = &data.mips[level.first_mip as usize];
        for grid in [&mut level.g0, &mut level.g1] {
            project(
                grid,
                mip.width,
                mip.height,
                &mip.data,
                c,
                &mean,
                &components,
            );
        }
    }
}

/// The channel means of mip 0 and its principal components `(sigma, direction)`, largest
/// variance first (Jacobi eigen-decomposition of the `C x C` covariance of a subsample).
fn principal_components(data: &TextureSetData) -> (Vec<f64>, Vec<(f64, Vec<f64>)>) {
    let c = data.channel_count();
    let texels = &data.mips[0].data;
    let n = texels.len() / c;
    // At most about 2^18 texels: the covariance of a few channels needs no more.
    let stride = (n / (1 << 18)).max(1);
    let samples = || texels.chunks_exact(c).step_by(stride);
    let count = samples().count() as f64;
    let mut mean = vec![0.0f64; c];
    for t in samples() {
        for (m, &v) in mean.iter_mut().zip(t) {
            *m += f64::from(v);
        }
    }
    mean.iter_mut().for_each(|m| *m /= count);
    let mut cov = vec![0.0f64; c * c];
    for t in samples() {
        for i in 0..c {
            let di = f64::from(t[i]) - mean[i];
            for j in 0..c {
                cov[i * c + j] += di * (f64::from(t[j]) - mean[j]);
            }
        }
    }
    cov.iter_mut().for_each(|v| *v /= count);
    let (values, vectors) = jacobi(cov, c);
    let mut order: Vec<usize> = (0..c).collect();
    order.sort_by(|&a, &b| values[b].total_cmp(&values[a]));
    let components = order
        .into_iter()
        .map(|k| {
            (
                values[k].max(0.0).sqrt(),
                (0..c).map(|i| vectors[i * c + k]).collect(),
            )
        })
        .collect();
    (mean, components)
}

/// Eigenvalues and eigenvectors (columns of the returned matrix) of the symmetric `n x n`
/// matrix `a`, by cyclic Jacobi rotations.
fn jacobi(mut a: Vec<f64>, n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut v = vec![0.0f64; n * n];
    for i in 0..n {
        v[i * n + i] = 1.0;
    }
    for _sweep in 0..64 {
        let off: f64 = (0..n)
            .flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i * n + j] * a[i * n + j])
            .sum();
        if off < 1e-30 {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                let apq = a[p * n + q];
                if apq.abs() < 1e-300 {
                    continue;
                }
                let theta = (a[q * n + q] - a[p * n + p]) / (2.0 * apq);
                // tan of the angle that zeroes a[p][q]: the smaller root of t^2 + 2 theta t = 1.
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let cs = 1.0 / (t * t + 1.0).sqrt();
                let sn = t * cs;
                for k in 0..n {
                    let (akp, akq) = (a[k * n + p], a[k * n + q]);
                    a[k * n + p] = cs * akp - sn * akq;
                    a[k * n + q] = sn * akp + cs * akq;
                }
                for k in 0..n {
                    let (apk, aqk) = (a[p * n + k], a[q * n + k]);
                    a[p * n + k] = cs * apk - sn * aqk;
                    a[q * n + k] = sn * apk + cs * aqk;
                }
                for k in 0..n {
                    let (vkp, vkq) = (v[k * n + p], v[k * n + q]);
                    v[k * n + p] = cs * vkp - sn * vkq;
                    v[k * n + q] = sn * vkp + cs * vkq;
                }
            }
        }
    }
    ((0..n).map(|i| a[i * n + i]).collect(), v)
}

/// Writes the projections of the cell means of `texels` (`w x h x c`) into `grid`.
fn project(
    grid: &mut LatentGrid,
    w: u32,
    h: u32,
    texels: &[f32],
    c: usize,
    mean: &[f64],
    components: &[(f64, Vec<f64>)],
) {
    let (gw, gh, gc) = (
        grid.width as usize,
        grid.height as usize,
        grid.channels as usize,
    );
    let mut sums = vec![0.0f64; gw * gh * c];
    let mut counts = vec![0u32; gw * gh];
    for y in 0..h as usize {
        let cy = y * gh / h as usize;
        for x in 0..w as usize {
            let cell = cy * gw + x * gw / w as usize;
            counts[cell] += 1;
            let t = &texels[(y * w as usize + x) * c..][..c];
            for (s, &v) in sums[cell * c..][..c].iter_mut().zip(t) {
                *s += f64::from(v);
            }
        }
    }
    let (lo, hi) = grid.range();
    for (cell, &count) in counts.iter().enumerate() {
        if count == 0 {
            continue; // a grid finer than its mip: the cell keeps its random start
        }
        let avg = &sums[cell * c..][..c];
        for (k, (sigma, dir)) in components.iter().enumerate().take(gc) {
            if *sigma < 1e-6 {
                continue;
            }
            let p: f64 = (0..c)
                .map(|i| (avg[i] / f64::from(count) - mean[i]) * dir[i])
                .sum();
            grid.values[cell * gc + k] = ((p / sigma) as f32 * SIGMA_SCALE).clamp(lo, hi);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::load::{ChannelInfo, Mip, TextureSetData, mip_chain};

    #[test]
    fn the_first_features_follow_the_data_s_main_directions() {
        // Channel 0 ramps along x, channel 1 along y at a third of the amplitude, channel 2
        // is constant: the first component is x, the second y, the third has no variance.
        let n = 32u32;
        let data: Vec<f32> = (0..n * n)
            .flat_map(|i| {
                let (x, y) = ((i % n) as f32 / 31.0, (i / n) as f32 / 31.0);
                [x, 0.3 + 0.3 * y, 0.5]
            })
            .collect();
        let channel = |i: u8| ChannelInfo {
            name: format!("c{i}"),
            semantic: ntc_format::Semantic::Other,
            color_space: ntc_format::ColorSpace::Linear,
            source: 0,
            component: i,
            derived: None,
        };
        let set = TextureSetData {
            width: n,
            height: n,
            channels: (0..3).map(channel).collect(),
            sources: vec![],
            mips: mip_chain(
                Mip {
                    width: n,
                    height: n,
                    data,
                },
                3,
            ),
        };
        let shape = Shape::profile("1.0").unwrap();
        let before = init_model(&set, &shape, 3);
        let mut model = before.clone();
        latents_from_data(&mut model, &set);
        let g = &model.levels[0].g0;
        let (lo, hi) = g.range();
        assert!(g.values.iter().all(|v| (lo..=hi).contains(v)));
        let feature =
            |cx: u32, cy: u32, k: u32| g.values[((cy * g.width + cx) * g.channels + k) as usize];
        // Feature 0 is monotone in x (either sign) and constant in y; feature 1 the reverse.
        let row: Vec<f32> = (0..g.width).map(|x| feature(x, 3, 0)).collect();
        let rising = row.windows(2).all(|w| w[1] >= w[0]);
        let falling = row.windows(2).all(|w| w[1] <= w[0]);
        assert!(
            (rising || falling) && (row[0] - row[row.len() - 1]).abs() > 0.5,
            "{row:?}"
        );
        assert!((feature(5, 0, 0) - feature(5, g.height - 1, 0)).abs() < 1e-3);
        let col: Vec<f32> = (0..g.height).map(|y| feature(2, y, 1)).collect();
        assert!((col[0] - col[col.len() - 1]).abs() > 0.5, "{col:?}");
        // No variance left for a third component, and features past the channel count
        // keep their random start.
        let k = 2usize;
        let untouched = |l: &LatentGrid, b: &LatentGrid| {
            (0..(l.width * l.height) as usize).all(|cell| {
                let c = l.channels as usize;
                l.values[cell * c + k..(cell + 1) * c] == b.values[cell * c + k..(cell + 1) * c]
            })
        };
        assert!(untouched(g, &before.levels[0].g0));
        assert!(untouched(&model.levels[0].g1, &before.levels[0].g1));
    }

    #[test]
    fn jacobi_finds_the_eigenpairs_of_a_symmetric_matrix() {
        // [[2, 1], [1, 2]]: eigenvalues 3 and 1, eigenvectors (1, 1) and (1, -1) / sqrt 2.
        let (values, vectors) = jacobi(vec![2.0, 1.0, 1.0, 2.0], 2);
        let mut v = values.clone();
        v.sort_by(f64::total_cmp);
        assert!(
            (v[0] - 1.0).abs() < 1e-12 && (v[1] - 3.0).abs() < 1e-12,
            "{values:?}"
        );
        let big = if values[0] > values[1] { 0 } else { 1 };
        let (x, y) = (vectors[big], vectors[2 + big]);
        assert!(
            (x.abs() - y.abs()).abs() < 1e-12 && x * y > 0.0,
            "{vectors:?}"
        );
    }
}
