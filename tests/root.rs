//! All cross-crate integration tests, as one binary (`cargo test -p ntc-tests`).

mod alloc_counter;
mod format_golden;
mod format_hostile;
mod format_roundtrip;
mod train_model;
