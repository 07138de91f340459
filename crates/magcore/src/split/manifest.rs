//! The split manifest: a JSON file of trace ids per part, written with a run and read back
//! against a data set's ids.
use std::collections::HashMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::Split;
use crate::error::{Error, Result};

/// The JSON manifest: trace ids of each part.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Manifest {
    train: Vec<String>,
    val: Vec<String>,
    test: Vec<String>,
}

impl Split {
    /// The split as JSON `{"train": [ids], "val": [ids], "test": [ids]}` with `ids[i]` the
    /// id of trace i.
    pub fn to_manifest(&self, ids: &[String]) -> String {
        let names = |v: &[usize]| {
            v.iter()
                .map(|&i| ids.get(i).cloned().unwrap_or_else(|| format!("#{i}")))
                .collect()
        };
        let m = Manifest {
            train: names(&self.train),
            val: names(&self.val),
            test: names(&self.test),
        };
        serde_json::to_string_pretty(&m).unwrap_or_default()
    }

    /// Reads a manifest written by [`Split::to_manifest`] against the trace ids `ids`.
    /// Traces not listed are left out; unknown or repeated ids are errors naming them.
    pub fn from_manifest(text: &str, ids: &[String], path: impl AsRef<Path>) -> Result<Split> {
        let path = path.as_ref();
        let m: Manifest = serde_json::from_str(text).map_err(|e| {
            Error::parse(
                path,
                e.line() as u64,
                "a JSON object {\"train\": [ids], \"val\": [ids], \"test\": [ids]}",
                &e.to_string(),
            )
        })?;
        let index: HashMap<&str, usize> = ids
            .iter()
            .enumerate()
            .map(|(i, s)| (s.as_str(), i))
            .collect();
        let mut unknown = Vec::new();
        let mut resolve = |v: &[String]| -> Vec<usize> {
            v.iter()
                .filter_map(|s| {
                    let i = index.get(s.as_str()).copied();
                    if i.is_none() {
                        unknown.push(s.clone());
                    }
                    i
                })
                .collect()
        };
        let mut s = Split {
            train: resolve(&m.train),
            val: resolve(&m.val),
            test: resolve(&m.test),
        };
        if !unknown.is_empty() {
            return Err(Error::data(
                path,
                format!(
                    "unknown trace ids {unknown:?} (the data set has {} traces{}): was the manifest written for other data?",
                    ids.len(),
                    ids.first()
                        .map_or(String::new(), |i| format!(", e.g. {i:?}"))
                ),
            ));
        }
        s.sort();
        s.check(ids.len()).map_err(|e| match e {
            Error::Data { message, .. } => Error::data(path, message),
            other => other,
        })?;
        Ok(s)
    }
}
