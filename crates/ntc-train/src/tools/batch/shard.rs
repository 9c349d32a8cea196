//! A shard of a library: every `count`-th material, from the command line or a scheduler's
//! environment (a Slurm array task, a Kubernetes Indexed Job).

use anyhow::{Context as _, Result, bail, ensure};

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
