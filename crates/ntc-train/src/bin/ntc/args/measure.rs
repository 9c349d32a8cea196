//! The measuring commands' arguments: `ntc eval`, `ntc report`, `ntc bench-train`.

use std::path::PathBuf;
use std::time::Duration;

use clap::Args;
use ntc_train::Kernel;
use ntc_train::pipeline::profile::Profile;
use ntc_train::tools::baseline::{Baseline, BcProfile};
use ntc_train::train::TrainConfig;

use super::{List, parse_bc, threads, time_budget};

/// `--uastc-rdo`: a quality scalar, or none.
#[derive(Clone, Copy, Debug)]
pub struct Rdo(pub Option<f32>);

fn parse_rdo(s: &str) -> Result<Rdo, String> {
    if s.eq_ignore_ascii_case("none") {
        return Ok(Rdo(None));
    }
    match s.parse::<f32>() {
        Ok(x) if (0.001..=50.0).contains(&x) => Ok(Rdo(Some(x))),
        _ => Err(format!(
            "{s:?} is not an RDO quality scalar (0.001 to 50) or none"
        )),
    }
}

#[derive(Args, Debug)]
pub struct BenchTrainArgs {
    /// Profiles to train, comma-separated (e.g. 0.2,0.5,1.0,2.25).
    #[arg(long = "profile", value_delimiter = ',', default_value = "0.5")]
    pub profiles: Vec<Profile>,
    /// Channels of the synthetic set.
    #[arg(long, default_value_t = 9, value_parser = clap::value_parser!(u8).range(1..=16))]
    pub channels: u8,
    /// Side of the synthetic set in texels.
    #[arg(long, default_value_t = 1024, value_parser = clap::value_parser!(u32).range(8..=8192))]
    pub size: u32,
    /// Steps to time per measurement.
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u32).range(1..))]
    pub steps: u32,
    /// Texels per step.
    #[arg(long, default_value_t = TrainConfig::default().batch)]
    pub batch: usize,
    /// Largest thread count (each count from 1 up is measured).
    #[arg(long, value_parser = threads)]
    pub threads: Option<usize>,
    /// Also measure the scalar reference-order kernel (slow).
    #[arg(long)]
    pub scalar: bool,
    /// Interleaved repeats of each measurement (the best of each is reported).
    #[arg(long, default_value_t = 3)]
    pub repeats: u32,
    /// Measure only this kernel (`scalar`, `portable`, `avx2`, `avx512`, `avx512bf16`,
    /// `amx`).
    #[arg(long)]
    pub kernel: Option<Kernel>,
    /// Also train this material folder or manifest (repeatable) on the path `ntc compress`
    /// runs (its rate fit, initialisation and schedule, seed 1), with the same profile,
    /// steps, batch, threads and kernel, and report it beside the synthetic figure.
    #[arg(long = "set", value_name = "MATERIAL")]
    pub sets: Vec<PathBuf>,
}

#[derive(Args, Debug)]
pub struct ReportArgs {
    /// Material folders or manifests, one per set.
    #[arg(required = true, value_name = "MATERIAL")]
    pub sets: Vec<PathBuf>,
    /// Output folder (created if missing): report.md, results.json, rd.png, ntc/*.ntc.
    #[arg(short, long)]
    pub output: PathBuf,
    /// NTC profiles to train, comma-separated (an empty value, `--profiles ''`, for none).
    #[arg(long, default_value = "0.2,0.5,1.0,2.25")]
    pub profiles: List<Profile>,
    /// Baselines to encode, comma-separated (`--baselines ''` for none): BC profiles
    /// (bc-medium, bc-high, ...) and Basis Universal transcoded to BC (basis-uastc,
    /// basis-etc1s).
    #[arg(long, default_value = "bc-medium,bc-high")]
    pub baselines: List<Baseline>,
    /// Also measure each NTC material transcoded to this BC profile (as transcode on load
    /// does; e.g. bc-high-adaptive): on disk the .ntc, in memory the BC blocks.
    #[arg(long, value_parser = parse_bc)]
    pub transcode: Option<BcProfile>,
    /// Measure the .ntc files an earlier run of this report left in OUTPUT/ntc instead of
    /// training them again (their training time from its results.json; a file trained with
    /// another profile, rate, batch, seed or weights is an error), and replace
    /// the report files.
    #[arg(long)]
    pub resume: bool,
    /// Also train NTC at a third of each set's BC medium rate (`ntc eval --baseline
    /// bc-medium`'s `ntc_target_bppc`), as `--bppc` would: the row `NTC 1/3 BC medium`.
    #[arg(long)]
    pub third_of_bc_medium: bool,
    /// Also train NTC at a quarter of each set's BC high rate (`ntc eval --baseline
    /// bc-high`'s `ntc_target_bppc`), as `--bppc` would: the row `NTC 1/4 BC high`.
    #[arg(long)]
    pub quarter_of_bc_high: bool,
    /// Training time per NTC run, in seconds.
    #[arg(long, value_name = "SECS", default_value = "100", value_parser = time_budget)]
    pub time_budget: Duration,
    /// Most training steps per NTC run (default: none, the time budget alone ends it).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub steps: Option<u32>,
    /// Texels per step.
    #[arg(long, default_value_t = TrainConfig::default().batch)]
    pub batch: usize,
    /// Seed of every NTC run.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long, value_parser = threads)]
    pub threads: Option<usize>,
    /// Downsample every set so that its longer side is at most this (quick previews).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=32768))]
    pub max_size: Option<u32>,
    /// Replace report files that already exist in the output folder.
    #[arg(long)]
    pub force: bool,
}

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// The .ntc file (with --baseline: the material folder or manifest).
    #[arg(value_name = "FILE.ntc|MATERIAL")]
    pub file: PathBuf,
    /// The material folder or manifest the .ntc file was made from.
    #[arg(value_name = "MATERIAL")]
    pub material: Option<PathBuf>,
    /// Encode the material with a baseline and measure that instead of a .ntc file: a BC
    /// profile (bc-medium or bc-high: BC1/BC4/BC5/BC7, all mips), or Basis Universal
    /// transcoded to BC (basis-uastc, basis-etc1s).
    #[arg(long)]
    pub baseline: Option<Baseline>,
    /// With --baseline basis-uastc: the RDO quality scalar (0.001 to 50, default 1.0; higher
    /// is smaller after zstd and worse), or `none` for no RDO.
    #[arg(long, value_name = "X|none", value_parser = parse_rdo)]
    pub uastc_rdo: Option<Rdo>,
    /// With --baseline basis-etc1s: the quality, 1 to 255 (default 128).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=255))]
    pub etc1s_quality: Option<u32>,
    /// Also measure FILE.ntc decoded and encoded again as BC with this profile (bc-medium,
    /// bc-high, bc-high-normals or bc-high-adaptive), as transcode on load and `decompress
    /// --format ktx2|dds` do: the cost of the second lossy step, against the same maps.
    #[arg(long)]
    pub transcode: Option<BcProfile>,
    /// Print one JSON object instead of a table (with --transcode: an array of two).
    #[arg(long)]
    pub json: bool,
    /// Worker threads (default: all cores).
    #[arg(long, value_parser = threads)]
    pub threads: Option<usize>,
}
