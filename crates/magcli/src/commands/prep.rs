//! `magcli prep`: read a data set once and write a compact cache (the resampled traces in
//! magcore's binary trace format) plus a split manifest. `--data DIR` on the other commands
//! reads such a folder transparently; gravity and features are recomputed from the cached
//! traces (tens of millions of samples per second), so one cache serves every feature set.
use std::time::Instant;

use std::path::Path;

use anyhow::{Context, Result};
use magcore::features::FeatureSet;
use magcore::pipeline::{Pipeline, Prepared};
use magcore::rotation::RotationSpec;
use magcore::split::Split;
use magnet_model::TrainConfig;
use ndarray_npy::WriteNpyExt;
use serde_json::json;

use crate::cli::PrepArgs;
use crate::data::{self, PREP_MARKER};
use crate::rundir;
use crate::settings::{list, parse};

/// Runs `magcli prep`.
pub fn run(a: &PrepArgs) -> Result<()> {
    let features: Vec<FeatureSet> = list(&a.features)
        .iter()
        .map(|f| parse::<FeatureSet>("--features", f))
        .collect::<Result<_>>()?;
    let t = Instant::now();
    let loaded = data::load(&a.source)?;
    let read_s = t.elapsed().as_secs_f64();
    // Check that every requested pipeline works on the data before writing anything (the
    // prepared traces are kept for --npy).
    let mut prepared = Vec::new();
    for f in &features {
        let p = Pipeline {
            features: *f,
            ..Default::default()
        };
        let traces = loaded
            .traces
            .iter()
            .map(|tr| p.prepare(tr))
            .collect::<magcore::Result<Vec<_>>>()?;
        if a.npy {
            prepared.push((p, traces));
        }
    }
    let ids = loaded.ids();
    let split = loaded.split(&a.split.parse()?, &ids, a.seed)?;
    split.check(ids.len())?;
    std::fs::create_dir_all(&a.out)?;
    magcore::cache::write_traces(&a.out.join("traces.trc"), &loaded.traces)?;
    magcore::durable::write_atomic(
        &a.out.join("split.json"),
        split.to_manifest(&ids).as_bytes(),
    )?;
    if a.npy {
        write_npy(&a.out.join("npy"), &loaded, &prepared, &split, &ids)?;
    }
    let t2 = Instant::now();
    let _ = magcore::cache::read_traces(&a.out.join("traces.trc"))?;
    let reread_s = t2.elapsed().as_secs_f64();
    // The marker is written last: a folder without it is not a cache.
    rundir::write_json(
        &a.out.join(PREP_MARKER),
        &json!({
            "label": loaded.label, "dataset": loaded.dataset, "fingerprint": loaded.fingerprint,
            "traces": ids.len(), "features": features.iter().map(|f| f.name()).collect::<Vec<_>>(),
            "train": split.train.len(), "val": split.val.len(), "test": split.test.len(),
            "read_seconds": read_s, "cache_read_seconds": reread_s,
            "warnings": loaded.report.warnings, "versions": rundir::versions(),
        }),
    )?;
    println!(
        "{}: {} traces (train {}, val {}, test {}) -> {} (read {:.2} s, cache re-read {:.3} s)",
        loaded.label,
        ids.len(),
        split.train.len(),
        split.val.len(),
        split.test.len(),
        a.out.display(),
        read_s,
        reread_s
    );
    Ok(())
}

/// Writes the NumPy face of the data set under `dir` (see `magcli prep --npy`): the windows
/// of every part and feature set (`prepared`: each pipeline with the data's traces prepared
/// by it) as training cuts them, their targets and an index.
fn write_npy(
    dir: &Path,
    loaded: &data::Loaded,
    prepared: &[(Pipeline, Vec<Prepared>)],
    split: &Split,
    ids: &[String],
) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let window = TrainConfig::DEFAULT_WINDOW;
    let save = |name: String,
                write: &dyn Fn(&mut Vec<u8>) -> Result<(), ndarray_npy::WriteNpyError>|
     -> Result<()> {
        let mut bytes = Vec::new();
        write(&mut bytes).with_context(|| format!("encoding {name}"))?;
        magcore::durable::write_atomic(&dir.join(&name), &bytes)?;
        Ok(())
    };
    let parts = [
        ("train", &split.train),
        ("val", &split.val),
        ("test", &split.test),
    ];
    let mut index = serde_json::Map::new();
    for (n, (pipeline, traces)) in prepared.iter().enumerate() {
        let f = pipeline.features;
        let set = pipeline.sequences(traces, &RotationSpec::None, 0)?;
        for (part, traces) in parts {
            let refs = set.windows(window, Some(traces));
            let x = set.windows_array(&refs, window.len);
            save(format!("{part}_{}_windows.npy", f.name()), &|b| {
                x.write_npy(b)
            })?;
            if n == 0 {
                if set.has_truth() {
                    let y = set.targets_array(&refs);
                    save(format!("{part}_targets.npy"), &|b| y.write_npy(b))?;
                }
                let trace_of: Vec<&str> = refs.iter().map(|r| ids[r.trace].as_str()).collect();
                index.insert(part.into(), json!(trace_of));
            }
        }
    }
    rundir::write_json(
        &dir.join("index.json"),
        &json!({"window": window, "features": prepared.iter().map(|(p, _)| p.features.name()).collect::<Vec<_>>(),
                "targets": loaded.traces.iter().all(|t| t.has_truth()), "trace_of_window": index}),
    )?;
    Ok(())
}
