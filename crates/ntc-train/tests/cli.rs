//! The `ntc` command line end to end, on small generated material folders: loading
//! conventions, compress / info / decompress / eval, and clear failures on bad input.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use image::{ImageBuffer, Luma, Rgb, Rgba};

fn ntc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ntc"))
        .args(args)
        .output()
        .expect("run ntc")
}

/// `ntc compress INPUT -o OUT --steps STEPS --batch BATCH EXTRA...`: the short, reproducible
/// run the tests make their files with.
fn compress(input: &Path, out: &str, steps: u32, batch: u32, extra: &[&str]) -> Output {
    let (steps, batch) = (steps.to_string(), batch.to_string());
    let input = input.to_str().expect("a UTF-8 temporary path");
    let mut args = vec![
        "compress", input, "-o", out, "--steps", &steps, "--batch", &batch,
    ];
    args.extend_from_slice(extra);
    ntc(&args)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn assert_fails(o: &Output, needle: &str) {
    assert!(
        !o.status.success(),
        "expected failure, got success: {}",
        stdout(o)
    );
    let err = stderr(o);
    assert!(
        err.contains(needle),
        "stderr does not mention {needle:?}: {err}"
    );
}

struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> TempDir {
        let dir = std::env::temp_dir().join(format!("ntc-cli-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }

    fn path(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }

    fn s(&self, name: &str) -> String {
        self.path(name).display().to_string()
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A 32x32 material: sRGB colour, a DirectX normal map with a meaningless alpha, roughness
/// stored as grey RGB, and a 16-bit height map.
fn write_material(dir: &Path, size: u32) {
    let f = |x: u32, y: u32, k: f32| {
        let (u, v) = (x as f32 / size as f32, y as f32 / size as f32);
        (0.5 + 0.4 * (std::f32::consts::TAU * (u * k + v)).sin()).clamp(0.0, 1.0)
    };
    let q8 = |v: f32| (v * 255.0).round() as u8;
    ImageBuffer::from_fn(size, size, |x, y| {
        Rgb([q8(f(x, y, 1.0)), q8(f(y, x, 2.0)), q8(0.3)])
    })
    .save(dir.join("Test_color.png"))
    .unwrap();
    ImageBuffer::from_fn(size, size, |x, y| {
        Rgba([q8(f(x, y, 1.0)), q8(0.25 + 0.5 * f(y, x, 1.0)), 255, 7])
    })
    .save(dir.join("Test_normal.png"))
    .unwrap();
    ImageBuffer::from_fn(size, size, |x, y| {
        let g = q8(f(x, y, 3.0));
        Rgb([g, g, g])
    })
    .save(dir.join("Test_roughness.png"))
    .unwrap();
    ImageBuffer::from_fn(size, size, |x, y| Luma([(f(x, y, 0.5) * 65535.0) as u16]))
        .save(dir.join("Test_height.png"))
        .unwrap();
    // Not a map: must be ignored.
    std::fs::write(dir.join("README.txt"), "hello").unwrap();
}

#[test]
fn compress_info_decompress_eval_end_to_end() {
    let t = TempDir::new("e2e");
    let mat = t.path("mat");
    std::fs::create_dir_all(&mat).unwrap();
    write_material(&mat, 32);
    let out = t.s("mat.ntc");
    let o = compress(
        &mat,
        &out,
        150,
        512,
        &["--profile", "2.25", "--normal-y-down", "--threads", "2"],
    );
    assert!(o.status.success(), "compress failed: {}", stderr(&o));
    assert!(
        stdout(&o).contains("PSNR") && stdout(&o).contains("BPPC"),
        "{}",
        stdout(&o)
    );
    // Plain progress lines when stderr is not a terminal.
    assert!(stderr(&o).contains("step 150/150"), "{}", stderr(&o));

    let o = ntc(&["info", &out]);
    assert!(o.status.success(), "{}", stderr(&o));
    let info = stdout(&o);
    for needle in [
        "32 x 32",
        "8 channels",
        "color.r",
        "normal.y",
        "roughness",
        "height",
        "srgb",
        // Sources with sample format and inverted mask (the DirectX normal's green).
        "Test_normal.png",
        "3 components, u8, inverted g",
        "Test_height.png",
        "1 components, u16, inverted -",
        // Mappings, activations, latents as stored, and what the profile means.
        "scale ",
        " offset ",
        "activations   hardgelu, hardgelu, identity",
        "bytes as stored",
        "profile = 2.25",
        "not this file's BPPC",
    ] {
        assert!(info.contains(needle), "info lacks {needle:?}:\n{info}");
    }

    let o = ntc(&["eval", &out, mat.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let json: serde_json::Value = serde_json::from_str(&stdout(&o)).expect("one JSON object");
    for key in ["psnr", "bppc", "psnr_per_channel", "psnr_per_mip"] {
        assert!(json.get(key).is_some(), "eval --json lacks {key}: {json}");
    }
    let psnr = json["psnr"].as_f64().unwrap();
    assert!(psnr > 25.0, "PSNR {psnr}");
    assert_eq!(json["psnr_per_channel"].as_object().unwrap().len(), 8);
    // Mips down to 4x4: 32, 16, 8, 4.
    assert_eq!(json["psnr_per_mip"].as_array().unwrap().len(), 4);

    let dec = t.path("dec");
    let o = ntc(&[
        "decompress",
        &out,
        "-o",
        dec.to_str().unwrap(),
        "--all-mips",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The fast batched decoder, and what it did: 32^2 + 16^2 + ... + 1 texels, 6 mips.
    assert!(
        stdout(&o).contains("decoded 1365 texels (6 mips)") && stdout(&o).contains("M texels/s"),
        "{}",
        stdout(&o)
    );
    let color = image::open(dec.join("Test_color.png")).unwrap();
    assert_eq!(color.color(), image::ColorType::Rgb8);
    let height = image::open(dec.join("Test_height.png")).unwrap();
    assert_eq!(
        height.color(),
        image::ColorType::L16,
        "16-bit source comes back 16-bit"
    );
    let rough = image::open(dec.join("Test_roughness.png")).unwrap();
    assert_eq!(
        rough.color(),
        image::ColorType::L8,
        "grey map comes back grey"
    );
    assert!(dec.join("Test_color_mip5.png").is_file());
    // The DirectX green channel is restored: compare with the original.
    let orig = image::open(mat.join("Test_normal.png")).unwrap().to_rgb8();
    let back = image::open(dec.join("Test_normal.png")).unwrap().to_rgb8();
    let mean_err: f64 = orig
        .pixels()
        .zip(back.pixels())
        .map(|(a, b)| (f64::from(a[1]) - f64::from(b[1])).abs())
        .sum::<f64>()
        / 1024.0;
    assert!(
        mean_err < 12.0,
        "normal green differs by {mean_err} on average"
    );

    // Existing files are not replaced without --force.
    let o = ntc(&["decompress", &out, "-o", dec.to_str().unwrap()]);
    assert_fails(&o, "already exists");
    let o = ntc(&[
        "decompress",
        &out,
        "-o",
        dec.to_str().unwrap(),
        "--force",
        "--format",
        "exr",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(dec.join("Test_height.exr").is_file());
}

/// `--normal-z derived` (format 1.2): z is not trained but computed by the decoder, the CLI
/// says what it costs at best, `info` shows it, `eval` scores it and `decompress` writes it.
#[test]
fn a_derived_normal_z_is_reported_scored_and_written_back() {
    let t = TempDir::new("derived");
    let mat = t.path("mat");
    std::fs::create_dir_all(&mat).unwrap();
    write_material(&mat, 32);
    let out = t.s("mat.ntc");
    let run = |mode: &str| {
        compress(
            &mat,
            &out,
            30,
            256,
            &["--normal-y-down", "--normal-z", mode],
        )
    };
    let o = run("derived");
    assert!(o.status.success(), "compress failed: {}", stderr(&o));
    assert!(
        stderr(&o).contains("normal.z: derived from normal.x and normal.y")
            && stderr(&o).contains("dB (its best)"),
        "{}",
        stderr(&o)
    );
    let info = stdout(&ntc(&["info", &out]));
    assert!(
        info.contains(".ntc 1.2") && info.contains("unit-normal z of channels 3, 4"),
        "{info}"
    );
    let o = ntc(&["eval", &out, mat.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let json: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert!(json["psnr_per_channel"]["normal.z"].as_f64().unwrap() > 10.0);
    assert_eq!(json["psnr_per_channel"].as_object().unwrap().len(), 8);
    let dec = t.path("dec");
    let o = ntc(&["decompress", &out, "-o", dec.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The source's blue is 255 (a flat z); the derived z of mostly small x, y is near it.
    let back = image::open(dec.join("Test_normal.png")).unwrap().to_rgb8();
    let mean_blue = back.pixels().map(|p| f64::from(p[2])).sum::<f64>() / 1024.0;
    assert!(
        mean_blue > 200.0,
        "derived z written back as blue {mean_blue}"
    );
    // The default stores z as a trained channel (format 1.0).
    let o = run("stored");
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&ntc(&["info", &out])).contains(".ntc 1.0"));
    // A set without a normal map cannot derive one.
    std::fs::remove_file(mat.join("Test_normal.png")).unwrap();
    assert_fails(&run("derived"), "normal map");
}

/// `decompress --format ktx2|dds`: one block-compressed file per source map with its whole
/// mip chain, in the format the BC table gives it, holding the blocks of the in-memory encode.
#[test]
fn block_compressed_files_hold_every_mip_in_the_tables_formats() {
    use ntc_train::io::decompress::OutputFormat;
    use ntc_train::tools::baseline::BcProfile;
    use ntc_train::tools::baseline::bcfile::Supercompression;
    let t = TempDir::new("bcfiles");
    let mat = t.path("mat");
    std::fs::create_dir_all(&mat).unwrap();
    write_material(&mat, 32);
    let out = t.s("mat.ntc");
    let o = compress(&mat, &out, 30, 256, &[]);
    assert!(o.status.success(), "compress failed: {}", stderr(&o));
    let material = ntc_format::Material::read_from_path(&out, &Default::default()).unwrap();
    let decoded = ntc_train::decode(&material, ntc_train::Mips::All).mips;
    let dir = t.path("bc");
    for (format, bc, color) in [("ktx2", "medium", 132), ("dds", "high", 99)] {
        let o = ntc(&[
            "decompress",
            &out,
            "-o",
            dir.to_str().unwrap(),
            "--format",
            format,
            "--bc",
            bc,
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(stdout(&o).contains(&format!("bc-{bc}: ")), "{}", stdout(&o));
        let profile: BcProfile = bc.parse().unwrap();
        let (files, encoded) = ntc_train::tools::baseline::bcfile::bc_files(
            &material,
            &decoded,
            &dir,
            format.parse::<OutputFormat>().unwrap(),
            profile,
            Supercompression::DEFAULT,
        )
        .unwrap();
        let names: Vec<String> = files
            .iter()
            .map(|f| f.path.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        let ext = format;
        assert_eq!(
            names,
            ["color", "normal", "roughness", "height"].map(|m| format!("Test_{m}.{ext}"))
        );
        for (file, texture) in files.iter().zip(&encoded.textures) {
            let bytes = std::fs::read(&file.path).unwrap();
            assert_eq!(bytes, file.bytes, "{}", file.path.display());
            let (value, levels, blocks) = if format == "ktx2" {
                // Zstandard-supercompressed by default: each level inflates to its blocks.
                let r = ktx2::Reader::new(&bytes[..]).unwrap();
                let h = r.header();
                assert_eq!((h.pixel_width, h.pixel_height), (32, 32));
                let zstd = Some(ktx2::SupercompressionScheme::Zstandard);
                assert_eq!(h.supercompression_scheme, zstd);
                let blocks: Vec<u8> = r
                    .levels()
                    .flat_map(|l| zstd::decode_all(l.data).unwrap())
                    .collect();
                (h.format.unwrap().value(), h.level_count, blocks)
            } else {
                let d = ddsfile::Dds::read(&bytes[..]).unwrap();
                assert_eq!((d.get_width(), d.get_height()), (32, 32));
                let format = d.get_dxgi_format().unwrap() as u32;
                (
                    format,
                    d.get_num_mipmap_levels(),
                    d.get_data(0).unwrap().to_vec(),
                )
            };
            assert_eq!(levels, 6, "{}", file.path.display());
            assert_eq!(blocks, texture.mips.concat(), "{}", file.path.display());
            if texture.name == "Test_color.png" {
                assert_eq!(value, color);
            }
        }
        // Nothing on disk is replaced without --force.
        let o = ntc(&[
            "decompress",
            &out,
            "-o",
            dir.to_str().unwrap(),
            "--format",
            format,
        ]);
        assert_fails(&o, "already exists");
    }
    assert_fails(
        &ntc(&[
            "decompress",
            &out,
            "-o",
            dir.to_str().unwrap(),
            "--bc",
            "high",
        ]),
        "--format ktx2 or dds",
    );
    assert_fails(
        &ntc(&[
            "decompress",
            &out,
            "-o",
            dir.to_str().unwrap(),
            "--format",
            "ktx2",
            "--bc",
            "ultra",
        ]),
        "bc-medium, bc-high, bc-high-normals or bc-high-adaptive",
    );
    // --zstd: a level or none, for ktx2 only.
    let bad = [
        (vec!["--format", "dds", "--zstd", "3"], "add --format ktx2"),
        (vec!["--format", "ktx2", "--zstd", "99"], "not a zstd level"),
    ];
    for (extra, needle) in bad {
        let mut args = vec!["decompress", &out, "-o", dir.to_str().unwrap(), "--force"];
        args.extend(extra);
        assert_fails(&ntc(&args), needle);
    }
    let plain = t.path("plain");
    let o = ntc(&[
        "decompress",
        &out,
        "-o",
        plain.to_str().unwrap(),
        "--format",
        "ktx2",
        "--zstd",
        "none",
    ]);
    assert!(stdout(&o).contains(", none: "), "{}", stdout(&o));
    let bytes = std::fs::read(plain.join("Test_color.ktx2")).unwrap();
    let r = ktx2::Reader::new(&bytes[..]).unwrap();
    assert!(r.header().supercompression_scheme.is_none());
}

#[test]
fn manifests_declare_maps_explicitly() {
    let t = TempDir::new("manifest");
    write_material(&t.0, 16);
    std::fs::write(
        t.path("m.toml"),
        "normal_y_down = true\n\
         [[map]]\nfile = \"Test_color.png\"\nsemantic = \"albedo\"\n\
         [[map]]\nfile = \"Test_roughness.png\"\nsemantic = \"roughness\"\ncolor_space = \"linear\"\n",
    )
    .unwrap();
    let out = t.s("m.ntc");
    let o = compress(&t.path("m.toml"), &out, 5, 64, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let info = stdout(&ntc(&["info", &out]));
    assert!(info.contains("4 channels"), "{info}");
    let o = ntc(&["eval", &out, &t.s("m.toml"), "--json"]);
    assert!(
        o.status.success(),
        "eval against the manifest: {}",
        stderr(&o)
    );

    std::fs::write(
        t.path("bad.toml"),
        "[[map]]\nfile = \"Test_color.png\"\nsemantic = \"glitter\"\n",
    )
    .unwrap();
    assert_fails(&ntc(&["compress", &t.s("bad.toml"), "-o", &out]), "glitter");
    std::fs::write(
        t.path("typo.toml"),
        "[[map]]\nfile = \"x.png\"\nsemantik = \"albedo\"\n",
    )
    .unwrap();
    assert_fails(
        &ntc(&["compress", &t.s("typo.toml"), "-o", &out]),
        "typo.toml",
    );
}

#[test]
fn bad_input_fails_with_a_message_naming_the_problem() {
    let t = TempDir::new("bad");
    let mat = t.path("mat");
    std::fs::create_dir_all(&mat).unwrap();
    write_material(&mat, 16);
    let m = mat.to_str().unwrap();
    let out = t.s("out.ntc");

    assert_fails(&ntc(&["compress", &t.s("missing"), "-o", &out]), "missing");
    assert_fails(
        &ntc(&["compress", m, "-o", &out, "--profile", "3"]),
        "unknown profile",
    );
    assert_fails(
        &ntc(&["compress", m, "-o", &out, "--steps", "0"]),
        "--steps",
    );
    assert_fails(
        &ntc(&["compress", m, "-o", &out, "--time-budget=-1"]),
        "--time-budget",
    );
    assert_fails(&ntc(&["compress", m, "-o", &out, "--b0", "3"]), "b0");
    assert_fails(&ntc(&["compress", m, "-o", &out, "--bppc", "0"]), "rate");
    assert_fails(
        &ntc(&["compress", m, "-o", &out, "--bppc", "2", "--c0", "4"]),
        "--c0",
    );
    // A rate no shape reaches for this small set: what it can reach is named.
    assert_fails(
        &ntc(&["compress", m, "-o", &out, "--bppc", "0.5", "--steps", "1"]),
        "run from",
    );
    // The output may not be one of the inputs.
    let color = mat.join("Test_color.png");
    let before = std::fs::read(&color).unwrap();
    assert_fails(
        &ntc(&["compress", m, "-o", color.to_str().unwrap()]),
        "input",
    );
    assert_eq!(std::fs::read(&color).unwrap(), before, "input untouched");

    // Maps of different sizes name the files, unless --resize.
    ImageBuffer::from_fn(8, 8, |_, _| Luma([9u8]))
        .save(mat.join("Test_ao.png"))
        .unwrap();
    assert_fails(
        &ntc(&["compress", m, "-o", &out, "--steps", "2"]),
        "Test_ao.png is 8x8",
    );
    let o = compress(Path::new(m), &out, 2, 64, &["--resize"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // --max-size downsamples the whole set (aspect kept); 0 is refused.
    let o = compress(Path::new(m), &out, 2, 64, &["--resize", "--max-size", "16"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let info = stdout(&ntc(&["info", &out]));
    assert!(info.contains("16 x 16"), "{info}");
    assert_fails(
        &ntc(&["compress", m, "-o", &out, "--max-size", "0"]),
        "max-size",
    );

    // An unreadable image names the file.
    std::fs::write(mat.join("Test_metalness.png"), b"not a png").unwrap();
    assert_fails(
        &ntc(&["compress", m, "-o", &out, "--resize"]),
        "Test_metalness.png",
    );

    // Invalid .ntc files.
    std::fs::write(t.path("junk.ntc"), b"definitely not ntc").unwrap();
    assert_fails(&ntc(&["info", &t.s("junk.ntc")]), "not a valid .ntc");
    assert_fails(&ntc(&["eval", &t.s("junk.ntc"), m]), "junk.ntc");
    assert_fails(
        &ntc(&["decompress", &t.s("nope.ntc"), "-o", &t.s("d")]),
        "nope.ntc",
    );
    // An empty folder.
    let empty = t.path("empty");
    std::fs::create_dir_all(&empty).unwrap();
    assert_fails(
        &ntc(&["compress", empty.to_str().unwrap(), "-o", &out]),
        "no material maps",
    );
}

#[test]
fn tga_and_exr_maps_load() {
    let t = TempDir::new("formats");
    let mat = t.path("mat");
    std::fs::create_dir_all(&mat).unwrap();
    ImageBuffer::from_fn(16, 16, |x, y| Rgb([(x * 16) as u8, (y * 16) as u8, 128u8]))
        .save(mat.join("T_albedo.tga"))
        .unwrap();
    let height = ImageBuffer::from_fn(16, 16, |x, y| {
        let v = (x + y) as f32 / 30.0;
        Rgb([v, v, v])
    });
    image::DynamicImage::ImageRgb32F(height)
        .save(mat.join("T_displacement.exr"))
        .unwrap();
    let out = t.s("t.ntc");
    let o = compress(&mat, &out, 60, 256, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let info = stdout(&ntc(&["info", &out]));
    assert!(
        info.contains("4 channels") && info.contains("T_displacement.exr"),
        "{info}"
    );
    let o = ntc(&["eval", &out, mat.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let json: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert!(
        json["psnr_per_channel"]["height"].as_f64().unwrap() > 20.0,
        "{json}"
    );
    // The float source comes back as EXR float on request.
    let dec = t.path("dec");
    let o = ntc(&[
        "decompress",
        &out,
        "-o",
        dec.to_str().unwrap(),
        "--format",
        "exr",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let back = image::open(dec.join("T_displacement.exr"))
        .unwrap()
        .to_rgb32f();
    let mean_err: f32 = back
        .enumerate_pixels()
        .map(|(x, y, p)| (p[0] - (x + y) as f32 / 30.0).abs())
        .sum::<f32>()
        / 256.0;
    // The value path through EXR (a few training steps: not a quality check).
    assert!(mean_err < 0.1, "height differs by {mean_err} on average");
}

#[test]
fn eval_baseline_measures_bc_profiles_by_the_same_definitions() {
    let t = TempDir::new("bc");
    let mat = t.path("mat");
    std::fs::create_dir_all(&mat).unwrap();
    write_material(&mat, 32);
    let run = |profile: &str| {
        let o = ntc(&[
            "eval",
            "--baseline",
            profile,
            mat.to_str().unwrap(),
            "--json",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        serde_json::from_str::<serde_json::Value>(&stdout(&o)).expect("one JSON object")
    };
    let medium = run("bc-medium");
    let high = run("bc-high");
    let formats = |j: &serde_json::Value| -> Vec<(String, String)> {
        j["textures"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| {
                let name = t["map"].as_str().unwrap();
                (name.to_string(), t["format"].as_str().unwrap().to_string())
            })
            .collect()
    };
    let has = |j: &serde_json::Value, map: &str, format: &str| {
        formats(j).contains(&(map.to_string(), format.to_string()))
    };
    assert!(has(&medium, "Test_color.png", "BC1"), "{medium}");
    assert!(has(&medium, "Test_normal.png", "BC7"));
    assert!(has(&medium, "Test_roughness.png", "BC4"));
    assert!(has(&medium, "Test_height.png", "BC4"));
    assert!(has(&high, "Test_color.png", "BC7"), "{high}");
    for (j, divisor) in [(&medium, 3.0), (&high, 4.0)] {
        // Every block of every mip (32, 16, 8, 4, 2, 1: 64 + 16 + 4 + 1 + 1 + 1 blocks).
        let block_bytes: u64 = formats(j)
            .iter()
            .map(|(_, f)| if f == "BC1" || f == "BC4" { 8 } else { 16 })
            .sum();
        let bytes = j["bytes"].as_u64().unwrap();
        assert_eq!(bytes, block_bytes * 87);
        let sum: u64 = j["textures"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t["bytes"].as_u64().unwrap())
            .sum();
        assert_eq!(sum, bytes);
        let bppc = j["bppc"].as_f64().unwrap();
        assert!((bppc - bytes as f64 * 8.0 / (32.0 * 32.0 * 8.0)).abs() < 1e-9);
        // The figure NTC aims at: a third of BC medium's bits, a quarter of BC high's.
        let aim = j["ntc_target_bppc"].as_f64().unwrap();
        assert!((aim - bppc / divisor).abs() < 1e-12, "{aim} of {bppc}");
        let psnr = j["psnr"].as_f64().unwrap();
        assert!(psnr > 25.0 && psnr < 80.0, "PSNR {psnr}");
        assert_eq!(j["psnr_per_channel"].as_object().unwrap().len(), 8);
        assert_eq!(j["psnr_per_mip"].as_array().unwrap().len(), 4);
    }
    let colour = |j: &serde_json::Value| j["psnr_per_channel"]["color.g"].as_f64().unwrap();
    assert!(colour(&high) > colour(&medium), "BC7 colour beats BC1");
    // The table form names the textures too.
    let o = ntc(&["eval", "--baseline", "bc-high", mat.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("Test_normal.png") && stdout(&o).contains("BC7"));
    assert!(
        stdout(&o).contains("NTC's aim, a quarter of these bits"),
        "{}",
        stdout(&o)
    );

    // Misuse is named.
    let o = ntc(&[
        "eval",
        "--baseline",
        "bc-medium",
        "x.ntc",
        mat.to_str().unwrap(),
    ]);
    assert_fails(&o, "give only MATERIAL");
    let o = ntc(&["eval", "x.ntc"]);
    assert_fails(&o, "missing MATERIAL");
    let o = ntc(&["eval", "--baseline", "bc-ultra", mat.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let o = ntc(&["eval", "--baseline", "bc-high", &t.s("absent")]);
    assert_fails(&o, "absent");
}

/// A 32x32 material folder `Small` in `t`, and `ntc report` on it into `t/out` with the
/// arguments that follow (a quick profile 0.2 run of `steps` steps at batch 256).
fn small_report(t: &TempDir, steps: &str) -> (PathBuf, PathBuf, impl Fn(&[&str]) -> Output) {
    let mat = t.path("Small");
    std::fs::create_dir_all(&mat).unwrap();
    write_material(&mat, 32);
    let out = t.path("out");
    let (m, o) = (mat.clone(), out.clone());
    let steps = steps.to_string();
    let run = move |extra: &[&str]| {
        let (m, o) = (m.to_str().unwrap(), o.to_str().unwrap());
        let mut a = vec!["report", m, "-o", o, "--profiles", "0.2", "--steps", &steps];
        a.extend_from_slice(&["--batch", "256"]);
        a.extend_from_slice(extra);
        ntc(&a)
    };
    (mat, out, run)
}

#[test]
fn report_runs_codecs_and_agrees_with_eval() {
    let t = TempDir::new("report");
    let (mat, out, report) = small_report(&t, "40");
    let args = |extra: &[&str]| {
        let mut a = vec!["--baselines", "bc-medium", "--time-budget", "20"];
        a.extend_from_slice(extra);
        report(&a)
    };
    let o = args(&[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("[2/2] Small NTC 0.2"), "{}", stderr(&o));
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    for needle in [
        "## Mean over the sets",
        "| BC medium | 1 |",
        "| NTC 0.2 | 1 |",
        "| Small | 32x32, 8 | NTC 0.2 |",
        "## NTC against BC medium",
        "**Small**",
        "| codec | color.r | color.g | color.b | normal.x",
    ] {
        assert!(md.contains(needle), "report.md lacks {needle:?}:\n{md}");
    }
    let plot = image::open(out.join("rd.png")).unwrap();
    assert_eq!((plot.width(), plot.height()), (1200, 800));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let rows = json["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2);
    assert_eq!(rows[1]["codec"]["kind"], "ntc");
    assert_eq!(rows[1]["steps"], 40);

    // The kept .ntc file measures the same with `ntc eval`, and the BC row the same as
    // `ntc eval --baseline`.
    let file = out.join("ntc").join("Small_0.2.ntc");
    let o = ntc(&[
        "eval",
        file.to_str().unwrap(),
        mat.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let e: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert!((e["psnr"].as_f64().unwrap() - rows[1]["psnr"].as_f64().unwrap()).abs() < 1e-9);
    assert_eq!(e["bytes"], rows[1]["bytes"]);
    // `ntc eval --baseline PROFILE SET --json`, parsed.
    let bc = |profile: &str, set: &std::path::Path| -> serde_json::Value {
        let o = ntc(&[
            "eval",
            "--baseline",
            profile,
            set.to_str().unwrap(),
            "--json",
        ]);
        serde_json::from_str(&stdout(&o)).unwrap()
    };
    let b = bc("bc-medium", &mat);
    assert!((b["psnr"].as_f64().unwrap() - rows[0]["psnr"].as_f64().unwrap()).abs() < 1e-9);
    assert_eq!(b["bytes"], rows[0]["bytes"]);

    // Nothing is replaced without --force; bad sets fail before any work.
    assert_fails(&args(&[]), "already exists");

    // At a third of BC medium's rate and a quarter of BC high's: the BC profiles are
    // encoded for them though no baseline is asked for, and each NTC file is within the
    // rate tolerance of the figure `eval` gives (on a set large enough for that rate: at
    // 32^2 the network alone is 12 BPPC).
    let big = t.path("Big");
    std::fs::create_dir_all(&big).unwrap();
    write_material(&big, 256);
    let (medium, high) = (bc("bc-medium", &big), bc("bc-high", &big));
    let third = t.path("third");
    let o = ntc(&[
        "report",
        big.to_str().unwrap(),
        "-o",
        third.to_str().unwrap(),
        "--profiles",
        "",
        "--baselines",
        "",
        "--third-of-bc-medium",
        "--quarter-of-bc-high",
        "--time-budget",
        "20",
        "--steps",
        "20",
        "--batch",
        "256",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("[3/4] Big NTC 1/3 BC medium")
            && stderr(&o).contains("[4/4] Big NTC 1/4 BC high"),
        "{}",
        stderr(&o)
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(third.join("results.json")).unwrap())
            .unwrap();
    let rows = json["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 4);
    assert_eq!(rows[0]["codec"]["profile"], "bc-medium");
    assert_eq!(rows[1]["codec"]["profile"], "bc-high");
    for (row, label, bc, tag) in [
        (&rows[2], "1/3 BC medium", &medium, "third-bc-medium"),
        (&rows[3], "1/4 BC high", &high, "quarter-bc-high"),
    ] {
        assert_eq!(row["codec"]["profile"], label);
        let aim = bc["ntc_target_bppc"].as_f64().unwrap();
        let got = row["bppc"].as_f64().unwrap();
        assert!(
            (got / aim - 1.0).abs() <= 0.02,
            "{label}: {got} BPPC for {aim}"
        );
        assert!(third.join("ntc").join(format!("Big_{tag}.ntc")).exists());
    }
    assert!(
        (high["ntc_target_bppc"].as_f64().unwrap() * 4.0 - high["bppc"].as_f64().unwrap()).abs()
            < 1e-9
    );
    let md = std::fs::read_to_string(third.join("report.md")).unwrap();
    assert!(md.contains("--profiles '' --baselines ''"), "{md}");
    assert!(md.contains("| Big | "), "{md}");
    assert!(
        md.contains("NTC 1/4 BC high: trained for a quarter of each set's bc-high BPPC"),
        "{md}"
    );
    // Against BC high, the quarter's row is at a quarter of its size.
    let high_table = &md[md
        .find("## NTC against BC high")
        .expect("the BC high section")..];
    let big_row = high_table
        .lines()
        .find(|l| l.starts_with("| Big |"))
        .unwrap();
    let quarter: f64 = big_row
        .split('|')
        .nth(3)
        .unwrap()
        .split(" at ")
        .nth(1)
        .unwrap()
        .trim()
        .trim_end_matches('x')
        .parse()
        .unwrap();
    assert!((quarter - 0.25).abs() <= 0.011, "{big_row}");
    let o = ntc(&[
        "report",
        mat.to_str().unwrap(),
        &t.s("Missing"),
        "-o",
        &t.s("out2"),
    ]);
    assert_fails(&o, "Missing");
    assert!(!t.path("out2").exists(), "no output for a failed start");
    let o = ntc(&[
        "report",
        mat.to_str().unwrap(),
        "-o",
        &t.s("out3"),
        "--profiles",
        "0.7",
    ]);
    assert_fails(&o, "0.7");
}

#[test]
fn report_measures_basis_and_transcodes_at_both_rates_and_resumes() {
    let t = TempDir::new("report-basis");
    let (mat, out, small) = small_report(&t, "20");
    let report = |extra: &[&str]| {
        let mut a = vec!["--baselines", "basis-uastc,basis-etc1s"];
        a.extend_from_slice(&["--transcode", "bc-high-adaptive"]);
        a.extend_from_slice(extra);
        small(&a)
    };
    let rows_of = || -> Vec<serde_json::Value> {
        let text = std::fs::read_to_string(out.join("results.json")).unwrap();
        let json: serde_json::Value = serde_json::from_str(&text).unwrap();
        json["rows"].as_array().unwrap().clone()
    };
    let o = report(&[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("[4/4] Small NTC 0.2 -> BC high-adaptive"),
        "{}",
        stderr(&o)
    );
    let rows = rows_of();
    let kinds: Vec<&str> = rows
        .iter()
        .map(|r| r["codec"]["kind"].as_str().unwrap())
        .collect();
    assert_eq!(kinds, ["basis", "basis", "ntc", "transcoded"]);
    let num = |r: &serde_json::Value, k: &str| r[k].as_f64().unwrap();
    // NTC: on disk its file, in memory its latents and weights (less than the file);
    // transcoded: on disk the same file, in memory BC blocks; Basis: the blocks in memory.
    let (ntc_row, transcoded) = (&rows[2], &rows[3]);
    assert_eq!(ntc_row["disk_bytes"], ntc_row["bytes"]);
    assert!(num(ntc_row, "memory_bytes") < num(ntc_row, "bytes"));
    assert_eq!(transcoded["disk_bytes"], ntc_row["bytes"]);
    assert_eq!(transcoded["memory_bytes"], transcoded["bytes"]);
    for r in &rows[..2] {
        assert_eq!(r["disk_bytes"], r["bytes"]);
        assert!(num(r, "psnr") > 20.0 && num(r, "seconds") > 0.0, "{r}");
    }
    for f in ["rd.png", "rd-disk.png", "rd-memory.png"] {
        let plot = image::open(out.join(f)).unwrap();
        assert_eq!((plot.width(), plot.height()), (1200, 800), "{f}");
    }
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("## On disk and in GPU memory"), "{md}");
    assert!(
        md.contains("| Basis UASTC | 1 |") && md.contains("basisu 1.16"),
        "{md}"
    );

    // `ntc eval --baseline basis-uastc` measures the same.
    let o = ntc(&[
        "eval",
        "--baseline",
        "basis-uastc",
        mat.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let e: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert!((num(&e, "psnr") - num(&rows[0], "psnr")).abs() < 1e-9);
    assert_eq!(e["disk_bytes"], rows[0]["disk_bytes"]);
    assert_eq!(e["memory_bytes"], rows[0]["memory_bytes"]);
    // Other settings: more RDO ships fewer bytes, none more; a higher ETC1S quality measures
    // better; a setting without its baseline, or out of range, is refused.
    let eval = |extra: &[&str]| {
        let mut a = vec!["eval", mat.to_str().unwrap(), "--json"];
        a.extend_from_slice(extra);
        let o = ntc(&a);
        assert!(o.status.success(), "{}", stderr(&o));
        serde_json::from_str::<serde_json::Value>(&stdout(&o)).unwrap()
    };
    let uastc = ["--baseline", "basis-uastc", "--uastc-rdo"];
    let more = eval(&[&uastc[..], &["8"]].concat());
    let none = eval(&[&uastc[..], &["none"]].concat());
    assert!(num(&more, "disk_bytes") < num(&e, "disk_bytes"));
    assert!(num(&none, "disk_bytes") > num(&e, "disk_bytes"));
    let best = eval(&["--baseline", "basis-etc1s", "--etc1s-quality", "255"]);
    assert!(num(&best, "psnr") > num(&rows[1], "psnr"));
    let bad = ["--baseline", "bc-medium", "--uastc-rdo", "2"];
    assert_fails(
        &ntc(&[&["eval", mat.to_str().unwrap()], &bad[..]].concat()),
        "goes with",
    );
    let o = ntc(&[
        "eval",
        "--baseline",
        "basis-uastc",
        "--uastc-rdo",
        "99",
        mat.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));

    // --resume measures the kept file instead of training it again: the same figures and
    // training time, the file untouched.
    let file = out.join("ntc").join("Small_0.2.ntc");
    let before = std::fs::read(&file).unwrap();
    let modified = std::fs::metadata(&file).unwrap().modified().unwrap();
    let o = report(&["--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let again = rows_of();
    assert_eq!(again[2]["psnr"], rows[2]["psnr"]);
    assert_eq!(again[2]["seconds"], rows[2]["seconds"]);
    assert_eq!(again[2]["steps"], 20);
    assert_eq!(again[3]["psnr"], rows[3]["psnr"]);
    assert_eq!(std::fs::read(&file).unwrap(), before);
    assert_eq!(
        std::fs::metadata(&file).unwrap().modified().unwrap(),
        modified
    );
    // A kept file trained with other settings is refused, and left as it is.
    let o = report(&["--resume", "--seed", "7"]);
    assert_fails(
        &o,
        "kept 0.2 file was trained with seed 1, and this report asks for 7",
    );
    assert_eq!(std::fs::read(&file).unwrap(), before);
}

#[test]
fn a_closed_stdout_does_not_stop_the_work() {
    // `ntc decompress ... | head -1`: the reader goes away before the lines are written.
    let t = TempDir::new("pipe");
    let mat = t.path("mat");
    std::fs::create_dir_all(&mat).unwrap();
    write_material(&mat, 16);
    let file = t.s("m.ntc");
    let o = compress(&mat, &file, 5, 64, &["--profile", "0.2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let mut child = Command::new(env!("CARGO_BIN_EXE_ntc"))
        .args(["decompress", &file, "-o", &t.s("dec"), "--all-mips"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!String::from_utf8_lossy(&out.stderr).contains("panicked"));
    assert!(t.path("dec").join("Test_height_mip4.png").is_file());
}

const GOLDEN: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/data/golden.ntc");

fn golden() -> ntc_format::Material {
    ntc_format::Material::read_from_path(GOLDEN, &ntc_format::Limits::default()).unwrap()
}

#[test]
fn info_shows_mappings_masks_formats_activations_and_latent_bytes_as_stored() {
    let o = ntc(&["info", GOLDEN]);
    assert!(o.status.success(), "{}", stderr(&o));
    let info = stdout(&o);
    for needle in [
        "13 x 7, 4 mips, 6 channels, Wrap addressing",
        "golden_normal.png",
        "3 components, u8, inverted g",
        "1 components, u16, inverted -",
        "albedo.r",
        "scale 0.25 offset 0.5",
        "activations   hardgelu, hardgelu, identity",
        // 224 + 96 + 64 + 3 bits; the last grid's 3 bits take a byte and pad to 4.
        "387 bits: 49 bytes packed, 52 bytes as stored (each grid padded to 4 bytes)",
    ] {
        assert!(info.contains(needle), "info lacks {needle:?}:\n{info}");
    }
}

#[test]
fn decompress_writes_an_unmapped_component_as_one_whatever_its_inverted_bit() {
    let t = TempDir::new("unmapped");
    let mut m = golden();
    // golden_normal.png has 3 components; channels map x and y. Mark z inverted too.
    assert_eq!(m.texture_set.sources[1].inverted, 0b010);
    m.texture_set.sources[1].inverted = 0b110;
    let file = t.s("m.ntc");
    m.write_to_path(&file).unwrap();
    let o = ntc(&["decompress", &file, "-o", &t.s("out")]);
    assert!(o.status.success(), "{}", stderr(&o));
    let normal = image::open(t.path("out").join("golden_normal.png"))
        .unwrap()
        .into_rgb8();
    assert!(normal.pixels().all(|p| p[2] == 255), "z is written as 1.0");
    // The mapped, inverted green is 1 - v: the decode of the unmodified file agrees.
    let decoded = ntc_train::decode(&golden(), ntc_train::Mips::All).mips;
    let y = decoded[0][4]; // texel (0, 0), channel normal.y
    assert_eq!(normal.get_pixel(0, 0)[1], ((1.0 - y) * 255.0).round() as u8);
}

#[test]
fn decompress_refuses_two_sources_that_would_write_one_file() {
    let t = TempDir::new("collide");
    let mut m = golden();
    m.texture_set.sources[0].name = "maps.png".into();
    m.texture_set.sources[1].name = "maps.tga".into();
    let file = t.s("m.ntc");
    m.write_to_path(&file).unwrap();
    assert_fails(
        &ntc(&["decompress", &file, "-o", &t.s("out")]),
        "would both be written",
    );
    assert!(!t.path("out").join("maps.png").exists(), "nothing written");
}

/// Images found by `fuzz/` (`load_image`): each file is the target's input, one byte that
/// says how the map is read, then the image. Loading must not panic, and what loads must be
/// stored values in `[0, 1]`.
#[test]
fn image_regressions_load_cleanly() {
    use ntc_train::io::load::{LoadOptions, MapKind, MapSpec, load};
    let dir = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../tests/data/regressions/images"
    );
    let t = TempDir::new("image-regressions");
    let (mut count, mut loaded) = (0, 0);
    for entry in std::fs::read_dir(dir).expect("tests/data/regressions/images") {
        let input = std::fs::read(entry.unwrap().path()).unwrap();
        let (&how, image) = input.split_first().expect("a how byte");
        // As in fuzz/fuzz_targets/load_image.rs.
        let ext = ["png", "jpg", "tga", "exr"][usize::from(how >> 4 & 3)];
        let path = t.path(&format!("map{count}.{ext}"));
        std::fs::write(&path, image).unwrap();
        let spec = MapSpec {
            path,
            kind: if how & 0x40 != 0 {
                MapKind::Normal
            } else {
                MapKind::Roughness
            },
            channels: usize::from(how & 3) + 1,
            color_space: if how & 4 != 0 {
                ntc_format::ColorSpace::Srgb
            } else {
                ntc_format::ColorSpace::Linear
            },
            inverted: if how & 8 != 0 { 0b010 } else { 0 },
        };
        let options = LoadOptions {
            normal_y_down: how & 8 != 0,
            resize: false,
            max_size: (how & 0x80 != 0).then_some(5),
            ..LoadOptions::default()
        };
        if let Ok(set) = load(&[spec], &options) {
            for mip in &set.mips {
                assert!(mip.data.iter().all(|v| (0.0..=1.0).contains(v)));
            }
            loaded += 1;
        }
        count += 1;
    }
    // nan-in-exr.bin is a valid EXR: it must load (its NaN stored as 0).
    assert!(
        count >= 1 && loaded >= 1,
        "{count} regression images, {loaded} loaded"
    );
}

/// The record `ntc batch` wrote for `name` in `dir`.
fn batch_record(dir: &Path, name: &str) -> serde_json::Value {
    let bytes = std::fs::read(dir.join(format!("{name}.json")))
        .unwrap_or_else(|e| panic!("{name}.json: {e}"));
    serde_json::from_slice(&bytes).unwrap()
}

#[test]
fn batch_compresses_a_library_skips_what_is_done_and_records_failures() {
    let t = TempDir::new("batch");
    let lib = t.path("lib");
    for name in ["a", "b", "c"] {
        std::fs::create_dir_all(lib.join(name)).unwrap();
        write_material(&lib.join(name), 16);
    }
    // Not a material: recorded as failed; the others go on.
    std::fs::create_dir_all(lib.join("broken")).unwrap();
    std::fs::write(lib.join("broken/notes.txt"), "no maps here").unwrap();
    let out = t.path("out");
    let lib_s = lib.display().to_string();
    let out_s = out.display().to_string();
    let common = ["--steps", "20", "--batch", "256", "--threads", "1"];
    let batch = |extra: &[&str]| {
        let mut args = vec!["batch", lib_s.as_str(), "-o", out_s.as_str()];
        args.extend(common);
        args.extend(extra);
        ntc(&args)
    };
    let o = batch(&["--jobs", "2"]);
    assert_eq!(
        o.status.code(),
        Some(1),
        "one material failed: {}",
        stderr(&o)
    );
    assert!(stderr(&o).contains("broken: FAILED"), "{}", stderr(&o));
    for name in ["a", "b", "c"] {
        let r = batch_record(&out, name);
        assert_eq!(r["status"], "ok", "{r}");
        assert_eq!(r["measurement"]["steps"], 20, "{r}");
        let bytes = std::fs::read(out.join(format!("{name}.ntc"))).unwrap();
        assert_eq!(r["bytes"], bytes.len() as u64);
        ntc_format::Material::from_bytes(&bytes, &ntc_format::Limits::default()).unwrap();
        assert!(r["psnr"].as_f64().unwrap() > 10.0, "{r}");
    }
    let broken = batch_record(&out, "broken");
    assert_eq!(broken["status"], "failed");
    assert!(
        broken["error"].as_str().unwrap().contains("broken"),
        "{broken}"
    );
    assert!(!out.join("broken.ntc").exists());
    // A whole-library run writes the summary.
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(
        (summary["materials"].as_u64(), summary["ok"].as_u64()),
        (Some(4), Some(3))
    );
    let md = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        md.contains("| a | ok |") && md.contains("| broken | failed"),
        "{md}"
    );

    // A rerun does nothing for what is done; a changed input is made again.
    let before: Vec<Vec<u8>> = ["a", "b", "c"]
        .iter()
        .map(|n| std::fs::read(out.join(format!("{n}.json"))).unwrap())
        .collect();
    image::GrayImage::from_pixel(16, 16, Luma([9]))
        .save(lib.join("b/Test_roughness.png"))
        .unwrap();
    let o = batch(&[]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.contains("a: up to date, skipped") && err.contains("c: up to date, skipped"),
        "{err}"
    );
    assert!(err.contains("b: compressing"), "{err}");
    for (i, n) in ["a", "b", "c"].iter().enumerate() {
        let now = std::fs::read(out.join(format!("{n}.json"))).unwrap();
        assert_eq!(now == before[i], *n != "b", "{n}'s record");
    }
    // Other settings are other outputs.
    let o = batch(&["--seed", "3"]);
    assert!(stderr(&o).contains("a: compressing"), "{}", stderr(&o));

    // Two shards split the library and write disjoint outputs; --summarize merges them.
    let sharded = t.path("sharded");
    let sharded_s = sharded.display().to_string();
    // Sorted: a, b, broken, c; shard 0 has a and broken (it fails), shard 1 b and c.
    for (shard, code) in [("0/2", 1), ("1/2", 0)] {
        let mut args = vec![
            "batch",
            lib_s.as_str(),
            "-o",
            sharded_s.as_str(),
            "--shard",
            shard,
        ];
        args.extend(common);
        let o = ntc(&args);
        assert_eq!(o.status.code(), Some(code), "{shard}: {}", stderr(&o));
    }
    assert!(
        !sharded.join("summary.json").exists(),
        "a shard writes no summary"
    );
    assert_eq!(batch_record(&sharded, "a")["shard"], "0/2");
    assert_eq!(batch_record(&sharded, "b")["shard"], "1/2");
    assert_eq!(batch_record(&sharded, "c")["shard"], "1/2");
    let o = ntc(&["batch", "--summarize", "-o", &sharded_s]);
    assert_eq!(o.status.code(), Some(1), "one failed: {}", stderr(&o));
    assert!(
        stdout(&o).contains("4 materials (3 compressed, 1 failed)"),
        "{}",
        stdout(&o)
    );

    // A per-material list: its settings over the command line's.
    let list = t.path("list.toml");
    std::fs::write(
        &list,
        "steps = 12\n[[material]]\ninput = \"lib/a\"\n[[material]]\ninput = \"lib/c\"\nname = \"see\"\nsteps = 7\n",
    )
    .unwrap();
    let listed = t.s("listed");
    let mut args = vec!["batch", list.to_str().unwrap(), "-o", listed.as_str()];
    args.extend(common);
    let o = ntc(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        batch_record(&t.path("listed"), "a")["measurement"]["steps"],
        12
    );
    assert_eq!(
        batch_record(&t.path("listed"), "see")["measurement"]["steps"],
        7
    );

    // Bad shards and a scheduler that is not there are clear errors.
    let o = batch(&["--shard", "2/2"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("below the count"), "{}", stderr(&o));
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_ntc"));
    cmd.args(["batch", &lib_s, "-o", &out_s, "--shard", "auto"]);
    for var in ["SLURM_ARRAY_TASK_ID", "JOB_COMPLETION_INDEX"] {
        cmd.env_remove(var);
    }
    let o = cmd.output().unwrap();
    assert_fails(&o, "--shard I/N");
}
