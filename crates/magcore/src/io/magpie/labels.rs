//! Trial labels: an optional `magloc-trials.json` beside a directory's `Output_*<N>.txt`
//! files, naming what MagPIE's numbered file names cannot carry (magloc's own addition; real
//! MagPIE folders have none, and reading them is unchanged).
//!
//! [`crate::synth::write_magpie`] writes one for every simulated building, so a building
//! written to disk and read back keeps its traces' survey trial names (`p03-rev-t2`, which the
//! by-path split needs), phones and live-load flags. The file is a JSON array of
//! [`TrialLabel`]s; a label's `n` is the N of its trial's files. Labels win over the path's
//! live-load guess; a [`TrialOverride`](super::TrialOverride) with `live_loads` wins over both.
use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::durable;
use crate::error::{Error, Result};

/// The labels file's name, in the directory of the trials it labels.
pub const LABELS_FILE: &str = "magloc-trials.json";

/// What one trial's traces are called, beyond its number.
///
/// ```
/// use magcore::io::magpie::TrialLabel;
/// let l: TrialLabel = serde_json::from_str(r#"{"n": 3, "trial": "p01-rev-t0"}"#).unwrap();
/// assert_eq!((l.n, l.trial.as_str(), l.device, l.live_loads), (3, "p01-rev-t0", None, None));
/// ```
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrialLabel {
    /// The trial number N of the files `Output_<stream><N>.txt`.
    pub n: u32,
    /// The traces' [`TraceMeta::trial`](crate::trace::TraceMeta::trial) (not empty).
    pub trial: String,
    /// The phone, [`TraceMeta::device`](crate::trace::TraceMeta::device).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub device: Option<String>,
    /// Live loads, [`TraceMeta::live_loads`](crate::trace::TraceMeta::live_loads).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub live_loads: Option<bool>,
}

/// The labels of the trials in `dir` by N; empty when `dir` has no [`LABELS_FILE`].
/// A file that is not a JSON array of labels, an empty name or an N given twice is an error
/// naming the file (and, for JSON errors, the line).
pub fn read_labels(dir: &Path) -> Result<BTreeMap<u32, TrialLabel>> {
    let path = dir.join(LABELS_FILE);
    let bytes = match std::fs::read(&path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(BTreeMap::new()),
        Err(e) => return Err(Error::io(&path, e)),
    };
    let labels: Vec<TrialLabel> = serde_json::from_slice(&bytes).map_err(|e| {
        Error::data(
            &path,
            format!(
                "line {}: expected a JSON array of {{\"n\", \"trial\"[, \"device\", \
                 \"live_loads\"]}} objects: {e}",
                e.line()
            ),
        )
    })?;
    let mut out = BTreeMap::new();
    for l in labels {
        if l.trial.trim().is_empty() {
            return Err(Error::data(
                &path,
                format!("trial {}: expected a non-empty name", l.n),
            ));
        }
        let n = l.n;
        if out.insert(n, l).is_some() {
            return Err(Error::data(
                &path,
                format!("trial {n} is labelled twice; expected one label per N"),
            ));
        }
    }
    Ok(out)
}

/// Writes `labels` as `dir`/[`LABELS_FILE`] ([`durable::write_json`]).
pub fn write_labels(dir: &Path, labels: &[TrialLabel]) -> Result<()> {
    durable::write_json(&dir.join(LABELS_FILE), &labels)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn label(n: u32, trial: &str) -> TrialLabel {
        TrialLabel {
            n,
            trial: trial.into(),
            device: Some("sim-phone-1".into()),
            live_loads: Some(n == 1),
        }
    }

    #[test]
    fn labels_round_trip_and_a_missing_file_means_none() {
        let dir = tempfile::tempdir().unwrap();
        assert!(read_labels(dir.path()).unwrap().is_empty());
        let labels = [label(0, "p00-fwd-t0"), label(1, "p00-rev-t0")];
        write_labels(dir.path(), &labels).unwrap();
        let back = read_labels(dir.path()).unwrap();
        assert_eq!(back.values().cloned().collect::<Vec<_>>(), labels);
    }

    #[test]
    fn bad_labels_name_the_file_and_what_was_expected() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(LABELS_FILE);
        for (text, expect) in [
            ("{\"n\": 0}", "line 1: expected a JSON array"),
            (
                "[\n{\"n\": 0, \"trial\": \"a\", \"speed\": 1}]",
                "line 2: expected",
            ),
            ("[{\"n\": -1, \"trial\": \"a\"}]", "expected a JSON array"),
            (
                "[{\"n\": 0, \"trial\": \" \"}]",
                "trial 0: expected a non-empty name",
            ),
            (
                "[{\"n\": 2, \"trial\": \"a\"}, {\"n\": 2, \"trial\": \"b\"}]",
                "trial 2 is labelled twice",
            ),
        ] {
            std::fs::write(&path, text).unwrap();
            let msg = read_labels(dir.path()).unwrap_err().to_string();
            assert!(
                msg.contains(LABELS_FILE) && msg.contains(expect),
                "{text}: {msg}"
            );
        }
    }
}
