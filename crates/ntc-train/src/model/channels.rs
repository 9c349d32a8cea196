//! Latent channels taken out of a trained model, for rate control (`pipeline::search`): the
//! model keeps what it learned and a short continued run adapts it to its new rate.
//!
//! The network's input row is the four G0 cells' channels side by side (`4 c0`), then the
//! G1 blend (`c1`), the positional encoding and the LOD (`docs/FORMAT.md`). A G0 channel is
//! four columns of the first layer, a G1 channel one. Every level has the same channel
//! counts, so a channel goes from every level's grid at once.
//!
//! Where one channel is too coarse a step (at 0.15-0.2 BPPC one G1 channel is 17% of the
//! rate), one level's grid is resampled to fewer cells instead ([`Model::resize_grid`]):
//! the format lets each grid have any size (`docs/FORMAT.md` §3), and every decoder maps a
//! texel to a grid by the grid's own size.

use super::params::{Dense, LatentGrid, Model};

/// One of a level's two latent grids.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Grid {
    /// The high-resolution grid, sampled at its four cells around a texel.
    G0,
    /// The low-resolution grid, sampled bilinearly.
    G1,
}

impl Model {
    /// Latent channels per cell of `grid` (the same on every level).
    pub fn grid_channels(&self, grid: Grid) -> u32 {
        let l = &self.levels[0];
        match grid {
            Grid::G0 => l.g0.channels,
            Grid::G1 => l.g1.channels,
        }
    }

    /// The first layer's input columns that read channel `k` of `grid`.
    fn columns(&self, grid: Grid, k: u32) -> Vec<usize> {
        let c0 = self.grid_channels(Grid::G0) as usize;
        match grid {
            Grid::G0 => (0..4).map(|n| n * c0 + k as usize).collect(),
            Grid::G1 => vec![4 * c0 + k as usize],
        }
    }

    fn grids_mut(&mut self, grid: Grid) -> impl Iterator<Item = &mut LatentGrid> {
        self.levels.iter_mut().map(move |l| match grid {
            Grid::G0 => &mut l.g0,
            Grid::G1 => &mut l.g1,
        })
    }

    /// The mean of channel `k` of `grid` over every level's cells.
    pub fn channel_mean(&self, grid: Grid, k: u32) -> f32 {
        let (mut sum, mut n) = (0.0f64, 0usize);
        for l in &self.levels {
            let g = match grid {
                Grid::G0 => &l.g0,
                Grid::G1 => &l.g1,
            };
            let c = g.channels as usize;
            for cell in g.values.chunks_exact(c) {
                sum += f64::from(cell[k as usize]);
            }
            n += g.cells();
        }
        if n == 0 { 0.0 } else { (sum / n as f64) as f32 }
    }

    /// Sets channel `k` of `grid` to its mean on every cell: what the model computes after
    /// [`Model::remove_channel`] (which moves that constant into the biases), so the loss
    /// this costs is what the channel is worth.
    pub fn flatten_channel(&mut self, grid: Grid, k: u32) {
        let mean = self.channel_mean(grid, k);
        for g in self.grids_mut(grid) {
            let c = g.channels as usize;
            for cell in g.values.chunks_exact_mut(c) {
                cell[k as usize] = mean;
            }
        }
    }

    /// Removes channel `k` of `grid` from every level, its first-layer columns with it (their
    /// weight times the channel's mean goes to the biases). The layers lose any int8
    /// training (a continued run trains for it again).
    ///
    /// # Panics
    /// If the grid has one channel only, or `k` is not one of its channels.
    pub fn remove_channel(&mut self, grid: Grid, k: u32) {
        let c = self.grid_channels(grid);
        assert!(c > 1 && k < c, "channel {k} of {c} cannot be removed");
        let mean = self.channel_mean(grid, k);
        let columns = self.columns(grid, k);
        let layer = &self.layers[0];
        let (inputs, outputs) = (layer.inputs, layer.outputs);
        let w = layer.weights_unpadded();
        let mut b = layer.b[..outputs].to_vec();
        let mut rows = Vec::with_capacity(outputs * (inputs - columns.len()));
        for o in 0..outputs {
            let row = &w[o * inputs..(o + 1) * inputs];
            for &i in &columns {
                b[o] += row[i] * mean;
            }
            rows.extend(
                row.iter()
                    .enumerate()
                    .filter(|(i, _)| !columns.contains(i))
                    .map(|(_, &v)| v),
            );
        }
        self.replace_first_layer(inputs - columns.len(), &rows, &b);
        for g in self.grids_mut(grid) {
            let c = g.channels as usize;
            g.values = g
                .values
                .chunks_exact(c)
                .flat_map(|cell| {
                    cell.iter()
                        .enumerate()
                        .filter(|(i, _)| *i != k as usize)
                        .map(|(_, &v)| v)
                })
                .collect();
            g.channels -= 1;
        }
    }

    /// Every level's grids as the file will store them (finest level first): their sizes,
    /// channels and bits.
    pub fn layout(&self) -> Vec<[ntc_format::GridShape; 2]> {
        let shape = |g: &LatentGrid| ntc_format::GridShape {
            width: g.width,
            height: g.height,
            channels: g.channels,
            bits: g.bits,
        };
        self.levels
            .iter()
            .map(|l| [shape(&l.g0), shape(&l.g1)])
            .collect()
    }

    /// Resamples `grid` of level `level` to `width x height` cells (each at most the
    /// present size): each new cell is the area-weighted mean of the old cells it covers
    /// (both grids spanning the texture), one axis after the other. A constant grid stays
    /// constant, and the same size changes nothing.
    ///
    /// # Panics
    /// If `level` is not a level, or a new extent is 0 or above the present one.
    pub fn resize_grid(&mut self, level: usize, grid: Grid, width: u32, height: u32) {
        let g = match grid {
            Grid::G0 => &mut self.levels[level].g0,
            Grid::G1 => &mut self.levels[level].g1,
        };
        assert!(
            (1..=g.width).contains(&width) && (1..=g.height).contains(&height),
            "a {}x{} grid cannot be resized to {width}x{height}",
            g.width,
            g.height
        );
        let c = g.channels as usize;
        let (w, h) = (g.width as usize, g.height as usize);
        // Across: `h` rows of `width` cells.
        let across = box_weights(g.width, width);
        let mut rows = vec![0.0f32; h * width as usize * c];
        for y in 0..h {
            for (x, taps) in across.iter().enumerate() {
                let out = &mut rows[(y * width as usize + x) * c..][..c];
                for &(i, wt) in taps {
                    let cell = &g.values[(y * w + i) * c..][..c];
                    for (o, v) in out.iter_mut().zip(cell) {
                        *o += wt * v;
                    }
                }
            }
        }
        // Down: `height` rows of the resampled rows.
        let down = box_weights(g.height, height);
        let row = width as usize * c;
        let mut values = vec![0.0f32; height as usize * row];
        for (y, taps) in down.iter().enumerate() {
            let out = &mut values[y * row..][..row];
            for &(j, wt) in taps {
                for (o, v) in out.iter_mut().zip(&rows[j * row..][..row]) {
                    *o += wt * v;
                }
            }
        }
        // The means stay in the training range (a convex blend of values in it), but keep
        // the rounding of the weights from stepping over its ends.
        let (lo, hi) = g.range();
        for v in &mut values {
            *v = v.clamp(lo, hi);
        }
        (g.width, g.height, g.values) = (width, height, values);
    }

    fn replace_first_layer(&mut self, inputs: usize, rows: &[f32], b: &[f32]) {
        let old = &self.layers[0];
        self.layers[0] = Dense::from_rows(inputs, old.outputs, old.activation, rows, b);
        for l in &mut self.layers {
            l.quant = None;
        }
        self.sync_transposed();
    }
}

/// For each of `to` cells spanning what `from` cells span (`to <= from`), the old cells it
/// covers and the share of its width each covers (summing to 1).
fn box_weights(from: u32, to: u32) -> Vec<Vec<(usize, f32)>> {
    // In units of 1 / (from * to): old cell `i` spans `[i to, (i + 1) to)`, new cell `k`
    // spans `[k from, (k + 1) from)`, so the overlaps are exact integers.
    let (from, to) = (u64::from(from), u64::from(to));
    (0..to)
        .map(|k| {
            let (a, b) = (k * from, (k + 1) * from);
            (a / to..b.div_ceil(to))
                .filter_map(|i| {
                    let overlap = b.min((i + 1) * to).saturating_sub(a.max(i * to));
                    (overlap > 0).then(|| (i as usize, (overlap as f64 / from as f64) as f32))
                })
                .collect()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::profile::Profile;
    use crate::rng::Rng;

    fn decoded(model: &Model) -> Vec<f32> {
        (0..model.mip_count)
            .flat_map(|m| model.decode_mip(m))
            .collect()
    }

    fn worst(a: &[f32], b: &[f32]) -> f32 {
        a.iter()
            .zip(b)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max)
    }

    fn model() -> Model {
        let data = crate::io::load::synthetic_set(64, 64, 5);
        let shape = crate::model::Shape {
            hidden: vec![16, 16],
            ..Profile::P1_0.shape()
        };
        let mut m = crate::train::init_model(&data, &shape, 3);
        // f32 products: the removal is exact arithmetic, and bf16 operands (where the CPU
        // has them) would round the folded bias and the kept weights differently.
        let exact = m.kernel().exact();
        assert!(m.set_kernel(exact));
        // Random first-layer weights everywhere (a fresh model's are), so a wrong column
        // shows in the output.
        let mut rng = Rng::new(5);
        for w in &mut m.layers[0].w {
            if *w != 0.0 {
                *w = rng.uniform(-0.5, 0.5);
            }
        }
        m.sync_transposed();
        m
    }

    fn grid(m: &Model, grid: Grid) -> &LatentGrid {
        match grid {
            Grid::G0 => &m.levels[0].g0,
            Grid::G1 => &m.levels[0].g1,
        }
    }

    #[test]
    fn removing_a_flat_channel_changes_nothing_and_removing_a_used_one_does() {
        for which in [Grid::G0, Grid::G1] {
            let (k, mut m) = (2, model());
            let c = m.grid_channels(which) as usize;
            let full = decoded(&m);
            let mut cut = m.clone();
            cut.remove_channel(which, k as u32);
            let d = worst(&full, &decoded(&cut));
            assert!(
                d > 1e-3,
                "{which:?}: removing a used channel changed nothing ({d})"
            );

            m.flatten_channel(which, k as u32);
            let flat = decoded(&m);
            // Cell 1's next channel, which must sit where `k` did after the removal.
            let kept = grid(&m, which).values[c + k + 1];
            m.remove_channel(which, k as u32);
            assert_eq!(m.grid_channels(which) as usize, c - 1);
            assert_eq!(grid(&m, which).values[(c - 1) + k], kept);
            assert_eq!(
                grid(&m, which).values.len(),
                grid(&m, which).cells() * (c - 1)
            );
            let d = worst(&flat, &decoded(&m));
            assert!(
                d < 1e-5,
                "{which:?}: removing a flat channel moved a texel by {d}"
            );
        }
    }

    #[test]
    fn box_weights_cover_each_new_cell_once() {
        for (from, to) in [(8, 8), (8, 5), (512, 476), (7, 1), (3, 2)] {
            let w = box_weights(from, to);
            assert_eq!(w.len(), to as usize);
            // Each new cell's shares sum to 1; each old cell gives `to / from` in all.
            let mut given = vec![0.0f64; from as usize];
            for taps in &w {
                let sum: f32 = taps.iter().map(|t| t.1).sum();
                assert!((sum - 1.0).abs() < 1e-5, "{from}->{to}: {sum}");
                for &(i, s) in taps {
                    given[i] += f64::from(s);
                }
            }
            for g in given {
                assert!((g - f64::from(to) / f64::from(from)).abs() < 1e-5);
            }
        }
        assert_eq!(box_weights(4, 4)[2], vec![(2, 1.0)]);
        assert_eq!(box_weights(3, 2)[0], vec![(0, 2.0 / 3.0), (1, 1.0 / 3.0)]);
    }

    #[test]
    fn resizing_a_grid_keeps_its_mean_and_the_same_size_changes_nothing() {
        let mut m = model();
        let before = m.clone();
        for which in [Grid::G0, Grid::G1] {
            let g = grid(&m, which);
            let (w, h) = (g.width, g.height);
            m.resize_grid(0, which, w, h);
            assert_eq!(grid(&m, which), grid(&before, which));
        }
        assert_eq!(m, before);
        for which in [Grid::G0, Grid::G1] {
            let g = grid(&m, which).clone();
            let c = g.channels;
            let (w, h) = (g.width * 3 / 4, g.height - 1);
            let mean = |g: &LatentGrid, k: u32| {
                let n = g.cells() as f64;
                g.values
                    .chunks_exact(c as usize)
                    .map(|cell| f64::from(cell[k as usize]))
                    .sum::<f64>()
                    / n
            };
            let mut r = m.clone();
            r.resize_grid(0, which, w, h);
            let out = grid(&r, which);
            assert_eq!((out.width, out.height, out.channels), (w, h, c));
            assert_eq!(out.values.len(), out.cells() * c as usize);
            for k in 0..c {
                assert!((mean(out, k) - mean(&g, k)).abs() < 1e-5, "{which:?} {k}");
            }
            // Not the same values: a used grid resampled moves the decoded texels.
            let d = worst(&decoded(&m), &decoded(&r));
            assert!(d > 1e-4, "{which:?}: resizing changed nothing ({d})");
            // The other levels and grids are untouched.
            assert_eq!(r.levels[1..], m.levels[1..]);
        }
        // A constant grid stays constant.
        let mut flat = m.clone();
        for v in &mut flat.levels[0].g1.values {
            *v = 0.125;
        }
        let (w, h) = (flat.levels[0].g1.width, flat.levels[0].g1.height);
        flat.resize_grid(0, Grid::G1, w - 1, h / 2);
        assert!(
            flat.levels[0]
                .g1
                .values
                .iter()
                .all(|v| (v - 0.125).abs() < 1e-6)
        );
    }
}
