//! A sweep folder's record of what its rows were made with (`DIR/run.json`), checked before a
//! rerun adds to the folder.
//!
//! A rerun reuses every row already in `sweep.csv` (the plan skips measured rows by network,
//! scenario and σ, not by recipe), so a rerun with another training recipe or other data
//! would keep rows made one way beside rows made another, under a record naming only the
//! second. It is refused instead, with the settings that differ.

use std::collections::BTreeSet;
use std::path::Path;

use anyhow::Result;
use serde_json::Value;

use crate::exit::usage;
use crate::job::TrainJob;

/// The parts of a sweep's base job that decide its numbers (the data are checked by their
/// fingerprint; where they are read from does not matter).
const DECIDING: [&str; 4] = ["split", "test_stride", "pipeline", "train"];

/// Keys of `train` that say how a run starts, not what it trains.
const HOW_IT_STARTS: [&str; 2] = ["resume", "init_from"];

/// Fails with a usage error (exit 2) naming `DIR/run.json` and every differing setting when
/// the folder holds a sweep made with other deciding settings or other data than `job` and
/// `fingerprint`; passes for a new folder, for another command's record and for a record too
/// old to read as a job (it is then not checked, as before this check existed).
pub(super) fn check(out: &Path, job: &TrainJob, fingerprint: &str) -> Result<()> {
    let path = out.join("run.json");
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Ok(());
    };
    let record: Value = serde_json::from_str(&text).map_err(|e| {
        usage(format!(
            "{}: not a readable run record ({e}); give a new --out or remove it",
            path.display()
        ))
    })?;
    if record["command"] != "sweep" {
        return Ok(());
    }
    let mut diffs = Vec::new();
    if let Some(old) = record["data"]["fingerprint"].as_str()
        && old != fingerprint
    {
        diffs.push(format!(
            "the data differ (fingerprint {} there, {} now)",
            short(old),
            short(fingerprint)
        ));
    }
    if let Some(old) = record.pointer("/settings/job") {
        match serde_json::from_value::<TrainJob>(old.clone()) {
            // Read back as a job, so that keys a newer version added take their defaults,
            // which reproduce what the older version did.
            Ok(old) => {
                let (old, new) = (serde_json::to_value(&old)?, serde_json::to_value(job)?);
                for key in DECIDING {
                    leaf_diffs(key, &old[key], &new[key], &mut diffs);
                }
            }
            Err(e) => tracing::warn!(
                file = %path.display(),
                "the recorded job does not read as today's ({e}); its settings are not checked"
            ),
        }
    }
    if diffs.is_empty() {
        return Ok(());
    }
    Err(usage(format!(
        "{}: this sweep folder was made with other settings than this run's: {}. Its rows \
         would be kept beside the new ones; rerun with the recorded settings (the same flags \
         and --config; the committed sweeps' recipes are pinned in docs/sweeps/*-recipe.toml) \
         or give a new --out",
        path.display(),
        diffs.join("; ")
    )))
}

fn short(fingerprint: &str) -> &str {
    fingerprint.get(..12).unwrap_or(fingerprint)
}

/// Appends "`path` is A there and B now" for every leaf where `old` and `new` differ (a key
/// missing on one side counts as null).
fn leaf_diffs(path: &str, old: &Value, new: &Value, out: &mut Vec<String>) {
    match (old, new) {
        (Value::Object(a), Value::Object(b)) => {
            let keys: BTreeSet<&String> = a.keys().chain(b.keys()).collect();
            for k in keys {
                if path == "train" && HOW_IT_STARTS.contains(&k.as_str()) {
                    continue;
                }
                let (x, y) = (
                    a.get(k).unwrap_or(&Value::Null),
                    b.get(k).unwrap_or(&Value::Null),
                );
                leaf_diffs(&format!("{path}.{k}"), x, y, out);
            }
        }
        _ if old != new => out.push(format!("{path} is {old} there and {new} now")),
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn leaf_diffs_name_each_differing_setting_and_skip_how_a_run_starts() {
        let old =
            json!({"epochs": 30, "schedule": {"kind": "plateau", "patience": 4}, "resume": false});
        let new = json!({"epochs": 40, "schedule": {"kind": "plateau", "patience": 5}, "resume": true, "ema": 0.999});
        let mut d = Vec::new();
        leaf_diffs("train", &old, &new, &mut d);
        assert_eq!(
            d,
            [
                "train.ema is null there and 0.999 now",
                "train.epochs is 30 there and 40 now",
                "train.schedule.patience is 4 there and 5 now",
            ]
        );
        let mut none = Vec::new();
        leaf_diffs("train", &old, &old, &mut none);
        assert!(none.is_empty());
    }
}
