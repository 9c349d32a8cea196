//! The report's markdown: means over the sets beside the paper's, a row per run, NTC
//! against BC medium and BC high, and PSNR per channel.

use std::fmt::Write as _;

use crate::eval::Codec;
use crate::eval::Measurement as Row;
use crate::tools::baseline::BcProfile;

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
pub(super) fn codecs(rows: &[Row]) -> Vec<Codec> {
    first_seen(rows.iter().map(|r| r.codec.clone()))
}

/// The sets of `rows` in first-seen order.
pub(super) fn sets(rows: &[Row]) -> Vec<&str> {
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

/// The means of both rates per codec.
fn rates(rows: &[Row], codecs: &[Codec]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "\n## On disk and in GPU memory (means)\n");
    let _ = writeln!(s, "| codec | sets | mean PSNR | disk BPPC | memory BPPC |");
    let _ = writeln!(s, "|---|---|---|---|---|");
    for c in codecs {
        let of: Vec<&Row> = rows.iter().filter(|r| &r.codec == c).collect();
        let n = of.len().max(1) as f64;
        let disk = of.iter().map(|r| r.disk_bppc).sum::<f64>() / n;
        let memory = of.iter().map(|r| r.memory_bppc).sum::<f64>() / n;
        let (_, psnr, count) = mean(rows, c);
        let _ = writeln!(
            s,
            "| {} | {count} | {psnr:.2} dB | {disk:.3} | {memory:.3} |",
            c.label()
        );
    }
    s
}

/// The markdown report: means, a row per (set, codec), NTC against BC medium and BC high
/// (where they ran), and per-channel PSNR. `preamble` (how it was made) goes first.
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
    s.push_str(&rates(rows, &codecs));
    let _ = writeln!(s, "\n## Every run\n");
    let _ = writeln!(
        s,
        "| set | size, channels | codec | PSNR | BPPC | disk BPPC | memory BPPC | bytes | compression time | steps |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|");
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {}x{}, {} | {} | {:.2} dB | {:.3} | {:.3} | {:.3} | {} | {:.1} s | {} |",
            r.set,
            r.width,
            r.height,
            r.channels.len(),
            r.codec.label(),
            r.psnr,
            r.bppc,
            r.disk_bppc,
            r.memory_bppc,
            r.bytes,
            r.seconds.unwrap_or(0.0),
            r.steps.map_or("-".to_string(), |n| n.to_string())
        );
    }
    let ntc: Vec<&Codec> = codecs
        .iter()
        .filter(|c| matches!(c, Codec::Ntc { .. }))
        .collect();
    for (profile, name) in [
        (BcProfile::Medium, "BC medium"),
        (BcProfile::High, "BC high"),
    ] {
        let bc = Codec::Bc {
            profile: profile.name().to_string(),
        };
        if codecs.contains(&bc) && !ntc.is_empty() {
            against(&mut s, rows, &sets, &ntc, &bc, name);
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

/// The section "NTC against `name`": per set, each NTC row's PSNR minus the BC row's and
/// its size as a fraction of the BC row's.
fn against(s: &mut String, rows: &[Row], sets: &[&str], ntc: &[&Codec], bc: &Codec, name: &str) {
    let _ = writeln!(
        s,
        "\n## NTC against {name}\n\nPSNR difference (NTC - {name}) and size as a fraction of {name}'s.\n"
    );
    let _ = write!(s, "| set |");
    for c in ntc {
        let _ = write!(s, " {} |", c.label());
    }
    let _ = writeln!(s, "\n|---|{}", "---|".repeat(ntc.len()));
    for set in sets {
        let find = |c: &Codec| rows.iter().find(|r| r.set == *set && r.codec == *c);
        let Some(base) = find(bc) else { continue };
        let _ = write!(s, "| {set} |");
        for c in ntc {
            match find(c) {
                Some(r) => {
                    let _ = write!(
                        s,
                        " {:+.2} dB at {:.2}x |",
                        r.psnr - base.psnr,
                        r.bppc / base.bppc
                    );
                }
                None => s.push_str(" - |"),
            }
        }
        s.push('\n');
    }
}
