//! Reading and writing the `.ntc` container (normative description: `docs/FORMAT.md`).
//!
//! The reader checks every length against the bytes present, with checked arithmetic, and
//! against the caller's [`Limits`] before it allocates; then [`validate`] checks the material
//! as a whole. The writer runs the same [`validate`] first, so it cannot write a file the
//! reader would refuse.

use crate::error::{Error, Result, Tag};
use crate::limits::{Budget, Limits};
use crate::model::*;

/// The eight bytes every `.ntc` file starts with.
pub const MAGIC: [u8; 8] = [0x89, b'N', b'T', b'C', b'\r', b'\n', 0x1a, b'\n'];
/// The major version this crate reads and writes. Files with another major are refused.
pub const VERSION_MAJOR: u16 = 1;
/// The minor version this crate writes. Readers accept any minor of their major.
pub const VERSION_MINOR: u16 = 0;

const HEADER_LEN: usize = 20;
const SECTION_HEADER_LEN: usize = 12;
const MAX_SECTIONS: u32 = 256;
const FLAG_REQUIRED: u32 = 1;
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

// ---------------------------------------------------------------------------------------
// Reading

/// A bounds-checked little-endian reader over one section's payload.
struct Cursor<'a> {
    data: &'a [u8],
    pos: usize,
    /// File offset of `data[0]`, for messages.
    base: u64,
    section: Tag,
}

impl<'a> Cursor<'a> {
    fn bytes(&mut self, n: usize, what: &str) -> Result<&'a [u8]> {
        let available = self.data.len() - self.pos;
        if n > available {
            return Err(Error::Truncated {
                what: format!("{what} in section {}", self.section),
                offset: self.base + self.pos as u64,
                needed: n as u64,
                available: available as u64,
            });
        }
        let out = &self.data[self.pos..self.pos + n];
        self.pos += n;
        Ok(out)
    }

    fn array<const N: usize>(&mut self, what: &str) -> Result<[u8; N]> {
        let mut out = [0; N];
        out.copy_from_slice(self.bytes(N, what)?);
        Ok(out)
    }

    fn u8(&mut self, what: &str) -> Result<u8> {
        Ok(self.array::<1>(what)?[0])
    }

    fn u16(&mut self, what: &str) -> Result<u16> {
        Ok(u16::from_le_bytes(self.array(what)?))
    }

    fn u32(&mut self, what: &str) -> Result<u32> {
        Ok(u32::from_le_bytes(self.array(what)?))
    }

    fn f32(&mut self, what: &str) -> Result<f32> {
        Ok(f32::from_le_bytes(self.array(what)?))
    }

    fn reserved(&mut self, n: usize, what: &str) -> Result<()> {
        for &b in self.bytes(n, what)? {
            if b != 0 {
                return Err(Error::invalid(what, b, "0 (reserved)"));
            }
        }
        Ok(())
    }

    fn string(&mut self, what: &str, budget: &mut Budget) -> Result<String> {
        let len = usize::from(self.u16(what)?);
        if len > MAX_NAME_LEN {
            return Err(Error::invalid(
                format!("length of {what}"),
                len,
                format!("at most {MAX_NAME_LEN} bytes"),
            ));
        }
        let raw = self.bytes(len, what)?;
        budget.take(what, len as u64, 1)?;
        String::from_utf8(raw.to_vec()).map_err(|_| Error::BadString { field: what.into() })
    }

    fn finish(&self) -> Result<()> {
        let left = self.data.len() - self.pos;
        if left != 0 {
            return Err(Error::Inconsistent(format!(
                "section {} has {left} unused bytes after its last field (at offset {})",
                self.section,
                self.base + self.pos as u64
            )));
        }
        Ok(())
    }
}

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
    if stored != computed {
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
        let needed = u64::from(length) + 4;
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
        let stored = le32(&bytes[body_end..body_end + 4]);
        let computed = crc32fast::hash(&bytes[pos..body_end]);
        if stored != computed {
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
        let known = [Tag::TEXTURE_SET, Tag::LATENTS, Tag::NETWORK, Tag::METADATA];
        if !known.contains(&tag) {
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
        pos = body_end + 4;
    }
    if pos != bytes.len() {
        return Err(Error::TrailingBytes {
            offset: pos as u64,
            count: (bytes.len() - pos) as u64,
        });
    }
    Ok(sections)
}

fn cursor<'a>(sections: &[RawSection<'a>], tag: Tag) -> Result<Option<Cursor<'a>>> {
    Ok(sections.iter().find(|s| s.tag == tag).map(|s| Cursor {
        data: s.payload,
        pos: 0,
        base: s.offset,
        section: tag,
    }))
}

fn check_dimension(field: &str, value: u32, limits: &Limits) -> Result<()> {
    let max = limits.max_dimension.min(crate::MAX_DIMENSION);
    if value == 0 {
        return Err(Error::invalid(field, value, format!("1..={max}")));
    }
    if value > max {
        return Err(Error::LimitExceeded {
            what: field.into(),
            requested: value.into(),
            limit: max.into(),
        });
    }
    Ok(())
}

fn read_texture_set(
    c: &mut Cursor<'_>,
    limits: &Limits,
    budget: &mut Budget,
) -> Result<TextureSet> {
    let width = c.u32("width")?;
    let height = c.u32("height")?;
    check_dimension("texture set width", width, limits)?;
    check_dimension("texture set height", height, limits)?;
    let mip_count = u32::from(c.u8("mip count")?);
    let addressing_code = c.u8("addressing")?;
    let addressing = Addressing::from_code(addressing_code).ok_or(Error::Unsupported {
        feature: "addressing mode",
        value: addressing_code.into(),
    })?;
    let channel_count = usize::from(c.u8("channel count")?);
    let source_count = usize::from(c.u8("source count")?);
    if !(1..=MAX_CHANNELS).contains(&channel_count) {
        return Err(Error::invalid(
            "channel count",
            channel_count,
            format!("1..={MAX_CHANNELS}"),
        ));
    }
    if source_count > MAX_SOURCES {
        return Err(Error::invalid(
            "source count",
            source_count,
            format!("0..={MAX_SOURCES}"),
        ));
    }
    let mut sources = Vec::with_capacity(source_count);
    for i in 0..source_count {
        let name = c.string(&format!("name of source {i}"), budget)?;
        let components = c.u8("source components")?;
        let sample_format = SampleFormat::from_code(c.u8("source sample format")?);
        let inverted = c.u8("source inverted mask")?;
        c.reserved(1, "source reserved byte")?;
        sources.push(SourceMap {
            name,
            components,
            sample_format,
            inverted,
        });
    }
    let mut channels = Vec::with_capacity(channel_count);
    for i in 0..channel_count {
        let name = c.string(&format!("name of channel {i}"), budget)?;
        let semantic = Semantic::from_code(c.u8("channel semantic")?);
        let color_space = ColorSpace::from_code(c.u8("channel colour space")?);
        let source = match c.u8("channel source")? {
            255 => None,
            s => Some(s),
        };
        let component = c.u8("channel component")?;
        let scale = c.f32("channel scale")?;
        let offset = c.f32("channel offset")?;
        channels.push(Channel {
            name,
            semantic,
            color_space,
            source,
            component,
            mapping: OutputMapping { scale, offset },
        });
    }
    c.finish()?;
    Ok(TextureSet {
        width,
        height,
        mip_count,
        addressing,
        channels,
        sources,
    })
}

/// Bytes of one packed grid in the file, padding to 4 bytes included; `None` on overflow.
fn packed_grid_len(width: u32, height: u32, channels: u32, bits: u8) -> Option<u64> {
    let values = u64::from(width)
        .checked_mul(height.into())?
        .checked_mul(channels.into())?;
    let bytes = values.checked_mul(bits.into())?.div_ceil(8);
    Some(bytes.div_ceil(4) * 4)
}

struct GridHeader {
    width: u32,
    height: u32,
    channels: u32,
    bits: u8,
}

fn read_latents(c: &mut Cursor<'_>, limits: &Limits, budget: &mut Budget) -> Result<Latents> {
    let layout_code = c.u8("latent layout")?;
    if layout_code != LatentLayout::TwoGridPyramid.code() {
        return Err(Error::Unsupported {
            feature: "latent layout",
            value: layout_code.into(),
        });
    }
    let level_count = usize::from(c.u8("level count")?);
    c.reserved(2, "latent reserved bytes")?;
    if !(1..=MAX_LEVELS).contains(&level_count) {
        return Err(Error::invalid(
            "level count",
            level_count,
            format!("1..={MAX_LEVELS}"),
        ));
    }
    let mut headers = Vec::with_capacity(level_count);
    let mut total: u64 = 0;
    for j in 0..level_count {
        let first = u32::from(c.u8("level first mip")?);
        let last = u32::from(c.u8("level last mip")?);
        c.reserved(2, "level reserved bytes")?;
        let mut grids = Vec::with_capacity(2);
        for k in 0..2 {
            let name = format!("level {j} grid G{k}");
            let width = c.u32("grid width")?;
            let height = c.u32("grid height")?;
            let channels = u32::from(c.u8("grid channels")?);
            let bits = c.u8("grid bits")?;
            c.reserved(2, "grid reserved bytes")?;
            check_dimension(&format!("{name} width"), width, limits)?;
            check_dimension(&format!("{name} height"), height, limits)?;
            if !(1..=MAX_GRID_CHANNELS).contains(&channels) {
                return Err(Error::invalid(
                    format!("{name} channels"),
                    channels,
                    format!("1..={MAX_GRID_CHANNELS}"),
                ));
            }
            if ![1, 2, 4, 8].contains(&bits) {
                return Err(Error::Unsupported {
                    feature: "latent bit depth (1, 2, 4 or 8 are defined)",
                    value: bits.into(),
                });
            }
            // Dimensions are at most 2^15 and channels at most 2^6: no overflow in u64.
            total = total
                .saturating_add(packed_grid_len(width, height, channels, bits).unwrap_or(u64::MAX));
            grids.push(GridHeader {
                width,
                height,
                channels,
                bits,
            });
        }
        headers.push((first, last, grids));
    }
    // The declared grids must fill the rest of the section exactly: checked before any
    // allocation, so a header cannot ask for more than the file holds.
    let remaining = (c.data.len() - c.pos) as u64;
    if total != remaining {
        return Err(Error::Inconsistent(format!(
            "the latent grids declare {total} bytes of packed data, section {} holds {remaining}",
            c.section
        )));
    }
    let mut levels = Vec::with_capacity(level_count);
    for (j, (first_mip, last_mip, grids)) in headers.into_iter().enumerate() {
        let mut read = grids.into_iter().enumerate().map(|(k, g)| -> Result<Grid> {
            let name = format!("codes of level {j} grid G{k}");
            let count = u64::from(g.width) * u64::from(g.height) * u64::from(g.channels);
            let count = budget.take(&name, count, 1)?;
            let len = packed_grid_len(g.width, g.height, g.channels, g.bits).unwrap_or(u64::MAX);
            let packed = c.bytes(len as usize, &name)?;
            let bits = usize::from(g.bits);
            let per_byte = 8 / bits;
            let mask = ((1u16 << bits) - 1) as u8;
            let mut codes = Vec::with_capacity(count);
            codes.extend(
                (0..count).map(|i| (packed[i / per_byte] >> ((i % per_byte) * bits)) & mask),
            );
            // Bits after the last code, and the padding bytes, must be zero.
            let used_bits = count * bits;
            let tail_bits = used_bits % 8;
            let first_pad = used_bits / 8 + usize::from(tail_bits != 0);
            if (tail_bits != 0 && packed[used_bits / 8] >> tail_bits != 0)
                || packed[first_pad..].iter().any(|&b| b != 0)
            {
                return Err(Error::invalid(
                    format!("padding after {name}"),
                    1,
                    "zero bits",
                ));
            }
            Ok(Grid {
                width: g.width,
                height: g.height,
                channels: g.channels,
                bits: g.bits,
                codes,
            })
        });
        let g0 = read.next().expect("two grids per level")?;
        let g1 = read.next().expect("two grids per level")?;
        levels.push(FeatureLevel {
            first_mip,
            last_mip,
            g0,
            g1,
        });
    }
    c.finish()?;
    Ok(Latents {
        layout: LatentLayout::TwoGridPyramid,
        levels,
    })
}

fn read_network(c: &mut Cursor<'_>, budget: &mut Budget) -> Result<Network> {
    let arch_code = c.u8("network architecture")?;
    if arch_code != Architecture::Mlp.code() {
        return Err(Error::Unsupported {
            feature: "network architecture",
            value: arch_code.into(),
        });
    }
    let precision_code = c.u8("weight precision")?;
    let precision = match precision_code {
        1 => WeightPrecision::F16,
        2 => WeightPrecision::F32,
        other => {
            return Err(Error::Unsupported {
                feature: "weight precision (1 = f16, 2 = f32; 3 = int8 is reserved)",
                value: other.into(),
            });
        }
    };
    let layer_count = usize::from(c.u8("layer count")?);
    c.reserved(1, "network reserved byte")?;
    if !(1..=MAX_LAYERS).contains(&layer_count) {
        return Err(Error::invalid(
            "layer count",
            layer_count,
            format!("1..={MAX_LAYERS}"),
        ));
    }
    let mut shapes = Vec::with_capacity(layer_count);
    let mut total_values: u64 = 0;
    for i in 0..layer_count {
        let inputs = u32::from(c.u16("layer inputs")?);
        let outputs = u32::from(c.u16("layer outputs")?);
        let act_code = c.u8("layer activation")?;
        c.reserved(3, "layer reserved bytes")?;
        for (what, v) in [("inputs", inputs), ("outputs", outputs)] {
            if !(1..=MAX_LAYER_WIDTH).contains(&v) {
                return Err(Error::invalid(
                    format!("layer {i} {what}"),
                    v,
                    format!("1..={MAX_LAYER_WIDTH}"),
                ));
            }
        }
        let activation = Activation::from_code(act_code).ok_or(Error::Unsupported {
            feature: "activation function",
            value: act_code.into(),
        })?;
        total_values += u64::from(inputs) * u64::from(outputs) + u64::from(outputs);
        shapes.push((inputs, outputs, activation));
    }
    let remaining = (c.data.len() - c.pos) as u64;
    let declared = total_values * precision.size() as u64;
    if declared != remaining {
        return Err(Error::Inconsistent(format!(
            "the layers declare {declared} bytes of weights and biases, section {} holds {remaining}",
            c.section
        )));
    }
    let mut read_values = |c: &mut Cursor<'_>, n: u32, what: &str| -> Result<Vec<f32>> {
        let n = budget.take(what, n.into(), 4)?;
        let raw = c.bytes(n * precision.size(), what)?;
        let values: Vec<f32> = match precision {
            WeightPrecision::F16 => raw
                .chunks_exact(2)
                .map(|b| half::f16::from_le_bytes([b[0], b[1]]).to_f32())
                .collect(),
            WeightPrecision::F32 => raw
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect(),
        };
        Ok(values)
    };
    let mut layers = Vec::with_capacity(layer_count);
    for (i, (inputs, outputs, activation)) in shapes.into_iter().enumerate() {
        let weights = read_values(c, inputs * outputs, &format!("weights of layer {i}"))?;
        let biases = read_values(c, outputs, &format!("biases of layer {i}"))?;
        layers.push(Layer {
            inputs,
            outputs,
            activation,
            weights,
            biases,
        });
    }
    c.finish()?;
    Ok(Network {
        architecture: Architecture::Mlp,
        precision,
        layers,
    })
}

fn read_metadata(c: &mut Cursor<'_>, budget: &mut Budget) -> Result<Vec<(String, String)>> {
    let count = c.u32("metadata entry count")?;
    // Each entry takes at least 4 bytes (two string lengths): bound the count by the data.
    let remaining = (c.data.len() - c.pos) as u64;
    if u64::from(count) * 4 > remaining {
        return Err(Error::Truncated {
            what: format!("{count} metadata entries"),
            offset: c.base + c.pos as u64,
            needed: u64::from(count) * 4,
            available: remaining,
        });
    }
    let mut entries = Vec::with_capacity(budget.take("metadata entries", count.into(), 48)?);
    for i in 0..count {
        let key = c.string(&format!("metadata key {i}"), budget)?;
        let value = c.string(&format!("metadata value {i}"), budget)?;
        entries.push((key, value));
    }
    c.finish()?;
    Ok(entries)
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
            cursor(&sections, tag)?.ok_or(Error::MissingSection { tag })
        };
        let texture_set = read_texture_set(&mut required(Tag::TEXTURE_SET)?, limits, &mut budget)?;
        let latents = read_latents(&mut required(Tag::LATENTS)?, limits, &mut budget)?;
        let network = read_network(&mut required(Tag::NETWORK)?, &mut budget)?;
        let metadata = match cursor(&sections, Tag::METADATA)? {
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

    /// Serialises the material as a `.ntc` version 1 file.
    ///
    /// Weights are stored at [`Network::precision`], rounding to nearest.
    ///
    /// # Errors
    /// The same validation errors [`Material::from_bytes`] would give for the result (an
    /// inconsistent material is never written), and [`Error::NonFinite`] for a weight that
    /// does not fit the precision.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        validate(self, &Limits::none())?;
        let mut sections: Vec<(Tag, bool, Vec<u8>)> = vec![
            (Tag::TEXTURE_SET, true, write_texture_set(&self.texture_set)),
            (Tag::LATENTS, true, write_latents(&self.latents)),
            (Tag::NETWORK, true, write_network(&self.network)?),
        ];
        if !self.metadata.is_empty() {
            sections.push((Tag::METADATA, false, write_metadata(&self.metadata)));
        }
        let mut out =
            Vec::with_capacity(HEADER_LEN + sections.iter().map(|s| s.2.len() + 16).sum::<usize>());
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&VERSION_MAJOR.to_le_bytes());
        out.extend_from_slice(&VERSION_MINOR.to_le_bytes());
        out.extend_from_slice(&(sections.len() as u32).to_le_bytes());
        let crc = crc32fast::hash(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        for (tag, required, payload) in sections {
            let start = out.len();
            out.extend_from_slice(&tag.0);
            out.extend_from_slice(&u32::from(required).to_le_bytes());
            let len = u32::try_from(payload.len()).map_err(|_| Error::LimitExceeded {
                what: format!("section {tag}"),
                requested: payload.len() as u64,
                limit: u32::MAX.into(),
            })?;
            out.extend_from_slice(&len.to_le_bytes());
            out.extend_from_slice(&payload);
            let crc = crc32fast::hash(&out[start..]);
            out.extend_from_slice(&crc.to_le_bytes());
        }
        Ok(out)
    }
}

// ---------------------------------------------------------------------------------------
// Writing

fn put_string(out: &mut Vec<u8>, s: &str) {
    // validate() guaranteed the length fits.
    out.extend_from_slice(&(s.len() as u16).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
}

fn write_texture_set(t: &TextureSet) -> Vec<u8> {
    let mut out = Vec::new();
    out.extend_from_slice(&t.width.to_le_bytes());
    out.extend_from_slice(&t.height.to_le_bytes());
    out.push(t.mip_count as u8);
    out.push(t.addressing.code());
    out.push(t.channels.len() as u8);
    out.push(t.sources.len() as u8);
    for s in &t.sources {
        put_string(&mut out, &s.name);
        out.extend_from_slice(&[s.components, s.sample_format.code(), s.inverted, 0]);
    }
    for ch in &t.channels {
        put_string(&mut out, &ch.name);
        out.extend_from_slice(&[
            ch.semantic.code(),
            ch.color_space.code(),
            ch.source.unwrap_or(255),
            ch.component,
        ]);
        out.extend_from_slice(&ch.mapping.scale.to_le_bytes());
        out.extend_from_slice(&ch.mapping.offset.to_le_bytes());
    }
    out
}

fn write_latents(l: &Latents) -> Vec<u8> {
    let mut out = vec![l.layout.code(), l.levels.len() as u8, 0, 0];
    for level in &l.levels {
        out.extend_from_slice(&[level.first_mip as u8, level.last_mip as u8, 0, 0]);
        for g in [&level.g0, &level.g1] {
            out.extend_from_slice(&g.width.to_le_bytes());
            out.extend_from_slice(&g.height.to_le_bytes());
            out.extend_from_slice(&[g.channels as u8, g.bits, 0, 0]);
        }
    }
    for level in &l.levels {
        for g in [&level.g0, &level.g1] {
            out.extend_from_slice(&g.packed());
            out.resize(out.len().div_ceil(4) * 4, 0);
        }
    }
    out
}

fn write_network(n: &Network) -> Result<Vec<u8>> {
    let mut out = vec![
        n.architecture.code(),
        n.precision.code(),
        n.layers.len() as u8,
        0,
    ];
    for l in &n.layers {
        out.extend_from_slice(&(l.inputs as u16).to_le_bytes());
        out.extend_from_slice(&(l.outputs as u16).to_le_bytes());
        out.extend_from_slice(&[l.activation.code(), 0, 0, 0]);
    }
    for (i, l) in n.layers.iter().enumerate() {
        for (what, values) in [("weight", &l.weights), ("bias", &l.biases)] {
            for (j, &v) in values.iter().enumerate() {
                match n.precision {
                    WeightPrecision::F16 => {
                        let h = half::f16::from_f32(v);
                        if !h.is_finite() {
                            return Err(Error::NonFinite {
                                field: format!("layer {i} {what} {j} at f16 precision"),
                                value: h.to_f32(),
                            });
                        }
                        out.extend_from_slice(&h.to_le_bytes());
                    }
                    WeightPrecision::F32 => out.extend_from_slice(&v.to_le_bytes()),
                }
            }
        }
    }
    Ok(out)
}

fn write_metadata(entries: &[(String, String)]) -> Vec<u8> {
    let mut out = (entries.len() as u32).to_le_bytes().to_vec();
    for (k, v) in entries {
        put_string(&mut out, k);
        put_string(&mut out, v);
    }
    out
}

// ---------------------------------------------------------------------------------------
// Validation of the material as a whole

/// Checks every rule of `docs/FORMAT.md` that spans fields; shared by reader and writer.
///
/// # Errors
/// The first rule broken.
pub fn validate(m: &Material, limits: &Limits) -> Result<()> {
    let t = &m.texture_set;
    check_dimension("texture set width", t.width, limits)?;
    check_dimension("texture set height", t.height, limits)?;
    let full = full_mip_count(t.width, t.height);
    if !(1..=full).contains(&t.mip_count) {
        return Err(Error::invalid(
            "mip count",
            t.mip_count,
            format!("1..={full} for {}x{}", t.width, t.height),
        ));
    }
    if !(1..=MAX_CHANNELS).contains(&t.channels.len()) {
        return Err(Error::invalid(
            "channel count",
            t.channels.len(),
            format!("1..={MAX_CHANNELS}"),
        ));
    }
    if t.sources.len() > MAX_SOURCES {
        return Err(Error::invalid(
            "source count",
            t.sources.len(),
            format!("0..={MAX_SOURCES}"),
        ));
    }
    for (i, s) in t.sources.iter().enumerate() {
        check_name(&format!("name of source {i}"), &s.name)?;
        if !(1..=4).contains(&s.components) {
            return Err(Error::invalid(
                format!("components of source {i} ({})", s.name),
                s.components,
                "1..=4",
            ));
        }
        if s.inverted >> s.components != 0 {
            return Err(Error::invalid(
                format!("inverted mask of source {i} ({})", s.name),
                s.inverted,
                format!("bits below {}", s.components),
            ));
        }
    }
    let mut used = [[false; 4]; MAX_SOURCES];
    for (i, ch) in t.channels.iter().enumerate() {
        check_name(&format!("name of channel {i}"), &ch.name)?;
        for (what, v) in [("scale", ch.mapping.scale), ("offset", ch.mapping.offset)] {
            if !v.is_finite() {
                return Err(Error::NonFinite {
                    field: format!("{what} of channel {i} ({})", ch.name),
                    value: v,
                });
            }
        }
        if let Some(s) = ch.source {
            let src = t.sources.get(usize::from(s)).ok_or_else(|| {
                Error::invalid(
                    format!("source of channel {i} ({})", ch.name),
                    s,
                    format!("an index below {} or 255 (none)", t.sources.len()),
                )
            })?;
            if ch.component >= src.components {
                return Err(Error::invalid(
                    format!("component of channel {i} ({})", ch.name),
                    ch.component,
                    format!("below {} (components of {})", src.components, src.name),
                ));
            }
            let slot = &mut used[usize::from(s)][usize::from(ch.component)];
            if *slot {
                return Err(Error::Inconsistent(format!(
                    "two channels map to component {} of source {}",
                    ch.component, src.name
                )));
            }
            *slot = true;
        } else if ch.component != 0 {
            return Err(Error::invalid(
                format!(
                    "component of channel {i} ({}), which has no source",
                    ch.name
                ),
                ch.component,
                "0",
            ));
        }
    }

    let levels = &m.latents.levels;
    if !(1..=MAX_LEVELS).contains(&levels.len()) {
        return Err(Error::invalid(
            "level count",
            levels.len(),
            format!("1..={MAX_LEVELS}"),
        ));
    }
    let mut next_mip = 0;
    for (j, level) in levels.iter().enumerate() {
        if level.first_mip != next_mip || level.last_mip < level.first_mip {
            return Err(Error::Inconsistent(format!(
                "feature level {j} predicts mips {}..={}, expected a range starting at mip {next_mip}",
                level.first_mip, level.last_mip
            )));
        }
        next_mip = level.last_mip + 1;
        for (k, g) in [(0, &level.g0), (1, &level.g1)] {
            let name = format!("level {j} grid G{k}");
            check_dimension(&format!("{name} width"), g.width, limits)?;
            check_dimension(&format!("{name} height"), g.height, limits)?;
            if !(1..=MAX_GRID_CHANNELS).contains(&g.channels) {
                return Err(Error::invalid(
                    format!("{name} channels"),
                    g.channels,
                    format!("1..={MAX_GRID_CHANNELS}"),
                ));
            }
            if ![1, 2, 4, 8].contains(&g.bits) {
                return Err(Error::Unsupported {
                    feature: "latent bit depth (1, 2, 4 or 8 are defined)",
                    value: g.bits.into(),
                });
            }
            if g.codes.len() as u64 != g.len() {
                return Err(Error::Inconsistent(format!(
                    "{name} is {}x{}x{} but holds {} codes",
                    g.width,
                    g.height,
                    g.channels,
                    g.codes.len()
                )));
            }
            if let Some(bad) = g.codes.iter().find(|&&c| u32::from(c) >> g.bits != 0) {
                return Err(Error::invalid(
                    format!("code in {name}"),
                    *bad,
                    format!("below 2^{}", g.bits),
                ));
            }
            let first = &levels[0];
            let same = if k == 0 { &first.g0 } else { &first.g1 };
            if g.channels != same.channels {
                return Err(Error::Inconsistent(format!(
                    "{name} has {} channels, level 0 has {}: all levels feed one network",
                    g.channels, same.channels
                )));
            }
        }
    }
    if next_mip != t.mip_count {
        return Err(Error::Inconsistent(format!(
            "the feature levels cover mips 0..{next_mip}, the texture set has {} mips",
            t.mip_count
        )));
    }

    let layers = &m.network.layers;
    if !(1..=MAX_LAYERS).contains(&layers.len()) {
        return Err(Error::invalid(
            "layer count",
            layers.len(),
            format!("1..={MAX_LAYERS}"),
        ));
    }
    let mut expected_inputs = input_len(levels[0].g0.channels, levels[0].g1.channels);
    for (i, l) in layers.iter().enumerate() {
        if l.inputs != expected_inputs {
            return Err(Error::Inconsistent(format!(
                "layer {i} takes {} inputs, expected {expected_inputs}",
                l.inputs
            )));
        }
        if !(1..=MAX_LAYER_WIDTH).contains(&l.outputs) {
            return Err(Error::invalid(
                format!("layer {i} outputs"),
                l.outputs,
                format!("1..={MAX_LAYER_WIDTH}"),
            ));
        }
        if l.weights.len() as u64 != u64::from(l.inputs) * u64::from(l.outputs)
            || l.biases.len() as u64 != u64::from(l.outputs)
        {
            return Err(Error::Inconsistent(format!(
                "layer {i} is {}x{} but holds {} weights and {} biases",
                l.outputs,
                l.inputs,
                l.weights.len(),
                l.biases.len()
            )));
        }
        let max = match m.network.precision {
            WeightPrecision::F16 => f32::from(half::f16::MAX),
            WeightPrecision::F32 => f32::MAX,
        };
        for (what, values) in [("weight", &l.weights), ("bias", &l.biases)] {
            if let Some((j, &v)) = values
                .iter()
                .enumerate()
                .find(|(_, v)| v.is_nan() || v.abs() > max)
            {
                return Err(Error::NonFinite {
                    field: format!(
                        "layer {i} {what} {j} at {:?} precision",
                        m.network.precision
                    ),
                    value: v,
                });
            }
        }
        expected_inputs = l.outputs;
    }
    if expected_inputs as usize != t.channels.len() {
        return Err(Error::Inconsistent(format!(
            "the network has {expected_inputs} outputs, the texture set {} channels",
            t.channels.len()
        )));
    }
    for (i, (k, v)) in m.metadata.iter().enumerate() {
        check_name(&format!("metadata key {i}"), k)?;
        check_name(&format!("metadata value {i}"), v)?;
    }
    Ok(())
}

fn check_name(field: &str, s: &str) -> Result<()> {
    if s.len() > MAX_NAME_LEN {
        return Err(Error::invalid(
            format!("length of {field}"),
            s.len(),
            format!("at most {MAX_NAME_LEN} bytes"),
        ));
    }
    Ok(())
}
