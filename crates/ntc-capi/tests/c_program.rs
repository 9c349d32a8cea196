//! `tests/demo.c`, built with gcc against `include/ntc.h` and the static library (under
//! AddressSanitizer and UBSan where gcc has them), run on the viewer's demo material: it
//! exits 0 (every check in it held: damaged files and bad arguments return codes with
//! messages, nothing crashes), and its mip 0 equals the scalar reference decoder's bit for
//! bit (which `ntc decompress` equals: tests/format_cpu_decoders.rs).

use std::path::{Path, PathBuf};
use std::process::Command;

use ntc_format::{Limits, Material, ReferenceDecoder};

/// The static library cargo built beside this test (target/<profile>/deps, where the
/// test's own executable is; `cargo build` also copies one to target/<profile>).
fn static_library() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable");
    let deps = exe.parent().expect("target folder");
    let lib = deps.join("libntc_capi.a");
    assert!(lib.exists(), "{} was not built", lib.display());
    lib
}

fn sanitizers_work(dir: &Path) -> bool {
    let src = dir.join("probe.c");
    std::fs::write(&src, "int main(void) { return 0; }\n").unwrap();
    Command::new("gcc")
        .args(["-fsanitize=address,undefined", "-o"])
        .arg(dir.join("probe"))
        .arg(&src)
        .status()
        .is_ok_and(|s| s.success())
}

#[test]
fn the_c_program_opens_describes_decodes_and_rejects_bad_input() {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    let lib = static_library();
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("ntc-capi-c");
    std::fs::create_dir_all(&dir).unwrap();
    let exe = dir.join("demo");
    let sanitize = sanitizers_work(&dir);
    eprintln!("building tests/demo.c with gcc, AddressSanitizer and UBSan: {sanitize}");
    let mut gcc = Command::new("gcc");
    gcc.args(["-std=c11", "-Wall", "-Wextra", "-Werror", "-g"]);
    if sanitize {
        gcc.arg("-fsanitize=address,undefined");
    }
    let status = gcc
        .arg("-I")
        .arg(manifest.join("include"))
        .arg(manifest.join("tests/demo.c"))
        .arg(&lib)
        .args(["-lpthread", "-ldl", "-lm", "-lrt", "-lgcc_s", "-o"])
        .arg(&exe)
        .status()
        .expect("gcc runs");
    assert!(status.success(), "gcc failed");
    let material_path = manifest.join("../ntc-viewer/assets/demo.ntc");
    let out = dir.join("mip0.f32");
    let run = Command::new(&exe)
        .arg(&material_path)
        .arg(&out)
        // Rust's runtime keeps a few allocations for the process's life (thread-locals).
        .env("ASAN_OPTIONS", "detect_leaks=0")
        .output()
        .expect("the C program runs");
    let stdout = String::from_utf8_lossy(&run.stdout);
    eprintln!("{stdout}{}", String::from_utf8_lossy(&run.stderr));
    assert!(
        run.status.success(),
        "the C program failed (sanitizers: {sanitize})"
    );
    assert!(stdout.contains("all checks passed"));

    let material = Material::read_from_path(&material_path, &Limits::default()).unwrap();
    let t = &material.texture_set;
    assert!(stdout.contains(&format!(
        "{}x{}, {} mips, {} channels",
        t.width,
        t.height,
        t.mip_count,
        t.channels.len()
    )));
    let want = ReferenceDecoder::new(&material)
        .unwrap()
        .decode_mip(0, &Limits::default())
        .unwrap();
    let got: Vec<f32> = std::fs::read(&out)
        .unwrap()
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    assert_eq!(got.len(), want.data.len());
    let same = got
        .iter()
        .zip(&want.data)
        .all(|(a, b)| a.to_bits() == b.to_bits());
    assert!(
        same,
        "mip 0 through the C API differs from the reference decoder"
    );
}
