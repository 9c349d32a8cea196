//! The in-memory form of a `.ntc` material.
//!
//! Field meanings are normative in `docs/FORMAT.md`; the doc comments here summarise them.
//! `texture_set` holds what a material reproduces, `latents` its quantized grids and
//! `network` its decoder; this file the material that holds the three.

mod latents;
mod network;
mod texture_set;

pub use latents::*;
pub use network::*;
pub use texture_set::*;

/// A whole compressed material: what the texture set is, its latent grids and its network.
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    /// Dimensions, mips, channels and where each channel came from.
    pub texture_set: TextureSet,
    /// The feature levels and their quantized grids.
    pub latents: Latents,
    /// The decoder network.
    pub network: Network,
    /// Free-form UTF-8 key/value pairs (encoder name, training settings...). Optional in the
    /// file; ignored by decoders.
    pub metadata: Vec<(String, String)>,
}
