//! Helpers shared by the integration tests in `root.rs`.
//!
//! Deliberately independent of `ntc-format`'s reader: the container helpers here parse and
//! build `.ntc` bytes from `docs/FORMAT.md` alone, so tests can check the crate against the
//! document and forge hostile files with valid checksums.

#![allow(missing_docs)]

use ntc_format::*;

/// Path of the checked-in golden file.
pub const GOLDEN_PATH: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/data/golden.ntc");

/// Path of the checked-in clamp-addressed twin of the golden file.
pub const GOLDEN_CLAMP_PATH: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/data/golden_clamp.ntc");

/// Path of the checked-in int8 twin of the golden file (format 1.1).
pub const GOLDEN_INT8_PATH: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/data/golden_int8.ntc");

/// Path of the checked-in twin of the golden file with a derived normal z (format 1.2).
pub const GOLDEN_DERIVED_PATH: &str =
    concat!(env!("CARGO_MANIFEST_DIR"), "/data/golden_derived.ntc");

/// SplitMix64: a tiny, fully specified PRNG (Steele, Lea, Flood 2014), so the golden file
/// can be regenerated bit for bit by anyone.
#[derive(Debug, Clone)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)`, from the top 24 bits.
    pub fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u32 << 24) as f32
    }

    /// Uniform in `[lo, hi)`.
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }

    /// Uniform in `0..n`.
    pub fn below(&mut self, n: u64) -> u64 {
        self.next_u64() % n
    }
}

/// The golden material, made deterministically (see `tests/data/README.md`).
///
/// 13x7 texels (neither square nor a power of two), the full chain of 4 mips, 6 channels
/// from 3 source maps, two feature levels using all four bit depths (2 and 4 bits on level
/// 0, 8 and 1 bits on level 1), and a 32 -> 16 -> 16 -> 6 f16 network.
pub fn golden_material() -> Material {
    let mut rng = SplitMix64(0x4E54_4330); // "NTC0"
    let mut grid = |width: u32, height: u32, channels: u32, bits: u8| {
        let codes = (0..width * height * channels)
            .map(|_| rng.below(1 << bits) as u8)
            .collect();
        Grid {
            width,
            height,
            channels,
            bits,
            codes,
        }
    };
    let levels = vec![
        FeatureLevel {
            first_mip: 0,
            last_mip: 1,
            g0: grid(7, 4, 4, 2),
            g1: grid(4, 2, 3, 4),
        },
        FeatureLevel {
            first_mip: 2,
            last_mip: 3,
            g0: grid(2, 1, 4, 8),
            g1: grid(1, 1, 3, 1),
        },
    ];
    let mut rng = SplitMix64(0x4E54_4331);
    let sizes = [(input_len(4, 3), 16), (16, 16), (16, 6)];
    let layers = sizes
        .iter()
        .enumerate()
        .map(|(i, &(inputs, outputs))| {
            let scale = (3.0 / inputs as f32).sqrt() * 1.5;
            let f16 = WeightPrecision::F16;
            Layer {
                inputs,
                outputs,
                activation: if i < 2 {
                    Activation::HardGelu
                } else {
                    Activation::Identity
                },
                weights: (0..inputs * outputs)
                    .map(|_| f16.round(rng.range(-scale, scale)))
                    .collect(),
                biases: (0..outputs)
                    .map(|_| f16.round(rng.range(-0.5, 0.5)))
                    .collect(),
                int8: None,
            }
        })
        .collect();
    let channel = |name: &str, semantic, color_space, source, component| Channel {
        name: name.into(),
        semantic,
        color_space,
        source: Some(source),
        component,
        mapping: OutputMapping {
            scale: 0.25 + 0.05 * f32::from(component),
            offset: 0.5,
        },
        derived: None,
    };
    Material {
        texture_set: TextureSet {
            width: 13,
            height: 7,
            mip_count: 4,
            addressing: Addressing::Wrap,
            channels: vec![
                channel("albedo.r", Semantic::Albedo, ColorSpace::Srgb, 0, 0),
                channel("albedo.g", Semantic::Albedo, ColorSpace::Srgb, 0, 1),
                channel("albedo.b", Semantic::Albedo, ColorSpace::Srgb, 0, 2),
                channel("normal.x", Semantic::Normal, ColorSpace::Linear, 1, 0),
                channel("normal.y", Semantic::Normal, ColorSpace::Linear, 1, 1),
                channel("roughness", Semantic::Roughness, ColorSpace::Linear, 2, 0),
            ],
            sources: vec![
                SourceMap {
                    name: "golden_color.png".into(),
                    components: 3,
                    sample_format: SampleFormat::U8,
                    inverted: 0,
                },
                SourceMap {
                    name: "golden_normal.png".into(),
                    components: 3,
                    sample_format: SampleFormat::U8,
                    inverted: 0b010,
                },
                SourceMap {
                    name: "golden_roughness.png".into(),
                    components: 1,
                    sample_format: SampleFormat::U16,
                    inverted: 0,
                },
            ],
        },
        latents: Latents {
            layout: LatentLayout::TwoGridPyramid,
            levels,
        },
        network: Network {
            architecture: Architecture::Mlp,
            precision: WeightPrecision::F16,
            layers,
        },
        metadata: vec![
            ("encoder".into(), "ntc-tests golden_material()".into()),
            (
                "seed".into(),
                "0x4E544330 latents, 0x4E544331 network".into(),
            ),
        ],
    }
}

/// The clamp-addressed twin of [`golden_material`]: the same material with addressing 1
/// (clamp) instead of 0 (wrap), so that the edge texels of the test vectors in
/// `docs/FORMAT.md` exercise both rules of §6.2. Its bytes differ from the golden file's
/// in the addressing byte of `TSET` and that section's CRC only.
pub fn golden_clamp_material() -> Material {
    let mut m = golden_material();
    m.texture_set.addressing = Addressing::Clamp;
    m
}

/// The int8 twin of [`golden_material`] (`golden_int8.ntc`, format 1.1): its network
/// quantized by [`to_int8`], everything else the same.
pub fn golden_int8_material() -> Material {
    to_int8(&golden_material())
}

/// The twin of [`golden_material`] with a derived channel (`golden_derived.ntc`, format
/// 1.2): a seventh channel, `normal.z` from component 2 of `golden_normal.png`, the
/// unit-normal z of channels 3 and 4 (normal x, y) with mapping `(0.5, 0.5)`. The network
/// is the same, with its 6 outputs.
pub fn golden_derived_material() -> Material {
    let mut m = golden_material();
    m.texture_set.channels.push(Channel {
        name: "normal.z".into(),
        semantic: Semantic::Normal,
        color_space: ColorSpace::Linear,
        source: Some(1),
        component: 2,
        mapping: OutputMapping {
            scale: 0.5,
            offset: 0.5,
        },
        derived: Some(Derivation::NormalZ { x: 3, y: 4 }),
    });
    m
}

/// One section as laid out in a file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RawSection {
    pub tag: [u8; 4],
    pub flags: u32,
    pub payload: Vec<u8>,
}

/// Parses a container per `docs/FORMAT.md` §1, trusting it (tests use it on good files).
pub fn split_sections(bytes: &[u8]) -> (u16, u16, Vec<RawSection>) {
    let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
    assert_eq!(bytes[..8], MAGIC);
    let major = u16::from_le_bytes([bytes[8], bytes[9]]);
    let minor = u16::from_le_bytes([bytes[10], bytes[11]]);
    let count = u32_at(12);
    let mut pos = 20;
    let mut sections = Vec::new();
    for _ in 0..count {
        let tag = bytes[pos..pos + 4].try_into().unwrap();
        let flags = u32_at(pos + 4);
        let len = u32_at(pos + 8) as usize;
        sections.push(RawSection {
            tag,
            flags,
            payload: bytes[pos + 12..pos + 12 + len].to_vec(),
        });
        pos += 12 + len + 4;
    }
    assert_eq!(pos, bytes.len());
    (major, minor, sections)
}

/// Builds a container with correct checksums around arbitrary sections.
pub fn build_container(major: u16, minor: u16, sections: &[RawSection]) -> Vec<u8> {
    let mut out = MAGIC.to_vec();
    out.extend_from_slice(&major.to_le_bytes());
    out.extend_from_slice(&minor.to_le_bytes());
    out.extend_from_slice(&(sections.len() as u32).to_le_bytes());
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    for s in sections {
        let start = out.len();
        out.extend_from_slice(&s.tag);
        out.extend_from_slice(&s.flags.to_le_bytes());
        out.extend_from_slice(&(s.payload.len() as u32).to_le_bytes());
        out.extend_from_slice(&s.payload);
        let crc = crc32fast::hash(&out[start..]);
        out.extend_from_slice(&crc.to_le_bytes());
    }
    out
}

/// Rewrites every checksum of `bytes` (header and sections) to match their content, as
/// far as the declared lengths allow; used to get corrupted content past the CRC checks.
pub fn fix_checksums(bytes: &mut [u8]) {
    if bytes.len() < 20 {
        return;
    }
    let crc = crc32fast::hash(&bytes[..16]);
    bytes[16..20].copy_from_slice(&crc.to_le_bytes());
    let count = u32::from_le_bytes(bytes[12..16].try_into().unwrap());
    let mut pos = 20usize;
    for _ in 0..count.min(1024) {
        if bytes.len() < pos + 12 {
            return;
        }
        let len = u32::from_le_bytes(bytes[pos + 8..pos + 12].try_into().unwrap()) as usize;
        let Some(end) = (pos + 12).checked_add(len) else {
            return;
        };
        if bytes.len() < end + 4 {
            return;
        }
        let crc = crc32fast::hash(&bytes[pos..end]);
        bytes[end..end + 4].copy_from_slice(&crc.to_le_bytes());
        pos = end + 4;
    }
}

/// `m` with its network quantized to int8 ([`Network::to_int8`]): layer 0's inputs at
/// scale 128, offset 0, its last (the LOD) kept f32 (the trainer's choice), the other
/// layers' at scale 40 and offset -100, which covers the inputs `[-0.7, 5.7]` and clamps
/// beyond (so clamping is exercised too).
pub fn to_int8(m: &Material) -> Material {
    let mut m = m.clone();
    m.network = m.network.to_int8(&[(128.0, 0), (40.0, -100)]);
    m
}
