//! The rate-distortion report (`ntc report`): NTC profiles and BC baselines on a list of
//! material sets, measured by the project's definitions, as a markdown table, a JSON file
//! and a PSNR-over-BPPC plot.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context as _, Result, ensure};

use crate::baseline::{self, BcProfile};
use crate::compress::{self, Options};
pub use crate::eval::{Codec, Measurement};
use crate::load::{self, LoadOptions, MapSpec, TextureSetData};
use crate::profile::Profile;
use crate::train::TrainConfig;

/// A report's row: one codec measured on one set.
pub type Row = Measurement;

/// What to run on each set.
#[derive(Clone, Debug)]
pub struct ReportConfig {
    /// NTC profiles.
    pub profiles: Vec<Profile>,
    /// BC baselines.
    pub baselines: Vec<BcProfile>,
    /// Training settings for every NTC run (its `time_budget` is the per-run budget).
    pub train: TrainConfig,
    /// Also train NTC at a third of each set's BC medium rate (its
    /// [`Measurement::ntc_target_bppc`], the figure `ntc eval --baseline bc-medium` gives),
    /// the comparison the project's quality aim is stated in. BC medium is encoded for it
    /// even when `baselines` leaves it out.
    pub third_of_bc_medium: bool,
}

impl ReportConfig {
    /// How many runs (codecs) one set takes.
    pub fn runs_per_set(&self) -> usize {
        let extra_medium = !self.baselines.contains(&BcProfile::Medium);
        self.profiles.len()
            + self.baselines.len()
            + usize::from(self.third_of_bc_medium) * (1 + usize::from(extra_medium))
    }
}

/// The NTC profile name of [`ReportConfig::third_of_bc_medium`]'s runs (their label is
/// `NTC 1/3 BC medium`).
pub const THIRD_OF_BC_MEDIUM: &str = "1/3 BC medium";

/// Runs every codec of `config` on `set`, calling `done` after each. NTC materials are
/// handed to `keep` (e.g. to be written next to the report) with a name for the file: the
/// profile, or `third-bc-medium`.
///
/// # Errors
/// A training failure, or what `keep` returns.
pub fn run_set(
    name: &str,
    set: &TextureSetData,
    config: &ReportConfig,
    mut keep: impl FnMut(&str, &ntc_format::Material) -> Result<()>,
    mut done: impl FnMut(&Row),
) -> Result<Vec<Row>> {
    let mut rows = Vec::new();
    for &profile in &config.baselines {
        let r = baseline::measure(name, set, profile);
        done(&r);
        rows.push(r);
    }
    // (options, what a failure names, the kept file's tag: the profile or third-bc-medium).
    let mut runs: Vec<(Options, String, &str)> = config
        .profiles
        .iter()
        .map(|&profile| {
            let options = Options {
                profile,
                train: config.train.clone(),
                ..Options::default()
            };
            (options, format!("profile {profile}"), profile.name())
        })
        .collect();
    if config.third_of_bc_medium {
        let medium = Codec::Bc {
            profile: BcProfile::Medium.name().to_string(),
        };
        let aim = match rows.iter().find(|r| r.codec == medium) {
            Some(r) => r.ntc_target_bppc,
            None => {
                let r = baseline::measure(name, set, BcProfile::Medium);
                done(&r);
                let aim = r.ntc_target_bppc;
                rows.push(r);
                aim
            }
        }
        .context("BC medium's measurement has no NTC target rate")?;
        let options = Options {
            bppc: Some(aim),
            train: config.train.clone(),
            ..Options::default()
        };
        runs.push((
            options,
            format!("{aim:.3} BPPC (a third of BC medium's)"),
            "third-bc-medium",
        ));
    }
    for (options, what, tag) in runs {
        let compressed = compress::compress_set(set, &options, |_| {})
            .with_context(|| format!("training {name} at {what}"))?;
        let mut r = compressed.measurement(name, set);
        if options.bppc.is_some() {
            r.codec = Codec::Ntc {
                profile: THIRD_OF_BC_MEDIUM.to_string(),
            };
        }
        keep(tag, &compressed.material)?;
        done(&r);
        rows.push(r);
    }
    Ok(rows)
}

/// A whole report: where the sets are and where it goes.
#[derive(Clone, Debug)]
pub struct ReportRun {
    /// Material folders or manifests, one per set.
    pub sets: Vec<PathBuf>,
    /// Output folder: `report.md`, `results.json`, `rd.png`, `ntc/<set>_<profile>.ntc`.
    pub output: PathBuf,
    /// What runs on each set.
    pub config: ReportConfig,
    /// Downsample every set so that its longer side is at most this.
    pub max_size: Option<u32>,
    /// Replace report files that exist.
    pub force: bool,
    /// How the report was asked for, recorded in it (e.g. the command line).
    pub command: Vec<String>,
}

/// The files a report writes, in the order [`run`] returns them.
pub const REPORT_FILES: [&str; 3] = ["report.md", "results.json", "rd.png"];

/// Runs a whole report: every set is found before any work starts (a typo fails in
/// seconds, not hours), `results.json` is rewritten after each set (partial results
/// survive an interrupted run), then `report.md` and `rd.png`; all writes are atomic.
/// `progress` gets one line per finished run. Runs on the current rayon pool's threads.
///
/// # Errors
/// Report files that exist without `force`, a set that cannot be found or loaded, two
/// sets of one name, a training failure, a failed write.
pub fn run(run: &ReportRun, mut progress: impl FnMut(&str)) -> Result<Vec<PathBuf>> {
    let out = &run.output;
    let files = REPORT_FILES.map(|f| out.join(f));
    if !run.force {
        for f in &files {
            ensure!(
                !f.exists(),
                "{} already exists; pass --force to replace it",
                f.display()
            );
        }
    }
    let options = LoadOptions {
        max_size: run.max_size,
        ..LoadOptions::default()
    };
    let mut sets: Vec<(String, Vec<MapSpec>)> = Vec::new();
    for path in &run.sets {
        let specs = load::discover(path, &options)?;
        let name = set_name(path);
        ensure!(
            !sets.iter().any(|(n, _)| *n == name),
            "two sets are named {name}"
        );
        sets.push((name, specs));
    }
    std::fs::create_dir_all(out.join("ntc"))
        .with_context(|| format!("cannot create output folder {}", out.display()))?;
    let config = &run.config;
    let runs = sets.len() * config.runs_per_set();
    let machine = format!(
        "{}, {} threads",
        crate::bench::cpu_name(),
        config.train.threads
    );
    let started = Instant::now();
    let mut rows: Vec<Row> = Vec::new();
    let mut finished = 0;
    for (name, specs) in &sets {
        let data = load::load(specs, &options)?;
        progress(&format!(
            "{name}: {}x{}, {} channels",
            data.width,
            data.height,
            data.channel_count()
        ));
        let mut set_rows = run_set(
            name,
            &data,
            config,
            |tag, material| {
                let path = out.join("ntc").join(format!("{name}_{tag}.ntc"));
                material
                    .write_to_path(&path)
                    .with_context(|| format!("cannot write {}", path.display()))
            },
            |r| {
                finished += 1;
                progress(&format!(
                    "[{finished}/{runs}] {name} {}: {:.2} dB at {:.3} BPPC in {:.1} s",
                    r.codec.label(),
                    r.psnr,
                    r.bppc,
                    r.seconds.unwrap_or(0.0)
                ));
            },
        )?;
        rows.append(&mut set_rows);
        let json = serde_json::json!({ "machine": machine, "command": run.command, "rows": rows });
        ntc_format::write_atomic(&files[1], serde_json::to_string_pretty(&json)?.as_bytes())?;
    }
    let budget = config.train.time_budget.map_or(0.0, |b| b.as_secs_f64());
    let preamble = format!(
        "# Rate-distortion report\n\nMade by `ntc report` (ntc-rs {}) in {:.0} min on {machine}:\n\n```sh\n{}\n```\n\nNTC: each profile trained for a {budget} s budget (seed {}, batch {}); BC: `block_compression` \
         (BC7 \"basic\"), every mip encoded. PSNR pooled over all channels and all mips down to 4x4, \
         BPPC counts every stored byte of all mips over mip 0's texels x channels.{}\n",
        env!("CARGO_PKG_VERSION"),
        started.elapsed().as_secs_f64() / 60.0,
        run.command
            .iter()
            .map(|a| if a.is_empty() { "''" } else { a.as_str() })
            .collect::<Vec<_>>()
            .join(" "),
        config.train.seed,
        config.train.batch,
        if config.third_of_bc_medium {
            " NTC 1/3 BC medium: trained for a third of each set's BC medium BPPC (as `--bppc`)."
        } else {
            ""
        },
    );
    ntc_format::write_atomic(&files[0], markdown(&rows, &preamble).as_bytes())?;
    let mut png = std::io::Cursor::new(Vec::new());
    plot(&rows)?.write_to(&mut png, image::ImageFormat::Png)?;
    ntc_format::write_atomic(&files[2], png.get_ref())?;
    Ok(files.to_vec())
}

/// A set's name: its folder's or manifest's file stem.
fn set_name(path: &Path) -> String {
    path.file_stem().map_or_else(
        || path.display().to_string(),
        |s| s.to_string_lossy().into_owned(),
    )
}

/// `items` without repeats, in first-seen order.
fn first_seen<T: PartialEq>(items: impl Iterator<Item = T>) -> Vec<T> {
    let mut out = Vec::new();
    for item in items {
        if !out.contains(&item) {
            out.push(item);
        }
    }
    out
}

/// The codecs of `rows` in first-seen order.
fn codecs(rows: &[Row]) -> Vec<Codec> {
    first_seen(rows.iter().map(|r| r.codec.clone()))
}

/// The sets of `rows` in first-seen order.
fn sets(rows: &[Row]) -> Vec<&str> {
    first_seen(rows.iter().map(|r| r.set.as_str()))
}

/// Mean BPPC and PSNR of one codec over the sets it ran on, and their count.
pub fn mean(rows: &[Row], codec: &Codec) -> (f64, f64, usize) {
    let of: Vec<&Row> = rows.iter().filter(|r| &r.codec == codec).collect();
    let n = of.len().max(1) as f64;
    (
        of.iter().map(|r| r.bppc).sum::<f64>() / n,
        of.iter().map(|r| r.psnr).sum::<f64>() / n,
        of.len(),
    )
}

/// The paper's Table 3 (20 sets, 4k to 8k): (label, mean BPPC, mean PSNR).
pub const PAPER_TABLE_3: [(&str, f64, f64); 6] = [
    ("NTC 0.2", 0.23, 32.71),
    ("NTC 0.5", 0.56, 36.12),
    ("NTC 1.0", 1.13, 39.92),
    ("NTC 2.25", 2.51, 45.30),
    ("BC medium", 3.12, 37.38),
    ("BC high", 3.94, 40.23),
];

/// The markdown report: means, a row per (set, codec), NTC against BC medium, and per-channel
/// PSNR. `preamble` (how it was made) goes first.
pub fn markdown(rows: &[Row], preamble: &str) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "{preamble}");
    let codecs = codecs(rows);
    let sets = sets(rows);
    let _ = writeln!(s, "## Mean over the sets\n");
    let _ = writeln!(
        s,
        "| codec | sets | mean BPPC | mean PSNR | paper's mean BPPC | paper's mean PSNR |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    for c in &codecs {
        let (bppc, psnr, n) = mean(rows, c);
        let label = c.label();
        let paper = PAPER_TABLE_3.iter().find(|p| p.0 == label);
        let (pb, pp) = paper.map_or(("-".into(), "-".into()), |p| {
            (format!("{:.2}", p.1), format!("{:.2} dB", p.2))
        });
        let _ = writeln!(
            s,
            "| {label} | {n} | {bppc:.3} | {psnr:.2} dB | {pb} | {pp} |"
        );
    }
    let _ = writeln!(s, "\n## Every run\n");
    let _ = writeln!(
        s,
        "| set | size, channels | codec | PSNR | BPPC | bytes | compression time | steps |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {}x{}, {} | {} | {:.2} dB | {:.3} | {} | {:.1} s | {} |",
            r.set,
            r.width,
            r.height,
            r.channels.len(),
            r.codec.label(),
            r.psnr,
            r.bppc,
            r.bytes,
            r.seconds.unwrap_or(0.0),
            r.steps.map_or("-".to_string(), |n| n.to_string())
        );
    }
    let medium = Codec::Bc {
        profile: BcProfile::Medium.name().to_string(),
    };
    let ntc: Vec<&Codec> = codecs
        .iter()
        .filter(|c| matches!(c, Codec::Ntc { .. }))
        .collect();
    if codecs.contains(&medium) && !ntc.is_empty() {
        let _ = writeln!(
            s,
            "\n## NTC against BC medium\n\nPSNR difference (NTC - BC medium) and size as a fraction of BC medium's.\n"
        );
        let _ = write!(s, "| set |");
        for c in &ntc {
            let _ = write!(s, " {} |", c.label());
        }
        let _ = writeln!(s, "\n|---|{}", "---|".repeat(ntc.len()));
        for set in &sets {
            let find = |c: &Codec| rows.iter().find(|r| r.set == *set && &r.codec == c);
            let Some(bc) = find(&medium) else { continue };
            let _ = write!(s, "| {set} |");
            for c in &ntc {
                match find(c) {
                    Some(r) => {
                        let _ = write!(
                            s,
                            " {:+.2} dB at {:.2}x |",
                            r.psnr - bc.psnr,
                            r.bppc / bc.bppc
                        );
                    }
                    None => s.push_str(" - |"),
                }
            }
            s.push('\n');
        }
    }
    let _ = writeln!(s, "\n## PSNR per channel (dB)\n");
    for set in &sets {
        let of: Vec<&Row> = rows.iter().filter(|r| r.set == *set).collect();
        let channels = &of[0].channels;
        let _ = writeln!(s, "**{set}**\n");
        let _ = writeln!(s, "| codec | {} |", channels.join(" | "));
        let _ = writeln!(s, "|---|{}", "---|".repeat(channels.len()));
        for r in of {
            let values: Vec<String> = r
                .psnr_per_channel
                .iter()
                .map(|(_, p)| format!("{p:.2}"))
                .collect();
            let _ = writeln!(s, "| {} | {} |", r.codec.label(), values.join(" | "));
        }
        s.push('\n');
    }
    s
}

/// Size of the plot in pixels.
pub const PLOT_SIZE: (u32, u32) = (1200, 800);

/// Draws PSNR over BPPC as an RGB8 image of [`PLOT_SIZE`]: every run as a small point, the
/// mean over the sets of each codec as a large one (NTC profiles joined as a curve), and
/// the paper's Table 3 in grey.
///
/// # Errors
/// A drawing failure.
pub fn plot(rows: &[Row]) -> Result<image::RgbImage> {
    use plotters::prelude::*;
    static FONT: std::sync::Once = std::sync::Once::new();
    FONT.call_once(|| {
        // Bundled with egui; plotters draws text with ab_glyph, so no system fonts are read.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            epaint_default_fonts::UBUNTU_LIGHT,
        );
    });
    let (w, h) = PLOT_SIZE;
    let mut buffer = vec![255u8; w as usize * h as usize * 3];
    let error = |e: &dyn std::fmt::Display| anyhow::anyhow!("cannot draw the plot: {e}");
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| error(&e))?;
        let all_bppc = rows
            .iter()
            .map(|r| r.bppc)
            .chain(PAPER_TABLE_3.iter().map(|p| p.1));
        let all_psnr = rows
            .iter()
            .map(|r| r.psnr)
            .filter(|p| p.is_finite())
            .chain(PAPER_TABLE_3.iter().map(|p| p.2));
        let max_bppc = all_bppc.fold(0.0f64, f64::max) * 1.08;
        let (lo, hi) = all_psnr.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p), hi.max(p))
        });
        let (lo, hi) = ((lo - 1.0).floor(), (hi + 1.0).ceil());
        let sets = sets(rows).len();
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!("PSNR over bits per texel per channel ({sets} sets)"),
                ("sans-serif", 28),
            )
            .margin(20)
            .x_label_area_size(50)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..max_bppc, lo..hi)
            .map_err(|e| error(&e))?;
        chart
            .configure_mesh()
            .x_desc("BPPC (all mips, whole file)")
            .y_desc("PSNR (dB), all channels and mips down to 4x4")
            .axis_desc_style(("sans-serif", 20))
            .label_style(("sans-serif", 16))
            .draw()
            .map_err(|e| error(&e))?;

        // The paper's figures, grey, behind ours.
        let grey = RGBColor(150, 150, 150);
        let paper_ntc: Vec<(f64, f64)> = PAPER_TABLE_3
            .iter()
            .filter(|p| p.0.starts_with("NTC"))
            .map(|p| (p.1, p.2))
            .collect();
        chart
            .draw_series(LineSeries::new(paper_ntc.clone(), grey.stroke_width(2)))
            .map_err(|e| error(&e))?
            .label("paper, Table 3 (20 sets, 4k-8k)")
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], grey.stroke_width(2)));
        chart
            .draw_series(
                PAPER_TABLE_3
                    .iter()
                    .map(|p| Circle::new((p.1, p.2), 5, grey.stroke_width(2))),
            )
            .map_err(|e| error(&e))?;
        for p in PAPER_TABLE_3.iter().filter(|p| p.0.starts_with("BC")) {
            chart
                .draw_series(std::iter::once(Text::new(
                    format!("paper {}", p.0),
                    (p.1, p.2 + 0.35),
                    ("sans-serif", 14).into_font().color(&grey),
                )))
                .map_err(|e| error(&e))?;
        }

        let codecs = codecs(rows);
        let colour = |c: &Codec| match c {
            Codec::Ntc { .. } => RGBColor(200, 40, 40),
            Codec::Bc { profile } if profile == "bc-high" => RGBColor(30, 90, 200),
            Codec::Bc { .. } => RGBColor(30, 150, 60),
            Codec::Transcoded { .. } => RGBColor(150, 60, 160),
        };
        // Every run, small.
        for c in &codecs {
            let col = colour(c);
            chart
                .draw_series(
                    rows.iter()
                        .filter(|r| &r.codec == c && r.psnr.is_finite())
                        .map(|r| Circle::new((r.bppc, r.psnr), 3, col.mix(0.45).filled())),
                )
                .map_err(|e| error(&e))?;
        }
        // Means: NTC as one curve through its profiles, each BC profile as a point.
        let mut ntc: Vec<(f64, f64, String)> = codecs
            .iter()
            .filter(|c| matches!(c, Codec::Ntc { .. }))
            .map(|c| {
                let (b, p, _) = mean(rows, c);
                (b, p, c.label())
            })
            .collect();
        ntc.sort_by(|a, b| a.0.total_cmp(&b.0));
        if !ntc.is_empty() {
            let red = RGBColor(200, 40, 40);
            chart
                .draw_series(LineSeries::new(
                    ntc.iter().map(|p| (p.0, p.1)),
                    red.stroke_width(3),
                ))
                .map_err(|e| error(&e))?
                .label("NTC (ntc-rs), mean")
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], red.stroke_width(3)));
            chart
                .draw_series(ntc.iter().map(|p| Circle::new((p.0, p.1), 6, red.filled())))
                .map_err(|e| error(&e))?;
            chart
                .draw_series(ntc.iter().map(|p| {
                    Text::new(
                        p.2.clone(),
                        (p.0 + 0.05, p.1 - 0.15),
                        ("sans-serif", 16).into_font().color(&red),
                    )
                }))
                .map_err(|e| error(&e))?;
        }
        for c in codecs.iter().filter(|c| matches!(c, Codec::Bc { .. })) {
            let (b, p, _) = mean(rows, c);
            let col = colour(c);
            chart
                .draw_series(std::iter::once(TriangleMarker::new(
                    (b, p),
                    9,
                    col.filled(),
                )))
                .map_err(|e| error(&e))?
                .label(format!("{} (block_compression), mean", c.label()))
                .legend(move |(x, y)| TriangleMarker::new((x + 10, y), 6, col.filled()));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .label_font(("sans-serif", 16))
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK.mix(0.3))
            .draw()
            .map_err(|e| error(&e))?;
        root.present().map_err(|e| error(&e))?;
    }
    image::RgbImage::from_raw(w, h, buffer).context("plot buffer size")
}

#[cfg(test)]
mod tests {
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
        assert!(md.contains("| A | 64x32, 2 | NTC 1.0 | 37.00 dB | 1.000 |"));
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
}
