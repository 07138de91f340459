//! summary.md of a sweep: the error tables per model and the threshold list.
use super::curve::min_max;
use super::threshold::{PaperBuilding, Threshold, thresholds};
use super::{Row, Scenario};
use crate::features::FeatureSet;

/// One cell of the summary table: the mean over seeds, with the seed range `(min-max)` when
/// there are several, else the bootstrap interval `[lo-hi]` when the row has one.
fn summary_cell(rows: &[&Row]) -> String {
    let v: Vec<f64> = rows.iter().map(|r| r.mae_m).collect();
    match v.len() {
        0 => " - |".to_string(),
        1 => match (rows[0].mae_lo_m, rows[0].mae_hi_m) {
            (Some(lo), Some(hi)) => format!(" {:.2} [{lo:.2}-{hi:.2}] |", v[0]),
            _ => format!(" {:.2} |", v[0]),
        },
        n => {
            let (lo, hi) = min_max(&v);
            format!(
                " {:.2} ({lo:.2}-{hi:.2}) |",
                v.iter().sum::<f64>() / n as f64
            )
        }
    }
}

/// The table of one model: a row per (scenario, features), a column per σ.
fn summary_table(rows: &[Row], model: &str, sigmas: &[f64]) -> String {
    let mut seeds: Vec<u64> = rows
        .iter()
        .filter(|r| r.model == model)
        .map(|r| r.seed)
        .collect();
    seeds.sort();
    seeds.dedup();
    let epochs: Vec<f64> = rows
        .iter()
        .filter(|r| r.model == model)
        .filter_map(|r| r.epochs.map(|e| e as f64))
        .collect();
    let epochs = match min_max(&epochs) {
        (lo, _) if lo.is_infinite() => String::new(),
        (lo, hi) if lo == hi => format!(", {lo} epochs"),
        (lo, hi) => format!(", {lo}-{hi} epochs"),
    };
    let mut out = format!(
        "\n## `{model}` ({} seed(s){epochs})\n\n| scenario | features |",
        seeds.len()
    );
    for s in sigmas {
        out.push_str(&format!(" σ = {s}° |"));
    }
    out.push_str("\n|---|---|");
    out.push_str(&"---:|".repeat(sigmas.len()));
    out.push('\n');
    for scen in Scenario::CURVES {
        for f in [FeatureSet::Inv, FeatureSet::Raw] {
            let sel: Vec<&Row> = rows
                .iter()
                .filter(|r| r.model == model && r.scenario == scen && r.features == f)
                .collect();
            if sel.is_empty() {
                continue;
            }
            out.push_str(&format!("| {scen} | {f} |"));
            for &s in sigmas {
                let v: Vec<&Row> = sel.iter().copied().filter(|r| r.sigma == s).collect();
                out.push_str(&summary_cell(&v));
            }
            out.push('\n');
        }
    }
    out
}

/// One line of the summary's threshold list.
fn threshold_line(t: &Threshold) -> String {
    let deg = t
        .threshold_deg
        .map_or("none on the grid".into(), |d| format!("{d:.1}°"));
    let there = match (t.raw_mae_m, t.inv_mae_m) {
        (Some(r), Some(i)) => format!(" (3D {r:.2} m, 2D {i:.2} m there)"),
        _ => String::new(),
    };
    let range = match (t.range_deg, t.seeds_without_crossing) {
        (Some([lo, hi]), 0) => format!("; seed range {lo:.1}-{hi:.1}°"),
        (Some([lo, _]), k) => {
            format!("; seed range {lo:.1}° to beyond the grid ({k} seed(s) never cross)")
        }
        (None, _) => String::new(),
    };
    let per_seed = match t.per_seed_deg.len() {
        0 | 1 => String::new(),
        _ => format!(
            "{range}; per seed: {}",
            t.per_seed_deg
                .iter()
                .map(|d| d.map_or("none".into(), |d| format!("{d:.1}°")))
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let deg_or_open =
        |d: Option<f64>, open: &str| d.map_or(open.to_string(), |d| format!("{d:.1}°"));
    let bracket = format!(
        "; bracket from the 95 % intervals {} to {}",
        deg_or_open(t.bracket_deg[0], "the grid's start"),
        deg_or_open(t.bracket_deg[1], "beyond the grid")
    );
    let verdict = match (t.paper_deg, t.verdict) {
        (Some(p), Some(v)) => format!("; paper {p:.0}°: **{v}**"),
        _ => String::new(),
    };
    format!(
        "- `{}`, `{}`: {deg}{there}{per_seed}{bracket}{verdict}\n",
        t.scenario, t.model
    )
}

/// summary.md of a sweep: per model (in order of first appearance), the mean test error over
/// seeds (range when several) by scenario, features and σ, then the [`thresholds`] (with
/// verdicts for a `paper` building).
pub fn summary_markdown(rows: &[Row], paper: Option<PaperBuilding>) -> String {
    let mut models: Vec<&str> = Vec::new();
    for r in rows {
        if !models.contains(&r.model.as_str()) {
            models.push(&r.model);
        }
    }
    let mut sigmas: Vec<f64> = rows.iter().map(|r| r.sigma).collect();
    sigmas.sort_by(f64::total_cmp);
    sigmas.dedup();
    let mut out = String::from(
        "# Sweep summary\n\nTest mean error (m): mean over seeds, (min-max) over the seeds when there are several, \
         else [lo-hi] its 95 % bootstrap interval over test traces (every row's interval is in sweep.csv, \
         `mae_lo`, `mae_hi`). Each heading gives the epochs the networks trained.\n",
    );
    for m in models {
        out.push_str(&summary_table(rows, m, &sigmas));
    }
    out.push_str("\n## Threshold angles (where the 3D curve crosses above the 2D one)\n\n");
    for t in thresholds(rows, paper) {
        out.push_str(&threshold_line(&t));
    }
    out
}
