//! The runtime's BC encoder: `block_compression`'s GPU compressor, made on first use and
//! shared by clones of the runtime, and the compressor's variant for each encoder preset.

use std::sync::{Arc, Mutex, MutexGuard};

use block_compression::{BC7Settings, CompressionVariant, GpuBlockCompressor};
use ntc_format::bc::BcEncoderPreset;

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

/// The `block_compression` variant transcode on load encodes `preset` with (the BC table's
/// choice, [`ntc_format::bc::BcTexturePlan::preset`]). The trainer's CPU baseline maps it the
/// same way; a test in `tests/` holds the two to each other.
pub fn encoder_variant(preset: BcEncoderPreset) -> CompressionVariant {
    match preset {
        BcEncoderPreset::Bc1 => CompressionVariant::BC1,
        BcEncoderPreset::Bc3 => CompressionVariant::BC3,
        BcEncoderPreset::Bc4 => CompressionVariant::BC4,
        BcEncoderPreset::Bc5 => CompressionVariant::BC5,
        BcEncoderPreset::Bc7OpaqueBasic => CompressionVariant::BC7(BC7Settings::opaque_basic()),
        BcEncoderPreset::Bc7AlphaBasic => CompressionVariant::BC7(BC7Settings::alpha_basic()),
    }
}
