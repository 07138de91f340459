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
//! The work is cut into units, one per network ([`unit`](mod@unit)): train it (or find it in the
//! cache), then evaluate every row that needs it. The `local` launcher runs the units
//! `--jobs` at a time (each worker in its own rayon pool; the last trainings take over the
//! cores of finished workers); the `slurm` launcher ([`slurm`])
//! runs each as a task of one Slurm job array. Both run the same unit code, which writes its
//! result to `DIR/units/<network>.json`; the rows are then merged into the same files.
//! Trained models are cached under `DIR/models/<config hash>/`, unit results and finished rows
//! of DIR/sweep.csv are kept, so an interrupted sweep resumes where it stopped (with the
//! settings and data its `run.json` records: [`record`] refuses others); a training
//! cut by Ctrl-C (or killed by Slurm) resumes from its checkpoint and is never taken for a
//! finished model.
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use magcore::features::FeatureSet;
use magcore::pipeline::{Pipeline, Prepared};
use magcore::rotation::{Axis, RotationSpec};
use magcore::split::Split;
use magcore::stats::Interval;
use magcore::sweep::{self as results, BASELINES, Row};
use magnet_model::{Arch, Localizer};
use serde::{Deserialize, Serialize};
use serde_json::json;
use sha2::{Digest, Sha256};

use crate::cli::{SweepArgs, SweepUnitArgs};
use crate::data::Loaded;
use crate::evaluate;
use crate::exit::usage;
use crate::job::{self, TrainJob, TrainOverrides};
use crate::rundir;
use crate::settings::TrainSettings;

mod grid;
mod record;
mod report;
mod slurm;
mod unit;

use grid::{Grid, Measurement, plan};
use report::{write_axes, write_results};

/// A network the sweep trains (or finds in its cache): features, architecture, training
/// rotation, seed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(into = "unit::NetworkSpec", try_from = "unit::NetworkSpec")]
struct Network {
    features: FeatureSet,
    arch: Arch,
    train_rotation: RotationSpec,
    seed: u64,
}

/// The metrics.json of a cached network, if it has one.
fn trained_metrics(dir: &Path) -> Option<serde_json::Value> {
    std::fs::read_to_string(dir.join("metrics.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
}

/// Whether a cached network finished training (an interrupted one has a checkpoint left).
fn finished(dir: &Path) -> bool {
    trained_metrics(dir).is_some_and(|m| m["interrupted"].as_bool() != Some(true))
}

/// The base training job of a sweep: its data and the experiment file's settings
/// (`TrainJob::resolve` lays `--epochs` over the file).
fn base_job(a: &SweepArgs) -> Result<TrainJob> {
    TrainJob::resolve(&TrainOverrides {
        source: a.source.clone(),
        config: a.config.clone(),
        given: TrainSettings {
            epochs: a.epochs,
            ..TrainSettings::default()
        },
    })
}

/// A sweep in progress: its data and prepared traces. Each seed draws its own split (with
/// the network's initialization and shuffling), so seed `s` splits as `magcli train --seed s`
/// does and the seed spread of a threshold covers the split too.
struct Sweep<'a> {
    base: TrainJob,
    loaded: Loaded,
    prepared: BTreeMap<String, Vec<Prepared>>,
    out: &'a Path,
    /// `--warm-start`: a network trained under a rotation starts from the same seed's
    /// unrotated network ([`Sweep::warm_source`]).
    warm_start: bool,
}

impl<'a> Sweep<'a> {
    /// Loads the data of the base training job; results go under `out`; `warm_start` as
    /// `--warm-start`.
    fn open(base: TrainJob, out: &'a Path, warm_start: bool) -> Result<Sweep<'a>> {
        let loaded = base.load()?;
        // Fails here, before any unit runs, when the split cannot be drawn.
        loaded.split(&base.split, &loaded.ids(), base.train.seed)?;
        Ok(Sweep {
            base,
            loaded,
            prepared: BTreeMap::new(),
            out,
            warm_start,
        })
    }

    /// The split of seed `seed` (drawn from the base job's split rule; deterministic).
    fn split(&self, seed: u64) -> Result<Split> {
        self.loaded
            .split(&self.base.split, &self.loaded.ids(), seed)
    }

    /// Prepares the traces with features `f` once (before units that need them run).
    fn prepare(&mut self, f: FeatureSet) -> Result<()> {
        if !self.prepared.contains_key(f.name()) {
            let p = Pipeline {
                features: f,
                ..self.base.pipeline
            };
            let v = job::prepare(&p, &self.loaded)?;
            self.prepared.insert(f.name().into(), v);
        }
        Ok(())
    }

    /// The traces prepared with features `f` ([`Sweep::prepare`] ran for `f`).
    fn prepared(&self, f: FeatureSet) -> &[Prepared] {
        self.prepared
            .get(f.name())
            .map(Vec::as_slice)
            .expect("units prepare their features before they run")
    }

    /// The network a warm start of `n` begins from: with `--warm-start`, the unrotated
    /// network of the same input, architecture and seed, for a network trained under a
    /// rotation (`fix`, `test+train`); none otherwise.
    fn warm_source(&self, n: &Network) -> Option<Network> {
        (self.warm_start && n.train_rotation != RotationSpec::None).then_some(Network {
            train_rotation: RotationSpec::None,
            ..*n
        })
    }

    /// The job and cache folder of the network.
    fn model_job(&self, n: &Network) -> Result<(TrainJob, PathBuf)> {
        let mut job = self.base.clone();
        job.pipeline.features = n.features;
        job.train.arch = n.arch;
        job.train.train_rotation = n.train_rotation;
        job.train.seed = n.seed;
        // A warm start's source enters the hash by its folder name, so the name does not
        // depend on where the sweep's folder is.
        let init = match self.warm_source(n) {
            Some(src) => Some(self.model_job(&src)?.1),
            None => None,
        };
        job.train.init_from = init.as_ref().and_then(|d| d.file_name()).map(PathBuf::from);
        let split = self.split(n.seed)?.to_manifest(&self.loaded.ids());
        let hash = {
            let text = serde_json::to_string(&(
                &job.pipeline,
                &job.train,
                &self.loaded.fingerprint,
                &split,
            ))?;
            crate::data::hex(&Sha256::digest(text.as_bytes()))[..16].to_string()
        };
        let dir = self.out.join("models").join(format!(
            "{}-{}-{}-s{}-{hash}",
            n.features.name(),
            n.arch.name(),
            n.train_rotation.to_string().replace(':', "_"),
            n.seed
        ));
        job.train.init_from = init;
        // A killed or interrupted training resumes from its checkpoint.
        job.train.resume = dir.join(magnet_model::train::CHECKPOINT_DIR).exists();
        Ok((job, dir))
    }

    /// The prepared traces `idx` (of a split) with features `f`.
    fn traces(&self, f: FeatureSet, idx: &[usize]) -> Vec<Prepared> {
        let p = self.prepared(f);
        idx.iter().map(|&i| p[i].clone()).collect()
    }

    /// The mean-position guess and k-NN on the test windows of `ev`, k-NN fitted on the
    /// training traces of network `n`'s split under the training rotation of the scenario.
    fn baselines(
        &self,
        n: &Network,
        train_rot: &RotationSpec,
        ev: &evaluate::Evaluation,
    ) -> Result<evaluate::Baselines> {
        let pipeline = Pipeline {
            features: n.features,
            ..self.base.pipeline
        };
        let train = self.traces(n.features, &self.split(n.seed)?.train);
        let set = pipeline.sequences(&train, train_rot, n.seed)?;
        evaluate::baselines(&set, self.base.train.window, ev)
    }

    /// Network `n` (`loc`) on the test traces of its seed's split, rotated by `rot` drawn
    /// from `rot_seed`.
    fn evaluate(
        &self,
        loc: &Localizer,
        n: &Network,
        rot: &RotationSpec,
        rot_seed: u64,
    ) -> Result<evaluate::Evaluation> {
        let test = self.traces(n.features, &self.split(n.seed)?.test);
        evaluate::evaluate(loc, &test, rot, rot_seed, self.base.test_stride)
    }

    /// The largest difference of the inv features of the test traces with and without the
    /// rotation `ev` was evaluated under (only the features: no second pass of the network).
    fn invariance_diff(
        &self,
        loc: &Localizer,
        n: &Network,
        ev: &evaluate::Evaluation,
        seed: u64,
    ) -> Result<f64> {
        let test = self.traces(FeatureSet::Inv, &self.split(n.seed)?.test);
        let plain = loc.pipeline().sequences(&test, &RotationSpec::None, seed)?;
        let mut max_diff = 0f64;
        for (a, b) in ev.set.features.iter().zip(&plain.features) {
            for (x, y) in a.data.iter().zip(&b.data) {
                max_diff = max_diff.max((x - y).abs() as f64);
            }
        }
        Ok(max_diff)
    }
}

/// Runs `work` on `jobs` threads, each in its own rayon pool of `threads` (so burn's kernels
/// inside use `threads`); the first error wins.
fn in_pools(jobs: usize, threads: usize, work: &(dyn Fn() -> Result<()> + Sync)) -> Result<()> {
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
    })
}

/// The rows of one measurement and, for `inv` under rotation, the largest feature difference.
#[derive(Debug, Clone, Default, PartialEq)]
struct Measured {
    rows: Vec<Row>,
    invariance_max_diff: Option<f64>,
}

impl Sweep<'_> {
    /// Evaluates one measurement with its trained network `loc`: the model row and/or the
    /// baseline rows it lacks.
    fn measure(&self, loc: &Localizer, t: &Measurement) -> Result<Measured> {
        let (f, seed) = (t.features, t.network.seed);
        let epochs = trained_metrics(&self.model_job(&t.network)?.1)
            .and_then(|m| m["epochs"].as_u64())
            .map(|e| e as usize);
        let ev = self.evaluate(loc, &t.network, &t.test_rotation, 1000 + seed)?;
        let mut out = Measured::default();
        if f == FeatureSet::Inv && t.sigma > 0.0 {
            out.invariance_max_diff =
                Some(self.invariance_diff(loc, &t.network, &ev, 1000 + seed)?);
        }
        let row = |model: &str, stats: &magcore::metrics::ErrorStats, ci: Option<Interval>| Row {
            scenario: t.scenario,
            features: f,
            model: model.into(),
            sigma: t.sigma,
            seed,
            mae_m: stats.mae_m,
            median_m: stats.median_m,
            p90_m: stats.p90_m,
            n_windows: stats.n,
            mae_lo_m: ci.map(|c| c.lo),
            mae_hi_m: ci.map(|c| c.hi),
            epochs: None,
        };
        if t.model_row {
            out.rows.push(Row {
                epochs,
                ..row(t.network.arch.name(), &ev.stats, ev.mae_ci)
            });
        }
        if t.baseline_rows {
            let base = self.baselines(&t.network, &t.network.train_rotation, &ev)?;
            for (name, stats, ci) in [
                (BASELINES[0], base.knn.as_ref(), base.knn_ci),
                (BASELINES[1], Some(&base.mean_guess), base.mean_guess_ci),
            ] {
                if let Some(st) = stats {
                    out.rows.push(row(name, st, ci));
                }
            }
        }
        Ok(out)
    }

    /// The lines of DIR/axes.csv of the unrotated network `n` (`loc`): tested with the data
    /// rotated by 88° about x, y, z and all three.
    fn axes_lines(&self, n: &Network, loc: &Localizer) -> Result<Vec<String>> {
        let mut lines = Vec::new();
        for axis in [Axis::X, Axis::Y, Axis::Z, Axis::All] {
            let rot = RotationSpec::Fixed { axis, deg: 88.0 };
            let ev = self.evaluate(loc, n, &rot, n.seed)?;
            lines.push(format!(
                "{},{},{},88,{},{:.4},{:.4},{:.4},{}",
                n.arch.name(),
                n.features.name(),
                rot.to_string().split(':').nth(1).unwrap_or("?"),
                n.seed,
                ev.stats.mae_m,
                ev.stats.median_m,
                ev.stats.p90_m,
                ev.stats.n
            ));
        }
        Ok(lines)
    }
}

/// How the units of a sweep run.
enum Launcher {
    /// In this process, `--jobs` at a time.
    Local,
    /// As one Slurm job array.
    Slurm(slurm::SlurmOptions),
}

impl Launcher {
    /// `--launcher` and the cluster options (flags over the TOML file's `[slurm]` table).
    fn parse(a: &SweepArgs, file: &TrainSettings) -> Result<Launcher> {
        match a.launcher.as_str() {
            "local" => {
                slurm::reject_flags(&a.slurm)?;
                Ok(Launcher::Local)
            }
            "slurm" => Ok(Launcher::Slurm(slurm::SlurmOptions::resolve(
                &a.slurm,
                file.slurm.as_ref(),
            )?)),
            other => Err(usage(format!(
                "--launcher: `{other}` is not one of: local, slurm"
            ))),
        }
    }
}

/// Runs `magcli sweep`.
pub fn run(a: &SweepArgs) -> Result<()> {
    let started = Instant::now();
    let grid = Grid::parse(a)?;
    let file = TrainSettings::load_opt(a.config.as_deref())?;
    let launcher = Launcher::parse(a, &file)?;
    let base = base_job(a)?;
    if let Some(dir) = &base.train.init_from {
        return Err(usage(format!(
            "init_from = {:?}: a sweep trains each network from its own start; for warm \
             starts from the unrotated networks give --warm-start",
            dir.display()
        )));
    }
    let mut sweep = Sweep::open(base, &a.out, a.warm_start)?;
    record::check(&a.out, &sweep.base, &sweep.loaded.fingerprint)?;
    std::fs::create_dir_all(&a.out)?;
    rundir::write_record(
        &a.out,
        "sweep",
        json!({"sigmas": grid.sigmas, "scenarios": grid.scenarios, "models": a.models, "features": a.features, "seeds": a.seeds, "job": sweep.base, "launcher": a.launcher, "warm_start": a.warm_start}),
        sweep.base.train.seed,
        json!({"label": sweep.loaded.label, "fingerprint": sweep.loaded.fingerprint, "traces": sweep.loaded.ids().len()}),
    )?;
    let csv_path = a.out.join("sweep.csv");
    let mut rows = match csv_path.exists() {
        true => results::read_rows(&csv_path)?,
        false => Vec::new(),
    };
    let todo = plan(&grid, &rows);
    let axes = if grid.has_axes() {
        grid.axes_networks()
    } else {
        Vec::new()
    };
    let units = unit::units(&sweep, &todo, &axes)?;
    // Whatever the launcher, what finished is merged (a failed or waiting unit is not).
    let launched = match &launcher {
        Launcher::Local => unit::run_local(&mut sweep, &units, a.jobs),
        Launcher::Slurm(opts) => slurm::run(&sweep, &units, opts),
    };
    let merged = unit::merge(sweep.out, &units, &todo, &mut rows)?;
    results::write_rows(&csv_path, &rows)
        .with_context(|| format!("writing {}", csv_path.display()))?;
    if grid.has_axes() {
        write_axes(&a.out, &merged.axes)?;
    }
    let checked = todo
        .iter()
        .any(|t| t.features == FeatureSet::Inv && t.sigma > 0.0);
    let checked = checked.then_some(merged.invariance_max_diff);
    write_results(&rows, checked, started, &sweep.loaded.label, &a.out)?;
    launched
}

/// Runs `magcli sweep-unit`: one unit of a plan written by the Slurm launcher.
pub fn run_unit(a: &SweepUnitArgs) -> Result<()> {
    unit::run_task(&a.plan, a.unit)
}

#[cfg(test)]
mod tests {
    use super::*;
    use magcore::sweep::Scenario;

    #[test]
    fn the_plan_skips_measured_rows_and_gives_baselines_to_the_first_network() {
        let grid = Grid {
            sigmas: vec![0.0, 10.0],
            scenarios: vec![Scenario::Test, Scenario::Fix, Scenario::Axes],
            models: vec![Arch::S, Arch::Xl],
            features: vec![FeatureSet::Raw],
            seeds: 1,
        };
        let all = plan(&grid, &[]);
        assert_eq!(all.len(), 2 * 2 * 2);
        assert!(
            all.iter()
                .all(|t| t.baseline_rows == (t.network.arch == Arch::S))
        );
        // raw under `fix` at 10° needs a network trained with that rotation.
        let fix10 = all
            .iter()
            .find(|t| t.scenario == Scenario::Fix && t.sigma == 10.0)
            .unwrap();
        assert_eq!(fix10.network.train_rotation, fix10.test_rotation);
        let done: Vec<Row> = ["s", "knn", "guess"]
            .iter()
            .map(|m| Row {
                scenario: Scenario::Test,
                features: FeatureSet::Raw,
                model: (*m).into(),
                sigma: 0.0,
                seed: 0,
                mae_m: 1.0,
                median_m: 1.0,
                p90_m: 1.0,
                n_windows: 1,
                mae_lo_m: None,
                mae_hi_m: None,
                epochs: None,
            })
            .collect();
        assert_eq!(plan(&grid, &done).len(), all.len() - 1);
    }
}
