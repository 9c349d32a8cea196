//! Quality figures by the project's definitions (`docs/MODEL.md`): PSNR =
//! 10 log10(1 / MSE), MSE pooled over all channels and all mips down to 4x4 (both sides at
//! least 4 texels), values in [0, 1] as stored; per channel and per mip too. And the one
//! record of a measurement ([`Measurement`]) that `ntc eval --json`, `ntc report`'s
//! `results.json` and its markdown are all made from.

use std::fmt;
use std::path::Path;

use anyhow::Result;
use ntc_format::{Derivation, Material};
use serde::{Serialize, Serializer};

use crate::io::load::{self, Mip, TextureSetData};

/// PSNR figures of a decoded material against its reference.
#[derive(Clone, Debug, PartialEq)]
pub struct Quality {
    /// Pooled PSNR in dB.
    pub psnr: f64,
    /// Pooled MSE.
    pub mse: f64,
    /// Per channel, pooled over the included mips.
    pub psnr_per_channel: Vec<f64>,
    /// Per included mip, pooled over channels: (mip, PSNR).
    pub psnr_per_mip: Vec<(u32, f64)>,
}

/// `10 log10(1 / mse)`, infinite for a perfect match.
pub fn psnr(mse: f64) -> f64 {
    if mse <= 0.0 {
        f64::INFINITY
    } else {
        10.0 * (1.0 / mse).log10()
    }
}

/// True for the mips that PSNR figures include: both sides at least 4 texels (mip 0 always,
/// so a texture smaller than 4x4 is still measured).
pub fn counts_for_psnr(index: usize, mip: &Mip) -> bool {
    index == 0 || (mip.width >= 4 && mip.height >= 4)
}

/// The PSNR of z derived from x and y against z itself, for channels `x`, `y`, `z` of
/// `data` (stored values `n * 0.5 + 0.5`), pooled over the mips `eval` scores: what a
/// derived z costs at best (with x and y exact), that is how far from unit length the
/// set's normals and their mips are.
pub fn derived_z_psnr(data: &TextureSetData, x: usize, y: usize, z: usize) -> f64 {
    let c = data.channel_count();
    let d = Derivation::NormalZ {
        x: x as u8,
        y: y as u8,
    };
    let (mut sum, mut n) = (0.0f64, 0u64);
    for (m, mip) in data.mips.iter().enumerate() {
        if !counts_for_psnr(m, mip) {
            continue;
        }
        for t in mip.data.chunks_exact(c) {
            let v = (d.value(t) * 0.5 + 0.5).clamp(0.0, 1.0);
            sum += f64::from(v - t[z]).powi(2);
            n += 1;
        }
    }
    psnr(sum / n.max(1) as f64)
}

/// Compares `decoded` (one vector per mip, channel-interleaved) with `reference`.
///
/// # Panics
/// If the shapes differ.
pub fn quality(reference: &TextureSetData, decoded: &[Vec<f32>]) -> Quality {
    let c = reference.channel_count();
    let mut channel_se = vec![0.0f64; c];
    let mut channel_n = 0u64;
    let mut per_mip = Vec::new();
    for (m, (mip, dec)) in reference.mips.iter().zip(decoded).enumerate() {
        if !counts_for_psnr(m, mip) {
            continue;
        }
        assert_eq!(mip.data.len(), dec.len(), "mip {m} has the wrong size");
        let mut se = vec![0.0f64; c];
        for (r, d) in mip.data.chunks_exact(c).zip(dec.chunks_exact(c)) {
            for ch in 0..c {
                let e = f64::from(r[ch] - d[ch]);
                se[ch] += e * e;
            }
        }
        let texels = (mip.data.len() / c) as u64;
        let total: f64 = se.iter().sum();
        per_mip.push((m as u32, psnr(total / (texels * c as u64) as f64)));
        for (a, b) in channel_se.iter_mut().zip(&se) {
            *a += b;
        }
        channel_n += texels;
    }
    let n = channel_n.max(1) as f64;
    let mse = channel_se.iter().sum::<f64>() / (n * c as f64);
    Quality {
        psnr: psnr(mse),
        mse,
        psnr_per_channel: channel_se.iter().map(|&se| psnr(se / n)).collect(),
        psnr_per_mip: per_mip,
    }
}

/// What made a measured encoding.
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Codec {
    /// NTC, at a reference profile (`"0.2"`, `"0.5"`, `"1.0"`, `"2.25"`), or the profile a
    /// file's metadata names (empty when it names none).
    Ntc {
        /// The profile name.
        profile: String,
    },
    /// A BC baseline.
    Bc {
        /// `bc-medium` or `bc-high`.
        profile: String,
    },
    /// A Basis Universal baseline, transcoded to BC.
    Basis {
        /// `basis-uastc` or `basis-etc1s`.
        mode: String,
    },
    /// An NTC material decoded and encoded again as BC (transcode on load, or the files of
    /// `ntc decompress --format ktx2|dds`).
    Transcoded {
        /// The NTC material's profile (empty when it names none).
        ntc: String,
        /// `bc-medium` or `bc-high`.
        bc: String,
    },
}

impl Codec {
    /// `NTC 0.5`, `BC medium`...
    pub fn label(&self) -> String {
        match self {
            Codec::Ntc { profile } if profile.is_empty() => "NTC".to_string(),
            Codec::Ntc { profile } => format!("NTC {profile}"),
            Codec::Bc { profile } => profile.replace("bc-", "BC "),
            Codec::Basis { mode } => match mode.strip_prefix("basis-") {
                Some(m) => format!("Basis {}", m.to_uppercase()),
                None => mode.clone(),
            },
            Codec::Transcoded { ntc, bc } => format!(
                "{} -> {}",
                Codec::Ntc {
                    profile: ntc.clone()
                }
                .label(),
                bc.replace("bc-", "BC ")
            ),
        }
    }
}

/// PSNR of one mip in a [`Measurement`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct MipPsnr {
    /// The mip.
    pub mip: u32,
    /// Its width.
    pub width: u32,
    /// Its height.
    pub height: u32,
    /// Pooled over its channels, in dB.
    pub psnr: f64,
}

/// The stored size of one BC texture of a baseline.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TextureBytes {
    /// The source map it holds.
    pub map: String,
    /// `BC1`, `BC4`, `BC5`, `BC7`...
    pub format: String,
    /// Bytes of every block of every mip.
    pub bytes: u64,
}

/// One measured encoding of one material: what `ntc eval --json` prints and what every
/// row of `ntc report`'s `results.json` holds, computed by the same code for NTC and BC.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Measurement {
    /// The material's name (its folder or manifest name) or the measured file.
    pub set: String,
    /// What made it.
    pub codec: Codec,
    /// Mip 0 width.
    pub width: u32,
    /// Mip 0 height.
    pub height: u32,
    /// Channel names, in order.
    pub channels: Vec<String>,
    /// Stored bytes (the whole .ntc file; BC: every block of every mip; Basis: its disk
    /// bytes).
    pub bytes: u64,
    /// [`ntc_format::bppc`] of `bytes`.
    pub bppc: f64,
    /// The bytes a user ships (docs/MODEL.md, "Two rates"): the .ntc file; BC: its
    /// zstd-supercompressed KTX2 files; Basis: its `.basis` files, zstd'd for UASTC.
    pub disk_bytes: u64,
    /// [`ntc_format::bppc`] of `disk_bytes`.
    pub disk_bppc: f64,
    /// The bytes the GPU holds to sample it: NTC decoded on sample, its latents and
    /// weights ([`ntc_format::Material::resident_len`]); BC, Basis and NTC transcoded, the
    /// BC blocks.
    pub memory_bytes: u64,
    /// [`ntc_format::bppc`] of `memory_bytes`.
    pub memory_bppc: f64,
    /// Pooled PSNR in dB.
    pub psnr: f64,
    /// Pooled MSE.
    pub mse: f64,
    /// PSNR of each channel, in channel order (a JSON object keyed by channel name).
    #[serde(serialize_with = "per_channel")]
    pub psnr_per_channel: Vec<(String, f64)>,
    /// PSNR of each mip that counts.
    pub psnr_per_mip: Vec<MipPsnr>,
    /// Wall time of compression (NTC: training and packing; BC: encoding all mips).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seconds: Option<f64>,
    /// NTC: training steps done.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub steps: Option<u32>,
    /// BC: one entry per texture.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub textures: Vec<TextureBytes>,
    /// BC: the rate NTC aims at against this baseline (what to give `ntc compress
    /// --bppc`): a quarter of BC high's bits, a third of the other profiles'
    /// (`tools::baseline::BcAim`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ntc_target_bppc: Option<f64>,
}

fn per_channel<S: Serializer>(v: &[(String, f64)], s: S) -> Result<S::Ok, S::Error> {
    s.collect_map(v.iter().map(|(k, p)| (k, p)))
}

impl Measurement {
    /// The figures of `quality` for an encoding of `bytes` bytes of `reference`.
    pub fn new(
        set: impl Into<String>,
        codec: Codec,
        reference: &TextureSetData,
        bytes: u64,
        quality: &Quality,
    ) -> Measurement {
        let channels: Vec<String> = reference.channels.iter().map(|c| c.name.clone()).collect();
        let bppc =
            |bytes| ntc_format::bppc(bytes, reference.width, reference.height, channels.len());
        Measurement {
            set: set.into(),
            codec,
            width: reference.width,
            height: reference.height,
            bytes,
            bppc: bppc(bytes),
            disk_bytes: bytes,
            disk_bppc: bppc(bytes),
            memory_bytes: bytes,
            memory_bppc: bppc(bytes),
            psnr: quality.psnr,
            mse: quality.mse,
            psnr_per_channel: channels
                .iter()
                .cloned()
                .zip(quality.psnr_per_channel.iter().copied())
                .collect(),
            psnr_per_mip: quality
                .psnr_per_mip
                .iter()
                .map(|&(mip, psnr)| {
                    let m = &reference.mips[mip as usize];
                    MipPsnr {
                        mip,
                        width: m.width,
                        height: m.height,
                        psnr,
                    }
                })
                .collect(),
            channels,
            seconds: None,
            steps: None,
            textures: Vec::new(),
            ntc_target_bppc: None,
        }
    }

    /// Sets the two rates from their bytes (both are `bytes` until set).
    pub fn set_rates(&mut self, disk_bytes: u64, memory_bytes: u64) {
        let bppc = |bytes| ntc_format::bppc(bytes, self.width, self.height, self.channels.len());
        (self.disk_bytes, self.disk_bppc) = (disk_bytes, bppc(disk_bytes));
        (self.memory_bytes, self.memory_bppc) = (memory_bytes, bppc(memory_bytes));
    }

    /// The record as pretty-printed JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a measurement serialises")
    }
}

/// The text `ntc eval` prints: the headline, BC textures, per channel, per mip.
impl fmt::Display for Measurement {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{}: PSNR {:.2} dB at {:.3} BPPC ({} bytes)",
            self.set, self.psnr, self.bppc, self.bytes
        )?;
        writeln!(
            f,
            "on disk {:.3} BPPC ({} bytes), in GPU memory {:.3} BPPC ({} bytes)",
            self.disk_bppc, self.disk_bytes, self.memory_bppc, self.memory_bytes
        )?;
        if let Some(x) = self.ntc_target_bppc {
            let fraction = if (self.bppc / x).round() == 4.0 {
                "a quarter"
            } else {
                "a third"
            };
            writeln!(
                f,
                "NTC's aim, {fraction} of these bits: ntc compress --bppc {x:.3}"
            )?;
        }
        if !self.textures.is_empty() {
            writeln!(f, "textures:")?;
            for t in &self.textures {
                writeln!(f, "  {:<28} {:<4} {:>10} bytes", t.map, t.format, t.bytes)?;
            }
        }
        writeln!(f, "per channel:")?;
        for (c, p) in &self.psnr_per_channel {
            writeln!(f, "  {c:<14} {p:6.2} dB")?;
        }
        writeln!(f, "per mip:")?;
        for m in &self.psnr_per_mip {
            writeln!(
                f,
                "  {:>2} {:>11} {:6.2} dB",
                m.mip,
                format!("{}x{}", m.width, m.height),
                m.psnr
            )?;
        }
        Ok(())
    }
}

/// Measures `material`, stored in `bytes` bytes, against the maps it was made from in
/// `input` (a material folder or manifest), decoding on the current rayon pool. The codec
/// is NTC at the profile its metadata names.
///
/// # Errors
/// If the maps cannot be loaded or do not match the material.
pub fn measure_material(
    name: impl Into<String>,
    material: &Material,
    bytes: u64,
    input: &Path,
) -> Result<Measurement> {
    let reference = load::load_reference(material, input)?;
    let decoded = crate::decode(material, crate::Mips::All).mips;
    Ok(ntc_measurement(name, material, bytes, &reference, &decoded))
}

/// The measurement of `material` (stored in `bytes` bytes) decoded as `decoded` against
/// `reference`: NTC at its metadata's profile and steps, on disk its bytes, in memory its
/// latents and weights.
pub fn ntc_measurement(
    name: impl Into<String>,
    material: &Material,
    bytes: u64,
    reference: &TextureSetData,
    decoded: &[Vec<f32>],
) -> Measurement {
    let codec = Codec::Ntc {
        profile: profile_of(material),
    };
    let mut m = Measurement::new(name, codec, reference, bytes, &quality(reference, decoded));
    m.set_rates(bytes, material.resident_len());
    m.steps = metadata(material, "steps").and_then(|s| s.parse().ok());
    m
}

/// The profile a material's metadata names (`META` key `profile`), empty when none.
pub fn profile_of(material: &Material) -> String {
    metadata(material, "profile").map_or_else(String::new, str::to_string)
}

/// The value of `key` in a material's metadata.
fn metadata<'a>(material: &'a Material, key: &str) -> Option<&'a str> {
    material
        .metadata
        .iter()
        .find(|(k, _)| k == key)
        .map(|(_, v)| v.as_str())
}
