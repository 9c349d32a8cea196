//! A material uploaded for decoding on the GPU.

use bytemuck::Zeroable as _;
use ntc_format::{Addressing, Channel, MAX_CHANNELS, MAX_GPU_LEVELS, Material};

use crate::error::{Error, Result};
use crate::shader::Precision;
use crate::shape::NetworkShape;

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
/// materials of one [`NetworkShape`]. A unit test compares every member's offset and the
/// size with what naga lays out for the WGSL struct.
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

/// Packs every grid at its stored bit depth, each starting on a u32 word: the latent
/// buffer's words and the first word of each grid.
pub(crate) fn pack_latents(material: &Material) -> Result<(Vec<u32>, Vec<u32>)> {
    let mut words = Vec::new();
    let mut starts = Vec::new();
    for (j, level) in material.latents.levels.iter().enumerate() {
        for (name, g) in [("G0", &level.g0), ("G1", &level.g1)] {
            // The shader indexes values with u32 arithmetic.
            if g.len() > u64::from(u32::MAX) {
                return Err(Error::Unsupported(format!(
                    "level {j} {name} holds {} values (at most 2^32 - 1)",
                    g.len()
                )));
            }
            starts.push(
                u32::try_from(words.len())
                    .map_err(|_| Error::Unsupported("latents over 16 GiB".into()))?,
            );
            let packed = g.packed();
            words.extend(packed.chunks(4).map(|b| {
                let mut q = [0u8; 4];
                q[..b.len()].copy_from_slice(b);
                u32::from_le_bytes(q)
            }));
        }
    }
    if words.is_empty() {
        words.push(0);
    }
    Ok((words, starts))
}

/// The weight buffer's values in `vec4` order (see [`NetworkShape`]'s placement), as f32.
pub(crate) fn weight_values(material: &Material, shape: &NetworkShape) -> Vec<f32> {
    let (placements, len) = shape.placements();
    let mut out = vec![0.0f32; 4 * len as usize];
    for (layer, p) in material.network.layers.iter().zip(&placements) {
        let n_in = layer.inputs as usize;
        let row_len = 4 * p.in4 as usize;
        for (o, row) in layer.weights.chunks_exact(n_in).enumerate() {
            let at = 4 * p.weights as usize + o * row_len;
            out[at..at + n_in].copy_from_slice(row);
        }
        let at = 4 * p.biases as usize;
        out[at..at + layer.biases.len()].copy_from_slice(&layer.biases);
    }
    out
}

/// Encodes weight values at a float `precision`, little-endian.
pub(crate) fn weight_bytes(values: &[f32], precision: Precision) -> Vec<u8> {
    match precision {
        Precision::F16 => values
            .iter()
            .flat_map(|&v| half::f16::from_f32(v).to_le_bytes())
            .collect(),
        Precision::F32 | Precision::Int8 => values.iter().flat_map(|v| v.to_le_bytes()).collect(),
    }
}

/// The weight buffer of an int8 material (`shaders/ntc_mlp_int8.wgsl`,
/// [`NetworkShape::int8_placements`]), as little-endian bytes.
pub(crate) fn int8_weight_bytes(material: &Material, shape: &NetworkShape) -> Vec<u8> {
    let (placements, len) = shape.int8_placements();
    let mut words = vec![0u32; 4 * len as usize];
    for (layer, p) in material.network.layers.iter().zip(&placements) {
        let Some(q) = &layer.int8 else { continue };
        let n_in = layer.inputs as usize;
        let f = q.float_inputs as usize;
        let n_int = n_in - f;
        let row_words = 4 * p.in16 as usize;
        let scales = 4 * p.scales as usize;
        let out4 = 4 * p.out4 as usize;
        let floats = scales + 3 * out4 + 4;
        for (o, row) in layer.weights.chunks_exact(n_in).enumerate() {
            let at = 4 * p.weights as usize + o * row_words;
            for (i, &w) in row[..n_int].iter().enumerate() {
                // Input 4k + j in byte j of word k; validation made every integer weight an
                // integer in -127..=127.
                words[at + i / 4] |= u32::from((w as i8) as u8) << (8 * (i % 4));
            }
            let row_sum: i32 = row[..n_int].iter().map(|&w| w as i32).sum();
            words[scales + o] = q.row_scales[o].to_bits();
            words[scales + out4 + o] = layer.biases[o].to_bits();
            words[scales + 2 * out4 + o] = (-q.input_offset * row_sum) as u32;
            // Float input j of outputs 4g..4g+4: vec4 g * f + j of the float region.
            for (j, w) in row[n_int..].iter().enumerate() {
                words[floats + 4 * ((o / 4) * f + j) + o % 4] = w.to_bits();
            }
        }
        words[scales + 3 * out4] = q.input_scale.to_bits();
        words[scales + 3 * out4 + 1] = q.input_offset as u32;
    }
    bytemuck::cast_slice(&words).to_vec()
}

/// A material resident on the GPU, compressed: its latents at their stored bit depth, its
/// weights, and the bind group that the decode library reads them through.
#[derive(Debug)]
pub struct GpuMaterial {
    pub(crate) shape: NetworkShape,
    pub(crate) precision: Precision,
    pub(crate) bind_group: wgpu::BindGroup,
    pub(crate) buffers: [wgpu::Buffer; 3],
    pub(crate) width: u32,
    pub(crate) height: u32,
    pub(crate) mip_count: u32,
    pub(crate) channels: Vec<Channel>,
    pub(crate) sources: Vec<ntc_format::SourceMap>,
}

impl GpuMaterial {
    /// The decode library, WGSL that an engine puts **at the start** of its own shader
    /// module (it may begin with `enable f16;`, which must precede every declaration): a
    /// generated prelude for this material's [`NetworkShape`] and precision (an `NtcFloat`
    /// alias, the shape as constants, three bindings at `@group(group)`) followed by
    /// `shaders/ntc_decode.wgsl`.
    ///
    /// Its bindings match [`crate::Runtime::bind_group_layout`] of the runtime that uploaded
    /// the material; set [`GpuMaterial::bind_group`] at index `group`. Materials of an equal
    /// shape uploaded by one runtime get the same source, so they can share pipelines.
    pub fn shader_library(&self, group: u32) -> String {
        crate::shader::library_source(&self.shape, group, self.precision)
    }

    /// The bind group to set at the index the decode library was generated for.
    pub fn bind_group(&self) -> &wgpu::BindGroup {
        &self.bind_group
    }

    /// The network shape: shaders generated for an equal shape decode this material.
    pub fn shape(&self) -> &NetworkShape {
        &self.shape
    }

    /// The precision its weights were uploaded at.
    pub fn precision(&self) -> Precision {
        self.precision
    }

    /// Mip 0's size in texels.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Mips in the chain.
    pub fn mip_count(&self) -> u32 {
        self.mip_count
    }

    /// Mip `mip`'s size in texels.
    pub fn mip_size(&self, mip: u32) -> (u32, u32) {
        ntc_format::mip_size(self.width, self.height, mip)
    }

    /// The channels, in decode order (channel `c` of `NtcTexel` is `channels()[c]`).
    pub fn channels(&self) -> &[Channel] {
        &self.channels
    }

    /// GPU memory the material occupies, in bytes: uniform, latents and weights.
    pub fn memory_bytes(&self) -> u64 {
        self.buffers.iter().map(wgpu::Buffer::size).sum()
    }

    /// The latent buffer's size in bytes (codes at their stored bit depth).
    pub fn latent_bytes(&self) -> u64 {
        self.buffers[1].size()
    }
}
