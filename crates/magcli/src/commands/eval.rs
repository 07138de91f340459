//! `magcli eval`: the test metrics of a trained model, optionally on other data or rotated.
use std::path::Path;

use anyhow::{Context, Result};
use magcore::features::FeatureSet;
use magcore::pipeline::Prepared;
use magcore::rotation::RotationSpec;
use magnet_model::Localizer;
use magnet_model::uncertainty::HeadFitConfig;
use serde_json::json;

use crate::cli::{DataArgs, EvalArgs};
use crate::evaluate;
use crate::exit::usage;
use crate::job::{self, TrainJob};
use crate::settings::parse;

/// Runs `magcli eval`.
pub fn run(a: &EvalArgs) -> Result<()> {
    if a.fit_uncertainty {
        // A stale or malformed head must not stop its own replacement.
        let old = a.model.join(magnet_model::uncertainty::UNCERTAINTY_FILE);
        if old.exists() {
            std::fs::remove_file(&old).with_context(|| format!("removing {}", old.display()))?;
        }
    }
    let mut loc = Localizer::load(&a.model)
        .with_context(|| format!("loading model {}", a.model.display()))?;
    if let Some(f) = &a.features {
        loc.check_features(parse::<FeatureSet>("--features", f)?)?;
    }
    let rot: RotationSpec = parse("--rotation", &a.rotation)?;
    let mut job = TrainJob::read(&a.model, "--model")?;
    if a.source.data_dir.is_some() {
        job.data_dir = a.source.data_dir.clone();
    }
    let pipeline = *loc.pipeline();
    let (test, train, label) = if a.source.data.is_some() {
        let source = DataArgs {
            data_dir: job.data_dir.clone(),
            ..a.source.clone()
        };
        let loaded = crate::data::load(&source)?;
        (job::prepare(&pipeline, &loaded)?, None, loaded.label)
    } else {
        if let Some(b) = &a.source.building {
            job.building = Some(b.clone());
        }
        let mut source = job.source();
        source.magpie_dir = a.source.magpie_dir.clone();
        let loaded = crate::data::load(&source)?;
        let prepared = job::prepare(&pipeline, &loaded)?;
        let ids: Vec<String> = prepared.iter().map(|p| p.id.clone()).collect();
        let split = loaded.split(&job.split, &ids, job.train.seed)?;
        eprintln!("{}", loaded.describe_split(&job.split, &split, &ids)?);
        let part = |idx: &[usize]| -> Vec<_> { idx.iter().map(|&i| prepared[i].clone()).collect() };
        if a.fit_uncertainty {
            loc = fit_uncertainty(loc, &job, &part(&split.val), &a.model)?;
        }
        (part(&split.test), Some(part(&split.train)), loaded.label)
    };
    let ev = evaluate::evaluate(&loc, &test, &rot, a.seed, job.test_stride)?;
    let mean_guess = mean_guess(&loc, train.as_deref(), &ev)?;
    let trained = std::fs::read_to_string(a.model.join("metrics.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .unwrap_or_default();
    let (epochs, best_epoch) = (&trained["epochs"], &trained["best_epoch"]);
    let unc = evaluate::calibration(&loc, &ev);
    let m = json!({
        "uncertainty": unc,
        "test_mae_m": ev.stats.mae_m,
        "test_mae_lo_m": ev.mae_ci.map(|c| c.lo),
        "test_mae_hi_m": ev.mae_ci.map(|c| c.hi),
        "test_n_traces": ev.set.len(),
        "interval": evaluate::interval_rule(),
        "test_median_m": ev.stats.median_m,
        "test_p90_m": ev.stats.p90_m,
        "test_p95_m": ev.stats.p95_m,
        "test_n_windows": ev.stats.n,
        "mean_guess_mae_m": mean_guess,
        "epochs": epochs,
        "best_epoch": best_epoch,
        "stopped_early": trained["stopped_early"],
        "rotation": rot.to_string(),
        "data": label,
    });
    if a.json {
        println!("{}", serde_json::to_string(&m)?);
    } else {
        let trained = match (epochs.as_u64(), best_epoch.as_u64()) {
            (Some(e), Some(b)) => format!("{e} epochs (best {b})"),
            _ => "epochs unknown".into(),
        };
        println!(
            "{label}: MAE {} (median {:.2}, p90 {:.2}, {} windows, {} traces), rotation {rot}, mean-position guess {mean_guess:.2} m, model trained {trained}",
            evaluate::mae_text(ev.stats.mae_m, ev.mae_ci),
            ev.stats.median_m,
            ev.stats.p90_m,
            ev.stats.n,
            ev.set.len(),
        );
        if let Some(u) = &unc {
            println!("{}", u.summary());
        }
    }
    Ok(())
}

/// The mean-position guess's MAE on the evaluated windows: the training traces' mean
/// position when they are known (the run's own split), else the normalizer's.
fn mean_guess(
    loc: &Localizer,
    train: Option<&[Prepared]>,
    ev: &evaluate::Evaluation,
) -> Result<f64> {
    Ok(match train {
        Some(tr) => {
            let set = loc.pipeline().sequences(tr, &RotationSpec::None, 0)?;
            evaluate::baselines(&set, loc.window(), ev)?
                .mean_guess
                .mae_m
        }
        None => {
            let nz = loc.normalizer();
            let errs: Vec<f64> = ev
                .truth
                .iter()
                .map(|t| magcore::geometry::distance(*t, nz.pos_mean))
                .collect();
            errs.iter().sum::<f64>() / errs.len().max(1) as f64
        }
    })
}

/// Fits the uncertainty head on the validation traces `val`, writes it into the run
/// directory and returns the network with it.
fn fit_uncertainty(
    loc: Localizer,
    job: &TrainJob,
    val: &[Prepared],
    run_dir: &Path,
) -> Result<Localizer> {
    let set = loc.pipeline().sequences(val, &RotationSpec::None, 0)?;
    let refs = set.windows(job.train.window, None);
    if refs.is_empty() {
        return Err(usage(format!(
            "--fit-uncertainty: the run's split has no validation window ({} validation traces)",
            val.len()
        )));
    }
    let head = loc.fit_uncertainty(&set, &refs, HeadFitConfig::default())?;
    head.save(run_dir)?;
    Ok(loc.with_uncertainty(Some(head))?)
}
