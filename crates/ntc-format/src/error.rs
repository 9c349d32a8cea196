//! The one error type of the crate.

use std::fmt;
use std::path::PathBuf;

/// A four-byte section tag, such as `TSET`.
///
/// Displayed as text when all four bytes are printable ASCII and as hex otherwise, so that a
/// corrupt tag still makes a readable message.
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Tag(pub [u8; 4]);

impl Tag {
    /// The texture-set section: dimensions, mips, channels and the maps they came from.
    pub const TEXTURE_SET: Tag = Tag(*b"TSET");
    /// The latent section: the feature levels and their packed quantized grids.
    pub const LATENTS: Tag = Tag(*b"LATN");
    /// The network section: the MLP's layers and weights.
    pub const NETWORK: Tag = Tag(*b"MLPW");
    /// The optional metadata section: UTF-8 key/value pairs.
    pub const METADATA: Tag = Tag(*b"META");
    /// The derived-channel section (version 1.2): channels computed from other channels.
    pub const DERIVED: Tag = Tag(*b"DERV");
}

impl fmt::Display for Tag {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.0.iter().all(|b| b.is_ascii_graphic() || *b == b' ') {
            // All bytes are ASCII, so this cannot fail.
            f.write_str(std::str::from_utf8(&self.0).unwrap_or("????"))
        } else {
            write!(
                f,
                "0x{:02x}{:02x}{:02x}{:02x}",
                self.0[0], self.0[1], self.0[2], self.0[3]
            )
        }
    }
}

impl fmt::Debug for Tag {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Tag({self})")
    }
}

/// Everything that can go wrong reading, writing or decoding a `.ntc` material.
///
/// Variants separate *invalid data* (the file is damaged or was written wrongly) from
/// *valid but unsupported* data ([`Error::UnsupportedVersion`], [`Error::Unsupported`],
/// [`Error::UnknownRequiredSection`]: a newer writer made it), and from limits the caller set
/// ([`Error::LimitExceeded`]). Each carries the values involved.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Reading or writing a file failed.
    #[error("{action} {}", path.display())]
    Io {
        /// What was being done: "reading", "writing", "renaming into place".
        action: &'static str,
        /// The file involved.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },

    /// The data does not start with the `.ntc` magic bytes.
    #[error("not an .ntc file: the first bytes are {found:02x?}, expected {expected:02x?}")]
    BadMagic {
        /// The first bytes found (fewer than eight if the data is shorter).
        found: Vec<u8>,
        /// The magic every `.ntc` file starts with.
        expected: [u8; 8],
    },

    /// The file's major version is one this reader does not know.
    #[error(
        "the file is .ntc version {major}.{minor}, this reader supports major version {supported_major} only{}",
        if *major > *supported_major { " (it was written by a newer tool: upgrade ntc-rs)" } else { "" }
    )]
    UnsupportedVersion {
        /// Major version in the file.
        major: u16,
        /// Minor version in the file.
        minor: u16,
        /// The major version this reader implements.
        supported_major: u16,
    },

    /// The data ends before a structure it declares.
    #[error("truncated {what}: needs {needed} bytes at offset {offset}, only {available} present")]
    Truncated {
        /// What was being read.
        what: String,
        /// Byte offset at which it starts.
        offset: u64,
        /// Bytes it needs.
        needed: u64,
        /// Bytes that remain.
        available: u64,
    },

    /// A stored CRC32 does not match the bytes it covers.
    #[error(
        "checksum mismatch in {what}: stored {stored:#010x}, computed {computed:#010x} (the file is damaged)"
    )]
    Checksum {
        /// The header or the section whose checksum failed.
        what: String,
        /// CRC32 stored in the file.
        stored: u32,
        /// CRC32 of the bytes present.
        computed: u32,
    },

    /// A section marked as required has a tag this reader does not know.
    #[error("unknown required section {tag} ({length} bytes): the file needs a newer reader")]
    UnknownRequiredSection {
        /// The section's tag.
        tag: Tag,
        /// Its payload length.
        length: u32,
    },

    /// A required section is absent.
    #[error("required section {tag} is missing")]
    MissingSection {
        /// The missing section's tag.
        tag: Tag,
    },

    /// A section that may appear once appears again.
    #[error("section {tag} appears more than once")]
    DuplicateSection {
        /// The repeated section's tag.
        tag: Tag,
    },

    /// Bytes follow the last declared section.
    #[error("{count} unexpected bytes after the last section at offset {offset}")]
    TrailingBytes {
        /// Offset of the first unexpected byte.
        offset: u64,
        /// How many there are.
        count: u64,
    },

    /// A field holds a value outside its allowed range.
    #[error("invalid {field}: {value} (expected {expected})")]
    InvalidValue {
        /// The field, named as in `docs/FORMAT.md`.
        field: String,
        /// The value found.
        value: i64,
        /// What would have been allowed.
        expected: String,
    },

    /// A floating-point field is NaN, infinite, or too large for its storage precision.
    #[error("{field} is {value}: not finite, or out of range for its precision")]
    NonFinite {
        /// The field, named as in `docs/FORMAT.md`.
        field: String,
        /// The value found.
        value: f32,
    },

    /// A string field is not valid UTF-8.
    #[error("{field} is not valid UTF-8")]
    BadString {
        /// The field, named as in `docs/FORMAT.md`.
        field: String,
    },

    /// A source map's name is not a plain file name (`docs/FORMAT.md` §2): empty, `.` or
    /// `..`, containing a path separator or a control character, or the name of another
    /// source of the same texture set.
    #[error("{field} {name:?} is not allowed: {rule}")]
    BadName {
        /// The field, named as in `docs/FORMAT.md`.
        field: String,
        /// The name found.
        name: String,
        /// The rule it breaks.
        rule: &'static str,
    },

    /// Fields that are each valid contradict one another.
    #[error("inconsistent material: {0}")]
    Inconsistent(String),

    /// The data is well formed but uses a feature this version of the crate cannot decode.
    #[error("unsupported {feature}: value {value}")]
    Unsupported {
        /// What is unsupported ("latent layout", "weight precision", ...).
        feature: &'static str,
        /// The value found in the file.
        value: u64,
    },

    /// Honouring the request would exceed a budget set in [`crate::Limits`].
    #[error("{what} needs {requested}, over the limit of {limit}")]
    LimitExceeded {
        /// What would be allocated or accepted.
        what: String,
        /// How much was requested (bytes, or texels for dimensions).
        requested: u64,
        /// The limit in force.
        limit: u64,
    },
}

impl Error {
    pub(crate) fn invalid(
        field: impl Into<String>,
        value: impl TryInto<i64>,
        expected: impl Into<String>,
    ) -> Self {
        Error::InvalidValue {
            field: field.into(),
            value: value.try_into().unwrap_or(i64::MAX),
            expected: expected.into(),
        }
    }
}

/// Shorthand for results of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;
