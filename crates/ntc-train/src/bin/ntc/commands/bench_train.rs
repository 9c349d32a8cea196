//! `ntc bench-train`: training throughput against the FMA peak measured beside it.

use anyhow::{Result, ensure};
use ntc_train::tools::bench;
use ntc_train::{Kernel, train};

use crate::args::{BenchTrainArgs, all_cores};

pub fn run(args: &BenchTrainArgs) -> Result<()> {
    ensure!(args.batch >= 1, "--batch must be at least 1");
    let set = ntc_train::io::load::synthetic_set(args.size, args.size, usize::from(args.channels));
    for profile in &args.profiles {
        profile_table(args, &set, *profile)?;
    }
    println!();
    Ok(())
}

fn profile_table(
    args: &BenchTrainArgs,
    set: &ntc_train::io::load::TextureSetData,
    profile: ntc_train::pipeline::profile::Profile,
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
        "{:<11} {:>7} {:>16} {:>9} {:>26} {:>8}",
        "kernel", "threads", "texel-samples/s", "GFLOP/s", "peak of its unit", "of peak"
    );
    let kernels: Vec<Kernel> = match args.kernel {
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
    };
    for kernel in kernels {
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
            let (peak_s, frac) = match peak {
                Some(p) => (
                    format!("{p:.0} GFLOP/s {}", bench::peak_unit(kernel)),
                    format!("{:.1}%", 100.0 * m.gflops / p),
                ),
                None => ("-".to_string(), "-".to_string()),
            };
            println!(
                "{:<11} {:>7} {:>16.0} {:>9.1} {:>26} {:>8}",
                format!("{kernel:?}"),
                t,
                m.samples_per_second,
                m.gflops,
                peak_s,
                frac
            );
        }
    }
    println!();
    Ok(())
}
