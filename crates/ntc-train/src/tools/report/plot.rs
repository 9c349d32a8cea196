//! The report's plots: PSNR over a rate ([`Rate`]: the stored BPPC, the bytes on disk or
//! those in GPU memory), every run as a small point, each codec's mean over the sets as a
//! large one (NTC profiles joined as a curve), the paper's Table 3 in grey on the first.

use anyhow::{Context as _, Result};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use super::markdown::{PAPER_TABLE_3, codecs, mean, sets};
use crate::eval::{Codec, Measurement as Row};

/// Size of the plot in pixels.
pub const PLOT_SIZE: (u32, u32) = (1200, 800);

/// The chart the series are drawn on.
type Chart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Which rate a plot's x axis is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rate {
    /// [`Row::bppc`], as the paper counts it (`rd.png`).
    Stored,
    /// [`Row::disk_bppc`], what a user ships (`rd-disk.png`).
    Disk,
    /// [`Row::memory_bppc`], what the GPU holds (`rd-memory.png`).
    Memory,
}

impl Rate {
    /// The rate of `r`.
    pub fn of(self, r: &Row) -> f64 {
        match self {
            Rate::Stored => r.bppc,
            Rate::Disk => r.disk_bppc,
            Rate::Memory => r.memory_bppc,
        }
    }

    fn axis(self) -> &'static str {
        match self {
            Rate::Stored => "BPPC (all mips, whole file)",
            Rate::Disk => "BPPC on disk (.ntc; BC as KTX2 + zstd; Basis files)",
            Rate::Memory => "BPPC in GPU memory (NTC latents + weights; BC blocks)",
        }
    }

    fn caption(self) -> &'static str {
        match self {
            Rate::Stored => "PSNR over bits per texel per channel",
            Rate::Disk => "PSNR over bits on disk",
            Rate::Memory => "PSNR over bits in GPU memory",
        }
    }
}

/// The mean rate and PSNR of `codec`'s rows.
fn mean_at(rows: &[Row], codec: &Codec, rate: Rate) -> (f64, f64) {
    let of: Vec<&Row> = rows.iter().filter(|r| &r.codec == codec).collect();
    let n = of.len().max(1) as f64;
    let (_, psnr, _) = mean(rows, codec);
    (of.iter().map(|r| rate.of(r)).sum::<f64>() / n, psnr)
}

/// A drawing failure as an error.
fn error(e: &dyn std::fmt::Display) -> anyhow::Error {
    anyhow::anyhow!("cannot draw the plot: {e}")
}

/// [`plot_rate`] at [`Rate::Stored`], with the paper's Table 3.
///
/// # Errors
/// A drawing failure.
pub fn plot(rows: &[Row]) -> Result<image::RgbImage> {
    plot_rate(rows, Rate::Stored)
}

/// Draws PSNR over `rate` as an RGB8 image of [`PLOT_SIZE`]: every run as a small point,
/// the mean over the sets of each codec as a large one (NTC profiles joined as a curve; on
/// disk, BC's plain blocks as a cross beside its KTX2 + zstd files), and at
/// [`Rate::Stored`] the paper's Table 3 in grey.
///
/// # Errors
/// A drawing failure.
pub fn plot_rate(rows: &[Row], rate: Rate) -> Result<image::RgbImage> {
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
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| error(&e))?;
        let mut chart = axes(&root, rows, rate)?;
        if rate == Rate::Stored {
            draw_paper(&mut chart)?;
        }
        draw_runs(&mut chart, rows, rate)?;
        draw_means(&mut chart, rows, rate)?;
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

/// The chart with its caption and axes, sized to every run and the paper's figures.
fn axes<'a, 'b>(
    root: &'a DrawingArea<BitMapBackend<'b>, plotters::coord::Shift>,
    rows: &[Row],
    rate: Rate,
) -> Result<Chart<'a, 'b>> {
    let paper = if rate == Rate::Stored {
        &PAPER_TABLE_3[..]
    } else {
        &[]
    };
    // On disk BC's plain blocks are drawn too.
    let plain = rows
        .iter()
        .filter(|r| rate == Rate::Disk && matches!(r.codec, Codec::Bc { .. }))
        .map(|r| r.bppc);
    let all_bppc = rows
        .iter()
        .map(|r| rate.of(r))
        .chain(plain)
        .chain(paper.iter().map(|p| p.1));
    let all_psnr = rows
        .iter()
        .map(|r| r.psnr)
        .filter(|p| p.is_finite())
        .chain(paper.iter().map(|p| p.2));
    let max_bppc = all_bppc.fold(0.0f64, f64::max) * 1.08;
    let (lo, hi) = all_psnr.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
        (lo.min(p), hi.max(p))
    });
    let (lo, hi) = ((lo - 1.0).floor(), (hi + 1.0).ceil());
    let sets = sets(rows).len();
    let mut chart = ChartBuilder::on(root)
        .caption(
            format!("{} ({sets} sets)", rate.caption()),
            ("sans-serif", 28),
        )
        .margin(20)
        .x_label_area_size(50)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..max_bppc, lo..hi)
        .map_err(|e| error(&e))?;
    chart
        .configure_mesh()
        .x_desc(rate.axis())
        .y_desc("PSNR (dB), all channels and mips down to 4x4")
        .axis_desc_style(("sans-serif", 20))
        .label_style(("sans-serif", 16))
        .draw()
        .map_err(|e| error(&e))?;
    Ok(chart)
}

/// The paper's figures, grey, behind ours.
fn draw_paper(chart: &mut Chart<'_, '_>) -> Result<()> {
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
    Ok(())
}

/// A codec's colour.
fn colour(c: &Codec) -> RGBColor {
    match c {
        Codec::Ntc { .. } => RGBColor(200, 40, 40),
        Codec::Bc { profile } if profile == "bc-high" => RGBColor(30, 90, 200),
        Codec::Bc { .. } => RGBColor(30, 150, 60),
        Codec::Basis { mode } if mode == "basis-uastc" => RGBColor(230, 140, 20),
        Codec::Basis { .. } => RGBColor(140, 90, 40),
        Codec::Transcoded { .. } => RGBColor(150, 60, 160),
    }
}

/// Every run, small.
fn draw_runs(chart: &mut Chart<'_, '_>, rows: &[Row], rate: Rate) -> Result<()> {
    for c in &codecs(rows) {
        let col = colour(c);
        chart
            .draw_series(
                rows.iter()
                    .filter(|r| &r.codec == c && r.psnr.is_finite())
                    .map(|r| Circle::new((rate.of(r), r.psnr), 3, col.mix(0.45).filled())),
            )
            .map_err(|e| error(&e))?;
    }
    Ok(())
}

/// Means: NTC as one curve through its profiles, each other codec as a marker.
fn draw_means(chart: &mut Chart<'_, '_>, rows: &[Row], rate: Rate) -> Result<()> {
    let codecs = codecs(rows);
    let mut ntc: Vec<(f64, f64, String)> = codecs
        .iter()
        .filter(|c| matches!(c, Codec::Ntc { .. }))
        .map(|c| {
            let (b, p) = mean_at(rows, c, rate);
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
    for c in codecs.iter().filter(|c| !matches!(c, Codec::Ntc { .. })) {
        let (b, p) = mean_at(rows, c, rate);
        let col = colour(c);
        let label = match c {
            Codec::Bc { .. } if rate == Rate::Disk => {
                format!("{} (block_compression), KTX2 + zstd, mean", c.label())
            }
            Codec::Bc { .. } => format!("{} (block_compression), mean", c.label()),
            Codec::Basis { .. } => format!("{} (basisu), mean", c.label()),
            _ => format!("{}, mean", c.label()),
        };
        chart
            .draw_series(std::iter::once(TriangleMarker::new(
                (b, p),
                9,
                col.filled(),
            )))
            .map_err(|e| error(&e))?
            .label(label)
            .legend(move |(x, y)| TriangleMarker::new((x + 10, y), 6, col.filled()));
        if rate == Rate::Disk && matches!(c, Codec::Bc { .. }) {
            let (plain, _) = mean_at(rows, c, Rate::Stored);
            // (plotters fills every triangle: a cross tells the plain blocks apart.)
            chart
                .draw_series(std::iter::once(Cross::new(
                    (plain, p),
                    7,
                    col.stroke_width(3),
                )))
                .map_err(|e| error(&e))?
                .label(format!("{}, plain blocks, mean", c.label()))
                .legend(move |(x, y)| Cross::new((x + 10, y), 5, col.stroke_width(3)));
        }
    }
    Ok(())
}
