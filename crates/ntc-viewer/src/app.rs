//! The viewer app: an egui side panel of controls and stats beside the rendered quad. The
//! same app runs in a native window ([`run`]) and in a web page (`crate::web`); what waits on
//! the GPU or the network is awaited (a `Later`), blocking only on native.

mod later;
mod panel;

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Result;
use eframe::egui;
use ntc_wgpu::format::bc::BcProfile;
use ntc_wgpu::{Runtime, RuntimeOptions, wgpu};

use crate::render::{LoadedMaterial, Prepared, Renderer};
use crate::scene::Scene;
use later::Later;
use panel::{Panel, Status};

/// Where a material comes from.
#[derive(Clone, Debug)]
pub enum Source {
    /// The built-in demo.
    Demo,
    /// A file on disk (native).
    Path(PathBuf),
    /// A file's bytes (dropped on the page, or fetched), with its name.
    Bytes {
        /// Shown in the panel and in errors.
        name: String,
        /// The file.
        bytes: Arc<[u8]>,
    },
    /// A URL the page fetches (web).
    Url(String),
}

/// How the app starts.
#[derive(Clone, Debug)]
pub struct Options {
    /// The first material.
    pub source: Source,
    /// Reference textures' folder for the split view (native).
    pub reference: Option<PathBuf>,
    /// The first view.
    pub scene: Scene,
    /// Render at this size instead of the panel's (the picture is scaled to the panel).
    pub size: Option<(u32, u32)>,
    /// Stop accumulating after this many frames and read the picture back (the web page's
    /// test hook; see `crate::web`).
    pub capture_after: Option<u32>,
    /// Transcode every material to BC textures with this profile at load, for
    /// [`Filter::Transcoded`](crate::scene::Filter::Transcoded) (offered only then).
    pub bc: Option<BcProfile>,
}

/// The device the viewer asks eframe for: what the adapter has (eframe's default asks for
/// WebGL2-level limits: no storage buffers in fragment shaders), f16 and timestamps where they
/// exist.
pub fn wgpu_configuration() -> eframe::egui_wgpu::WgpuConfiguration {
    let mut wgpu_options = eframe::egui_wgpu::WgpuConfiguration::default();
    if let eframe::egui_wgpu::WgpuSetup::CreateNew(setup) = &mut wgpu_options.wgpu_setup {
        setup.device_descriptor = Arc::new(|adapter| wgpu::DeviceDescriptor {
            label: Some("ntc-viewer"),
            required_features: crate::wanted_features(adapter),
            required_limits: wgpu::Limits::default().using_resolution(adapter.limits()),
            ..Default::default()
        });
    }
    wgpu_options
}

/// Opens the window.
///
/// # Errors
/// If the window or its GPU device cannot be created.
#[cfg(not(target_arch = "wasm32"))]
pub fn run(
    file: Option<PathBuf>,
    reference: Option<PathBuf>,
    scene: Scene,
    bc: Option<BcProfile>,
) -> Result<()> {
    let options = eframe::NativeOptions {
        renderer: eframe::Renderer::Wgpu,
        wgpu_options: wgpu_configuration(),
        viewport: egui::ViewportBuilder::default()
            .with_inner_size([1280.0, 800.0])
            .with_drag_and_drop(true)
            .with_title("ntc-viewer"),
        ..Default::default()
    };
    let options_app = Options {
        source: file.map_or(Source::Demo, Source::Path),
        reference,
        scene,
        size: None,
        capture_after: None,
        bc,
    };
    eframe::run_native(
        "ntc-viewer",
        options,
        Box::new(move |cc| Ok(Box::new(ViewerApp::new(cc, options_app)?))),
    )
    .map_err(|e| anyhow::anyhow!("{e}"))
}

/// A material on its way: its file's bytes (fetched or read from a drop), then on the GPU.
enum Loading {
    /// Only the web page fetches or reads dropped files asynchronously.
    #[cfg_attr(not(target_arch = "wasm32"), allow(dead_code))]
    Bytes(String, Later<Result<Vec<u8>>>),
    Gpu(String, u64, Later<Result<Prepared>>),
}

/// The test hook's progress ([`Options::capture_after`]).
enum Capture {
    After(u32),
    /// Reading back, with the mean time per frame since the first (ms, by the page's clock).
    Reading(Later<Result<(u32, u32, Vec<u8>)>>, f64),
    Done,
}

/// The app: the window's contents, or the page's.
pub struct ViewerApp {
    state: eframe::egui_wgpu::RenderState,
    ctx: egui::Context,
    starting: Option<Later<ntc_wgpu::Result<Runtime>>>,
    renderer: Option<Renderer>,
    queued: Option<Source>,
    loading: Option<Loading>,
    loaded: Option<LoadedMaterial>,
    name: String,
    #[cfg(not(target_arch = "wasm32"))]
    reference: Option<PathBuf>,
    error: Option<String>,
    scene: Scene,
    size: Option<(u32, u32)>,
    capture: Option<Capture>,
    bc: Option<BcProfile>,
    panel: Panel,
    texture: Option<(egui::TextureId, (u32, u32))>,
    frame_ms: f32,
    last_time: Option<f64>,
    /// When the current picture's first frame was recorded (egui's clock, s).
    first_frame: f64,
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
    /// The app on eframe's wgpu device; starts opening `options.source`.
    ///
    /// # Errors
    /// If eframe runs without its wgpu renderer.
    pub fn new(
        cc: &eframe::CreationContext<'_>,
        options: Options,
    ) -> Result<Self, Box<dyn std::error::Error + Send + Sync>> {
        let state = cc
            .wgpu_render_state
            .as_ref()
            .ok_or("the viewer needs eframe's wgpu renderer")?;
        let (device, queue) = (state.device.clone(), state.queue.clone());
        let starting = Later::spawn(
            async move { Runtime::new(&device, &queue, &RuntimeOptions::default()).await },
            &cc.egui_ctx,
        );
        let mut app = ViewerApp {
            state: state.clone(),
            ctx: cc.egui_ctx.clone(),
            starting: Some(starting),
            renderer: None,
            queued: Some(options.source),
            loading: None,
            loaded: None,
            name: String::new(),
            #[cfg(not(target_arch = "wasm32"))]
            reference: options.reference,
            error: None,
            scene: options.scene,
            size: options.size,
            capture: options.capture_after.map(Capture::After),
            bc: options.bc,
            panel: Panel::new(),
            texture: None,
            frame_ms: 0.0,
            last_time: None,
            first_frame: 0.0,
            adapter: state.adapter.get_info().name,
        };
        app.poll();
        Ok(app)
    }

    fn fail(&mut self, message: String) {
        report_status(&format!("error: {message}"));
        self.error = Some(message);
    }

    /// Starts opening `source`. A bad file leaves the current material and shows why.
    fn open(&mut self, source: Source) {
        if self.renderer.is_none() {
            self.queued = Some(source);
            return;
        }
        report_status("loading");
        match source {
            Source::Demo => self.parse(crate::DEMO_NAME.to_string(), crate::DEMO_NTC),
            Source::Bytes { name, bytes } => self.parse(name, &bytes),
            #[cfg(not(target_arch = "wasm32"))]
            // Read within the format's limits (a huge file is refused before it is read).
            Source::Path(p) => match crate::read_material(Some(&p)) {
                Ok((material, bytes)) => self.prepare(p.display().to_string(), bytes, material),
                Err(e) => self.fail(format!("{e:#}")),
            },
            #[cfg(target_arch = "wasm32")]
            Source::Path(p) => {
                self.fail(format!(
                    "{}: a web page cannot read files by path",
                    p.display()
                ));
            }
            Source::Url(url) => {
                #[cfg(target_arch = "wasm32")]
                {
                    let fetch = Later::spawn(crate::page::fetch(url.clone()), &self.ctx);
                    self.loading = Some(Loading::Bytes(url, fetch));
                }
                #[cfg(not(target_arch = "wasm32"))]
                self.fail(format!("{url}: the native viewer opens files, not URLs"));
            }
        }
    }

    /// Parses a file and starts its upload and decode.
    fn parse(&mut self, name: String, bytes: &[u8]) {
        match crate::material_from_bytes(bytes, &name) {
            Ok(material) => self.prepare(name, bytes.len() as u64, material),
            Err(e) => self.fail(format!("{e:#}")),
        }
    }

    /// Starts uploading and decoding `material`.
    fn prepare(&mut self, name: String, file_bytes: u64, material: ntc_wgpu::format::Material) {
        let Some(renderer) = &self.renderer else {
            return;
        };
        let prepare = crate::render::prepare(renderer.runtime().clone(), material, self.bc);
        let later = Later::spawn(prepare, &self.ctx);
        self.loading = Some(Loading::Gpu(name, file_bytes, later));
    }

    /// Picks up what finished: the runtime, a fetched file, an uploaded material, a capture.
    fn poll(&mut self) {
        if let Some(result) = self.starting.as_ref().and_then(Later::take) {
            self.starting = None;
            match result {
                Ok(runtime) => {
                    self.renderer = Some(Renderer::new(&runtime, &self.state.queue));
                    if let Some(source) = self.queued.take() {
                        self.open(source);
                    }
                }
                Err(e) => self.fail(format!("{e}")),
            }
        }
        match self.loading.take() {
            Some(Loading::Bytes(name, later)) => match later.take() {
                Some(Ok(bytes)) => self.parse(name, &bytes),
                Some(Err(e)) => self.fail(format!("{e:#}")),
                None => self.loading = Some(Loading::Bytes(name, later)),
            },
            Some(Loading::Gpu(name, file_bytes, later)) => match later.take() {
                Some(Ok(prepared)) => self.finish(name, file_bytes, prepared),
                Some(Err(e)) => self.fail(format!("{e:#}")),
                None => self.loading = Some(Loading::Gpu(name, file_bytes, later)),
            },
            None => {}
        }
        if let Some(Capture::Reading(later, frame_ms)) = &self.capture
            && let Some(result) = later.take()
        {
            let frame_ms = *frame_ms;
            self.capture = Some(Capture::Done);
            match result {
                Ok((w, h, rgba)) => deliver_capture(w, h, &rgba, frame_ms),
                Err(e) => self.fail(format!("{e:#}")),
            }
        }
    }

    fn finish(&mut self, name: String, file_bytes: u64, prepared: Prepared) {
        let Some(renderer) = &mut self.renderer else {
            return;
        };
        #[cfg(not(target_arch = "wasm32"))]
        let reference = match &self.reference {
            Some(dir) => match crate::reference::Reference::load(
                renderer.runtime(),
                prepared.material(),
                prepared.decoded(),
                dir,
            ) {
                Ok(r) => Some(r),
                Err(e) => {
                    self.fail(format!("reference textures in {}: {e:#}", dir.display()));
                    return;
                }
            },
            None => None,
        };
        #[cfg(target_arch = "wasm32")]
        let reference = None;
        self.loaded = Some(renderer.finish_load(prepared, file_bytes, reference));
        report_status(&format!("ready: {name}"));
        self.name = name;
        self.error = None;
    }

    /// The side panel: the title and open box, then the settings and stats.
    fn controls(&mut self, ui: &mut egui::Ui) {
        let open = self
            .panel
            .title_and_open(ui, &self.name, self.error.as_deref());
        if let Some(path) = open {
            self.open(if cfg!(target_arch = "wasm32") {
                Source::Url(path)
            } else {
                Source::Path(PathBuf::from(path))
            });
        }
        let status = Status {
            busy: self.loading.is_some() || self.starting.is_some(),
            loaded: self.loaded.as_ref(),
            frames: self.renderer.as_ref().map_or(0, |r| r.frames),
            gpu_ms: self.renderer.as_ref().and_then(Renderer::gpu_frame_ms),
            frame_ms: self.frame_ms,
            adapter: &self.adapter,
        };
        self.panel.settings(ui, &mut self.scene, &status);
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
        let now = ui.input(|i| i.time);
        if let Some(last) = self.last_time {
            let dt = ((now - last) * 1e3) as f32;
            self.frame_ms = 0.9 * self.frame_ms + 0.1 * dt;
        }
        self.last_time = Some(now);
        self.poll();
        let dropped = ui.input(|i| i.raw.dropped_files.first().cloned());
        if let Some(file) = dropped {
            #[cfg(not(target_arch = "wasm32"))]
            self.open(Source::Path(file.path().to_path_buf()));
            #[cfg(target_arch = "wasm32")]
            {
                let name = file.path().display().to_string();
                report_status(&format!("loading {name}"));
                let read = async move {
                    file.bytes_async()
                        .await
                        .map_err(|e| anyhow::anyhow!("reading the dropped file: {e}"))
                };
                self.loading = Some(Loading::Bytes(name, Later::spawn(read, &self.ctx)));
            }
        }
        egui::Panel::left("controls")
            .default_size(330.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| self.controls(ui));
            });
        egui::CentralPanel::default().show(ui, |ui| self.picture(ui));
        if self.loading.is_some() || self.starting.is_some() {
            ui.ctx().request_repaint();
        }
    }
}

impl ViewerApp {
    /// Renders one more frame into the central panel.
    fn picture(&mut self, ui: &mut egui::Ui) {
        let avail = ui.available_size();
        let ppp = ui.pixels_per_point();
        let size = self.size.unwrap_or((
            ((avail.x * ppp) as u32).clamp(1, 8192),
            ((avail.y * ppp) as u32).clamp(1, 8192),
        ));
        let (Some(loaded), Some(renderer)) = (&self.loaded, &mut self.renderer) else {
            ui.centered_and_justified(|ui| ui.label("no material"));
            return;
        };
        let device = &self.state.device;
        let before = renderer.frames;
        // The test hook holds the picture once it has its frames, and reads it back.
        let hold = match &self.capture {
            Some(Capture::After(n)) => renderer.frames >= *n,
            Some(_) => true,
            None => false,
        };
        let frames = if hold {
            renderer.frames
        } else {
            let mut encoder = device.create_command_encoder(&Default::default());
            let frames = renderer.render(
                &mut encoder,
                loaded,
                &self.scene,
                size,
                self.panel.accumulate,
            );
            self.state.queue.submit([encoder.finish()]);
            renderer.after_submit();
            frames
        };
        renderer.poll_timing();
        let now = ui.input(|i| i.time);
        if before == 0 && frames > 0 {
            self.first_frame = now;
        }
        if let Some(Capture::After(n)) = self.capture
            && frames >= n
        {
            let frame_ms = (now - self.first_frame) * 1e3 / f64::from(n.max(2) - 1);
            match renderer.read_output_async() {
                Ok(read) => {
                    let read = Later::spawn(read, &self.ctx);
                    self.capture = Some(Capture::Reading(read, frame_ms));
                }
                Err(e) => self.error = Some(format!("{e:#}")),
            }
        }
        let Some(output) = renderer.output() else {
            return;
        };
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
            None => egui_renderer.register_native_texture(device, &view, wgpu::FilterMode::Linear),
        };
        drop(egui_renderer);
        self.texture = Some((id, size));
        let response = ui.add(
            egui::Image::new(egui::load::SizedTexture::new(id, avail))
                .sense(egui::Sense::click_and_drag()),
        );
        self.handle_input(&response, ui);
        // Keep drawing while the picture is still converging.
        if !hold && (frames != before || self.scene.filter.is_stochastic()) {
            ui.ctx().request_repaint();
        }
    }
}

/// Tells the page what the app is doing (`crate::page`'s status element); nothing on native.
fn report_status(status: &str) {
    #[cfg(target_arch = "wasm32")]
    crate::page::set_status(status);
    #[cfg(not(target_arch = "wasm32"))]
    let _ = status;
}

/// Hands the test hook's picture to the page; nothing on native (which never captures).
fn deliver_capture(w: u32, h: u32, rgba: &[u8], frame_ms: f64) {
    #[cfg(target_arch = "wasm32")]
    crate::page::set_capture(w, h, rgba, frame_ms);
    #[cfg(not(target_arch = "wasm32"))]
    let _ = (w, h, rgba, frame_ms);
}
