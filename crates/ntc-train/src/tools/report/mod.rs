//! The rate-distortion report (`ntc report`): NTC profiles and BC baselines on a list of
//! material sets, measured by the project's definitions, as a markdown table, a JSON file
//! and a PSNR-over-BPPC plot.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context as _, Result, ensure};

use crate::io::load::{self, LoadOptions, MapSpec, TextureSetData};
use crate::pipeline::profile::Profile;
use crate::pipeline::{self, Options};
use crate::tools::baseline::{self, Baseline, BcAim, BcProfile};
use crate::train::TrainConfig;

mod markdown;
mod plot;

pub use crate::eval::{Codec, Measurement};
pub use markdown::{PAPER_TABLE_3, markdown, mean};
pub use plot::{PLOT_SIZE, Rate, plot, plot_rate};

/// A report's row: one codec measured on one set.
pub type Row = Measurement;

/// What to run on each set.
#[derive(Clone, Debug)]
pub struct ReportConfig {
    /// NTC profiles.
    pub profiles: Vec<Profile>,
    /// Baselines (BC profiles, Basis Universal modes).
    pub baselines: Vec<Baseline>,
    /// Also measure each NTC material transcoded to this BC profile (transcode on load):
    /// the row `NTC ... -> BC ...`, on disk the .ntc, in memory the BC blocks.
    pub transcode: Option<BcProfile>,
    /// Training settings for every NTC run (its `time_budget` is the per-run budget).
    pub train: TrainConfig,
    /// Also train NTC at these fractions of each set's BC rate (a third of BC medium's, a
    /// quarter of BC high's: the figures `ntc eval --baseline` gives as
    /// [`Measurement::ntc_target_bppc`]), the comparisons the project's quality aims are
    /// stated in. The BC profile is encoded for it even when `baselines` leaves it out.
    pub aims: Vec<BcAim>,
}

impl ReportConfig {
    /// How many runs (codecs) one set takes.
    pub fn runs_per_set(&self) -> usize {
        let extra = self
            .aims
            .iter()
            .filter(|a| !self.baselines.contains(&Baseline::Bc(a.profile())))
            .count();
        let ntc = self.profiles.len() + self.aims.len();
        ntc * (1 + usize::from(self.transcode.is_some())) + self.baselines.len() + extra
    }
}

/// An NTC material a report kept from an earlier, interrupted run of it (`--resume`).
#[derive(Clone, Debug)]
pub struct Kept {
    /// The material.
    pub material: ntc_format::Material,
    /// Its file's bytes.
    pub bytes: u64,
    /// The training time the earlier run recorded for it.
    pub seconds: Option<f64>,
}

/// What [`run_set`] does with NTC materials, each named for its file by the profile or
/// the aim's tag (`third-bc-medium`, [`BcAim::tag`]).
pub trait Store {
    /// The material an earlier run kept under `tag` (its row's NTC profile `profile`), to
    /// be measured instead of trained.
    ///
    /// # Errors
    /// A kept file that cannot be read.
    fn kept(&mut self, tag: &str, profile: &str) -> Result<Option<Kept>>;

    /// Keeps a trained material (e.g. writes it next to the report).
    ///
    /// # Errors
    /// A failed write.
    fn keep(&mut self, tag: &str, material: &ntc_format::Material) -> Result<()>;
}

/// Runs every codec of `config` on `set`, calling `done` after each. NTC materials go to
/// `store`, and one it kept from an earlier run is measured rather than trained again.
///
/// # Errors
/// A training or baseline failure, or what `store` returns.
pub fn run_set(
    name: &str,
    set: &TextureSetData,
    config: &ReportConfig,
    store: &mut dyn Store,
    mut done: impl FnMut(&Row),
) -> Result<Vec<Row>> {
    let mut rows = Vec::new();
    for &b in &config.baselines {
        let r =
            baseline::measure_baseline(name, set, b).with_context(|| format!("{b} on {name}"))?;
        done(&r);
        rows.push(r);
    }
    // (options, what a failure names, the kept file's tag, the row's NTC profile name).
    let mut runs: Vec<(Options, String, &str, &str)> = config
        .profiles
        .iter()
        .map(|&profile| {
            let options = Options {
                profile,
                train: config.train.clone(),
                ..Options::default()
            };
            (
                options,
                format!("profile {profile}"),
                profile.name(),
                profile.name(),
            )
        })
        .collect();
    for &aim in &config.aims {
        let bc = Codec::Bc {
            profile: aim.profile().name().to_string(),
        };
        let bppc = match rows.iter().find(|r| r.codec == bc) {
            Some(r) => r.bppc,
            None => {
                let r = baseline::measure(name, set, aim.profile());
                done(&r);
                let bppc = r.bppc;
                rows.push(r);
                bppc
            }
        } / aim.divisor();
        let options = Options {
            bppc: Some(bppc),
            train: config.train.clone(),
            ..Options::default()
        };
        let what = format!(
            "{bppc:.3} BPPC ({} of {}'s)",
            aim.fraction(),
            aim.profile().name()
        );
        runs.push((options, what, aim.tag(), aim.label()));
    }
    for (options, what, tag, ntc_profile) in runs {
        let (material, mut r) = match store.kept(tag, ntc_profile)? {
            Some(kept) => {
                check_kept(&kept.material, &options, name, tag)?;
                let decoded = crate::decode(&kept.material, crate::Mips::All).mips;
                let mut r =
                    crate::eval::ntc_measurement(name, &kept.material, kept.bytes, set, &decoded);
                r.seconds = kept.seconds;
                (kept.material, r)
            }
            None => {
                let compressed = pipeline::compress_set(set, &options, |_| {})
                    .with_context(|| format!("training {name} at {what}"))?;
                store.keep(tag, &compressed.material)?;
                let r = compressed.measurement(name, set);
                (compressed.material, r)
            }
        };
        let ntc_profile = ntc_profile.to_string();
        r.codec = Codec::Ntc {
            profile: ntc_profile.clone(),
        };
        done(&r);
        let bytes = r.bytes;
        rows.push(r);
        if let Some(profile) = config.transcode {
            let mut t = baseline::transcoded(name, &material, bytes, set, profile);
            t.set = name.to_string();
            t.codec = Codec::Transcoded {
                ntc: ntc_profile,
                bc: profile.name().to_string(),
            };
            done(&t);
            rows.push(t);
        }
    }
    Ok(rows)
}

/// A kept file must be what this report would train: the settings its options write in
/// the metadata (the profile or rate, batch, seed, weights) are the file's, else an error
/// naming the first that differs. Not the thread count, so that a report cut off on one
/// machine can be resumed on another; the time budget is not in the file.
fn check_kept(
    material: &ntc_format::Material,
    options: &Options,
    set: &str,
    tag: &str,
) -> Result<()> {
    for (key, want) in options.metadata(0) {
        if matches!(key.as_str(), "steps" | "encoder" | "threads") {
            continue;
        }
        let got = material
            .metadata
            .iter()
            .find(|(k, _)| *k == key)
            .map(|(_, v)| v.as_str());
        ensure!(
            got == Some(want.as_str()),
            "--resume: {set}'s kept {tag} file was trained with {key} {}, and this report \
             asks for {want}; run it without --resume, or remove the file",
            got.unwrap_or("(not recorded)")
        );
    }
    Ok(())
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
    /// Measure the `.ntc` files an earlier run of this report left in `ntc/` instead of
    /// training them again (their training time from its `results.json`); implies `force`.
    pub resume: bool,
    /// How the report was asked for, recorded in it (e.g. the command line).
    pub command: Vec<String>,
}

/// The files a report writes, in the order [`run`] returns them.
pub const REPORT_FILES: [&str; 5] = [
    "report.md",
    "results.json",
    "rd.png",
    "rd-disk.png",
    "rd-memory.png",
];

/// The report folder as a [`Store`]: `ntc/<set>_<tag>.ntc`, and with `resume` the files
/// and `results.json` rows an earlier run left.
struct Folder<'a> {
    dir: PathBuf,
    set: &'a str,
    resume: bool,
    earlier: &'a [serde_json::Value],
}

impl Folder<'_> {
    fn path(&self, tag: &str) -> PathBuf {
        self.dir.join(format!("{}_{tag}.ntc", self.set))
    }
}

impl Store for Folder<'_> {
    fn kept(&mut self, tag: &str, profile: &str) -> Result<Option<Kept>> {
        let path = self.path(tag);
        if !self.resume || !path.exists() {
            return Ok(None);
        }
        let limits = ntc_format::Limits::default();
        let bytes = ntc_format::read_bounded(&path, limits.max_file_size)?;
        let material = ntc_format::Material::from_bytes(&bytes, &limits)
            .with_context(|| format!("{} is not a valid .ntc file", path.display()))?;
        let seconds = self
            .earlier
            .iter()
            .find(|r| {
                r["set"] == self.set
                    && r["codec"]["kind"] == "ntc"
                    && r["codec"]["profile"] == profile
            })
            .and_then(|r| r["seconds"].as_f64());
        Ok(Some(Kept {
            material,
            bytes: bytes.len() as u64,
            seconds,
        }))
    }

    fn keep(&mut self, tag: &str, material: &ntc_format::Material) -> Result<()> {
        let path = self.path(tag);
        material
            .write_to_path(&path)
            .with_context(|| format!("cannot write {}", path.display()))
    }
}

/// The rows of an earlier run's `results.json` in `out`, none if there is none.
fn earlier_rows(out: &Path) -> Result<Vec<serde_json::Value>> {
    let path = out.join(REPORT_FILES[1]);
    if !path.exists() {
        return Ok(Vec::new());
    }
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let json: serde_json::Value = serde_json::from_str(&text)
        .with_context(|| format!("{} is not a report's results.json", path.display()))?;
    Ok(json["rows"].as_array().cloned().unwrap_or_default())
}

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
    if !run.force && !run.resume {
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
    let earlier = if run.resume {
        earlier_rows(out)?
    } else {
        Vec::new()
    };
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
        let mut folder = Folder {
            dir: out.join("ntc"),
            set: name,
            resume: run.resume,
            earlier: &earlier,
        };
        let mut set_rows = run_set(name, &data, config, &mut folder, |r| {
            finished += 1;
            progress(&format!(
                "[{finished}/{runs}] {name} {}: {:.2} dB at {:.3} BPPC ({:.3} on disk, \
                     {:.3} in memory) in {:.1} s",
                r.codec.label(),
                r.psnr,
                r.bppc,
                r.disk_bppc,
                r.memory_bppc,
                r.seconds.unwrap_or(0.0)
            ));
        })?;
        rows.append(&mut set_rows);
        let json = serde_json::json!({ "machine": machine, "command": run.command, "rows": rows });
        ntc_format::write_atomic(&files[1], serde_json::to_string_pretty(&json)?.as_bytes())?;
    }
    let minutes = started.elapsed().as_secs_f64() / 60.0;
    let preamble = preamble(run, &machine, minutes);
    ntc_format::write_atomic(&files[0], markdown(&rows, &preamble).as_bytes())?;
    for (file, rate) in files[2..]
        .iter()
        .zip([Rate::Stored, Rate::Disk, Rate::Memory])
    {
        let mut png = std::io::Cursor::new(Vec::new());
        plot_rate(&rows, rate)?.write_to(&mut png, image::ImageFormat::Png)?;
        ntc_format::write_atomic(file, png.get_ref())?;
    }
    Ok(files.to_vec())
}

/// What the report says first: how it was made and what its figures count.
fn preamble(run: &ReportRun, machine: &str, minutes: f64) -> String {
    let config = &run.config;
    let budget = config.train.time_budget.map_or(0.0, |b| b.as_secs_f64());
    format!(
        "# Rate-distortion report\n\nMade by `ntc report` (ntc-rs {}) in {minutes:.0} min{} on {machine}:\n\n```sh\n{}\n```\n\nNTC: each profile trained for a {budget} s budget (seed {}, batch {}); BC: `block_compression` \
         (BC7 \"basic\"), every mip encoded. PSNR pooled over all channels and all mips down to 4x4, \
         BPPC counts every stored byte of all mips over mip 0's texels x channels; on disk: the .ntc, \
         BC as KTX2 at zstd 19, Basis as .basis files (UASTC zstd'd); in memory: NTC's latents and \
         weights, BC blocks for the rest.{}{}\n",
        env!("CARGO_PKG_VERSION"),
        if run.resume {
            " (resumed: the NTC files an earlier run trained, measured again)"
        } else {
            ""
        },
        run.command
            .iter()
            .map(|a| if a.is_empty() { "''" } else { a.as_str() })
            .collect::<Vec<_>>()
            .join(" "),
        config.train.seed,
        config.train.batch,
        config
            .aims
            .iter()
            .map(|a| format!(
                " NTC {}: trained for {} of each set's {} BPPC (as `--bppc`).",
                a.label(),
                a.fraction(),
                a.profile().name()
            ))
            .collect::<String>(),
        basis_settings(&config.baselines),
    )
}

/// The Basis Universal settings, if a Basis baseline ran.
fn basis_settings(baselines: &[Baseline]) -> String {
    #[cfg(feature = "basis")]
    if baselines.iter().any(|b| matches!(b, Baseline::Basis(_))) {
        use crate::tools::baseline::basis;
        return format!(
            " Basis: basisu {}, UASTC level {} with RDO quality scalar {} and zstd {}, ETC1S \
             quality {}, transcoded to BC.",
            basis::BASISU_VERSION,
            basis::UASTC_LEVEL,
            basis::UASTC_RDO,
            basis::ZSTD_LEVEL,
            basis::ETC1S_QUALITY
        );
    }
    let _ = baselines;
    String::new()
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
