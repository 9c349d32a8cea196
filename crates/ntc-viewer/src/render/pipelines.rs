//! Shader assembly and the viewer's pipelines: one shader module per material (the decode
//! library, `shaders/viewer_scene.wgsl`, `shaders/viewer.wgsl` and the textures' prelude),
//! a frame pipeline per filter made on first use (the filter is the `VIEWER_FILTER`
//! override constant), and the resolve pipeline.

use std::collections::HashMap;

use ntc_wgpu::{BcMaterial, DecodedMaterial, GpuMaterial, wgpu};

use super::loaded::LoadedMaterial;
use super::targets::{ACCUMULATION, OUTPUT};
use super::textures::textures_wgsl;
use crate::scene::{Filter, SCENE_UNIFORM_SIZE};

/// The scene uniform's WGSL (`Scene`, group 0 binding 0).
pub const SCENE_WGSL: &str = include_str!("../../../../shaders/viewer_scene.wgsl");
const VIEWER_WGSL: &str = include_str!("../../../../shaders/viewer.wgsl");

/// The viewer's complete WGSL for a material (with its BC textures if it was transcoded):
/// every filter, chosen per pipeline by the `VIEWER_FILTER` override.
pub fn shader_source(
    gpu: &GpuMaterial,
    decoded: &DecodedMaterial,
    bc: Option<&BcMaterial>,
) -> String {
    gpu.shader_library(1) + SCENE_WGSL + VIEWER_WGSL + &textures_wgsl(decoded, bc)
}

/// `VIEWER_FILTER`'s value for `filter` (the `FILTER_*` constants in `viewer.wgsl`).
fn filter_id(filter: Filter) -> u32 {
    match filter {
        Filter::Nearest => 0,
        Filter::Stochastic => 1,
        Filter::Gaussian => 2,
        Filter::Trilinear => 3,
        Filter::Textures => 4,
        Filter::Transcoded => 5,
    }
}

/// The layouts that do not depend on the material, and the pipelines of the loaded one.
#[derive(Debug)]
pub(super) struct Pipelines {
    pub(super) scene_layout: wgpu::BindGroupLayout,
    pub(super) resolve_layout: wgpu::BindGroupLayout,
    module: Option<wgpu::ShaderModule>,
    frame: HashMap<Filter, wgpu::RenderPipeline>,
    resolve: Option<wgpu::RenderPipeline>,
}

impl Pipelines {
    pub(super) fn new(device: &wgpu::Device) -> Self {
        let uniform = |binding| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: wgpu::BufferSize::new(SCENE_UNIFORM_SIZE),
            },
            count: None,
        };
        let scene_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("viewer scene"),
            entries: &[uniform(0)],
        });
        let resolve_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("viewer resolve"),
            entries: &[
                uniform(0),
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: false },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
            ],
        });
        Pipelines {
            scene_layout,
            resolve_layout,
            module: None,
            frame: HashMap::new(),
            resolve: None,
        }
    }

    /// Forgets the previous material's module and pipelines.
    pub(super) fn clear(&mut self) {
        self.module = None;
        self.frame.clear();
        self.resolve = None;
    }

    /// The material's module, made (not per frame) when a pipeline first needs it.
    fn module(&mut self, device: &wgpu::Device, loaded: &LoadedMaterial) -> wgpu::ShaderModule {
        self.module
            .get_or_insert_with(|| {
                let source = shader_source(&loaded.gpu, &loaded.decoded, loaded.bc.as_ref());
                device.create_shader_module(wgpu::ShaderModuleDescriptor {
                    label: Some("viewer"),
                    source: wgpu::ShaderSource::Wgsl(source.into()),
                })
            })
            .clone()
    }

    /// The frame pipeline for `filter`: the scene at group 0, the material at group 1, its
    /// textures at group 2, blended into the accumulation target with the blend constant.
    pub(super) fn frame(
        &mut self,
        device: &wgpu::Device,
        material_layout: &wgpu::BindGroupLayout,
        loaded: &LoadedMaterial,
        filter: Filter,
    ) -> wgpu::RenderPipeline {
        if let Some(p) = self.frame.get(&filter) {
            return p.clone();
        }
        let module = self.module(device, loaded);
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("viewer"),
            bind_group_layouts: &[
                Some(&self.scene_layout),
                Some(material_layout),
                Some(&loaded.textures.layout),
            ],
            immediate_size: 0,
        });
        let blend = wgpu::BlendComponent {
            src_factor: wgpu::BlendFactor::Constant,
            dst_factor: wgpu::BlendFactor::OneMinusConstant,
            operation: wgpu::BlendOperation::Add,
        };
        let constants = [("VIEWER_FILTER", f64::from(filter_id(filter)))];
        let options = wgpu::PipelineCompilationOptions {
            constants: &constants,
            ..Default::default()
        };
        let p = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("viewer"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_main"),
                compilation_options: options.clone(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: None,
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_main"),
                compilation_options: options,
                targets: &[Some(wgpu::ColorTargetState {
                    format: ACCUMULATION,
                    blend: Some(wgpu::BlendState {
                        color: blend,
                        alpha: blend,
                    }),
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        });
        self.frame.insert(filter, p.clone());
        p
    }

    /// The resolve pipeline (its entry points live in the same module).
    pub(super) fn resolve(
        &mut self,
        device: &wgpu::Device,
        loaded: &LoadedMaterial,
    ) -> wgpu::RenderPipeline {
        if let Some(p) = &self.resolve {
            return p.clone();
        }
        let module = self.module(device, loaded);
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("viewer resolve"),
            bind_group_layouts: &[Some(&self.resolve_layout)],
            immediate_size: 0,
        });
        let p = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("viewer resolve"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_fullscreen"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: None,
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_resolve"),
                compilation_options: Default::default(),
                targets: &[Some(OUTPUT.into())],
            }),
            multiview_mask: None,
            cache: None,
        });
        self.resolve = Some(p.clone());
        p
    }
}
