//! The viewer's headless mode on a real adapter (lavapipe in CI): the picture is lit, it
//! follows the light, accumulation resolves the stochastic noise towards software trilinear
//! filtering, every filter and view renders, and bad input is a clear error. Like the GPU
//! tests in `tests/gpu`, a machine without an adapter reports these as ignored, and
//! `NTC_REQUIRE_GPU=1` fails them instead.

use libtest_mimic::{Arguments, Failed, Trial};
use ntc_viewer::Shot;
use ntc_viewer::scene::{Filter, Light, Scene, View};

type Test = fn() -> Result<(), Failed>;

fn shot(scene: Scene, frames: u32) -> image::RgbaImage {
    ntc_viewer::screenshot(&Shot {
        material: None,
        reference: None,
        scene,
        size: (128, 72),
        frames,
        precision: None,
        bc: None,
    })
    .expect("screenshot")
    .0
}

/// Mean and standard deviation of the luma, in 8-bit steps.
fn luma_stats(img: &image::RgbaImage) -> (f64, f64) {
    let l: Vec<f64> = img
        .pixels()
        .map(|p| 0.2126 * f64::from(p[0]) + 0.7152 * f64::from(p[1]) + 0.0722 * f64::from(p[2]))
        .collect();
    let mean = l.iter().sum::<f64>() / l.len() as f64;
    let var = l.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / l.len() as f64;
    (mean, var.sqrt())
}

/// Mean absolute RGB difference, in 8-bit steps.
fn distance(a: &image::RgbaImage, b: &image::RgbaImage) -> f64 {
    let sum: u64 = a
        .pixels()
        .zip(b.pixels())
        .map(|(p, q)| (0..3).map(|i| u64::from(p[i].abs_diff(q[i]))).sum::<u64>())
        .sum();
    sum as f64 / f64::from(3 * a.width() * a.height())
}

fn lit_and_follows_the_light() -> Result<(), Failed> {
    let a = shot(Scene::default(), 2);
    let (mean, std) = luma_stats(&a);
    eprintln!("demo, default light: mean luma {mean:.1}, std {std:.1}");
    assert!(mean > 20.0, "too dark: mean luma {mean}");
    assert!(std > 5.0, "uniform: luma std {std}");
    let b = shot(
        Scene {
            light: Light {
                azimuth: 240.0,
                elevation: 15.0,
                ..Light::default()
            },
            ..Scene::default()
        },
        2,
    );
    let d = distance(&a, &b);
    eprintln!("light (60, 40) vs (240, 15): mean |difference| {d:.2} steps");
    assert!(d > 3.0, "the light barely changes the picture: {d}");
    Ok(())
}

const FRAMES: u32 = 64;
/// Stated bound: the accumulated stochastic picture against software trilinear, mean
/// absolute difference in 8-bit steps (lavapipe measured 0.74 at 64 frames, 4.0 at one).
const CONVERGED_BOUND: f64 = 1.5;

fn accumulation_converges_to_trilinear() -> Result<(), Failed> {
    let close = Scene {
        camera: ntc_viewer::scene::Camera {
            distance: 1.4,
            ..Default::default()
        },
        ..Scene::default()
    };
    let trilinear = shot(
        Scene {
            filter: Filter::Trilinear,
            ..close
        },
        1,
    );
    let one = shot(close, 1);
    let many = shot(close, FRAMES);
    let (d1, dn) = (distance(&one, &trilinear), distance(&many, &trilinear));
    eprintln!(
        "stochastic vs software trilinear, mean |difference| in 8-bit steps: 1 frame {d1:.2}, {FRAMES} frames {dn:.2}"
    );
    assert!(
        dn < 0.5 * d1,
        "accumulation does not reduce the noise: {d1} -> {dn}"
    );
    assert!(
        dn <= CONVERGED_BOUND,
        "{FRAMES} frames are {dn} steps from trilinear"
    );
    Ok(())
}

fn every_filter_and_view_renders() -> Result<(), Failed> {
    let views = [
        View::Lit,
        View::Mip,
        View::Semantic(ntc_wgpu::format::Semantic::Albedo),
    ];
    // The transcoded filter needs a BC transcode at load: its own test renders it.
    for filter in Filter::ALL.into_iter().filter(|&f| f != Filter::Transcoded) {
        let img = shot(
            Scene {
                filter,
                ..Scene::default()
            },
            1,
        );
        let (mean, std) = luma_stats(&img);
        eprintln!("{filter:?}: mean luma {mean:.1}, std {std:.1}");
        assert!(
            mean > 15.0 && std > 3.0,
            "{filter:?}: mean {mean}, std {std}"
        );
    }
    let mut seen = Vec::new();
    for view in views.into_iter().chain([View::Channel(6)]) {
        let img = shot(
            Scene {
                view,
                ..Scene::default()
            },
            1,
        );
        let (_, std) = luma_stats(&img);
        assert!(std > 3.0, "{view:?} is uniform");
        for (v, other) in &seen {
            assert!(distance(&img, other) > 1.0, "{view:?} looks like {v:?}");
        }
        seen.push((view, img));
    }
    Ok(())
}

fn bad_input_is_a_clear_error() -> Result<(), Failed> {
    let dir = std::env::temp_dir().join(format!("ntc-viewer-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let bad = dir.join("bad.ntc");
    std::fs::write(&bad, b"\x89NTC\r\n\x1a\nnot really")?;
    let out = dir.join("out.png");
    let run = |args: &[&std::ffi::OsStr]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_ntc-viewer"))
            .args(args)
            .output()
            .expect("run ntc-viewer")
    };
    let o = run(&[bad.as_os_str(), "--screenshot".as_ref(), out.as_os_str()]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("bad.ntc"), "{stderr}");
    assert!(!out.exists());
    // A reference folder whose files are not the material's size is refused, naming both
    // sizes: the demo's source files, written at 32x32 in a temporary folder.
    let (demo, _) = ntc_viewer::read_material(None)?;
    let t = &demo.texture_set;
    let small = dir.join("small-reference");
    std::fs::create_dir_all(&small)?;
    for source in &t.sources {
        image::RgbImage::from_pixel(32, 32, image::Rgb([128, 128, 128]))
            .save(small.join(&source.name))?;
    }
    let o = run(&[
        "--reference".as_ref(),
        small.as_os_str(),
        "--screenshot".as_ref(),
        out.as_os_str(),
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    let material_size = format!("{}x{}", t.width, t.height);
    assert!(
        stderr.contains("32x32") && stderr.contains(&material_size),
        "{stderr}"
    );
    assert!(!out.exists());
    let o = run(&["--size".as_ref(), "0x5".as_ref()]);
    assert_eq!(o.status.code(), Some(2));
    let o = run(&["--bc".as_ref(), "bc9".as_ref()]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("bc9") && stderr.contains("bc-high"),
        "{stderr}"
    );
    // A good run writes the PNG.
    let o = run(&[
        "--screenshot".as_ref(),
        out.as_os_str(),
        "--size".as_ref(),
        "64x36".as_ref(),
        "--frames".as_ref(),
        "1".as_ref(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(image::open(&out)?.width(), 64);
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// A material trained from PNG files in a folder, and the split view against those files.
fn split_view_shows_the_reference() -> Result<(), Failed> {
    use ntc_train::io::load::{LoadOptions, discover, load};
    let dir = std::env::temp_dir().join(format!("ntc-viewer-split-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let (w, h) = (48, 48);
    let colour = image::RgbImage::from_fn(w, h, |x, y| {
        image::Rgb([(x * 5) as u8, (y * 5) as u8, ((x + y) * 2) as u8])
    });
    colour.save(dir.join("Test_color.png"))?;
    let rough =
        image::GrayImage::from_fn(w, h, |x, _| image::Luma([if x < w / 2 { 60 } else { 200 }]));
    rough.save(dir.join("Test_roughness.png"))?;
    let options = LoadOptions::default();
    let data = load(&discover(&dir, &options)?, &options)?;
    let mut model =
        ntc_train::train::init_model(&data, &ntc_train::model::Shape::profile("1.0")?, 1);
    let config = ntc_train::train::TrainConfig {
        steps: Some(300),
        batch: 2048,
        threads: 2,
        ..Default::default()
    };
    ntc_train::train::train(&mut model, &data, &config, |_| {})?;
    let path = dir.join("test.ntc");
    ntc_train::material_from_model(&model, &data, vec![]).write_to_path(&path)?;
    let render = |split: Option<f32>| {
        ntc_viewer::screenshot(&Shot {
            material: Some(path.clone()),
            reference: Some(dir.clone()),
            scene: Scene {
                filter: Filter::Trilinear,
                split,
                ..Scene::default()
            },
            size: (128, 72),
            frames: 1,
            precision: None,
            bc: None,
        })
        .map(|r| r.0)
    };
    let plain = render(None)?;
    let split = render(Some(0.5))?;
    let half = |img: &image::RgbaImage, left: bool| {
        image::imageops::crop_imm(img, if left { 0 } else { 64 }, 0, 64, 72).to_image()
    };
    // The right half is the material as before; the left half is the reference files,
    // close to the material (it was trained on them) but not the same pixels.
    assert_eq!(half(&split, false), half(&plain, false));
    let d = distance(&half(&split, true), &half(&plain, true));
    eprintln!("split view: reference vs material on the left half, mean |difference| {d:.2} steps");
    assert!(d > 0.0 && d < 12.0, "reference half differs by {d} steps");
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// The demo with its network quantized to int8 (post-training, at the trainer's layer-0
/// scale and a fixed hidden-layer range), written to a file and opened as a user would: it
/// renders at `Precision::Int8` and close to the float picture.
fn int8_material_renders_like_its_float_twin() -> Result<(), Failed> {
    let (demo, _) = ntc_viewer::read_material(None)?;
    let mut int8 = demo.clone();
    int8.network = demo.network.to_int8(&[(128.0, 0), (40.0, -100)]);
    let dir = std::env::temp_dir().join(format!("ntc-viewer-int8-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let path = dir.join("demo_int8.ntc");
    int8.write_to_path(&path)?;
    let shot_of = |material: Option<std::path::PathBuf>| {
        ntc_viewer::screenshot(&Shot {
            material,
            reference: None,
            scene: Scene::default(),
            size: (128, 72),
            frames: 4,
            precision: None,
            bc: None,
        })
    };
    let float = shot_of(None)?.0;
    let quantized = shot_of(Some(path))?.0;
    let d = distance(&float, &quantized);
    let (mean, _) = luma_stats(&quantized);
    eprintln!("demo as int8 vs f16: mean |difference| {d:.2} steps, mean luma {mean:.1}");
    assert!(mean > 20.0, "too dark: mean luma {mean}");
    assert!(d < 4.0, "the int8 picture is {d} steps from the float one");
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// Stated bound: the demo transcoded to bc-medium (BC1 colour and normal, BC4 roughness and
/// AO) and sampled with the hardware trilinear sampler, against decode on load's RGBA8
/// textures through the same sampler, mean absolute difference of the lit picture in 8-bit
/// steps (lavapipe measured 1.84).
const TRANSCODED_BOUND: f64 = 3.0;

/// The filter "transcoded BC + hardware trilinear": the demo transcoded at load renders
/// close to its decoded textures, but not the same pixels (the BC step is real), and
/// without a profile the filter is refused.
fn transcoded_bc_looks_like_decode_on_load() -> Result<(), Failed> {
    let scene = |filter| Scene {
        filter,
        camera: ntc_viewer::scene::Camera {
            distance: 1.4,
            ..Default::default()
        },
        ..Scene::default()
    };
    let transcoded = |bc| {
        ntc_viewer::screenshot(&Shot {
            material: None,
            reference: None,
            scene: scene(Filter::Transcoded),
            size: (128, 72),
            frames: 1,
            precision: None,
            bc,
        })
    };
    let err = transcoded(None).expect_err("no BC profile");
    assert!(format!("{err:#}").contains("--bc"), "{err:#}");
    let bc = transcoded(Some(ntc_wgpu::format::bc::BcProfile::Medium))
        .map_err(|e| format!("{e:#}"))?
        .0;
    let textures = shot(scene(Filter::Textures), 1);
    let d = distance(&bc, &textures);
    let (mean, std) = luma_stats(&bc);
    eprintln!(
        "demo transcoded to bc-medium vs decode on load: mean |difference| {d:.2} steps; mean luma {mean:.1}, std {std:.1}"
    );
    assert!(mean > 15.0 && std > 3.0, "mean {mean}, std {std}");
    assert!(
        d > 0.0,
        "the BC picture is the decoded one: was it sampled?"
    );
    assert!(
        d < TRANSCODED_BOUND,
        "the BC picture is {d} steps from the decoded one"
    );
    Ok(())
}

fn main() {
    let args = Arguments::from_args();
    let tests: [(&str, Test); 7] = [
        (
            "transcoded_bc_looks_like_decode_on_load",
            transcoded_bc_looks_like_decode_on_load,
        ),
        (
            "int8_material_renders_like_its_float_twin",
            int8_material_renders_like_its_float_twin,
        ),
        (
            "split_view_shows_the_reference",
            split_view_shows_the_reference,
        ),
        ("lit_and_follows_the_light", lit_and_follows_the_light),
        (
            "accumulation_converges_to_trilinear",
            accumulation_converges_to_trilinear,
        ),
        (
            "every_filter_and_view_renders",
            every_filter_and_view_renders,
        ),
        ("bad_input_is_a_clear_error", bad_input_is_a_clear_error),
    ];
    let required = std::env::var("NTC_REQUIRE_GPU").is_ok_and(|v| v == "1");
    let available = ntc_viewer::headless_device().map(|_| ());
    if let Err(e) = &available {
        eprintln!(
            "{e:#}: viewer tests {}",
            if required {
                "fail (NTC_REQUIRE_GPU=1)"
            } else {
                "are skipped (ignored)"
            }
        );
    }
    let trials = tests
        .into_iter()
        .map(|(name, f)| match &available {
            Ok(()) => Trial::test(name, f),
            Err(e) => {
                let msg = format!("no GPU adapter: {e:#}");
                let t = Trial::test(name, move || Err(msg.clone().into()));
                if required {
                    t
                } else {
                    t.with_ignored_flag(true)
                }
            }
        })
        .collect();
    libtest_mimic::run(&args, trials).exit();
}
