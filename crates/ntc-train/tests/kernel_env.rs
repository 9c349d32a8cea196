//! `NTC_KERNEL` from the command line: a misspelt name is an error that lists the valid
//! ones, and `compress` names the kernel it trains with in its first line.

use std::path::PathBuf;
use std::process::Command;

fn set() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/PavingStones113_256")
}

#[test]
fn a_misspelt_kernel_is_an_error_listing_the_kernels() {
    let o = Command::new(env!("CARGO_BIN_EXE_ntc"))
        .args(["info", "nothing.ntc"])
        .env("NTC_KERNEL", "avx3")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("NTC_KERNEL") && err.contains("\"avx3\"") && err.contains("portable, avx2"),
        "{err}"
    );
}

#[test]
fn compress_names_its_kernel_first() {
    let dir = std::env::temp_dir().join(format!("ntc-kernel-env-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("k.ntc");
    let o = Command::new(env!("CARGO_BIN_EXE_ntc"))
        .arg("compress")
        .arg(set())
        .arg("-o")
        .arg(&out)
        .args([
            "--max-size",
            "16",
            "--steps",
            "3",
            "--batch",
            "64",
            "--threads",
            "1",
        ])
        .env("NTC_KERNEL", "portable")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let first = err.lines().next().unwrap_or_default();
    assert!(first.contains("portable kernel"), "{first}");
    let _ = std::fs::remove_dir_all(&dir);
}
