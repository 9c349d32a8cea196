//! Files in and out: the maps a material is made from ([`load`]), the images a material is
//! written back as ([`decompress`]; the block-compressed KTX2 and DDS files are the BC
//! baseline's, `tools::baseline::bcfile`), and a file's description ([`info`]). Decoding
//! is the model's ([`crate::decode`]).

pub mod decompress;
pub mod info;
pub mod load;
mod path;

pub use path::absolute;
