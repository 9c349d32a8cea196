//! The rate-distortion report (`ntc report`): NTC profiles and BC baselines on a list of
//! material sets, measured by the project's definitions, as a markdown table, a JSON file
//! and a PSNR-over-BPPC plot.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context as _, Result, ensure};

use crate::io::load::{self, LoadOptions, MapSpec, TextureSetData};
use crate::pipeline::profile::Profile;
use crate::pipeline::{self, Options};
use crate::tools::baseline::{self, BcProfile};
use crate::train::TrainConfig;

mod markdown;
mod plot;

pub use crate::eval::{Codec, Measurement};
pub use markdown::{PAPER_TABLE_3, markdown, mean};
pub use plot::{PLOT_SIZE, plot};

/// A report's row: one codec measured on one set.
pub type Row = Measurement;

/// What to run on each set.
#[derive(Clone, Debug)]
pub struct ReportConfig {
    /// NTC profiles.
    pub profiles: Vec<Profile>,
    /// BC baselines.
    pub baselines: Vec<BcProfile>,
    /// Training settings for every NTC run (its `time_budget` is the per-run budget).
    pub train: TrainConfig,
    /// Also train NTC at a third of each set's BC medium rate (its
    /// [`Measurement::ntc_target_bppc`], the figure `ntc eval --baseline bc-medium` gives),
    /// the comparison the project's quality aim is stated in. BC medium is encoded for it
    /// even when `baselines` leaves it out.
    pub third_of_bc_medium: bool,
}

impl ReportConfig {
    /// How many runs (codecs) one set takes.
    pub fn runs_per_set(&self) -> usize {
        let extra_medium = !self.baselines.contains(&BcProfile::Medium);
        self.profiles.len()
            + self.baselines.len()
            + usize::from(self.third_of_bc_medium) * (1 + usize::from(extra_medium))
    }
}

/// The NTC profile name of [`ReportConfig::third_of_bc_medium`]'s runs (their label is
/// `NTC 1/3 BC medium`).
pub const THIRD_OF_BC_MEDIUM: &str = "1/3 BC medium";

/// Runs every codec of `config` on `set`, calling `done` after each. NTC materials are
/// handed to `keep` (e.g. to be written next to the report) with a name for the file: the
/// profile, or `third-bc-medium`.
///
/// # Errors
/// A training failure, or what `keep` returns.
pub fn run_set(
    name: &str,
    set: &TextureSetData,
    config: &ReportConfig,
    mut keep: impl FnMut(&str, &ntc_format::Material) -> Result<()>,
    mut done: impl FnMut(&Row),
) -> Result<Vec<Row>> {
    let mut rows = Vec::new();
    for &profile in &config.baselines {
        let r = baseline::measure(name, set, profile);
        done(&r);
        rows.push(r);
    }
    // (options, what a failure names, the kept file's tag: the profile or third-bc-medium).
    let mut runs: Vec<(Options, String, &str)> = config
        .profiles
        .iter()
        .map(|&profile| {
            let options = Options {
                profile,
                train: config.train.clone(),
                ..Options::default()
            };
            (options, format!("profile {profile}"), profile.name())
        })
        .collect();
    if config.third_of_bc_medium {
        let medium = Codec::Bc {
            profile: BcProfile::Medium.name().to_string(),
        };
        let aim = match rows.iter().find(|r| r.codec == medium) {
            Some(r) => r.ntc_target_bppc,
            None => {
                let r = baseline::measure(name, set, BcProfile::Medium);
                done(&r);
                let aim = r.ntc_target_bppc;
                rows.push(r);
                aim
            }
        }
        .context("BC medium's measurement has no NTC target rate")?;
        let options = Options {
            bppc: Some(aim),
            train: config.train.clone(),
            ..Options::default()
        };
        runs.push((
            options,
            format!("{aim:.3} BPPC (a third of BC medium's)"),
            "third-bc-medium",
        ));
    }
    for (options, what, tag) in runs {
        let compressed = pipeline::compress_set(set, &options, |_| {})
            .with_context(|| format!("training {name} at {what}"))?;
        let mut r = compressed.measurement(name, set);
        if options.bppc.is_some() {
            r.codec = Codec::Ntc {
                profile: THIRD_OF_BC_MEDIUM.to_string(),
            };
        }
        keep(tag, &compressed.material)?;
        done(&r);
        rows.push(r);
    }
    Ok(rows)
}

/// A whole report: where the sets are and where it goes.
#[derive(Clone, Debug)]
pub struct ReportRun {
    /// Material folders or manifests, one per set.
    pub sets: Vec<PathBuf>,
    /// Output folder: `report.md`, `results.json`, `rd.png`, `ntc/<set>_<profile>.ntc`.
    pub output: PathBuf,
    /// What runs on each set.
    pub config: ReportConfig,
    /// Downsample every set so that its longer side is at most this.
    pub max_size: Option<u32>,
    /// Replace report files that exist.
    pub force: bool,
    /// How the report was asked for, recorded in it (e.g. the command line).
    pub command: Vec<String>,
}

/// The files a report writes, in the order [`run`] returns them.
pub const REPORT_FILES: [&str; 3] = ["report.md", "results.json", "rd.png"];

/// Runs a whole report: every set is found before any work starts (a typo fails in
/// seconds, not hours), `results.json` is rewritten after each set (partial results
/// survive an interrupted run), then `report.md` and `rd.png`; all writes are atomic.
/// `progress` gets one line per finished run. Runs on the current rayon pool's threads.
///
/// # Errors
/// Report files that exist without `force`, a set that cannot be found or loaded, two
/// sets of one name, a training failure, a failed write.
pub fn run(run: &ReportRun, mut progress: impl FnMut(&str)) -> Result<Vec<PathBuf>> {
    let out = &run.output;
    let files = REPORT_FILES.map(|f| out.join(f));
    if !run.force {
        for f in &files {
            ensure!(
                !f.exists(),
                "{} already exists; pass --force to replace it",
                f.display()
            );
        }
    }
    let options = LoadOptions {
        max_size: run.max_size,
        ..LoadOptions::default()
    };
    let mut sets: Vec<(String, Vec<MapSpec>)> = Vec::new();
    for path in &run.sets {
        let specs = load::discover(path, &options)?;
        let name = set_name(path);
        ensure!(
            !sets.iter().any(|(n, _)| *n == name),
            "two sets are named {name}"
        );
        sets.push((name, specs));
    }
    std::fs::create_dir_all(out.join("ntc"))
        .with_context(|| format!("cannot create output folder {}", out.display()))?;
    let config = &run.config;
    let runs = sets.len() * config.runs_per_set();
    let machine = format!(
        "{}, {} threads",
        crate::kernels::cpu_name(),
        config.train.threads
    );
    let started = Instant::now();
    let mut rows: Vec<Row> = Vec::new();
    let mut finished = 0;
    for (name, specs) in &sets {
        let data = load::load(specs, &options)?;
        progress(&format!(
            "{name}: {}x{}, {} channels",
            data.width,
            data.height,
            data.channel_count()
        ));
        let mut set_rows = run_set(
            name,
            &data,
            config,
            |tag, material| {
                let path = out.join("ntc").join(format!("{name}_{tag}.ntc"));
                material
                    .write_to_path(&path)
                    .with_context(|| format!("cannot write {}", path.display()))
            },
            |r| {
                finished += 1;
                progress(&format!(
                    "[{finished}/{runs}] {name} {}: {:.2} dB at {:.3} BPPC in {:.1} s",
                    r.codec.label(),
                    r.psnr,
                    r.bppc,
                    r.seconds.unwrap_or(0.0)
                ));
            },
        )?;
        rows.append(&mut set_rows);
        let json = serde_json::json!({ "machine": machine, "command": run.command, "rows": rows });
        ntc_format::write_atomic(&files[1], serde_json::to_string_pretty(&json)?.as_bytes())?;
    }
    let budget = config.train.time_budget.map_or(0.0, |b| b.as_secs_f64());
    let preamble = format!(
        "# Rate-distortion report\n\nMade by `ntc report` (ntc-rs {}) in {:.0} min on {machine}:\n\n```sh\n{}\n```\n\nNTC: each profile trained for a {budget} s budget (seed {}, batch {}); BC: `block_compression` \
         (BC7 \"basic\"), every mip encoded. PSNR pooled over all channels and all mips down to 4x4, \
         BPPC counts every stored byte of all mips over mip 0's texels x channels.{}\n",
        env!("CARGO_PKG_VERSION"),
        started.elapsed().as_secs_f64() / 60.0,
        run.command
            .iter()
            .map(|a| if a.is_empty() { "''" } else { a.as_str() })
            .collect::<Vec<_>>()
            .join(" "),
        config.train.seed,
        config.train.batch,
        if config.third_of_bc_medium {
            " NTC 1/3 BC medium: trained for a third of each set's BC medium BPPC (as `--bppc`)."
        } else {
            ""
        },
    );
    ntc_format::write_atomic(&files[0], markdown(&rows, &preamble).as_bytes())?;
    let mut png = std::io::Cursor::new(Vec::new());
    plot(&rows)?.write_to(&mut png, image::ImageFormat::Png)?;
    ntc_format::write_atomic(&files[2], png.get_ref())?;
    Ok(files.to_vec())
}

/// A set's name: its folder's or manifest's file stem.
fn set_name(path: &Path) -> String {
    path.file_stem().map_or_else(
        || path.display().to_string(),
        |s| s.to_string_lossy().into_owned(),
    )
}

#[cfg(test)]
mod tests;
