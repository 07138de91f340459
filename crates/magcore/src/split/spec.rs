//! The split grammar: [`SplitSpec`] (`auto`, `fraction:A:B`, `by-path[:A:B]`, a manifest
//! path) parsed from and printed to the command line's and experiment files' text.
use std::fmt;
use std::path::PathBuf;
use std::str::FromStr;

use crate::error::{Error, Result};

/// Fractions of the default split when nothing else applies: 70 % training, 15 % validation
/// (the rest, 15 %, test).
pub const DEFAULT_FRACTIONS: (f64, f64) = (0.7, 0.15);

/// How to split a data set, as written on the command line or in an experiment file.
#[derive(Debug, Clone, PartialEq)]
pub enum SplitSpec {
    /// `auto`: the manifest that came with the data (a prep cache), else [`Split::by_path`](super::Split::by_path)
    /// with [`DEFAULT_FRACTIONS`] when every trace is a survey trial (the `sim-*-paths`
    /// buildings, in memory or written to disk in the MagPIE layout with their trial
    /// labels), else the MagPIE rule for MagPIE data ([`Split::magpie_rule`](super::Split::magpie_rule)), else
    /// [`DEFAULT_FRACTIONS`] by seed.
    Auto,
    /// `by-path` or `by-path:TRAIN:VAL`: [`Split::by_path`](super::Split::by_path) with these fractions (default
    /// [`DEFAULT_FRACTIONS`]) of the trials of each path and direction.
    ByPath {
        /// Fraction of each path and direction's trials for training.
        train: f64,
        /// Fraction of each path and direction's trials for validation.
        val: f64,
    },
    /// `fraction:TRAIN:VAL`: [`Split::by_fraction`](super::Split::by_fraction) with these fractions (the rest is test).
    Fraction {
        /// Fraction of the traces for training.
        train: f64,
        /// Fraction of the traces for validation.
        val: f64,
    },
    /// Any other text: the path of a manifest JSON written by [`Split::to_manifest`](super::Split::to_manifest).
    Manifest(PathBuf),
}

impl FromStr for SplitSpec {
    type Err = Error;

    fn from_str(s: &str) -> Result<SplitSpec> {
        let (by_path, rest) = match (s.strip_prefix("fraction:"), s.strip_prefix("by-path:")) {
            (Some(rest), _) => (false, rest),
            (_, Some(rest)) => (true, rest),
            _ => {
                return Ok(match s {
                    "auto" => SplitSpec::Auto,
                    "by-path" => SplitSpec::ByPath {
                        train: DEFAULT_FRACTIONS.0,
                        val: DEFAULT_FRACTIONS.1,
                    },
                    path => SplitSpec::Manifest(PathBuf::from(path)),
                });
            }
        };
        let bad = |what: String| Error::config("split", format!("`{s}`: {what}"));
        let fraction = |name: &str, v: &str| {
            v.parse::<f64>()
                .map_err(|e| bad(format!("{name} fraction `{v}`: {e}")))
        };
        match rest.split(':').collect::<Vec<_>>().as_slice() {
            [train, val] => {
                let (train, val) = (fraction("train", train)?, fraction("val", val)?);
                Ok(match by_path {
                    true => SplitSpec::ByPath { train, val },
                    false => SplitSpec::Fraction { train, val },
                })
            }
            _ => Err(bad(
                "expected fraction:TRAIN:VAL or by-path:TRAIN:VAL, e.g. fraction:0.7:0.15".into(),
            )),
        }
    }
}

/// Serialized as its text (`auto`, `fraction:0.7:0.15`, ...), as run records keep it.
impl serde::Serialize for SplitSpec {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> serde::Deserialize<'de> for SplitSpec {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let text = String::deserialize(d)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}

impl fmt::Display for SplitSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SplitSpec::Auto => f.write_str("auto"),
            SplitSpec::Fraction { train, val } => write!(f, "fraction:{train}:{val}"),
            SplitSpec::ByPath { train, val } => write!(f, "by-path:{train}:{val}"),
            SplitSpec::Manifest(p) => write!(f, "{}", p.display()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_spec_serializes_as_its_text_and_reads_back() {
        for text in [
            "auto",
            "fraction:0.6:0.2",
            "by-path:0.7:0.15",
            "splits/manifest.json",
        ] {
            let spec: SplitSpec = text.parse().unwrap();
            let json = serde_json::to_string(&spec).unwrap();
            assert_eq!(json, format!("\"{text}\""));
            assert_eq!(serde_json::from_str::<SplitSpec>(&json).unwrap(), spec);
        }
        let e = serde_json::from_str::<SplitSpec>("\"fraction:0.7\"").unwrap_err();
        assert!(e.to_string().contains("fraction:TRAIN:VAL"), "{e}");
    }
}
