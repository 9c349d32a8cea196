//! The viewer's renderer: a GGX-lit quad decoded per pixel with `ntc-wgpu`, accumulated
//! over frames while nothing changes, resolved (tone mapped) into an RGBA8 image. Used by the
//! window and by the headless `--screenshot` mode alike.
//!
//! `loaded` uploads, decodes and binds a material, `pipelines` assembles the shader and makes
//! the pipelines, `targets` holds the accumulation and output textures, `textures` binds the
//! material's ordinary textures, `timer` measures the frame pass; this file records the
//! frames.

mod loaded;
mod pipelines;
mod targets;
pub(crate) mod textures;
mod timer;

use anyhow::{Context as _, Result};
#[cfg(not(target_arch = "wasm32"))]
use ntc_wgpu::format::{Material, bc::BcProfile};
use ntc_wgpu::{Runtime, wgpu};

pub use loaded::{LoadedMaterial, Prepared, prepare};
pub use pipelines::{SCENE_WGSL, shader_source};
pub use targets::OUTPUT;

use self::pipelines::Pipelines;
use self::targets::Targets;
use self::timer::GpuTimer;
use crate::reference::Reference;
use crate::scene::{SCENE_UNIFORM_SIZE, Scene, SceneUniform, View};

/// Renders one material at one size.
#[derive(Debug)]
pub struct Renderer {
    runtime: Runtime,
    queue: wgpu::Queue,
    pipelines: Pipelines,
    scene_buffer: wgpu::Buffer,
    targets: Option<Targets>,
    /// Frames accumulated into the current picture.
    pub frames: u32,
    last_scene: Option<Scene>,
    /// Number of frames rendered in all (the noise seed).
    frame_counter: u32,
    timer: Option<GpuTimer>,
}

impl Renderer {
    /// A renderer on `runtime`'s device.
    pub fn new(runtime: &Runtime, queue: &wgpu::Queue) -> Self {
        let device = runtime.device();
        let scene_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("viewer scene"),
            size: SCENE_UNIFORM_SIZE,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Renderer {
            runtime: runtime.clone(),
            queue: queue.clone(),
            pipelines: Pipelines::new(device),
            scene_buffer,
            targets: None,
            frames: 0,
            last_scene: None,
            frame_counter: 0,
            timer: GpuTimer::new(device, queue),
        }
    }

    /// GPU time of the last measured frame pass in milliseconds (timestamp queries), if the
    /// device has `TIMESTAMP_QUERY`.
    pub fn gpu_frame_ms(&self) -> Option<f32> {
        self.timer.as_ref().and_then(GpuTimer::last_ms)
    }

    /// Picks up finished timestamp readbacks (non-blocking; `render` does it too).
    pub fn poll_timing(&mut self) {
        if let Some(t) = &mut self.timer {
            t.collect(self.runtime.device());
        }
    }

    /// Call after submitting the encoder given to [`Renderer::render`]: starts reading the
    /// frame's timestamps back (they are picked up, without blocking, on a later frame).
    pub fn after_submit(&mut self) {
        if let Some(t) = &mut self.timer {
            t.after_submit();
        }
    }

    /// The runtime.
    pub fn runtime(&self) -> &Runtime {
        &self.runtime
    }

    /// Uploads and decodes `material`, transcodes it to `bc` if given, and loads
    /// `reference` textures if given. Blocks on the runtime's async calls: native programs
    /// (the window, `--screenshot`) use it; the web page awaits [`prepare`] and hands the
    /// result to [`Renderer::finish_load`].
    ///
    /// # Errors
    /// What the runtime refuses, and unreadable or mismatched reference images.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn load(
        &mut self,
        material: Material,
        file_bytes: u64,
        reference: Option<&std::path::Path>,
        bc: Option<BcProfile>,
    ) -> Result<LoadedMaterial> {
        let prepared = pollster::block_on(prepare(self.runtime.clone(), material, bc))?;
        let reference = match reference {
            Some(dir) => Some(
                Reference::load(&self.runtime, prepared.material(), prepared.decoded(), dir)
                    .with_context(|| format!("reference textures in {}", dir.display()))?,
            ),
            None => None,
        };
        Ok(self.finish_load(prepared, file_bytes, reference))
    }

    /// Makes a material that [`prepare`] uploaded and decoded ready to draw, with the
    /// `reference` textures if any.
    pub fn finish_load(
        &mut self,
        prepared: Prepared,
        file_bytes: u64,
        reference: Option<Reference>,
    ) -> LoadedMaterial {
        let loaded = LoadedMaterial::new(self.runtime.device(), prepared, file_bytes, reference);
        self.pipelines.clear();
        self.last_scene = None;
        loaded
    }

    fn ensure_size(&mut self, size: (u32, u32)) {
        if self.targets.as_ref().is_some_and(|t| t.size == size) {
            return;
        }
        self.targets = Some(Targets::new(self.runtime.device(), size));
        self.last_scene = None;
    }

    /// The resolved image (`OUTPUT` format, viewable as `Rgba8UnormSrgb`).
    pub fn output(&self) -> Option<&wgpu::Texture> {
        self.targets.as_ref().map(|t| &t.output)
    }

    /// Renders one more frame of `scene` at `size` into `encoder`: restarts accumulation
    /// when the scene or size changed (or `accumulate` is off), then resolves into the
    /// output texture. Returns the number of frames in the picture.
    pub fn render(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        loaded: &LoadedMaterial,
        scene: &Scene,
        size: (u32, u32),
        accumulate: bool,
    ) -> u32 {
        let size = (size.0.max(1), size.1.max(1));
        self.ensure_size(size);
        if !accumulate || self.last_scene.as_ref() != Some(scene) {
            self.frames = 0;
        }
        self.last_scene = Some(*scene);
        // Only the stochastic filters change from frame to frame; the others converge in one.
        if self.frames > 0 && !scene.filter.is_stochastic() && scene.view != View::Mip {
            return self.frames;
        }
        let uniform = SceneUniform::new(scene, &loaded.map, size, self.frame_counter);
        self.frame_counter = self.frame_counter.wrapping_add(1);
        self.queue
            .write_buffer(&self.scene_buffer, 0, bytemuck::bytes_of(&uniform));
        let device = self.runtime.device().clone();
        let pipeline = self.pipelines.frame(
            &device,
            self.runtime.bind_group_layout(),
            loaded,
            scene.filter,
        );
        let resolve = self.pipelines.resolve(&device, loaded);
        let scene_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("viewer scene"),
            layout: &self.pipelines.scene_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: self.scene_buffer.as_entire_binding(),
            }],
        });
        let targets = self.targets.as_ref().expect("sized");
        let accumulation = targets.accumulation.create_view(&Default::default());
        let output = targets.output.create_view(&Default::default());
        if let Some(t) = &mut self.timer {
            t.collect(&device);
        }
        self.frame_pass(encoder, &pipeline, &scene_group, &accumulation, loaded);
        self.frames += 1;
        if let Some(t) = &mut self.timer {
            t.resolve(encoder);
        }
        self.resolve_pass(encoder, &device, &resolve, &accumulation, &output);
        self.frames
    }

    /// Blends one more frame into `accumulation` (cleared at the first frame) with weight
    /// 1 / (frames + 1), timed where the adapter has timestamps.
    fn frame_pass(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        pipeline: &wgpu::RenderPipeline,
        scene_group: &wgpu::BindGroup,
        accumulation: &wgpu::TextureView,
        loaded: &LoadedMaterial,
    ) {
        let weight = 1.0 / f64::from(self.frames + 1);
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("viewer frame"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: accumulation,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: if self.frames == 0 {
                        wgpu::LoadOp::Clear(wgpu::Color {
                            r: 0.02,
                            g: 0.025,
                            b: 0.03,
                            a: 1.0,
                        })
                    } else {
                        wgpu::LoadOp::Load
                    },
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: self.timer.as_ref().and_then(GpuTimer::pass_writes),
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(pipeline);
        pass.set_blend_constant(wgpu::Color {
            r: weight,
            g: weight,
            b: weight,
            a: weight,
        });
        pass.set_bind_group(0, scene_group, &[]);
        pass.set_bind_group(1, loaded.gpu.bind_group(), &[]);
        pass.set_bind_group(2, &loaded.textures.group, &[]);
        pass.draw(0..6, 0..1);
    }

    /// Resolves (tone maps) `accumulation` into `output`.
    fn resolve_pass(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        device: &wgpu::Device,
        resolve: &wgpu::RenderPipeline,
        accumulation: &wgpu::TextureView,
        output: &wgpu::TextureView,
    ) {
        let resolve_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("viewer resolve"),
            layout: &self.pipelines.resolve_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: self.scene_buffer.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(accumulation),
                },
            ],
        });
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("viewer resolve"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: output,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(resolve);
        pass.set_bind_group(0, &resolve_group, &[]);
        pass.draw(0..3, 0..1);
    }

    /// Copies the output image back (blocking).
    ///
    /// # Errors
    /// If nothing was rendered yet, or reading back fails.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn read_output(&self) -> Result<image::RgbaImage> {
        let (w, h, rgba) = pollster::block_on(self.read_output_async()?)?;
        Ok(image::RgbaImage::from_raw(w, h, rgba).expect("w x h x 4 bytes"))
    }

    /// Starts copying the output image back; the future gives its size and tightly packed
    /// RGBA8 bytes (sRGB-encoded). It owns what it needs, so a web page can spawn it.
    ///
    /// # Errors
    /// If nothing was rendered yet; the future fails if reading back fails.
    pub fn read_output_async(
        &self,
    ) -> Result<impl Future<Output = Result<(u32, u32, Vec<u8>)>> + 'static> {
        let targets = self.targets.as_ref().context("nothing rendered yet")?;
        Ok(targets.read_output(self.runtime.device(), &self.queue))
    }
}
