//! `ntc batch`: `ntc_train::tools::batch` with a line per event (logs of scheduler tasks are files,
//! so plain lines, a training line every few seconds per material).

use std::collections::HashMap;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use anyhow::{Result, bail};
use ntc_train::tools::batch::{self, BatchEvent, BatchOptions, Library, Shard, Status};

use crate::args::{BatchArgs, ShardArg, all_cores};

/// Seconds between two training lines of one material.
const TRAINING_LINE_EVERY: Duration = Duration::from_secs(5);

pub fn run(args: &BatchArgs) -> Result<()> {
    let failed = match &args.library {
        Some(library) => compress_library(args, library)?,
        None => 0,
    };
    let whole = args.library.is_some() && args.shard.is_none();
    if args.summarize || whole {
        let summary = batch::summarize(&args.output)?;
        batch::write_summary(&args.output, &summary)?;
        println!(
            "{}: {} materials ({} compressed, {} failed), {} bytes, mean PSNR {}, mean BPPC {}, {:.0} s of compression",
            args.output.join("summary.md").display(),
            summary.materials,
            summary.ok,
            summary.failed,
            summary.bytes,
            summary
                .mean_psnr
                .map_or("-".to_string(), |p| format!("{p:.2} dB")),
            summary
                .mean_bppc
                .map_or("-".to_string(), |b| format!("{b:.3}")),
            summary.seconds
        );
        if args.library.is_none() && summary.failed > 0 {
            bail!(
                "{} of {} materials failed",
                summary.failed,
                summary.materials
            );
        }
    }
    if failed > 0 {
        bail!(
            "{failed} materials failed (their records in {} say why)",
            args.output.display()
        );
    }
    Ok(())
}

/// Runs the shard's materials; returns how many failed.
fn compress_library(args: &BatchArgs, library: &std::path::Path) -> Result<usize> {
    let shard = match args.shard {
        None => Shard::default(),
        Some(ShardArg::Fixed(s)) => s,
        Some(ShardArg::Auto) => Shard::from_env(|k| std::env::var(k).ok())?,
    };
    let lib = Library::open(library, Some(&args.output))?;
    let mut base = args.settings.options();
    // Every material's threads: --threads, or the cores shared between the jobs.
    base.train.threads = args
        .settings
        .threads
        .unwrap_or_else(|| (all_cores() / args.jobs).max(1));
    base.check()?;
    let options = BatchOptions {
        output: args.output.clone(),
        shard,
        jobs: args.jobs,
        base,
    };
    let mine = (0..lib.entries.len()).filter(|&i| shard.owns(i)).count();
    eprintln!(
        "shard {shard}: {mine} of the library's {} materials, {} at a time, threads per material: {}; {} kernel",
        lib.entries.len(),
        args.jobs.min(mine.max(1)),
        options.base.train.threads,
        ntc_train::Kernel::detect()
    );
    let started = Instant::now();
    let last_line: Mutex<HashMap<String, Instant>> = Mutex::new(HashMap::new());
    let report = batch::run(&lib, &options, |e| match e {
        BatchEvent::Skipped(entry) => eprintln!("{}: up to date, skipped", entry.name),
        BatchEvent::Started(entry) => {
            eprintln!("{}: compressing {}", entry.name, entry.input.display());
        }
        BatchEvent::Training(entry, p) => {
            let mut last = last_line.lock().expect("not poisoned");
            let due = last
                .get(&entry.name)
                .is_none_or(|t| t.elapsed() >= TRAINING_LINE_EVERY);
            if due {
                last.insert(entry.name.clone(), Instant::now());
                eprintln!(
                    "{}: step {}/{}, ~{:.1} dB{} ({:.0} s)",
                    entry.name,
                    p.step,
                    p.steps,
                    p.psnr_estimate,
                    if p.rounded { ", rounded" } else { "" },
                    p.elapsed.as_secs_f64()
                );
            }
        }
        BatchEvent::Finished(r) => match r.status {
            Status::Ok => eprintln!(
                "{}: {:.2} dB, {:.3} BPPC, {} bytes in {:.1} s",
                r.name,
                r.psnr.unwrap_or(f64::NAN),
                r.bppc.unwrap_or(f64::NAN),
                r.bytes,
                r.seconds
            ),
            Status::Failed => eprintln!(
                "{}: FAILED: {}",
                r.name,
                r.error.as_deref().unwrap_or("unknown error")
            ),
        },
    })?;
    println!(
        "shard {shard}: {} materials: {} compressed, {} up to date, {} failed, in {:.0} s",
        report.materials,
        report.done,
        report.skipped,
        report.failed,
        started.elapsed().as_secs_f64()
    );
    Ok(report.failed)
}
