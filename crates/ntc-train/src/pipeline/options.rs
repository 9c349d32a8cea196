//! [`Options`]: everything that decides what a compression makes, as a user or an asset
//! pipeline sets it, and the checks that refuse a bad setting before any work.

use std::time::Duration;

use anyhow::{Result, ensure};
use ntc_format::Addressing;

use super::profile::{Profile, ShapeOverrides};
use super::target::QualityTarget;
use crate::io::load::{LoadOptions, TextureSetData};
use crate::model::Shape;
use crate::train::TrainConfig;

/// Everything that decides what [`super::compress`] makes.
#[derive(Clone, Debug)]
pub struct Options {
    /// The reference profile: the rate aimed at (its name, in BPPC) and the design the
    /// shape starts from ([`super::Rates`]).
    pub profile: Profile,
    /// Aim at this rate (BPPC) instead of the profile's, within [`super::RATE_TOLERANCE`]; the
    /// design then follows the profile nearest it.
    pub bppc: Option<f64>,
    /// Changes to the profile's shape.
    pub overrides: ShapeOverrides,
    /// How the maps are found and loaded.
    pub load: LoadOptions,
    /// The training run (steps, batch, seed, threads, learning rates, time budget).
    pub train: TrainConfig,
    /// The texture addressing the material is trained for.
    pub addressing: Addressing,
    /// Find the smallest file that reaches this quality instead of training for a rate.
    pub target: Option<QualityTarget>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            profile: Profile::P1_0,
            bppc: None,
            overrides: ShapeOverrides::default(),
            load: LoadOptions::default(),
            train: TrainConfig::default(),
            addressing: Addressing::Wrap,
            target: None,
        }
    }
}

/// The encoder a material's metadata names (`encoder`), and `ntc batch`'s records: outputs
/// of another version are made again.
pub const ENCODER: &str = concat!("ntc-rs ", env!("CARGO_PKG_VERSION"));

impl Options {
    /// Whether a manual shape option sets the grids (then no rate is fitted).
    pub(crate) fn grids_overridden(&self) -> bool {
        let o = &self.overrides;
        o.g0_divisor.is_some()
            || o.c0.is_some()
            || o.b0.is_some()
            || o.c1.is_some()
            || o.b1.is_some()
    }

    /// The profile's table shape with the overrides applied, checked: what a manual shape
    /// trains, and the shape of a set too small for its profile's rate.
    ///
    /// # Errors
    /// An override the format cannot store.
    pub fn shape(&self) -> Result<Shape> {
        self.profile.shape().with(&self.overrides)
    }

    /// The metadata [`super::compress_set`] writes (before the `psnr` it measures last).
    pub(crate) fn metadata(&self, steps: u32) -> Vec<(String, String)> {
        let config = &self.train;
        let profile = match self.bppc {
            Some(x) => format!("bppc {x}"),
            None => self.profile.name().to_string(),
        };
        vec![
            ("encoder".to_string(), ENCODER.to_string()),
            ("profile".to_string(), profile),
            ("steps".to_string(), steps.to_string()),
            ("batch".to_string(), config.batch.to_string()),
            ("seed".to_string(), config.seed.to_string()),
            ("threads".to_string(), config.threads.to_string()),
            (
                "weights".to_string(),
                if config.int8 { "int8" } else { "f16" }.to_string(),
            ),
        ]
    }

    /// The hidden layers the run trains for `data`: `--hidden`'s, else
    /// [`super::profile::hidden_layers`] for the rate aimed at and the run's length (its
    /// time budget, or the default one for the set's size; a step run counts as short).
    pub fn hidden(&self, data: &TextureSetData) -> Vec<usize> {
        if let Some(h) = &self.overrides.hidden {
            return h.clone();
        }
        let seconds = self
            .train
            .budget(data.width, data.height)
            .map(|b| b.as_secs_f64());
        let texels = u64::from(data.width) * u64::from(data.height);
        let target = self.bppc.unwrap_or(self.profile.bppc());
        super::profile::hidden_layers(target, texels, seconds)
    }

    /// Checks the settings a user types, so that a bad value fails before any work.
    ///
    /// # Errors
    /// Naming the setting: zero steps, a batch outside 1..=2^24, no threads, learning rates
    /// outside (0, 10), a time budget that is not a positive number of seconds.
    pub fn check(&self) -> Result<()> {
        let t = &self.train;
        ensure!(t.steps != Some(0), "--steps must be at least 1");
        ensure!(
            (1..=1 << 24).contains(&t.batch),
            "--batch must be between 1 and 16777216 texels"
        );
        ensure!(t.threads >= 1, "--threads must be at least 1");
        ensure!(
            (1.0..=16.0).contains(&t.batch_growth),
            "--batch-growth must be 1 to 16, not {}",
            t.batch_growth
        );
        for (name, share) in [
            ("--straight-through", t.straight_through_fraction),
            ("--finetune", t.finetune_fraction),
        ] {
            ensure!(
                (0.0..=0.9).contains(&share),
                "{name} must be a share of the run from 0 to 0.9, not {share}"
            );
        }
        ensure!(
            t.straight_through_fraction + t.finetune_fraction <= 0.9,
            "--straight-through and --finetune together must leave a tenth of the run to \
             noisy training, not {} + {}",
            t.straight_through_fraction,
            t.finetune_fraction
        );
        for (name, lr) in [
            ("--lr-latents", t.lr_latents),
            ("--lr-network", t.lr_network),
        ] {
            ensure!(
                lr.is_finite() && lr > 0.0 && lr < 10.0,
                "{name} must be in (0, 10), not {lr}"
            );
        }
        if let Some(b) = t.time_budget {
            ensure!(
                !b.is_zero(),
                "--time-budget must be a positive number of seconds"
            );
        }
        if let Some(x) = self.bppc {
            ensure!(
                x.is_finite() && x > 0.0,
                "--bppc must be a positive number of bits per pixel per channel, not {x}"
            );
        }
        let chooser = match (self.bppc, &self.target) {
            (Some(_), _) => Some("--bppc"),
            (None, Some(_)) => Some("a quality target"),
            (None, None) => None,
        };
        if let Some(who) = chooser {
            ensure!(
                !self.grids_overridden(),
                "{who} chooses the grids itself: give it without --g0-divisor, --c0, --b0, --c1 and --b1"
            );
        }
        self.shape().map(drop)
    }
}

/// A time budget in seconds as the command line gives it.
///
/// # Errors
/// Unless it is a positive, finite number.
pub fn time_budget(seconds: f64) -> Result<Duration> {
    ensure!(
        seconds.is_finite() && seconds > 0.0,
        "--time-budget must be a positive number of seconds"
    );
    Ok(Duration::from_secs_f64(seconds))
}
