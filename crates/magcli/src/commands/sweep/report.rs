//! What a sweep writes beside sweep.csv: axes.csv (experiment 1), threshold.json, the plots
//! and summary.md.
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Result;
use magcore::FeatureSet;
use magcore::sweep::{self as results, PaperBuilding, Row, Scenario};
use serde_json::json;

use crate::plot::{self, Series};
use crate::rundir;

/// Header of DIR/axes.csv.
pub(super) const AXES_HEADER: &str = "model,features,axis,deg,seed,mae_m,median_m,p90_m,n_windows";

/// Writes DIR/axes.csv: the `fresh` lines of this run, and the lines of networks it did not
/// evaluate (other models or seeds) kept from the file.
pub(super) fn write_axes(out: &Path, fresh: &[String]) -> Result<()> {
    let axes_path = out.join("axes.csv");
    let mut s = format!("{AXES_HEADER}\n");
    for l in std::fs::read_to_string(&axes_path)
        .unwrap_or_default()
        .lines()
        .skip(1)
        .filter(|l| !l.is_empty() && !axes_row_redone(l, fresh))
    {
        s.push_str(l);
        s.push('\n');
    }
    for l in fresh {
        s.push_str(l);
        s.push('\n');
    }
    magcore::durable::write_atomic(&axes_path, s.as_bytes())?;
    Ok(())
}

/// Writes threshold.json (adding to the figures of earlier runs into the folder), the plots
/// and summary.md, and prints the thresholds.
pub(super) fn write_results(
    rows: &[Row],
    invariance_max_diff: Option<f64>,
    started: Instant,
    label: &str,
    out: &Path,
) -> Result<()> {
    // A sweep run in pieces keeps the figures of the earlier pieces.
    let previous: serde_json::Value = std::fs::read_to_string(out.join("threshold.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_default();
    let before = previous["inv_rotation_max_feature_diff"].as_f64();
    let max_diff = match invariance_max_diff {
        Some(d) => Some(before.map_or(d, |p| p.max(d))),
        None => before,
    };
    let seconds = started.elapsed().as_secs_f64();
    let total = previous["total_sweep_seconds"].as_f64().unwrap_or(0.0) + seconds;
    let paper = PaperBuilding::of(label);
    let thresholds = results::thresholds(rows, paper);
    rundir::write_json(
        &out.join("threshold.json"),
        &json!({"thresholds": thresholds, "inv_rotation_max_feature_diff": max_diff,
                "sweep_seconds": seconds, "total_sweep_seconds": total}),
    )?;
    let mut present: Vec<Scenario> = rows.iter().map(|r| r.scenario).collect();
    present.sort();
    present.dedup();
    for scen in present {
        plot_scenario(rows, scen, label, out)?;
    }
    magcore::durable::write_atomic(
        &out.join("summary.md"),
        results::summary_markdown(rows, paper).as_bytes(),
    )?;
    println!(
        "{} rows -> {} ({seconds:.0} s, {total:.0} s over all runs into this folder); inv features under rotation differ by at most {}",
        rows.len(),
        out.join("sweep.csv").display(),
        max_diff.map_or("- (not checked)".into(), |d| format!("{d:.2e}"))
    );
    for t in &thresholds {
        println!("{}", serde_json::to_value(t)?);
    }
    Ok(())
}

/// Whether a line of axes.csv belongs to a network (model, features, seed) of which this run
/// has `fresh` lines.
pub(super) fn axes_row_redone(line: &str, fresh: &[String]) -> bool {
    let id = |l: &str| {
        let f: Vec<&str> = l.split(',').collect();
        (f.len() == 9).then(|| (f[0].to_string(), f[1].to_string(), f[4].to_string()))
    };
    id(line).is_some_and(|i| fresh.iter().any(|l| id(l).as_ref() == Some(&i)))
}

/// The figure of one scenario: one curve per (network, input) with its seed band.
pub(super) fn plot_scenario(rows: &[Row], scen: Scenario, label: &str, out: &Path) -> Result<()> {
    let mut series = Vec::new();
    let mut keys: Vec<(FeatureSet, String)> = Vec::new();
    for r in rows.iter().filter(|r| r.scenario == scen) {
        if !keys.contains(&(r.features, r.model.clone())) {
            keys.push((r.features, r.model.clone()));
        }
    }
    // One colour per network, 3D solid and 2D dashed, networks in a fixed order.
    const ORDER: [&str; 5] = ["s", "xl", "cnn", "knn", "guess"];
    let rank = |m: &str| ORDER.iter().position(|o| *o == m).unwrap_or(ORDER.len());
    keys.sort_by_key(|(f, m)| (rank(m), m.clone(), *f != FeatureSet::Raw));
    for (f, m) in keys {
        let net = match m.as_str() {
            "guess" if f == FeatureSet::Raw => continue,
            "guess" => "mean-position guess".to_string(),
            "knn" => "k-NN".to_string(),
            "cnn" => "CNN".to_string(),
            _ => format!("MagNet{}", m.to_uppercase()),
        };
        let label = match m.as_str() {
            "guess" => net,
            _ if f == FeatureSet::Raw => format!("{net} 3D raw"),
            _ => format!("{net} 2D inv"),
        };
        series.push(Series {
            label,
            points: results::curve(rows, scen, f, &m),
            color: Some([0, 3, 2, 4, 7, 5][rank(&m)]),
            dashed: f != FeatureSet::Raw && m != "guess",
            // The seed range (min-max over seeds) around the seed mean.
            band: results::curve_band(rows, scen, f, &m),
        });
    }
    if series.is_empty() {
        return Ok(());
    }
    let name = scen.name().replace('+', "_");
    let title = format!("{label}, rotation scenario `{scen}`: test error vs σ (band: seed range)");
    for ext in ["png", "svg"] {
        let p: PathBuf = out.join(format!("sweep_{name}.{ext}"));
        plot::line_chart(
            &p,
            &title,
            "σ (degrees)",
            "mean Euclidean error (m)",
            &series,
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes_rows_of_other_networks_are_kept() {
        let fresh = ["s,raw,all,88,0,2,2,2,9".to_string()];
        assert!(axes_row_redone("s,raw,x,88,0,1,1,1,9", &fresh));
        assert!(!axes_row_redone("s,raw,x,88,1,1,1,1,9", &fresh));
        assert!(!axes_row_redone("xl,raw,x,88,0,1,1,1,9", &fresh));
        assert!(!axes_row_redone("s,inv,x,88,0,1,1,1,9", &fresh));
    }
}
