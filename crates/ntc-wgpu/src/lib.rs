//! The wgpu runtime that engines link to use `.ntc` materials.
//!
//! It will offer the two ways of `docs/FORMAT.md`'s model on the GPU: *decode on load* (a
//! compute pass that writes every mip into ordinary textures) and *decode on sample* (a
//! plain-WGSL library, in `shaders/`, that an engine's own shaders call with stochastic
//! filtering). The engine owns the `wgpu::Device`; this crate never creates one.
//!
//! Status: the crate is a placeholder in the workspace so that versions resolve together;
//! the runtime is its own piece of work. Until then it re-exports the format crate.
//!
//! ```
//! let _limits = ntc_wgpu::format::Limits::default();
//! ```

#![warn(missing_docs)]

/// The `.ntc` format crate this runtime reads materials with.
pub use ntc_format as format;

/// The `wgpu` version the runtime is built against (engines must use the same).
pub use wgpu;
