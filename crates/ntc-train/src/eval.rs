//! Quality figures by the project's definitions (`../shared/DESIGN.md`, "How we measure"):
//! PSNR = 10 log10(1 / MSE), MSE pooled over all channels and all mips down to 4x4 (both
//! sides at least 4 texels), values in [0, 1] as stored; per channel and per mip too.

use crate::load::{Mip, TextureSetData};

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
