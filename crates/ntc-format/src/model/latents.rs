//! The latent grids: feature levels of two quantized grids each, and the quantization of
//! their values.

/// The latent representation: feature levels in a named layout.
#[derive(Clone, Debug, PartialEq)]
pub struct Latents {
    /// The layout, named by a value in the file so that later layouts are new values.
    pub layout: LatentLayout,
    /// The feature levels, finest first, together covering mips `0..mip_count` in order.
    pub levels: Vec<FeatureLevel>,
}

/// The arrangement of the latent grids.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum LatentLayout {
    /// Code 1: feature levels of two grids each, G0 (four nearest cells concatenated) and G1
    /// (bilinear), as in Vaidyanathan et al. 2023.
    TwoGridPyramid,
}

impl LatentLayout {
    pub(crate) fn code(self) -> u8 {
        match self {
            LatentLayout::TwoGridPyramid => 1,
        }
    }
}

/// One feature level: two grids and the mips they predict.
#[derive(Clone, Debug, PartialEq)]
pub struct FeatureLevel {
    /// First mip this level predicts.
    pub first_mip: u32,
    /// Last mip this level predicts (inclusive).
    pub last_mip: u32,
    /// The high-resolution grid G0 (learned interpolation).
    pub g0: Grid,
    /// The low-resolution grid G1 (bilinear interpolation).
    pub g1: Grid,
}

/// A grid of quantized feature vectors.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    /// Cells across, `1..=32768`.
    pub width: u32,
    /// Cells down, `1..=32768`.
    pub height: u32,
    /// Feature channels per cell, `1..=64`.
    pub channels: u32,
    /// Bits per value: 1, 2, 4 or 8.
    pub bits: u8,
    /// One code in `0..2^bits` per value, cell-major: index `(y * width + x) * channels + c`.
    pub codes: Vec<u8>,
}

impl Grid {
    /// Number of values, `width * height * channels` (exact for every grid within the
    /// format's limits).
    pub fn len(&self) -> u64 {
        u64::from(self.width) * u64::from(self.height) * u64::from(self.channels)
    }

    /// True if the grid holds no values (never the case in a valid material).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The feature value of `code` at this grid's bit depth (see [`dequantize`]).
    #[inline]
    pub fn value(&self, code: u8) -> f32 {
        dequantize(code, self.bits)
    }

    /// Packs the codes `bits` at a time, least significant bits first, as stored in the file.
    pub fn packed(&self) -> Vec<u8> {
        let bits = usize::from(self.bits.clamp(1, 8));
        let per_byte = 8 / bits;
        let mask = ((1u16 << bits) - 1) as u8;
        let mut out = vec![0u8; self.codes.len().div_ceil(per_byte)];
        for (i, &code) in self.codes.iter().enumerate() {
            out[i / per_byte] |= (code & mask) << ((i % per_byte) * bits);
        }
        out
    }
}

/// The feature value of quantized `code` at `bits` bits per value.
///
/// With `N = 2^bits` levels and step `Q = 1/N`, code `c` in `0..N` stands for
/// `k = c - (N/2 - 1)` and the value `k * Q`; the representable range is
/// `[-(N/2 - 1) Q, N/2 Q]` and zero is exact (code `N/2 - 1`).
///
/// ```
/// use ntc_format::dequantize;
/// assert_eq!(dequantize(1, 2), 0.0);   // 2 bits: codes 0..4 are -1/4, 0, 1/4, 2/4
/// assert_eq!(dequantize(3, 2), 0.5);
/// assert_eq!(dequantize(0, 4), -7.0 / 16.0);
/// ```
#[inline]
pub fn dequantize(code: u8, bits: u8) -> f32 {
    let n = 1u32 << bits;
    let k = i32::from(code) - (n / 2) as i32 + 1;
    k as f32 / n as f32
}

/// The code nearest to `value` at `bits` bits per value, clamped to the representable range:
/// `clamp(round(value * N), -(N/2 - 1), N/2) + N/2 - 1`, ties away from zero.
///
/// ```
/// use ntc_format::{dequantize, quantize};
/// assert_eq!(dequantize(quantize(0.3, 2), 2), 0.25);
/// assert_eq!(dequantize(quantize(9.0, 2), 2), 0.5);
/// ```
#[inline]
pub fn quantize(value: f32, bits: u8) -> u8 {
    let n = (1u32 << bits) as f32;
    let k = (value * n).round().clamp(-(n / 2.0 - 1.0), n / 2.0);
    (k + n / 2.0 - 1.0) as u8
}
