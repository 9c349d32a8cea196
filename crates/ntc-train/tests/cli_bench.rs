//! `ntc bench-train` end to end: the synthetic figure and, with `--set`, a real set trained
//! on the compress path, reported beside it.

use std::path::PathBuf;
use std::process::{Command, Output};

fn ntc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ntc"))
        .args(args)
        .output()
        .expect("run ntc")
}

fn paving() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/PavingStones113_256")
}

/// The numbers of the first output line that starts with `label` (after its label).
fn row(out: &str, label: &str) -> Vec<f64> {
    let line = out
        .lines()
        .find(|l| l.trim_start().starts_with(label))
        .unwrap_or_else(|| panic!("no row {label:?} in:\n{out}"));
    line.split_whitespace()
        .filter_map(|w| w.trim_end_matches(['x', '%']).parse().ok())
        .collect()
}

#[test]
fn bench_train_reports_a_real_set_beside_the_synthetic_one() {
    let set = paving();
    let o = ntc(&[
        "bench-train",
        "--profile",
        "0.2",
        "--size",
        "64",
        "--steps",
        "10",
        "--batch",
        "512",
        "--repeats",
        "1",
        "--threads",
        "1",
        "--kernel",
        "portable",
        "--set",
        set.to_str().expect("a UTF-8 path"),
    ]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // The header's multiply-adds per texel of the synthetic set's model.
    let header: Vec<&str> = out.split_whitespace().collect();
    let at = header.iter().position(|w| *w == "MLP").expect("the header");
    let synthetic_macs: f64 = header[at - 1].parse().expect("multiply-adds");
    // Synthetic row: threads, texel-samples/s, GFLOP/s, then the peak of the fastest FP32
    // unit and the share of it (the portable kernel has no unit of its own).
    let synthetic = row(&out, "Portable");
    assert_eq!(synthetic[0], 1.0, "{out}");
    assert!(synthetic[1] > 0.0, "{out}");
    // The set's row: its multiply-adds, threads, texel-samples/s, GFLOP/s, ..., and last
    // its GFLOP/s over the synthetic row's.
    let real = row(&out, "PavingStones113_256:");
    let (macs, threads, rate, gflops) = (real[0], real[1], real[2], real[3]);
    let ratio = *real.last().expect("a ratio");
    assert!(macs > 100.0 && macs != synthetic_macs, "{out}");
    assert_eq!(threads, 1.0, "{out}");
    assert!(rate > 0.0, "{out}");
    assert!(
        (gflops - rate * 6.0 * macs / 1e9).abs() <= 0.051,
        "GFLOP/s is the rate times 6 x the multiply-adds: {out}"
    );
    let expected = rate * macs / (synthetic[1] * synthetic_macs);
    assert!(
        (ratio - expected).abs() <= 0.0051 + 0.001 * expected,
        "the ratio is of the two GFLOP/s: {out}"
    );
}

#[test]
fn bench_train_names_a_set_it_cannot_load() {
    let o = ntc(&[
        "bench-train",
        "--steps",
        "1",
        "--set",
        "/nonexistent/material",
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--set /nonexistent/material"), "{err}");
}
