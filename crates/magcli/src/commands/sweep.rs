//! `magcli sweep`: the paper's rotation experiments over a grid of angles σ.
//!
//! Scenarios (paper, "Options for random rotation"):
//! - `axes`: a model trained without rotation, tested with the data rotated by 88° about x,
//!   y, z and all three (experiment 1; DIR/axes.csv).
//! - `fix`: training and test data rotated by the fixed angle σ about all three axes
//!   (`3D_fix`): one training per σ.
//! - `test`: random rotations N(0, σ) per axis every T = 1 s, test data only (`3D_test`):
//!   the unrotated model, evaluated per σ.
//! - `test+train`: the same random process on training (drawn once) and test data
//!   (`3D_test+train`): one training per σ.
//!
//! The `inv` input is trained once (no rotation) and evaluated under every scenario's test
//! rotation; that its rotated and unrotated features are equal is checked numerically.
//! Trained models are cached under DIR/models/<config hash>/ and finished rows of
//! DIR/sweep.csv are kept, so an interrupted sweep resumes where it stopped.
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use magcore::features::FeatureSet;
use magcore::pipeline::{Pipeline, Prepared};
use magcore::rotation::{Axis, RotationSpec};
use magnet_model::{Arch, Localizer};
use serde_json::json;
use sha2::{Digest, Sha256};

use crate::cli::SweepArgs;
use crate::commands::train::train_on;
use crate::evaluate;
use crate::exit::usage;
use crate::job::{self, TrainJob};
use crate::plot::{self, Series};
use crate::rundir;
use crate::settings::{ExperimentFile, list, parse};

/// One row of sweep.csv.
#[derive(Debug, Clone)]
struct Row {
    scenario: String,
    features: String,
    model: String,
    sigma: f64,
    seed: u64,
    mae_m: f64,
    median_m: f64,
    p90_m: f64,
    n_windows: usize,
}

const HEADER: &str = "scenario,features,model,sigma,seed,mae_m,median_m,p90_m,n_windows";

impl Row {
    fn key(&self) -> String {
        format!(
            "{},{},{},{},{}",
            self.scenario, self.features, self.model, self.sigma, self.seed
        )
    }
    fn csv(&self) -> String {
        format!(
            "{},{:.4},{:.4},{:.4},{}",
            self.key(),
            self.mae_m,
            self.median_m,
            self.p90_m,
            self.n_windows
        )
    }
    fn parse(line: &str) -> Option<Row> {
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

struct Ctx<'a> {
    base: TrainJob,
    loaded: crate::data::Loaded,
    prepared: BTreeMap<String, Vec<Prepared>>,
    split: magcore::split::Split,
    out: &'a Path,
}

impl Ctx<'_> {
    fn prepared(&mut self, f: FeatureSet) -> Result<&Vec<Prepared>> {
        if !self.prepared.contains_key(f.name()) {
            let p = Pipeline {
                features: f,
                ..self.base.pipeline
            };
            let v = job::prepare(&p, &self.loaded)?;
            self.prepared.insert(f.name().into(), v);
        }
        Ok(&self.prepared[f.name()])
    }

    /// A trained model for (features, arch, training rotation, seed), from the cache or new.
    fn model(
        &mut self,
        f: FeatureSet,
        arch: Arch,
        rot: RotationSpec,
        seed: u64,
    ) -> Result<Localizer> {
        let mut job = self.base.clone();
        job.pipeline.features = f;
        job.train.arch = arch;
        job.train.train_rotation = rot;
        job.train.seed = seed;
        let hash = {
            let text =
                serde_json::to_string(&(&job.pipeline, &job.train, &self.loaded.fingerprint))?;
            crate::data::hex(&Sha256::digest(text.as_bytes()))[..16].to_string()
        };
        let dir = self.out.join("models").join(format!(
            "{}-{}-{}-s{seed}-{hash}",
            f.name(),
            arch.name(),
            rot.to_string().replace(':', "_")
        ));
        if !dir.join("metrics.json").exists() {
            // A killed training resumes from its checkpoint.
            job.train.resume = dir.join(magnet_model::train::CHECKPOINT_DIR).exists();
            let prepared = self.prepared(f)?.clone();
            tracing::info!(dir = %dir.display(), "training");
            train_on(&job, &self.loaded, &prepared, &self.split, &dir, true)?;
        }
        Ok(Localizer::load(&dir)?)
    }

    fn evaluate(
        &mut self,
        loc: &Localizer,
        f: FeatureSet,
        rot: &RotationSpec,
        seed: u64,
    ) -> Result<evaluate::Evaluation> {
        let idx = self.split.test.clone();
        let p = self.prepared(f)?;
        let test: Vec<Prepared> = idx.iter().map(|&i| p[i].clone()).collect();
        evaluate::evaluate(loc, &test, rot, seed, self.base.test_stride)
    }
}

/// Runs `magcli sweep`.
pub fn run(a: &SweepArgs) -> Result<()> {
    let started = Instant::now();
    let file = ExperimentFile::load_opt(a.config.as_deref())?;
    let sigmas: Vec<f64> = list(&a.sigmas)
        .iter()
        .map(|s| parse::<f64>("--sigmas", s))
        .collect::<Result<_>>()?;
    if sigmas.iter().any(|s| !(s.is_finite() && *s >= 0.0)) {
        return Err(usage("--sigmas: angles must be numbers >= 0"));
    }
    let scenarios = list(&a.scenarios);
    for s in &scenarios {
        if !["fix", "test", "test+train", "axes"].contains(&s.as_str()) {
            return Err(usage(format!(
                "--scenarios: `{s}` is not one of: fix, test, test+train, axes"
            )));
        }
    }
    let models: Vec<Arch> = list(&a.models)
        .iter()
        .map(|m| parse::<Arch>("--models", m))
        .collect::<Result<_>>()?;
    let features: Vec<FeatureSet> = list(&a.features)
        .iter()
        .map(|f| parse::<FeatureSet>("--features", f))
        .collect::<Result<_>>()?;
    if a.seeds == 0 {
        return Err(usage("--seeds must be at least 1"));
    }
    let targs = crate::cli::TrainArgs {
        source: a.source.clone(),
        features: None,
        model: None,
        epochs: a.epochs.or(file.epochs),
        train_rotation: None,
        redraw_rotation: false,
        config: a.config.clone(),
        out: None,
        seed: None,
        resume: None,
        batch_size: None,
        lr: None,
        stride: None,
        decimate: None,
        json: false,
    };
    let base = TrainJob::resolve(&targs)?;
    let loaded = base.load()?;
    let ids: Vec<String> = loaded
        .traces
        .iter()
        .map(|t| magcore::pipeline::trace_id(&t.meta))
        .collect();
    let split = job::split(&base.split, &loaded, &ids, base.train.seed)?;
    std::fs::create_dir_all(&a.out)?;
    rundir::write_record(
        &a.out,
        "sweep",
        json!({"sigmas": sigmas, "scenarios": scenarios, "models": a.models, "features": a.features, "seeds": a.seeds, "job": base}),
        base.train.seed,
        json!({"label": loaded.label, "fingerprint": loaded.fingerprint, "traces": ids.len()}),
    )?;
    let mut ctx = Ctx {
        base,
        loaded,
        prepared: BTreeMap::new(),
        split,
        out: &a.out,
    };

    let csv_path = a.out.join("sweep.csv");
    let mut rows: Vec<Row> = std::fs::read_to_string(&csv_path)
        .map(|t| t.lines().skip(1).filter_map(Row::parse).collect())
        .unwrap_or_default();
    let save = |rows: &[Row]| -> Result<()> {
        let mut s = format!("{HEADER}\n");
        for r in rows {
            s.push_str(&r.csv());
            s.push('\n');
        }
        magcore::cache::write_atomic(&csv_path, s.as_bytes())
            .with_context(|| format!("writing {}", csv_path.display()))
    };
    let n_configs = scenarios.iter().filter(|s| *s != "axes").count()
        * sigmas.len()
        * models.len()
        * features.len()
        * a.seeds as usize;
    let pb = crate::progress::bar(n_configs as u64, "sweeping");
    let mut invariance_max_diff = 0f64;
    for seed in 0..a.seeds {
        for &arch in &models {
            for &f in &features {
                for scen in scenarios.iter().filter(|s| *s != "axes") {
                    for &sigma in &sigmas {
                        pb.inc(1);
                        let row_key = format!("{scen},{},{},{sigma},{seed}", f.name(), arch.name());
                        if rows.iter().any(|r| r.key() == row_key) {
                            continue;
                        }
                        let test_rot = match scen.as_str() {
                            "fix" => RotationSpec::Fixed {
                                axis: Axis::All,
                                deg: sigma,
                            },
                            _ => RotationSpec::Random {
                                sigma_deg: sigma,
                                period_s: 1.0,
                            },
                        };
                        // The invariant input needs one model; raw needs one per trained rotation.
                        let train_rot = match (f, scen.as_str()) {
                            (FeatureSet::Inv, _) | (_, "test") => RotationSpec::None,
                            _ if sigma == 0.0 => RotationSpec::None,
                            _ => test_rot,
                        };
                        let loc = ctx.model(f, arch, train_rot, seed)?;
                        let ev = ctx.evaluate(&loc, f, &test_rot, 1000 + seed)?;
                        if f == FeatureSet::Inv && sigma > 0.0 {
                            let ev0 = ctx.evaluate(&loc, f, &RotationSpec::None, 1000 + seed)?;
                            for (a, b) in ev.set.features.iter().zip(&ev0.set.features) {
                                for (x, y) in a.data.iter().zip(&b.data) {
                                    invariance_max_diff =
                                        invariance_max_diff.max((x - y).abs() as f64);
                                }
                            }
                        }
                        rows.push(Row {
                            scenario: scen.clone(),
                            features: f.name().into(),
                            model: arch.name().into(),
                            sigma,
                            seed,
                            mae_m: ev.stats.mae_m,
                            median_m: ev.stats.median_m,
                            p90_m: ev.stats.p90_m,
                            n_windows: ev.stats.n,
                        });
                        save(&rows)?;
                    }
                }
            }
        }
    }
    pb.finish_and_clear();

    if scenarios.iter().any(|s| s == "axes") {
        let mut s = String::from("model,features,axis,deg,seed,mae_m,median_m,p90_m,n_windows\n");
        for seed in 0..a.seeds {
            for &arch in &models {
                for &f in &features {
                    let loc = ctx.model(f, arch, RotationSpec::None, seed)?;
                    for axis in [Axis::X, Axis::Y, Axis::Z, Axis::All] {
                        let ev =
                            ctx.evaluate(&loc, f, &RotationSpec::Fixed { axis, deg: 88.0 }, seed)?;
                        s.push_str(&format!(
                            "{},{},{},88,{seed},{:.4},{:.4},{:.4},{}\n",
                            arch.name(),
                            f.name(),
                            RotationSpec::Fixed { axis, deg: 88.0 }
                                .to_string()
                                .split(':')
                                .nth(1)
                                .unwrap_or("?"),
                            ev.stats.mae_m,
                            ev.stats.median_m,
                            ev.stats.p90_m,
                            ev.stats.n
                        ));
                    }
                }
            }
        }
        magcore::cache::write_atomic(&a.out.join("axes.csv"), s.as_bytes())?;
    }

    let thresholds = thresholds(&rows);
    rundir::write_json(
        &a.out.join("threshold.json"),
        &json!({"thresholds": thresholds, "inv_rotation_max_feature_diff": invariance_max_diff,
                "sweep_seconds": started.elapsed().as_secs_f64()}),
    )?;
    for scen in scenarios.iter().filter(|s| *s != "axes") {
        plot_scenario(&rows, scen, &a.out)?;
    }
    println!(
        "{} rows -> {} ({:.0} s); inv features under rotation differ by at most {:.2e}",
        rows.len(),
        csv_path.display(),
        started.elapsed().as_secs_f64(),
        invariance_max_diff
    );
    for t in &thresholds {
        println!("{t}");
    }
    Ok(())
}

/// Mean MAE over seeds of (scenario, features, model) as a function of σ.
fn curve(rows: &[Row], scen: &str, f: &str, m: &str) -> Vec<(f64, f64)> {
    let mut by: BTreeMap<u64, (f64, usize, f64)> = BTreeMap::new();
    for r in rows
        .iter()
        .filter(|r| r.scenario == scen && r.features == f && r.model == m)
    {
        let e = by
            .entry((r.sigma * 1000.0).round() as u64)
            .or_insert((0.0, 0, r.sigma));
        e.0 += r.mae_m;
        e.1 += 1;
    }
    by.values()
        .map(|(s, n, sigma)| (*sigma, s / *n as f64))
        .collect()
}

/// Where the raw curve crosses above the inv curve, per (scenario, model), interpolated.
fn thresholds(rows: &[Row]) -> Vec<serde_json::Value> {
    let mut keys: Vec<(String, String)> = rows
        .iter()
        .map(|r| (r.scenario.clone(), r.model.clone()))
        .collect();
    keys.sort();
    keys.dedup();
    let mut out = Vec::new();
    for (scen, m) in keys {
        let raw = curve(rows, &scen, "raw", &m);
        let inv = curve(rows, &scen, "inv", &m);
        if raw.is_empty() || inv.is_empty() {
            continue;
        }
        let inv_at = |s: f64| -> f64 { interp(&inv, s) };
        let mut cross = None;
        if raw[0].1 >= inv_at(raw[0].0) {
            cross = Some((raw[0].0, raw[0].1, inv_at(raw[0].0)));
        } else {
            for w in raw.windows(2) {
                let (d0, d1) = (w[0].1 - inv_at(w[0].0), w[1].1 - inv_at(w[1].0));
                if d0 < 0.0 && d1 >= 0.0 {
                    let t = d0 / (d0 - d1);
                    let s = w[0].0 + t * (w[1].0 - w[0].0);
                    cross = Some((s, interp(&raw, s), inv_at(s)));
                    break;
                }
            }
        }
        out.push(match cross {
            Some((s, r, i)) => json!({"scenario": scen, "model": m, "threshold_deg": s, "raw_mae_m": r, "inv_mae_m": i}),
            None => json!({"scenario": scen, "model": m, "threshold_deg": null,
                           "note": "raw (3D) input stays better than inv (2D) over the whole grid"}),
        });
    }
    out
}

fn interp(c: &[(f64, f64)], s: f64) -> f64 {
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

fn plot_scenario(rows: &[Row], scen: &str, out: &Path) -> Result<()> {
    let mut series = Vec::new();
    let mut keys: Vec<(String, String)> = rows
        .iter()
        .filter(|r| r.scenario == scen)
        .map(|r| (r.features.clone(), r.model.clone()))
        .collect();
    keys.sort();
    keys.dedup();
    for (f, m) in keys {
        let label = format!(
            "{} MagNet{}",
            if f == "raw" { "3D raw" } else { "2D inv" },
            m.to_uppercase()
        );
        series.push(Series {
            label,
            points: curve(rows, scen, &f, &m),
        });
    }
    if series.is_empty() {
        return Ok(());
    }
    let name = scen.replace('+', "_");
    let title = format!("rotation scenario `{scen}`: test error vs σ");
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

    #[test]
    fn threshold_is_interpolated_crossing() {
        let rows = vec![
            row("test", "raw", 0.0, 1.0),
            row("test", "raw", 10.0, 3.0),
            row("test", "inv", 0.0, 2.0),
            row("test", "inv", 10.0, 2.0),
        ];
        let t = thresholds(&rows);
        let deg = t[0]["threshold_deg"].as_f64().unwrap();
        assert!((deg - 5.0).abs() < 1e-9, "{deg}");
    }

    #[test]
    fn rows_round_trip_through_csv() {
        let r = row("fix", "raw", 2.5, 1.25);
        let back = Row::parse(&r.csv()).unwrap();
        assert_eq!(back.key(), r.key());
        assert!((back.mae_m - 1.25).abs() < 1e-9);
    }
}
