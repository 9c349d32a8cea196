//! Every rate fit in one home: the exact rate (BPPC) of the file a shape or a trained
//! model's layout makes for a set ([`Rates`]: its whole encoded length, latents, network,
//! headers and metadata), and the shape of a reference profile's design fitted to a rate.

use anyhow::{Result, bail, ensure};
use ntc_format::{GridShape, LayerShape, TextureSet, WeightPrecision};

use super::options::Options;
use super::outcome::ChosenShape;
use super::profile::{Profile, by_nearness};
use crate::io::load::TextureSetData;
use crate::model::{Model, Shape, level_layout};

/// How far from the rate aimed at a fitted shape lands at most, relative (`--bppc`).
pub const RATE_TOLERANCE: f64 = 0.02;

/// The same for a named profile: the name is the rate within 5%.
pub const PROFILE_RATE_TOLERANCE: f64 = 0.05;

/// The rate of the files one set's shapes make, as [`Options`] would write them (their
/// metadata, weight precision and addressing), with the parts that do not depend on the
/// shape made once.
#[derive(Debug)]
pub struct Rates<'a> {
    data: &'a TextureSetData,
    /// Whether the network is int8 (its first layer then keeps its last input in f32).
    int8: bool,
    metadata: Vec<(String, String)>,
    texture_set: TextureSet,
}

impl<'a> Rates<'a> {
    /// The rates of `data`'s files under `options`.
    pub fn new(options: &Options, data: &'a TextureSetData) -> Rates<'a> {
        let mips = data.mips.len() as u32;
        let mut metadata = options.metadata(100_000);
        metadata.push(("psnr".to_string(), "00.000".to_string()));
        Rates {
            data,
            int8: options.train.int8,
            metadata,
            texture_set: crate::model::texture_set_of(data, mips, options.addressing),
        }
    }

    /// The BPPC of the file `shape` makes.
    pub fn of_shape(&self, shape: &Shape) -> f64 {
        let data = self.data;
        let mips = data.mips.len() as u32;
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
        self.of_layout(&levels, &shape.hidden)
    }

    /// The BPPC of a file with these grids (every level's G0 and G1, finest first) and
    /// hidden layers: [`Rates::of_shape`] for a layout no [`Shape`] describes, such as a
    /// trained model's after [`Model::resize_grid`].
    pub fn of_layout(&self, levels: &[[GridShape; 2]], hidden: &[usize]) -> f64 {
        let data = self.data;
        let precision = if self.int8 {
            WeightPrecision::Int8
        } else {
            WeightPrecision::F16
        };
        let widths: Vec<u32> = std::iter::once(ntc_format::input_len(
            levels[0][0].channels,
            levels[0][1].channels,
        ))
        .chain(hidden.iter().map(|&h| h as u32))
        .chain(std::iter::once(data.network_channels() as u32))
        .collect();
        // int8 networks keep the first layer's last input (the LOD) in f32 (`train/int8.rs`).
        let layers: Vec<LayerShape> = widths
            .windows(2)
            .enumerate()
            .map(|(l, w)| LayerShape {
                inputs: w[0],
                outputs: w[1],
                float_inputs: u32::from(self.int8 && l == 0),
            })
            .collect();
        let bytes = ntc_format::encoded_len(
            &self.texture_set,
            levels,
            precision,
            &layers,
            &self.metadata,
        );
        ntc_format::bppc(bytes, data.width, data.height, data.channel_count())
    }

    /// The rate of `model`'s layout with `c0`, `c1` channels per G0 and G1 cell.
    pub fn with_channels(&self, model: &Model, hidden: &[usize], (c0, c1): (u32, u32)) -> f64 {
        let mut layout = model.layout();
        for [g0, g1] in &mut layout {
            (g0.channels, g1.channels) = (c0, c1);
        }
        self.of_layout(&layout, hidden)
    }

    /// The lowest and highest rates the fitted shapes with `hidden` layers give (not every
    /// rate between them lands within a tolerance on a small set).
    pub fn range(&self, hidden: &[usize]) -> (f64, f64) {
        rate_range(hidden, |s| self.of_shape(s))
    }

    /// The shape of `hidden` layers that lands within `tolerance` (relative) of `target`
    /// BPPC, with the set's size choosing the ratio of G1 to G0 channels (see [`Fitted`]).
    ///
    /// # Errors
    /// No design lands within the tolerance (naming the rates that are reachable), or a
    /// target that is not a positive number.
    pub fn fit(&self, target: f64, tolerance: f64, hidden: &[usize]) -> Result<Fitted> {
        let texels = u64::from(self.data.width) * u64::from(self.data.height);
        fit_rate(target, tolerance, hidden, texels, |s| self.of_shape(s))
    }
}

impl Options {
    /// The rates of `data`'s files under these options.
    pub fn rates<'a>(&self, data: &'a TextureSetData) -> Rates<'a> {
        Rates::new(self, data)
    }

    /// The rate, in BPPC, of the file `shape` makes for `data`: its whole encoded length
    /// ([`ntc_format::encoded_len`]: latents, network, headers, metadata).
    pub fn shape_bppc(&self, shape: &Shape, data: &TextureSetData) -> f64 {
        self.rates(data).of_shape(shape)
    }

    /// The shape to train for `data`: fitted to the rate by [`Rates::fit`] (`bppc` within
    /// [`RATE_TOLERANCE`], or the profile's name within [`PROFILE_RATE_TOLERANCE`]); the
    /// profile's table shape where manual shape options set the grids, or where the set is
    /// too small for the profile's rate.
    ///
    /// # Errors
    /// An override the format cannot store; a `bppc` no shape reaches for this set.
    pub fn choose_shape(&self, data: &TextureSetData) -> Result<ChosenShape> {
        let mut table = self.shape()?;
        table.hidden = self.hidden(data);
        let rates = self.rates(data);
        let table_choice = |note: String| ChosenShape {
            bppc: rates.of_shape(&table),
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
        match rates.fit(target, tolerance, &table.hidden) {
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
}

/// A shape chosen for a rate: what [`Rates::fit`] found.
#[derive(Clone, Debug, PartialEq)]
pub struct Fitted {
    /// The shape.
    pub shape: Shape,
    /// The rate it gives, in BPPC (by the caller's measure).
    pub bppc: f64,
    /// The reference profile whose design it follows (grid divisor, bit depths).
    pub family: Profile,
}

/// The shapes of `family`'s design with `hidden` layers and `c0` G0 channels: every G1
/// channel count the decoders run with it, fewest first (so rising in rate).
fn designs(family: Profile, hidden: &[usize], c0: u32) -> Vec<Shape> {
    (1..=ntc_format::MAX_GRID_CHANNELS)
        .map(|c1| Shape {
            c0,
            c1,
            hidden: hidden.to_vec(),
            ..family.shape()
        })
        .filter(|s| s.check().is_ok())
        .collect()
}

/// The lowest and highest rates [`fit_rate`]'s shapes give for the set `bppc` measures
/// (not every rate between them lands within a tolerance on a small set).
fn rate_range(hidden: &[usize], bppc: impl Fn(&Shape) -> f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    for family in Profile::ALL {
        for c0 in 1..=ntc_format::MAX_GRID_CHANNELS {
            let d = designs(family, hidden, c0);
            if let (Some(first), Some(last)) = (d.first(), d.last()) {
                lo = lo.min(bppc(first));
                hi = hi.max(bppc(last));
            }
        }
    }
    (lo, hi)
}

/// The shape that lands within `tolerance` (relative) of `target` BPPC, where `bppc(shape)`
/// is the rate a shape gives for the set at hand (the caller's exact measure: a file's
/// whole size, network and headers included, e.g. from [`ntc_format::encoded_len`]).
///
/// The design follows the reference profile nearest the target (by ratio): its grid
/// divisor (the grids stay at the paper's sizes, which scored higher than grids not aligned
/// with the texels: `docs/results/experiments/2026-12-16-rate-fit-grid-sizes.md`) and bit
/// depths, with `hidden` layers. Its two
/// channel counts are chosen to land on the rate, so a set of more channels gets more latent
/// channels; of the pairs that land, the one nearest the design's ratio of G1 to G0
/// channels for a set of `texels` texels in mip 0 ([`Profile::channel_ratio`]) is taken.
/// When the nearest profile's design cannot land (a small set, where the network outweighs
/// the latents; or a rate its channel steps jump over), the next nearest is tried.
///
/// # Errors
/// No design lands within the tolerance (naming the rates that are reachable), or a
/// target that is not a positive number.
fn fit_rate(
    target: f64,
    tolerance: f64,
    hidden: &[usize],
    texels: u64,
    bppc: impl Fn(&Shape) -> f64,
) -> Result<Fitted> {
    ensure!(
        target.is_finite() && target > 0.0,
        "the rate must be a positive number of bits per pixel per channel, not {target}"
    );
    let families = by_nearness(target);
    for &family in &families {
        let ratio = family.channel_ratio(texels);
        let mut best: Option<(f64, Fitted)> = None;
        for c0 in 1..=ntc_format::MAX_GRID_CHANNELS {
            let d = designs(family, hidden, c0);
            // The rate rises with c1: the first at or above the target, or the one below.
            let at = d.partition_point(|s| bppc(s) < target);
            for s in [at.checked_sub(1), Some(at)].into_iter().flatten() {
                let Some(shape) = d.get(s) else { continue };
                let r = bppc(shape);
                if (r / target - 1.0).abs() > tolerance {
                    continue;
                }
                let cost = (f64::from(shape.c1) / f64::from(shape.c0) / ratio)
                    .ln()
                    .abs();
                if best.as_ref().is_none_or(|(c, _)| cost < *c) {
                    best = Some((
                        cost,
                        Fitted {
                            shape: shape.clone(),
                            bppc: r,
                            family,
                        },
                    ));
                }
            }
        }
        if let Some((_, fitted)) = best {
            return Ok(fitted);
        }
    }
    let (lo, hi) = rate_range(hidden, &bppc);
    if target < lo || target > hi {
        bail!(
            "no shape lands within {:.0}% of {target} BPPC for this set: its shapes run from {lo:.3} to {hi:.3} BPPC (network and headers included)",
            tolerance * 100.0
        )
    }
    // Between two channel steps: the nearest rates on either side, of the nearest design.
    let family = families[0];
    let rates: Vec<f64> = (1..=ntc_format::MAX_GRID_CHANNELS)
        .flat_map(|c0| designs(family, hidden, c0))
        .map(|s| bppc(&s))
        .collect();
    let below = rates
        .iter()
        .copied()
        .filter(|&r| r < target)
        .fold(lo, f64::max);
    let above = rates
        .iter()
        .copied()
        .filter(|&r| r > target)
        .fold(hi, f64::min);
    bail!(
        "no shape lands within {:.0}% of {target} BPPC for this set (one latent channel more or less is a larger step at this rate): the nearest are {below:.3} and {above:.3} BPPC",
        tolerance * 100.0
    )
}
