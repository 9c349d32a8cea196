//! `ntc shader` end to end: every language at every precision for the viewer's demo
//! material (f16 weights) and the golden int8 file, and clear failures that leave an
//! existing output untouched.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn ntc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ntc"))
        .args(args)
        .output()
        .expect("run ntc")
}

fn repo(path: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(path)
        .to_str()
        .expect("a UTF-8 path")
        .to_string()
}

fn out_dir() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ntc-cli-shader-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn every_language_and_precision_is_written_for_the_demo_and_an_int8_file() {
    let dir = out_dir();
    let files = [
        ("demo", repo("crates/ntc-viewer/assets/demo.ntc")),
        ("int8", repo("tests/data/golden_int8.ntc")),
    ];
    for (name, file) in &files {
        for lang in ["wgsl", "hlsl", "glsl", "msl", "spirv"] {
            for precision in ["f32", "f16"] {
                let out = dir.join(format!("{name}-{precision}.{lang}"));
                let o = ntc(&[
                    "shader",
                    "--lang",
                    lang,
                    "--for",
                    file,
                    "--precision",
                    precision,
                    "-o",
                    out.to_str().unwrap(),
                ]);
                let err = String::from_utf8_lossy(&o.stderr);
                // An int8 file's library is int8 at either precision.
                assert!(o.status.success(), "{name} {lang} {precision}: {err}");
                let bytes = std::fs::read(&out).unwrap();
                if lang == "spirv" {
                    assert_eq!(bytes[..4], 0x0723_0203u32.to_le_bytes(), "SPIR-V magic");
                    continue;
                }
                let text = String::from_utf8(bytes).unwrap();
                assert!(
                    text.contains("ntc_decode_texel("),
                    "{name} {lang} {precision}"
                );
                let weights = match (*name, precision) {
                    ("int8", _) => "Int8",
                    (_, "f16") => "F16",
                    _ => "F32",
                };
                let said = String::from_utf8_lossy(&o.stdout);
                assert!(said.contains(&format!("{weights} weights")), "{said}");
            }
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_arguments_fail_clearly_and_keep_the_old_output() {
    let dir = out_dir().join("bad");
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("lib.hlsl");
    std::fs::write(&out, "kept").unwrap();
    let demo = repo("crates/ntc-viewer/assets/demo.ntc");
    let o = out.to_str().unwrap();
    for (args, needle) in [
        (vec!["--lang", "cuda"], "unknown shading language"),
        (
            vec!["--lang", "hlsl", "--bindings", "latents=0"],
            "must differ",
        ),
        (
            vec!["--lang", "hlsl", "--bindings", "texture=3"],
            "unknown resource",
        ),
        (
            vec!["--lang", "hlsl", "--bindings", "weights"],
            "NAME=NUMBER",
        ),
        (
            vec!["--lang", "msl", "--kernel", "--bindings", "output=40"],
            "buffer index",
        ),
    ] {
        let mut all = vec!["shader", "--for", demo.as_str(), "-o", o];
        all.extend(args);
        let r = ntc(&all);
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(
            !r.status.success() && err.contains(needle),
            "{all:?}: {err}"
        );
        assert_eq!(std::fs::read_to_string(&out).unwrap(), "kept");
    }
    let r = ntc(&[
        "shader",
        "--lang",
        "hlsl",
        "--for",
        &repo("README.md"),
        "-o",
        o,
    ]);
    assert!(String::from_utf8_lossy(&r.stderr).contains("not a valid .ntc file"));
    std::fs::remove_dir_all(&dir).unwrap();
}
