//! Units of work of a sweep: one per network, named by its model-cache folder
//! (`features-arch-rotation-seed-<config hash>`). A unit trains its network (or finds it in the
//! cache; a killed training resumes from its checkpoint), then evaluates the measurements that
//! need it and, for an unrotated network of the `axes` scenario, experiment 1. Its result goes
//! atomically to `DIR/units/<name>.json`, measurement by measurement, so a unit is idempotent:
//! run again, it does only what its result lacks. A measurement the unit already made under
//! another scenario with the same test rotation (an unrotated network's `test` and
//! `test+train` rows) is copied, relabelled, without the network: a second scenario over a
//! finished sweep trains only the networks it adds. Both launchers run [`run_unit`]; the rows
//! are then merged in the plan's order ([`merge`]), so they do not depend on the launcher.
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Instant;

use anyhow::{Context, Result, anyhow};
use magcore::features::FeatureSet;
use magcore::rotation::RotationSpec;
use magcore::sweep::{BASELINES, Row, Scenario};
use magnet_model::{Arch, Localizer};
use serde::{Deserialize, Serialize};

use super::grid::test_rotation;
use super::{Measured, Measurement, Network, Sweep, finished, in_pools};
use crate::exit::usage;
use crate::job::TrainJob;
use crate::training::{Trained, train_until, unit_stop_flag};

/// [`Network`] as it is written in a plan (the architecture by name).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct NetworkSpec {
    features: FeatureSet,
    arch: String,
    train_rotation: RotationSpec,
    seed: u64,
}

impl From<Network> for NetworkSpec {
    fn from(n: Network) -> Self {
        NetworkSpec {
            features: n.features,
            arch: n.arch.name().into(),
            train_rotation: n.train_rotation,
            seed: n.seed,
        }
    }
}

impl TryFrom<NetworkSpec> for Network {
    type Error = String;
    fn try_from(n: NetworkSpec) -> std::result::Result<Self, String> {
        Ok(Network {
            features: n.features,
            arch: n.arch.parse::<Arch>().map_err(|e| e.to_string())?,
            train_rotation: n.train_rotation,
            seed: n.seed,
        })
    }
}

/// One unit of work: a network and what to measure with it.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct Unit {
    /// The network's model-cache folder name (ends in its config hash).
    pub name: String,
    network: Network,
    measurements: Vec<Measurement>,
    /// Whether experiment 1 (88° about each axis) is measured with this network.
    axes: bool,
}

/// What a unit measured (`DIR/units/<name>.json`).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct UnitResult {
    /// By [`Measurement::key`].
    measured: BTreeMap<String, MeasuredRows>,
    /// The lines of axes.csv, once measured.
    axes: Option<Vec<String>>,
}

/// The rows of one measurement, written with every digit (so merging loses nothing).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct MeasuredRows {
    model_row: bool,
    baseline_rows: bool,
    rows: Vec<String>,
    invariance_max_diff: Option<f64>,
}

impl UnitResult {
    fn path(out: &Path, name: &str) -> PathBuf {
        out.join("units").join(format!("{name}.json"))
    }

    /// The result of unit `name` so far (nothing when absent or unreadable: then it is redone).
    fn read(out: &Path, name: &str) -> UnitResult {
        std::fs::read_to_string(Self::path(out, name))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or_default()
    }

    /// Whether the rows `t` asks for are measured.
    fn has(&self, t: &Measurement) -> bool {
        self.measured.get(&t.key()).is_some_and(|m| m.covers(t))
    }

    /// The rows `t` asks for, taken from a measurement of the same unit (so of the same
    /// network) under another scenario with the same test rotation, relabelled to `t`'s
    /// scenario: the evaluation is the same (`Sweep::measure` draws the test rotation from
    /// the seed alone, and fits k-NN under the network's own training rotation), as for the
    /// `test` and `test+train` rows of an unrotated network (`inv` at every σ, `raw` at σ =
    /// 0). `None` when the unit holds no such measurement. `unit` names the unit in errors.
    fn reused(&self, t: &Measurement, unit: &str) -> Result<Option<MeasuredRows>> {
        let same = |key: &str| -> bool {
            let f: Vec<&str> = key.split(',').collect();
            let [scenario, features, sigma, seed] = f[..] else {
                return false;
            };
            let (Ok(scenario), Ok(sigma)) = (scenario.parse::<Scenario>(), sigma.parse::<f64>())
            else {
                return false;
            };
            scenario != t.scenario
                && features == t.features.name()
                && sigma == t.sigma
                && seed == t.network.seed.to_string()
                && test_rotation(scenario, sigma) == t.test_rotation
        };
        let Some(m) = self
            .measured
            .iter()
            .find_map(|(k, m)| (same(k) && m.covers(t)).then_some(m))
        else {
            return Ok(None);
        };
        let mut rows = Vec::new();
        for line in &m.rows {
            let mut r = parse_row(unit, line)?;
            let baseline = BASELINES.contains(&r.model.as_str());
            if (baseline && t.baseline_rows) || (!baseline && t.model_row) {
                r.scenario = t.scenario;
                rows.push(r.to_exact_csv());
            }
        }
        Ok(Some(MeasuredRows {
            model_row: t.model_row,
            baseline_rows: t.baseline_rows,
            rows,
            invariance_max_diff: m.invariance_max_diff,
        }))
    }
}

/// A row of unit `unit`'s result, or an error naming the unit, the line and what was expected.
fn parse_row(unit: &str, line: &str) -> Result<Row> {
    Row::parse(line)
        .map_err(|e| anyhow!("unit {unit}: bad row {line:?} in its result (expected {e})"))
}

impl MeasuredRows {
    /// Whether these rows hold every row `t` asks for.
    fn covers(&self, t: &Measurement) -> bool {
        (self.model_row || !t.model_row) && (self.baseline_rows || !t.baseline_rows)
    }
}

impl Unit {
    /// A unit that only trains its network (the source of warm starts no measurement of
    /// the sweep needs).
    fn training_only(&self) -> bool {
        self.measurements.is_empty() && !self.axes
    }

    /// Whether the unit's result holds everything it asks for (a training-only unit: whether
    /// its network finished).
    pub fn done(&self, out: &Path) -> bool {
        if self.training_only() {
            return finished(&out.join("models").join(&self.name));
        }
        let r = UnitResult::read(out, &self.name);
        self.measurements.iter().all(|t| r.has(t)) && (!self.axes || r.axes.is_some())
    }
}

/// The units of `todo` (one per network, in the order the plan first needs them), of the
/// unrotated `axes` networks, and (training only) of the warm starts' sources that neither
/// needs.
pub(super) fn units(sweep: &Sweep, todo: &[Measurement], axes: &[Network]) -> Result<Vec<Unit>> {
    let mut out: Vec<Unit> = Vec::new();
    let networks = todo
        .iter()
        .map(|t| (t.network, Some(t)))
        .chain(axes.iter().map(|n| (*n, None)));
    let index = |network: Network, out: &mut Vec<Unit>| -> Result<usize> {
        let name = sweep.unit_name(&network)?;
        Ok(match out.iter().position(|u| u.name == name) {
            Some(i) => i,
            None => {
                out.push(Unit {
                    name,
                    network,
                    measurements: Vec::new(),
                    axes: false,
                });
                out.len() - 1
            }
        })
    };
    for (network, t) in networks {
        let i = index(network, &mut out)?;
        match t {
            Some(t) => out[i].measurements.push(t.clone()),
            None => out[i].axes = true,
        }
    }
    let sources: Vec<Network> = out
        .iter()
        .filter_map(|u| sweep.warm_source(&u.network))
        .collect();
    for n in sources {
        index(n, &mut out)?;
    }
    Ok(out)
}

/// The units that start cold, then those that begin from another unit's network (which the
/// first part trains): the order in which the launchers run them.
pub(super) fn phases<'u>(sweep: &Sweep, units: &'u [Unit]) -> [Vec<&'u Unit>; 2] {
    let (cold, warm) = units
        .iter()
        .partition(|u| sweep.warm_source(&u.network).is_none());
    [cold, warm]
}

impl Sweep<'_> {
    /// The model-cache folder name of network `n`: the unit's name.
    fn unit_name(&self, n: &Network) -> Result<String> {
        let dir = self.model_job(n)?.1;
        Ok(dir
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default())
    }

    /// Trains network `n` unless the cache holds it finished (`stop` pauses it at its next
    /// checkpoint); returns whether it trained, `None` when paused.
    fn train(&self, n: &Network, stop: &AtomicBool) -> Result<Option<bool>> {
        let (job, dir): (TrainJob, PathBuf) = self.model_job(n)?;
        if finished(&dir) {
            return Ok(Some(false));
        }
        tracing::info!(dir = %dir.display(), resume = job.train.resume, "training");
        let prepared = self.prepared(n.features);
        let split = self.split(n.seed)?;
        let interrupted = match train_until(&job, &self.loaded, prepared, &split, &dir, true, stop)?
        {
            Trained::Done(m) => m["interrupted"].as_bool() == Some(true),
            Trained::Unstarted => true,
            Trained::Paused => return Ok(None),
        };
        if interrupted {
            return Err(usage(format!(
                "interrupted while training {}; run the same sweep again to resume",
                dir.display()
            )));
        }
        Ok(Some(true))
    }
}

/// What [`run_unit`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Ran {
    /// The result held everything already.
    AlreadyDone,
    /// Measured what was missing (`trained`: the network was trained, not found in the cache).
    Measured { trained: bool, measurements: usize },
    /// Its training was paused at a checkpoint (to continue on more threads).
    Paused,
}

/// Runs unit `u`: trains its network if needed, measures what its result lacks and writes
/// the result (its network's features must be prepared). Setting `stop` (besides Ctrl-C)
/// pauses the training at its next checkpoint: [`Ran::Paused`].
pub(super) fn run_unit(sweep: &Sweep, u: &Unit, stop: &AtomicBool) -> Result<Ran> {
    let path = UnitResult::path(sweep.out, &u.name);
    let mut res = UnitResult::read(sweep.out, &u.name);
    let todo: Vec<&Measurement> = u.measurements.iter().filter(|t| !res.has(t)).collect();
    let axes = u.axes && res.axes.is_none();
    if todo.is_empty() && !axes && !u.training_only() {
        return Ok(Ran::AlreadyDone);
    }
    // What the unit already evaluated under another scenario needs no network (its weights
    // may be gone: a sweep's models are a cache, its units the record).
    let mut need = Vec::new();
    for t in &todo {
        match res.reused(t, &u.name)? {
            Some(m) => {
                res.measured.insert(t.key(), m);
            }
            None => need.push(*t),
        }
    }
    if need.is_empty() && !axes && !u.training_only() {
        crate::rundir::write_json(&path, &res)?;
        return Ok(Ran::Measured {
            trained: false,
            measurements: todo.len(),
        });
    }
    let Some(trained) = sweep.train(&u.network, stop)? else {
        return Ok(Ran::Paused);
    };
    if u.training_only() {
        return Ok(Ran::Measured {
            trained,
            measurements: 0,
        });
    }
    let loc = Localizer::load(&sweep.model_job(&u.network)?.1)?;
    for t in &need {
        let Measured {
            rows,
            invariance_max_diff,
        } = sweep.measure(&loc, t)?;
        res.measured.insert(
            t.key(),
            MeasuredRows {
                model_row: t.model_row,
                baseline_rows: t.baseline_rows,
                rows: rows.iter().map(Row::to_exact_csv).collect(),
                invariance_max_diff,
            },
        );
    }
    if axes {
        res.axes = Some(sweep.axes_lines(&u.network, &loc)?);
    }
    crate::rundir::write_json(&path, &res)?;
    Ok(Ran::Measured {
        trained,
        measurements: todo.len(),
    })
}

/// The local launcher: runs the units that are not done, `jobs` at a time (0 = one per
/// core), each worker in its own rayon pool of cores / jobs threads. When no unit is left to
/// start, the trainings still running are paused at their next checkpoint and continue on
/// the cores the finished workers left (cores / trainings still running, threads each), so
/// no core idles while a unit trains. The figures are the same: a training resumes from its
/// checkpoint to the same weights, and gives the same numbers on 1 to 4 threads.
pub(super) fn run_local(sweep: &mut Sweep, units: &[Unit], jobs: usize) -> Result<()> {
    let [cold, warm] = phases(sweep, units);
    for phase in [cold, warm] {
        let todo: Vec<&Unit> = phase.into_iter().filter(|u| !u.done(sweep.out)).collect();
        run_phase(sweep, todo, jobs)?;
    }
    Ok(())
}

/// [`run_local`] on units that do not wait for each other.
fn run_phase(sweep: &mut Sweep, todo: Vec<&Unit>, jobs: usize) -> Result<()> {
    if todo.is_empty() {
        return Ok(());
    }
    for u in &todo {
        sweep.prepare(u.network.features)?;
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let jobs = if jobs == 0 { cores } else { jobs }.clamp(1, todo.len());
    let threads = (cores / jobs).max(1);
    tracing::info!(units = todo.len(), jobs, threads, "running units");
    let pb = crate::progress::bar(todo.len() as u64, "units");
    let next = AtomicUsize::new(0);
    let failed = AtomicBool::new(false);
    let training = Training::default();
    let this = &*sweep;
    let work = || -> Result<()> {
        loop {
            let i = next.fetch_add(1, Ordering::SeqCst);
            if failed.load(Ordering::SeqCst) {
                return Ok(());
            }
            if i >= todo.len() {
                // This worker's cores are free: the others continue on more threads.
                training.pause_all();
                return Ok(());
            }
            let mut res = training.run(this, todo[i]);
            // The pool a paused training continues in (none: this worker's own).
            let mut pool = None::<rayon::ThreadPool>;
            while let Ok(Ran::Paused) = res {
                let have = pool.as_ref().map_or(threads, |p| p.current_num_threads());
                let more = cores / training.flags().len().max(1);
                if more > have {
                    tracing::info!(unit = %todo[i].name, threads = more, "continuing on more threads");
                    pool = Some(
                        rayon::ThreadPoolBuilder::new()
                            .num_threads(more)
                            .build()
                            .context("building a thread pool")?,
                    );
                }
                res = match &pool {
                    Some(p) => p.install(|| training.run(this, todo[i])),
                    None => training.run(this, todo[i]),
                };
            }
            pb.inc(1);
            if let Err(e) = res {
                failed.store(true, Ordering::SeqCst);
                return Err(e.context(format!("unit {}", todo[i].name)));
            }
        }
    };
    if jobs == 1 {
        work()?;
    } else {
        in_pools(jobs, threads, &work)?;
    }
    pb.finish_and_clear();
    Ok(())
}

/// The stop flags of the units running in a local sweep, to pause their trainings when a
/// worker runs out of units.
#[derive(Default)]
struct Training(Mutex<Vec<Arc<AtomicBool>>>);

impl Training {
    fn flags(&self) -> MutexGuard<'_, Vec<Arc<AtomicBool>>> {
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Asks every running training to pause at its next checkpoint.
    fn pause_all(&self) {
        for flag in self.flags().iter() {
            flag.store(true, Ordering::SeqCst);
        }
    }

    /// [`run_unit`] with a fresh stop flag, listed while it runs.
    fn run(&self, sweep: &Sweep, u: &Unit) -> Result<Ran> {
        let flag = unit_stop_flag();
        self.flags().push(flag.clone());
        let res = run_unit(sweep, u, &flag);
        self.flags().retain(|f| !Arc::ptr_eq(f, &flag));
        res
    }
}

/// What the finished units give beyond the rows.
#[derive(Debug, Default)]
pub(super) struct Merged {
    /// Lines of axes.csv of the finished `axes` units.
    pub axes: Vec<String>,
    /// The largest `inv` feature difference under rotation of the merged measurements.
    pub invariance_max_diff: f64,
}

/// Appends to `rows` the rows of every measurement of `todo` that a finished unit result
/// holds, in the order of `todo` (a row whose key is there already is replaced by the
/// unit's exact one, not repeated).
pub(super) fn merge(
    out: &Path,
    units: &[Unit],
    todo: &[Measurement],
    rows: &mut Vec<Row>,
) -> Result<Merged> {
    let results: BTreeMap<&str, UnitResult> = units
        .iter()
        .map(|u| (u.name.as_str(), UnitResult::read(out, &u.name)))
        .collect();
    let mut merged = Merged::default();
    for t in todo {
        let Some(u) = units.iter().find(|u| u.network == t.network) else {
            continue;
        };
        let Some(m) = results[u.name.as_str()].measured.get(&t.key()) else {
            continue;
        };
        if let Some(d) = m.invariance_max_diff {
            merged.invariance_max_diff = merged.invariance_max_diff.max(d);
        }
        for line in &m.rows {
            let r = parse_row(&u.name, line)?;
            // The unit's exact numbers win over the printed (rounded) ones of an earlier
            // sweep.csv, so a resumed sweep computes its thresholds from the same numbers as
            // one that ran through.
            match rows.iter_mut().find(|x| x.key() == r.key()) {
                Some(x) => *x = r,
                None => rows.push(r),
            }
        }
    }
    for u in units.iter().filter(|u| u.axes) {
        merged
            .axes
            .extend(results[u.name.as_str()].axes.iter().flatten().cloned());
    }
    Ok(merged)
}

/// A sweep's plan for the Slurm launcher (DIR/slurm/plan-K.json): what each array task needs
/// to run its unit.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct Plan {
    /// The sweep's output folder (absolute).
    pub out: PathBuf,
    /// The magcli that wrote the plan (the tasks run the same binary).
    pub magcli: PathBuf,
    /// Version of that magcli.
    pub version: String,
    /// The base training job of the sweep.
    pub base: TrainJob,
    /// `--warm-start` (absent in plans written before it: false).
    #[serde(default)]
    pub warm_start: bool,
    /// Fingerprint of the data the plan was made on.
    pub fingerprint: String,
    /// The units, by array task id.
    pub units: Vec<Unit>,
}

/// Runs unit `index` of the plan at `plan_path` (a Slurm array task), on
/// `$SLURM_CPUS_PER_TASK` threads (else every core).
pub(super) fn run_task(plan_path: &Path, index: usize) -> Result<()> {
    let host = std::env::var("SLURMD_NODENAME")
        .or_else(|_| std::fs::read_to_string("/etc/hostname").map(|h| h.trim().to_string()))
        .unwrap_or_else(|_| "this node".into());
    let text = std::fs::read_to_string(plan_path).map_err(|e| {
        usage(format!(
            "the sweep plan {} cannot be read on {host} ({e}): the sweep's output folder must be \
             on a file system the compute nodes share",
            plan_path.display()
        ))
    })?;
    let plan: Plan = serde_json::from_str(&text)
        .with_context(|| format!("reading the sweep plan {}", plan_path.display()))?;
    let u = plan.units.get(index).ok_or_else(|| {
        usage(format!(
            "--unit {index}: the plan {} has {} units",
            plan_path.display(),
            plan.units.len()
        ))
    })?;
    let started = Instant::now();
    let mut sweep = Sweep::open(plan.base.clone(), &plan.out, plan.warm_start)?;
    if sweep.loaded.fingerprint != plan.fingerprint || sweep.unit_name(&u.network)? != u.name {
        return Err(usage(format!(
            "unit {index} ({}): the data on {host} differ from those the sweep was planned on",
            u.name
        )));
    }
    sweep.prepare(u.network.features)?;
    let threads = std::env::var("SLURM_CPUS_PER_TASK")
        .ok()
        .and_then(|c| c.parse::<usize>().ok())
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()
        .context("building a thread pool")?;
    let ran = pool.install(|| run_unit(&sweep, u, &crate::training::interrupt_flag()))?;
    let seconds = started.elapsed().as_secs_f64();
    match ran {
        Ran::AlreadyDone => println!("unit {index} {}: already done", u.name),
        Ran::Measured {
            trained,
            measurements,
        } => println!(
            "unit {index} {}: done on {host}, {threads} threads, {seconds:.1} s (trained: {trained}, measurements: {measurements}, axes: {})",
            u.name, u.axes
        ),
        // Only a flag other than Ctrl-C's pauses, and this unit has none.
        Ran::Paused => anyhow::bail!("unit {index} {}: paused", u.name),
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::{Grid, plan};
    use super::*;
    use magcore::sweep::Scenario;

    /// The distinct networks (= units) of a grid: those of its measurements and of `axes`.
    fn networks(grid: &Grid) -> Vec<Network> {
        let mut out: Vec<Network> = Vec::new();
        let todo = plan(grid, &[]);
        let all = todo.iter().map(|t| t.network).chain(grid.axes_networks());
        for n in all {
            if !out.contains(&n) {
                out.push(n);
            }
        }
        out
    }

    #[test]
    fn the_paper_grid_makes_168_units_per_building() {
        let grid = Grid {
            sigmas: vec![0., 1., 2., 3., 4., 5., 6., 7., 8., 9., 10., 12., 15., 20.],
            scenarios: vec![
                Scenario::Fix,
                Scenario::Test,
                Scenario::TestTrain,
                Scenario::Axes,
            ],
            models: vec![Arch::S, Arch::Xl],
            features: vec![FeatureSet::Inv, FeatureSet::Raw],
            seeds: 3,
        };
        // Per seed and network: inv once; raw unrotated (test, σ = 0, axes), then one per
        // σ > 0 under fix and one under test+train: 1 + 1 + 13 + 13 = 28.
        assert_eq!(networks(&grid).len(), 3 * 2 * 28);
        assert_eq!(plan(&grid, &[]).len(), 3 * 2 * 2 * 3 * 14);
    }

    #[test]
    fn exact_rows_parse_back_to_the_same_numbers() {
        let r = Row {
            scenario: Scenario::Fix,
            features: FeatureSet::Raw,
            model: "s".into(),
            sigma: 12.5,
            seed: 2,
            mae_m: 1.0 / 3.0,
            median_m: std::f64::consts::PI,
            p90_m: 1e-17,
            n_windows: 7,
            mae_lo_m: Some(0.1),
            mae_hi_m: None,
            epochs: Some(23),
        };
        assert_eq!(Row::parse(&r.to_exact_csv()), Ok(r));
    }

    #[test]
    fn a_measurement_with_fewer_rows_is_not_taken_for_done() {
        let n = Network {
            features: FeatureSet::Raw,
            arch: Arch::S,
            train_rotation: RotationSpec::None,
            seed: 0,
        };
        let t = Measurement {
            scenario: Scenario::Test,
            features: FeatureSet::Raw,
            sigma: 0.0,
            network: n,
            test_rotation: RotationSpec::None,
            model_row: true,
            baseline_rows: true,
        };
        let mut r = UnitResult::default();
        r.measured.insert(
            t.key(),
            MeasuredRows {
                model_row: true,
                baseline_rows: false,
                rows: Vec::new(),
                invariance_max_diff: None,
            },
        );
        assert!(!r.has(&t));
        let without_baselines = Measurement {
            baseline_rows: false,
            ..t.clone()
        };
        assert!(r.has(&without_baselines));
        // A plan round-trips through JSON (the network's architecture by name).
        let back: Measurement = serde_json::from_str(&serde_json::to_string(&t).unwrap()).unwrap();
        assert_eq!((back.network, back.key()), (t.network, t.key()));
    }
}
