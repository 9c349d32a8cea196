//! Running a shard: each material compressed, its `.ntc` and record written atomically,
//! up-to-date ones skipped, several at once.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{Context as _, Result};

use crate::io::load;
use crate::pipeline::{self, ENCODER, Options};
use crate::train::Progress;

use super::library::{Entry, Library};
use super::record::{Record, Status, input_hash, settings_hash};
use super::shard::Shard;

/// How [`run`] runs.
#[derive(Clone, Debug)]
pub struct BatchOptions {
    /// The output folder (created if missing).
    pub output: PathBuf,
    /// Which materials are this run's.
    pub shard: Shard,
    /// Materials compressed at once (each with `base.train.threads` threads).
    pub jobs: usize,
    /// The settings of every material, under its [`super::Overrides`].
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
        let compressed = pipeline::compress_set(&data, &settings, |e| {
            if let pipeline::Event::Training(p) = e {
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
