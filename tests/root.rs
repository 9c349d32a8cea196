//! All cross-crate integration tests, as one binary (`cargo test -p ntc-tests`).

mod alloc_counter;
mod bc_presets;
mod format_cpu_decoders;
mod format_golden;
mod format_hostile;
mod format_roundtrip;
mod format_vectors;
mod train_model;
