//! `magcli pf --recording FILE`: the production use of the filter. The floor (map, walkable
//! area, PDR calibration) is learned from the data set's traces, which need ground truth;
//! the recording needs none. Its estimates are written, nothing is scored.
use std::path::Path;
use std::time::Instant;

use anyhow::Result;
use magcore::io::Format;
use magcore::positioning::particle::{EvalConfig, FilterOutput, Floor, TraceFeatures};
use magnet_model::Localizer;
use serde_json::json;

use super::{Track, draw_traces, trace_window_fixes, write_positions};
use crate::cli::PfArgs;
use crate::exit::usage;
use crate::{data, rundir};

/// Runs `magcli pf --recording FILE` on the floor of `loaded`, writing to `dir`.
pub fn run(
    a: &PfArgs,
    rec: &Path,
    loaded: data::Loaded,
    loc: Option<&Localizer>,
    cfg: &EvalConfig,
    dir: &Path,
) -> Result<()> {
    let recording = data::load_path("--recording", rec, None, Format::Auto)?;
    let mut ids = loaded.ids();
    let train: Vec<usize> = match &a.split {
        Some(s) => loaded.split(&s.parse()?, &ids, a.seed)?.train,
        None => (0..loaded.traces.len()).collect(),
    };
    if train.is_empty() {
        return Err(usage(format!(
            "{}: --split leaves no training trace for the floor",
            loaded.label
        )));
    }
    let n_map = loaded.traces.len();
    ids.extend(recording.ids());
    let mut traces = loaded.traces;
    traces.extend(recording.traces);
    let rec_idx: Vec<usize> = (n_map..traces.len()).collect();
    std::fs::create_dir_all(dir)?;
    rundir::write_record(
        dir,
        "pf",
        serde_json::to_value(cfg)?,
        a.seed,
        json!({"label": loaded.label, "dataset": loaded.dataset, "fingerprint": loaded.fingerprint,
               "map_traces": train.len(), "recording": rec.display().to_string(),
               "recording_fingerprint": recording.fingerprint, "recording_traces": rec_idx.len()}),
    )?;

    let started = Instant::now();
    let features = TraceFeatures::compute_all(&cfg.gravity, &traces)?;
    let floor = Floor::build(cfg, &traces, &features, &train)?;
    let mut outputs = Vec::with_capacity(rec_idx.len());
    for (k, &i) in rec_idx.iter().enumerate() {
        let fixes = loc
            .map(|l| trace_window_fixes(l, &traces[i], a))
            .transpose()?;
        outputs.push(floor.track(cfg, k, &traces[i], &features[i], fixes.as_deref())?);
    }
    let seconds = started.elapsed().as_secs_f64();

    let tracks: Vec<Track> = rec_idx
        .iter()
        .zip(&outputs)
        .map(|(&i, o)| Track {
            trace: i,
            output: o,
            title: format!("{}: the filter's track (not scored)", ids[i]),
        })
        .collect();
    write_positions(&dir.join("pf_positions.csv"), &traces, &ids, &tracks)?;
    let figures = draw_traces(a, dir, &traces, &rec_idx, &floor, &tracks)?;
    let samples: usize = outputs.iter().map(|o| o.online_m.len()).sum();
    let with_truth = rec_idx.iter().filter(|&&i| traces[i].has_truth()).count();
    let counts = [rec_idx.len(), with_truth, train.len(), samples];
    let mut m = metrics(a, rec, &outputs, counts, seconds);
    m["figures"] = json!(figures);
    m["out"] = json!(dir.display().to_string());
    rundir::write_json(&dir.join("pf_metrics.json"), &m)?;
    let summary = format!(
        "particle filter on {} ({} trace(s), {samples} samples, not scored) with the floor of {} \
         training traces of {} | {seconds:.0} s -> {}",
        rec.display(),
        rec_idx.len(),
        train.len(),
        loaded.label,
        dir.display()
    );
    rundir::log(dir, &summary);
    if a.json {
        println!("{}", serde_json::to_string(&m)?);
    } else {
        println!("{summary}");
    }
    Ok(())
}

/// pf_metrics.json of a recording: what ran and where the tracks end (nothing is scored).
/// `counts` are the recording's traces, those of them with ground truth, the floor's
/// training traces and the samples localized.
fn metrics(
    a: &PfArgs,
    rec: &Path,
    outputs: &[FilterOutput],
    [traces, with_truth, map_traces, samples]: [usize; 4],
    seconds: f64,
) -> serde_json::Value {
    json!({
        "scored": false,
        "recording": rec.display().to_string(),
        "recording_traces": traces,
        "samples": samples,
        "with_truth": with_truth,
        "final_online_m": outputs.iter().map(|o| o.online_m.last()).collect::<Vec<_>>(),
        "final_smoothed_m": outputs.iter().map(|o| o.smoothed_m.last()).collect::<Vec<_>>(),
        "final_spread_m": outputs.iter().map(|o| o.step_spread_m.last()).collect::<Vec<_>>(),
        "map_traces": map_traces,
        "particles": a.particles,
        "seed": a.seed,
        "filter": format!("{:?}", a.filter).to_lowercase(),
        "map": !a.no_map,
        "model": a.model.as_ref().map(|m| m.display().to_string()),
        "seconds": seconds,
    })
}
