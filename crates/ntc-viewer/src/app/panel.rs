//! The side panel: the title and the box to open another file, then the filter and view,
//! the light and camera, the split view, and the loaded material's stats.

use eframe::egui;
use ntc_wgpu::format::Semantic;

use crate::render::LoadedMaterial;
use crate::scene::{Camera, Filter, Scene, View};

/// What the panel keeps from frame to frame.
#[derive(Debug)]
pub(super) struct Panel {
    /// The path (native) or URL (web) typed into the open box.
    open_path: String,
    /// Accumulate frames (off: raw single-frame noise).
    pub(super) accumulate: bool,
}

/// What the panel shows of the app below the open box.
#[derive(Debug)]
pub(super) struct Status<'a> {
    /// Whether the runtime or a material is still on its way.
    pub(super) busy: bool,
    /// The material shown, if any.
    pub(super) loaded: Option<&'a LoadedMaterial>,
    /// Frames accumulated into the picture.
    pub(super) frames: u32,
    /// GPU time of the last measured frame pass, where the adapter has timestamps.
    pub(super) gpu_ms: Option<f32>,
    /// CPU time per frame of the whole window, smoothed.
    pub(super) frame_ms: f32,
    /// The adapter's name.
    pub(super) adapter: &'a str,
}

impl Panel {
    /// An empty open box, accumulating.
    pub(super) fn new() -> Self {
        Panel {
            open_path: String::new(),
            accumulate: true,
        }
    }

    /// The title, the material's `name`, the last `error`, and the open box: returns what
    /// the user asked to open.
    pub(super) fn title_and_open(
        &mut self,
        ui: &mut egui::Ui,
        name: &str,
        error: Option<&str>,
    ) -> Option<String> {
        ui.heading("ntc-viewer");
        ui.label(name);
        if let Some(e) = error {
            ui.colored_label(egui::Color32::LIGHT_RED, e);
        }
        let mut open = None;
        ui.horizontal(|ui| {
            ui.text_edit_singleline(&mut self.open_path);
            if ui.button("Open").clicked() && !self.open_path.is_empty() {
                open = Some(self.open_path.trim().to_string());
            }
        });
        open
    }

    /// Everything below the open box, editing `scene`.
    pub(super) fn settings(&mut self, ui: &mut egui::Ui, scene: &mut Scene, status: &Status<'_>) {
        ui.small(if cfg!(target_arch = "wasm32") {
            "a URL, or drop a .ntc file on the page"
        } else {
            "or drop a .ntc file on the window"
        });
        if status.busy {
            ui.label("loading...");
        }
        ui.separator();
        filter_and_view(ui, scene, status.loaded);
        ui.checkbox(
            &mut self.accumulate,
            "accumulate frames (off: raw single-frame noise)",
        );
        ui.separator();
        light_and_camera(ui, scene);
        split_view(
            ui,
            scene,
            status.loaded.is_some_and(|l| l.reference.is_some()),
        );
        ui.separator();
        if let Some(l) = status.loaded {
            stats(ui, l, status);
        }
    }
}

/// The filter (the transcoded one only where the material was transcoded) and the view.
fn filter_and_view(ui: &mut egui::Ui, s: &mut Scene, loaded: Option<&LoadedMaterial>) {
    let transcoded = loaded.is_some_and(|l| l.bc.is_some());
    if s.filter == Filter::Transcoded && !transcoded && loaded.is_some() {
        s.filter = Filter::Textures;
    }
    egui::ComboBox::from_label("filter")
        .selected_text(s.filter.label())
        .show_ui(ui, |ui| {
            for f in Filter::ALL {
                if f != Filter::Transcoded || transcoded {
                    ui.selectable_value(&mut s.filter, f, f.label());
                }
            }
        });
    if !transcoded && !cfg!(target_arch = "wasm32") {
        ui.small("start with --bc high (or medium) for a transcoded BC filter");
    }
    let channels: Vec<String> = loaded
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
}

/// The light's sliders, and the camera's distance and reset.
fn light_and_camera(ui: &mut egui::Ui, s: &mut Scene) {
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
}

/// The split view against the reference textures, where the material has them.
fn split_view(ui: &mut egui::Ui, s: &mut Scene, has_reference: bool) {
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
}

/// The loaded material's sizes and memory, and the frame's times.
fn stats(ui: &mut egui::Ui, l: &LoadedMaterial, status: &Status<'_>) {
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
        if let Some(bc) = &l.bc {
            row(
                "transcoded",
                format!(
                    "{:.1} KiB of BC textures ({}: {})",
                    bc.memory_bytes() as f64 / 1024.0,
                    bc.profile,
                    bc.textures
                        .iter()
                        .map(|t| format!("{:?}", t.format))
                        .collect::<Vec<_>>()
                        .join(" ")
                ),
            );
        }
        row("frames", format!("{}", status.frames));
        row(
            "frame time",
            format!("{:.1} ms (CPU, whole window)", status.frame_ms),
        );
        row(
            "GPU time",
            status
                .gpu_ms
                .map_or("(no timestamp queries on this adapter)".into(), |ms| {
                    format!("{ms:.2} ms per frame pass")
                }),
        );
        row("adapter", status.adapter.to_string());
    });
}
