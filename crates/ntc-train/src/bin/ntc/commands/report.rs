//! `ntc report`: NTC profiles and BC baselines over many sets.

use anyhow::Result;
use ntc_train::tools::baseline::BcAim;
use ntc_train::tools::report::{ReportConfig, ReportRun};
use ntc_train::train::TrainConfig;

use super::with_threads;
use crate::args::{ReportArgs, all_cores};

pub fn run(args: &ReportArgs) -> Result<()> {
    let threads = args.threads.unwrap_or_else(all_cores);
    let options = ntc_train::Options {
        train: TrainConfig {
            steps: args.steps,
            batch: args.batch,
            seed: args.seed,
            threads,
            time_budget: Some(args.time_budget),
            ..TrainConfig::default()
        },
        ..ntc_train::Options::default()
    };
    options.check()?;
    let run = ReportRun {
        sets: args.sets.clone(),
        output: args.output.clone(),
        config: ReportConfig {
            profiles: args.profiles.0.clone(),
            baselines: args.baselines.0.clone(),
            transcode: args.transcode,
            train: options.train,
            aims: [
                (args.third_of_bc_medium, BcAim::ThirdOfMedium),
                (args.quarter_of_bc_high, BcAim::QuarterOfHigh),
            ]
            .into_iter()
            .filter_map(|(on, aim)| on.then_some(aim))
            .collect(),
        },
        max_size: args.max_size,
        force: args.force,
        resume: args.resume,
        command: std::env::args().collect(),
    };
    let files = with_threads(Some(threads), || {
        ntc_train::tools::report::run(&run, |line| eprintln!("{line}"))
    })??;
    for f in &files {
        println!("wrote {}", f.display());
    }
    Ok(())
}
