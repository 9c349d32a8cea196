//! The C API of neural texture compression, for engines written in C or C++: open a `.ntc`
//! file from bytes under limits, describe it, decode a mip on the CPU with the scalar
//! reference decoder (`ntc-format`), get the three buffers a GPU decodes it from
//! (`ntc_wgpu::UploadData`), and the decode library in the engine's shading language
//! (`ntc_wgpu::shader_library_for`). The header is `include/ntc.h` (cbindgen); the calls in
//! order are in docs/RUNTIME.md, "In another engine".
//!
//! Every function returns an [`NtcStatus`]; on failure [`ntc_last_error`] says why. Nothing
//! panics across the boundary (a panic inside becomes [`NtcStatus::Internal`]), pointers
//! are checked for null and lengths before use. A material handle may be used from one
//! thread at a time; different handles from different threads.

mod codes;
mod error;
mod gpu;
mod material;

pub use codes::{NtcLang, NtcPrecision};
pub use error::{NtcStatus, ntc_last_error};
pub use gpu::{
    NtcBindings, NtcBytes, NtcUpload, ntc_bindings_default, ntc_material_shader,
    ntc_material_upload,
};
pub use material::{
    NtcChannelInfo, NtcInfo, NtcLimits, NtcMaterial, ntc_limits_default, ntc_material_channel,
    ntc_material_decode_mip, ntc_material_free, ntc_material_info, ntc_material_mip_size,
    ntc_material_open, ntc_semantic_name, ntc_version,
};

#[cfg(test)]
mod tests;
