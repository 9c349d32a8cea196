//! The runtime's BC encoder: `block_compression`'s GPU compressor, made on first use and
//! shared by clones of the runtime, and the compressor's variant for each BC format.

use std::sync::{Arc, Mutex, MutexGuard};

use block_compression::{BC7Settings, CompressionVariant, GpuBlockCompressor};
use ntc_format::bc::BcFormat;

/// The runtime's BC encoder, made on first use and shared by clones of the runtime.
#[derive(Clone, Default)]
pub(crate) struct BcEncoder(Arc<Mutex<Option<GpuBlockCompressor>>>);

impl std::fmt::Debug for BcEncoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BcEncoder")
            .field("ready", &self.is_ready())
            .finish()
    }
}

impl BcEncoder {
    /// Whether the compressor has been made.
    pub(crate) fn is_ready(&self) -> bool {
        self.0.lock().is_ok_and(|e| e.is_some())
    }

    /// The slot of the compressor (`None` until it is made).
    pub(crate) fn lock(&self) -> MutexGuard<'_, Option<GpuBlockCompressor>> {
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// The encoder's variant for `format` storing `components` channels.
pub(crate) fn variant(format: BcFormat, components: usize) -> CompressionVariant {
    match format {
        BcFormat::Bc1 => CompressionVariant::BC1,
        BcFormat::Bc3 => CompressionVariant::BC3,
        BcFormat::Bc4 => CompressionVariant::BC4,
        BcFormat::Bc5 => CompressionVariant::BC5,
        BcFormat::Bc7 if components == 4 => CompressionVariant::BC7(BC7Settings::alpha_basic()),
        BcFormat::Bc7 => CompressionVariant::BC7(BC7Settings::opaque_basic()),
    }
}
