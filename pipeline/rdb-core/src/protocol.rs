//! The evaluation protocols: a closed set that scene logs, the manifest,
//! the review logs and `metrics.json` all name.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::Error;

/// An evaluation protocol.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize, JsonSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum Protocol {
    /// The RDB paper's: normalised pixels, observe 4, predict 8 and 12.
    Paper,
    /// Social-GAN's: meters, observe 8, predict 12.
    Benchmark,
    /// The robot task's: normalised pixels, observe 12, predict 32.
    Robot,
}

impl Protocol {
    /// Every protocol, in report order.
    pub const ALL: [Self; 3] = [Self::Paper, Self::Benchmark, Self::Robot];

    /// The name used in `metrics.json` and the review logs.
    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Benchmark => "benchmark",
            Self::Robot => "robot",
        }
    }

    /// The space its positions and its Bs live in.
    pub fn space(self) -> crate::Space {
        match self {
            Self::Paper | Self::Robot => crate::Space::Image,
            Self::Benchmark => crate::Space::Ground,
        }
    }

    /// Observed steps.
    pub fn observe(self) -> usize {
        match self {
            Self::Paper => 4,
            Self::Benchmark => 8,
            Self::Robot => 12,
        }
    }

    /// The horizons scored, in predicted steps.
    pub fn horizons(self) -> &'static [usize] {
        match self {
            Self::Paper => &[8, 12],
            Self::Benchmark => &[12],
            Self::Robot => &[32],
        }
    }

    /// The protocol a scene log's `protocol` metadata names.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }

    /// The longest horizon: how far every rollout goes.
    pub fn max_horizon(self) -> usize {
        *self.horizons().iter().max().unwrap_or(&12)
    }
}

impl std::fmt::Display for Protocol {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Protocol {
    type Err = Error;

    fn from_str(name: &str) -> Result<Self, Error> {
        Self::from_name(name).ok_or_else(|| {
            Error::Config(format!(
                "protocol {name:?}: expected paper, benchmark or robot"
            ))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_through_text_and_serde() {
        for p in Protocol::ALL {
            assert_eq!(p.name().parse::<Protocol>().unwrap(), p);
            assert_eq!(serde_json::to_string(&p).unwrap(), format!("\"{p}\""));
        }
        assert!(
            "bench"
                .parse::<Protocol>()
                .unwrap_err()
                .to_string()
                .contains("\"bench\"")
        );
    }
}
