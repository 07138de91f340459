//! Scoring a trained model on prepared traces, with the baselines reported beside it.
use anyhow::Result;
use magcore::knn::KnnFingerprint;
use magcore::metrics::{ErrorStats, euclidean_errors, mean_position, mean_position_guess};
use magcore::pipeline::Prepared;
use magcore::rotation::RotationSpec;
use magcore::stats::{BOOTSTRAP_RESAMPLES, BOOTSTRAP_SEED, Interval, bootstrap_mae};
use magcore::window::{SequenceSet, WindowConfig, WindowRef};
use magnet_model::Localizer;
use magnet_model::uncertainty::{Calibration, Estimate};
use serde::Serialize;

/// Radius within which a test position counts as covered by the training traces.
pub const COVERED_RADIUS_M: f64 = 3.0;

/// Predictions and their scores on a set of traces.
pub struct Evaluation {
    /// Statistics over all windows.
    pub stats: ErrorStats,
    /// 95 % bootstrap interval of `stats.mae_m` over the test traces ([`mae_interval`]).
    pub mae_ci: Option<Interval>,
    /// The windows (into `set`).
    pub refs: Vec<WindowRef>,
    /// Predicted positions.
    pub pred: Vec<[f64; 2]>,
    /// True positions.
    pub truth: Vec<[f64; 2]>,
    /// The features the model saw (rotated as asked).
    pub set: SequenceSet,
    /// Predictions with their uncertainty, when the model has an uncertainty head.
    pub estimates: Option<Vec<Estimate>>,
}

/// Calibration of the predicted uncertainty on the test windows: the head's covariance and,
/// for comparison, one constant covariance (the validation residuals').
#[derive(Debug, Clone, Serialize)]
pub struct UncertaintyReport {
    /// The uncertainty head.
    pub head: Calibration,
    /// The constant covariance.
    pub constant: Calibration,
}

/// The calibration figures of `ev`, if its model has an uncertainty head.
pub fn calibration(loc: &Localizer, ev: &Evaluation) -> Option<UncertaintyReport> {
    let (est, head) = (ev.estimates.as_ref()?, loc.uncertainty()?);
    let konst: Vec<Estimate> = est.iter().map(|e| head.constant_estimate(e.pos)).collect();
    Some(UncertaintyReport {
        head: Calibration::measure(est, &ev.truth),
        constant: Calibration::measure(&konst, &ev.truth),
    })
}

impl UncertaintyReport {
    /// One line for the terminal.
    pub fn summary(&self) -> String {
        let h = &self.head;
        format!(
            "uncertainty: {:.0} % of truths inside the 68 % ellipse, {:.0} % inside the 95 % (median sigma {:.2} m, NLL {:.2}; constant covariance NLL {:.2})",
            100.0 * h.inside_68,
            100.0 * h.inside_95,
            h.median_sd_m,
            h.mean_nll,
            self.constant.mean_nll
        )
    }
}

/// Runs `loc` on every window (stride `stride`) of `prepared`, rotated by `rot`.
pub fn evaluate(
    loc: &Localizer,
    prepared: &[Prepared],
    rot: &RotationSpec,
    seed: u64,
    stride: usize,
) -> Result<Evaluation> {
    if let Some(p) = prepared.iter().find(|p| p.pos_m.is_none()) {
        return Err(crate::exit::usage(format!(
            "{}: the recording has no ground-truth positions (x, y), which evaluation needs \
             (magcli predict localizes it)",
            p.id
        )));
    }
    let set = loc.pipeline().sequences(prepared, rot, seed)?;
    let refs = set.windows(
        WindowConfig {
            len: loc.window().len,
            stride,
        },
        None,
    );
    if refs.is_empty() {
        anyhow::bail!(crate::exit::UsageError(format!(
            "no window of {} samples fits in the {} evaluation trace(s)",
            loc.window().len,
            prepared.len()
        )));
    }
    let (pred, estimates) = if loc.uncertainty().is_some() {
        let est = loc.estimate_set(&set, &refs)?;
        (est.iter().map(|e| e.pos).collect(), Some(est))
    } else {
        (loc.predict_set(&set, &refs)?, None)
    };
    let truth = set.targets(&refs);
    let stats = ErrorStats::compute(&pred, &truth)?;
    Ok(Evaluation {
        stats,
        mae_ci: mae_interval(&pred, &truth, &refs),
        refs,
        pred,
        truth,
        set,
        estimates,
    })
}

/// The 95 % bootstrap interval of the mean error of `pred` against `truth` on the windows
/// `refs`, resampling their traces ([`bootstrap_mae`]: window-weighted mean,
/// [`BOOTSTRAP_RESAMPLES`] resamples, seed [`BOOTSTRAP_SEED`]).
pub fn mae_interval(pred: &[[f64; 2]], truth: &[[f64; 2]], refs: &[WindowRef]) -> Option<Interval> {
    let traces: Vec<usize> = refs.iter().map(|r| r.trace).collect();
    bootstrap_mae(
        &euclidean_errors(pred, truth),
        &traces,
        BOOTSTRAP_RESAMPLES,
        BOOTSTRAP_SEED,
    )
}

/// How the intervals `*_lo_m`/`*_hi_m` of the reports are computed (in their JSON).
pub fn interval_rule() -> String {
    format!(
        "95 % percentile bootstrap over test traces ({BOOTSTRAP_RESAMPLES} resamples, window-weighted mean, seed {BOOTSTRAP_SEED})"
    )
}

/// `mae ± interval` for the terminal: `1.23 m [1.01-1.50]`.
pub fn mae_text(mae_m: f64, ci: Option<Interval>) -> String {
    match ci {
        Some(ci) => format!("{mae_m:.2} m [{:.2}-{:.2}]", ci.lo, ci.hi),
        None => format!("{mae_m:.2} m"),
    }
}

/// Coverage-aware figures: how far test positions are from the nearest training position.
#[derive(Debug, Clone, Serialize)]
pub struct Coverage {
    /// Share of test windows within [`COVERED_RADIUS_M`] of a training position.
    pub covered_fraction: f64,
    /// MAE over the covered windows (None when none is covered).
    pub covered_mae_m: Option<f64>,
    /// MAE over the uncovered windows.
    pub uncovered_mae_m: Option<f64>,
}

/// Coverage figures of an evaluation against the training positions.
pub fn coverage(train_positions: &[[f64; 2]], ev: &Evaluation) -> Coverage {
    let index = magcore::geometry::NearestIndex::new(train_positions);
    let d: Vec<f64> = ev.truth.iter().map(|&q| index.distance(q)).collect();
    let err = euclidean_errors(&ev.pred, &ev.truth);
    let (mut cs, mut cn, mut us, mut un) = (0.0, 0usize, 0.0, 0usize);
    for (di, e) in d.iter().zip(&err) {
        if *di <= COVERED_RADIUS_M {
            cs += e;
            cn += 1;
        } else {
            us += e;
            un += 1;
        }
    }
    Coverage {
        covered_fraction: if err.is_empty() {
            0.0
        } else {
            cn as f64 / err.len() as f64
        },
        covered_mae_m: (cn > 0).then(|| cs / cn as f64),
        uncovered_mae_m: (un > 0).then(|| us / un as f64),
    }
}

/// The trivial and the classic baselines on the same test windows.
#[derive(Debug, Clone, Serialize)]
pub struct Baselines {
    /// Predict the mean training position everywhere.
    pub mean_guess: ErrorStats,
    /// 95 % bootstrap interval of its MAE over the test traces.
    pub mean_guess_ci: Option<Interval>,
    /// k-NN fingerprint matching of windows (k = 5), when it could be fitted.
    pub knn: Option<ErrorStats>,
    /// 95 % bootstrap interval of its MAE over the test traces.
    pub knn_ci: Option<Interval>,
}

/// Scores the baselines: `train` are the training traces' features (unrotated).
pub fn baselines(train: &SequenceSet, window: WindowConfig, ev: &Evaluation) -> Result<Baselines> {
    let train_refs = train.windows(window, None);
    let targets = train.targets(&train_refs);
    let mean_guess = mean_position_guess(&targets, &ev.truth)?;
    let mean_guess_ci = mean_position(&targets)
        .and_then(|m| mae_interval(&vec![m; ev.truth.len()], &ev.truth, &ev.refs));
    let (knn, knn_ci) = match KnnFingerprint::fit(train, &train_refs, window.len, 5, 10) {
        Ok(k) => {
            let pred = k.predict(&ev.set, &ev.refs)?;
            let ci = mae_interval(&pred, &ev.truth, &ev.refs);
            (Some(ErrorStats::compute(&pred, &ev.truth)?), ci)
        }
        Err(e) => {
            tracing::warn!(error = %e, "k-NN baseline skipped");
            (None, None)
        }
    };
    Ok(Baselines {
        mean_guess,
        mean_guess_ci,
        knn,
        knn_ci,
    })
}
