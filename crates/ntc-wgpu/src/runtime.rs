//! The runtime: one per `wgpu::Device`.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use ntc_format::Material;
use wgpu::util::DeviceExt as _;

use crate::error::{Error, Result, scoped};
use crate::material::{GpuMaterial, UploadData};
use crate::shader::{Precision, bind_group_layout_entries, binding};
use crate::uniform::MATERIAL_UNIFORM_SIZE;

type Pipelines = HashMap<String, (wgpu::ComputePipeline, wgpu::BindGroupLayout)>;
type PipelineCache = Arc<Mutex<Pipelines>>;

/// How to create a [`Runtime`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RuntimeOptions {
    /// The decoder's precision for float (f16, f32) materials; `None` picks
    /// [`Precision::F16`] where the device has [`wgpu::Features::SHADER_F16`] and
    /// [`Precision::F32`] otherwise. Int8 materials always decode at [`Precision::Int8`].
    pub precision: Option<Precision>,
}

/// Decodes `.ntc` materials on one `wgpu::Device` that the engine created and owns.
///
/// Cloning is cheap and shares the pipeline cache.
#[derive(Clone, Debug)]
pub struct Runtime {
    pub(crate) device: wgpu::Device,
    pub(crate) queue: wgpu::Queue,
    pub(crate) precision: Precision,
    pub(crate) layout: wgpu::BindGroupLayout,
    pub(crate) pipelines: PipelineCache,
    pub(crate) bc_encoder: crate::bc_encoder::BcEncoder,
}

/// The device limits the runtime itself needs (a material may need more storage).
fn check_limits(device: &wgpu::Device) -> Result<()> {
    let l = device.limits();
    let need = |limit: &'static str, what: &str, available: u32, required: u32| {
        if available < required {
            Err(Error::Limit {
                limit,
                what: what.to_string(),
                required: required.into(),
                available: available.into(),
            })
        } else {
            Ok(())
        }
    };
    need(
        "max_storage_buffers_per_shader_stage",
        "decoding (latents and weights)",
        l.max_storage_buffers_per_shader_stage,
        2,
    )?;
    need(
        "max_uniform_buffer_binding_size",
        "the material uniform",
        u32::try_from(l.max_uniform_buffer_binding_size).unwrap_or(u32::MAX),
        MATERIAL_UNIFORM_SIZE as u32,
    )?;
    need(
        "max_bind_groups",
        "the decode library next to an engine's group",
        l.max_bind_groups,
        2,
    )?;
    Ok(())
}

impl Runtime {
    /// A runtime for `device` and its `queue`.
    ///
    /// # Errors
    /// [`Error::MissingFeature`] if `options` asks for f16 and the device was created without
    /// [`wgpu::Features::SHADER_F16`]; [`Error::Limit`] if the device cannot bind the
    /// decoder's storage buffers (e.g. WebGL2-level limits).
    pub async fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        options: &RuntimeOptions,
    ) -> Result<Self> {
        let has_f16 = device.features().contains(wgpu::Features::SHADER_F16);
        let precision = match options.precision {
            Some(Precision::F16) if !has_f16 => {
                return Err(Error::MissingFeature {
                    feature: wgpu::Features::SHADER_F16,
                    needed_for: "Precision::F16",
                });
            }
            Some(Precision::Int8) => {
                return Err(Error::Unsupported(
                    "Precision::Int8 as a runtime's precision: it is the precision of int8 \
                     materials (chosen for them whatever the runtime's), not one a float \
                     material can be uploaded at"
                        .into(),
                ));
            }
            Some(p) => p,
            None if has_f16 => Precision::F16,
            None => Precision::F32,
        };
        check_limits(device)?;
        let layout = scoped(device, "creating the material bind group layout", || {
            device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("ntc material"),
                entries: &bind_group_layout_entries(),
            })
        })
        .await?;
        Ok(Runtime {
            device: device.clone(),
            queue: queue.clone(),
            precision,
            layout,
            pipelines: Arc::default(),
            bc_encoder: Default::default(),
        })
    }

    /// The device.
    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    /// The queue uploads and decode-on-load work are submitted to.
    pub fn queue(&self) -> &wgpu::Queue {
        &self.queue
    }

    /// The precision float materials are uploaded and decoded at (int8 materials decode at
    /// [`Precision::Int8`]).
    pub fn precision(&self) -> Precision {
        self.precision
    }

    /// The layout of every [`GpuMaterial::bind_group`]; put it in the engine's pipeline
    /// layout at the group index the library ([`GpuMaterial::shader_library`]) was
    /// generated for.
    pub fn bind_group_layout(&self) -> &wgpu::BindGroupLayout {
        &self.layout
    }

    /// Uploads `material` for decoding: latents at their stored bit depth, weights at the
    /// runtime's precision (an int8 material's at [`Precision::Int8`]). The copies are
    /// queued on the runtime's queue.
    ///
    /// # Errors
    /// [`Error::Unsupported`] for a network the GPU decoder does not run (see
    /// [`NetworkShape::of`]), [`Error::Limit`] if the latents exceed the device's storage
    /// buffer binding size, [`Error::Format`] if the material is invalid.
    pub async fn upload(&self, material: &Material) -> Result<GpuMaterial> {
        let data = UploadData::new(material, self.precision)?;
        for (what, bytes) in [
            ("the latent grids", data.latents.len() as u64 * 4),
            ("the network weights", data.weights.len() as u64),
        ] {
            self.check_storage_size(bytes, || format!("{what} of this material"))?;
        }
        let t = &material.texture_set;
        let device = &self.device;
        let (buffers, bind_group) = scoped(device, "uploading a material", || {
            let make = |label, contents: &[u8], usage| {
                device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some(label),
                    contents,
                    usage,
                })
            };
            let buffers = [
                make(
                    "ntc material uniform",
                    data.uniform_bytes(),
                    wgpu::BufferUsages::UNIFORM,
                ),
                make(
                    "ntc latents",
                    data.latent_bytes(),
                    wgpu::BufferUsages::STORAGE,
                ),
                make("ntc weights", &data.weights, wgpu::BufferUsages::STORAGE),
            ];
            let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("ntc material"),
                layout: &self.layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: binding::MATERIAL,
                        resource: buffers[0].as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: binding::LATENTS,
                        resource: buffers[1].as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: binding::WEIGHTS,
                        resource: buffers[2].as_entire_binding(),
                    },
                ],
            });
            (buffers, bind_group)
        })
        .await?;
        Ok(GpuMaterial {
            shape: data.shape,
            precision: data.precision,
            bind_group,
            buffers,
            width: t.width,
            height: t.height,
            mip_count: t.mip_count,
            channels: t.channels.clone(),
            sources: t.sources.clone(),
        })
    }

    /// `Error::Limit` if a storage buffer of `bytes` cannot be bound on this device.
    pub(crate) fn check_storage_size(
        &self,
        bytes: u64,
        what: impl FnOnce() -> String,
    ) -> Result<()> {
        let limits = self.device.limits();
        let available = limits
            .max_storage_buffer_binding_size
            .min(limits.max_buffer_size);
        if bytes > available {
            return Err(Error::Limit {
                limit: "max_storage_buffer_binding_size",
                what: what(),
                required: bytes,
                available,
            });
        }
        Ok(())
    }

    /// `Error::Limit` if a `w` x `h` texture exceeds the device's 2D texture size.
    pub(crate) fn check_texture_size(
        &self,
        w: u32,
        h: u32,
        what: impl FnOnce() -> String,
    ) -> Result<()> {
        let max_dim = self.device.limits().max_texture_dimension_2d;
        if w.max(h) > max_dim {
            return Err(Error::Limit {
                limit: "max_texture_dimension_2d",
                what: what(),
                required: w.max(h).into(),
                available: max_dim.into(),
            });
        }
        Ok(())
    }

    /// A float material decodes at the runtime's precision (an int8 one at its own).
    pub(crate) fn check_same_precision(&self, material: &GpuMaterial) -> Result<()> {
        if material.precision != Precision::Int8 && material.precision != self.precision {
            return Err(Error::InvalidArgument(format!(
                "material uploaded at {:?}, runtime decodes at {:?}",
                material.precision, self.precision
            )));
        }
        Ok(())
    }

    /// A compute pipeline for `source` (cached by source text), entry point `entry`, with the
    /// material's layout at group 0 and a layout of `pass_entries` at group 1.
    pub(crate) async fn compute_pipeline(
        &self,
        source: String,
        entry: &'static str,
        pass_entries: &[wgpu::BindGroupLayoutEntry],
    ) -> Result<(wgpu::ComputePipeline, wgpu::BindGroupLayout)> {
        let cached = self.lock_pipelines().get(&source).cloned();
        if let Some(p) = cached {
            return Ok(p);
        }
        let device = &self.device;
        let made = scoped(device, "compiling a decode kernel", || {
            let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(entry),
                source: wgpu::ShaderSource::Wgsl(source.as_str().into()),
            });
            let pass_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some(entry),
                entries: pass_entries,
            });
            let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(entry),
                bind_group_layouts: &[Some(&self.layout), Some(&pass_layout)],
                immediate_size: 0,
            });
            let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(&layout),
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            });
            (pipeline, pass_layout)
        })
        .await?;
        self.lock_pipelines().insert(source, made.clone());
        Ok(made)
    }

    fn lock_pipelines(&self) -> std::sync::MutexGuard<'_, Pipelines> {
        self.pipelines.lock().unwrap_or_else(|e| e.into_inner())
    }
}
