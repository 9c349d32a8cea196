//! Latent channels taken out of a trained model, for rate control (`crate::target`): the
//! model keeps what it learned and a short continued run adapts it to its new rate.
//!
//! The network's input row is the four G0 cells' channels side by side (`4 c0`), then the
//! G1 blend (`c1`), the positional encoding and the LOD (`docs/FORMAT.md`). A G0 channel is
//! four columns of the first layer, a G1 channel one. Every level has the same channel
//! counts, so a channel goes from every level's grid at once.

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

    fn replace_first_layer(&mut self, inputs: usize, rows: &[f32], b: &[f32]) {
        let old = &self.layers[0];
        self.layers[0] = Dense::from_rows(inputs, old.outputs, old.activation, rows, b);
        for l in &mut self.layers {
            l.quant = None;
        }
        self.sync_transposed();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::profile::Profile;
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
        let data = crate::bench::synthetic_set(64, 64, 5);
        let shape = crate::profile::Shape {
            hidden: vec![16, 16],
            ..Profile::P1_0.shape()
        };
        let mut m = crate::train::init_model(&data, &shape, 3);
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
}
