//! `cargo run -p ntc-viewer [FILE.ntc]`: the viewer window, or `--screenshot OUT.png` for a
//! headless render. Built for `wasm32`, the same app in a web page (`ntc_viewer::web`).

#[cfg(target_arch = "wasm32")]
fn main() {
    ntc_viewer::web::start();
}

#[cfg(not(target_arch = "wasm32"))]
fn main() -> std::process::ExitCode {
    native::main()
}

#[cfg(not(target_arch = "wasm32"))]
mod native {
    use std::path::PathBuf;
    use std::process::ExitCode;

    use clap::Parser;
    use ntc_viewer::scene::{Camera, Filter, Light, Scene, View};
    use ntc_wgpu::Precision;
    use ntc_wgpu::format::bc::BcProfile;

    /// The runtime's decode precision for float materials.
    #[derive(Clone, Copy, Debug, clap::ValueEnum)]
    enum DecodePrecision {
        /// f16 arithmetic (needs the device's shader-f16).
        F16,
        /// f32 arithmetic (what a browser without shader-f16 runs).
        F32,
    }

    /// View a `.ntc` material on a GGX-lit quad, decoded per pixel on the GPU.
    #[derive(Debug, Parser)]
    #[command(version)]
    struct Args {
        /// The material (default: the built-in demo).
        file: Option<PathBuf>,
        /// The folder of the material's source textures, for a split view against them.
        #[arg(long)]
        reference: Option<PathBuf>,
        /// Render offscreen into this PNG and exit (no window).
        #[arg(long)]
        screenshot: Option<PathBuf>,
        /// Screenshot size, WxH.
        #[arg(long, default_value = "960x540", value_parser = parse_size)]
        size: (u32, u32),
        /// Frames to accumulate in the screenshot.
        #[arg(long, default_value_t = 32, value_parser = clap::value_parser!(u32).range(1..=4096))]
        frames: u32,
        /// Light direction: azimuth,elevation in degrees.
        #[arg(long, value_parser = parse_pair)]
        light: Option<(f32, f32)>,
        /// Camera: yaw,pitch,distance (degrees, degrees, quad half-widths).
        #[arg(long, value_parser = parse_triple)]
        camera: Option<(f32, f32, f32)>,
        /// Filter.
        #[arg(long, value_enum, default_value_t = Filter::Stochastic)]
        filter: Filter,
        /// What to show: lit, mip, albedo, normal, roughness, ao, metalness, height, channel:N.
        #[arg(long, default_value = "lit", value_parser = View::parse)]
        view: View,
        /// With --reference: the fraction of the width (from the left) showing the reference.
        #[arg(long)]
        split: Option<f32>,
        /// Decode precision of the screenshot's runtime for float materials (default: f16 where
        /// the device has it, else f32; int8 materials decode as int8).
        #[arg(long, value_enum)]
        precision: Option<DecodePrecision>,
        /// Also transcode the material to BC textures on the GPU at load (medium, high,
        /// high-normals, high-adaptive), for the filter "transcoded BC + hardware trilinear" (`--filter
        /// transcoded` alone transcodes to high-adaptive). Needs an adapter with BC textures.
        #[arg(long, value_parser = parse_bc)]
        bc: Option<BcProfile>,
    }

    fn parse_bc(s: &str) -> Result<BcProfile, String> {
        s.parse()
    }

    fn parse_size(s: &str) -> Result<(u32, u32), String> {
        let (w, h) = s.split_once('x').ok_or("expected WxH, e.g. 960x540")?;
        let p = |v: &str| v.parse::<u32>().map_err(|e| format!("{v:?}: {e}"));
        let (w, h) = (p(w)?, p(h)?);
        if !(1..=8192).contains(&w) || !(1..=8192).contains(&h) {
            return Err("each side must be 1..=8192".into());
        }
        Ok((w, h))
    }

    fn floats(s: &str, n: usize) -> Result<Vec<f32>, String> {
        let v: Vec<f32> = s
            .split(',')
            .map(|x| x.trim().parse::<f32>().map_err(|e| format!("{x:?}: {e}")))
            .collect::<Result<_, _>>()?;
        if v.len() != n || v.iter().any(|x| !x.is_finite()) {
            return Err(format!("expected {n} comma-separated numbers"));
        }
        Ok(v)
    }

    fn parse_pair(s: &str) -> Result<(f32, f32), String> {
        let v = floats(s, 2)?;
        Ok((v[0], v[1]))
    }

    fn parse_triple(s: &str) -> Result<(f32, f32, f32), String> {
        let v = floats(s, 3)?;
        Ok((v[0], v[1], v[2]))
    }

    pub(crate) fn main() -> ExitCode {
        let args = Args::parse();
        let mut scene = Scene {
            filter: args.filter,
            view: args.view,
            split: args.split.map(|s| s.clamp(0.0, 1.0)),
            ..Scene::default()
        };
        if let Some((azimuth, elevation)) = args.light {
            scene.light = Light {
                azimuth,
                elevation: elevation.clamp(-90.0, 90.0),
                ..scene.light
            };
        }
        if let Some((yaw, pitch, distance)) = args.camera {
            scene.camera = Camera {
                yaw,
                pitch,
                distance,
                ..scene.camera
            }
            .clamped();
        }
        let bc = args
            .bc
            .or((args.filter == Filter::Transcoded).then_some(BcProfile::HighAdaptive));
        if args.split.is_some() && args.reference.is_none() {
            eprintln!("error: --split needs --reference DIR");
            return ExitCode::from(2);
        }
        if let Some(out) = args.screenshot {
            let shot = ntc_viewer::Shot {
                material: args.file,
                reference: args.reference,
                scene,
                size: args.size,
                frames: args.frames,
                precision: args.precision.map(|p| match p {
                    DecodePrecision::F16 => Precision::F16,
                    DecodePrecision::F32 => Precision::F32,
                }),
                bc,
            };
            return match ntc_viewer::screenshot(&shot)
                .and_then(|(img, adapter)| ntc_viewer::write_png(&out, &img).map(|()| adapter))
            {
                Ok(adapter) => {
                    println!(
                        "wrote {} ({}x{}, {} frames, {adapter})",
                        out.display(),
                        args.size.0,
                        args.size.1,
                        args.frames
                    );
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {e:#}");
                    ExitCode::FAILURE
                }
            };
        }
        match ntc_viewer::app::run(args.file, args.reference, scene, bc) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("error: {e:#}");
                ExitCode::FAILURE
            }
        }
    }
}
