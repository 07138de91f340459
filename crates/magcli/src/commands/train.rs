//! `magcli train`: train a network, then report its test error beside the baselines.
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::Instant;

use anyhow::{Context, Result};
use magcore::rotation::RotationSpec;
use magnet_model::Localizer;
use serde_json::json;

use crate::cli::TrainArgs;
use crate::data::Loaded;
use crate::evaluate::{self, Coverage};
use crate::exit::usage;
use crate::job::{self, TrainJob};
use crate::rundir;
use magcore::pipeline::Prepared;
use magcore::split::Split;

/// Name of the resolved job inside a run directory.
pub const JOB_FILE: &str = "job.json";

/// Runs `magcli train`.
pub fn run(a: &TrainArgs) -> Result<()> {
    let (job, dir) = match &a.resume {
        Some(dir) => {
            let text = std::fs::read_to_string(dir.join(JOB_FILE)).map_err(|e| {
                usage(format!(
                    "--resume {}: not a run directory ({JOB_FILE}: {e})",
                    dir.display()
                ))
            })?;
            let mut job: TrainJob = serde_json::from_str(&text)
                .with_context(|| format!("reading {}", dir.join(JOB_FILE).display()))?;
            job.train.resume = true;
            (job, dir.clone())
        }
        None => {
            let job = TrainJob::resolve(a)?;
            (job, PathBuf::new())
        }
    };
    let outcome = run_job(
        &job,
        if a.resume.is_some() {
            Some(&dir)
        } else {
            a.out.as_deref()
        },
        a.json,
    )?;
    if a.json {
        println!("{}", serde_json::to_string(&outcome)?);
    }
    Ok(())
}

/// Trains and evaluates one job; returns the metrics written to `RUN_DIR/metrics.json`.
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
    let split = job::split(&job.split, &loaded, &ids, job.train.seed)?;
    train_on(job, &loaded, &prepared, &split, &dir, quiet_stdout)
}

/// Trains `job` on already prepared traces and a split, evaluates on the test traces, writes
/// the run directory `dir`; returns the metrics.
pub fn train_on(
    job: &TrainJob,
    loaded: &Loaded,
    prepared: &[Prepared],
    split: &Split,
    dir: &Path,
    quiet_stdout: bool,
) -> Result<serde_json::Value> {
    let dir = dir.to_path_buf();
    let ids: Vec<String> = prepared.iter().map(|p| p.id.clone()).collect();
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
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
        &dir,
        "train",
        serde_json::to_value(job)?,
        job.train.seed,
        json!({"label": loaded.label, "dataset": loaded.dataset, "fingerprint": loaded.fingerprint, "traces": ids.len(),
               "train": split.train.len(), "val": split.val.len(), "test": split.test.len()}),
    )?;
    rundir::log(
        &dir,
        &format!(
            "train {} traces, val {}, test {}",
            split.train.len(),
            split.val.len(),
            split.test.len()
        ),
    );

    let stop = interrupt_flag();
    let pb = crate::progress::bar(job.train.epochs as u64, "training");
    let log_dir = dir.clone();
    let started = Instant::now();
    let mut on_epoch = |r: &magnet_model::train::EpochReport| {
        pb.set_position(r.epoch as u64);
        let val = r.val_mae_m.map_or("-".into(), |v| format!("{v:.2} m"));
        let line = format!(
            "epoch {:>3}/{}: loss {:.4}, train {:.2} m, val {val}, {:.0} windows/s{}",
            r.epoch,
            r.epochs,
            r.train_loss,
            r.train_mae_m,
            r.windows_per_s,
            if r.is_best { " *" } else { "" }
        );
        pb.set_prefix(format!("val {val}"));
        tracing::info!("{line}");
        rundir::log(&log_dir, &line);
    };
    let outcome = magnet_model::train::train(
        &job.train,
        &job.pipeline,
        prepared,
        split,
        &dir,
        &mut on_epoch,
        &stop,
    )?;
    pb.finish_and_clear();
    let train_seconds = started.elapsed().as_secs_f64();
    if outcome.interrupted {
        eprintln!(
            "interrupted after {} epochs; continue with: magcli train --resume {}",
            outcome.epochs_done,
            dir.display()
        );
    }

    let loc = Localizer::load(&dir)?;
    let test: Vec<_> = split.test.iter().map(|&i| prepared[i].clone()).collect();
    let train_traces: Vec<_> = split.train.iter().map(|&i| prepared[i].clone()).collect();
    let ev = evaluate::evaluate(&loc, &test, &RotationSpec::None, 0, job.test_stride)?;
    let train_set = job
        .pipeline
        .sequences(&train_traces, &RotationSpec::None, 0)?;
    let base = evaluate::baselines(&train_set, job.train.window, &ev)?;
    let train_pos: Vec<[f64; 2]> = train_traces
        .iter()
        .flat_map(|p| p.pos_m.iter().copied())
        .collect();
    let cov: Coverage = evaluate::coverage(&train_pos, &ev);
    write_errors(&dir.join("test_errors.csv"), &ev)?;
    let unc = evaluate::calibration(&loc, &ev);
    let m = json!({
        "test_mae_m": ev.stats.mae_m,
        "test_median_m": ev.stats.median_m,
        "test_p90_m": ev.stats.p90_m,
        "test_p95_m": ev.stats.p95_m,
        "test_mae_x_m": ev.stats.mae_x_m,
        "test_mae_y_m": ev.stats.mae_y_m,
        "test_n_windows": ev.stats.n,
        "mean_guess_mae_m": base.mean_guess.mae_m,
        "knn_mae_m": base.knn.as_ref().map(|k| k.mae_m),
        "covered_fraction": cov.covered_fraction,
        "test_covered_mae_m": cov.covered_mae_m,
        "test_uncovered_mae_m": cov.uncovered_mae_m,
        "uncertainty": unc,
        "val_mae_m": outcome.best_mae_m,
        "best_epoch": outcome.best_epoch,
        "epochs": outcome.epochs_done,
        "stopped_early": outcome.stopped_early,
        "interrupted": outcome.interrupted,
        "train_seconds": train_seconds,
        "features": job.pipeline.features.name(),
        "model": job.train.arch.name(),
        "train_rotation": job.train.train_rotation.to_string(),
        "seed": job.train.seed,
        "run_dir": dir.display().to_string(),
    });
    rundir::write_json(&dir.join("metrics.json"), &m)?;
    let summary = format!(
        "test MAE {:.2} m (median {:.2}, p90 {:.2}, {} windows) | mean-position guess {:.2} m | kNN {} | {} epochs in {:.0} s -> {}",
        ev.stats.mae_m,
        ev.stats.median_m,
        ev.stats.p90_m,
        ev.stats.n,
        base.mean_guess.mae_m,
        base.knn
            .as_ref()
            .map_or("-".into(), |k| format!("{:.2} m", k.mae_m)),
        outcome.epochs_done,
        train_seconds,
        dir.display()
    );
    rundir::log(&dir, &summary);
    if let Some(u) = &unc {
        rundir::log(&dir, &u.summary());
    }
    if !quiet_stdout {
        println!("{summary}");
        if let Some(u) = &unc {
            println!("{}", u.summary());
        }
    }
    Ok(m)
}

/// The process's Ctrl-C flag: set by the first Ctrl-C, watched by every training (sweeps train
/// many, some at once, and a process can install only one handler).
pub fn interrupt_flag() -> Arc<AtomicBool> {
    static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        let f = flag.clone();
        if let Err(e) = ctrlc::set_handler(move || f.store(true, Ordering::SeqCst)) {
            tracing::warn!(error = %e, "Ctrl-C handler not installed");
        }
        flag
    })
    .clone()
}

/// Writes per-window errors (trace, t, true and predicted position, error).
pub fn write_errors(path: &Path, ev: &evaluate::Evaluation) -> Result<()> {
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
