//! The enums C passes as `uint32_t` (checked here, never transmuted: a C caller may pass
//! any value).

use ntc_wgpu::{Lang, Precision};

use crate::error::{Failure, NtcStatus};

/// Arithmetic of the decoding network.
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NtcPrecision {
    /// f32 weights and arithmetic: every GPU.
    F32 = 0,
    /// f16 weights and arithmetic (shader model 6.2 / `shaderFloat16` / Metal `half`).
    F16 = 1,
    /// The material's int8 weights, packed 8-bit dot products (int8 materials only; asked
    /// of a float material, F32).
    Int8 = 2,
}

impl NtcPrecision {
    pub(crate) fn of_weights(p: ntc_format::WeightPrecision) -> Self {
        match p {
            ntc_format::WeightPrecision::F16 => NtcPrecision::F16,
            ntc_format::WeightPrecision::Int8 => NtcPrecision::Int8,
            _ => NtcPrecision::F32,
        }
    }

    pub(crate) fn from_code(code: u32) -> Result<Precision, Failure> {
        match code {
            0 => Ok(Precision::F32),
            1 => Ok(Precision::F16),
            2 => Ok(Precision::Int8),
            other => Err(Failure::new(
                NtcStatus::InvalidArgument,
                format!("precision {other} is not an NtcPrecision (0 f32, 1 f16, 2 int8)"),
            )),
        }
    }

    pub(crate) fn code(p: Precision) -> u32 {
        match p {
            Precision::F32 => NtcPrecision::F32 as u32,
            Precision::F16 => NtcPrecision::F16 as u32,
            Precision::Int8 => NtcPrecision::Int8 as u32,
        }
    }
}

/// A shading language for `ntc_material_shader`.
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NtcLang {
    /// WGSL (wgpu, WebGPU).
    Wgsl = 0,
    /// HLSL (DXC; Slang).
    Hlsl = 1,
    /// GLSL 4.50 (at f16: f16 weights unpacked to f32 arithmetic).
    Glsl = 2,
    /// Metal Shading Language 2.1.
    Msl = 3,
    /// SPIR-V (the decode kernel only).
    Spirv = 4,
}

pub(crate) fn lang_from_code(code: u32) -> Result<Lang, Failure> {
    Ok(match code {
        0 => Lang::Wgsl,
        1 => Lang::Hlsl,
        2 => Lang::Glsl,
        3 => Lang::Msl,
        4 => Lang::SpirV,
        other => {
            return Err(Failure::new(
                NtcStatus::InvalidArgument,
                format!("language {other} is not an NtcLang (0 wgsl ... 4 spirv)"),
            ));
        }
    })
}
