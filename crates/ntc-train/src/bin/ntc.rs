//! `ntc`: compress, inspect, decompress and evaluate neural-texture-compressed materials.

use std::io::IsTerminal as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context as _, Result, bail, ensure};
use clap::{Args, Parser, Subcommand};
use ntc_format::{Addressing, Limits, Material};
use ntc_train::baseline::{self, BcProfile};
use ntc_train::decompress::OutputFormat;
use ntc_train::load::{self, LoadOptions};
use ntc_train::profile::Shape;
use ntc_train::train::{self, Progress, TrainConfig};
use ntc_train::{eval, info};

// Output that a closed pipe (`ntc ... | head`) cannot turn into a panic: the work goes on
// and the files are still written; only the text is lost.
macro_rules! println {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}
macro_rules! print {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = write!(std::io::stdout(), $($arg)*);
    }};
}
macro_rules! eprintln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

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
        /// Interleaved repeats of each measurement (the best of each is reported).
        #[arg(long, default_value_t = 3)]
        repeats: u32,
        /// Measure only this kernel (`scalar`, `portable`, `avx2`, `avx512`).
        #[arg(long, value_parser = ["scalar", "portable", "avx2", "avx512"])]
        kernel: Option<String>,
    },
    /// Rate-distortion report: NTC profiles and BC baselines on material sets, written as
    /// markdown (report.md), JSON (results.json) and a PSNR-over-BPPC plot (rd.png).
    #[command(
        after_help = "Example (docs/RESULTS.md):\n  ntc report ../shared/materials/*/ -o results --time-budget 60"
    )]
    Report(ReportArgs),
    /// Measure a .ntc file against the original maps (PSNR pooled, per channel, per mip), or,
    /// with --baseline, a BC encoding of the maps by the same definitions.
    #[command(
        after_help = "Examples:\n  ntc eval mat.ntc materials/Bricks075B\n  ntc eval --baseline bc-medium materials/Bricks075B"
    )]
    Eval {
        /// The .ntc file (with --baseline: the material folder or manifest).
        #[arg(value_name = "FILE.ntc|MATERIAL")]
        file: PathBuf,
        /// The material folder or manifest the .ntc file was made from.
        #[arg(value_name = "MATERIAL")]
        material: Option<PathBuf>,
        /// Encode the material with a BC profile (BC1/BC4/BC5/BC7, all mips) and measure
        /// that instead of a .ntc file.
        #[arg(long, value_enum)]
        baseline: Option<BcProfile>,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
    },
}

#[derive(Args, Debug)]
struct ReportArgs {
    /// Material folders or manifests, one per set.
    #[arg(required = true, value_name = "MATERIAL")]
    sets: Vec<PathBuf>,
    /// Output folder (created if missing): report.md, results.json, rd.png, ntc/*.ntc.
    #[arg(short, long)]
    output: PathBuf,
    /// NTC profiles to train.
    #[arg(long, value_delimiter = ',', default_value = "0.2,0.5,1.0,2.25")]
    profiles: Vec<String>,
    /// BC baselines to encode (empty for none).
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "bc-medium,bc-high"
    )]
    baselines: Vec<BcProfile>,
    /// Training time per NTC run, in seconds.
    #[arg(long, value_name = "SECS", default_value_t = 100.0)]
    time_budget: f64,
    /// Most training steps per NTC run (the time budget usually ends it first).
    #[arg(long, default_value_t = 100_000)]
    steps: u32,
    /// Texels per step.
    #[arg(long, default_value_t = TrainConfig::default().batch)]
    batch: usize,
    /// Seed of every NTC run.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Downsample every set so that its longer side is at most this (quick previews).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=32768))]
    max_size: Option<u32>,
    /// Replace report files that already exist in the output folder.
    #[arg(long)]
    force: bool,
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

/// The training settings `compress` and `report` share, checked.
fn train_config(
    steps: u32,
    batch: usize,
    seed: u64,
    threads: Option<usize>,
    time_budget: Option<f64>,
) -> Result<TrainConfig> {
    ensure!(steps >= 1, "--steps must be at least 1");
    ensure!(
        (1..=1 << 24).contains(&batch),
        "--batch must be between 1 and 16777216 texels"
    );
    if let Some(t) = time_budget {
        ensure!(
            t.is_finite() && t > 0.0,
            "--time-budget must be a positive number of seconds"
        );
    }
    let threads =
        threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    ensure!(threads >= 1, "--threads must be at least 1");
    Ok(TrainConfig {
        steps,
        batch,
        seed,
        threads,
        time_budget: time_budget.map(Duration::from_secs_f64),
        ..TrainConfig::default()
    })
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
    for (name, lr) in [
        ("--lr-latents", args.lr_latents),
        ("--lr-network", args.lr_network),
    ] {
        ensure!(
            lr.is_finite() && lr > 0.0 && lr < 10.0,
            "{name} must be in (0, 10), not {lr}"
        );
    }
    let config = TrainConfig {
        lr_latents: args.lr_latents,
        lr_network: args.lr_network,
        ..train_config(
            args.steps,
            args.batch,
            args.seed,
            args.threads,
            args.time_budget,
        )?
    };
    let threads = config.threads;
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
    let start = Instant::now();
    let (decoded, pool_threads): (Vec<Option<Vec<f32>>>, usize) = with_threads(threads, || {
        let decoded = (0..model.mip_count)
            .map(|m| (m < mips).then(|| model.decode_mip(m)))
            .collect();
        (decoded, rayon::current_num_threads())
    })?;
    let secs = start.elapsed().as_secs_f64();
    let texels: u64 = (0..mips)
        .map(|m| {
            let (w, h) = model.mip_size(m);
            u64::from(w) * u64::from(h)
        })
        .sum();
    println!(
        "decoded {texels} texels ({mips} mips) in {secs:.2} s: {:.2} M texels/s, {:?} kernel, {pool_threads} threads",
        texels as f64 / secs.max(1e-9) / 1e6,
        model.kernel()
    );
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

fn evaluate(
    file: &Path,
    material: Option<&Path>,
    baseline: Option<BcProfile>,
    json: bool,
    threads: Option<usize>,
) -> Result<()> {
    let measured = match (baseline, material) {
        (Some(profile), None) => {
            let data = load::load(
                &load::discover(file, &LoadOptions::default())?,
                &LoadOptions::default(),
            )?;
            let start = Instant::now();
            let encoded = with_threads(threads, || baseline::encode(&data, profile))?;
            let seconds = start.elapsed().as_secs_f64();
            let textures: Vec<serde_json::Value> = encoded
                .textures
                .iter()
                .map(|t| serde_json::json!({ "map": t.name, "format": t.format.name(), "bytes": t.bytes() }))
                .collect();
            Measured {
                label: format!("{} {}", profile.name(), file.display()),
                quality: eval::quality(&data, &encoded.decoded),
                bytes: encoded.bytes(),
                channels: data.channels.iter().map(|c| c.name.clone()).collect(),
                width: data.width,
                height: data.height,
                mip_sizes: data.mips.iter().map(|m| (m.width, m.height)).collect(),
                extra: vec![
                    ("codec", serde_json::json!(profile.name())),
                    ("textures", serde_json::json!(textures)),
                    ("encode_seconds", serde_json::json!(seconds)),
                ],
            }
        }
        (Some(_), Some(_)) => bail!(
            "--baseline measures a material folder or manifest: give only MATERIAL, not a .ntc file too"
        ),
        (None, None) => bail!(
            "missing MATERIAL: ntc eval FILE.ntc MATERIAL (or ntc eval --baseline bc-medium MATERIAL)"
        ),
        (None, Some(material_dir)) => {
            let (material, bytes) = read_material(file)?;
            let reference = load::load_reference(&material, material_dir)?;
            let decoded = with_threads(threads, || ntc_train::decode_all(&material))?;
            let t = &material.texture_set;
            Measured {
                label: file.display().to_string(),
                quality: eval::quality(&reference, &decoded),
                bytes,
                channels: t.channels.iter().map(|c| c.name.clone()).collect(),
                width: t.width,
                height: t.height,
                mip_sizes: (0..t.mip_count).map(|m| t.mip_size(m)).collect(),
                extra: vec![
                    ("codec", serde_json::json!("ntc")),
                    ("file", serde_json::json!(file.display().to_string())),
                ],
            }
        }
    };
    measured.print(json)
}

/// What `ntc eval` prints, for a .ntc file or a baseline.
struct Measured {
    label: String,
    quality: eval::Quality,
    bytes: u64,
    channels: Vec<String>,
    width: u32,
    height: u32,
    mip_sizes: Vec<(u32, u32)>,
    extra: Vec<(&'static str, serde_json::Value)>,
}

impl Measured {
    fn print(&self, json: bool) -> Result<()> {
        let q = &self.quality;
        let bppc = self.bytes as f64 * 8.0
            / (f64::from(self.width) * f64::from(self.height) * self.channels.len() as f64);
        if json {
            let per_channel: serde_json::Map<String, serde_json::Value> = self
                .channels
                .iter()
                .zip(&q.psnr_per_channel)
                .map(|(c, p)| (c.clone(), serde_json::json!(p)))
                .collect();
            let per_mip: Vec<serde_json::Value> = q
                .psnr_per_mip
                .iter()
                .map(|&(m, p)| {
                    let (w, h) = self.mip_sizes[m as usize];
                    serde_json::json!({ "mip": m, "width": w, "height": h, "psnr": p })
                })
                .collect();
            let mut value = serde_json::json!({
                "psnr": q.psnr,
                "mse": q.mse,
                "bppc": bppc,
                "bytes": self.bytes,
                "width": self.width,
                "height": self.height,
                "channels": self.channels.len(),
                "psnr_per_channel": per_channel,
                "psnr_per_mip": per_mip,
            });
            for (k, v) in &self.extra {
                value[*k] = v.clone();
            }
            println!("{}", serde_json::to_string_pretty(&value)?);
        } else {
            println!(
                "{}: PSNR {:.2} dB at {:.3} BPPC ({} bytes)",
                self.label, q.psnr, bppc, self.bytes
            );
            if let Some(textures) = self.extra.iter().find(|(k, _)| *k == "textures") {
                println!("textures:");
                for t in textures.1.as_array().into_iter().flatten() {
                    println!(
                        "  {:<28} {:<4} {:>10} bytes",
                        t["map"].as_str().unwrap_or("?"),
                        t["format"].as_str().unwrap_or("?"),
                        t["bytes"]
                    );
                }
            }
            println!("per channel:");
            for (c, p) in self.channels.iter().zip(&q.psnr_per_channel) {
                println!("  {c:<14} {p:6.2} dB");
            }
            println!("per mip:");
            for &(m, p) in &q.psnr_per_mip {
                let (w, h) = self.mip_sizes[m as usize];
                println!("  {m:>2} {:>11} {p:6.2} dB", format!("{w}x{h}"));
            }
        }
        Ok(())
    }
}

fn report(args: ReportArgs) -> Result<()> {
    use ntc_train::report::{self, ReportConfig};
    for p in &args.profiles {
        Shape::profile(p)?;
    }
    let train = train_config(
        args.steps,
        args.batch,
        args.seed,
        args.threads,
        Some(args.time_budget),
    )?;
    let threads = train.threads;
    let out = &args.output;
    let files = ["report.md", "results.json", "rd.png"].map(|f| out.join(f));
    if !args.force {
        for f in &files {
            ensure!(
                !f.exists(),
                "{} already exists; pass --force to replace it",
                f.display()
            );
        }
    }
    let options = LoadOptions {
        max_size: args.max_size,
        ..LoadOptions::default()
    };
    // Every set is found before any work starts, so a typo fails in seconds, not hours.
    let mut sets = Vec::new();
    for path in &args.sets {
        let specs = load::discover(path, &options)?;
        let name = path.file_stem().map_or_else(
            || path.display().to_string(),
            |s| s.to_string_lossy().into_owned(),
        );
        ensure!(
            !sets.iter().any(|(n, _)| *n == name),
            "two sets are named {name}"
        );
        sets.push((name, specs));
    }
    std::fs::create_dir_all(out.join("ntc"))
        .with_context(|| format!("cannot create output folder {}", out.display()))?;
    let config = ReportConfig {
        profiles: args.profiles.clone(),
        baselines: args.baselines.clone(),
        train,
    };
    let runs = sets.len() * (config.profiles.len() + config.baselines.len());
    let command: Vec<String> = std::env::args().collect();
    let machine = format!("{}, {} threads", ntc_train::bench::cpu_name(), threads);
    let started = Instant::now();
    let mut rows: Vec<report::Row> = Vec::new();
    with_threads(Some(threads), || -> Result<()> {
        let mut finished = 0;
        for (name, specs) in &sets {
            let data = load::load(specs, &options)?;
            eprintln!(
                "{name}: {}x{}, {} channels",
                data.width,
                data.height,
                data.channel_count()
            );
            let mut set_rows = report::run_set(
                name,
                &data,
                &config,
                |profile, material| {
                    let path = out.join("ntc").join(format!("{name}_{profile}.ntc"));
                    material
                        .write_to_path(&path)
                        .with_context(|| format!("cannot write {}", path.display()))
                },
                |r| {
                    finished += 1;
                    eprintln!(
                        "[{finished}/{runs}] {name} {}: {:.2} dB at {:.3} BPPC in {:.1} s",
                        r.codec.label(),
                        r.psnr,
                        r.bppc,
                        r.seconds
                    );
                },
            )?;
            rows.append(&mut set_rows);
            // Partial results survive an interrupted run.
            let json = serde_json::json!({ "machine": machine, "command": command, "rows": rows });
            ntc_format::write_atomic(&files[1], serde_json::to_string_pretty(&json)?.as_bytes())?;
        }
        Ok(())
    })??;
    let preamble = format!(
        "# Rate-distortion report\n\nMade by `ntc report` (ntc-rs {}) in {:.0} min on {machine}:\n\n```sh\n{}\n```\n\nNTC: each profile trained for a {} s budget (seed {}, batch {}); BC: `block_compression` \
         (BC7 \"basic\"), every mip encoded. PSNR pooled over all channels and all mips down to 4x4, \
         BPPC counts every stored byte of all mips over mip 0's texels x channels.\n",
        env!("CARGO_PKG_VERSION"),
        started.elapsed().as_secs_f64() / 60.0,
        command.join(" "),
        args.time_budget,
        args.seed,
        args.batch,
    );
    ntc_format::write_atomic(&files[0], report::markdown(&rows, &preamble).as_bytes())?;
    let mut png = std::io::Cursor::new(Vec::new());
    report::plot(&rows)?.write_to(&mut png, image::ImageFormat::Png)?;
    ntc_format::write_atomic(&files[2], png.get_ref())?;
    for f in &files {
        println!("wrote {}", f.display());
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn bench_train(
    profile: &str,
    channels: usize,
    size: u32,
    steps: u32,
    batch: usize,
    threads: Option<usize>,
    scalar: bool,
    only: Option<&str>,
    repeats: u32,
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
        .filter(|k| match only {
            Some(name) => format!("{k:?}").eq_ignore_ascii_case(name),
            None => scalar || *k != Kernel::Scalar,
        })
        .collect();
    for k in &kernels {
        ensure!(
            k.is_supported(),
            "this CPU does not support the {k:?} kernel"
        );
    }
    let kernels: Vec<Kernel> = if only.is_some() {
        kernels
    } else {
        kernels.into_iter().filter(|k| k.is_supported()).collect()
    };
    for kernel in kernels {
        for t in 1..=max_threads {
            // Best of interleaved peak and training measurements on the same threads: the
            // machine is shared, so only the ratio of the two is meaningful.
            let (m, peak) =
                bench::measure_against_peak(&set, &shape, kernel, t, steps, batch, repeats)?;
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
        Command::Report(args) => report(args),
        Command::BenchTrain {
            profile,
            channels,
            size,
            steps,
            batch,
            threads,
            scalar,
            repeats,
            kernel,
        } => bench_train(
            &profile,
            channels,
            size,
            steps,
            batch,
            threads,
            scalar,
            kernel.as_deref(),
            repeats,
        ),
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
            baseline,
            json,
            threads,
        } => evaluate(&file, material.as_deref(), baseline, json, threads),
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
