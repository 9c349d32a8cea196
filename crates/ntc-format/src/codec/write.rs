//! Writing a `.ntc` file: [`Material::to_bytes`].
//!
//! The writer first runs [`validate`], the same checks the reader applies, so it cannot
//! write a file the reader would refuse; each section writer below can then rely on every
//! count and length fitting its field.

use super::validate::validate;
use super::{HEADER_LEN, MAGIC, SECTION_CRC_LEN, SECTION_HEADER_LEN, VERSION_MAJOR};
use crate::error::{Error, Result, Tag};
use crate::limits::Limits;
use crate::model::*;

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

fn write_network(n: &Network) -> Vec<u8> {
    let mut out = vec![
        n.architecture.code(),
        n.precision.code(),
        n.layers.len() as u8,
        0,
    ];
    for l in &n.layers {
        out.extend_from_slice(&(l.inputs as u16).to_le_bytes());
        out.extend_from_slice(&(l.outputs as u16).to_le_bytes());
        let float_inputs = l.int8.as_ref().map_or(0, |q| q.float_inputs as u8);
        out.extend_from_slice(&[l.activation.code(), float_inputs, 0, 0]);
    }
    // validate() refused any value the precision cannot store finite (and, for int8, any
    // weight that is not an integer in -127..=127), so these store what they hold.
    for l in &n.layers {
        match (n.precision, &l.int8) {
            (WeightPrecision::Int8, Some(q)) => {
                out.extend_from_slice(&q.input_scale.to_le_bytes());
                out.extend_from_slice(&[(q.input_offset as i8) as u8, 0, 0, 0]);
                let n_int = (l.inputs - q.float_inputs) as usize;
                let rows = || l.weights.chunks_exact(l.inputs as usize);
                out.extend(rows().flat_map(|r| r[..n_int].iter().map(|&w| (w as i8) as u8)));
                for &v in rows().flat_map(|r| &r[n_int..]) {
                    out.extend_from_slice(&v.to_le_bytes());
                }
                for &v in q.row_scales.iter().chain(&l.biases) {
                    out.extend_from_slice(&v.to_le_bytes());
                }
            }
            (WeightPrecision::F16, _) => {
                for &v in l.weights.iter().chain(&l.biases) {
                    out.extend_from_slice(&half::f16::from_f32(v).to_le_bytes());
                }
            }
            _ => {
                for &v in l.weights.iter().chain(&l.biases) {
                    out.extend_from_slice(&v.to_le_bytes());
                }
            }
        }
    }
    out
}

/// `DERV`: the derivations of the last channels (the caller checked there is one).
fn write_derived(t: &TextureSet) -> Vec<u8> {
    let derived: Vec<Derivation> = t.channels.iter().filter_map(|c| c.derived).collect();
    let mut out = vec![derived.len() as u8, 0, 0, 0];
    for d in derived {
        let [x, y] = d.inputs();
        out.extend_from_slice(&[d.code(), x, y, 0]);
    }
    out
}

fn write_metadata(entries: &[(String, String)]) -> Vec<u8> {
    let mut out = (entries.len() as u32).to_le_bytes().to_vec();
    for (k, v) in entries {
        put_string(&mut out, k);
        put_string(&mut out, v);
    }
    out
}

impl Material {
    /// The oldest minor version of format 1 that holds this material: 2 if it has derived
    /// channels (added in 1.2), else 1 if its weights are int8 (added in 1.1), else 0.
    /// [`Material::to_bytes`] writes it.
    pub fn minor_version(&self) -> u16 {
        if self
            .texture_set
            .channels
            .iter()
            .any(|c| c.derived.is_some())
        {
            2
        } else if self.network.precision == WeightPrecision::Int8 {
            1
        } else {
            0
        }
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
            (Tag::NETWORK, true, write_network(&self.network)),
        ];
        if self.texture_set.network_channels() < self.texture_set.channels.len() {
            // Required: a reader without 1.2 must refuse the file, not decode it wrongly.
            sections.push((Tag::DERIVED, true, write_derived(&self.texture_set)));
        }
        if !self.metadata.is_empty() {
            sections.push((Tag::METADATA, false, write_metadata(&self.metadata)));
        }
        let mut out = Vec::with_capacity(
            HEADER_LEN
                + sections
                    .iter()
                    .map(|s| SECTION_HEADER_LEN + s.2.len() + SECTION_CRC_LEN)
                    .sum::<usize>(),
        );
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&VERSION_MAJOR.to_le_bytes());
        out.extend_from_slice(&self.minor_version().to_le_bytes());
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
