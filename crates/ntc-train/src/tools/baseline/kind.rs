//! Which baseline to measure, as `ntc eval --baseline` and `ntc report --baselines` name
//! them: a BC profile (`bc-medium`...) or a Basis Universal mode (`basis-uastc`,
//! `basis-etc1s`, with the `basis` feature).

use std::fmt;
use std::str::FromStr;

use anyhow::Result;

use super::BcProfile;
use crate::eval::Measurement;
use crate::io::load::TextureSetData;

/// A Basis Universal mode, each laid out as one of the BC profiles (module
/// [`super::basis`] with the `basis` feature).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BasisMode {
    /// UASTC with RDO, zstd'd on disk, transcoded to bc-high's formats (BC7, BC5, BC4).
    Uastc,
    /// ETC1S, transcoded to bc-medium's formats (BC1, BC3, BC4, BC5, BC7).
    Etc1s,
}

impl BasisMode {
    /// Both modes, the larger first.
    pub const ALL: [BasisMode; 2] = [BasisMode::Uastc, BasisMode::Etc1s];

    /// `basis-uastc` or `basis-etc1s`.
    pub fn name(self) -> &'static str {
        match self {
            BasisMode::Uastc => "basis-uastc",
            BasisMode::Etc1s => "basis-etc1s",
        }
    }

    /// The BC profile whose layout (which map gets which format) it is transcoded to.
    pub fn layout(self) -> BcProfile {
        match self {
            BasisMode::Uastc => BcProfile::High,
            BasisMode::Etc1s => BcProfile::Medium,
        }
    }
}

/// A baseline codec.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Baseline {
    /// Block compression with `block_compression`'s encoders.
    Bc(BcProfile),
    /// Basis Universal, transcoded to BC as a game would at load.
    Basis(BasisMode),
}

impl Baseline {
    /// The paper's two BC profiles, the report's default.
    pub const BC: [Baseline; 2] = [
        Baseline::Bc(BcProfile::Medium),
        Baseline::Bc(BcProfile::High),
    ];

    /// As the command line spells it.
    pub fn name(self) -> &'static str {
        match self {
            Baseline::Bc(p) => p.name(),
            Baseline::Basis(m) => m.name(),
        }
    }
}

impl fmt::Display for Baseline {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl From<BcProfile> for Baseline {
    fn from(p: BcProfile) -> Baseline {
        Baseline::Bc(p)
    }
}

impl FromStr for Baseline {
    type Err = String;

    /// A BC profile's name (`bc-medium`, `bc-high`, ...; `bc-` may be left out),
    /// `basis-uastc` or `basis-etc1s`. A Basis name in a build without the `basis` feature
    /// is an error that says so.
    fn from_str(s: &str) -> Result<Baseline, String> {
        if let Some(mode) = BasisMode::ALL.into_iter().find(|m| m.name() == s) {
            return if cfg!(feature = "basis") {
                Ok(Baseline::Basis(mode))
            } else {
                Err(format!(
                    "{s}: this ntc was built without basis (build ntc-train with --features \
                     basis, which compiles Basis Universal's C++)"
                ))
            };
        }
        s.parse::<BcProfile>()
            .map(Baseline::Bc)
            .map_err(|e| format!("{e}, or basis-uastc or basis-etc1s (Basis Universal)"))
    }
}

/// Encodes `set` with `baseline` and measures it ([`super::measure`] for BC,
/// [`super::basis::measure`] for Basis), on the threads of the current rayon pool.
///
/// # Errors
/// A Basis baseline in a build without the `basis` feature, or Basis Universal's failure.
pub fn measure_baseline(
    name: impl Into<String>,
    set: &TextureSetData,
    baseline: Baseline,
) -> Result<Measurement> {
    match baseline {
        Baseline::Bc(profile) => Ok(super::measure(name, set, profile)),
        #[cfg(feature = "basis")]
        Baseline::Basis(mode) => super::basis::measure(name, set, mode),
        #[cfg(not(feature = "basis"))]
        Baseline::Basis(mode) => {
            anyhow::bail!("{}: this ntc was built without basis", mode.name())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back_and_basis_says_when_it_is_missing() {
        for p in BcProfile::EVERY {
            assert_eq!(p.name().parse::<Baseline>(), Ok(Baseline::Bc(p)));
        }
        assert_eq!(
            "medium".parse::<Baseline>(),
            Ok(Baseline::Bc(BcProfile::Medium))
        );
        for m in BasisMode::ALL {
            let parsed = m.name().parse::<Baseline>();
            if cfg!(feature = "basis") {
                assert_eq!(parsed, Ok(Baseline::Basis(m)));
                assert_eq!(Baseline::Basis(m).to_string(), m.name());
            } else {
                assert!(parsed.unwrap_err().contains("built without basis"));
            }
        }
        let e = "bc-ultra".parse::<Baseline>().unwrap_err();
        assert!(e.contains("bc-ultra") && e.contains("basis-uastc"), "{e}");
    }
}
