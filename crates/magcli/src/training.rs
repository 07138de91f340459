//! Training a resolved job and scoring it: writes the run directory (split, job, record,
//! weights, metrics, test errors). Used by `magcli train` (one job) and `magcli sweep`
//! (many, some at once).
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, OnceLock, Weak};
use std::time::Instant;

use anyhow::{Context, Result};
use magcore::pipeline::Prepared;
use magcore::rotation::RotationSpec;
use magcore::split::Split;
use magcore::stats::Interval;
use magnet_model::Localizer;
use magnet_model::train::{EpochReport, TrainOutcome};
use serde_json::json;

use crate::data::Loaded;
use crate::evaluate::{self, Baselines, Coverage, Evaluation, UncertaintyReport};
use crate::exit::usage;
use crate::job::{self, JOB_FILE, TrainJob};
use crate::rundir;

/// Loads the job's data, prepares and splits it, then [`train_on`] it; returns the metrics
/// written to `RUN_DIR/metrics.json` (`out` or the job's default run directory).
pub fn run_job(
    job: &TrainJob,
    out: Option<&Path>,
    quiet_stdout: bool,
) -> Result<serde_json::Value> {
    let loaded = job.load()?;
    let dir = out
        .map(Path::to_path_buf)
        .unwrap_or_else(|| job.default_out(&loaded.label));
    let prepared = job::prepare(&job.pipeline, &loaded)?;
    let ids: Vec<String> = prepared.iter().map(|p| p.id.clone()).collect();
    let split = loaded.split(&job.split, &ids, job.train.seed)?;
    train_on(job, &loaded, &prepared, &split, &dir, quiet_stdout)
}

/// Trains `job` on already prepared traces and a split, evaluates on the test traces, writes
/// the run directory `dir`; returns the metrics (printed unless `quiet_stdout`).
pub fn train_on(
    job: &TrainJob,
    loaded: &Loaded,
    prepared: &[Prepared],
    split: &Split,
    dir: &Path,
    quiet_stdout: bool,
) -> Result<serde_json::Value> {
    match train_until(
        job,
        loaded,
        prepared,
        split,
        dir,
        quiet_stdout,
        &interrupt_flag(),
    )? {
        Trained::Done(m) => Ok(m),
        Trained::Unstarted => Err(usage(format!(
            "interrupted before the first epoch of {} ended: no network to score yet; continue with: magcli train --resume {}",
            dir.display(),
            dir.display()
        ))),
        // Only a flag other than the process's Ctrl-C flag pauses; this one is that flag.
        Trained::Paused => anyhow::bail!("training paused without a pause flag"),
    }
}

/// The summed `seconds` of the epochs in a run's metrics.jsonl (each epoch's training and
/// validation, a resumed epoch's earlier part included); `None` when it has no epoch.
fn epochs_seconds(path: &Path) -> Option<f64> {
    let text = std::fs::read_to_string(path).ok()?;
    let secs: Vec<f64> = text
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter_map(|v| v["seconds"].as_f64())
        .collect();
    (!secs.is_empty()).then(|| secs.iter().sum())
}

/// What [`train_until`] ended with.
pub enum Trained {
    /// Trained (or stopped by Ctrl-C) and scored: the metrics of `metrics.json`.
    Done(serde_json::Value),
    /// Stopped by Ctrl-C before its first epoch ended: no network exists to score (its
    /// checkpoint resumes the run).
    Unstarted,
    /// Stopped by its own flag (not Ctrl-C) at a checkpoint, not scored: a sweep hands the
    /// run to more threads, and it resumes where it stopped, to the same figures.
    Paused,
}

/// [`train_on`], stopping at the next checkpoint when `stop` is set: Ctrl-C (when `stop` is
/// [`interrupt_flag`] or a [`unit_stop_flag`]) scores the run so far, any other setter of a
/// unit's flag pauses it unscored.
#[allow(clippy::too_many_arguments)]
pub fn train_until(
    job: &TrainJob,
    loaded: &Loaded,
    prepared: &[Prepared],
    split: &Split,
    dir: &Path,
    quiet_stdout: bool,
    stop: &AtomicBool,
) -> Result<Trained> {
    let described = write_run_start(job, loaded, prepared, split, dir)?;
    if !quiet_stdout {
        eprintln!("{described}");
    }
    let started = Instant::now();
    let outcome = fit(job, prepared, split, dir, stop)?;
    // Over every session of the run: a resumed run's wall time here is only this session's.
    let train_seconds = epochs_seconds(&dir.join("metrics.jsonl"))
        .unwrap_or_else(|| started.elapsed().as_secs_f64());
    if outcome.interrupted && !interrupt_flag().load(Ordering::SeqCst) {
        return Ok(Trained::Paused);
    }
    if outcome.interrupted && outcome.best_epoch == 0 {
        return Ok(Trained::Unstarted);
    }
    if outcome.interrupted {
        eprintln!(
            "interrupted after {} epochs; continue with: magcli train --resume {}",
            outcome.epochs_done,
            dir.display()
        );
    }
    let loc = Localizer::load(dir)?;
    let scored = score(job, &loc, prepared, split)?;
    write_errors(&dir.join("test_errors.csv"), &scored.ev)?;
    let m = metrics_json(job, &scored, &outcome, train_seconds, dir);
    rundir::write_json(&dir.join("metrics.json"), &m)?;
    let summary = summary_line(&scored, &outcome, train_seconds, dir);
    rundir::log(dir, &summary);
    if let Some(u) = &scored.uncertainty {
        rundir::log(dir, &u.summary());
    }
    if !quiet_stdout {
        println!("{summary}");
        if let Some(u) = &scored.uncertainty {
            println!("{}", u.summary());
        }
    }
    Ok(Trained::Done(m))
}

/// Checks the split and writes what a run starts with: split.json, job.json, run.json and
/// the first lines of log.txt (the split rule and the trace ids of each part, returned).
fn write_run_start(
    job: &TrainJob,
    loaded: &Loaded,
    prepared: &[Prepared],
    split: &Split,
    dir: &Path,
) -> Result<String> {
    let ids: Vec<String> = prepared.iter().map(|p| p.id.clone()).collect();
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    split.check(ids.len())?;
    if split.test.is_empty() {
        return Err(usage(format!(
            "{}: too few traces ({}) for a test split",
            loaded.label,
            ids.len()
        )));
    }
    magcore::durable::write_atomic(&dir.join("split.json"), split.to_manifest(&ids).as_bytes())?;
    rundir::write_json(&dir.join(JOB_FILE), job)?;
    rundir::write_record(
        dir,
        "train",
        serde_json::to_value(job)?,
        job.train.seed,
        json!({"label": loaded.label, "dataset": loaded.dataset, "fingerprint": loaded.fingerprint, "traces": ids.len(),
               "train": split.train.len(), "val": split.val.len(), "test": split.test.len()}),
    )?;
    let described = loaded.describe_split(&job.split, split, &ids)?;
    rundir::log(dir, &described);
    Ok(described)
}

/// Trains the network with a progress bar and one log line per epoch; Ctrl-C stops it at
/// the next checkpoint.
fn fit(
    job: &TrainJob,
    prepared: &[Prepared],
    split: &Split,
    dir: &Path,
    stop: &AtomicBool,
) -> Result<TrainOutcome> {
    let pb = crate::progress::bar(job.train.epochs as u64, "training");
    let mut on_epoch = |r: &EpochReport| {
        pb.set_position(r.epoch as u64);
        let val = r.val_mae_m.map_or("-".into(), |v| format!("{v:.2} m"));
        let line = format!(
            "epoch {:>3}/{}: loss {:.4}, train {:.2} m, val {val}, lr {:.2e}, {:.0} windows/s{}",
            r.epoch,
            r.epochs,
            r.train_loss,
            r.train_mae_m,
            r.lr,
            r.windows_per_s,
            if r.is_best { " *" } else { "" }
        );
        pb.set_prefix(format!("val {val}"));
        tracing::info!("{line}");
        rundir::log(dir, &line);
    };
    let outcome = magnet_model::Training::new(prepared, split, &job.pipeline, &job.train)
        .on_epoch(&mut on_epoch)
        .stop_on(stop)
        .run(dir)?;
    pb.finish_and_clear();
    Ok(outcome)
}

/// A trained network's test scores beside the baselines.
struct Scored {
    /// The network on the test traces.
    ev: Evaluation,
    /// Mean-position guess and k-NN on the same windows.
    base: Baselines,
    /// Errors where the training traces passed and where they did not.
    coverage: Coverage,
    /// Calibration of the uncertainty head, when the run has one.
    uncertainty: Option<UncertaintyReport>,
}

/// Scores the trained network on the test traces, with the baselines fitted on the
/// training traces.
fn score(job: &TrainJob, loc: &Localizer, prepared: &[Prepared], split: &Split) -> Result<Scored> {
    let test: Vec<_> = split.test.iter().map(|&i| prepared[i].clone()).collect();
    let train_traces: Vec<_> = split.train.iter().map(|&i| prepared[i].clone()).collect();
    let ev = evaluate::evaluate(loc, &test, &RotationSpec::None, 0, job.test_stride)?;
    let train_set = job
        .pipeline
        .sequences(&train_traces, &RotationSpec::None, 0)?;
    let base = evaluate::baselines(&train_set, job.train.window, &ev)?;
    let train_pos: Vec<[f64; 2]> = train_traces
        .iter()
        .flat_map(|p| p.pos_m.iter().flatten().copied())
        .collect();
    let coverage = evaluate::coverage(&train_pos, &ev);
    let uncertainty = evaluate::calibration(loc, &ev);
    Ok(Scored {
        ev,
        base,
        coverage,
        uncertainty,
    })
}

/// The run's metrics.json.
fn metrics_json(
    job: &TrainJob,
    s: &Scored,
    outcome: &TrainOutcome,
    train_seconds: f64,
    dir: &Path,
) -> serde_json::Value {
    let stats = &s.ev.stats;
    let (lo, hi) = (
        |c: Option<Interval>| c.map(|c| c.lo),
        |c: Option<Interval>| c.map(|c| c.hi),
    );
    let t = &job.train;
    json!({
        "test_mae_m": stats.mae_m,
        "test_mae_lo_m": lo(s.ev.mae_ci),
        "test_mae_hi_m": hi(s.ev.mae_ci),
        "test_n_traces": s.ev.set.len(),
        "interval": evaluate::interval_rule(),
        "test_median_m": stats.median_m,
        "test_p90_m": stats.p90_m,
        "test_p95_m": stats.p95_m,
        "test_mae_x_m": stats.mae_x_m,
        "test_mae_y_m": stats.mae_y_m,
        "test_n_windows": stats.n,
        "mean_guess_mae_m": s.base.mean_guess.mae_m,
        "mean_guess_mae_lo_m": lo(s.base.mean_guess_ci),
        "mean_guess_mae_hi_m": hi(s.base.mean_guess_ci),
        "knn_mae_m": s.base.knn.as_ref().map(|k| k.mae_m),
        "knn_mae_lo_m": lo(s.base.knn_ci),
        "knn_mae_hi_m": hi(s.base.knn_ci),
        "covered_fraction": s.coverage.covered_fraction,
        "test_covered_mae_m": s.coverage.covered_mae_m,
        "test_uncovered_mae_m": s.coverage.uncovered_mae_m,
        "uncertainty": s.uncertainty,
        "val_mae_m": outcome.best_mae_m,
        "best_epoch": outcome.best_epoch,
        "epochs": outcome.epochs_done,
        "stopped_early": outcome.stopped_early,
        "max_epochs": t.epochs,
        "min_epochs": t.min_epochs,
        "patience": t.patience,
        "schedule": t.schedule.to_string(),
        "final_lr": outcome.final_lr,
        "val_rotation": t.val_rotation.to_string(),
        "interrupted": outcome.interrupted,
        "train_seconds": train_seconds,
        "features": job.pipeline.features.name(),
        "model": job.train.arch.name(),
        "train_rotation": job.train.train_rotation.to_string(),
        "seed": job.train.seed,
        "run_dir": dir.display().to_string(),
    })
}

/// The one line `magcli train` prints.
fn summary_line(s: &Scored, outcome: &TrainOutcome, train_seconds: f64, dir: &Path) -> String {
    let stats = &s.ev.stats;
    format!(
        "test MAE {} (median {:.2}, p90 {:.2}, {} windows, {} traces) | mean-position guess {} | kNN {} | {} in {:.0} s -> {}",
        evaluate::mae_text(stats.mae_m, s.ev.mae_ci),
        stats.median_m,
        stats.p90_m,
        stats.n,
        s.ev.set.len(),
        evaluate::mae_text(s.base.mean_guess.mae_m, s.base.mean_guess_ci),
        s.base
            .knn
            .as_ref()
            .map_or("-".into(), |k| evaluate::mae_text(k.mae_m, s.base.knn_ci)),
        epochs_text(outcome),
        train_seconds,
        dir.display()
    )
}

/// `37 epochs (best 27, stopped early)`: the epochs a run trained, next to its figures.
fn epochs_text(o: &TrainOutcome) -> String {
    let end = if o.stopped_early {
        ", stopped early"
    } else if o.interrupted {
        ", interrupted"
    } else {
        ""
    };
    format!("{} epochs (best {}{end})", o.epochs_done, o.best_epoch)
}

/// The unit flags Ctrl-C sets besides the process flag ([`unit_stop_flag`]).
fn unit_flags() -> &'static Mutex<Vec<Weak<AtomicBool>>> {
    static FLAGS: OnceLock<Mutex<Vec<Weak<AtomicBool>>>> = OnceLock::new();
    FLAGS.get_or_init(|| Mutex::new(Vec::new()))
}

/// The process's Ctrl-C flag: set by the first Ctrl-C, watched by every training (sweeps train
/// many, some at once, and a process can install only one handler). Ctrl-C sets every live
/// [`unit_stop_flag`] too.
pub fn interrupt_flag() -> Arc<AtomicBool> {
    static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        let f = flag.clone();
        // ctrlc runs the handler on a thread of its own, not in the signal: it may lock.
        let handler = move || {
            f.store(true, Ordering::SeqCst);
            let mut flags = unit_flags().lock().unwrap_or_else(|e| e.into_inner());
            flags.retain(|w| match w.upgrade() {
                Some(unit) => {
                    unit.store(true, Ordering::SeqCst);
                    true
                }
                None => false,
            });
        };
        if let Err(e) = ctrlc::set_handler(handler) {
            tracing::warn!(error = %e, "Ctrl-C handler not installed");
        }
        flag
    })
    .clone()
}

/// A stop flag of one training of a sweep: set by Ctrl-C (as [`interrupt_flag`]) or by the
/// sweep, to pause the training at its next checkpoint ([`train_until`]).
pub fn unit_stop_flag() -> Arc<AtomicBool> {
    let process = interrupt_flag();
    let flag = Arc::new(AtomicBool::new(process.load(Ordering::SeqCst)));
    let mut flags = unit_flags().lock().unwrap_or_else(|e| e.into_inner());
    flags.retain(|w| w.strong_count() > 0);
    flags.push(Arc::downgrade(&flag));
    flag
}

/// Writes per-window errors (trace, t, true and predicted position, error, predicted σ).
pub fn write_errors(path: &Path, ev: &Evaluation) -> Result<()> {
    let mut s = String::from("trace,end,x_true,y_true,x_pred,y_pred,error_m,sd_x_m,sd_y_m,rho\n");
    for (k, ((r, t), p)) in ev.refs.iter().zip(&ev.truth).zip(&ev.pred).enumerate() {
        let e = magcore::geometry::distance(*p, *t);
        let unc = ev
            .estimates
            .as_ref()
            .and_then(|v| v.get(k))
            .map_or(",,".to_string(), |u| {
                format!("{:.3},{:.3},{:.4}", u.sd_m[0], u.sd_m[1], u.rho)
            });
        s.push_str(&format!(
            "{},{},{:.3},{:.3},{:.3},{:.3},{:.4},{unc}\n",
            ev.set.trace_ids[r.trace], r.end, t[0], t[1], p[0], p[1], e
        ));
    }
    magcore::durable::write_atomic(path, s.as_bytes())?;
    Ok(())
}
