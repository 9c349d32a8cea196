//! CPU decoding on the fast batched path: the trainer's forward pass on an FP32 kernel
//! ([`crate::Kernel::exact`]), which tests hold bit for bit to `ntc_format`'s reference
//! decoder, on all threads of the current rayon pool. The one entry point that `ntc
//! decompress`, `ntc eval`, the report and the pipeline's measurement decode with.

use ntc_format::Material;

use crate::model::Model;

/// Which mips [`decode`] decodes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mips {
    /// Mip 0 only.
    Base,
    /// Every mip.
    All,
}

/// What [`decode`] returns: the decoded mips, channel-interleaved, mip 0 first, and how
/// the decode went.
#[derive(Clone, Debug)]
pub struct Decoded {
    /// One vector per decoded mip (`width x height x channels` values).
    pub mips: Vec<Vec<f32>>,
    /// Its figures.
    pub stats: DecodeStats,
}

/// How a decode went: what `ntc decompress` reports.
#[derive(Clone, Copy, Debug)]
pub struct DecodeStats {
    /// Texels decoded (every channel of each).
    pub texels: u64,
    /// Mips decoded.
    pub mips: u32,
    /// Wall time.
    pub seconds: f64,
    /// The kernel that ran.
    pub kernel: crate::Kernel,
    /// Threads of the pool it ran on.
    pub threads: usize,
}

/// Decodes mip 0, or every mip, of `material`.
pub fn decode(material: &Material, mips: Mips) -> Decoded {
    let model = Model::from_material(material);
    let count = match mips {
        Mips::Base => 1,
        Mips::All => model.mip_count,
    };
    let start = std::time::Instant::now();
    let decoded = (0..count).map(|m| model.decode_mip(m)).collect();
    let seconds = start.elapsed().as_secs_f64();
    let texels = (0..count)
        .map(|m| {
            let (w, h) = model.mip_size(m);
            u64::from(w) * u64::from(h)
        })
        .sum();
    Decoded {
        mips: decoded,
        stats: DecodeStats {
            texels,
            mips: count,
            seconds,
            kernel: model.kernel(),
            threads: rayon::current_num_threads(),
        },
    }
}
