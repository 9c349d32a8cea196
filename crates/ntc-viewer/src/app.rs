//! The window: an egui side panel of controls and stats beside the rendered quad.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Result, anyhow};
use eframe::egui;
use ntc_wgpu::format::Semantic;
use ntc_wgpu::{Runtime, RuntimeOptions, wgpu};

use crate::render::{LoadedMaterial, Renderer};
use crate::scene::{Camera, Filter, Scene, View};

/// Opens the window.
///
/// # Errors
/// If the window or its GPU device cannot be created.
pub fn run(file: Option<PathBuf>, reference: Option<PathBuf>, scene: Scene) -> Result<()> {
    let mut wgpu_options = eframe::egui_wgpu::WgpuConfiguration::default();
    if let eframe::egui_wgpu::WgpuSetup::CreateNew(setup) = &mut wgpu_options.wgpu_setup {
        // eframe's default asks for WebGL2-level limits (no storage buffers in fragment
        // shaders): ask for what the adapter has, and f16 / timestamps where they exist.
        setup.device_descriptor = Arc::new(|adapter| wgpu::DeviceDescriptor {
            label: Some("ntc-viewer"),
            required_features: crate::wanted_features(adapter),
            required_limits: wgpu::Limits::default().using_resolution(adapter.limits()),
            ..Default::default()
        });
    }
    let options = eframe::NativeOptions {
        renderer: eframe::Renderer::Wgpu,
        wgpu_options,
        viewport: egui::ViewportBuilder::default()
            .with_inner_size([1280.0, 800.0])
            .with_drag_and_drop(true)
            .with_title("ntc-viewer"),
        ..Default::default()
    };
    eframe::run_native(
        "ntc-viewer",
        options,
        Box::new(move |cc| {
            let state = cc
                .wgpu_render_state
                .as_ref()
                .ok_or("the viewer needs eframe's wgpu renderer")?;
            Ok(Box::new(ViewerApp::new(state, file, reference, scene)?))
        }),
    )
    .map_err(|e| anyhow!("{e}"))
}

struct ViewerApp {
    state: eframe::egui_wgpu::RenderState,
    renderer: Renderer,
    loaded: Option<LoadedMaterial>,
    name: String,
    reference: Option<PathBuf>,
    error: Option<String>,
    scene: Scene,
    accumulate: bool,
    texture: Option<(egui::TextureId, (u32, u32))>,
    open_path: String,
    frame_ms: f32,
    last_frame: Instant,
    adapter: String,
}

impl std::fmt::Debug for ViewerApp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ViewerApp")
            .field("name", &self.name)
            .finish()
    }
}

impl ViewerApp {
    fn new(
        state: &eframe::egui_wgpu::RenderState,
        file: Option<PathBuf>,
        reference: Option<PathBuf>,
        scene: Scene,
    ) -> Result<Self, Box<dyn std::error::Error + Send + Sync>> {
        let runtime = pollster::block_on(Runtime::new(
            &state.device,
            &state.queue,
            &RuntimeOptions::default(),
        ))?;
        let renderer = Renderer::new(&runtime, &state.queue);
        let mut app = ViewerApp {
            state: state.clone(),
            renderer,
            loaded: None,
            name: String::new(),
            reference,
            error: None,
            scene,
            accumulate: true,
            texture: None,
            open_path: String::new(),
            frame_ms: 0.0,
            last_frame: Instant::now(),
            adapter: state.adapter.get_info().name,
        };
        app.open(file);
        Ok(app)
    }

    /// Opens `file` (or the demo). A bad file leaves the current material and shows why.
    fn open(&mut self, file: Option<PathBuf>) {
        let name = file
            .as_ref()
            .map_or("built-in demo (PavingStones113, 256^2)".to_string(), |p| {
                p.display().to_string()
            });
        let result = crate::read_material(file.as_deref())
            .and_then(|(m, bytes)| self.renderer.load(m, bytes, self.reference.as_deref()));
        match result {
            Ok(loaded) => {
                self.loaded = Some(loaded);
                self.name = name;
                self.error = None;
            }
            Err(e) => self.error = Some(format!("{e:#}")),
        }
    }

    fn controls(&mut self, ui: &mut egui::Ui) {
        ui.heading("ntc-viewer");
        ui.label(&self.name);
        if let Some(e) = &self.error {
            ui.colored_label(egui::Color32::LIGHT_RED, e);
        }
        ui.horizontal(|ui| {
            ui.text_edit_singleline(&mut self.open_path);
            if ui.button("Open").clicked() && !self.open_path.is_empty() {
                let p = PathBuf::from(self.open_path.trim());
                self.open(Some(p));
            }
        });
        ui.small("or drop a .ntc file on the window");
        ui.separator();

        let s = &mut self.scene;
        egui::ComboBox::from_label("filter")
            .selected_text(s.filter.label())
            .show_ui(ui, |ui| {
                for f in Filter::ALL {
                    ui.selectable_value(&mut s.filter, f, f.label());
                }
            });
        let channels: Vec<String> = self
            .loaded
            .as_ref()
            .map(|l| {
                l.material
                    .texture_set
                    .channels
                    .iter()
                    .map(|c| c.name.clone())
                    .collect()
            })
            .unwrap_or_default();
        let view_label = |v: View| match v {
            View::Lit => "lit".to_string(),
            View::Mip => "mip level".to_string(),
            View::Semantic(s) => format!("{s:?}").to_lowercase(),
            View::Channel(c) => format!(
                "channel {c}: {}",
                channels.get(c as usize).map_or("?", String::as_str)
            ),
        };
        egui::ComboBox::from_label("view")
            .selected_text(view_label(s.view))
            .show_ui(ui, |ui| {
                let mut views = vec![View::Lit, View::Mip];
                views.extend(
                    [
                        Semantic::Albedo,
                        Semantic::Normal,
                        Semantic::Roughness,
                        Semantic::Ao,
                        Semantic::Metalness,
                        Semantic::Height,
                    ]
                    .map(View::Semantic),
                );
                views.extend((0..channels.len() as u32).map(View::Channel));
                for v in views {
                    ui.selectable_value(&mut s.view, v, view_label(v));
                }
            });
        ui.checkbox(
            &mut self.accumulate,
            "accumulate frames (off: raw single-frame noise)",
        );
        ui.separator();
        ui.label("light");
        ui.add(egui::Slider::new(&mut s.light.azimuth, 0.0..=360.0).text("azimuth"));
        ui.add(egui::Slider::new(&mut s.light.elevation, 0.0..=90.0).text("elevation"));
        ui.add(egui::Slider::new(&mut s.light.intensity, 0.0..=10.0).text("intensity"));
        ui.separator();
        ui.label("camera: drag to orbit, right-drag to pan, scroll to zoom");
        ui.add(
            egui::Slider::new(&mut s.camera.distance, 0.02..=60.0)
                .logarithmic(true)
                .text("distance"),
        );
        if ui.button("reset camera").clicked() {
            s.camera = Camera::default();
        }
        let has_reference = self.loaded.as_ref().is_some_and(|l| l.reference.is_some());
        if has_reference {
            let mut on = s.split.is_some();
            ui.checkbox(&mut on, "split view: reference on the left");
            s.split = on.then(|| s.split.unwrap_or(0.5));
            if let Some(x) = &mut s.split {
                ui.add(egui::Slider::new(x, 0.0..=1.0).text("split"));
            }
        } else {
            s.split = None;
            ui.small("start with --reference DIR for a split view against the originals");
        }
        ui.separator();
        if let Some(l) = &self.loaded {
            let t = &l.material.texture_set;
            egui::Grid::new("stats").num_columns(2).show(ui, |ui| {
                let mut row = |k: &str, v: String| {
                    ui.label(k);
                    ui.label(v);
                    ui.end_row();
                };
                row(
                    "size",
                    format!("{}x{}, {} mips", t.width, t.height, t.mip_count),
                );
                row("channels", format!("{}", t.channels.len()));
                row("file", format!("{:.1} KiB", l.file_bytes as f64 / 1024.0));
                row(
                    "BPPC",
                    l.material.bppc().map_or("?".into(), |b| format!("{b:.3}")),
                );
                row(
                    "GPU memory",
                    format!(
                        "{:.1} KiB compressed ({:?}); decoded {:.1} KiB",
                        l.gpu.memory_bytes() as f64 / 1024.0,
                        l.gpu.precision(),
                        l.decoded.memory_bytes() as f64 / 1024.0
                    ),
                );
                row("frames", format!("{}", self.renderer.frames));
                row(
                    "frame time",
                    format!("{:.1} ms (CPU, whole window)", self.frame_ms),
                );
                row(
                    "GPU time",
                    self.renderer
                        .gpu_frame_ms()
                        .map_or("(no timestamp queries on this adapter)".into(), |ms| {
                            format!("{ms:.2} ms per frame pass")
                        }),
                );
                row("adapter", self.adapter.clone());
            });
        }
    }

    fn handle_input(&mut self, response: &egui::Response, ui: &egui::Ui) {
        let c = &mut self.scene.camera;
        if response.dragged_by(egui::PointerButton::Primary) {
            let d = response.drag_delta();
            c.yaw -= d.x * 0.3;
            c.pitch += d.y * 0.3;
        }
        if response.dragged_by(egui::PointerButton::Secondary) {
            let d = response.drag_delta();
            let yaw = c.yaw.to_radians();
            let right = glam::Vec3::new(yaw.cos(), 0.0, -yaw.sin());
            let forward = glam::Vec3::new(-yaw.sin(), 0.0, -yaw.cos());
            let k = c.distance * 0.002;
            c.target += (-d.x * right + d.y * forward) * k;
        }
        if response.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                c.distance *= (-scroll * 0.002).exp();
            }
        }
        *c = c.clamped();
    }
}

impl eframe::App for ViewerApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let now = Instant::now();
        self.frame_ms = 0.9 * self.frame_ms + 0.1 * (now - self.last_frame).as_secs_f32() * 1e3;
        self.last_frame = now;
        let dropped: Vec<PathBuf> = ui.input(|i| {
            i.raw
                .dropped_files
                .iter()
                .map(|f| f.path().to_path_buf())
                .collect()
        });
        if let Some(p) = dropped.into_iter().next() {
            self.open(Some(p));
        }
        egui::Panel::left("controls")
            .default_size(330.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| self.controls(ui));
            });
        egui::CentralPanel::default().show(ui, |ui| {
            let avail = ui.available_size();
            let ppp = ui.pixels_per_point();
            let size = (
                ((avail.x * ppp) as u32).clamp(1, 8192),
                ((avail.y * ppp) as u32).clamp(1, 8192),
            );
            let Some(loaded) = &self.loaded else {
                ui.centered_and_justified(|ui| ui.label("no material"));
                return;
            };
            let device = &self.state.device;
            let mut encoder = device.create_command_encoder(&Default::default());
            let before = self.renderer.frames;
            let frames =
                self.renderer
                    .render(&mut encoder, loaded, &self.scene, size, self.accumulate);
            self.state.queue.submit([encoder.finish()]);
            self.renderer.after_submit();
            self.renderer.poll_timing();
            let output = self.renderer.output().expect("rendered");
            // egui composites in gamma space: give it the sRGB-encoded bytes as they are.
            let view = output.create_view(&Default::default());
            let mut egui_renderer = self.state.renderer.write();
            let id = match self.texture {
                Some((id, s)) if s == size => {
                    egui_renderer.update_egui_texture_from_wgpu_texture(
                        device,
                        &view,
                        wgpu::FilterMode::Linear,
                        id,
                    );
                    id
                }
                Some((id, _)) => {
                    egui_renderer.free_texture(&id);
                    egui_renderer.register_native_texture(device, &view, wgpu::FilterMode::Linear)
                }
                None => {
                    egui_renderer.register_native_texture(device, &view, wgpu::FilterMode::Linear)
                }
            };
            drop(egui_renderer);
            self.texture = Some((id, size));
            let response = ui.add(
                egui::Image::new(egui::load::SizedTexture::new(id, avail))
                    .sense(egui::Sense::click_and_drag()),
            );
            self.handle_input(&response, ui);
            // Keep drawing while the picture is still converging.
            if frames != before || self.scene.filter.is_stochastic() {
                ui.ctx().request_repaint();
            }
        });
    }
}
