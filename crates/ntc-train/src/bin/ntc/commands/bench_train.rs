//! `ntc bench-train`: training throughput against the FMA peak measured beside it, on the
//! synthetic set and on real sets (`--set`) trained as `ntc compress` trains them.

use anyhow::{Context as _, Result, ensure};
use ntc_train::io::load::{self, LoadOptions, TextureSetData};
use ntc_train::pipeline::Options;
use ntc_train::pipeline::profile::Profile;
use ntc_train::tools::bench::{self, Throughput};
use ntc_train::{Kernel, train};

use crate::args::{BenchTrainArgs, all_cores};

/// A real set to measure beside the synthetic one.
struct RealSet {
    name: String,
    data: TextureSetData,
}

pub fn run(args: &BenchTrainArgs) -> Result<()> {
    ensure!(args.batch >= 1, "--batch must be at least 1");
    let set = load::synthetic_set(args.size, args.size, usize::from(args.channels));
    let reals = args
        .sets
        .iter()
        .map(|path| {
            let options = LoadOptions::default();
            let data = load::discover(path, &options)
                .and_then(|specs| load::load(&specs, &options))
                .with_context(|| format!("--set {}", path.display()))?;
            let name = path.file_name().map_or_else(
                || path.display().to_string(),
                |n| n.to_string_lossy().into_owned(),
            );
            Ok(RealSet { name, data })
        })
        .collect::<Result<Vec<_>>>()?;
    for profile in &args.profiles {
        profile_table(args, &set, &reals, *profile)?;
    }
    println!();
    Ok(())
}

fn profile_table(
    args: &BenchTrainArgs,
    set: &TextureSetData,
    reals: &[RealSet],
    profile: Profile,
) -> Result<()> {
    let shape = profile.shape();
    let model = train::init_model(set, &shape, 1);
    println!(
        "profile {profile}, {} channels, {s}x{s}, batch {}: {} MLP multiply-adds per texel, {:.0} training FLOP per texel-sample",
        args.channels,
        args.batch,
        model.multiply_adds(),
        bench::training_flops_per_sample(&model),
        s = args.size,
    );
    println!(
        "{:<32} {:>7} {:>16} {:>9} {:>26} {:>8} {:>12}",
        "kernel",
        "threads",
        "texel-samples/s",
        "GFLOP/s",
        "peak of its unit",
        "of peak",
        "x synthetic"
    );
    for kernel in kernels(args)? {
        for t in 1..=args.threads.unwrap_or_else(all_cores) {
            // Best of interleaved peak and training measurements on the same threads: the
            // machine is shared, so only the ratio of the two is meaningful.
            let (m, peak) = bench::measure_against_peak(
                set,
                &shape,
                kernel,
                t,
                args.steps,
                args.batch,
                args.repeats,
            )?;
            print_row(&format!("{kernel:?}"), kernel, t, m, peak, None);
            for real in reals {
                let (r, multiply_adds, peak) = measure_real(args, real, profile, kernel, t)?;
                let label = format!("  {}: {multiply_adds} MAC", real.name);
                print_row(&label, kernel, t, r, peak, Some(r.gflops / m.gflops));
            }
        }
    }
    println!();
    Ok(())
}

fn kernels(args: &BenchTrainArgs) -> Result<Vec<Kernel>> {
    Ok(match args.kernel {
        Some(k) => {
            ensure!(
                k.is_supported(),
                "this CPU does not support the {k:?} kernel"
            );
            vec![k]
        }
        None => Kernel::ALL
            .into_iter()
            .filter(|k| (args.scalar || *k != Kernel::Scalar) && k.is_supported())
            .collect(),
    })
}

/// The best of `--repeats` measurements of a real set on the compress path, and the best
/// peak of the kernel's unit measured between them (the machine is shared: a peak taken
/// beside the synthetic rows would not be this row's).
fn measure_real(
    args: &BenchTrainArgs,
    real: &RealSet,
    profile: Profile,
    kernel: Kernel,
    threads: usize,
) -> Result<(Throughput, u64, Option<f64>)> {
    let options = Options {
        profile,
        train: train::TrainConfig {
            steps: Some(args.steps),
            batch: args.batch,
            threads,
            seed: 1,
            ..Default::default()
        },
        ..Default::default()
    };
    let mut best: Option<bench::SetThroughput> = None;
    let mut peak: Option<f64> = None;
    for _ in 0..args.repeats.max(1) {
        if let Some(p) = bench::peak_for(kernel, threads) {
            peak = Some(peak.map_or(p, |q| q.max(p)));
        }
        let m = bench::measure_set(&real.data, &options, kernel)
            .with_context(|| format!("training {}", real.name))?;
        if best.is_none_or(|b| m.throughput.samples_per_second > b.throughput.samples_per_second) {
            best = Some(m);
        }
    }
    let best = best.expect("at least one repeat");
    Ok((best.throughput, best.multiply_adds, peak))
}

fn print_row(
    label: &str,
    kernel: Kernel,
    threads: usize,
    m: Throughput,
    peak: Option<f64>,
    ratio: Option<f64>,
) {
    let (peak_s, frac) = match peak {
        Some(p) => (
            format!("{p:.0} GFLOP/s {}", bench::peak_unit(kernel)),
            format!("{:.1}%", 100.0 * m.gflops / p),
        ),
        None => ("-".to_string(), "-".to_string()),
    };
    let ratio = ratio.map_or_else(String::new, |r| format!("{r:.2}x"));
    println!(
        "{label:<32} {threads:>7} {:>16.0} {:>9.1} {peak_s:>26} {frac:>8} {ratio:>12}",
        m.samples_per_second, m.gflops,
    );
}
