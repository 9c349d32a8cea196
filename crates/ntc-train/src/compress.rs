//! The one compression pipeline, shared by `ntc compress`, `ntc report` and any asset
//! pipeline that links the trainer: find and load a material's maps, lay out and train the
//! model, pack it as a `.ntc` material, and measure it against the loaded maps.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context as _, Result, bail, ensure};
use ntc_format::{Addressing, GridShape, LayerShape, Material, WeightPrecision};

use crate::eval::{self, Codec, Measurement, Quality};
use crate::load::{self, LoadOptions, TextureSetData};
use crate::model::Model;
use crate::profile::{Fitted, Profile, Shape, ShapeOverrides, fit_rate, level_layout};
use crate::train::{self, Progress, TrainConfig, TrainReport};

/// Everything that decides what [`compress`] makes.
#[derive(Clone, Debug)]
pub struct Options {
    /// The reference profile: the rate aimed at (its name, in BPPC) and the design the
    /// shape starts from ([`fit_rate`]).
    pub profile: Profile,
    /// Aim at this rate (BPPC) instead of the profile's, within [`RATE_TOLERANCE`]; the
    /// design then follows the profile nearest it.
    pub bppc: Option<f64>,
    /// Changes to the profile's shape.
    pub overrides: ShapeOverrides,
    /// How the maps are found and loaded.
    pub load: LoadOptions,
    /// The training run (steps, batch, seed, threads, learning rates, time budget).
    pub train: TrainConfig,
    /// The texture addressing the material is trained for.
    pub addressing: Addressing,
    /// Find the smallest file that reaches this quality instead of training for a rate.
    pub target: Option<crate::target::QualityTarget>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            profile: Profile::P1_0,
            bppc: None,
            overrides: ShapeOverrides::default(),
            load: LoadOptions::default(),
            train: TrainConfig::default(),
            addressing: Addressing::Wrap,
            target: None,
        }
    }
}

/// The encoder a material's metadata names (`encoder`), and `ntc batch`'s records: outputs
/// of another version are made again.
pub const ENCODER: &str = concat!("ntc-rs ", env!("CARGO_PKG_VERSION"));

/// How far from the rate aimed at a fitted shape lands at most, relative (`--bppc`).
pub const RATE_TOLERANCE: f64 = 0.02;

/// The same for a named profile: the name is the rate within 5%.
pub const PROFILE_RATE_TOLERANCE: f64 = 0.05;

/// The shape [`compress_set`] trains for a set, and how it came about.
#[derive(Clone, Debug, PartialEq)]
pub struct ChosenShape {
    /// The shape.
    pub shape: Shape,
    /// The rate of the file it makes, in BPPC (exact but for the few bytes of metadata
    /// values not known before training).
    pub bppc: f64,
    /// The rate aimed at, when the shape was fitted to one.
    pub target: Option<f64>,
    /// Why the shape was not fitted to a rate, when it was not.
    pub note: Option<String>,
}

impl Options {
    /// Whether a manual shape option sets the grids (then no rate is fitted).
    fn grids_overridden(&self) -> bool {
        let o = &self.overrides;
        o.g0_divisor.is_some()
            || o.c0.is_some()
            || o.b0.is_some()
            || o.c1.is_some()
            || o.b1.is_some()
    }

    /// The profile's table shape with the overrides applied, checked: what a manual shape
    /// trains, and the shape of a set too small for its profile's rate.
    ///
    /// # Errors
    /// An override the format cannot store.
    pub fn shape(&self) -> Result<Shape> {
        self.profile.shape().with(&self.overrides)
    }

    /// The metadata [`compress_set`] writes (before the `psnr` it measures last).
    fn metadata(&self, steps: u32) -> Vec<(String, String)> {
        let config = &self.train;
        let profile = match self.bppc {
            Some(x) => format!("bppc {x}"),
            None => self.profile.name().to_string(),
        };
        vec![
            ("encoder".to_string(), ENCODER.to_string()),
            ("profile".to_string(), profile),
            ("steps".to_string(), steps.to_string()),
            ("batch".to_string(), config.batch.to_string()),
            ("seed".to_string(), config.seed.to_string()),
            ("threads".to_string(), config.threads.to_string()),
            (
                "weights".to_string(),
                if config.int8 { "int8" } else { "f16" }.to_string(),
            ),
        ]
    }

    /// The rate, in BPPC, of the file `shape` makes for `data`: its whole encoded length
    /// ([`ntc_format::encoded_len`]: latents, network, headers, metadata).
    pub fn shape_bppc(&self, shape: &Shape, data: &TextureSetData) -> f64 {
        self.rate_of(data)(shape)
    }

    /// [`fit_rate`] for `data`: the shape of `hidden` layers that lands within `tolerance`
    /// of `target` BPPC by [`Options::rate_of`], with the set's size choosing the ratio.
    pub(crate) fn fit_rate(
        &self,
        data: &TextureSetData,
        target: f64,
        tolerance: f64,
        hidden: &[usize],
    ) -> Result<Fitted> {
        let texels = u64::from(data.width) * u64::from(data.height);
        fit_rate(target, tolerance, hidden, texels, self.rate_of(data))
    }

    /// The hidden layers the run trains for `data`: `--hidden`'s, else
    /// [`crate::profile::hidden_layers`] for the rate aimed at and the run's length (its
    /// time budget, or the default one for the set's size; a step run counts as short).
    pub fn hidden(&self, data: &TextureSetData) -> Vec<usize> {
        if let Some(h) = &self.overrides.hidden {
            return h.clone();
        }
        let seconds = self
            .train
            .budget(data.width, data.height)
            .map(|b| b.as_secs_f64());
        let texels = u64::from(data.width) * u64::from(data.height);
        let target = self.bppc.unwrap_or(self.profile.bppc());
        crate::profile::hidden_layers(target, texels, seconds)
    }

    /// [`Options::shape_bppc`] for many shapes of one set: the parts that do not depend on
    /// the shape (texture set, metadata, precision) are made once.
    pub fn rate_of<'a>(&'a self, data: &'a TextureSetData) -> impl Fn(&Shape) -> f64 + 'a {
        let mips = data.mips.len() as u32;
        let layout_rate = self.layout_rate(data);
        move |shape: &Shape| {
            let levels: Vec<[GridShape; 2]> =
                level_layout(data.width, data.height, mips, shape.g0_shift)
                    .iter()
                    .map(|l| {
                        let grid = |(width, height): (u32, u32), channels, bits| GridShape {
                            width,
                            height,
                            channels,
                            bits,
                        };
                        [
                            grid(l.g0, shape.c0, shape.b0),
                            grid(l.g1, shape.c1, shape.b1),
                        ]
                    })
                    .collect();
            layout_rate(&levels, &shape.hidden)
        }
    }

    /// The BPPC of a file of `data` with these grids (every level's G0 and G1, finest
    /// first) and hidden layers: [`Options::rate_of`] for a layout no [`Shape`] describes,
    /// such as a trained model's after [`Model::resize_grid`].
    pub fn layout_rate<'a>(
        &'a self,
        data: &'a TextureSetData,
    ) -> impl Fn(&[[GridShape; 2]], &[usize]) -> f64 + 'a {
        let mips = data.mips.len() as u32;
        let precision = if self.train.int8 {
            WeightPrecision::Int8
        } else {
            WeightPrecision::F16
        };
        let mut metadata = self.metadata(100_000);
        metadata.push(("psnr".to_string(), "00.000".to_string()));
        let texture_set = crate::model::texture_set_of(data, mips, self.addressing);
        move |levels: &[[GridShape; 2]], hidden: &[usize]| {
            let widths: Vec<u32> = std::iter::once(ntc_format::input_len(
                levels[0][0].channels,
                levels[0][1].channels,
            ))
            .chain(hidden.iter().map(|&h| h as u32))
            .chain(std::iter::once(data.network_channels() as u32))
            .collect();
            // int8 networks keep the first layer's last input (the LOD) in f32 (`train.rs`).
            let layers: Vec<LayerShape> = widths
                .windows(2)
                .enumerate()
                .map(|(l, w)| LayerShape {
                    inputs: w[0],
                    outputs: w[1],
                    float_inputs: u32::from(self.train.int8 && l == 0),
                })
                .collect();
            let bytes =
                ntc_format::encoded_len(&texture_set, levels, precision, &layers, &metadata);
            ntc_format::bppc(bytes, data.width, data.height, data.channel_count())
        }
    }

    /// The shape to train for `data`: fitted to the rate by [`fit_rate`] (`bppc` within
    /// [`RATE_TOLERANCE`], or the profile's name within [`PROFILE_RATE_TOLERANCE`]); the
    /// profile's table shape where manual shape options set the grids, or where the set is
    /// too small for the profile's rate.
    ///
    /// # Errors
    /// An override the format cannot store; a `bppc` no shape reaches for this set.
    pub fn choose_shape(&self, data: &TextureSetData) -> Result<ChosenShape> {
        let mut table = self.shape()?;
        table.hidden = self.hidden(data);
        let table_choice = |note: String| ChosenShape {
            bppc: self.shape_bppc(&table, data),
            shape: table.clone(),
            target: None,
            note: Some(note),
        };
        if self.grids_overridden() {
            return Ok(table_choice("manual shape options".to_string()));
        }
        let target = self.bppc.unwrap_or(self.profile.bppc());
        let tolerance = if self.bppc.is_some() {
            RATE_TOLERANCE
        } else {
            PROFILE_RATE_TOLERANCE
        };
        match self.fit_rate(data, target, tolerance, &table.hidden) {
            Ok(f) => Ok(ChosenShape {
                shape: f.shape,
                bppc: f.bppc,
                target: Some(target),
                note: None,
            }),
            Err(e) if self.bppc.is_some() => Err(e),
            Err(e) => Ok(table_choice(format!(
                "the set is too small for profile {}'s rate, so it gets the profile's own shape ({e})",
                self.profile
            ))),
        }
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
        ensure!(
            (1.0..=16.0).contains(&t.batch_growth),
            "--batch-growth must be 1 to 16, not {}",
            t.batch_growth
        );
        for (name, share) in [
            ("--straight-through", t.straight_through_fraction),
            ("--finetune", t.finetune_fraction),
        ] {
            ensure!(
                (0.0..=0.9).contains(&share),
                "{name} must be a share of the run from 0 to 0.9, not {share}"
            );
        }
        ensure!(
            t.straight_through_fraction + t.finetune_fraction <= 0.9,
            "--straight-through and --finetune together must leave a tenth of the run to \
             noisy training, not {} + {}",
            t.straight_through_fraction,
            t.finetune_fraction
        );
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
        if let Some(x) = self.bppc {
            ensure!(
                x.is_finite() && x > 0.0,
                "--bppc must be a positive number of bits per pixel per channel, not {x}"
            );
        }
        let chooser = match (self.bppc, &self.target) {
            (Some(_), _) => Some("--bppc"),
            (None, Some(_)) => Some("a quality target"),
            (None, None) => None,
        };
        if let Some(who) = chooser {
            ensure!(
                !self.grids_overridden(),
                "{who} chooses the grids itself: give it without --g0-divisor, --c0, --b0, --c1 and --b1"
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

/// What [`compress`] reports while it works (more kinds may come: match with a `_` arm).
#[derive(Clone, Copy, Debug)]
#[non_exhaustive]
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
    /// The shape to train is chosen (after loading, before training).
    Shape(&'a ChosenShape),
    /// A quality target's trial run finished (the last one is the file's).
    Trial(&'a crate::target::Trial),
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
    /// Wall time of training and packing (with a quality target: of every trial).
    pub seconds: f64,
    /// With a quality target: every run made to find the rate, the last one this file.
    pub trials: Vec<crate::target::Trial>,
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
    compress_set(&data, options, progress)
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
    let compressed = compress_set(&data, options, progress)?;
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
/// the encoder, profile, steps, batch, seed, threads, weight precision and PSNR. With a
/// quality target ([`Options::target`]), the smallest file that reaches it
/// ([`crate::target`]: short trial runs, then one run at the predicted rate).
///
/// # Errors
/// Bad options or a training failure.
pub fn compress_set(
    data: &TextureSetData,
    options: &Options,
    mut progress: impl FnMut(Event<'_>),
) -> Result<Compressed> {
    options.check()?;
    match &options.target {
        Some(target) => crate::target::compress_to_target(data, options, target, progress),
        None => {
            let chosen = options.choose_shape(data)?;
            progress(Event::Shape(&chosen));
            train_and_pack(data, options, &chosen.shape, |p| {
                progress(Event::Training(p))
            })
        }
    }
}

/// One training run of `shape`, packed and measured.
pub(crate) fn train_and_pack(
    data: &TextureSetData,
    options: &Options,
    shape: &Shape,
    progress: impl FnMut(&Progress),
) -> Result<Compressed> {
    let mut model = fresh_model(data, options, shape);
    fit_and_pack(data, options, &mut model, progress)
}

/// An untrained model of `shape` for `data`, as `options` start one (seed, addressing,
/// latent initialisation).
pub(crate) fn fresh_model(data: &TextureSetData, options: &Options, shape: &Shape) -> Model {
    let fit = data.network_view();
    let mut model = train::init_model(&fit, shape, options.train.seed);
    model.addressing = options.addressing;
    // A probe that fails fails the same way in the run itself, which reports it.
    let (from_data, _) =
        train::starts_from_data(&model, &fit, &options.train).unwrap_or((false, Duration::ZERO));
    if from_data {
        train::latents_from_data(&mut model, &fit);
    }
    model
}

/// Trains `model` as it is (fresh, or trained before: rate control continues a model
/// whose channels it changed), then packs and measures it.
pub(crate) fn fit_and_pack(
    data: &TextureSetData,
    options: &Options,
    model: &mut Model,
    progress: impl FnMut(&Progress),
) -> Result<Compressed> {
    let config = &options.train;
    let start = Instant::now();
    // The network's channels, copied once when some are derived (the calls below then
    // borrow it as it is).
    let fit = data.network_view();
    let training = train::train(model, &fit, config, progress)?;
    let metadata = options.metadata(training.steps);
    let mut material = crate::material_from_model(model, data, metadata);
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
        trials: Vec::new(),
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
