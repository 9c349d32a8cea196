//! The report's markdown and plot on rows made up for them.

use super::*;

fn row(set: &str, codec: Codec, bppc: f64, psnr: f64) -> Row {
    Row {
        set: set.into(),
        width: 64,
        height: 32,
        channels: vec!["a".into(), "b".into()],
        codec,
        psnr,
        mse: 0.0,
        psnr_per_channel: vec![("a".into(), psnr - 1.0), ("b".into(), psnr + 1.0)],
        psnr_per_mip: Vec::new(),
        bppc,
        bytes: (bppc * 64.0 * 32.0 * 2.0 / 8.0) as u64,
        disk_bppc: bppc * 0.5,
        disk_bytes: (bppc * 0.5 * 64.0 * 32.0 * 2.0 / 8.0) as u64,
        memory_bppc: bppc * 0.8,
        memory_bytes: (bppc * 0.8 * 64.0 * 32.0 * 2.0 / 8.0) as u64,
        seconds: Some(1.5),
        steps: None,
        textures: Vec::new(),
        ntc_target_bppc: None,
    }
}

fn ntc(p: &str) -> Codec {
    Codec::Ntc { profile: p.into() }
}

fn bc() -> Codec {
    Codec::Bc {
        profile: "bc-medium".into(),
    }
}

#[test]
fn markdown_has_means_runs_comparison_and_channels() {
    let rows = [
        row("A", bc(), 3.0, 36.0),
        row("A", ntc("1.0"), 1.0, 37.0),
        row("B", bc(), 4.0, 30.0),
        row("B", ntc("1.0"), 1.0, 29.0),
    ];
    let md = markdown(&rows, "# Report");
    assert!(md.starts_with("# Report\n"));
    // Means: (1 + 1) / 2 and (37 + 29) / 2; the paper's figures beside them.
    assert!(
        md.contains("| NTC 1.0 | 2 | 1.000 | 33.00 dB | 1.13 | 39.92 dB |"),
        "{md}"
    );
    assert!(md.contains("| BC medium | 2 | 3.500 | 33.00 dB | 3.12 | 37.38 dB |"));
    assert!(md.contains("| A | 64x32, 2 | NTC 1.0 | 37.00 dB | 1.000 | 0.500 | 0.800 |"));
    // The two rates' means: (3 + 4) / 2 x 0.5 and x 0.8.
    assert!(
        md.contains("| BC medium | 2 | 33.00 dB | 1.750 | 2.800 |"),
        "{md}"
    );
    assert!(md.contains("| A | +1.00 dB at 0.33x |"), "{md}");
    assert!(md.contains("| B | -1.00 dB at 0.25x |"));
    assert!(md.contains("| NTC 1.0 | 28.00 | 30.00 |"));
}

#[test]
fn plot_draws_every_codec() {
    let rows = [
        row("A", bc(), 3.0, 36.0),
        row("A", ntc("0.5"), 0.5, 33.0),
        row("A", ntc("1.0"), 1.0, 37.0),
    ];
    let img = plot(&rows).unwrap();
    assert_eq!(img.dimensions(), PLOT_SIZE);
    let count = |f: fn(&image::Rgb<u8>) -> bool| img.pixels().filter(|p| f(p)).count();
    // Red NTC curve and markers, green BC medium marker, grey paper curve, dark text.
    assert!(count(|p| p[0] > 150 && p[1] < 90 && p[2] < 90) > 500);
    assert!(count(|p| p[1] > 120 && p[0] < 80 && p[2] < 100) > 50);
    assert!(count(|p| p[0] == 150 && p[1] == 150 && p[2] == 150) > 200);
    assert!(count(|p| p[0] < 60 && p[1] < 60 && p[2] < 60) > 2000);
}

#[test]
fn each_rate_has_its_plot() {
    let basis = Codec::Basis {
        mode: "basis-uastc".into(),
    };
    let rows = [
        row("A", bc(), 3.0, 36.0),
        row("A", basis.clone(), 2.0, 35.0),
        row("A", ntc("1.0"), 1.0, 37.0),
    ];
    let orange = |img: &image::RgbImage| {
        img.pixels()
            .filter(|p| p[0] > 200 && (110..170).contains(&p[1]) && p[2] < 60)
            .count()
    };
    let grey = |img: &image::RgbImage| {
        img.pixels()
            .filter(|p| p[0] == 150 && p[1] == 150 && p[2] == 150)
            .count()
    };
    let stored = plot_rate(&rows, Rate::Stored).unwrap();
    let disk = plot_rate(&rows, Rate::Disk).unwrap();
    let memory = plot_rate(&rows, Rate::Memory).unwrap();
    // The paper's grey figures only against the stored rate; Basis (orange) on every plot;
    // the plots differ because the x values do.
    assert!(grey(&stored) > 200);
    assert!(grey(&disk) < 50 && grey(&memory) < 50);
    for img in [&stored, &disk, &memory] {
        assert!(orange(img) > 50);
    }
    assert_ne!(disk, memory);
    assert_eq!(Rate::Disk.of(&rows[0]), 1.5);
    assert_eq!(Rate::Memory.of(&rows[0]), 3.0 * 0.8);
}
