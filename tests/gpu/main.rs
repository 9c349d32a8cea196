//! Tests on a real wgpu adapter (Mesa lavapipe in CI). A custom harness, so that a machine
//! without an adapter reports every test as *ignored* (skipped), never as passed; with
//! `NTC_REQUIRE_GPU=1` (set by `.ci/run`) a missing adapter fails every test instead.

mod decode;
mod example;
mod filtering;
mod langs;
mod runtime;
mod transcode;

pub mod materials;

use std::sync::OnceLock;

use libtest_mimic::{Arguments, Failed, Trial};

/// A device for the tests, and what it is.
#[derive(Debug)]
pub struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter: wgpu::Adapter,
    pub name: String,
}

fn instance() -> wgpu::Instance {
    wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env())
}

fn adapter() -> Result<wgpu::Adapter, String> {
    pollster::block_on(wgpu::util::initialize_adapter_from_env_or_default(
        &instance(),
        None,
    ))
    .map_err(|e| format!("no wgpu adapter: {e}"))
}

/// Opens a device on the default adapter with `features` (those it has).
pub fn open(features: wgpu::Features) -> Result<Gpu, String> {
    let adapter = adapter()?;
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("ntc tests"),
        required_features: adapter.features() & features,
        required_limits: wgpu::Limits::default().using_resolution(adapter.limits()),
        ..Default::default()
    }))
    .map_err(|e| format!("request_device failed: {e}"))?;
    let name = adapter.get_info().name;
    Ok(Gpu {
        device,
        queue,
        adapter,
        name,
    })
}

static GPU: OnceLock<Gpu> = OnceLock::new();

/// The shared device with every feature the runtime can use.
pub fn gpu() -> &'static Gpu {
    GPU.get_or_init(|| {
        open(
            wgpu::Features::SHADER_F16
                | wgpu::Features::TEXTURE_COMPRESSION_BC
                | wgpu::Features::PASSTHROUGH_SHADERS,
        )
        .expect("adapter vanished")
    })
}

/// The bytes of mip `mip` of `texture` (its physical size: whole blocks for compressed
/// formats), rows of texels or of blocks top to bottom, without the copy's row padding.
pub fn read_texture_bytes(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    texture: &wgpu::Texture,
    mip: u32,
) -> Vec<u8> {
    let format = texture.format();
    let size = texture
        .size()
        .mip_level_size(mip, wgpu::TextureDimension::D2)
        .physical_size(format);
    let (bw, bh) = format.block_dimensions();
    let pitch = size.width / bw * format.block_copy_size(None).expect("a colour format");
    let row = pitch.next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
    let rows = size.height / bh;
    let buffer = device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: u64::from(row * rows),
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut encoder = device.create_command_encoder(&Default::default());
    encoder.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo {
            texture,
            mip_level: mip,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        wgpu::TexelCopyBufferInfo {
            buffer: &buffer,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(row),
                rows_per_image: None,
            },
        },
        size,
    );
    queue.submit([encoder.finish()]);
    let bytes = pollster::block_on(ntc_wgpu::low_level::read_buffer(device, &buffer)).unwrap();
    bytes
        .chunks_exact(row as usize)
        .flat_map(|r| r[..pitch as usize].to_vec())
        .collect()
}

type Test = fn() -> Result<(), Failed>;

fn main() {
    let args = Arguments::from_args();
    let tests: Vec<(&str, Test)> = [
        decode::TESTS,
        filtering::TESTS,
        runtime::TESTS,
        example::TESTS,
        transcode::TESTS,
        langs::TESTS,
    ]
    .concat();
    let required = std::env::var("NTC_REQUIRE_GPU").is_ok_and(|v| v == "1");
    let available = adapter();
    match &available {
        Ok(a) => eprintln!("GPU tests on: {:?}", a.get_info()),
        Err(e) if required => eprintln!("NTC_REQUIRE_GPU=1 and {e}: every GPU test fails"),
        Err(e) => {
            eprintln!("{e}: every GPU test is skipped (ignored); NTC_REQUIRE_GPU=1 fails them")
        }
    }
    // Tests a CPU rasteriser runs for many minutes: ignored there unless asked for.
    let slow_here = available
        .as_ref()
        .is_ok_and(|a| a.get_info().device_type == wgpu::DeviceType::Cpu)
        && !std::env::var("NTC_GPU_BC7").is_ok_and(|v| v == "1");
    // Tests of generated HLSL and GLSL need their compilers (`langs.rs`).
    let tools_required = std::env::var("NTC_REQUIRE_SHADER_TOOLS").is_ok_and(|v| v == "1");
    let trials = tests
        .into_iter()
        .map(|(name, f)| match &available {
            Ok(_) if slow_here && transcode::BC7_TESTS.contains(&name) => {
                eprintln!("{name}: ignored on a CPU adapter (minutes a BC7 dispatch); NTC_GPU_BC7=1 runs it");
                Trial::test(name, f).with_ignored_flag(true)
            }
            Ok(_) => match langs::missing_tool(name) {
                Err(e) if tools_required => {
                    Trial::test(name, move || Err(format!("NTC_REQUIRE_SHADER_TOOLS=1: {e}").into()))
                }
                Err(e) => {
                    eprintln!("{name}: ignored: {e}");
                    Trial::test(name, move || Err(format!("skipped: {e}").into()))
                        .with_ignored_flag(true)
                }
                Ok(()) => Trial::test(name, f),
            },
            Err(e) if required => {
                let e = e.clone();
                Trial::test(name, move || Err(format!("NTC_REQUIRE_GPU=1: {e}").into()))
            }
            // Ignored; and if forced to run (`--include-ignored`) it fails rather than pass.
            Err(e) => {
                let e = e.clone();
                Trial::test(name, move || Err(format!("skipped: {e}").into()))
                    .with_ignored_flag(true)
            }
        })
        .collect();
    let conclusion = libtest_mimic::run(&args, trials);
    // The shared device is a static (never dropped). Let its queue finish, then leave without
    // the C library's exit handlers: Mesa's lavapipe tears its global state down there while
    // the device still holds it, and one CI run aborted in that teardown ("corrupted size vs.
    // prev_size", glibc) after every test had passed.
    if let Some(g) = GPU.get() {
        let _ = g.device.poll(wgpu::PollType::wait_indefinitely());
    }
    let code = if conclusion.has_failed() { 101 } else { 0 };
    {
        use std::io::Write as _;
        let _ = std::io::stdout().flush();
        let _ = std::io::stderr().flush();
    }
    unsafe extern "C" {
        fn _exit(status: i32) -> !;
    }
    // SAFETY: `_exit` ends the process at once; every test has finished and output is flushed.
    unsafe { _exit(code) }
}
