//! A material uploaded for decoding on the GPU.

use ntc_format::{Channel, Material};

use crate::error::{Error, Result};
use crate::shader::Precision;
use crate::shape::NetworkShape;
use crate::uniform::MaterialUniform;

/// What [`crate::Runtime::upload`] puts in GPU memory, on the CPU: the three buffers of the
/// decode library's bindings, for engines that upload them with another graphics API (the C
/// API, an engine's own Vulkan, Direct3D or Metal code). Layout: docs/RUNTIME.md.
#[derive(Clone, Debug)]
pub struct UploadData {
    /// The network shape the decode library must be generated for.
    pub shape: NetworkShape,
    /// The precision of the weights below (and of the library to generate).
    pub precision: Precision,
    /// The material uniform (`NtcMaterial`): sizes, feature levels, output mappings.
    pub uniform: MaterialUniform,
    /// The latent buffer (`ntc_latents`): every grid's codes at their stored bit depth.
    pub latents: Vec<u32>,
    /// The weight buffer (`ntc_weights`), little-endian, laid out for `precision`.
    pub weights: Vec<u8>,
}

impl UploadData {
    /// Lays `material` out for decoding at `preferred` precision ([`Precision::of`]).
    ///
    /// # Errors
    /// [`Error::Format`] if the material is invalid, [`Error::Unsupported`] for a network
    /// the GPU decoder does not run (see [`NetworkShape::of`]) or grids over 2^32 values.
    pub fn new(material: &Material, preferred: Precision) -> Result<Self> {
        // Materials built in memory have not been through the reader's validation.
        ntc_format::validate(material, &ntc_format::Limits::none())?;
        let shape = NetworkShape::of(material)?;
        let (latents, starts) = pack_latents(material)?;
        let precision = Precision::of(material, preferred);
        let weights = match precision {
            Precision::Int8 => int8_weight_bytes(material, &shape),
            p => weight_bytes(&weight_values(material, &shape), p),
        };
        Ok(UploadData {
            shape,
            precision,
            uniform: MaterialUniform::new(material, &starts),
            latents,
            weights,
        })
    }

    /// The material uniform's bytes (binding 0 of the library: `NtcMaterial`).
    pub fn uniform_bytes(&self) -> &[u8] {
        bytemuck::bytes_of(&self.uniform)
    }

    /// The latent buffer's bytes (binding 1: `ntc_latents`), little-endian words.
    pub fn latent_bytes(&self) -> &[u8] {
        bytemuck::cast_slice(&self.latents)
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
