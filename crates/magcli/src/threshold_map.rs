//! `magcli plot threshold-map`: the threshold angle of one (scenario, network) as a function
//! of a setting of the data (the hold's attitude spread, the field's roughness), one sweep
//! folder per level, read from the levels' `threshold.json`.
//!
//! The map file (TOML) names the levels; `x` is the level's measured value of the setting
//! (e.g. the trial-to-trial tilt spread `magcli synth` prints), `sweep` its sweep folder,
//! relative to the map file:
//!
//! ```toml
//! title = "3D_test threshold vs the hold's trial-to-trial spread"
//! x_label = "trial-to-trial tilt spread (degrees)"
//! scenario = "test"     # default
//! model = "s"           # default
//!
//! [[level]]
//! name = "steady"
//! x = 1.39
//! sweep = "sweeps/p1-sim-csl-paths-s"
//! ```
use std::path::{Path, PathBuf};

use anyhow::Result;
use magcore::sweep::Threshold;
use serde::Deserialize;

use crate::exit::usage;
use crate::plot::{self, Series};

/// The map file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct MapFile {
    title: String,
    x_label: String,
    #[serde(default = "default_scenario")]
    scenario: String,
    #[serde(default = "default_model")]
    model: String,
    level: Vec<Level>,
}

fn default_scenario() -> String {
    "test".into()
}

fn default_model() -> String {
    "s".into()
}

/// The part of a sweep's threshold.json the map reads.
#[derive(Deserialize)]
struct ThresholdFile {
    thresholds: Vec<Threshold>,
}

/// One level of the setting: its measured value and the sweep run on it.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Level {
    name: String,
    x: f64,
    sweep: PathBuf,
}

/// What one level's sweep says of the threshold, degrees.
#[derive(Debug, Clone, PartialEq)]
pub struct MapPoint {
    /// The level's name.
    pub name: String,
    /// The level's value of the setting.
    pub x: f64,
    /// The crossing of the seed-mean curves (`None`: raw better over the whole grid).
    pub threshold_deg: Option<f64>,
    /// Each seed's crossing (`None`: that seed's raw curve stays better over the grid).
    pub per_seed_deg: Vec<Option<f64>>,
    /// The bracket from the rows' 95 % intervals over all seeds (`None` ends are open).
    pub bracket_deg: [Option<f64>; 2],
    /// The largest σ of the sweep's grid (where a seed without crossing is drawn).
    pub grid_max_deg: f64,
}

impl MapPoint {
    /// The seed band: lowest and highest per-seed crossing, a seed without crossing counted
    /// at the grid's end.
    fn band(&self) -> Option<(f64, f64)> {
        let v: Vec<f64> = self
            .per_seed_deg
            .iter()
            .map(|s| s.unwrap_or(self.grid_max_deg))
            .collect();
        let lo = v.iter().copied().reduce(f64::min)?;
        let hi = v.iter().copied().reduce(f64::max)?;
        Some((lo, hi))
    }
}

/// Reads the map file and every level's threshold.json.
fn read_map(path: &Path) -> Result<(MapFile, Vec<MapPoint>)> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| usage(format!("--input {}: {e}", path.display())))?;
    let map: MapFile =
        toml::from_str(&text).map_err(|e| usage(format!("{}: {e}", path.display())))?;
    if map.level.is_empty() {
        return Err(usage(format!(
            "{}: expected at least one [[level]] table",
            path.display()
        )));
    }
    let base = path.parent().unwrap_or(Path::new("."));
    let points = map
        .level
        .iter()
        .map(|l| point(path, base, l, &map.scenario, &map.model))
        .collect::<Result<_>>()?;
    Ok((map, points))
}

/// The threshold entry of (`scenario`, `model`) in the level's sweep folder.
fn point(map: &Path, base: &Path, level: &Level, scenario: &str, model: &str) -> Result<MapPoint> {
    let dir = base.join(&level.sweep);
    let file = dir.join("threshold.json");
    let bad = |what: String| {
        usage(format!(
            "{} (level `{}`): {what}",
            map.display(),
            level.name
        ))
    };
    let text = std::fs::read_to_string(&file)
        .map_err(|e| bad(format!("{}: {e} (has its sweep run?)", file.display())))?;
    let parsed: ThresholdFile =
        serde_json::from_str(&text).map_err(|e| bad(format!("{}: {e}", file.display())))?;
    let entry = parsed
        .thresholds
        .into_iter()
        .find(|t| t.scenario.to_string() == scenario && t.model == model)
        .ok_or_else(|| {
            bad(format!(
                "{}: expected a threshold of scenario `{scenario}` and model `{model}`",
                file.display()
            ))
        })?;
    let rows = magcore::sweep::read_rows(&dir.join("sweep.csv"))?;
    let grid_max_deg = rows
        .iter()
        .filter(|r| r.scenario.to_string() == scenario && r.model == model)
        .map(|r| r.sigma)
        .reduce(f64::max)
        .ok_or_else(|| {
            bad(format!(
                "{}: no rows of scenario `{scenario}` and model `{model}`",
                dir.join("sweep.csv").display()
            ))
        })?;
    Ok(MapPoint {
        name: level.name.clone(),
        x: level.x,
        threshold_deg: entry.threshold_deg,
        per_seed_deg: entry.per_seed_deg,
        bracket_deg: entry.bracket_deg,
        grid_max_deg,
    })
}

/// Formats an angle, or `open` for a missing one.
fn angle(v: Option<f64>) -> String {
    v.map_or_else(|| "open".into(), |d| format!("{d:.1}°"))
}

/// The map as a Markdown table (one row per level).
fn table(map: &MapFile, points: &[MapPoint]) -> String {
    let mut s = format!(
        "| level | {} | threshold | per seed | seed range | bracket (95 % intervals) |\n\
         |---|---:|---:|---|---|---|\n",
        map.x_label
    );
    for p in points {
        let seeds: Vec<String> = p
            .per_seed_deg
            .iter()
            .map(|d| {
                d.map_or_else(
                    || format!("> {:.0}°", p.grid_max_deg),
                    |d| format!("{d:.1}°"),
                )
            })
            .collect();
        let range = p
            .band()
            .map_or_else(String::new, |(lo, hi)| format!("{lo:.1}-{hi:.1}°"));
        s.push_str(&format!(
            "| {} | {} | {} | {} | {range} | {} to {} |\n",
            p.name,
            p.x,
            angle(p.threshold_deg),
            seeds.join(", "),
            angle(p.bracket_deg[0]),
            angle(p.bracket_deg[1]),
        ));
    }
    s
}

/// Draws the map from `input` into `out` (.png or .svg) and prints its table on stdout.
pub fn run(input: &Path, out: &Path) -> Result<()> {
    let (map, mut points) = read_map(input)?;
    points.sort_by(|a, b| a.x.total_cmp(&b.x));
    let line: Vec<(f64, f64)> = points
        .iter()
        .map(|p| (p.x, p.threshold_deg.unwrap_or(p.grid_max_deg)))
        .collect();
    let band = points
        .iter()
        .filter_map(|p| p.band().map(|(lo, hi)| (p.x, lo, hi)))
        .collect();
    let series = Series {
        band,
        ..Series::new(
            format!(
                "{} {}: seed-mean crossing, band over seeds",
                map.scenario, map.model
            ),
            line,
        )
    };
    // Where every seed's 3D network is clearly worse (its interval above 2D's): the
    // bracket's upper end.
    let clearly_worse = Series {
        dashed: true,
        ..Series::new(
            "3D clearly worse from (95 % intervals, every seed)",
            points
                .iter()
                .filter_map(|p| p.bracket_deg[1].map(|d| (p.x, d)))
                .collect(),
        )
    };
    plot::line_chart(
        out,
        &map.title,
        &map.x_label,
        "threshold angle (degrees)",
        &[series, clearly_worse],
    )?;
    print!("{}", table(&map, &points));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sweep folder with a threshold.json and a two-σ sweep.csv.
    fn sweep(dir: &Path, per_seed: &str, threshold: &str) {
        std::fs::create_dir_all(dir).unwrap();
        std::fs::write(
            dir.join("threshold.json"),
            format!(
                r#"{{"thresholds": [
                  {{"scenario": "test", "model": "knn", "threshold_deg": 9.0, "seeds": [0], "per_seed_deg": [9.0],
                    "range_deg": [9.0, 9.0], "seeds_without_crossing": 0, "per_seed_bracket_deg": [[null, null]],
                    "bracket_deg": [null, null], "verdict": null}},
                  {{"scenario": "test", "model": "s", "threshold_deg": {threshold}, "seeds": [0], "per_seed_deg": {per_seed},
                    "range_deg": null, "seeds_without_crossing": 0, "per_seed_bracket_deg": [[1.0, 4.0]],
                    "bracket_deg": [1.0, 4.0], "verdict": null}}
                ]}}"#
            ),
        )
        .unwrap();
        std::fs::write(
            dir.join("sweep.csv"),
            "scenario,features,model,sigma,seed,mae_m,median_m,p90_m,n_windows,mae_lo,mae_hi,epochs\n\
             test,inv,s,0,0,1,1,2,10,0.9,1.1,5\ntest,inv,s,20,0,1,1,2,10,0.9,1.1,5\n\
             test,raw,s,0,0,0.5,1,2,10,0.4,0.6,5\ntest,raw,s,20,0,3,1,2,10,2.9,3.1,5\n\
             axes,raw,s,88,0,9,9,9,10,8.9,9.1,5\n",
        )
        .unwrap();
    }

    #[test]
    fn reads_the_levels_thresholds_and_counts_a_seed_without_crossing_at_the_grid_end() {
        let tmp = tempfile::tempdir().unwrap();
        sweep(&tmp.path().join("a"), "[2.0, 3.0, 4.0]", "3.0");
        sweep(&tmp.path().join("b"), "[0.5, null]", "0.8");
        let file = tmp.path().join("map.toml");
        std::fs::write(
            &file,
            "title = \"t\"\nx_label = \"spread (°)\"\n\
             [[level]]\nname = \"steady\"\nx = 1.4\nsweep = \"a\"\n\
             [[level]]\nname = \"loose\"\nx = 12.0\nsweep = \"b\"\n",
        )
        .unwrap();
        let (map, points) = read_map(&file).unwrap();
        assert_eq!(points[0].threshold_deg, Some(3.0));
        assert_eq!(points[0].band(), Some((2.0, 4.0)));
        assert_eq!(points[0].bracket_deg, [Some(1.0), Some(4.0)]);
        assert_eq!(points[1].per_seed_deg, vec![Some(0.5), None]);
        assert_eq!(points[1].band(), Some((0.5, 20.0)));
        let t = table(&map, &points);
        assert!(
            t.contains("| loose | 12 | 0.8° | 0.5°, > 20° | 0.5-20.0° | 1.0° to 4.0° |"),
            "{t}"
        );
        let png = tmp.path().join("map.png");
        run(&file, &png).unwrap();
        assert!(std::fs::metadata(&png).unwrap().len() > 1000);
    }

    #[test]
    fn a_missing_sweep_or_entry_names_the_map_and_the_level() {
        let tmp = tempfile::tempdir().unwrap();
        let file = tmp.path().join("map.toml");
        let head = "title = \"t\"\nx_label = \"x\"\nmodel = \"xl\"\n";
        std::fs::write(
            &file,
            format!("{head}[[level]]\nname = \"q\"\nx = 1\nsweep = \"none\"\n"),
        )
        .unwrap();
        let e = format!("{:#}", read_map(&file).unwrap_err());
        assert!(
            e.contains("map.toml (level `q`)") && e.contains("has its sweep run?"),
            "{e}"
        );
        sweep(&tmp.path().join("none"), "[1.0]", "1.0");
        let e = format!("{:#}", read_map(&file).unwrap_err());
        assert!(e.contains("scenario `test` and model `xl`"), "{e}");
        std::fs::write(&file, format!("{head}level = []\n")).unwrap();
        let e = format!("{:#}", read_map(&file).unwrap_err());
        assert!(e.contains("at least one [[level]]"), "{e}");
        std::fs::write(
            &file,
            format!("{head}[[level]]\nname = \"q\"\nx = \"one\"\nsweep = \"a\"\n"),
        )
        .unwrap();
        let e = format!("{:#}", read_map(&file).unwrap_err());
        assert!(e.contains("map.toml") && e.contains("line"), "{e}");
    }
}
