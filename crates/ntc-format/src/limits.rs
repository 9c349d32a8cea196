//! Budgets that bound what a file from a stranger can make us allocate.

use crate::error::{Error, Result};
use crate::model::Material;

/// The largest width or height (of the texture set or of a latent grid) the format allows.
///
/// It keeps every coordinate computation of the decoder inside 32-bit unsigned integers on
/// the GPU (see `docs/FORMAT.md` §6.2).
pub const MAX_DIMENSION: u32 = 32768;

/// Most network layers the GPU decoder (`ntc-wgpu`) runs. The format allows as many
/// ([`crate::MAX_LAYERS`]).
pub const MAX_GPU_LAYERS: usize = 8;

/// Widest layer (inputs or outputs) the GPU decoder runs: its activations live in
/// registers. The format allows up to [`crate::MAX_LAYER_WIDTH`].
pub const MAX_GPU_LAYER_WIDTH: u32 = 256;

/// Most feature levels the GPU decoder runs (16 mips cover 32768 texels). The format
/// allows as many ([`crate::MAX_LEVELS`]).
pub const MAX_GPU_LEVELS: usize = 16;

/// Checks a valid `material` against the GPU decoder's limits ([`MAX_GPU_LAYERS`],
/// [`MAX_GPU_LAYER_WIDTH`], [`MAX_GPU_LEVELS`]): a material that passes runs on
/// `ntc-wgpu`.
///
/// # Errors
/// [`Error::LimitExceeded`] naming the first limit exceeded.
pub fn check_gpu_limits(material: &Material) -> Result<()> {
    let exceeded = |what: String, requested: u64, limit: u64| {
        Err(Error::LimitExceeded {
            what,
            requested,
            limit,
        })
    };
    let levels = material.latents.levels.len();
    if levels > MAX_GPU_LEVELS {
        return exceeded(
            "feature levels on the GPU".into(),
            levels as u64,
            MAX_GPU_LEVELS as u64,
        );
    }
    let layers = &material.network.layers;
    if layers.len() > MAX_GPU_LAYERS {
        return exceeded(
            "network layers on the GPU".into(),
            layers.len() as u64,
            MAX_GPU_LAYERS as u64,
        );
    }
    for (i, l) in layers.iter().enumerate() {
        let width = l.inputs.max(l.outputs);
        if width > MAX_GPU_LAYER_WIDTH {
            return exceeded(
                format!("layer {i} ({}x{}) on the GPU", l.inputs, l.outputs),
                width.into(),
                MAX_GPU_LAYER_WIDTH.into(),
            );
        }
    }
    Ok(())
}

/// Resource limits for reading and decoding.
///
/// The reader checks every length against the bytes present *and* against these limits
/// before it allocates, so a hostile file cannot make it allocate more than
/// [`Limits::max_alloc`] bytes in total, whatever it declares.
///
/// ```
/// use ntc_format::Limits;
/// let small = Limits { max_alloc: 16 << 20, ..Limits::default() };
/// assert!(small.max_alloc < Limits::default().max_alloc);
/// ```
///
/// Build one with struct-update syntax (`..Limits::default()`), so that later fields take
/// their defaults.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limits {
    /// Total bytes the reader may allocate for one material (unpacked latents, weights,
    /// strings), and the most one decode call may allocate for its output. Default 1 GiB.
    pub max_alloc: u64,
    /// Largest accepted width or height, of the texture set and of each grid. Default and
    /// maximum: [`MAX_DIMENSION`].
    pub max_dimension: u32,
    /// Largest file [`crate::Material::read_from_path`] will read. Default 1 GiB.
    pub max_file_size: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_alloc: 1 << 30,
            max_dimension: MAX_DIMENSION,
            max_file_size: 1 << 30,
        }
    }
}

impl Limits {
    /// No limit beyond what the format itself allows. Use only for data you produced.
    pub fn none() -> Self {
        Limits {
            max_alloc: u64::MAX,
            max_dimension: MAX_DIMENSION,
            max_file_size: u64::MAX,
        }
    }
}

/// Running total of allocations made while reading one material.
#[derive(Debug)]
pub(crate) struct Budget {
    left: u64,
    limit: u64,
}

impl Budget {
    pub(crate) fn new(limits: &Limits) -> Self {
        Budget {
            left: limits.max_alloc,
            limit: limits.max_alloc,
        }
    }

    /// Reserves `count` elements of `elem_size` bytes, or fails naming `what`.
    pub(crate) fn take(&mut self, what: &str, count: u64, elem_size: u64) -> Result<usize> {
        let bytes = count.saturating_mul(elem_size);
        if bytes > self.left {
            return Err(Error::LimitExceeded {
                what: what.to_string(),
                requested: bytes,
                limit: self.limit,
            });
        }
        self.left -= bytes;
        usize::try_from(count).map_err(|_| Error::LimitExceeded {
            what: what.to_string(),
            requested: bytes,
            limit: usize::MAX as u64,
        })
    }
}
