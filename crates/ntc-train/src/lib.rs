//! The pure-Rust CPU trainer for neural texture compression, and the `ntc` command-line tool.
//!
//! Today this crate holds the parts of the `ntc` tool that need no training: [`info`]
//! describes a `.ntc` file. The trainer (loading material folders, the model of
//! `docs/FORMAT.md` trained with manual backprop and Adam) is the next piece of work; it
//! writes files through `ntc_format` and is tested against its `ReferenceDecoder`.
//!
//! ```
//! # fn demo(m: &ntc_format::Material) -> Result<(), ntc_format::Error> {
//! let text = ntc_train::info::describe(m, 1234)?;
//! assert!(text.contains("channels"));
//! # Ok(()) }
//! ```

#![warn(missing_docs)]

pub mod info;
