//! The library's totals over the records an output folder holds (`summary.json`,
//! `summary.md`).

use std::path::Path;

use anyhow::{Context as _, Result};
use serde::Serialize;

use super::record::{Record, Status};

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
