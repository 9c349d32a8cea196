//! `ntc-viewer`: a `.ntc` material on a GGX-lit quad, decoded per pixel on the GPU with
//! stochastic filtering and accumulated over frames. The window (`app`) and the headless
//! `--screenshot` mode share one [`render::Renderer`]. On `wasm32` the same app runs in a web
//! page on WebGPU (`web`, built by `crates/ntc-viewer/web/build.sh`).

pub mod app;
#[cfg(target_arch = "wasm32")]
mod page;
pub mod reference;
pub mod render;
pub mod scene;
#[cfg(target_arch = "wasm32")]
pub mod web;

#[cfg(not(target_arch = "wasm32"))]
use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result};
use ntc_wgpu::format::{Limits, Material};
use ntc_wgpu::wgpu;
#[cfg(not(target_arch = "wasm32"))]
use ntc_wgpu::{Precision, Runtime, RuntimeOptions};

/// The demo material shown when no file is given (PavingStones113 at 256^2, profile 1.0;
/// regenerate with the command in `crates/ntc-viewer/assets/README.md`).
pub const DEMO_NTC: &[u8] = include_bytes!("../assets/demo.ntc");

/// How the demo is named in the panel.
pub const DEMO_NAME: &str = "built-in demo (PavingStones113, 256^2)";

/// Parses a material from the bytes of a file (dropped on the page, fetched, or the demo),
/// `name` naming it in the error.
///
/// # Errors
/// Invalid files, with `name` in the message.
pub fn material_from_bytes(bytes: &[u8], name: &str) -> Result<Material> {
    Material::from_bytes(bytes, &Limits::default()).with_context(|| format!("cannot open {name}"))
}

/// Reads a material from `path`, or the demo when `None`; returns it and its size in bytes.
///
/// # Errors
/// Unreadable or invalid files, with the path in the message.
#[cfg(not(target_arch = "wasm32"))]
pub fn read_material(path: Option<&Path>) -> Result<(Material, u64)> {
    match path {
        Some(p) => {
            let m = Material::read_from_path(p, &Limits::default())
                .with_context(|| format!("cannot open {}", p.display()))?;
            let bytes = std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
            Ok((m, bytes))
        }
        None => Ok((
            material_from_bytes(DEMO_NTC, "the built-in demo")?,
            DEMO_NTC.len() as u64,
        )),
    }
}

/// The device features the viewer asks for when the adapter has them: f16 arithmetic,
/// timestamps, and BC textures (for `--bc`).
pub fn wanted_features(adapter: &wgpu::Adapter) -> wgpu::Features {
    adapter.features()
        & (wgpu::Features::SHADER_F16
            | wgpu::Features::TIMESTAMP_QUERY
            | wgpu::Features::TEXTURE_COMPRESSION_BC)
}

/// A headless device on the adapter `WGPU_ADAPTER_NAME` / `WGPU_BACKEND` pick.
///
/// # Errors
/// No adapter, or the device request fails.
#[cfg(not(target_arch = "wasm32"))]
pub fn headless_device() -> Result<(wgpu::Adapter, wgpu::Device, wgpu::Queue)> {
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapter = pollster::block_on(wgpu::util::initialize_adapter_from_env_or_default(
        &instance, None,
    ))
    .context("no GPU adapter (on Linux without a GPU, install mesa-vulkan-drivers)")?;
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("ntc-viewer"),
        required_features: wanted_features(&adapter),
        required_limits: wgpu::Limits::default().using_resolution(adapter.limits()),
        ..Default::default()
    }))
    .context("requesting a device")?;
    Ok((adapter, device, queue))
}

/// What `--screenshot` renders.
#[cfg(not(target_arch = "wasm32"))]
#[derive(Clone, Debug)]
pub struct Shot {
    /// The material (`None`: the demo).
    pub material: Option<PathBuf>,
    /// Reference textures' folder, for the split view.
    pub reference: Option<PathBuf>,
    /// The picture.
    pub scene: scene::Scene,
    /// Image size.
    pub size: (u32, u32),
    /// Frames accumulated.
    pub frames: u32,
    /// The runtime's decode precision (`None`: f16 where the device has it, else f32).
    pub precision: Option<Precision>,
    /// Transcode the material to BC textures with this profile at load (what
    /// [`scene::Filter::Transcoded`] samples; it needs one).
    pub bc: Option<ntc_wgpu::format::bc::BcProfile>,
}

/// Renders `shot` offscreen (no window) and returns the image and the adapter's name.
///
/// # Errors
/// As [`read_material`] and [`headless_device`], and what the runtime refuses.
#[cfg(not(target_arch = "wasm32"))]
pub fn screenshot(shot: &Shot) -> Result<(image::RgbaImage, String)> {
    if shot.scene.filter == scene::Filter::Transcoded && shot.bc.is_none() {
        anyhow::bail!("the transcoded filter needs a BC profile to transcode to (--bc)");
    }
    let (material, bytes) = read_material(shot.material.as_deref())?;
    let (adapter, device, queue) = headless_device()?;
    let options = RuntimeOptions {
        precision: shot.precision,
    };
    let runtime = pollster::block_on(Runtime::new(&device, &queue, &options))?;
    let mut renderer = render::Renderer::new(&runtime, &queue);
    let loaded = renderer.load(material, bytes, shot.reference.as_deref(), shot.bc)?;
    if let Some(bc) = &loaded.bc {
        eprintln!(
            "GPU memory: {:.1} KiB compressed, {:.1} KiB transcoded to {}, {:.1} KiB decoded",
            loaded.gpu.memory_bytes() as f64 / 1024.0,
            bc.memory_bytes() as f64 / 1024.0,
            bc.profile,
            loaded.decoded.memory_bytes() as f64 / 1024.0
        );
    }
    let mut gpu_ms = Vec::new();
    for _ in 0..shot.frames.max(1) {
        let mut encoder = device.create_command_encoder(&Default::default());
        renderer.render(&mut encoder, &loaded, &shot.scene, shot.size, true);
        queue.submit([encoder.finish()]);
        renderer.after_submit();
        device
            .poll(wgpu::PollType::wait_indefinitely())
            .context("device lost")?;
        renderer.poll_timing();
        gpu_ms.extend(renderer.gpu_frame_ms());
    }
    if let Some(ms) = gpu_ms.last() {
        eprintln!(
            "GPU time of the last measured frame pass: {ms:.3} ms ({}x{}, {:?})",
            shot.size.0, shot.size.1, shot.scene.filter
        );
    }
    Ok((renderer.read_output()?, adapter.get_info().name))
}

/// Encodes `image` as PNG and writes it atomically.
///
/// # Errors
/// Encoding or writing fails.
#[cfg(not(target_arch = "wasm32"))]
pub fn write_png(path: &Path, image: &image::RgbaImage) -> Result<()> {
    let mut bytes = Vec::new();
    image.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )?;
    ntc_wgpu::format::write_atomic(path, &bytes)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}
