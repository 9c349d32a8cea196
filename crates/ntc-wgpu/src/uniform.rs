//! The material uniform (`NtcMaterial` in `shaders/ntc_decode.wgsl`): the contract between
//! the uploader and the decode library, laid out here once; its size is what the library's
//! bind group layout asks of the binding.

use bytemuck::Zeroable as _;
use ntc_format::{Addressing, MAX_CHANNELS, MAX_GPU_LEVELS, Material};

/// Size in bytes of the material uniform (`NtcMaterial` in WGSL, [`MaterialUniform`]).
pub const MATERIAL_UNIFORM_SIZE: u64 = std::mem::size_of::<MaterialUniform>() as u64;

/// One feature level in the material uniform (`NtcLevel` in `shaders/ntc_decode.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct LevelUniform {
    /// G0: width, height, log2(bits), first u32 word in the latent buffer.
    pub g0: [u32; 4],
    /// G1: the same.
    pub g1: [u32; 4],
    /// First mip, last mip, 0, 0.
    pub mips: [u32; 4],
}

/// The material uniform (`NtcMaterial` in `shaders/ntc_decode.wgsl`): what differs between
/// materials of one [`NetworkShape`](crate::NetworkShape). A unit test compares every
/// member's offset and the size with what naga lays out for the WGSL struct.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct MaterialUniform {
    /// Width, height, mip count, addressing (0 wrap, 1 clamp).
    pub size: [u32; 4],
    /// Feature level count, channel count, network channel count (the first derived
    /// channel), 0.
    pub counts: [u32; 4],
    /// The feature level of mip `m` is `level_of_mip[m / 4][m % 4]`.
    pub level_of_mip: [[u32; 4]; 4],
    /// The feature levels (zero past the level count).
    pub levels: [LevelUniform; MAX_GPU_LEVELS],
    /// Scale, offset, derivation kind (0 for a network channel, 1 for a unit-normal z) and
    /// its input channels `x + 16 y` (as an f32) of each channel (zero past the channel
    /// count).
    pub mapping: [[f32; 4]; MAX_CHANNELS],
}

impl MaterialUniform {
    /// Lays out `material`, with each grid's first word in the latent buffer from
    /// `grid_words` (level 0's G0, G1, level 1's G0, ...).
    pub(crate) fn new(material: &Material, grid_words: &[u32]) -> Self {
        let t = &material.texture_set;
        let mut u = MaterialUniform::zeroed();
        u.size = [
            t.width,
            t.height,
            t.mip_count,
            u32::from(t.addressing == Addressing::Clamp),
        ];
        u.counts[0] = material.latents.levels.len() as u32;
        u.counts[1] = t.channels.len() as u32;
        u.counts[2] = t.network_channels() as u32;
        for (j, level) in material.latents.levels.iter().enumerate() {
            for m in level.first_mip..=level.last_mip {
                u.level_of_mip[m as usize / 4][m as usize % 4] = j as u32;
            }
            let grid = |g: &ntc_format::Grid, k: usize| {
                [
                    g.width,
                    g.height,
                    u32::from(g.bits).trailing_zeros(),
                    grid_words[2 * j + k],
                ]
            };
            u.levels[j] = LevelUniform {
                g0: grid(&level.g0, 0),
                g1: grid(&level.g1, 1),
                mips: [level.first_mip, level.last_mip, 0, 0],
            };
        }
        for (c, ch) in t.channels.iter().enumerate() {
            let (kind, inputs) = match ch.derived {
                Some(d) => {
                    let [x, y] = d.inputs();
                    (d.code(), u32::from(x) + 16 * u32::from(y))
                }
                None => (0, 0),
            };
            u.mapping[c] = [
                ch.mapping.scale,
                ch.mapping.offset,
                f32::from(kind),
                inputs as f32,
            ];
        }
        u
    }
}
