//! Results of a rotation sweep (the paper's experiment 2): the rows of `sweep.csv`, the error
//! curves over the rotation angle σ, the threshold angles where the raw (3D) input falls
//! behind the rotation-invariant (2D) one, and the Markdown summary.
//!
//! A row is one test error of one (scenario, features, model, σ, seed). Scenarios are the
//! paper's: `fix`, `test`, `test+train` (and `axes`, whose figures live in their own file).
//! Besides the networks (`s`, `xl`, `cnn`, ...) the model column holds the [`BASELINES`]:
//! k-NN fingerprinting (`knn`) and the mean-position guess (`guess`).
//!
//! Any program can compute the threshold angles of a sweep folder:
//!
//! ```
//! use magcore::sweep::{self, Row};
//! let dir = tempfile::tempdir()?;
//! let path = dir.path().join("sweep.csv");
//! let row = |features: &str, sigma: f64, mae_m: f64| Row {
//!     scenario: "test".into(), features: features.into(), model: "s".into(),
//!     sigma, seed: 0, mae_m, median_m: mae_m, p90_m: mae_m, n_windows: 100,
//! };
//! // The raw input starts better (1 m against 2 m) and is worse at 10° (3 m).
//! let rows = vec![row("raw", 0.0, 1.0), row("raw", 10.0, 3.0), row("inv", 0.0, 2.0), row("inv", 10.0, 2.0)];
//! sweep::write_rows(&path, &rows)?;
//!
//! let rows = sweep::read_rows(&path)?;
//! let t = sweep::thresholds(&rows);
//! assert_eq!(t[0].threshold_deg, Some(5.0)); // crossing interpolated between 0° and 10°
//! assert!(sweep::summary_markdown(&rows).contains("`test`, `s`: 5.0°"));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
use std::collections::BTreeMap;
use std::path::Path;

use serde::Serialize;

use crate::error::{Error, Result};

/// Model names of the baseline rows of sweep.csv: k-NN fingerprinting and the
/// mean-position guess.
pub const BASELINES: [&str; 2] = ["knn", "guess"];

/// The header line of sweep.csv.
pub const HEADER: &str = "scenario,features,model,sigma,seed,mae_m,median_m,p90_m,n_windows";

/// One row of sweep.csv: the test error of one (scenario, features, model, σ, seed).
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Rotation scenario: `fix`, `test` or `test+train`.
    pub scenario: String,
    /// Input features: `inv` or `raw`.
    pub features: String,
    /// Network (`s`, `xl`, `cnn`, ...) or baseline ([`BASELINES`]).
    pub model: String,
    /// Rotation angle σ in degrees.
    pub sigma: f64,
    /// Seed of the training and the test rotation.
    pub seed: u64,
    /// Mean Euclidean test error in metres.
    pub mae_m: f64,
    /// Median test error in metres.
    pub median_m: f64,
    /// 90th percentile of the test error in metres.
    pub p90_m: f64,
    /// Test windows scored.
    pub n_windows: usize,
}

impl Row {
    /// The identifying columns `scenario,features,model,sigma,seed`: a sweep measures each
    /// key once.
    pub fn key(&self) -> String {
        format!(
            "{},{},{},{},{}",
            self.scenario, self.features, self.model, self.sigma, self.seed
        )
    }

    /// The row as a line of sweep.csv (errors with 4 decimals, no newline).
    pub fn to_csv(&self) -> String {
        format!(
            "{},{:.4},{:.4},{:.4},{}",
            self.key(),
            self.mae_m,
            self.median_m,
            self.p90_m,
            self.n_windows
        )
    }

    /// Parses a line of sweep.csv; `None` when it does not have the nine columns of
    /// [`HEADER`] with numbers where numbers belong.
    pub fn parse(line: &str) -> Option<Row> {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 9 {
            return None;
        }
        Some(Row {
            scenario: f[0].into(),
            features: f[1].into(),
            model: f[2].into(),
            sigma: f[3].parse().ok()?,
            seed: f[4].parse().ok()?,
            mae_m: f[5].parse().ok()?,
            median_m: f[6].parse().ok()?,
            p90_m: f[7].parse().ok()?,
            n_windows: f[8].parse().ok()?,
        })
    }
}

/// Parses the text of a sweep.csv read from `path` (named in errors): the header, then one
/// row per line (blank lines are skipped).
pub fn parse_rows(text: &str, path: &Path) -> Result<Vec<Row>> {
    let mut lines = text.lines();
    match lines.next() {
        Some(h) if h.trim_end() == HEADER => {}
        other => return Err(Error::parse(path, 1, HEADER, other.unwrap_or(""))),
    }
    lines
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            Row::parse(l.trim_end()).ok_or_else(|| {
                Error::parse(
                    path,
                    i as u64 + 2,
                    "scenario,features,model,sigma,seed,mae_m,median_m,p90_m,n_windows with numbers from sigma on",
                    l,
                )
            })
        })
        .collect()
}

/// Reads the rows of a sweep.csv; errors name the file and the line.
pub fn read_rows(path: &Path) -> Result<Vec<Row>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    parse_rows(&text, path)
}

/// The text of a sweep.csv: [`HEADER`], then one line per row.
pub fn rows_csv(rows: &[Row]) -> String {
    let mut s = format!("{HEADER}\n");
    for r in rows {
        s.push_str(&r.to_csv());
        s.push('\n');
    }
    s
}

/// Writes the rows to `path` as sweep.csv, atomically ([`crate::durable::write_atomic`]).
pub fn write_rows(path: &Path, rows: &[Row]) -> Result<()> {
    crate::durable::write_atomic(path, rows_csv(rows).as_bytes())
}

/// Mean MAE over seeds of (scenario, features, model) as a function of σ, sorted by σ, at
/// the angles measured with every seed of the curve (a finer grid run with fewer seeds would
/// otherwise mix seed sets along the curve).
pub fn curve(rows: &[Row], scenario: &str, features: &str, model: &str) -> Vec<(f64, f64)> {
    let mut by: BTreeMap<u64, (f64, usize, f64)> = BTreeMap::new();
    for r in rows
        .iter()
        .filter(|r| r.scenario == scenario && r.features == features && r.model == model)
    {
        let e = by
            .entry((r.sigma * 1000.0).round() as u64)
            .or_insert((0.0, 0, r.sigma));
        e.0 += r.mae_m;
        e.1 += 1;
    }
    let full = by.values().map(|e| e.1).max().unwrap_or(0);
    by.values()
        .filter(|e| e.1 == full)
        .map(|(s, n, sigma)| (*sigma, s / *n as f64))
        .collect()
}

/// The value of the piecewise linear curve `c` (sorted by σ) at `s`, held constant beyond
/// its ends; NaN for an empty curve.
fn interpolate(c: &[(f64, f64)], s: f64) -> f64 {
    match c {
        [] => f64::NAN,
        [only] => only.1,
        _ => {
            if s <= c[0].0 {
                return c[0].1;
            }
            for w in c.windows(2) {
                if s <= w[1].0 {
                    let t = (s - w[0].0) / (w[1].0 - w[0].0).max(1e-12);
                    return w[0].1 + t * (w[1].1 - w[0].1);
                }
            }
            c[c.len() - 1].1
        }
    }
}

/// Where a curve first reaches another (linear between grid points).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crossing {
    /// The angle σ in degrees.
    pub sigma_deg: f64,
    /// The raw (3D) curve's error there, metres.
    pub raw_mae_m: f64,
    /// The invariant (2D) curve's error there, metres.
    pub inv_mae_m: f64,
}

/// The first σ where `raw` reaches `inv` (both sorted by σ), interpolated linearly between
/// grid points; the first angle of `raw` when it starts at or above `inv`.
pub fn crossing(raw: &[(f64, f64)], inv: &[(f64, f64)]) -> Option<Crossing> {
    let inv_at = |s: f64| -> f64 { interpolate(inv, s) };
    let at = |s: f64, raw_mae_m: f64| Crossing {
        sigma_deg: s,
        raw_mae_m,
        inv_mae_m: inv_at(s),
    };
    let first = raw.first()?;
    if first.1 >= inv_at(first.0) {
        return Some(at(first.0, first.1));
    }
    raw.windows(2).find_map(|w| {
        let (d0, d1) = (w[0].1 - inv_at(w[0].0), w[1].1 - inv_at(w[1].0));
        (d0 < 0.0 && d1 >= 0.0).then(|| {
            let s = w[0].0 + d0 / (d0 - d1) * (w[1].0 - w[0].0);
            at(s, interpolate(raw, s))
        })
    })
}

/// The threshold angle of one (scenario, model): where its raw curve crosses above its inv
/// curve. Serialized as an entry of threshold.json (keys in alphabetical order there).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Threshold {
    /// Rotation scenario.
    pub scenario: String,
    /// Network or baseline.
    pub model: String,
    /// The crossing of the seed-mean curves in degrees; `None` when raw stays better over
    /// the whole grid.
    pub threshold_deg: Option<f64>,
    /// The raw curve's error at the crossing, metres.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub raw_mae_m: Option<f64>,
    /// The inv curve's error at the crossing, metres.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub inv_mae_m: Option<f64>,
    /// The seeds of the rows, sorted.
    pub seeds: Vec<u64>,
    /// The crossing of each seed's own curves (`None` where it never crosses).
    pub per_seed_deg: Vec<Option<f64>>,
    /// Why there is no threshold, when there is none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

/// Where the raw curve crosses above the inv curve, per (scenario, model) with both curves,
/// in sorted order: for the mean over seeds, and per seed. The mean-position guess ignores
/// the features (its two curves are the same line) and gets none.
pub fn thresholds(rows: &[Row]) -> Vec<Threshold> {
    let mut keys: Vec<(String, String)> = rows
        .iter()
        .map(|r| (r.scenario.clone(), r.model.clone()))
        .collect();
    keys.sort();
    keys.dedup();
    let mut out = Vec::new();
    for (scenario, model) in keys.into_iter().filter(|(_, m)| m != "guess") {
        let raw = curve(rows, &scenario, "raw", &model);
        let inv = curve(rows, &scenario, "inv", &model);
        if raw.is_empty() || inv.is_empty() {
            continue;
        }
        let mut seeds: Vec<u64> = rows
            .iter()
            .filter(|r| r.scenario == scenario && r.model == model)
            .map(|r| r.seed)
            .collect();
        seeds.sort();
        seeds.dedup();
        let per_seed_deg = seeds
            .iter()
            .map(|&seed| {
                let one: Vec<Row> = rows.iter().filter(|r| r.seed == seed).cloned().collect();
                let r = curve(&one, &scenario, "raw", &model);
                let i = curve(&one, &scenario, "inv", &model);
                crossing(&r, &i).map(|c| c.sigma_deg)
            })
            .collect();
        let c = crossing(&raw, &inv);
        out.push(Threshold {
            threshold_deg: c.map(|c| c.sigma_deg),
            raw_mae_m: c.map(|c| c.raw_mae_m),
            inv_mae_m: c.map(|c| c.inv_mae_m),
            note: c.is_none().then(|| {
                "raw (3D) input stays better than inv (2D) over the whole grid".to_string()
            }),
            scenario,
            model,
            seeds,
            per_seed_deg,
        });
    }
    out
}

/// One cell of the summary table: the mean over seeds, with the range when there are
/// several.
fn summary_cell(v: &[f64]) -> String {
    match v.len() {
        0 => " - |".to_string(),
        1 => format!(" {:.2} |", v[0]),
        n => {
            let (lo, hi) = v
                .iter()
                .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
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
    let mut out = format!(
        "\n## `{model}` ({} seed(s))\n\n| scenario | features |",
        seeds.len()
    );
    for s in sigmas {
        out.push_str(&format!(" σ = {s}° |"));
    }
    out.push_str("\n|---|---|");
    out.push_str(&"---:|".repeat(sigmas.len()));
    out.push('\n');
    for scen in ["fix", "test", "test+train"] {
        for f in ["inv", "raw"] {
            let sel: Vec<&Row> = rows
                .iter()
                .filter(|r| r.model == model && r.scenario == scen && r.features == f)
                .collect();
            if sel.is_empty() {
                continue;
            }
            out.push_str(&format!("| {scen} | {f} |"));
            for &s in sigmas {
                let v: Vec<f64> = sel
                    .iter()
                    .filter(|r| r.sigma == s)
                    .map(|r| r.mae_m)
                    .collect();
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
    let per_seed = match t.per_seed_deg.len() {
        0 | 1 => String::new(),
        _ => format!(
            "; per seed: {}",
            t.per_seed_deg
                .iter()
                .map(|d| d.map_or("none".into(), |d| format!("{d:.1}°")))
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    format!(
        "- `{}`, `{}`: {deg}{there}{per_seed}\n",
        t.scenario, t.model
    )
}

/// summary.md of a sweep: per model (in order of first appearance), the mean test error over
/// seeds (range when several) by scenario, features and σ, then the [`thresholds`].
pub fn summary_markdown(rows: &[Row]) -> String {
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
        "# Sweep summary\n\nTest mean error (m): mean over seeds, (min-max) when there are several.\n",
    );
    for m in models {
        out.push_str(&summary_table(rows, m, &sigmas));
    }
    out.push_str("\n## Threshold angles (where the 3D curve crosses above the 2D one)\n\n");
    for t in thresholds(rows) {
        out.push_str(&threshold_line(&t));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(scen: &str, f: &str, sigma: f64, mae: f64) -> Row {
        Row {
            scenario: scen.into(),
            features: f.into(),
            model: "s".into(),
            sigma,
            seed: 0,
            mae_m: mae,
            median_m: mae,
            p90_m: mae,
            n_windows: 1,
        }
    }

    fn crossing_rows() -> Vec<Row> {
        vec![
            row("test", "raw", 0.0, 1.0),
            row("test", "raw", 10.0, 3.0),
            row("test", "inv", 0.0, 2.0),
            row("test", "inv", 10.0, 2.0),
        ]
    }

    #[test]
    fn threshold_is_interpolated_crossing() {
        let t = thresholds(&crossing_rows());
        let deg = t[0].threshold_deg.unwrap();
        assert!((deg - 5.0).abs() < 1e-9, "{deg}");
        assert_eq!(t[0].per_seed_deg, vec![Some(5.0)]);
    }

    #[test]
    fn threshold_json_keeps_its_keys_and_nulls() {
        let mut rows = crossing_rows();
        rows.extend([row("fix", "raw", 0.0, 1.0), row("fix", "inv", 0.0, 2.0)]);
        let v = serde_json::to_value(thresholds(&rows)).unwrap();
        assert_eq!(
            v.to_string(),
            r#"[{"model":"s","note":"raw (3D) input stays better than inv (2D) over the whole grid","per_seed_deg":[null],"scenario":"fix","seeds":[0],"threshold_deg":null},{"inv_mae_m":2.0,"model":"s","per_seed_deg":[5.0],"raw_mae_m":2.0,"scenario":"test","seeds":[0],"threshold_deg":5.0}]"#
        );
    }

    #[test]
    fn the_guess_gets_no_threshold() {
        let mut rows = crossing_rows();
        for r in &mut rows {
            r.model = "guess".into();
        }
        assert!(thresholds(&rows).is_empty());
    }

    #[test]
    fn summary_gives_seed_ranges_and_thresholds() {
        let mut rows = crossing_rows();
        // Seed 1 crosses earlier: raw 1 -> 5 m against inv 2 m.
        for (f, sigma, mae) in [
            ("raw", 0.0, 1.0),
            ("raw", 10.0, 5.0),
            ("inv", 0.0, 2.0),
            ("inv", 10.0, 2.0),
        ] {
            let mut r = row("test", f, sigma, mae);
            r.seed = 1;
            rows.push(r);
        }
        // An angle measured with one seed only stays out of the seed-mean curve.
        let mut fine = row("test", "raw", 5.0, 9.0);
        fine.seed = 1;
        assert_eq!(
            curve(&[rows.clone(), vec![fine]].concat(), "test", "raw", "s").len(),
            2
        );
        let md = summary_markdown(&rows);
        assert!(
            md.contains("| test | raw | 1.00 (1.00-1.00) | 4.00 (3.00-5.00) |"),
            "{md}"
        );
        assert!(
            md.contains("| test | inv | 2.00 (2.00-2.00) | 2.00 (2.00-2.00) |"),
            "{md}"
        );
        assert!(md.contains("`test`, `s`: 3.3°"), "{md}");
        assert!(md.contains("per seed: 5.0°, 2.5°"), "{md}");
    }

    #[test]
    fn rows_round_trip_through_csv() {
        let r = row("fix", "raw", 2.5, 1.25);
        let back = Row::parse(&r.to_csv()).unwrap();
        assert_eq!(back.key(), r.key());
        assert!((back.mae_m - 1.25).abs() < 1e-9);
        let rows = vec![r.clone(), row("test", "inv", 0.0, 3.0)];
        let back = parse_rows(&rows_csv(&rows), Path::new("sweep.csv")).unwrap();
        assert_eq!(rows_csv(&back), rows_csv(&rows));
    }

    #[test]
    fn bad_sweep_csv_names_file_and_line() {
        let p = Path::new("dir/sweep.csv");
        let text = format!(
            "{HEADER}\n{}\nfix,raw,s,x,0,1,1,1,9\n",
            row("fix", "raw", 0.0, 1.0).to_csv()
        );
        let err = parse_rows(&text, p).unwrap_err();
        assert!(matches!(err, Error::Parse { line: 3, .. }), "{err}");
        assert!(err.to_string().contains("dir/sweep.csv"), "{err}");
        let err = parse_rows("model,sigma\n", p).unwrap_err();
        assert!(matches!(err, Error::Parse { line: 1, .. }), "{err}");
        let err = read_rows(Path::new("/nonexistent/sweep.csv")).unwrap_err();
        assert!(matches!(err, Error::Io { .. }), "{err}");
    }
}
