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
//! Beside the first network, every (scenario, features, σ) also gets the baselines: k-NN
//! fingerprinting fitted on the training traces under the scenario's training rotation
//! (`model` = `knn`) and the mean-position guess (`guess`).
//!
//! The networks a sweep needs are trained first, `--jobs` at a time (each worker in its own
//! rayon pool), then every row is evaluated. Trained models are cached under
//! DIR/models/<config hash>/ and finished rows of DIR/sweep.csv are kept, so an
//! interrupted sweep resumes where it stopped; a training cut by Ctrl-C resumes from its
//! checkpoint and is never taken for a finished model.
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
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

/// A network the sweep needs.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Need {
    features: FeatureSet,
    arch: Arch,
    rot: RotationSpec,
    seed: u64,
}

/// Whether a cached network finished training (an interrupted one has a checkpoint left).
fn finished(dir: &Path) -> bool {
    std::fs::read_to_string(dir.join("metrics.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .is_some_and(|m| m["interrupted"].as_bool() != Some(true))
}

/// Baseline rows of sweep.csv use these in the `model` column.
const BASELINES: [&str; 2] = ["knn", "guess"];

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
    /// The network loaded last (consecutive rows mostly use the same one).
    last: Option<(PathBuf, Localizer)>,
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

    /// The job and cache folder of the network (features, arch, training rotation, seed).
    fn model_job(&self, n: &Need) -> Result<(TrainJob, PathBuf)> {
        let mut job = self.base.clone();
        job.pipeline.features = n.features;
        job.train.arch = n.arch;
        job.train.train_rotation = n.rot;
        job.train.seed = n.seed;
        let hash = {
            let text =
                serde_json::to_string(&(&job.pipeline, &job.train, &self.loaded.fingerprint))?;
            crate::data::hex(&Sha256::digest(text.as_bytes()))[..16].to_string()
        };
        let dir = self.out.join("models").join(format!(
            "{}-{}-{}-s{}-{hash}",
            n.features.name(),
            n.arch.name(),
            n.rot.to_string().replace(':', "_"),
            n.seed
        ));
        // A killed or interrupted training resumes from its checkpoint.
        job.train.resume = dir.join(magnet_model::train::CHECKPOINT_DIR).exists();
        Ok((job, dir))
    }

    /// Trains every network of `needs` that is not in the cache, `jobs` at a time.
    fn train_missing(&mut self, needs: &[Need], jobs: usize) -> Result<()> {
        let mut todo = Vec::new();
        for n in needs {
            let (job, dir) = self.model_job(n)?;
            if !finished(&dir)
                && !todo
                    .iter()
                    .any(|(_, d, _): &(TrainJob, PathBuf, _)| *d == dir)
            {
                self.prepared(n.features)?;
                todo.push((job, dir, n.features));
            }
        }
        if todo.is_empty() {
            return Ok(());
        }
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let jobs = if jobs == 0 { cores } else { jobs }.clamp(1, todo.len());
        let threads = (cores / jobs).max(1);
        tracing::info!(trainings = todo.len(), jobs, threads, "training");
        let pb = crate::progress::bar(todo.len() as u64, "training");
        let next = AtomicUsize::new(0);
        let failed = AtomicBool::new(false);
        let this = &*self;
        let work = || -> Result<()> {
            loop {
                let i = next.fetch_add(1, Ordering::SeqCst);
                if i >= todo.len() || failed.load(Ordering::SeqCst) {
                    return Ok(());
                }
                let (job, dir, f) = &todo[i];
                tracing::info!(dir = %dir.display(), "training");
                let res = train_on(
                    job,
                    &this.loaded,
                    &this.prepared[f.name()],
                    &this.split,
                    dir,
                    true,
                )
                .and_then(|m| {
                    if m["interrupted"].as_bool() == Some(true) {
                        Err(usage(format!(
                            "interrupted while training {}; run the same sweep again to resume",
                            dir.display()
                        )))
                    } else {
                        Ok(())
                    }
                });
                pb.inc(1);
                if res.is_err() {
                    failed.store(true, Ordering::SeqCst);
                    return res;
                }
            }
        };
        if jobs == 1 {
            work()?;
        } else {
            // Each worker gets its own rayon pool, so burn's kernels inside it use `threads`.
            std::thread::scope(|s| -> Result<()> {
                let handles: Vec<_> = (0..jobs)
                    .map(|_| {
                        s.spawn(|| -> Result<()> {
                            let pool = rayon::ThreadPoolBuilder::new()
                                .num_threads(threads)
                                .build()
                                .context("building a thread pool")?;
                            pool.install(work)
                        })
                    })
                    .collect();
                let mut first = Ok(());
                for h in handles {
                    let r = h
                        .join()
                        .unwrap_or_else(|_| Err(anyhow::anyhow!("a training thread panicked")));
                    if first.is_ok() {
                        first = r;
                    }
                }
                first
            })?;
        }
        pb.finish_and_clear();
        Ok(())
    }

    /// A trained network, from the cache or trained now.
    fn model(&mut self, n: Need) -> Result<Localizer> {
        self.train_missing(&[n], 1)?;
        let dir = self.model_job(&n)?.1;
        match &self.last {
            Some((d, loc)) if *d == dir => Ok(loc.clone()),
            _ => {
                let loc = Localizer::load(&dir)?;
                self.last = Some((dir, loc.clone()));
                Ok(loc)
            }
        }
    }

    /// The prepared traces `idx` (of the split) with features `f`.
    fn traces(&mut self, f: FeatureSet, idx: &[usize]) -> Result<Vec<Prepared>> {
        let p = self.prepared(f)?;
        Ok(idx.iter().map(|&i| p[i].clone()).collect())
    }

    /// The mean-position guess and k-NN on the test windows of `ev`, k-NN fitted on the
    /// training traces under the training rotation of the scenario.
    fn baselines(
        &mut self,
        f: FeatureSet,
        train_rot: &RotationSpec,
        seed: u64,
        ev: &evaluate::Evaluation,
    ) -> Result<evaluate::Baselines> {
        let pipeline = Pipeline {
            features: f,
            ..self.base.pipeline
        };
        let train = self.traces(f, &self.split.train.clone())?;
        let set = pipeline.sequences(&train, train_rot, seed)?;
        evaluate::baselines(&set, self.base.train.window, ev)
    }

    fn evaluate(
        &mut self,
        loc: &Localizer,
        f: FeatureSet,
        rot: &RotationSpec,
        seed: u64,
    ) -> Result<evaluate::Evaluation> {
        let test = self.traces(f, &self.split.test.clone())?;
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
        last: None,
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
        magcore::durable::write_atomic(&csv_path, s.as_bytes())
            .with_context(|| format!("writing {}", csv_path.display()))
    };
    // What is still to measure: model rows, and baseline rows (beside the first network).
    struct Todo {
        scen: String,
        f: FeatureSet,
        sigma: f64,
        need: Need,
        test_rot: RotationSpec,
        model_row: bool,
        baseline_rows: bool,
    }
    let has = |rows: &[Row], key: &str| rows.iter().any(|r| r.key() == key);
    let mut todo = Vec::new();
    for seed in 0..a.seeds {
        for (k, &arch) in models.iter().enumerate() {
            for &f in &features {
                for scen in scenarios.iter().filter(|s| *s != "axes") {
                    for &sigma in &sigmas {
                        let key = |m: &str| format!("{scen},{},{m},{sigma},{seed}", f.name());
                        let model_row = !has(&rows, &key(arch.name()));
                        let baseline_rows =
                            k == 0 && BASELINES.iter().any(|b| !has(&rows, &key(b)));
                        if !model_row && !baseline_rows {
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
                        let rot = match (f, scen.as_str()) {
                            (FeatureSet::Inv, _) | (_, "test") => RotationSpec::None,
                            _ if sigma == 0.0 => RotationSpec::None,
                            _ => test_rot,
                        };
                        todo.push(Todo {
                            scen: scen.clone(),
                            f,
                            sigma,
                            need: Need {
                                features: f,
                                arch,
                                rot,
                                seed,
                            },
                            test_rot,
                            model_row,
                            baseline_rows,
                        });
                    }
                }
            }
        }
    }
    let mut needs: Vec<Need> = todo.iter().map(|t| t.need).collect();
    if scenarios.iter().any(|s| s == "axes") {
        for seed in 0..a.seeds {
            for &arch in &models {
                for &features in &features {
                    needs.push(Need {
                        features,
                        arch,
                        rot: RotationSpec::None,
                        seed,
                    });
                }
            }
        }
    }
    ctx.train_missing(&needs, a.jobs)?;

    let pb = crate::progress::bar(todo.len() as u64, "evaluating");
    let mut invariance_max_diff = 0f64;
    for t in &todo {
        pb.inc(1);
        let (f, seed) = (t.f, t.need.seed);
        let loc = ctx.model(t.need)?;
        let ev = ctx.evaluate(&loc, f, &t.test_rot, 1000 + seed)?;
        if f == FeatureSet::Inv && t.sigma > 0.0 {
            // Only the features are compared: no second pass of the network.
            let test = ctx.traces(f, &ctx.split.test.clone())?;
            let plain = loc
                .pipeline()
                .sequences(&test, &RotationSpec::None, 1000 + seed)?;
            for (a, b) in ev.set.features.iter().zip(&plain.features) {
                for (x, y) in a.data.iter().zip(&b.data) {
                    invariance_max_diff = invariance_max_diff.max((x - y).abs() as f64);
                }
            }
        }
        let row = |model: &str, stats: &magcore::metrics::ErrorStats| Row {
            scenario: t.scen.clone(),
            features: f.name().into(),
            model: model.into(),
            sigma: t.sigma,
            seed,
            mae_m: stats.mae_m,
            median_m: stats.median_m,
            p90_m: stats.p90_m,
            n_windows: stats.n,
        };
        if t.model_row {
            rows.push(row(t.need.arch.name(), &ev.stats));
        }
        if t.baseline_rows {
            let base = ctx.baselines(f, &t.need.rot, seed, &ev)?;
            for (name, stats) in BASELINES
                .iter()
                .zip([base.knn.as_ref(), Some(&base.mean_guess)])
            {
                let r = match stats {
                    Some(st) => row(name, st),
                    None => continue,
                };
                if !has(&rows, &r.key()) {
                    rows.push(r);
                }
            }
        }
        save(&rows)?;
    }
    pb.finish_and_clear();

    if scenarios.iter().any(|s| s == "axes") {
        const AXES_HEADER: &str = "model,features,axis,deg,seed,mae_m,median_m,p90_m,n_windows";
        let axes_path = a.out.join("axes.csv");
        // Rows of networks this run does not evaluate (other models or seeds) are kept.
        let mut s = format!("{AXES_HEADER}\n");
        for l in std::fs::read_to_string(&axes_path)
            .unwrap_or_default()
            .lines()
            .skip(1)
            .filter(|l| !l.is_empty() && !axes_row_redone(l, &models, &features, a.seeds))
        {
            s.push_str(l);
            s.push('\n');
        }
        for seed in 0..a.seeds {
            for &arch in &models {
                for &features in &features {
                    let loc = ctx.model(Need {
                        features,
                        arch,
                        rot: RotationSpec::None,
                        seed,
                    })?;
                    for axis in [Axis::X, Axis::Y, Axis::Z, Axis::All] {
                        let rot = RotationSpec::Fixed { axis, deg: 88.0 };
                        let ev = ctx.evaluate(&loc, features, &rot, seed)?;
                        s.push_str(&format!(
                            "{},{},{},88,{seed},{:.4},{:.4},{:.4},{}\n",
                            arch.name(),
                            features.name(),
                            rot.to_string().split(':').nth(1).unwrap_or("?"),
                            ev.stats.mae_m,
                            ev.stats.median_m,
                            ev.stats.p90_m,
                            ev.stats.n
                        ));
                    }
                }
            }
        }
        magcore::durable::write_atomic(&axes_path, s.as_bytes())?;
    }

    // A sweep run in pieces keeps the figures of the earlier pieces.
    let previous: serde_json::Value = std::fs::read_to_string(a.out.join("threshold.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_default();
    let checked = todo.iter().any(|t| t.f == FeatureSet::Inv && t.sigma > 0.0);
    let before = previous["inv_rotation_max_feature_diff"].as_f64();
    let max_diff = match checked {
        true => Some(before.map_or(invariance_max_diff, |p| p.max(invariance_max_diff))),
        false => before,
    };
    let seconds = started.elapsed().as_secs_f64();
    let total = previous["total_sweep_seconds"].as_f64().unwrap_or(0.0) + seconds;
    let thresholds = thresholds(&rows);
    rundir::write_json(
        &a.out.join("threshold.json"),
        &json!({"thresholds": thresholds, "inv_rotation_max_feature_diff": max_diff,
                "sweep_seconds": seconds, "total_sweep_seconds": total}),
    )?;
    let mut present: Vec<String> = rows.iter().map(|r| r.scenario.clone()).collect();
    present.sort();
    present.dedup();
    for scen in &present {
        plot_scenario(&rows, scen, &ctx.loaded.label, &a.out)?;
    }
    magcore::durable::write_atomic(
        &a.out.join("summary.md"),
        summary(&rows, &thresholds).as_bytes(),
    )?;
    println!(
        "{} rows -> {} ({seconds:.0} s, {total:.0} s over all runs into this folder); inv features under rotation differ by at most {}",
        rows.len(),
        csv_path.display(),
        max_diff.map_or("- (not checked)".into(), |d| format!("{d:.2e}"))
    );
    for t in &thresholds {
        println!("{t}");
    }
    Ok(())
}

/// Whether a line of axes.csv belongs to a network this run evaluates again.
fn axes_row_redone(line: &str, models: &[Arch], features: &[FeatureSet], seeds: u64) -> bool {
    let f: Vec<&str> = line.split(',').collect();
    f.len() == 9
        && models.iter().any(|m| m.name() == f[0])
        && features.iter().any(|x| x.name() == f[1])
        && f[4].parse::<u64>().is_ok_and(|seed| seed < seeds)
}

/// DIR/summary.md: per network, mean test error over seeds (range when several) by
/// scenario, features and σ, then the threshold angles.
fn summary(rows: &[Row], thresholds: &[serde_json::Value]) -> String {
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
        let seeds = {
            let mut v: Vec<u64> = rows
                .iter()
                .filter(|r| r.model == m)
                .map(|r| r.seed)
                .collect();
            v.sort();
            v.dedup();
            v.len()
        };
        out.push_str(&format!(
            "\n## `{m}` ({seeds} seed(s))\n\n| scenario | features |"
        ));
        for s in &sigmas {
            out.push_str(&format!(" σ = {s}° |"));
        }
        out.push_str("\n|---|---|");
        out.push_str(&"---:|".repeat(sigmas.len()));
        out.push('\n');
        for scen in ["fix", "test", "test+train"] {
            for f in ["inv", "raw"] {
                let sel: Vec<&Row> = rows
                    .iter()
                    .filter(|r| r.model == m && r.scenario == scen && r.features == f)
                    .collect();
                if sel.is_empty() {
                    continue;
                }
                out.push_str(&format!("| {scen} | {f} |"));
                for &s in &sigmas {
                    let v: Vec<f64> = sel
                        .iter()
                        .filter(|r| r.sigma == s)
                        .map(|r| r.mae_m)
                        .collect();
                    out.push_str(&match v.len() {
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
                    });
                }
                out.push('\n');
            }
        }
    }
    out.push_str("\n## Threshold angles (where the 3D curve crosses above the 2D one)\n\n");
    for t in thresholds {
        let deg = t["threshold_deg"]
            .as_f64()
            .map_or("none on the grid".into(), |d| format!("{d:.1}°"));
        out.push_str(&format!(
            "- `{}`, `{}`: {deg}{}\n",
            t["scenario"].as_str().unwrap_or("?"),
            t["model"].as_str().unwrap_or("?"),
            match (t["raw_mae_m"].as_f64(), t["inv_mae_m"].as_f64()) {
                (Some(r), Some(i)) => format!(" (3D {r:.2} m, 2D {i:.2} m there)"),
                _ => String::new(),
            } + &match t["per_seed_deg"].as_array() {
                Some(v) if v.len() > 1 => format!(
                    "; per seed: {}",
                    v.iter()
                        .map(|d| d.as_f64().map_or("none".into(), |d| format!("{d:.1}°")))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
                _ => String::new(),
            }
        ));
    }
    out
}

/// Mean MAE over seeds of (scenario, features, model) as a function of σ, at the angles
/// measured with every seed of the curve (a finer grid run with fewer seeds would otherwise
/// mix seed sets along the curve).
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
    let full = by.values().map(|e| e.1).max().unwrap_or(0);
    by.values()
        .filter(|e| e.1 == full)
        .map(|(s, n, sigma)| (*sigma, s / *n as f64))
        .collect()
}

/// The first σ where `raw` reaches `inv` (linear between grid points), with both MAEs there.
fn crossing(raw: &[(f64, f64)], inv: &[(f64, f64)]) -> Option<(f64, f64, f64)> {
    let inv_at = |s: f64| -> f64 { interp(inv, s) };
    let first = raw.first()?;
    if first.1 >= inv_at(first.0) {
        return Some((first.0, first.1, inv_at(first.0)));
    }
    raw.windows(2).find_map(|w| {
        let (d0, d1) = (w[0].1 - inv_at(w[0].0), w[1].1 - inv_at(w[1].0));
        (d0 < 0.0 && d1 >= 0.0).then(|| {
            let s = w[0].0 + d0 / (d0 - d1) * (w[1].0 - w[0].0);
            (s, interp(raw, s), inv_at(s))
        })
    })
}

/// Where the raw curve crosses above the inv curve, per (scenario, model), interpolated:
/// for the mean over seeds, and per seed (`per_seed_deg`, null where it never crosses).
fn thresholds(rows: &[Row]) -> Vec<serde_json::Value> {
    let mut keys: Vec<(String, String)> = rows
        .iter()
        .map(|r| (r.scenario.clone(), r.model.clone()))
        .collect();
    keys.sort();
    keys.dedup();
    let mut out = Vec::new();
    // The guess ignores the features: its two curves are the same line.
    for (scen, m) in keys.into_iter().filter(|(_, m)| m != "guess") {
        let raw = curve(rows, &scen, "raw", &m);
        let inv = curve(rows, &scen, "inv", &m);
        if raw.is_empty() || inv.is_empty() {
            continue;
        }
        let mut seeds: Vec<u64> = rows
            .iter()
            .filter(|r| r.scenario == scen && r.model == m)
            .map(|r| r.seed)
            .collect();
        seeds.sort();
        seeds.dedup();
        let per_seed: Vec<Option<f64>> = seeds
            .iter()
            .map(|&seed| {
                let one: Vec<Row> = rows.iter().filter(|r| r.seed == seed).cloned().collect();
                let (r, i) = (curve(&one, &scen, "raw", &m), curve(&one, &scen, "inv", &m));
                crossing(&r, &i).map(|c| c.0)
            })
            .collect();
        out.push(match crossing(&raw, &inv) {
            Some((s, r, i)) => json!({"scenario": scen, "model": m, "threshold_deg": s, "raw_mae_m": r,
                                      "inv_mae_m": i, "seeds": seeds, "per_seed_deg": per_seed}),
            None => json!({"scenario": scen, "model": m, "threshold_deg": null, "seeds": seeds,
                           "per_seed_deg": per_seed,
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

fn plot_scenario(rows: &[Row], scen: &str, label: &str, out: &Path) -> Result<()> {
    let mut series = Vec::new();
    let mut keys: Vec<(String, String)> = rows
        .iter()
        .filter(|r| r.scenario == scen)
        .map(|r| (r.features.clone(), r.model.clone()))
        .collect();
    keys.sort();
    keys.dedup();
    // One colour per network, 3D solid and 2D dashed, networks in a fixed order.
    const ORDER: [&str; 5] = ["s", "xl", "cnn", "knn", "guess"];
    let rank = |m: &str| ORDER.iter().position(|o| *o == m).unwrap_or(ORDER.len());
    keys.sort_by_key(|(f, m)| (rank(m), f != "raw"));
    for (f, m) in keys {
        let net = match m.as_str() {
            "guess" if f == "raw" => continue,
            "guess" => "mean-position guess".to_string(),
            "knn" => "k-NN".to_string(),
            "cnn" => "CNN".to_string(),
            _ => format!("MagNet{}", m.to_uppercase()),
        };
        let label = match m.as_str() {
            "guess" => net,
            _ if f == "raw" => format!("{net} 3D raw"),
            _ => format!("{net} 2D inv"),
        };
        series.push(Series {
            label,
            points: curve(rows, scen, &f, &m),
            color: Some([0, 3, 2, 4, 7, 5][rank(&m)]),
            dashed: f != "raw" && m != "guess",
        });
    }
    if series.is_empty() {
        return Ok(());
    }
    let name = scen.replace('+', "_");
    let title = format!("{label}, rotation scenario `{scen}`: test error vs σ");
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
        assert_eq!(t[0]["per_seed_deg"], json!([5.0]));
    }

    #[test]
    fn summary_gives_seed_ranges_and_thresholds() {
        let mut rows = vec![
            row("test", "raw", 0.0, 1.0),
            row("test", "raw", 10.0, 3.0),
            row("test", "inv", 0.0, 2.0),
            row("test", "inv", 10.0, 2.0),
        ];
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
        let md = summary(&rows, &thresholds(&rows));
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
    fn axes_rows_of_other_networks_are_kept() {
        let (m, f) = ([Arch::S], [FeatureSet::Raw]);
        assert!(axes_row_redone("s,raw,x,88,0,1,1,1,9", &m, &f, 1));
        assert!(!axes_row_redone("s,raw,x,88,1,1,1,1,9", &m, &f, 1));
        assert!(!axes_row_redone("xl,raw,x,88,0,1,1,1,9", &m, &f, 1));
        assert!(!axes_row_redone("s,inv,x,88,0,1,1,1,9", &m, &f, 1));
    }

    #[test]
    fn rows_round_trip_through_csv() {
        let r = row("fix", "raw", 2.5, 1.25);
        let back = Row::parse(&r.csv()).unwrap();
        assert_eq!(back.key(), r.key());
        assert!((back.mae_m - 1.25).abs() < 1e-9);
    }
}
