//! Reading a `.ntc` file: [`Material::from_bytes`].
//!
//! Two passes over untrusted bytes. `read_container` checks the header, splits the file
//! into its sections and checks each one's CRC and flags; then one function per section
//! parses its payload through a [`Cursor`], which checks every read against the bytes
//! present. Each count and size is checked (with the same functions [`validate`] uses) as
//! soon as it is read, and every allocation is charged to the caller's [`Limits`] before it
//! is made, so a hostile file is refused before it can make the reader allocate. Last,
//! [`validate`] checks the parsed material as a whole.

use super::validate::{
    check_channel_count, check_grid_shape, check_layer_count, check_layer_width, check_level_count,
    check_name_len, check_source_count, check_texture_size, validate,
};
use super::{
    FLAG_REQUIRED, HEADER_LEN, KNOWN_SECTIONS, MAGIC, MAX_SECTIONS, SECTION_CRC_LEN,
    SECTION_HEADER_LEN, VERSION_MAJOR,
};
use crate::error::{Error, Result, Tag};
use crate::limits::{Budget, Limits};
use crate::model::*;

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

    /// Bytes of the payload not read yet.
    fn remaining(&self) -> u64 {
        (self.data.len() - self.pos) as u64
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
        check_name_len(what, len)?;
        let raw = self.bytes(len, what)?;
        budget.take(what, len as u64, 1)?;
        String::from_utf8(raw.to_vec()).map_err(|_| Error::BadString { field: what.into() })
    }

    fn finish(&self) -> Result<()> {
        let left = self.remaining();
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
    sections.iter().find(|s| s.tag == tag).map(|s| Cursor {
        data: s.payload,
        pos: 0,
        base: s.offset,
        section: tag,
    })
}

fn read_texture_set(
    c: &mut Cursor<'_>,
    limits: &Limits,
    budget: &mut Budget,
) -> Result<TextureSet> {
    let width = c.u32("width")?;
    let height = c.u32("height")?;
    check_texture_size(width, height, limits)?;
    let mip_count = u32::from(c.u8("mip count")?);
    let addressing_code = c.u8("addressing")?;
    let addressing = Addressing::from_code(addressing_code).ok_or(Error::Unsupported {
        feature: "addressing mode",
        value: addressing_code.into(),
    })?;
    let channel_count = usize::from(c.u8("channel count")?);
    let source_count = usize::from(c.u8("source count")?);
    check_channel_count(channel_count)?;
    check_source_count(source_count)?;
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
            derived: None,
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
    check_level_count(level_count)?;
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
            check_grid_shape(&name, width, height, channels, bits, limits)?;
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
    let remaining = c.remaining();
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
        3 => WeightPrecision::Int8,
        other => {
            return Err(Error::Unsupported {
                feature: "weight precision (1 = f16, 2 = f32, 3 = int8)",
                value: other.into(),
            });
        }
    };
    let layer_count = usize::from(c.u8("layer count")?);
    c.reserved(1, "network reserved byte")?;
    check_layer_count(layer_count)?;
    let mut shapes = Vec::with_capacity(layer_count);
    let mut declared: u64 = 0;
    for i in 0..layer_count {
        let inputs = u32::from(c.u16("layer inputs")?);
        let outputs = u32::from(c.u16("layer outputs")?);
        let act_code = c.u8("layer activation")?;
        // int8 only (1.1): the layer's last inputs that stay f32; a reserved 0 otherwise.
        let float_inputs = if precision == WeightPrecision::Int8 {
            u32::from(c.u8("layer float inputs")?)
        } else {
            c.reserved(1, "layer reserved bytes")?;
            0
        };
        c.reserved(2, "layer reserved bytes")?;
        check_layer_width(i, "inputs", inputs)?;
        check_layer_width(i, "outputs", outputs)?;
        let activation = Activation::from_code(act_code).ok_or(Error::Unsupported {
            feature: "activation function",
            value: act_code.into(),
        })?;
        if float_inputs > inputs {
            return Err(Error::invalid(
                format!("float inputs of layer {i}"),
                float_inputs,
                format!("0..={inputs} (the layer's inputs)"),
            ));
        }
        declared += precision.layer_bytes(inputs, outputs, float_inputs);
        shapes.push((inputs, outputs, activation, float_inputs));
    }
    let remaining = c.remaining();
    if declared != remaining {
        return Err(Error::Inconsistent(format!(
            "the layers declare {declared} bytes of weights and biases, section {} holds {remaining}",
            c.section
        )));
    }
    // Every value becomes an f32 in memory: 4 bytes of the budget each, whatever its size
    // in the file.
    fn read_f32s(c: &mut Cursor<'_>, budget: &mut Budget, n: u32, what: &str) -> Result<Vec<f32>> {
        let n = budget.take(what, n.into(), 4)?;
        Ok(c.bytes(n * 4, what)?
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect())
    }
    fn read_f16s(c: &mut Cursor<'_>, budget: &mut Budget, n: u32, what: &str) -> Result<Vec<f32>> {
        let n = budget.take(what, n.into(), 4)?;
        Ok(c.bytes(n * 2, what)?
            .chunks_exact(2)
            .map(|b| half::f16::from_le_bytes([b[0], b[1]]).to_f32())
            .collect())
    }
    let mut layers = Vec::with_capacity(layer_count);
    for (i, (inputs, outputs, activation, float_inputs)) in shapes.into_iter().enumerate() {
        let weights_what = format!("weights of layer {i}");
        let biases_what = format!("biases of layer {i}");
        let layer = match precision {
            WeightPrecision::F16 | WeightPrecision::F32 => {
                let read = if precision == WeightPrecision::F16 {
                    read_f16s
                } else {
                    read_f32s
                };
                let weights = read(c, budget, inputs * outputs, &weights_what)?;
                let biases = read(c, budget, outputs, &biases_what)?;
                Layer {
                    inputs,
                    outputs,
                    activation,
                    weights,
                    biases,
                    int8: None,
                }
            }
            WeightPrecision::Int8 => {
                let input_scale = f32::from_le_bytes(
                    c.bytes(4, &format!("input scale of layer {i}"))?
                        .try_into()
                        .expect("4 bytes"),
                );
                let input_offset =
                    i32::from(c.bytes(1, &format!("input offset of layer {i}"))?[0] as i8);
                c.reserved(3, "int8 layer reserved bytes")?;
                let n_int = (inputs - float_inputs) as usize;
                let ints = c.bytes(n_int * outputs as usize, &weights_what)?;
                let floats = read_f32s(c, budget, float_inputs * outputs, &weights_what)?;
                let n = budget.take(&weights_what, u64::from(n_int as u32 * outputs), 4)?;
                let mut weights = Vec::with_capacity(n + floats.len());
                for o in 0..outputs as usize {
                    weights.extend(
                        ints[o * n_int..(o + 1) * n_int]
                            .iter()
                            .map(|&b| f32::from(b as i8)),
                    );
                    let f = float_inputs as usize;
                    weights.extend_from_slice(&floats[o * f..(o + 1) * f]);
                }
                let row_scales =
                    read_f32s(c, budget, outputs, &format!("row scales of layer {i}"))?;
                let biases = read_f32s(c, budget, outputs, &biases_what)?;
                Layer {
                    inputs,
                    outputs,
                    activation,
                    weights,
                    biases,
                    int8: Some(Int8Scales {
                        input_scale,
                        input_offset,
                        row_scales,
                        float_inputs,
                    }),
                }
            }
        };
        layers.push(layer);
    }
    c.finish()?;
    Ok(Network {
        architecture: Architecture::Mlp,
        precision,
        layers,
    })
}

/// `DERV` (version 1.2): marks the last `D` channels of `channels` as derived.
fn read_derived(c: &mut Cursor<'_>, channels: &mut [Channel]) -> Result<()> {
    let count = usize::from(c.u8("derived channel count")?);
    c.reserved(3, "derived section reserved bytes")?;
    if !(1..channels.len()).contains(&count) {
        return Err(Error::invalid(
            "derived channel count",
            count,
            format!(
                "1..={} (fewer than the {} channels)",
                channels.len() - 1,
                channels.len()
            ),
        ));
    }
    let first = channels.len() - count;
    for ch in &mut channels[first..] {
        let kind = c.u8("derivation kind")?;
        let x = c.u8("derivation input x")?;
        let y = c.u8("derivation input y")?;
        c.reserved(1, "derivation reserved byte")?;
        ch.derived = Some(match kind {
            1 => Derivation::NormalZ { x, y },
            other => {
                return Err(Error::Unsupported {
                    feature: "derivation kind",
                    value: other.into(),
                });
            }
        });
    }
    c.finish()
}

fn read_metadata(c: &mut Cursor<'_>, budget: &mut Budget) -> Result<Vec<(String, String)>> {
    let count = c.u32("metadata entry count")?;
    // Each entry takes at least 4 bytes (two string lengths): bound the count by the data.
    let remaining = c.remaining();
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
