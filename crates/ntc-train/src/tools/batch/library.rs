//! The library: a folder of material folders, or a TOML list with per-material settings.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result, ensure};
use serde::Deserialize;

use crate::io::absolute;
use crate::pipeline::profile::Profile;
use crate::pipeline::{self, Options, QualityTarget};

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
            o.train.time_budget = Some(pipeline::time_budget(t)?);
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
    /// A material that is not a valid material is not an error here: [`super::run`] records it as
    /// failed.
    ///
    /// # Errors
    /// An unreadable folder or list, a list with unknown keys, bad or repeated names.
    pub fn open(path: &Path, skip: Option<&Path>) -> Result<Library> {
        let meta = std::fs::metadata(path)
            .with_context(|| format!("cannot read library {}", path.display()))?;
        let mut entries = if meta.is_dir() {
            let skip = skip.map(absolute);
            let mut entries = Vec::new();
            let listing = std::fs::read_dir(path)
                .with_context(|| format!("cannot list library {}", path.display()))?;
            for e in listing {
                let e = e.with_context(|| format!("cannot list library {}", path.display()))?;
                let p = e.path();
                let name = e.file_name().to_string_lossy().into_owned();
                if name.starts_with('.') || !p.is_dir() || skip.as_ref() == Some(&absolute(&p)) {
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
