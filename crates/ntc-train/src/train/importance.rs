//! Error-driven texel sampling ([`super::TrainConfig::error_sampling`]): a share of each
//! step's texels is drawn where the model's error is, the rest uniformly, and each texel's
//! squared error is weighted by the uniform density over the mixture's (an importance
//! weight), so the loss a run minimises is still the plain mean squared error that PSNR
//! measures; what changes is where its samples go, and so the gradient's noise.
//!
//! The error is measured on tiles of each mip large enough to have some
//! ([`MIN_TEXELS`]): a few texels per tile ([`SAMPLES_PER_TILE`]) through the model's
//! forward pass, now and then during the run ([`REFRESHES`]). A tile's share of the
//! error-driven draws is proportional to its area times its RMS error (the magnitude of a
//! texel's loss gradient, which is what importance sampling for low variance wants), and
//! within a tile texels are uniform.

use rayon::prelude::*;

use crate::io::load::TextureSetData;
use crate::model::{Model, TileWork};
use crate::rng::Rng;

/// Mips of fewer texels are drawn uniformly (a step's batch covers them many times over).
pub const MIN_TEXELS: usize = 64 * 64;

/// Most tiles of one mip: the tile side doubles from 16 until there are at most this many.
pub const MAX_TILES: usize = 4096;

/// Texels measured per tile at each refresh.
pub const SAMPLES_PER_TILE: u32 = 4;

/// How many times a run measures its error (evenly over the schedule, the first after
/// `1 / REFRESHES` of it; until then every texel is uniform).
pub const REFRESHES: u32 = 16;

/// One mip's tiles: where error-driven draws land and what each texel weighs.
#[derive(Clone, Debug)]
struct MipTiles {
    width: u32,
    height: u32,
    tile: u32,
    tiles_x: u32,
    /// Cumulative share of the error-driven draws, tile by tile (row-major), ending at 1.
    cdf: Vec<f32>,
    /// The importance weight of every texel of each tile.
    weight: Vec<f32>,
}

impl MipTiles {
    fn layout(width: u32, height: u32) -> (u32, u32, u32) {
        let mut tile = 16u32;
        while (width.div_ceil(tile) as usize) * (height.div_ceil(tile) as usize) > MAX_TILES {
            tile *= 2;
        }
        (tile, width.div_ceil(tile), height.div_ceil(tile))
    }

    /// Texels `x0..x1, y0..y1` of tile `k`.
    fn bounds(&self, k: usize) -> (u32, u32, u32, u32) {
        let (tx, ty) = (k as u32 % self.tiles_x, k as u32 / self.tiles_x);
        let (x0, y0) = (tx * self.tile, ty * self.tile);
        (
            x0,
            (x0 + self.tile).min(self.width),
            y0,
            (y0 + self.tile).min(self.height),
        )
    }

    /// From each tile's mean squared error: the mixture of `1 - share` uniform draws and
    /// `share` draws in proportion to area times RMS error.
    fn from_errors(width: u32, height: u32, share: f32, mse: &[f64]) -> MipTiles {
        let (tile, tiles_x, _) = Self::layout(width, height);
        let mut tiles = MipTiles {
            width,
            height,
            tile,
            tiles_x,
            cdf: Vec::with_capacity(mse.len()),
            weight: Vec::with_capacity(mse.len()),
        };
        let areas: Vec<f64> = (0..mse.len())
            .map(|k| {
                let (x0, x1, y0, y1) = tiles.bounds(k);
                f64::from((x1 - x0) * (y1 - y0))
            })
            .collect();
        let scores: Vec<f64> = areas
            .iter()
            .zip(mse)
            .map(|(a, e)| a * e.max(0.0).sqrt())
            .collect();
        let total: f64 = scores.iter().sum();
        let texels = f64::from(width) * f64::from(height);
        let share = f64::from(share);
        let mut sum = 0.0;
        for (k, &s) in scores.iter().enumerate() {
            // A tile's share of the error-driven draws; uniform when nothing has error.
            let q = if total > 0.0 {
                s / total
            } else {
                areas[k] / texels
            };
            sum += q;
            tiles.cdf.push(sum as f32);
            // Uniform density over the mixture's, in this tile.
            let density = (1.0 - share) + share * q * texels / areas[k];
            tiles.weight.push((1.0 / density) as f32);
        }
        if let Some(last) = tiles.cdf.last_mut() {
            *last = 1.0;
        }
        tiles
    }

    /// A texel and its weight: error-driven with probability `share`, else uniform.
    fn draw(&self, share: f32, r: &mut Rng) -> (u32, u32, f32) {
        let (x, y) = if r.unit() < share {
            let u = r.unit();
            let k = self
                .cdf
                .partition_point(|&c| c <= u)
                .min(self.cdf.len() - 1);
            let (x0, x1, y0, y1) = self.bounds(k);
            (x0 + r.below(x1 - x0), y0 + r.below(y1 - y0))
        } else {
            (r.below(self.width), r.below(self.height))
        };
        let k = (y / self.tile) * self.tiles_x + x / self.tile;
        (x, y, self.weight[k as usize])
    }
}

/// Every mip's tiles, as last measured.
#[derive(Clone, Debug, Default)]
pub struct ErrorMap {
    share: f32,
    mips: Vec<Option<MipTiles>>,
}

impl ErrorMap {
    /// Measures `model`'s error on `data` (the network view) and makes the map that draws
    /// `share` of the texels by it. `refresh` numbers the measurement (its texels are drawn
    /// from `seed` and it). Runs on the current rayon pool, one `TileWork` per worker.
    pub fn measure(
        model: &Model,
        data: &TextureSetData,
        share: f32,
        seed: u64,
        refresh: u32,
        works: &mut [&mut TileWork],
    ) -> ErrorMap {
        let c = data.channel_count();
        let mut mips = Vec::with_capacity(data.mips.len());
        for (m, target) in data.mips.iter().enumerate() {
            let (w, h) = (target.width, target.height);
            if (w as usize) * (h as usize) < MIN_TEXELS {
                mips.push(None);
                continue;
            }
            let (tile, tiles_x, tiles_y) = MipTiles::layout(w, h);
            let probe = MipTiles {
                width: w,
                height: h,
                tile,
                tiles_x,
                cdf: Vec::new(),
                weight: Vec::new(),
            };
            let n_tiles = (tiles_x * tiles_y) as usize;
            let mut texels = Vec::with_capacity(n_tiles * SAMPLES_PER_TILE as usize);
            for k in 0..n_tiles {
                let mut r =
                    Rng::stream(seed ^ 0xE7707, u64::from(refresh) << 8 | m as u64, k as u64);
                let (x0, x1, y0, y1) = probe.bounds(k);
                for _ in 0..SAMPLES_PER_TILE {
                    texels.push((x0 + r.below(x1 - x0), y0 + r.below(y1 - y0)));
                }
            }
            let chunk = texels.len().div_ceil(works.len().max(1));
            let sse: Vec<f64> = works
                .par_iter_mut()
                .zip(texels.par_chunks(chunk.max(1)))
                .flat_map_iter(|(work, texels)| {
                    let mut out = vec![0.0f32; texels.len() * c];
                    model.forward(m as u32, texels, work, &mut out);
                    texels
                        .iter()
                        .zip(out.chunks_exact(c))
                        .map(|(&(x, y), o)| {
                            let at = (y as usize * w as usize + x as usize) * c;
                            o.iter()
                                .zip(&target.data[at..at + c])
                                .map(|(&a, &b)| f64::from(a - b) * f64::from(a - b))
                                .sum::<f64>()
                        })
                        .collect::<Vec<f64>>()
                })
                .collect();
            let per = SAMPLES_PER_TILE as usize;
            let mse: Vec<f64> = sse
                .chunks_exact(per)
                .map(|s| s.iter().sum::<f64>() / (per * c) as f64)
                .collect();
            mips.push(Some(MipTiles::from_errors(w, h, share, &mse)));
        }
        ErrorMap { share, mips }
    }

    /// A texel of `mip` (of size `w x h`) and its loss weight: by the map when it has the
    /// mip, else uniform with weight 1.
    #[inline]
    pub fn draw(&self, mip: u32, (w, h): (u32, u32), r: &mut Rng) -> (u32, u32, f32) {
        match self.mips.get(mip as usize) {
            Some(Some(tiles)) => tiles.draw(self.share, r),
            _ => (r.below(w), r.below(h), 1.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The weights are the uniform density over the mixture's: their mean over the draws
    /// is 1 (the loss stays an estimate of the plain mean), the error-driven share lands in
    /// the tiles in proportion to area times RMS error, and no error at all is uniform.
    #[test]
    fn draws_follow_the_error_and_weights_undo_it() {
        let (w, h) = (64, 32); // 4 x 2 tiles of 16
        let mut mse = vec![0.0; 8];
        mse[5] = 4.0; // RMS 2
        mse[2] = 1.0; // RMS 1
        let share = 0.5;
        let tiles = MipTiles::from_errors(w, h, share, &mse);
        let mut hits = [0u32; 8];
        let mut weight_sum = 0.0f64;
        let n = 200_000;
        let mut r = Rng::new(7);
        for _ in 0..n {
            let (x, y, wt) = tiles.draw(share, &mut r);
            assert!(x < w && y < h);
            hits[((y / 16) * 4 + x / 16) as usize] += 1;
            weight_sum += f64::from(wt);
        }
        let mean = weight_sum / f64::from(n);
        assert!((mean - 1.0).abs() < 0.01, "mean weight {mean}");
        // Tile 5: 1/16 uniform + 1/2 * 2/3 by error; tile 2: 1/16 + 1/2 * 1/3; others 1/16.
        let p = |k: usize| f64::from(hits[k]) / f64::from(n);
        assert!((p(5) - (0.0625 + 1.0 / 3.0)).abs() < 0.01, "{hits:?}");
        assert!((p(2) - (0.0625 + 1.0 / 6.0)).abs() < 0.01, "{hits:?}");
        assert!((p(0) - 0.0625).abs() < 0.01, "{hits:?}");

        let flat = MipTiles::from_errors(w, h, share, &[0.0; 8]);
        assert!(flat.weight.iter().all(|&x| (x - 1.0).abs() < 1e-6));
    }

    #[test]
    fn tiles_cover_odd_sizes_and_stay_few() {
        for (w, h) in [(100, 37), (4096, 4096), (64, 64), (8192, 1024)] {
            let (tile, tx, ty) = MipTiles::layout(w, h);
            assert!((tx * ty) as usize <= MAX_TILES, "{w}x{h}");
            assert!(tx * tile >= w && ty * tile >= h);
            let tiles = MipTiles::from_errors(w, h, 0.5, &vec![1.0; (tx * ty) as usize]);
            let mut r = Rng::new(1);
            for _ in 0..1000 {
                let (x, y, wt) = tiles.draw(0.5, &mut r);
                assert!(x < w && y < h && wt > 0.0);
            }
        }
    }
}
