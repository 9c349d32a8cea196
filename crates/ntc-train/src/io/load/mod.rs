//! Loading a material's texture set: a folder of `<Set>_<map>.<ext>` files or a TOML
//! manifest, into stored values in `[0, 1]` and their 2x2 box-filtered mip chain.
//!
//! - `maps`: what to load ([`MapKind`], [`MapSpec`], [`LoadOptions`]);
//! - `discover`: which files a folder or a manifest names ([`discover`]);
//! - `read`: the images decoded into a texture set ([`load`]);
//! - `set`: the loaded set ([`TextureSetData`]) and its mip chain ([`mip_chain`]);
//! - `normals`: a normal's z derived from x and y ([`NormalZ::Derived`]);
//! - `reference`: the maps a `.ntc` file is measured against ([`load_reference`]);
//! - `synthetic`: a set made in memory for tests and benchmarks ([`synthetic_set`]).

mod discover;
mod maps;
mod normals;
mod read;
mod reference;
mod set;
mod synthetic;

pub use discover::discover;
pub use maps::{LoadOptions, MapKind, MapSpec, NormalZ};
pub use read::load;
pub use reference::load_reference;
pub use set::{ChannelInfo, Mip, TextureSetData, mip_chain};
pub use synthetic::synthetic_set;
