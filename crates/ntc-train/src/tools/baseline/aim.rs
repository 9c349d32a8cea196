//! The rates the project's quality aims are stated at: NTC at a third of BC medium's bits,
//! then at a quarter of BC high's.

use super::BcProfile;

/// An NTC rate aimed at a fraction of a BC profile's rate on each set (`ntc report
/// --third-of-bc-medium`, `--quarter-of-bc-high`; `ntc eval --baseline`'s
/// `ntc_target_bppc`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BcAim {
    /// A third of BC medium's bits: the first aim.
    ThirdOfMedium,
    /// A quarter of BC high's bits: the next one.
    QuarterOfHigh,
}

impl BcAim {
    /// Both aims, in the order reports run them.
    pub const ALL: [BcAim; 2] = [BcAim::ThirdOfMedium, BcAim::QuarterOfHigh];

    /// The aim a BC profile's measurement names: a quarter for BC high, a third for the
    /// others (measured as BC medium's is).
    pub fn of(profile: BcProfile) -> BcAim {
        match profile {
            BcProfile::High => BcAim::QuarterOfHigh,
            _ => BcAim::ThirdOfMedium,
        }
    }

    /// The BC profile whose rate it is a fraction of.
    pub fn profile(self) -> BcProfile {
        match self {
            BcAim::ThirdOfMedium => BcProfile::Medium,
            BcAim::QuarterOfHigh => BcProfile::High,
        }
    }

    /// The divisor of that rate: 3 or 4.
    pub fn divisor(self) -> f64 {
        match self {
            BcAim::ThirdOfMedium => 3.0,
            BcAim::QuarterOfHigh => 4.0,
        }
    }

    /// "a third" or "a quarter".
    pub fn fraction(self) -> &'static str {
        match self {
            BcAim::ThirdOfMedium => "a third",
            BcAim::QuarterOfHigh => "a quarter",
        }
    }

    /// The NTC row's profile name in a report: `1/3 BC medium`, `1/4 BC high`.
    pub fn label(self) -> &'static str {
        match self {
            BcAim::ThirdOfMedium => "1/3 BC medium",
            BcAim::QuarterOfHigh => "1/4 BC high",
        }
    }

    /// The tag of a report's `.ntc` file: `third-bc-medium`, `quarter-bc-high`.
    pub fn tag(self) -> &'static str {
        match self {
            BcAim::ThirdOfMedium => "third-bc-medium",
            BcAim::QuarterOfHigh => "quarter-bc-high",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_aim_names_its_profile() {
        assert_eq!(BcAim::of(BcProfile::Medium), BcAim::ThirdOfMedium);
        assert_eq!(BcAim::of(BcProfile::High), BcAim::QuarterOfHigh);
        for a in BcAim::ALL {
            assert_eq!(BcAim::of(a.profile()), a);
            assert!(
                a.label()
                    .ends_with(&a.profile().name()[3..].replace('-', " "))
            );
        }
    }
}
