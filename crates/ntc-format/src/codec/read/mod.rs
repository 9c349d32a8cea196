//! Reading a `.ntc` file: [`Material::from_bytes`].
//!
//! Two passes over untrusted bytes. `read_container` checks the header, splits the file
//! into its sections and checks each one's CRC and flags; then one function per section
//! parses its payload through a [`Cursor`], which checks every read against the bytes
//! present. Each count and size is checked (with the same functions [`validate`] uses) as
//! soon as it is read, and every allocation is charged to the caller's [`Limits`] before it
//! is made, so a hostile file is refused before it can make the reader allocate. Last,
//! [`validate`] checks the parsed material as a whole.

mod cursor;
mod latents;
mod metadata;
mod network;
mod texture_set;

use super::validate::validate;
use super::{
    FLAG_REQUIRED, HEADER_LEN, KNOWN_SECTIONS, MAGIC, MAX_SECTIONS, SECTION_CRC_LEN,
    SECTION_HEADER_LEN, VERSION_MAJOR,
};
use crate::error::{Error, Result, Tag};
use crate::limits::{Budget, Limits};
use crate::model::Material;
use cursor::Cursor;
use latents::read_latents;
use metadata::read_metadata;
use network::read_network;
use texture_set::{read_derived, read_texture_set};

/// A known section whose CRC and flags have been checked.
struct RawSection<'a> {
    tag: Tag,
    offset: u64,
    payload: &'a [u8],
}

fn truncated(what: &str, offset: usize, needed: usize, available: usize) -> Error {
    Error::Truncated {
        what: what.into(),
        offset: offset as u64,
        needed: needed as u64,
        available: available as u64,
    }
}

/// Splits a file into its checked sections.
fn read_container(bytes: &[u8]) -> Result<Vec<RawSection<'_>>> {
    if bytes.len() < MAGIC.len() || bytes[..MAGIC.len()] != MAGIC {
        return Err(Error::BadMagic {
            found: bytes[..bytes.len().min(MAGIC.len())].to_vec(),
            expected: MAGIC,
        });
    }
    if bytes.len() < HEADER_LEN {
        return Err(truncated("file header", 0, HEADER_LEN, bytes.len()));
    }
    let header = &bytes[..HEADER_LEN];
    let le32 = |b: &[u8]| u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
    let major = u16::from_le_bytes([header[8], header[9]]);
    let minor = u16::from_le_bytes([header[10], header[11]]);
    let section_count = le32(&header[12..16]);
    let stored = le32(&header[16..20]);
    let computed = crc32fast::hash(&header[..16]);
    // Under the fuzzer (`cfg(fuzzing)`, set by cargo-fuzz) checksums are not checked, so
    // that mutated bytes reach the parsers instead of stopping here.
    if stored != computed && !cfg!(fuzzing) {
        return Err(Error::Checksum {
            what: "file header".into(),
            stored,
            computed,
        });
    }
    if major != VERSION_MAJOR {
        return Err(Error::UnsupportedVersion {
            major,
            minor,
            supported_major: VERSION_MAJOR,
        });
    }
    if section_count > MAX_SECTIONS {
        return Err(Error::invalid(
            "section count",
            section_count,
            format!("at most {MAX_SECTIONS}"),
        ));
    }

    let mut sections = Vec::with_capacity(section_count as usize);
    let mut pos = HEADER_LEN;
    for index in 0..section_count {
        let what = format!("header of section {index}");
        let available = bytes.len() - pos;
        if available < SECTION_HEADER_LEN {
            return Err(truncated(&what, pos, SECTION_HEADER_LEN, available));
        }
        let head = &bytes[pos..pos + SECTION_HEADER_LEN];
        let tag = Tag([head[0], head[1], head[2], head[3]]);
        let flags = le32(&head[4..8]);
        let length = le32(&head[8..12]);
        // Payload and CRC must both be present; u32 + 4 fits in u64 and in usize here
        // only after the comparison with what is really there.
        let needed = u64::from(length) + SECTION_CRC_LEN as u64;
        let available = (bytes.len() - pos - SECTION_HEADER_LEN) as u64;
        if needed > available {
            return Err(Error::Truncated {
                what: format!("section {tag} (index {index})"),
                offset: (pos + SECTION_HEADER_LEN) as u64,
                needed,
                available,
            });
        }
        let length = length as usize;
        let body_end = pos + SECTION_HEADER_LEN + length;
        let stored = le32(&bytes[body_end..body_end + SECTION_CRC_LEN]);
        let computed = crc32fast::hash(&bytes[pos..body_end]);
        if stored != computed && !cfg!(fuzzing) {
            return Err(Error::Checksum {
                what: format!("section {tag} at offset {pos}"),
                stored,
                computed,
            });
        }
        if flags & !FLAG_REQUIRED != 0 {
            return Err(Error::invalid(
                format!("flags of section {tag}"),
                flags,
                "only bit 0 (required) may be set",
            ));
        }
        if !KNOWN_SECTIONS.contains(&tag) {
            if flags & FLAG_REQUIRED != 0 {
                return Err(Error::UnknownRequiredSection {
                    tag,
                    length: length as u32,
                });
            }
            // Unknown optional section: skipped.
        } else if sections.iter().any(|s: &RawSection<'_>| s.tag == tag) {
            return Err(Error::DuplicateSection { tag });
        } else {
            sections.push(RawSection {
                tag,
                offset: (pos + SECTION_HEADER_LEN) as u64,
                payload: &bytes[pos + SECTION_HEADER_LEN..body_end],
            });
        }
        pos = body_end + SECTION_CRC_LEN;
    }
    if pos != bytes.len() {
        return Err(Error::TrailingBytes {
            offset: pos as u64,
            count: (bytes.len() - pos) as u64,
        });
    }
    Ok(sections)
}

/// A cursor over the payload of section `tag`, if the file has one.
fn cursor<'a>(sections: &[RawSection<'a>], tag: Tag) -> Option<Cursor<'a>> {
    sections
        .iter()
        .find(|s| s.tag == tag)
        .map(|s| Cursor::new(s.payload, s.offset, tag))
}

impl Material {
    /// Parses and validates a `.ntc` file held in memory.
    ///
    /// This is the only place validation happens: a `Material` it returns decodes without
    /// further checks.
    ///
    /// # Errors
    /// Any [`Error`] other than [`Error::Io`]: damaged or truncated data, an unsupported
    /// version or feature, or a size beyond `limits`.
    pub fn from_bytes(bytes: &[u8], limits: &Limits) -> Result<Material> {
        let sections = read_container(bytes)?;
        let mut budget = Budget::new(limits);
        let required = |tag| -> Result<Cursor<'_>> {
            cursor(&sections, tag).ok_or(Error::MissingSection { tag })
        };
        let mut texture_set =
            read_texture_set(&mut required(Tag::TEXTURE_SET)?, limits, &mut budget)?;
        if let Some(mut c) = cursor(&sections, Tag::DERIVED) {
            read_derived(&mut c, &mut texture_set.channels)?;
        }
        let latents = read_latents(&mut required(Tag::LATENTS)?, limits, &mut budget)?;
        let network = read_network(&mut required(Tag::NETWORK)?, &mut budget)?;
        let metadata = match cursor(&sections, Tag::METADATA) {
            Some(mut c) => read_metadata(&mut c, &mut budget)?,
            None => Vec::new(),
        };
        let material = Material {
            texture_set,
            latents,
            network,
            metadata,
        };
        validate(&material, limits)?;
        Ok(material)
    }
}
