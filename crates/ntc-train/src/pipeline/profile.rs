//! Compression profiles (the paper's Table 2): the reference designs a shape is fitted
//! from, and the manual-shape options that change them.

use anyhow::{Result, bail, ensure};

use crate::model::Shape;

/// Sets with more texels than this in mip 0 are "large" to [`Profile::channel_ratio`]:
/// 1024^2, the size its two ratios were measured on either side of.
pub const LARGE_SET_TEXELS: u64 = 1024 * 1024;

/// A run of at least this many seconds per 1024^2 texels of mip 0 is long to
/// [`hidden_layers`].
pub const LONG_RUN_SECONDS: f64 = 600.0;

/// The hidden layers of the network a run trains when `--hidden` does not say: two of 64
/// (the paper's), or three of 64 (the depth of NVIDIA's SDK) for a long run
/// ([`LONG_RUN_SECONDS`]; `seconds`, `None` for a step run) of profile 1.0's design (the
/// profile nearest `target` BPPC) on a set of at least 512^2 texels: there the third layer
/// scored higher for 8 KiB more network, and tied in shorter runs
/// (`docs/results/experiments/2026-12-22-third-hidden-layer.md`). The decoders run any depth.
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
pub(super) fn by_nearness(bppc: f64) -> Vec<Profile> {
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

    /// The ratio of G1 to G0 channels [`super::Rates::fit`] aims at when it fits this profile's
    /// design to a rate for a set of `texels` texels in mip 0: the table's, except 1.0's,
    /// and 2.25's on large sets. At 1.0, fewer G1 and more G0 channels scored higher on sets
    /// up to 1024^2 texels (`docs/results/experiments/2026-12-21-g0-lean-profile-1.md`), more
    /// G1 channels on larger ones, at 1.0 and 2.25
    /// (`docs/results/experiments/2026-12-22-g1-on-large-sets.md`): per texel, a larger
    /// texture of the same surface has less of its detail at the finest scale, and the
    /// coarser G1 grid holds the rest for a quarter of G0's bits per channel.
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
}

#[cfg(test)]
mod tests {
    use super::*;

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
