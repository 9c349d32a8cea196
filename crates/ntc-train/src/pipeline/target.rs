//! A quality target (`ntc compress --target-psnr DB [--target-psnr-channel NAME=DB]`):
//! what a file must reach, and how far a compressed file is from it.

use anyhow::{Result, bail, ensure};

use super::outcome::Compressed;
use crate::io::load::TextureSetData;

/// What a file must reach: a pooled PSNR, and PSNRs of channels that matter.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct QualityTarget {
    /// Pooled PSNR over every channel and mip that counts, in dB.
    pub psnr: Option<f64>,
    /// `(name, dB)`: a channel by its name (`normal.x`), or every channel of a map by the
    /// map's name (`normal`: `normal.x`, `normal.y`, `normal.z`), each at least `dB`.
    pub channels: Vec<(String, f64)>,
}

impl QualityTarget {
    /// Checks the target against `data`'s channels.
    ///
    /// # Errors
    /// No target at all, a PSNR that is not a finite positive number, or a name that is
    /// neither a channel nor a map (naming the channels there are).
    pub fn check(&self, data: &TextureSetData) -> Result<()> {
        ensure!(
            self.psnr.is_some() || !self.channels.is_empty(),
            "a quality target needs --target-psnr or --target-psnr-channel"
        );
        for db in self.psnr.iter().chain(self.channels.iter().map(|(_, d)| d)) {
            ensure!(
                db.is_finite() && *db > 0.0,
                "a target PSNR must be a positive number of dB, not {db}"
            );
        }
        for (name, _) in &self.channels {
            if self.indices(data, name).is_empty() {
                let names: Vec<&str> = data.channels.iter().map(|c| c.name.as_str()).collect();
                bail!(
                    "--target-psnr-channel {name:?}: the set has no such channel or map (its channels: {})",
                    names.join(", ")
                );
            }
        }
        Ok(())
    }

    fn indices(&self, data: &TextureSetData, name: &str) -> Vec<usize> {
        let prefix = format!("{name}.");
        data.channels
            .iter()
            .enumerate()
            .filter(|(_, c)| c.name == name || c.name.starts_with(&prefix))
            .map(|(i, _)| i)
            .collect()
    }

    /// The worst shortfall of `c` over the targets, dB (positive: all reached).
    pub fn margin(&self, data: &TextureSetData, c: &Compressed) -> f64 {
        let mut m = self.psnr.map_or(f64::INFINITY, |t| c.quality.psnr - t);
        for (name, t) in &self.channels {
            for i in self.indices(data, name) {
                m = m.min(c.quality.psnr_per_channel[i] - t);
            }
        }
        m
    }
}
