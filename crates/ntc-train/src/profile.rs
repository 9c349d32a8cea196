//! Compression profiles (the paper's Table 2) and the feature-level layout (its Table 1).

use anyhow::{Result, bail, ensure};

/// The shape of a compressed material: grid resolutions, channels and bit depths.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Shape {
    /// G0 of level 0 is the texture size divided by `2^g0_shift` (2: W/4, 1: W/2).
    pub g0_shift: u32,
    /// Channels per G0 cell.
    pub c0: u32,
    /// Bits per G0 value.
    pub b0: u8,
    /// Channels per G1 cell.
    pub c1: u32,
    /// Bits per G1 value.
    pub b1: u8,
    /// Hidden layer widths of the MLP.
    pub hidden: Vec<usize>,
}

/// Sets with more texels than this in mip 0 are "large" to [`Profile::channel_ratio`]:
/// 1024^2, the size its two ratios were measured on either side of.
pub const LARGE_SET_TEXELS: u64 = 1024 * 1024;

/// A run of at least this many seconds per 1024^2 texels of mip 0 is long to
/// [`hidden_layers`].
pub const LONG_RUN_SECONDS: f64 = 600.0;

/// The hidden layers of the network a run trains when `--hidden` does not say: two of 64
/// (the paper's), or three of 64 (the depth of NVIDIA's SDK) for a long run
/// ([`LONG_RUN_SECONDS`]; `seconds`, `None` for a step run) of profile 1.0's design (the
/// profile nearest `target` BPPC) on a set of at least 512^2 texels. At a third of BC
/// medium's rate with 600 s, the third layer scored +0.17, +0.18 and +0.33 dB on three
/// shared 1024-class sets for 8 KiB more network (the fit takes a latent channel out where
/// that oversteps the rate); at 150 s it tied (the deeper network makes 35% fewer steps).
/// Not measured at other designs or shorter runs, where the network is a larger share of
/// the file or of the step. The decoders run any depth: a third layer is 44% more of a
/// texel's multiply-adds at this design. docs/TRAINING.md "A third hidden layer for long
/// runs".
pub fn hidden_layers(target: f64, texels: u64, seconds: Option<f64>) -> Vec<usize> {
    let long =
        seconds.is_some_and(|s| s * (1024.0 * 1024.0) / texels.max(1) as f64 >= LONG_RUN_SECONDS);
    if long && texels >= 512 * 512 && nearest(target) == Profile::P1_0 {
        vec![64, 64, 64]
    } else {
        Profile::P1_0.shape().hidden
    }
}

/// The reference profile whose rate is nearest `bppc`, by ratio.
pub fn nearest(bppc: f64) -> Profile {
    by_nearness(bppc)[0]
}

/// Every reference profile, nearest `bppc` (by ratio) first.
fn by_nearness(bppc: f64) -> Vec<Profile> {
    let mut profiles = Profile::ALL.to_vec();
    profiles.sort_by(|a, b| {
        let d = |p: &Profile| (p.bppc() / bppc).ln().abs();
        d(a).total_cmp(&d(b))
    });
    profiles
}

/// The reference profiles (the paper's Table 2), named by their approximate BPPC.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Profile {
    /// `0.2`: G0 at W/4, 8 x 2 bits; G1 12 x 4 bits.
    P0_2,
    /// `0.5`: G0 at W/4, 12 x 4 bits; G1 20 x 4 bits.
    P0_5,
    /// `1.0`: G0 at W/2, 12 x 2 bits; G1 10 x 4 bits.
    P1_0,
    /// `2.25`: G0 at W/2, 16 x 4 bits; G1 12 x 4 bits.
    P2_25,
}

impl Profile {
    /// Every profile, smallest first.
    pub const ALL: [Profile; 4] = [Profile::P0_2, Profile::P0_5, Profile::P1_0, Profile::P2_25];

    /// `0.2`, `0.5`, `1.0` or `2.25`: the name files and reports use.
    pub fn name(self) -> &'static str {
        match self {
            Profile::P0_2 => "0.2",
            Profile::P0_5 => "0.5",
            Profile::P1_0 => "1.0",
            Profile::P2_25 => "2.25",
        }
    }

    /// The profile's shape (hidden layers 64, 64).
    pub fn shape(self) -> Shape {
        let (g0_shift, c0, b0, c1, b1) = match self {
            Profile::P0_2 => (2, 8, 2, 12, 4),
            Profile::P0_5 => (2, 12, 4, 20, 4),
            Profile::P1_0 => (1, 12, 2, 10, 4),
            Profile::P2_25 => (1, 16, 4, 12, 4),
        };
        Shape {
            g0_shift,
            c0,
            b0,
            c1,
            b1,
            hidden: vec![64, 64],
        }
    }

    /// The ratio of G1 to G0 channels [`fit_rate`] aims at when it fits this profile's
    /// design to a rate for a set of `texels` texels in mip 0: the table's, except 1.0's,
    /// and 2.25's on large sets. At 1.0, on sets up to 1024^2 texels, fewer G1 and more G0
    /// channels at the same rate scored higher (14/5 on an 8-channel set rather than 12/9:
    /// +0.18 dB over three shared sets at equal time); on larger ones more G1 channels did,
    /// at 1.0 (8/12 rather than 12/5: +2.0 and +1.2 dB on the two 2048^2 shared sets at
    /// 120 s, and 4/21 and 5/24 more still: +0.8 and +0.85 dB over 8/13 and 10/14) and at
    /// 2.25 (10/27 rather than 14/11: +0.39 and +0.04 dB). Per texel, a larger texture of
    /// the same surface has less of its detail at the finest scale, and the coarser G1 grid
    /// holds the rest for a quarter of G0's bits per channel. docs/TRAINING.md "Rate".
    pub fn channel_ratio(self, texels: u64) -> f64 {
        let large = texels > LARGE_SET_TEXELS;
        match self {
            Profile::P1_0 if large => 4.5,
            Profile::P1_0 => 0.36,
            Profile::P2_25 if large => 2.7,
            p => {
                let s = p.shape();
                f64::from(s.c1) / f64::from(s.c0)
            }
        }
    }

    /// The rate the profile is named for, in BPPC.
    pub fn bppc(self) -> f64 {
        self.name().parse().expect("profile names are numbers")
    }
}

impl std::fmt::Display for Profile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Profile {
    type Err = anyhow::Error;

    /// A profile by name or by value (`1` is `1.0`).
    fn from_str(name: &str) -> Result<Profile> {
        let wanted: f64 = name.parse().unwrap_or(f64::NAN);
        if let Some(p) = Profile::ALL
            .into_iter()
            .find(|p| p.name() == name || p.name().parse::<f64>().ok() == Some(wanted))
        {
            return Ok(p);
        }
        let names: Vec<&str> = Profile::ALL.iter().map(|p| p.name()).collect();
        bail!(
            "unknown profile {name:?}: choose one of {}",
            names.join(", ")
        )
    }
}

/// Bits per quantized latent value: 1, 2, 4 or 8.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Bits(u8);

impl Bits {
    /// The bit depth, if it is one the format stores (1, 2, 4 or 8).
    pub fn new(bits: u8) -> Option<Bits> {
        matches!(bits, 1 | 2 | 4 | 8).then_some(Bits(bits))
    }

    /// The bit depth.
    pub fn get(self) -> u8 {
        self.0
    }
}

impl std::str::FromStr for Bits {
    type Err = anyhow::Error;

    fn from_str(s: &str) -> Result<Bits> {
        s.parse::<u8>()
            .ok()
            .and_then(Bits::new)
            .ok_or_else(|| anyhow::anyhow!("{s:?} is not a latent bit depth: choose 1, 2, 4 or 8"))
    }
}

/// The resolution of level 0's G0 grid relative to the texture.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum G0Divisor {
    /// G0 at W/2, G1 at W/4 (the high-rate profiles).
    Two,
    /// G0 at W/4, G1 at W/8 (the low-rate profiles).
    Four,
}

impl G0Divisor {
    /// `log2` of the divisor: [`Shape::g0_shift`].
    pub fn shift(self) -> u32 {
        match self {
            G0Divisor::Two => 1,
            G0Divisor::Four => 2,
        }
    }
}

impl std::str::FromStr for G0Divisor {
    type Err = anyhow::Error;

    fn from_str(s: &str) -> Result<G0Divisor> {
        match s {
            "2" => Ok(G0Divisor::Two),
            "4" => Ok(G0Divisor::Four),
            _ => bail!("{s:?} is not a G0 divisor: choose 2 or 4"),
        }
    }
}

/// Changes to a profile's shape, each optional (the manual-shape options of `ntc compress`).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ShapeOverrides {
    /// G0 of level 0 at the texture size over this.
    pub g0_divisor: Option<G0Divisor>,
    /// Channels per G0 cell.
    pub c0: Option<u32>,
    /// Bits per G0 value.
    pub b0: Option<Bits>,
    /// Channels per G1 cell.
    pub c1: Option<u32>,
    /// Bits per G1 value.
    pub b1: Option<Bits>,
    /// Hidden layer widths.
    pub hidden: Option<Vec<usize>>,
}

impl Shape {
    /// The shape of a named profile.
    ///
    /// # Errors
    /// An unknown name, listing the known ones.
    pub fn profile(name: &str) -> Result<Shape> {
        Ok(name.parse::<Profile>()?.shape())
    }

    /// This shape with `overrides` applied, checked against what the format stores.
    ///
    /// # Errors
    /// Grid channels outside 1..=64, or hidden layers the format cannot store.
    pub fn with(mut self, overrides: &ShapeOverrides) -> Result<Shape> {
        if let Some(d) = overrides.g0_divisor {
            self.g0_shift = d.shift();
        }
        if let Some(b) = overrides.b0 {
            self.b0 = b.get();
        }
        if let Some(b) = overrides.b1 {
            self.b1 = b.get();
        }
        for (name, value, slot) in [
            ("c0", overrides.c0, &mut self.c0),
            ("c1", overrides.c1, &mut self.c1),
        ] {
            if let Some(c) = value {
                ensure!(
                    (1..=ntc_format::MAX_GRID_CHANNELS).contains(&c),
                    "{name} must be 1..={}, not {c}",
                    ntc_format::MAX_GRID_CHANNELS
                );
                *slot = c;
            }
        }
        if let Some(h) = &overrides.hidden {
            self.hidden = h.clone();
        }
        self.check()?;
        Ok(self)
    }

    /// Checks that a material of this shape runs everywhere: the format stores it and the
    /// GPU decoder (`ntc-wgpu`) runs it (at most [`ntc_format::MAX_GPU_LAYERS`] layers of
    /// at most [`ntc_format::MAX_GPU_LAYER_WIDTH`] inputs and outputs).
    ///
    /// # Errors
    /// Naming the option that breaks a limit.
    pub fn check(&self) -> Result<()> {
        let width = ntc_format::MAX_GPU_LAYER_WIDTH as usize;
        let layers = ntc_format::MAX_GPU_LAYERS.min(ntc_format::MAX_LAYERS);
        let h = &self.hidden;
        ensure!(
            !h.is_empty() && h.len() < layers && h.iter().all(|&w| (1..=width).contains(&w)),
            "--hidden takes 1 to {} widths of 1..={width} (the GPU decoder's limits)",
            layers - 1
        );
        let inputs = ntc_format::input_len(self.c0, self.c1);
        ensure!(
            inputs as usize <= width,
            "c0 = {} and c1 = {} give {inputs} network inputs (4 c0 + c1 + 13); the GPU decoder runs at most {width}",
            self.c0,
            self.c1
        );
        Ok(())
    }
}

/// One feature level's placement: mips predicted and grid sizes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LevelLayout {
    /// First mip.
    pub first_mip: u32,
    /// Last mip (inclusive).
    pub last_mip: u32,
    /// G0 size.
    pub g0: (u32, u32),
    /// G1 size (half of G0).
    pub g1: (u32, u32),
}

/// The feature levels for a `width x height` set with `mip_count` mips: level `j` has G0 at
/// the texture size over `2^(g0_shift + 2j)`, G1 at half that, and predicts the mips whose
/// size is G0's or half of it; level 0 also takes all finer mips, and the last level all
/// coarser ones once a further level's G0 would be under 2 cells. For a 1024^2 set at
/// `g0_shift = 2` this is the paper's Table 1 (256/128 -> mips 0-3, 64/32 -> 4-5,
/// 16/8 -> 6-7, 4/2 -> 8-10).
pub fn level_layout(width: u32, height: u32, mip_count: u32, g0_shift: u32) -> Vec<LevelLayout> {
    let size = |shift: u32| {
        let s = shift.min(31);
        ((width >> s).max(1), (height >> s).max(1))
    };
    let longest = width.max(height);
    let mut levels = Vec::new();
    let mut first = 0;
    let mut shift = g0_shift;
    loop {
        let mut last = (shift + 1).min(mip_count - 1).max(first);
        let next = shift + 2;
        let end = last + 1 >= mip_count || (longest >> next.min(31)) < 2;
        if end {
            last = mip_count - 1;
        }
        levels.push(LevelLayout {
            first_mip: first,
            last_mip: last,
            g0: size(shift),
            g1: size(shift + 1),
        });
        if end {
            return levels;
        }
        first = last + 1;
        shift = next;
    }
}

/// A shape chosen for a rate: what [`fit_rate`] found.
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
pub fn rate_range(hidden: &[usize], bppc: impl Fn(&Shape) -> f64) -> (f64, f64) {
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
/// divisor (the grids stay at the paper's sizes: a G0 not aligned with the texels, W/2.02
/// say, measured 2.8 dB worse at equal time) and bit depths, with `hidden` layers. Its two
/// channel counts are chosen to land on the rate, so a set of more channels gets more latent
/// channels; of the pairs that land, the one nearest the design's ratio of G1 to G0
/// channels for a set of `texels` texels in mip 0 ([`Profile::channel_ratio`]) is taken.
/// When the nearest profile's design cannot land (a small set, where the network outweighs
/// the latents; or a rate its channel steps jump over), the next nearest is tried.
///
/// # Errors
/// No design lands within the tolerance (naming the rates that are reachable), or a
/// target that is not a positive number.
pub fn fit_rate(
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_1_of_the_paper() {
        let l = level_layout(1024, 1024, 11, 2);
        let got: Vec<_> = l
            .iter()
            .map(|l| (l.g0.0, l.g1.0, l.first_mip, l.last_mip))
            .collect();
        assert_eq!(
            got,
            vec![
                (256, 128, 0, 3),
                (64, 32, 4, 5),
                (16, 8, 6, 7),
                (4, 2, 8, 10)
            ]
        );
    }

    #[test]
    fn layouts_cover_every_mip_once() {
        for (w, h) in [
            (1024, 512),
            (13, 7),
            (1, 1),
            (2048, 2048),
            (3000, 17),
            (4, 4096),
        ] {
            for shift in [1, 2] {
                let m = ntc_format::full_mip_count(w, h);
                let l = level_layout(w, h, m, shift);
                assert_eq!(l[0].first_mip, 0);
                assert_eq!(l.last().unwrap().last_mip, m - 1);
                for pair in l.windows(2) {
                    assert_eq!(pair[1].first_mip, pair[0].last_mip + 1, "{w}x{h}");
                }
            }
        }
    }

    #[test]
    fn typed_options_parse_and_overrides_apply() {
        for p in Profile::ALL {
            assert_eq!(p.name().parse::<Profile>().unwrap(), p);
            assert_eq!(Shape::profile(p.name()).unwrap(), p.shape());
        }
        assert_eq!("4".parse::<Bits>().unwrap().get(), 4);
        for bad in ["3", "0", "16", "x"] {
            assert!(bad.parse::<Bits>().is_err(), "{bad}");
        }
        assert_eq!("2".parse::<G0Divisor>().unwrap(), G0Divisor::Two);
        assert!("3".parse::<G0Divisor>().is_err());
        let o = ShapeOverrides {
            g0_divisor: Some(G0Divisor::Two),
            c0: Some(6),
            b1: Bits::new(2),
            hidden: Some(vec![32, 48]),
            ..ShapeOverrides::default()
        };
        let s = Profile::P0_2.shape().with(&o).unwrap();
        assert_eq!((s.g0_shift, s.c0, s.b0, s.c1, s.b1), (1, 6, 2, 12, 2));
        assert_eq!(s.hidden, vec![32, 48]);
        // Shapes the GPU decoder cannot run are refused: layers over 256 wide, or too many.
        for hidden in [vec![257], vec![2000], vec![64; 8]] {
            let o = ShapeOverrides {
                hidden: Some(hidden.clone()),
                ..ShapeOverrides::default()
            };
            let e = Profile::P1_0.shape().with(&o).unwrap_err().to_string();
            assert!(e.contains("GPU decoder"), "{hidden:?}: {e}");
        }
        let ok = ShapeOverrides {
            hidden: Some(vec![256; 7]),
            ..ShapeOverrides::default()
        };
        assert!(Profile::P1_0.shape().with(&ok).is_ok());
        let wide_input = ShapeOverrides {
            c0: Some(64),
            ..ShapeOverrides::default()
        };
        let e = Profile::P1_0
            .shape()
            .with(&wide_input)
            .unwrap_err()
            .to_string();
        assert!(e.contains("network inputs"), "{e}");
        let no_channels = ShapeOverrides {
            c1: Some(0),
            ..ShapeOverrides::default()
        };
        assert!(Profile::P1_0.shape().with(&no_channels).is_err());
    }

    #[test]
    fn profiles_parse_by_value() {
        assert_eq!(Shape::profile("1").unwrap().g0_shift, 1);
        assert_eq!(Shape::profile("0.50").unwrap().c0, 12);
        assert!(
            Shape::profile("3")
                .unwrap_err()
                .to_string()
                .contains("0.2, 0.5, 1.0, 2.25")
        );
    }
}
