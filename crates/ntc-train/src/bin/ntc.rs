//! `ntc`: compress, inspect, decompress and evaluate neural-texture-compressed materials.

use std::io::IsTerminal as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context as _, Result, bail, ensure};
use clap::{Args, Parser, Subcommand};
use ntc_format::{Addressing, Limits, Material};
use ntc_train::decompress::OutputFormat;
use ntc_train::load::{self, LoadOptions};
use ntc_train::profile::Shape;
use ntc_train::train::{self, Progress, TrainConfig};
use ntc_train::{eval, info};

#[derive(Parser, Debug)]
#[command(
    name = "ntc",
    version,
    about = "Neural texture compression for material texture sets",
    long_about = "Compresses a whole material (color, normal, roughness, ao, height, ...) and its \
                  mip chain into one .ntc file of quantized latent grids and a small MLP, \
                  trained on the CPU."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Compress a material folder (`<Set>_<map>.<ext>` files) or a TOML manifest.
    Compress(CompressArgs),
    /// Describe a .ntc file: dimensions, channels, feature levels, network, size and BPPC.
    Info {
        /// The .ntc file.
        file: PathBuf,
    },
    /// Write the maps of a .ntc file back as image files.
    Decompress {
        /// The .ntc file.
        file: PathBuf,
        /// Output folder (created if missing).
        #[arg(short, long)]
        output: PathBuf,
        /// Also write mips 1.. as `<map>_mipN.<ext>`.
        #[arg(long)]
        all_mips: bool,
        /// Image format.
        #[arg(long, value_enum, default_value_t = OutputFormat::Png)]
        format: OutputFormat,
        /// Replace files that already exist in the output folder.
        #[arg(long)]
        force: bool,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Measure training speed: texel-samples/s, GFLOP/s and the fraction of this machine's
    /// FMA peak, measured on the spot, for each kernel and thread count.
    BenchTrain {
        /// Profile to train.
        #[arg(long, default_value = "0.5")]
        profile: String,
        /// Channels of the synthetic set.
        #[arg(long, default_value_t = 9)]
        channels: usize,
        /// Side of the synthetic set in texels.
        #[arg(long, default_value_t = 1024)]
        size: u32,
        /// Steps to time per measurement.
        #[arg(long, default_value_t = 100)]
        steps: u32,
        /// Texels per step.
        #[arg(long, default_value_t = TrainConfig::default().batch)]
        batch: usize,
        /// Largest thread count (each count from 1 up is measured).
        #[arg(long)]
        threads: Option<usize>,
        /// Also measure the scalar reference-order kernel (slow).
        #[arg(long)]
        scalar: bool,
    },
    /// Measure a .ntc file against the original maps: PSNR pooled, per channel, per mip.
    Eval {
        /// The .ntc file.
        file: PathBuf,
        /// The material folder or manifest it was made from.
        material: PathBuf,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
    },
}

#[derive(Args, Debug)]
struct CompressArgs {
    /// Material folder or `.toml` manifest.
    input: PathBuf,
    /// Output `.ntc` file (written atomically).
    #[arg(short, long)]
    output: PathBuf,
    /// Quality profile, roughly the bits per pixel per channel: 0.2, 0.5, 1.0 or 2.25.
    #[arg(long, default_value = "1.0")]
    profile: String,
    /// Training steps.
    #[arg(long, default_value_t = TrainConfig::default().steps)]
    steps: u32,
    /// Texels per step.
    #[arg(long, default_value_t = TrainConfig::default().batch)]
    batch: usize,
    /// Stop training after about this many seconds (lowers --steps to fit).
    #[arg(long, value_name = "SECS")]
    time_budget: Option<f64>,
    /// Seed of all random draws (results are reproducible for a seed and thread count).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Adam learning rate of the latent grids (cosine-annealed to 0).
    #[arg(long, default_value_t = TrainConfig::default().lr_latents)]
    lr_latents: f32,
    /// Adam learning rate of the network (cosine-annealed to 0).
    #[arg(long, default_value_t = TrainConfig::default().lr_network)]
    lr_network: f32,
    /// Normal maps use the DirectX convention (green = -Y); they are flipped to OpenGL and
    /// flipped back by `decompress`.
    #[arg(long)]
    normal_y_down: bool,
    /// Resample maps of different sizes to the largest instead of failing.
    #[arg(long)]
    resize: bool,
    /// Downsample the set so that its longer side is at most this many texels.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=32768))]
    max_size: Option<u32>,
    /// Texture addressing the material is trained for.
    #[arg(long, value_enum, default_value_t = AddressingArg::Wrap)]
    addressing: AddressingArg,
    /// Manual shape: G0 of the first level at the texture size divided by this (2 or 4).
    #[arg(long, value_parser = ["2", "4"], help_heading = "Manual shape")]
    g0_divisor: Option<String>,
    /// Manual shape: channels per G0 cell.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=64), help_heading = "Manual shape")]
    c0: Option<u32>,
    /// Manual shape: bits per G0 value (1, 2, 4 or 8).
    #[arg(long, value_parser = ["1", "2", "4", "8"], help_heading = "Manual shape")]
    b0: Option<String>,
    /// Manual shape: channels per G1 cell.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=64), help_heading = "Manual shape")]
    c1: Option<u32>,
    /// Manual shape: bits per G1 value (1, 2, 4 or 8).
    #[arg(long, value_parser = ["1", "2", "4", "8"], help_heading = "Manual shape")]
    b1: Option<String>,
    /// Manual shape: hidden layer widths, comma-separated.
    #[arg(long, value_delimiter = ',', help_heading = "Manual shape")]
    hidden: Option<Vec<usize>>,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum AddressingArg {
    Wrap,
    Clamp,
}

fn read_material(file: &Path) -> Result<(Material, u64)> {
    let limits = Limits::default();
    let bytes = ntc_format::read_bounded(file, limits.max_file_size)?;
    let material = Material::from_bytes(&bytes, &limits)
        .with_context(|| format!("{} is not a valid .ntc file", file.display()))?;
    Ok((material, bytes.len() as u64))
}

fn with_threads<T: Send>(threads: Option<usize>, f: impl FnOnce() -> T + Send) -> Result<T> {
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(t) = threads {
        ensure!(t >= 1, "--threads must be at least 1");
        builder = builder.num_threads(t);
    }
    Ok(builder.build()?.install(f))
}

/// The absolute form of `path` even if it does not exist yet (its folder must).
fn absolute(path: &Path) -> PathBuf {
    if let Ok(p) = path.canonicalize() {
        return p;
    }
    let parent = path.parent().filter(|p| !p.as_os_str().is_empty());
    let parent = parent.map_or_else(|| PathBuf::from("."), Path::to_path_buf);
    match (parent.canonicalize(), path.file_name()) {
        (Ok(dir), Some(name)) => dir.join(name),
        _ => path.to_path_buf(),
    }
}

fn compress(args: CompressArgs) -> Result<()> {
    let mut shape = Shape::profile(&args.profile)?;
    if let Some(d) = &args.g0_divisor {
        shape.g0_shift = if d == "2" { 1 } else { 2 };
    }
    if let Some(c) = args.c0 {
        shape.c0 = c;
    }
    if let Some(c) = args.c1 {
        shape.c1 = c;
    }
    if let Some(b) = &args.b0 {
        shape.b0 = b.parse()?;
    }
    if let Some(b) = &args.b1 {
        shape.b1 = b.parse()?;
    }
    if let Some(h) = &args.hidden {
        ensure!(
            !h.is_empty()
                && h.len() < ntc_format::MAX_LAYERS
                && h.iter().all(|&w| (1..=1024).contains(&w)),
            "--hidden takes 1 to {} widths of 1..=1024",
            ntc_format::MAX_LAYERS - 1
        );
        shape.hidden = h.clone();
    }
    ensure!(args.steps >= 1, "--steps must be at least 1");
    for (name, lr) in [
        ("--lr-latents", args.lr_latents),
        ("--lr-network", args.lr_network),
    ] {
        ensure!(
            lr.is_finite() && lr > 0.0 && lr < 10.0,
            "{name} must be in (0, 10), not {lr}"
        );
    }
    ensure!(
        (1..=1 << 24).contains(&args.batch),
        "--batch must be between 1 and 16777216 texels"
    );
    if let Some(t) = args.time_budget {
        ensure!(
            t.is_finite() && t > 0.0,
            "--time-budget must be a positive number of seconds"
        );
    }
    let options = LoadOptions {
        normal_y_down: args.normal_y_down,
        resize: args.resize,
        max_size: args.max_size,
    };
    let specs = load::discover(&args.input, &options)?;
    let out = absolute(&args.output);
    for spec in &specs {
        ensure!(
            absolute(&spec.path) != out,
            "the output {} is one of the input maps; choose another file name",
            args.output.display()
        );
    }
    if absolute(&args.input) == out {
        bail!("the output {} is the input manifest", args.output.display());
    }
    let load_start = Instant::now();
    let data = load::load(&specs, &options)?;
    eprintln!(
        "loaded {} maps, {}x{}, {} channels ({}), {} mips in {:.1} s",
        specs.len(),
        data.width,
        data.height,
        data.channel_count(),
        data.channels
            .iter()
            .map(|c| c.name.as_str())
            .collect::<Vec<_>>()
            .join(" "),
        data.mips.len(),
        load_start.elapsed().as_secs_f64()
    );

    let threads = args
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    ensure!(threads >= 1, "--threads must be at least 1");
    let config = TrainConfig {
        steps: args.steps,
        batch: args.batch,
        seed: args.seed,
        threads,
        time_budget: args.time_budget.map(Duration::from_secs_f64),
        lr_latents: args.lr_latents,
        lr_network: args.lr_network,
        ..TrainConfig::default()
    };
    let mut model = train::init_model(&data, &shape, args.seed);
    model.addressing = match args.addressing {
        AddressingArg::Wrap => Addressing::Wrap,
        AddressingArg::Clamp => Addressing::Clamp,
    };
    let reporter = Reporter::new(config.steps);
    let report = train::train(&mut model, &data, &config, |p| reporter.update(p))?;
    reporter.finish();

    let metadata = vec![
        (
            "encoder".to_string(),
            format!("ntc-rs {}", env!("CARGO_PKG_VERSION")),
        ),
        ("profile".to_string(), args.profile.clone()),
        ("steps".to_string(), report.steps.to_string()),
        ("batch".to_string(), args.batch.to_string()),
        ("seed".to_string(), args.seed.to_string()),
        ("threads".to_string(), threads.to_string()),
    ];
    let mut material = ntc_train::material_from_model(&model, &data, metadata);
    let decoded = with_threads(Some(threads), || ntc_train::decode_all(&material))?;
    let quality = eval::quality(&data, &decoded);
    material
        .metadata
        .push(("psnr".to_string(), format!("{:.3}", quality.psnr)));
    let bppc = material.bppc()?;
    material
        .write_to_path(&args.output)
        .with_context(|| format!("cannot write {}", args.output.display()))?;
    let secs = report.elapsed.as_secs_f64();
    println!(
        "{}: PSNR {:.2} dB, {:.3} BPPC, {} bytes; {} steps x {} texels in {:.1} s ({:.2} M texel-samples/s, {} threads)",
        args.output.display(),
        quality.psnr,
        bppc,
        material.to_bytes()?.len(),
        report.steps,
        args.batch,
        secs,
        report.texel_samples as f64 / secs / 1e6,
        threads
    );
    Ok(())
}

/// Training progress: a bar on a terminal, a plain line every few seconds otherwise.
struct Reporter {
    bar: Option<indicatif::ProgressBar>,
    last_line: std::cell::Cell<Instant>,
}

impl Reporter {
    fn new(steps: u32) -> Reporter {
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = indicatif::ProgressBar::new(u64::from(steps));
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
            last_line: std::cell::Cell::new(Instant::now()),
        }
    }

    fn update(&self, p: &Progress) {
        let phase = if p.finetuning { " (finetune)" } else { "" };
        if let Some(bar) = &self.bar {
            bar.set_length(u64::from(p.steps));
            bar.set_position(u64::from(p.step));
            bar.set_message(format!(
                "loss {:.2e}  psnr~{:.2} dB{phase}",
                p.loss, p.psnr_estimate
            ));
        } else if self.last_line.get().elapsed() >= Duration::from_secs(10) || p.step == p.steps {
            self.last_line.set(Instant::now());
            let rate = p.elapsed.as_secs_f64() / f64::from(p.step);
            let eta = rate * f64::from(p.steps - p.step);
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

fn decompress(
    file: &Path,
    output: &Path,
    all_mips: bool,
    format: OutputFormat,
    force: bool,
    threads: Option<usize>,
) -> Result<()> {
    let (material, _) = read_material(file)?;
    std::fs::create_dir_all(output)
        .with_context(|| format!("cannot create output folder {}", output.display()))?;
    let model = ntc_train::model::Model::from_material(&material);
    let mips = if all_mips { model.mip_count } else { 1 };
    let decoded: Vec<Option<Vec<f32>>> = with_threads(threads, || {
        (0..model.mip_count)
            .map(|m| (m < mips).then(|| model.decode_mip(m)))
            .collect()
    })?;
    let images = ntc_train::decompress::images(&material, &decoded, output, format)?;
    let input = absolute(file);
    for image in &images {
        ensure!(
            absolute(&image.path) != input,
            "refusing to overwrite the input {}",
            file.display()
        );
        if image.path.exists() && !force {
            bail!(
                "{} already exists; pass --force to replace it",
                image.path.display()
            );
        }
    }
    for image in &images {
        ntc_format::write_atomic(&image.path, &image.bytes)?;
        println!("wrote {}", image.path.display());
    }
    Ok(())
}

fn evaluate(file: &Path, material_dir: &Path, json: bool, threads: Option<usize>) -> Result<()> {
    let (material, bytes) = read_material(file)?;
    let reference = load::load_reference(&material, material_dir)?;
    let decoded = with_threads(threads, || ntc_train::decode_all(&material))?;
    let q = eval::quality(&reference, &decoded);
    let t = &material.texture_set;
    let bppc =
        bytes as f64 * 8.0 / (f64::from(t.width) * f64::from(t.height) * t.channels.len() as f64);
    if json {
        let per_channel: serde_json::Map<String, serde_json::Value> = t
            .channels
            .iter()
            .zip(&q.psnr_per_channel)
            .map(|(c, p)| (c.name.clone(), serde_json::json!(p)))
            .collect();
        let per_mip: Vec<serde_json::Value> = q
            .psnr_per_mip
            .iter()
            .map(|&(m, p)| {
                let (w, h) = t.mip_size(m);
                serde_json::json!({ "mip": m, "width": w, "height": h, "psnr": p })
            })
            .collect();
        let value = serde_json::json!({
            "file": file.display().to_string(),
            "psnr": q.psnr,
            "mse": q.mse,
            "bppc": bppc,
            "bytes": bytes,
            "width": t.width,
            "height": t.height,
            "channels": t.channels.len(),
            "psnr_per_channel": per_channel,
            "psnr_per_mip": per_mip,
        });
        println!("{}", serde_json::to_string_pretty(&value)?);
    } else {
        println!(
            "{}: PSNR {:.2} dB at {:.3} BPPC ({bytes} bytes)",
            file.display(),
            q.psnr,
            bppc
        );
        println!("per channel:");
        for (c, p) in t.channels.iter().zip(&q.psnr_per_channel) {
            println!("  {:<14} {p:6.2} dB", c.name);
        }
        println!("per mip:");
        for &(m, p) in &q.psnr_per_mip {
            let (w, h) = t.mip_size(m);
            println!("  {m:>2} {:>11} {p:6.2} dB", format!("{w}x{h}"));
        }
    }
    Ok(())
}

fn bench_train(
    profile: &str,
    channels: usize,
    size: u32,
    steps: u32,
    batch: usize,
    threads: Option<usize>,
    scalar: bool,
) -> Result<()> {
    use ntc_train::bench;
    use ntc_train::model::Kernel;
    let shape = Shape::profile(profile)?;
    ensure!((1..=16).contains(&channels), "--channels must be 1..=16");
    ensure!((8..=8192).contains(&size), "--size must be 8..=8192");
    ensure!(
        steps >= 1 && batch >= 1,
        "--steps and --batch must be at least 1"
    );
    let max_threads = threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let set = bench::synthetic_set(size, size, channels);
    let model = train::init_model(&set, &shape, 1);
    println!(
        "profile {profile}, {channels} channels, {size}x{size}, batch {batch}: {} MLP multiply-adds per texel, {:.0} training FLOP per texel-sample",
        model.multiply_adds(),
        bench::training_flops_per_sample(&model)
    );
    println!(
        "{:<9} {:>7} {:>16} {:>9} {:>12} {:>9}",
        "kernel", "threads", "texel-samples/s", "GFLOP/s", "FMA peak", "of peak"
    );
    let kernels: Vec<Kernel> = Kernel::ALL
        .into_iter()
        .filter(|k| k.is_supported() && (scalar || *k != Kernel::Scalar))
        .collect();
    for kernel in kernels {
        for t in 1..=max_threads {
            // The peak right before the measurement, on the same threads: the machine is
            // shared, so only the ratio of the two is meaningful.
            let peak = bench::peak_for(kernel, t);
            let m = bench::measure_training(&set, &shape, kernel, t, steps, batch)?;
            let (peak_s, frac) = match peak {
                Some(p) => (
                    format!("{p:.0} GFLOP/s"),
                    format!("{:.1}%", 100.0 * m.gflops / p),
                ),
                None => ("-".to_string(), "-".to_string()),
            };
            println!(
                "{:<9} {:>7} {:>16.0} {:>9.1} {:>12} {:>9}",
                format!("{kernel:?}"),
                t,
                m.samples_per_second,
                m.gflops,
                peak_s,
                frac
            );
        }
    }
    Ok(())
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Compress(args) => compress(args),
        Command::BenchTrain {
            profile,
            channels,
            size,
            steps,
            batch,
            threads,
            scalar,
        } => bench_train(&profile, channels, size, steps, batch, threads, scalar),
        Command::Info { file } => {
            let (material, bytes) = read_material(&file)?;
            print!("{}", info::describe(&material, bytes)?);
            Ok(())
        }
        Command::Decompress {
            file,
            output,
            all_mips,
            format,
            force,
            threads,
        } => decompress(&file, &output, all_mips, format, force, threads),
        Command::Eval {
            file,
            material,
            json,
            threads,
        } => evaluate(&file, &material, json, threads),
    }
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("ntc: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
