//! A material's record (`<name>.json`): its measurement or its error, and the hashes of
//! its inputs and settings that say whether it is up to date.

use std::path::Path;

use anyhow::{Context as _, Result};
use serde::{Deserialize, Serialize};
use sha2::{Digest as _, Sha256};

use crate::io::load;
use crate::pipeline::Options;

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
    /// [`crate::pipeline::ENCODER`].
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
