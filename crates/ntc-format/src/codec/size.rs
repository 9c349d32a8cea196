//! Encoded sizes from shapes alone: the length [`Material::to_bytes`] writes for a material
//! of given grid and layer shapes, for a trainer that chooses a shape to land on a rate
//! before it has any latents or weights (the layouts of `docs/FORMAT.md` §1-§5).

use super::{HEADER_LEN, SECTION_CRC_LEN, SECTION_HEADER_LEN};
use crate::model::{Material, TextureSet, WeightPrecision};

/// The shape of one latent grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GridShape {
    /// Cells across.
    pub width: u32,
    /// Cells down.
    pub height: u32,
    /// Values per cell.
    pub channels: u32,
    /// Bits per value: 1, 2, 4 or 8.
    pub bits: u8,
}

impl GridShape {
    /// The grid's bytes in `LATN`: its codes, padded to a multiple of 4 (§3).
    pub fn padded_len(&self) -> u64 {
        let bits = u64::from(self.width)
            * u64::from(self.height)
            * u64::from(self.channels)
            * u64::from(self.bits);
        bits.div_ceil(8).div_ceil(4) * 4
    }
}

/// The shape of one network layer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LayerShape {
    /// Inputs.
    pub inputs: u32,
    /// Outputs.
    pub outputs: u32,
    /// Inputs whose weights stay f32 (int8 weights only, §4.1; else 0).
    pub float_inputs: u32,
}

/// Bytes of a section with a payload of `payload` bytes: header, payload, CRC.
fn section(payload: u64) -> u64 {
    (SECTION_HEADER_LEN + SECTION_CRC_LEN) as u64 + payload
}

fn string(s: &str) -> u64 {
    2 + s.len() as u64
}

/// The length of the file [`Material::to_bytes`] writes for a material with this texture
/// set, these levels (G0, G1 each, finest first), a network of these layers at
/// `precision`, and this metadata.
pub fn encoded_len(
    texture_set: &TextureSet,
    levels: &[[GridShape; 2]],
    precision: WeightPrecision,
    layers: &[LayerShape],
    metadata: &[(String, String)],
) -> u64 {
    let tset = 12
        + texture_set
            .sources
            .iter()
            .map(|s| string(&s.name) + 4)
            .sum::<u64>()
        + texture_set
            .channels
            .iter()
            .map(|c| string(&c.name) + 12)
            .sum::<u64>();
    let latn = 4
        + 28 * levels.len() as u64
        + levels
            .iter()
            .flatten()
            .map(GridShape::padded_len)
            .sum::<u64>();
    let mlpw = 4
        + 8 * layers.len() as u64
        + layers
            .iter()
            .map(|l| precision.layer_bytes(l.inputs, l.outputs, l.float_inputs))
            .sum::<u64>();
    let meta = if metadata.is_empty() {
        0
    } else {
        section(
            4 + metadata
                .iter()
                .map(|(k, v)| string(k) + string(v))
                .sum::<u64>(),
        )
    };
    let derived = texture_set.channels.len() - texture_set.network_channels();
    let derv = if derived == 0 {
        0
    } else {
        section(4 + 4 * derived as u64)
    };
    HEADER_LEN as u64 + section(tset) + section(latn) + section(mlpw) + derv + meta
}

/// The bytes a decoder keeps resident to decode on sample: every grid's codes (each padded
/// to 4 bytes, as `LATN` and a GPU buffer of 32-bit words hold them) and every layer's
/// weights and biases at `precision` ([`WeightPrecision::layer_bytes`]); no headers, names
/// or metadata.
pub fn resident_len(
    levels: &[[GridShape; 2]],
    precision: WeightPrecision,
    layers: &[LayerShape],
) -> u64 {
    let latents: u64 = levels.iter().flatten().map(GridShape::padded_len).sum();
    let weights: u64 = layers
        .iter()
        .map(|l| precision.layer_bytes(l.inputs, l.outputs, l.float_inputs))
        .sum();
    latents + weights
}

impl Material {
    /// [`encoded_len`] of this material's shapes: the length [`Material::to_bytes`] writes,
    /// without packing anything.
    pub fn encoded_len(&self) -> u64 {
        let (levels, layers) = self.shapes();
        encoded_len(
            &self.texture_set,
            &levels,
            self.network.precision,
            &layers,
            &self.metadata,
        )
    }

    /// [`resident_len`] of this material: the latents and weights decode on sample keeps
    /// in (GPU) memory, at the precision the file stores.
    pub fn resident_len(&self) -> u64 {
        let (levels, layers) = self.shapes();
        resident_len(&levels, self.network.precision, &layers)
    }

    /// The grid shapes of every level and the layer shapes of the network.
    fn shapes(&self) -> (Vec<[GridShape; 2]>, Vec<LayerShape>) {
        let levels: Vec<[GridShape; 2]> = self
            .latents
            .levels
            .iter()
            .map(|l| {
                [&l.g0, &l.g1].map(|g| GridShape {
                    width: g.width,
                    height: g.height,
                    channels: g.channels,
                    bits: g.bits,
                })
            })
            .collect();
        let layers: Vec<LayerShape> = self
            .network
            .layers
            .iter()
            .map(|l| LayerShape {
                inputs: l.inputs,
                outputs: l.outputs,
                float_inputs: l.int8.as_ref().map_or(0, |q| q.float_inputs),
            })
            .collect();
        (levels, layers)
    }
}
