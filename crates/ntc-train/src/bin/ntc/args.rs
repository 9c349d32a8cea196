//! The command line's types: every argument, typed, with its help text.

use std::path::PathBuf;
use std::time::Duration;

use clap::{Args, Parser, Subcommand};
use ntc_format::Addressing;
use ntc_train::io::decompress::OutputFormat;
use ntc_train::pipeline::profile::{Bits, G0Divisor, Profile, ShapeOverrides};
use ntc_train::tools::baseline::BcProfile;
use ntc_train::tools::baseline::bcfile::Supercompression;
use ntc_train::train::TrainConfig;

mod measure;
mod shader;
pub use measure::{BenchTrainArgs, EvalArgs, ReportArgs};
pub use shader::{ShaderArgs, ShaderPrecision};

#[derive(Parser, Debug)]
#[command(
    name = "ntc",
    version,
    about = "Neural texture compression for material texture sets",
    long_about = "Compresses a whole material (color, normal, roughness, ao, height, ...) and its \
                  mip chain into one .ntc file of quantized latent grids and a small MLP, \
                  trained on the CPU."
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Compress a material folder (`<Set>_<map>.<ext>` files) or a TOML manifest.
    ///
    /// By default training runs for a time budget: 5 minutes for a 1024x1024 set (the best
    /// quality two cores reach in about that time), less for smaller sets (in proportion to
    /// the texel count, at least 30 s). --time-budget sets another length; --steps alone a
    /// fixed number of steps (reproducible for a seed, thread count and kernel).
    Compress(CompressArgs),
    /// Describe a .ntc file: dimensions, channels, feature levels, network, size and BPPC.
    Info {
        /// The .ntc file.
        file: PathBuf,
    },
    /// Write the maps of a .ntc file back as image files.
    Decompress(DecompressArgs),
    /// Measure training speed: texel-samples/s, GFLOP/s and the fraction of the peak of the
    /// unit each kernel's products run on (AMX, AVX512-BF16, FP32 FMA), measured on the
    /// spot, for each kernel and thread count.
    BenchTrain(BenchTrainArgs),
    /// Rate-distortion report: NTC profiles and BC baselines on material sets, written as
    /// markdown (report.md), JSON (results.json) and a PSNR-over-BPPC plot (rd.png).
    #[command(
        after_help = "Example (docs/RESULTS.md):\n  ntc report materials/*/ -o results --time-budget 60"
    )]
    Report(ReportArgs),
    /// Measure a .ntc file against the original maps (PSNR pooled, per channel, per mip), or,
    /// with --baseline, a BC encoding of the maps by the same definitions.
    #[command(
        after_help = "Examples:\n  ntc eval mat.ntc materials/Bricks075B\n  ntc eval --baseline bc-medium materials/Bricks075B"
    )]
    Eval(EvalArgs),
    /// Compress a library: every material folder in a folder, or a TOML list with
    /// per-material settings, into OUTDIR/NAME.ntc and NAME.json (its record). Safe to
    /// rerun (up-to-date materials are skipped, unfinished ones redone) and to split over a
    /// scheduler's tasks (--shard auto for Slurm arrays and Kubernetes Indexed Jobs).
    #[command(
        after_help = "Examples (docs/BATCH.md):\n  ntc batch materials/ -o out --time-budget 120 --jobs 2\n  ntc batch library.toml -o out --shard auto      # in each array task\n  ntc batch --summarize -o out                    # after them all"
    )]
    Batch(BatchArgs),
    /// Write the decode library for a material's network in WGSL, HLSL, GLSL, MSL or SPIR-V,
    /// for an engine's own shaders (docs/RUNTIME.md, "In another engine").
    #[command(
        after_help = "Example:\n  ntc shader --lang hlsl --for rock.ntc --precision f16 -o ntc_decode.hlsl"
    )]
    Shader(ShaderArgs),
}

/// `--shard I/N` or `auto`.
#[derive(Clone, Copy, Debug)]
pub enum ShardArg {
    Fixed(ntc_train::tools::batch::Shard),
    Auto,
}

fn shard(s: &str) -> Result<ShardArg, String> {
    if s == "auto" {
        Ok(ShardArg::Auto)
    } else {
        s.parse().map(ShardArg::Fixed)
    }
}

/// `--jobs`: at least 1.
fn jobs(s: &str) -> Result<usize, String> {
    at_least_one(s, "--jobs")
}

#[derive(Args, Debug)]
pub struct BatchArgs {
    /// The library: a folder of material folders, or a `.toml` list (docs/BATCH.md).
    #[arg(required_unless_present = "summarize")]
    pub library: Option<PathBuf>,
    /// Output folder (created if missing).
    #[arg(short, long, value_name = "OUTDIR")]
    pub output: PathBuf,
    /// This task's piece of the library, I/N (material i, by name, is shard i % N's), or
    /// auto: from a Slurm array task or a Kubernetes Indexed Job's environment.
    #[arg(long, value_parser = shard)]
    pub shard: Option<ShardArg>,
    /// Materials compressed at once; the threads are shared between them.
    #[arg(long, default_value_t = 1, value_parser = jobs)]
    pub jobs: usize,
    /// Merge OUTDIR's records into summary.json and summary.md (alone: only that; after a
    /// run: once it is done). A run of the whole library (no --shard) always writes them.
    #[arg(long)]
    pub summarize: bool,
    #[command(flatten)]
    pub settings: Settings,
}

/// A comma-separated list in one argument, where an empty value is an empty list (which
/// clap's `value_delimiter` cannot say: it parses `''` as one empty item).
#[derive(Clone, Debug, PartialEq)]
pub struct List<T>(pub Vec<T>);

impl<T> std::str::FromStr for List<T>
where
    T: std::str::FromStr,
    T::Err: std::fmt::Display,
{
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        s.split(',')
            .map(str::trim)
            .filter(|item| !item.is_empty())
            .map(|item| item.parse().map_err(|e: T::Err| e.to_string()))
            .collect::<Result<_, _>>()
            .map(List)
    }
}

/// `--time-budget SECS`: a positive number of seconds.
fn time_budget(s: &str) -> Result<Duration, String> {
    let secs: f64 = s.parse().map_err(|e| format!("{e}"))?;
    ntc_train::pipeline::time_budget(secs).map_err(|e| e.to_string())
}

/// `--bppc X`: a positive rate.
fn bppc(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
        _ => Err(format!(
            "{s:?} is not a rate: give a positive number of bits per pixel per channel"
        )),
    }
}

/// `--target-psnr-channel NAME=DB`.
fn channel_target(s: &str) -> Result<(String, f64), String> {
    let (name, db) = s
        .split_once('=')
        .ok_or_else(|| format!("{s:?}: give NAME=DB, e.g. normal=38"))?;
    let db: f64 = db
        .parse()
        .map_err(|_| format!("{s:?}: {db:?} is not a number of dB"))?;
    Ok((name.to_string(), db))
}

/// `--threads`: at least 1.
fn threads(s: &str) -> Result<usize, String> {
    at_least_one(s, "--threads")
}

/// A count for `flag`, at least 1.
fn at_least_one(s: &str, flag: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(0) => Err(format!("{flag} must be at least 1")),
        Ok(n) => Ok(n),
        Err(e) => Err(e.to_string()),
    }
}

#[derive(Args, Debug)]
pub struct CompressArgs {
    /// Material folder or `.toml` manifest.
    pub input: PathBuf,
    /// Output `.ntc` file (written atomically).
    #[arg(short, long)]
    pub output: PathBuf,
    #[command(flatten)]
    pub settings: Settings,
}

/// What decides the output of `compress` (and of every material of `batch`).
#[derive(Args, Debug)]
pub struct Settings {
    /// Quality profile, named for its rate in bits per pixel per channel: 0.2, 0.5, 1.0 or
    /// 2.25. The latent channel counts are fitted to that rate (within 5%) for the set's
    /// size and channel count; a set too small for it gets the profile's own shape.
    #[arg(long, default_value = "1.0")]
    pub profile: Profile,
    /// Aim at this rate instead, in bits per pixel per channel (the whole file over width x
    /// height x channels of mip 0), within 2%: e.g. a third of what `ntc eval --baseline
    /// bc-medium` reports. The design follows the profile nearest it.
    #[arg(long, value_name = "BPPC", value_parser = bppc,
          conflicts_with_all = ["g0_divisor", "c0", "b0", "c1", "b1"])]
    pub bppc: Option<f64>,
    /// Find the smallest file whose pooled PSNR reaches this many dB, in at most twice one
    /// run's time: a run at the first rate (--bppc or the profile's), then latent channels
    /// taken out of the trained model (or, where a channel is too coarse a step, its finest
    /// grid resampled smaller), each step trained on and measured (docs/TRAINING.md).
    #[arg(long, value_name = "DB", help_heading = "Rate control")]
    pub target_psnr: Option<f64>,
    /// A channel (normal.x) or a map (normal: each of its channels) that must reach DB too;
    /// repeatable.
    #[arg(long, value_name = "NAME=DB", value_parser = channel_target, help_heading = "Rate control")]
    pub target_psnr_channel: Vec<(String, f64)>,
    /// Training steps: alone, exactly this many (reproducible); with --time-budget, at most
    /// this many.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub steps: Option<u32>,
    /// Texels per step, on average over the run (see --batch-growth).
    #[arg(long, default_value_t = TrainConfig::default().batch)]
    pub batch: usize,
    /// Train for this many seconds; the learning-rate decay and the rounded tail are fitted
    /// to it [default: 300 for a 1024x1024 set, in proportion to the texel count below that, at
    /// least 30; none with --steps alone]
    #[arg(long, value_name = "SECS", value_parser = time_budget)]
    pub time_budget: Option<Duration>,
    /// Seed of all random draws (results are reproducible for a seed, thread count and
    /// kernel).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long, value_parser = threads)]
    pub threads: Option<usize>,
    /// Adam learning rate of the latent grids (cosine-annealed to 0).
    #[arg(long, default_value_t = TrainConfig::default().lr_latents)]
    pub lr_latents: f32,
    /// Adam learning rate of the network (cosine-annealed to 0).
    #[arg(long, default_value_t = TrainConfig::default().lr_network)]
    pub lr_network: f32,
    /// How many times the last step's batch exceeds the first's (the batch grows linearly
    /// over the run, its mean --batch; 1: constant)
    #[arg(long, default_value_t = TrainConfig::default().batch_growth)]
    pub batch_growth: f32,
    /// Level j's latents learn at --lr-latents times this to the power j (level 0 the
    /// finest; 1: one rate for all)
    #[arg(long, default_value_t = TrainConfig::default().latent_lr_level_ratio)]
    pub latent_lr_level_ratio: f32,
    /// Share (0 to 0.9) of each step's texels drawn where the error is, importance-weighted
    /// so the loss stays the plain mean (0: uniform; not the default:
    /// docs/results/experiments/2026-12-21-error-driven-sampling.md)
    #[arg(long, default_value_t = TrainConfig::default().error_sampling)]
    pub error_sampling: f32,
    /// Share of the run, at its end, whose latent reads are rounded to the codes the file
    /// stores (the gradient passing straight through the rounding) instead of noisy (0 to
    /// 0.9; 0: noise until the end or the finetune, as in the paper)
    #[arg(long, value_name = "SHARE",
          default_value_t = TrainConfig::default().straight_through_fraction)]
    pub straight_through: f32,
    /// Share of the run, at its very end, that trains the network alone on the rounded,
    /// frozen latents (0 to 0.9; the paper's last phase; not the default:
    /// docs/results/experiments/2026-12-22-rounded-reads-at-the-end.md)
    #[arg(long, value_name = "SHARE", default_value_t = TrainConfig::default().finetune_fraction)]
    pub finetune: f32,
    /// Steps between a level's latent updates (Adam on the gradients summed over them), at
    /// least: more texel-samples per pass over the grids
    #[arg(long, default_value_t = TrainConfig::default().latent_interval,
          value_parser = clap::value_parser!(u32).range(1..=64))]
    pub latent_interval: u32,
    /// Space a level's latent updates out further where its grids are large for the batch:
    /// one per (latent values / (batch x N)) of its steps where that is more than
    /// --latent-interval (the 2048^2 sets' finest level: 9 to 16 steps); 0: the interval alone
    #[arg(long, value_name = "N", default_value_t = TrainConfig::default().latent_values_per_texel)]
    pub latent_values_per_texel: u32,
    /// Experimental: update only the latent cells the batch touched on large grids, catching
    /// the others up later (the dense pass's update; no faster than it on 2 AVX-512 cores)
    #[arg(long)]
    pub sparse_latents: bool,
    /// Precision of the network's weights: f16 (every decoder), or int8 (the last 20% of the
    /// run trains for it; GPUs run it as packed 8-bit integer dot products)
    #[arg(long, value_enum, default_value_t = WeightsArg::F16)]
    pub weights: WeightsArg,
    /// Normal maps use the DirectX convention (green = -Y); they are flipped to OpenGL and
    /// flipped back by `decompress`.
    #[arg(long)]
    pub normal_y_down: bool,
    /// A normal map's z: stored as a trained channel, or derived from x and y by the decoder
    /// (format 1.2, as engines do with BC5 normals; z still counts in BPPC and is scored
    /// against the source's z, so sets whose normals are not unit length lose)
    #[arg(long, value_enum, default_value_t = NormalZArg::Stored)]
    pub normal_z: NormalZArg,
    /// How the latents start: uniform noise, or the principal components of the texels
    /// each grid cell covers; auto: the latter for a run short for its grids (fewer than
    /// 14 texel-samples per latent of the finest level: a short budget on a large set;
    /// a budgeted run times a few probe steps first to count its steps)
    #[arg(long, value_enum, default_value_t = LatentInitArg::Auto)]
    pub latent_init: LatentInitArg,
    /// Resample maps of different sizes to the largest instead of failing.
    #[arg(long)]
    pub resize: bool,
    /// Downsample the set so that its longer side is at most this many texels.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=32768))]
    pub max_size: Option<u32>,
    /// Texture addressing the material is trained for.
    #[arg(long, value_enum, default_value_t = AddressingArg::Wrap)]
    pub addressing: AddressingArg,
    /// Manual shape: G0 of the first level at the texture size divided by this (2 or 4).
    #[arg(long, help_heading = "Manual shape")]
    pub g0_divisor: Option<G0Divisor>,
    /// Manual shape: channels per G0 cell.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=64), help_heading = "Manual shape")]
    pub c0: Option<u32>,
    /// Manual shape: bits per G0 value (1, 2, 4 or 8).
    #[arg(long, help_heading = "Manual shape")]
    pub b0: Option<Bits>,
    /// Manual shape: channels per G1 cell.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=64), help_heading = "Manual shape")]
    pub c1: Option<u32>,
    /// Manual shape: bits per G1 value (1, 2, 4 or 8).
    #[arg(long, help_heading = "Manual shape")]
    pub b1: Option<Bits>,
    /// Manual shape: hidden layer widths, comma-separated [default: 64,64; 64,64,64 for a
    /// run of 600 s or more per 1024x1024 texels near profile 1.0's rate (with a manual shape: the
    /// --profile or --bppc given), on sets of at least 512x512]
    #[arg(long, value_delimiter = ',', help_heading = "Manual shape")]
    pub hidden: Option<Vec<usize>>,
}

impl Settings {
    /// The library's options for these arguments (checked by the library).
    pub fn options(&self) -> ntc_train::Options {
        ntc_train::Options {
            profile: self.profile,
            bppc: self.bppc,
            overrides: ShapeOverrides {
                g0_divisor: self.g0_divisor,
                c0: self.c0,
                b0: self.b0,
                c1: self.c1,
                b1: self.b1,
                hidden: self.hidden.clone(),
            },
            load: ntc_train::io::load::LoadOptions {
                normal_y_down: self.normal_y_down,
                resize: self.resize,
                max_size: self.max_size,
                normal_z: self.normal_z.into(),
            },
            train: TrainConfig {
                steps: self.steps,
                batch: self.batch,
                seed: self.seed,
                threads: self.threads.unwrap_or_else(all_cores),
                lr_latents: self.lr_latents,
                lr_network: self.lr_network,
                batch_growth: self.batch_growth,
                latent_interval: self.latent_interval,
                latent_values_per_texel: self.latent_values_per_texel,
                straight_through_fraction: self.straight_through,
                finetune_fraction: self.finetune,
                sparse_latents: self.sparse_latents,
                time_budget: self.time_budget,
                int8: self.weights == WeightsArg::Int8,
                latent_init: match self.latent_init {
                    LatentInitArg::Auto => ntc_train::train::LatentInit::Auto,
                    LatentInitArg::Uniform => ntc_train::train::LatentInit::Uniform,
                    LatentInitArg::Pca => ntc_train::train::LatentInit::Pca,
                },
                latent_lr_level_ratio: self.latent_lr_level_ratio,
                error_sampling: self.error_sampling,
                ..TrainConfig::default()
            },
            addressing: self.addressing.into(),
            target: (self.target_psnr.is_some() || !self.target_psnr_channel.is_empty()).then(
                || ntc_train::QualityTarget {
                    psnr: self.target_psnr,
                    channels: self.target_psnr_channel.clone(),
                },
            ),
        }
    }
}

/// The default thread count: every core.
pub fn all_cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// `--weights`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum WeightsArg {
    F16,
    Int8,
}

/// `--latent-init`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum LatentInitArg {
    Auto,
    Uniform,
    Pca,
}

/// `--normal-z`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum NormalZArg {
    Stored,
    Derived,
}

impl From<NormalZArg> for ntc_train::io::load::NormalZ {
    fn from(a: NormalZArg) -> Self {
        match a {
            NormalZArg::Stored => Self::Stored,
            NormalZArg::Derived => Self::Derived,
        }
    }
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum AddressingArg {
    Wrap,
    Clamp,
}

impl From<AddressingArg> for Addressing {
    fn from(a: AddressingArg) -> Addressing {
        match a {
            AddressingArg::Wrap => Addressing::Wrap,
            AddressingArg::Clamp => Addressing::Clamp,
        }
    }
}

#[derive(Args, Debug)]
pub struct DecompressArgs {
    /// The .ntc file.
    pub file: PathBuf,
    /// Output folder (created if missing).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Also write mips 1.. as `<map>_mipN.<ext>`.
    #[arg(long)]
    pub all_mips: bool,
    /// File format: png (8-bit where the source was 8-bit, 16-bit otherwise), exr (32-bit
    /// float; sRGB channels stay sRGB-encoded, as stored), or ktx2 / dds (BCn blocks with
    /// every mip, the format from --bc; sRGB maps in the format's sRGB form).
    #[arg(long, default_value_t = OutputFormat::Png)]
    pub format: OutputFormat,
    /// With --format ktx2|dds: the BC profile, high (BC7 for 3-4 channel maps), medium (BC1
    /// colour, BC3 for 4 channels), high-normals (high, with a 3-channel normal map as BC5
    /// x, y plus BC4 z: `<map>_0` and `<map>_2`) or high-adaptive (high, with each 3-channel
    /// normal map as BC7 or as BC5 + BC4, whichever has clearly less error); all BC4 for one
    /// channel and BC5 for two (a normal map whose z is derived is written as BC5 x, y).
    #[arg(long, value_parser = parse_bc)]
    pub bc: Option<BcProfile>,
    /// With --format ktx2: each level Zstandard-supercompressed at this level (1 to 22, 0
    /// for zstd's default; default 19), or `none` for the blocks as they are.
    #[arg(long, value_name = "LEVEL|none")]
    pub zstd: Option<Supercompression>,
    /// Replace files that already exist in the output folder.
    #[arg(long)]
    pub force: bool,
    /// Worker threads (default: all cores).
    #[arg(long, value_parser = threads)]
    pub threads: Option<usize>,
}

fn parse_bc(s: &str) -> Result<BcProfile, String> {
    s.parse()
}
