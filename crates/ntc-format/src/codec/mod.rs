//! The `.ntc` container (normative description: `docs/FORMAT.md`): the constants and the
//! framing shared by the reader and the writer.
//!
//! - `read`: `Material::from_bytes`, which splits the container into checked sections and
//!   parses each with bounds-checked reads, charging every allocation to the caller's
//!   `Limits` before making it;
//! - `write`: `Material::to_bytes`;
//! - `validate`: every rule of the format on field values, each written once. [`validate`]
//!   checks a whole `Material`; the reader runs it on what it parsed, the writer before it
//!   writes (so it cannot write a file the reader would refuse), and `ReferenceDecoder::new`
//!   on materials built in memory. The reader also calls the same per-field checks while it
//!   parses, on each count and size as soon as it is read, so that a hostile file is refused
//!   before it can make the reader allocate, with the same error `validate` would give.

mod read;
mod size;
mod validate;
mod write;

pub use size::{GridShape, LayerShape, encoded_len, resident_len};
pub use validate::validate;

use crate::error::Tag;

/// The eight bytes every `.ntc` file starts with.
pub const MAGIC: [u8; 8] = [0x89, b'N', b'T', b'C', b'\r', b'\n', 0x1a, b'\n'];
/// The major version this crate reads and writes. Files with another major are refused.
pub const VERSION_MAJOR: u16 = 1;
/// The newest minor version this crate reads and writes (1.1 adds int8 weights, 1.2 derived
/// channels). A file is written with the oldest minor that holds it
/// ([`crate::Material::minor_version`]), so files without either stay 1.0. Readers accept
/// any minor of their major.
pub const VERSION_MINOR: u16 = 2;

/// Bytes of the file header: magic, major, minor, section count, header CRC.
const HEADER_LEN: usize = 20;
/// Bytes of a section header: tag, flags, payload length (the CRC follows the payload).
const SECTION_HEADER_LEN: usize = 12;
/// Bytes of the CRC after each section's payload.
const SECTION_CRC_LEN: usize = 4;
/// Most sections a file may declare.
const MAX_SECTIONS: u32 = 256;
/// Section flag bit 0: a reader that does not know the tag must refuse the file.
const FLAG_REQUIRED: u32 = 1;
/// The sections this version defines (1.0's four, and `DERV` from 1.2); any other tag is
/// skipped, or refused if required.
const KNOWN_SECTIONS: [Tag; 5] = [
    Tag::TEXTURE_SET,
    Tag::LATENTS,
    Tag::NETWORK,
    Tag::METADATA,
    Tag::DERIVED,
];
/// Longest string (a name, a metadata key or value) in bytes.
const MAX_NAME_LEN: usize = 1024;

/// Most channels a texture set may have.
pub const MAX_CHANNELS: usize = 16;
/// Most source maps a texture set may list.
pub const MAX_SOURCES: usize = 16;
/// Most feature levels.
pub const MAX_LEVELS: usize = 16;
/// Most feature channels in one grid cell.
pub const MAX_GRID_CHANNELS: u32 = 64;
/// Most layers in the network.
pub const MAX_LAYERS: usize = 8;
/// Most inputs or outputs of one layer.
pub const MAX_LAYER_WIDTH: u32 = 1024;
/// Number of positional-encoding inputs.
pub const POSITIONAL_INPUTS: u32 = 12;

/// Length of the network input vector of layout 1: `4*c0 + c1 + 12 + 1`.
pub fn input_len(g0_channels: u32, g1_channels: u32) -> u32 {
    4 * g0_channels + g1_channels + POSITIONAL_INPUTS + 1
}
