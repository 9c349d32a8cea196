//! `ntc compress`: the library's pipeline with a progress display.

use std::io::IsTerminal as _;
use std::time::{Duration, Instant};

use anyhow::Result;
use ntc_train::Event;
use ntc_train::train::Progress;

use crate::args::CompressArgs;

pub fn run(args: &CompressArgs) -> Result<()> {
    let options = args.settings.options();
    let mut reporter = Reporter::new();
    let (c, data) = ntc_train::compress_to_path(
        &args.input,
        &args.output,
        &options,
        |e| match e {
            Event::Loaded {
                maps,
                data,
                seconds,
            } => {
                let names: Vec<&str> = data.channels.iter().map(|c| c.name.as_str()).collect();
                eprintln!(
                    "loaded {maps} maps, {}x{}, {} channels ({}), {} mips in {seconds:.1} s; {} kernel",
                    data.width,
                    data.height,
                    data.channel_count(),
                    names.join(" "),
                    data.mips.len(),
                    ntc_train::Kernel::detect()
                );
                for (c, ch) in data.channels.iter().enumerate() {
                    if let Some(d) = ch.derived {
                        let [x, y] = d.inputs().map(usize::from);
                        eprintln!(
                            "{}: derived from {} and {} by the decoder, not trained; from the source's own x and y it scores {:.1} dB (its best)",
                            ch.name,
                            data.channels[x].name,
                            data.channels[y].name,
                            ntc_train::eval::derived_z_psnr(data, x, y, c)
                        );
                    }
                }
            }
            Event::Shape(chosen) => eprintln!("{}", describe_shape(chosen)),
            Event::Training(p) => reporter.update(p),
            Event::Trial(t) => {
                reporter.finish();
                eprintln!(
                    "trial: {:.3} BPPC (c0 {}, c1 {}; level 0 G0 {}x{}, G1 {}x{}), {} for {:.0}% of a run's length: PSNR {:.2} dB, {:+.2} dB from the target ({:.0} s)",
                    t.bppc,
                    t.channels.0,
                    t.channels.1,
                    t.level0[0].0,
                    t.level0[0].1,
                    t.level0[1].0,
                    t.level0[1].1,
                    if t.continued { "continued" } else { "trained" },
                    t.length * 100.0,
                    t.psnr,
                    t.margin,
                    t.seconds
                );
                reporter = Reporter::new();
            }
            _ => {}
        },
    )?;
    reporter.finish();
    if let Some(kept) = c.trials.iter().find(|t| t.chosen) {
        let verdict = if kept.margin >= 0.0 {
            format!("reached, {:+.2} dB", kept.margin)
        } else {
            format!("missed by {:.2} dB", -kept.margin)
        };
        println!(
            "target {verdict}: {} trials in {:.0} s, the file is the one at {:.3} BPPC",
            c.trials.len(),
            c.seconds,
            kept.bppc
        );
    }
    let secs = c.training.elapsed.as_secs_f64();
    println!(
        "{}: PSNR {:.2} dB, {:.3} BPPC, {} bytes; {} steps x {} texels in {:.1} s ({:.2} M texel-samples/s, {} threads)",
        args.output.display(),
        c.quality.psnr,
        ntc_format::bppc(c.bytes, data.width, data.height, data.channel_count()),
        c.bytes,
        c.training.steps,
        options.train.batch,
        secs,
        c.training.texel_samples as f64 / secs / 1e6,
        options.train.threads
    );
    Ok(())
}

/// One line on the shape to train: grids, channels, bits, network, and its rate.
fn describe_shape(c: &ntc_train::ChosenShape) -> String {
    let s = &c.shape;
    let grids = format!("G0 at W/{}", 1 << s.g0_shift);
    let hidden: Vec<String> = s.hidden.iter().map(|h| h.to_string()).collect();
    let why = match (&c.target, &c.note) {
        (Some(t), _) => format!("aimed at {t:.3}"),
        (None, Some(note)) => note.clone(),
        (None, None) => String::new(),
    };
    format!(
        "shape: {grids}, {} x {} bits; G1 {} x {} bits; hidden {}: {:.3} BPPC ({why})",
        s.c0,
        s.b0,
        s.c1,
        s.b1,
        hidden.join(", "),
        c.bppc
    )
}

/// Training progress: a bar on a terminal, a plain line every few seconds otherwise.
struct Reporter {
    bar: Option<indicatif::ProgressBar>,
    last_line: Instant,
}

impl Reporter {
    fn new() -> Reporter {
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = indicatif::ProgressBar::new(1);
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "{bar:30} {pos}/{len} steps  {msg}  [{elapsed_precise} < {eta_precise}]",
                )
                .expect("valid template"),
            );
            bar
        });
        Reporter {
            bar,
            last_line: Instant::now(),
        }
    }

    fn update(&mut self, p: &Progress) {
        let phase = if p.rounded { " (rounded)" } else { "" };
        if let Some(bar) = &self.bar {
            bar.set_length(u64::from(p.steps));
            bar.set_position(u64::from(p.step));
            bar.set_message(format!(
                "loss {:.2e}  psnr~{:.2} dB{phase}",
                p.loss, p.psnr_estimate
            ));
        } else if self.last_line.elapsed() >= Duration::from_secs(10) || p.done >= 1.0 {
            self.last_line = Instant::now();
            let done = f64::from(p.done).max(1e-6);
            let eta = p.elapsed.as_secs_f64() * (1.0 - done) / done;
            eprintln!(
                "step {}/{}  loss {:.3e}  psnr~{:.2} dB{phase}  {:.0} s elapsed, eta {:.0} s",
                p.step,
                p.steps,
                p.loss,
                p.psnr_estimate,
                p.elapsed.as_secs_f64(),
                eta
            );
        }
    }

    fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish();
        }
    }
}
