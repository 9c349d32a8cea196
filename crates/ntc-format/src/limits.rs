//! Budgets that bound what a file from a stranger can make us allocate.

use crate::error::{Error, Result};

/// The largest width or height (of the texture set or of a latent grid) the format allows.
///
/// It keeps every coordinate computation of the decoder inside 32-bit unsigned integers on
/// the GPU (see `docs/FORMAT.md`, "Sampling").
pub const MAX_DIMENSION: u32 = 32768;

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
