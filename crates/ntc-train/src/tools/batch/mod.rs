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

mod library;
mod record;
mod run;
mod shard;
mod summary;

pub use library::{Entry, Library, Overrides};
pub use record::{Record, Status, input_hash, settings_hash};
pub use run::{BatchEvent, BatchOptions, BatchReport, outputs, run};
pub use shard::Shard;
pub use summary::{Summary, summarize, write_summary};

#[cfg(test)]
mod tests;
