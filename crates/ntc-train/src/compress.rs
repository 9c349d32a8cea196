//! The one compression pipeline, shared by `ntc compress`, `ntc report` and any asset
//! pipeline that links the trainer: find and load a material's maps, lay out and train the
//! model, pack it as a `.ntc` material, and measure it against the loaded maps.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context as _, Result, bail, ensure};
use ntc_format::{Addressing, Material};

use crate::eval::{self, Codec, Measurement, Quality};
use crate::load::{self, LoadOptions, TextureSetData};
use crate::profile::{Profile, Shape, ShapeOverrides};
use crate::train::{self, Progress, TrainConfig, TrainReport};

/// Everything that decides what [`compress`] makes.
#[derive(Clone, Debug)]
pub struct Options {
    /// The reference profile the shape starts from.
    pub profile: Profile,
    /// Changes to the profile's shape.
    pub overrides: ShapeOverrides,
    /// How the maps are found and loaded.
    pub load: LoadOptions,
    /// The training run (steps, batch, seed, threads, learning rates, time budget).
    pub train: TrainConfig,
    /// The texture addressing the material is trained for.
    pub addressing: Addressing,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            profile: Profile::P1_0,
            overrides: ShapeOverrides::default(),
            load: LoadOptions::default(),
            train: TrainConfig::default(),
            addressing: Addressing::Wrap,
        }
    }
}

impl Options {
    /// The profile's shape with the overrides applied, checked.
    ///
    /// # Errors
    /// An override the format cannot store.
    pub fn shape(&self) -> Result<Shape> {
        self.profile.shape().with(&self.overrides)
    }

    /// Checks the settings a user types, so that a bad value fails before any work.
    ///
    /// # Errors
    /// Naming the setting: zero steps, a batch outside 1..=2^24, no threads, learning rates
    /// outside (0, 10), a time budget that is not a positive number of seconds.
    pub fn check(&self) -> Result<()> {
        let t = &self.train;
        ensure!(t.steps != Some(0), "--steps must be at least 1");
        ensure!(
            (1..=1 << 24).contains(&t.batch),
            "--batch must be between 1 and 16777216 texels"
        );
        ensure!(t.threads >= 1, "--threads must be at least 1");
        for (name, lr) in [
            ("--lr-latents", t.lr_latents),
            ("--lr-network", t.lr_network),
        ] {
            ensure!(
                lr.is_finite() && lr > 0.0 && lr < 10.0,
                "{name} must be in (0, 10), not {lr}"
            );
        }
        if let Some(b) = t.time_budget {
            ensure!(
                !b.is_zero(),
                "--time-budget must be a positive number of seconds"
            );
        }
        self.shape().map(drop)
    }
}

/// A time budget in seconds as the command line gives it.
///
/// # Errors
/// Unless it is a positive, finite number.
pub fn time_budget(seconds: f64) -> Result<Duration> {
    ensure!(
        seconds.is_finite() && seconds > 0.0,
        "--time-budget must be a positive number of seconds"
    );
    Ok(Duration::from_secs_f64(seconds))
}

/// What [`compress`] reports while it works.
#[derive(Clone, Copy, Debug)]
pub enum Event<'a> {
    /// The maps are loaded: `maps` files, in `seconds`.
    Loaded {
        /// Files read.
        maps: usize,
        /// The loaded set.
        data: &'a TextureSetData,
        /// Time the loading took.
        seconds: f64,
    },
    /// A training step finished (a few times a second at most is what a reporter shows).
    Training(&'a Progress),
}

/// A compressed material with what it took and how good it is.
#[derive(Clone, Debug)]
pub struct Compressed {
    /// The material, ready to write ([`Material::write_to_path`] writes it atomically).
    pub material: Material,
    /// Its encoded size in bytes.
    pub bytes: u64,
    /// Its quality against the loaded maps (also stored in its metadata as `psnr`).
    pub quality: Quality,
    /// The training run.
    pub training: TrainReport,
    /// Wall time of training and packing.
    pub seconds: f64,
}

impl Compressed {
    /// The measurement record of this material against `data`, the set it was made from.
    pub fn measurement(&self, set: impl Into<String>, data: &TextureSetData) -> Measurement {
        let codec = Codec::Ntc {
            profile: eval::profile_of(&self.material),
        };
        let mut m = Measurement::new(set, codec, data, self.bytes, &self.quality);
        m.seconds = Some(self.seconds);
        m.steps = Some(self.training.steps);
        m
    }
}

/// Compresses the material folder or manifest `input`.
///
/// # Errors
/// Bad options, maps that cannot be found or loaded, or a training failure.
pub fn compress(
    input: &Path,
    options: &Options,
    mut progress: impl FnMut(Event<'_>),
) -> Result<Compressed> {
    options.check()?;
    let specs = load::discover(input, &options.load)?;
    let data = load_specs(&specs, options, &mut progress)?;
    compress_set(&data, options, |p| progress(Event::Training(p)))
}

/// [`compress`], then writes the material to `output` atomically. The output may not be
/// one of the inputs (checked before anything is loaded).
///
/// # Errors
/// As [`compress`]; an output that is an input; a failed write (nothing already at
/// `output` is lost).
pub fn compress_to_path(
    input: &Path,
    output: &Path,
    options: &Options,
    mut progress: impl FnMut(Event<'_>),
) -> Result<(Compressed, TextureSetData)> {
    options.check()?;
    let specs = load::discover(input, &options.load)?;
    let out = absolute(output);
    for spec in &specs {
        ensure!(
            absolute(&spec.path) != out,
            "the output {} is one of the input maps; choose another file name",
            output.display()
        );
    }
    if absolute(input) == out {
        bail!("the output {} is the input manifest", output.display());
    }
    let data = load_specs(&specs, options, &mut progress)?;
    let compressed = compress_set(&data, options, |p| progress(Event::Training(p)))?;
    compressed
        .material
        .write_to_path(output)
        .with_context(|| format!("cannot write {}", output.display()))?;
    Ok((compressed, data))
}

fn load_specs(
    specs: &[load::MapSpec],
    options: &Options,
    progress: &mut impl FnMut(Event<'_>),
) -> Result<TextureSetData> {
    let start = Instant::now();
    let data = load::load(specs, &options.load)?;
    progress(Event::Loaded {
        maps: specs.len(),
        data: &data,
        seconds: start.elapsed().as_secs_f64(),
    });
    Ok(data)
}

/// Trains, packs and measures a material for the loaded set `data`. Its metadata records
/// the encoder, profile, steps, batch, seed, threads, weight precision and PSNR.
///
/// # Errors
/// Bad options or a training failure.
pub fn compress_set(
    data: &TextureSetData,
    options: &Options,
    progress: impl FnMut(&Progress),
) -> Result<Compressed> {
    options.check()?;
    let shape = options.shape()?;
    let config = &options.train;
    let start = Instant::now();
    let mut model = train::init_model(data, &shape, config.seed);
    model.addressing = options.addressing;
    let training = train::train(&mut model, data, config, progress)?;
    let metadata = vec![
        (
            "encoder".to_string(),
            format!("ntc-rs {}", env!("CARGO_PKG_VERSION")),
        ),
        ("profile".to_string(), options.profile.name().to_string()),
        ("steps".to_string(), training.steps.to_string()),
        ("batch".to_string(), config.batch.to_string()),
        ("seed".to_string(), config.seed.to_string()),
        ("threads".to_string(), config.threads.to_string()),
        (
            "weights".to_string(),
            if config.int8 { "int8" } else { "f16" }.to_string(),
        ),
    ];
    let mut material = crate::material_from_model(&model, data, metadata);
    // The shape was checked before training; this also covers the level count.
    ntc_format::check_gpu_limits(&material)?;
    let seconds = start.elapsed().as_secs_f64();
    let decoded = rayon::ThreadPoolBuilder::new()
        .num_threads(config.threads)
        .build()?
        .install(|| crate::decode_all(&material));
    let quality = eval::quality(data, &decoded);
    material
        .metadata
        .push(("psnr".to_string(), format!("{:.3}", quality.psnr)));
    let bytes = material.to_bytes()?.len() as u64;
    Ok(Compressed {
        material,
        bytes,
        quality,
        training,
        seconds,
    })
}

/// The absolute form of `path` even if it does not exist yet (its folder must).
pub fn absolute(path: &Path) -> PathBuf {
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
