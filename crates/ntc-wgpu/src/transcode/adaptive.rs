//! [`BcProfile::HighAdaptive`]'s choice for each three-channel normal map: BC7, or BC5 (x,
//! y) + BC4 (z). Mip 0 of each such map is encoded both ways ([`split_alternative`]) in a
//! trial submission of its own, both errors are measured on the GPU
//! (`shaders/ntc_bc_error.wgsl`, an [`ErrorPass`]) and read back (8 bytes per 8x8 texels),
//! and [`prefer_split`] decides.

use ntc_format::bc::{BcChannel, BcProfile, BcTexturePlan, prefer_split, split_alternative};

use super::textures::BcTexture;
use crate::error::{Result, scoped};
use crate::material::GpuMaterial;
use crate::pass::{PASS_WGSL, PassUniform, PassUniforms, WORKGROUP, pass_uniform_entry};
use crate::readback::read_buffer;
use crate::runtime::Runtime;

pub(crate) const ERROR_WGSL: &str = include_str!("../../../../shaders/ntc_bc_error.wgsl");

/// Per normal map of a trial, the summed squared errors of its BC7 encode and of its
/// BC5 + BC4 encode (in 8-bit steps, over mip 0's texels and three components).
type Totals = Vec<[u64; 2]>;

impl Runtime {
    /// [`BcProfile::HighAdaptive`]'s choice: mip 0 of each three-channel normal map of
    /// `plan` encoded both ways ([`split_alternative`]) in a submission of its own, both
    /// errors measured on the GPU (`shaders/ntc_bc_error.wgsl`) and read back (8 bytes per
    /// 8x8 texels), and the BC7 texture replaced by the pair where [`prefer_split`] says
    /// so. The trial's textures are dropped; the caller encodes the chosen layout.
    pub(super) async fn choose_splits(
        &self,
        material: &GpuMaterial,
        plan: Vec<BcTexturePlan>,
        channels: &[BcChannel],
        per_pass: usize,
    ) -> Result<Vec<BcTexturePlan>> {
        let splits: Vec<Option<[BcTexturePlan; 2]>> = plan
            .iter()
            .map(|t| split_alternative(BcProfile::HighAdaptive, t, channels))
            .collect();
        // Per normal map: its BC7 texture, then the pair.
        let trial: Vec<BcTexturePlan> = plan
            .iter()
            .zip(&splits)
            .filter_map(|(t, s)| s.as_ref().map(|[xy, z]| [t.clone(), xy.clone(), z.clone()]))
            .flatten()
            .collect();
        if trial.is_empty() {
            return Ok(plan);
        }
        let totals = self.measure_trial(material, &trial, per_pass).await?;
        let (w, h) = material.size();
        let values = u64::from(w) * u64::from(h) * 3;
        let mut measured = totals.into_iter();
        let mut chosen = Vec::with_capacity(plan.len() + trial.len() / 3);
        for (texture, split) in plan.into_iter().zip(splits) {
            match split {
                None => chosen.push(texture),
                Some(pair) => {
                    let [bc7, pair_error] = measured.next().expect("one measure per normal map");
                    if prefer_split(bc7, pair_error, values) {
                        chosen.extend(pair);
                    } else {
                        chosen.push(texture);
                    }
                }
            }
        }
        Ok(chosen)
    }

    /// Encodes mip 0 of `trial` (per normal map, its BC7 texture and then the pair), measures
    /// the errors and waits for them.
    async fn measure_trial(
        &self,
        material: &GpuMaterial,
        trial: &[BcTexturePlan],
        per_pass: usize,
    ) -> Result<Totals> {
        let device = &self.device;
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("ntc bc-high-adaptive trial"),
        });
        let (textures, sources) = self
            .record_bc(&mut encoder, material, trial, 1, per_pass)
            .await?;
        let pass = self.error_pass(material, &textures, &sources).await?;
        pass.record(&mut encoder, material);
        self.queue.submit([encoder.finish()]);
        let bytes = read_buffer(device, &pass.readback).await?;
        Ok(pass.totals(bytemuck::cast_slice(&bytes)))
    }

    /// The error pass over a trial's `textures` and the `sources` their encoder read.
    async fn error_pass(
        &self,
        material: &GpuMaterial,
        textures: &[BcTexture],
        sources: &[Vec<wgpu::TextureView>],
    ) -> Result<ErrorPass> {
        let device = &self.device;
        let (w, h) = material.size();
        let groups = (w.div_ceil(WORKGROUP), h.div_ceil(WORKGROUP));
        let sums_bytes = u64::from(groups.0) * u64::from(groups.1) * 8;
        let maps = textures.len() / 3;
        let source = [PASS_WGSL, ERROR_WGSL].concat();
        let (pipeline, pass_layout) = self
            .compute_pipeline(source, "ntc_bc_error", &error_layout())
            .await?;
        let uniforms = PassUniforms::new(device, 1, |_| PassUniform {
            mip: 0,
            p0: w,
            p1: h,
            p2: groups.0,
        });
        let (sums, readback, binds) = scoped(device, "measuring bc-high-adaptive's choice", || {
            let sums: Vec<wgpu::Buffer> = (0..maps)
                .map(|_| {
                    device.create_buffer(&wgpu::BufferDescriptor {
                        label: Some("ntc BC error sums"),
                        size: sums_bytes,
                        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
                        mapped_at_creation: false,
                    })
                })
                .collect();
            let readback = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("ntc BC error readback"),
                size: sums_bytes * maps as u64,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let binds: Vec<wgpu::BindGroup> = (0..maps)
                .map(|n| {
                    let view = |binding, view| wgpu::BindGroupEntry {
                        binding,
                        resource: wgpu::BindingResource::TextureView(view),
                    };
                    device.create_bind_group(&wgpu::BindGroupDescriptor {
                        label: Some("ntc BC error pass"),
                        layout: &pass_layout,
                        entries: &[
                            uniforms.binding(0),
                            view(1, &sources[3 * n][0]),
                            view(2, &textures[3 * n].view),
                            view(3, &textures[3 * n + 1].view),
                            view(4, &textures[3 * n + 2].view),
                            wgpu::BindGroupEntry {
                                binding: 5,
                                resource: sums[n].as_entire_binding(),
                            },
                        ],
                    })
                })
                .collect();
            (sums, readback, binds)
        })
        .await?;
        Ok(ErrorPass {
            pipeline,
            groups,
            sums_bytes,
            sums,
            readback,
            binds,
        })
    }
}

/// The error pass's group 1: the pass uniform, the source the encoder read, the BC7, BC5
/// and BC4 textures, and the sums.
fn error_layout() -> Vec<wgpu::BindGroupLayoutEntry> {
    let mut entries = vec![pass_uniform_entry()];
    for binding in 1..=4 {
        entries.push(wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Texture {
                sample_type: wgpu::TextureSampleType::Float { filterable: true },
                view_dimension: wgpu::TextureViewDimension::D2,
                multisampled: false,
            },
            count: None,
        });
    }
    entries.push(wgpu::BindGroupLayoutEntry {
        binding: 5,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only: false },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    });
    entries
}

/// One trial's error pass: a dispatch per normal map over mip 0, each workgroup writing
/// the pair of sums of its texels into the map's buffer, all copied into one readback.
struct ErrorPass {
    pipeline: wgpu::ComputePipeline,
    /// Workgroups along x and y.
    groups: (u32, u32),
    /// Bytes of one map's sums: 8 per workgroup.
    sums_bytes: u64,
    sums: Vec<wgpu::Buffer>,
    readback: wgpu::Buffer,
    binds: Vec<wgpu::BindGroup>,
}

impl ErrorPass {
    /// Records the pass and the copies into the readback buffer.
    fn record(&self, encoder: &mut wgpu::CommandEncoder, material: &GpuMaterial) {
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("ntc BC error"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, material.bind_group(), &[]);
            for group in &self.binds {
                pass.set_bind_group(1, group, &[]);
                pass.dispatch_workgroups(self.groups.0, self.groups.1, 1);
            }
        }
        for (n, buffer) in self.sums.iter().enumerate() {
            encoder.copy_buffer_to_buffer(
                buffer,
                0,
                &self.readback,
                self.sums_bytes * n as u64,
                self.sums_bytes,
            );
        }
    }

    /// Each map's two totals from the readback's `words`.
    fn totals(&self, words: &[u32]) -> Totals {
        words
            .chunks_exact((self.sums_bytes / 4) as usize)
            .map(|sums| {
                let total =
                    |k: usize| -> u64 { sums.chunks_exact(2).map(|s| u64::from(s[k])).sum() };
                [total(0), total(1)]
            })
            .collect()
    }
}
