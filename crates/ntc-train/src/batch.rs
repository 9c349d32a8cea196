//! A whole material library: what `ntc batch` runs, safe to run anywhere, any number of
//! times, in pieces ([docs/BATCH.md](../../../docs/BATCH.md)).
//!
//! - A [`Library`] is a folder of material folders, or a TOML list with per-material
//!   overrides ([`Library::open`]).
//! - A [`Shard`] picks every `count`-th material of the library sorted by name, so shards
//!   are disjoint and together cover it; [`Shard::from_env`] reads a Slurm array task or a
//!   Kubernetes Indexed Job from the environment.
//! - [`run`] compresses the shard's materials into `<output>/<name>.ntc` with a record
//!   `<output>/<name>.json` ([`Record`]: its measurement, or its error), each written
//!   atomically, the record last. A material whose record is `ok` for the same input content
//!   ([`input_hash`]), settings ([`settings_hash`]) and encoder, and whose `.ntc` is there at
//!   the recorded size, is skipped; a task killed half-way leaves no `.ntc` or record of the
//!   material it was on (the next run removes its temporary files and redoes it).
//! - [`summarize`] merges whatever records an output folder holds into a [`Summary`]
//!   (`summary.json`, `summary.md` by [`write_summary`]), so it can be built after any subset
//!   finished.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{Context as _, Result, bail, ensure};
use serde::{Deserialize, Serialize};
use sha2::{Digest as _, Sha256};

use crate::compress::{self, ENCODER, Options};
use crate::load;
use crate::profile::Profile;
use crate::target::QualityTarget;
use crate::train::Progress;

/// Per-material settings of a library list, over the command line's.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Overrides {
    /// `profile = "2.25"`.
    pub profile: Option<String>,
    /// `bppc = 0.9`: a rate instead of the profile's.
    pub bppc: Option<f64>,
    /// `time_budget = 60` (seconds).
    pub time_budget: Option<f64>,
    /// `steps = 4000`.
    pub steps: Option<u32>,
    /// `target_psnr = 38`: the smallest file that reaches it.
    pub target_psnr: Option<f64>,
}

impl Overrides {
    /// These settings, and `defaults`' where these have none.
    pub fn or(self, defaults: &Overrides) -> Overrides {
        Overrides {
            profile: self.profile.or_else(|| defaults.profile.clone()),
            bppc: self.bppc.or(defaults.bppc),
            time_budget: self.time_budget.or(defaults.time_budget),
            steps: self.steps.or(defaults.steps),
            target_psnr: self.target_psnr.or(defaults.target_psnr),
        }
    }

    /// `base` with these settings applied.
    ///
    /// # Errors
    /// An unknown profile or a time budget that is not a positive number of seconds.
    pub fn apply(&self, base: &Options) -> Result<Options> {
        let mut o = base.clone();
        if let Some(p) = &self.profile {
            o.profile = p.parse::<Profile>().map_err(anyhow::Error::msg)?;
            o.bppc = None;
        }
        if let Some(b) = self.bppc {
            ensure!(b.is_finite() && b > 0.0, "bppc = {b}: give a positive rate");
            o.bppc = Some(b);
        }
        if let Some(t) = self.time_budget {
            o.train.time_budget = Some(compress::time_budget(t)?);
        }
        if let Some(s) = self.steps {
            ensure!(s >= 1, "steps = 0: give at least 1");
            o.train.steps = Some(s);
        }
        if let Some(t) = self.target_psnr {
            o.target = Some(QualityTarget {
                psnr: Some(t),
                channels: Vec::new(),
            });
        }
        Ok(o)
    }
}

/// One material of a library.
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    /// Its name: the output's file stem.
    pub name: String,
    /// Its material folder or manifest.
    pub input: PathBuf,
    /// Its own settings (a list's `[[material]]` table and the list's top level).
    pub overrides: Overrides,
}

/// The materials `ntc batch` compresses, sorted by name.
#[derive(Clone, Debug, PartialEq)]
pub struct Library {
    /// The materials.
    pub entries: Vec<Entry>,
}

/// A library list: defaults at the top level, one `[[material]]` table per material.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ListFile {
    profile: Option<String>,
    bppc: Option<f64>,
    time_budget: Option<f64>,
    steps: Option<u32>,
    target_psnr: Option<f64>,
    #[serde(default)]
    material: Vec<ListEntry>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ListEntry {
    name: Option<String>,
    input: PathBuf,
    profile: Option<String>,
    bppc: Option<f64>,
    time_budget: Option<f64>,
    steps: Option<u32>,
    target_psnr: Option<f64>,
}

impl Library {
    /// The library at `path`: every folder in a folder (but `skip`, e.g. the output folder
    /// when it lies inside, and hidden ones), each a material named for its folder; or a
    /// `.toml` list:
    ///
    /// ```toml
    /// time_budget = 120          # defaults: profile, bppc, time_budget, steps, target_psnr
    /// [[material]]
    /// input = "Rock029"          # a material folder or manifest, relative to the list
    /// name = "rock"              # default: the input's file stem
    /// profile = "2.25"
    /// ```
    ///
    /// A material that is not a valid material is not an error here: [`run`] records it as
    /// failed.
    ///
    /// # Errors
    /// An unreadable folder or list, a list with unknown keys, bad or repeated names.
    pub fn open(path: &Path, skip: Option<&Path>) -> Result<Library> {
        let meta = std::fs::metadata(path)
            .with_context(|| format!("cannot read library {}", path.display()))?;
        let mut entries = if meta.is_dir() {
            let skip = skip.map(compress::absolute);
            let mut entries = Vec::new();
            let listing = std::fs::read_dir(path)
                .with_context(|| format!("cannot list library {}", path.display()))?;
            for e in listing {
                let e = e.with_context(|| format!("cannot list library {}", path.display()))?;
                let p = e.path();
                let name = e.file_name().to_string_lossy().into_owned();
                if name.starts_with('.')
                    || !p.is_dir()
                    || skip.as_ref() == Some(&compress::absolute(&p))
                {
                    continue;
                }
                entries.push(Entry {
                    name,
                    input: p,
                    overrides: Overrides::default(),
                });
            }
            entries
        } else {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read library {}", path.display()))?;
            let list: ListFile = toml::from_str(&text)
                .with_context(|| format!("{} is not a library list", path.display()))?;
            let defaults = Overrides {
                profile: list.profile,
                bppc: list.bppc,
                time_budget: list.time_budget,
                steps: list.steps,
                target_psnr: list.target_psnr,
            };
            let dir = path.parent().unwrap_or(Path::new(""));
            list.material
                .into_iter()
                .map(|m| {
                    let name = match m.name {
                        Some(n) => n,
                        None => m
                            .input
                            .file_stem()
                            .map(|s| s.to_string_lossy().into_owned())
                            .unwrap_or_default(),
                    };
                    let own = Overrides {
                        profile: m.profile,
                        bppc: m.bppc,
                        time_budget: m.time_budget,
                        steps: m.steps,
                        target_psnr: m.target_psnr,
                    };
                    Entry {
                        name,
                        input: dir.join(&m.input),
                        overrides: own.or(&defaults),
                    }
                })
                .collect()
        };
        entries.sort_by(|a, b| a.name.cmp(&b.name));
        for e in &entries {
            check_name(&e.name)?;
        }
        for pair in entries.windows(2) {
            ensure!(
                pair[0].name != pair[1].name,
                "two materials are named {:?} ({} and {}): give one another name",
                pair[0].name,
                pair[0].input.display(),
                pair[1].input.display()
            );
        }
        ensure!(!entries.is_empty(), "no materials in {}", path.display());
        Ok(Library { entries })
    }
}

/// A name is a plain file stem: not empty, no path separators, not hidden, not the summary's.
fn check_name(name: &str) -> Result<()> {
    ensure!(
        !name.is_empty()
            && !name.starts_with('.')
            && !name.contains(['/', '\\', '\0'])
            && name != "summary",
        "{name:?} cannot name a material's output: use letters, digits, '-', '_' or '.' (not first), and not \"summary\""
    );
    Ok(())
}

/// One piece of a library: material `i` (in name order) belongs to shard `i % count`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// This shard, `0..count`.
    pub index: u32,
    /// How many shards the library is split into.
    pub count: u32,
}

impl Default for Shard {
    fn default() -> Self {
        Shard { index: 0, count: 1 }
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl std::str::FromStr for Shard {
    type Err = String;

    /// `I/N` with `I < N`.
    fn from_str(s: &str) -> Result<Shard, String> {
        let bad = || format!("{s:?}: give I/N with 0 <= I < N, e.g. 0/4 (or auto)");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) = (
            i.trim().parse::<u32>().map_err(|_| bad())?,
            n.trim().parse::<u32>().map_err(|_| bad())?,
        );
        Shard::new(index, count).map_err(|e| format!("{s:?}: {e}"))
    }
}

impl Shard {
    /// Shard `index` of `count`.
    ///
    /// # Errors
    /// `count` is 0 or `index` is not below it.
    pub fn new(index: u32, count: u32) -> Result<Shard> {
        ensure!(count >= 1, "a library is split into at least 1 shard");
        ensure!(
            index < count,
            "shard {index} of {count}: the index must be below the count"
        );
        Ok(Shard { index, count })
    }

    /// The shard a scheduler's task is, from its environment (`get` reads a variable):
    /// a Slurm array task (`(SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN) /
    /// SLURM_ARRAY_TASK_STEP` of `SLURM_ARRAY_TASK_COUNT`), or a Kubernetes Indexed Job
    /// (`JOB_COMPLETION_INDEX` of `NTC_SHARD_COUNT`).
    ///
    /// # Errors
    /// Neither is there, or the values are not numbers that make a shard.
    pub fn from_env(get: impl Fn(&str) -> Option<String>) -> Result<Shard> {
        let number = |name: &str| -> Result<Option<u32>> {
            get(name)
                .map(|v| {
                    v.trim()
                        .parse::<u32>()
                        .with_context(|| format!("{name}={v:?} is not a number"))
                })
                .transpose()
        };
        if let Some(id) = number("SLURM_ARRAY_TASK_ID")? {
            let min = number("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let step = number("SLURM_ARRAY_TASK_STEP")?.unwrap_or(1).max(1);
            let count = number("SLURM_ARRAY_TASK_COUNT")?
                .context("SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not")?;
            ensure!(
                id >= min && (id - min) % step == 0,
                "Slurm array task {id} is not min {min} + a multiple of step {step}: submit an evenly spaced array (e.g. --array=0-7)"
            );
            return Shard::new((id - min) / step, count)
                .context("the Slurm array is not evenly spaced (e.g. --array=0-7)");
        }
        if let Some(index) = number("JOB_COMPLETION_INDEX")? {
            let count = number("NTC_SHARD_COUNT")?.context(
                "JOB_COMPLETION_INDEX is set but NTC_SHARD_COUNT is not: set it to the Job's completions",
            )?;
            return Shard::new(index, count);
        }
        bail!(
            "--shard auto: neither a Slurm array task (SLURM_ARRAY_TASK_ID) nor a Kubernetes Indexed Job (JOB_COMPLETION_INDEX) in the environment; give --shard I/N"
        )
    }

    /// Whether material `i` (in name order) is this shard's.
    pub fn owns(&self, i: usize) -> bool {
        i % self.count as usize == self.index as usize
    }
}

/// SHA-256 (hex) of what a material is made from: each map file's name and bytes, in the
/// order found, and the manifest's text when the input is one.
///
/// # Errors
/// A map or manifest cannot be read.
pub fn input_hash(input: &Path, specs: &[load::MapSpec]) -> Result<String> {
    let mut h = Sha256::new();
    let mut add = |path: &Path| -> Result<()> {
        let bytes =
            std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        for part in [name.as_bytes(), &bytes] {
            h.update((part.len() as u64).to_le_bytes());
            h.update(part);
        }
        Ok(())
    };
    if input.is_file() {
        add(input)?;
    }
    for s in specs {
        add(&s.path)?;
    }
    Ok(hex(&h.finalize()))
}

/// SHA-256 (hex) of the settings that decide the output: everything in `options` but the
/// thread count (the same settings on a machine with other cores reuse the output).
pub fn settings_hash(options: &Options) -> String {
    let mut o = options.clone();
    o.train.threads = 0;
    hex(&Sha256::digest(format!("{o:?}").as_bytes()))
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// How a material's compression ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// Compressed: the `.ntc` and its measurement.
    Ok,
    /// Not: the record holds the error.
    Failed,
}

/// What `<output>/<name>.json` holds: how a material was made and measured, or why not.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// The material's name.
    pub name: String,
    /// Its folder or manifest, as given.
    pub input: String,
    /// Ok or failed.
    pub status: Status,
    /// Why it failed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// [`ENCODER`].
    pub encoder: String,
    /// [`input_hash`] (empty if the inputs could not be read).
    pub input_hash: String,
    /// [`settings_hash`].
    pub settings_hash: String,
    /// The `.ntc`'s size in bytes.
    #[serde(default)]
    pub bytes: u64,
    /// Pooled PSNR against the loaded maps, dB.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub psnr: Option<f64>,
    /// Bits per pixel per channel.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bppc: Option<f64>,
    /// Wall time of this material (loading, training, measuring, writing), s.
    pub seconds: f64,
    /// Which shard made it, `I/N`.
    pub shard: String,
    /// The full measurement (`ntc eval --json`'s record).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measurement: Option<serde_json::Value>,
}

impl Record {
    /// Reads `path`, `None` if there is no such file.
    ///
    /// # Errors
    /// The file exists but cannot be read or is not a record.
    pub fn read(path: &Path) -> Result<Option<Record>> {
        match std::fs::read(path) {
            Ok(bytes) => serde_json::from_slice(&bytes)
                .map(Some)
                .with_context(|| format!("{} is not a material record", path.display())),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(e).with_context(|| format!("cannot read {}", path.display())),
        }
    }
}

/// How [`run`] runs.
#[derive(Clone, Debug)]
pub struct BatchOptions {
    /// The output folder (created if missing).
    pub output: PathBuf,
    /// Which materials are this run's.
    pub shard: Shard,
    /// Materials compressed at once (each with `base.train.threads` threads).
    pub jobs: usize,
    /// The settings of every material, under its [`Overrides`].
    pub base: Options,
}

/// What [`run`] reports as it goes (from its worker threads).
#[derive(Debug)]
pub enum BatchEvent<'a> {
    /// Up to date: its record matches (nothing is done).
    Skipped(&'a Entry),
    /// Started.
    Started(&'a Entry),
    /// A training step of this material finished.
    Training(&'a Entry, &'a Progress),
    /// Done or failed: its record is written.
    Finished(&'a Record),
}

/// What [`run`] did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct BatchReport {
    /// The shard's materials.
    pub materials: usize,
    /// Compressed now.
    pub done: usize,
    /// Up to date already.
    pub skipped: usize,
    /// Failed (their records say why).
    pub failed: usize,
}

/// Compresses the shard's materials of `library` into `options.output` (module docs).
/// A material that fails is recorded as failed and the others go on.
///
/// # Errors
/// The output folder cannot be made, or a record cannot be written.
pub fn run(
    library: &Library,
    options: &BatchOptions,
    events: impl Fn(BatchEvent<'_>) + Sync,
) -> Result<BatchReport> {
    std::fs::create_dir_all(&options.output)
        .with_context(|| format!("cannot create {}", options.output.display()))?;
    let mine: Vec<&Entry> = library
        .entries
        .iter()
        .enumerate()
        .filter(|(i, _)| options.shard.owns(*i))
        .map(|(_, e)| e)
        .collect();
    for e in &mine {
        remove_stale_temporaries(&options.output, &e.name);
    }
    let next = AtomicUsize::new(0);
    let report = Mutex::new(BatchReport {
        materials: mine.len(),
        ..BatchReport::default()
    });
    let fatal = Mutex::new(None);
    std::thread::scope(|scope| {
        for _ in 0..options.jobs.clamp(1, mine.len().max(1)) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(entry) = mine.get(i) else { break };
                    if fatal.lock().expect("not poisoned").is_some() {
                        break;
                    }
                    match one(entry, options, &events) {
                        Ok(outcome) => {
                            let mut r = report.lock().expect("not poisoned");
                            match outcome {
                                Outcome::Done => r.done += 1,
                                Outcome::Skipped => r.skipped += 1,
                                Outcome::Failed => r.failed += 1,
                            }
                        }
                        Err(e) => *fatal.lock().expect("not poisoned") = Some(e),
                    }
                }
            });
        }
    });
    if let Some(e) = fatal.into_inner().expect("not poisoned") {
        return Err(e);
    }
    Ok(report.into_inner().expect("not poisoned"))
}

enum Outcome {
    Done,
    Skipped,
    Failed,
}

/// The output paths of material `name`.
pub fn outputs(dir: &Path, name: &str) -> (PathBuf, PathBuf) {
    (
        dir.join(format!("{name}.ntc")),
        dir.join(format!("{name}.json")),
    )
}

/// Temporary files `write_atomic` left for this material's outputs when a task was killed
/// while writing (no other shard writes them).
fn remove_stale_temporaries(dir: &Path, name: &str) {
    let Ok(listing) = std::fs::read_dir(dir) else {
        return;
    };
    let prefixes = [format!(".{name}.ntc."), format!(".{name}.json.")];
    for e in listing.flatten() {
        let file = e.file_name().to_string_lossy().into_owned();
        if file.ends_with(".tmp") && prefixes.iter().any(|p| file.starts_with(p.as_str())) {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// One material: skipped, compressed, or failed (recorded). `Err` only when its record
/// cannot be written.
fn one(
    entry: &Entry,
    options: &BatchOptions,
    events: &(impl Fn(BatchEvent<'_>) + Sync),
) -> Result<Outcome> {
    let start = Instant::now();
    let (ntc_path, record_path) = outputs(&options.output, &entry.name);
    let mut record = Record {
        name: entry.name.clone(),
        input: entry.input.display().to_string(),
        status: Status::Failed,
        error: None,
        encoder: ENCODER.to_string(),
        input_hash: String::new(),
        settings_hash: String::new(),
        bytes: 0,
        psnr: None,
        bppc: None,
        seconds: 0.0,
        shard: options.shard.to_string(),
        measurement: None,
    };
    let result = (|| -> Result<Option<()>> {
        let settings = entry.overrides.apply(&options.base)?;
        settings.check()?;
        record.settings_hash = settings_hash(&settings);
        let specs = load::discover(&entry.input, &settings.load)?;
        record.input_hash = input_hash(&entry.input, &specs)?;
        if up_to_date(&record, &record_path, &ntc_path) {
            return Ok(None);
        }
        events(BatchEvent::Started(entry));
        let data = load::load(&specs, &settings.load)?;
        let compressed = compress::compress_set(&data, &settings, |e| {
            if let compress::Event::Training(p) = e {
                events(BatchEvent::Training(entry, p));
            }
        })?;
        compressed
            .material
            .write_to_path(&ntc_path)
            .with_context(|| format!("cannot write {}", ntc_path.display()))?;
        let m = compressed.measurement(&entry.name, &data);
        record.bytes = compressed.bytes;
        record.psnr = Some(m.psnr);
        record.bppc = Some(m.bppc);
        record.measurement = Some(serde_json::to_value(&m)?);
        Ok(Some(()))
    })();
    match result {
        Ok(None) => {
            events(BatchEvent::Skipped(entry));
            return Ok(Outcome::Skipped);
        }
        Ok(Some(())) => record.status = Status::Ok,
        Err(e) => record.error = Some(format!("{e:#}")),
    }
    record.seconds = start.elapsed().as_secs_f64();
    let json = serde_json::to_vec_pretty(&record)?;
    ntc_format::write_atomic(&record_path, &json)
        .with_context(|| format!("cannot write {}", record_path.display()))?;
    events(BatchEvent::Finished(&record));
    Ok(match record.status {
        Status::Ok => Outcome::Done,
        Status::Failed => Outcome::Failed,
    })
}

/// Whether the record at `record_path` is `ok` for the same inputs, settings and encoder as
/// `now`, and its `.ntc` is there at the recorded size.
fn up_to_date(now: &Record, record_path: &Path, ntc_path: &Path) -> bool {
    let Ok(Some(old)) = Record::read(record_path) else {
        return false;
    };
    old.status == Status::Ok
        && old.encoder == now.encoder
        && old.input_hash == now.input_hash
        && old.settings_hash == now.settings_hash
        && std::fs::metadata(ntc_path).is_ok_and(|m| m.len() == old.bytes)
}

/// The library's totals over the records an output folder holds.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Summary {
    /// Records found.
    pub materials: usize,
    /// Of them compressed.
    pub ok: usize,
    /// Of them failed.
    pub failed: usize,
    /// Bytes of every `.ntc`.
    pub bytes: u64,
    /// Wall time of every material, summed (s): the CPU time a cluster spent, not the
    /// elapsed time of the library.
    pub seconds: f64,
    /// Mean pooled PSNR of the compressed materials, dB.
    pub mean_psnr: Option<f64>,
    /// Mean BPPC of the compressed materials.
    pub mean_bppc: Option<f64>,
    /// Every record, by name.
    pub records: Vec<Record>,
}

/// Merges the records in `dir` (every `*.json` but the summary's).
///
/// # Errors
/// The folder cannot be listed, or a `.json` in it is not a record.
pub fn summarize(dir: &Path) -> Result<Summary> {
    let mut records = Vec::new();
    let listing =
        std::fs::read_dir(dir).with_context(|| format!("cannot list {}", dir.display()))?;
    for e in listing {
        let p = e
            .with_context(|| format!("cannot list {}", dir.display()))?
            .path();
        let name = p.file_name().map(|n| n.to_string_lossy().into_owned());
        let Some(name) = name else { continue };
        if !name.ends_with(".json") || name.starts_with('.') || name == "summary.json" {
            continue;
        }
        if let Some(r) = Record::read(&p)? {
            records.push(r);
        }
    }
    records.sort_by(|a, b| a.name.cmp(&b.name));
    let ok: Vec<&Record> = records.iter().filter(|r| r.status == Status::Ok).collect();
    let mean = |f: fn(&Record) -> Option<f64>| {
        let v: Vec<f64> = ok.iter().filter_map(|r| f(r)).collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    };
    Ok(Summary {
        materials: records.len(),
        ok: ok.len(),
        failed: records.len() - ok.len(),
        bytes: ok.iter().map(|r| r.bytes).sum(),
        seconds: records.iter().map(|r| r.seconds).sum(),
        mean_psnr: mean(|r| r.psnr),
        mean_bppc: mean(|r| r.bppc),
        records,
    })
}

impl Summary {
    /// The summary as a markdown page: totals, then one row per material.
    pub fn markdown(&self) -> String {
        let f =
            |v: Option<f64>, digits: usize| v.map_or("-".to_string(), |v| format!("{v:.digits$}"));
        let mut s = format!(
            "# Library summary\n\n{} materials: {} compressed, {} failed; {} bytes; {:.0} s of \
             compression in all; mean PSNR {} dB, mean BPPC {}.\n\n\
             | material | status | PSNR (dB) | BPPC | bytes | seconds | shard |\n\
             |---|---|---|---|---|---|---|\n",
            self.materials,
            self.ok,
            self.failed,
            self.bytes,
            self.seconds,
            f(self.mean_psnr, 2),
            f(self.mean_bppc, 3)
        );
        for r in &self.records {
            let status = match (&r.status, &r.error) {
                (Status::Ok, _) => "ok".to_string(),
                (Status::Failed, Some(e)) => {
                    format!("failed: {}", e.replace('|', "\\|").replace('\n', " "))
                }
                (Status::Failed, None) => "failed".to_string(),
            };
            s.push_str(&format!(
                "| {} | {status} | {} | {} | {} | {:.1} | {} |\n",
                r.name,
                f(r.psnr, 2),
                f(r.bppc, 3),
                r.bytes,
                r.seconds,
                r.shard
            ));
        }
        s
    }
}

/// Writes `summary.json` and `summary.md` into `dir`, atomically.
///
/// # Errors
/// A write fails.
pub fn write_summary(dir: &Path, summary: &Summary) -> Result<()> {
    ntc_format::write_atomic(
        &dir.join("summary.json"),
        &serde_json::to_vec_pretty(summary)?,
    )?;
    ntc_format::write_atomic(&dir.join("summary.md"), summary.markdown().as_bytes())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_parse_and_split_the_library_evenly() {
        assert_eq!("1/4".parse::<Shard>(), Ok(Shard { index: 1, count: 4 }));
        for bad in ["4/4", "1", "a/2", "0/0", "-1/3"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
        let count = 3;
        let mut owners = vec![0; 10];
        for index in 0..count {
            let s = Shard::new(index, count).unwrap();
            for (i, o) in owners.iter_mut().enumerate() {
                *o += usize::from(s.owns(i));
            }
        }
        assert!(owners.iter().all(|&o| o == 1), "{owners:?}");
    }

    #[test]
    fn shards_from_slurm_and_kubernetes() {
        let env = |vars: &'static [(&'static str, &'static str)]| {
            move |k: &str| {
                vars.iter()
                    .find(|(n, _)| *n == k)
                    .map(|(_, v)| v.to_string())
            }
        };
        let slurm = env(&[
            ("SLURM_ARRAY_TASK_ID", "7"),
            ("SLURM_ARRAY_TASK_MIN", "3"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ]);
        assert_eq!(
            Shard::from_env(slurm).unwrap(),
            Shard { index: 2, count: 4 }
        );
        let k8s = env(&[("JOB_COMPLETION_INDEX", "5"), ("NTC_SHARD_COUNT", "8")]);
        assert_eq!(Shard::from_env(k8s).unwrap(), Shard { index: 5, count: 8 });
        let e = Shard::from_env(env(&[("JOB_COMPLETION_INDEX", "5")])).unwrap_err();
        assert!(format!("{e:#}").contains("NTC_SHARD_COUNT"), "{e:#}");
        let uneven = env(&[
            ("SLURM_ARRAY_TASK_ID", "4"),
            ("SLURM_ARRAY_TASK_MIN", "3"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ]);
        assert!(Shard::from_env(uneven).is_err());
        let e = Shard::from_env(|_| None).unwrap_err();
        assert!(format!("{e:#}").contains("--shard I/N"), "{e:#}");
    }

    #[test]
    fn a_list_sets_defaults_and_per_material_settings() {
        let dir = std::env::temp_dir().join(format!("ntc-batch-list-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let list = dir.join("library.toml");
        std::fs::write(
            &list,
            "time_budget = 30\n[[material]]\ninput = \"b/Rock\"\nprofile = \"2.25\"\n\
             [[material]]\ninput = \"a\"\nname = \"first\"\nsteps = 5\n",
        )
        .unwrap();
        let lib = Library::open(&list, None).unwrap();
        let names: Vec<&str> = lib.entries.iter().map(|e| e.name.as_str()).collect();
        assert_eq!(names, ["Rock", "first"]);
        assert_eq!(lib.entries[0].input, dir.join("b/Rock"));
        assert_eq!(lib.entries[0].overrides.time_budget, Some(30.0));
        let o = lib.entries[0].overrides.apply(&Options::default()).unwrap();
        assert_eq!(o.profile, Profile::P2_25);
        assert_eq!(
            o.train.time_budget,
            Some(std::time::Duration::from_secs(30))
        );
        assert_eq!(lib.entries[1].overrides.steps, Some(5));
        // Unknown keys, repeated and bad names are refused.
        std::fs::write(&list, "[[material]]\ninput = \"a\"\nprofil = \"1.0\"\n").unwrap();
        let e = Library::open(&list, None).unwrap_err();
        assert!(format!("{e:#}").contains("profil"), "{e:#}");
        std::fs::write(
            &list,
            "[[material]]\ninput = \"a\"\n[[material]]\ninput = \"x/a\"\n",
        )
        .unwrap();
        let e = Library::open(&list, None).unwrap_err();
        assert!(format!("{e:#}").contains("two materials"), "{e:#}");
        std::fs::write(&list, "[[material]]\ninput = \"a\"\nname = \"summary\"\n").unwrap();
        assert!(Library::open(&list, None).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn the_settings_hash_ignores_threads_only() {
        let a = Options::default();
        let mut b = a.clone();
        b.train.threads = a.train.threads + 3;
        assert_eq!(settings_hash(&a), settings_hash(&b));
        b.train.seed += 1;
        assert_ne!(settings_hash(&a), settings_hash(&b));
        let mut c = a.clone();
        c.profile = Profile::P0_5;
        assert_ne!(settings_hash(&a), settings_hash(&c));
    }
}
