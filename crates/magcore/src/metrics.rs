//! Position error metrics: Euclidean errors in the (x, y) plane, their mean (the headline
//! "MAE"), percentiles matching numpy, per-axis MAE, RMSE and the error CDF.
//!
//! ```
//! use magcore::metrics::ErrorStats;
//! let truth = [[0.0, 0.0], [1.0, 1.0], [2.0, 0.0]];
//! let pred = [[3.0, 4.0], [1.0, 1.0], [2.0, 1.0]];
//! let s = ErrorStats::compute(&pred, &truth).unwrap();
//! assert_eq!(s.mae_m, 2.0); // (5 + 0 + 1) / 3
//! assert_eq!(s.median_m, 1.0);
//! ```
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// Euclidean distance between each prediction and its truth (pairs beyond the shorter
/// slice are ignored).
pub fn euclidean_errors(pred: &[[f64; 2]], truth: &[[f64; 2]]) -> Vec<f64> {
    pred.iter()
        .zip(truth)
        .map(|(p, t)| (p[0] - t[0]).hypot(p[1] - t[1]))
        .collect()
}

/// numpy's `_lerp`: `a + (b − a)·t`, computed from `b` when `t >= 0.5` (bit-identical to numpy).
fn lerp(a: f64, b: f64, t: f64) -> f64 {
    let d = b - a;
    if t >= 0.5 {
        b - d * (1.0 - t)
    } else {
        a + d * t
    }
}

/// The `q`-th percentile (`0 <= q <= 100`) with linear interpolation, as numpy's default
/// `np.percentile(values, q)`. NaN for an empty slice, a NaN value, or `q` out of range.
///
/// ```
/// use magcore::metrics::percentile;
/// assert_eq!(percentile(&[1.0, 2.0, 3.0, 4.0], 25.0), 1.75);
/// ```
pub fn percentile(values: &[f64], q: f64) -> f64 {
    if values.is_empty() || !(0.0..=100.0).contains(&q) || values.iter().any(|v| v.is_nan()) {
        return f64::NAN;
    }
    let mut v = values.to_vec();
    v.sort_unstable_by(f64::total_cmp);
    percentile_sorted(&v, q)
}

/// [`percentile`] of already sorted, NaN-free, non-empty values.
fn percentile_sorted(v: &[f64], q: f64) -> f64 {
    let n = v.len();
    let h = (n - 1) as f64 * (q / 100.0);
    let lo = (h.floor() as usize).min(n - 1);
    let hi = (lo + 1).min(n - 1);
    lerp(v[lo], v[hi], h - lo as f64)
}

/// Summary of position errors, metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ErrorStats {
    /// Number of positions.
    pub n: usize,
    /// Mean Euclidean error: the headline "MAE".
    pub mae_m: f64,
    /// Median Euclidean error.
    pub median_m: f64,
    /// 90th percentile of the Euclidean error.
    pub p90_m: f64,
    /// 95th percentile of the Euclidean error.
    pub p95_m: f64,
    /// Largest Euclidean error.
    pub max_m: f64,
    /// Mean absolute error in x.
    pub mae_x_m: f64,
    /// Mean absolute error in y.
    pub mae_y_m: f64,
    /// Root mean square Euclidean error.
    pub rmse_m: f64,
}

impl ErrorStats {
    /// Statistics of `pred` against `truth`; errors when they are empty, of different
    /// lengths or not finite.
    pub fn compute(pred: &[[f64; 2]], truth: &[[f64; 2]]) -> Result<ErrorStats> {
        if pred.len() != truth.len() {
            return Err(Error::data(
                "",
                format!(
                    "{} predictions for {} true positions",
                    pred.len(),
                    truth.len()
                ),
            ));
        }
        if pred.is_empty() {
            return Err(Error::data("", "no positions to score"));
        }
        let finite = |p: &[f64; 2]| p[0].is_finite() && p[1].is_finite();
        if let Some(i) = pred.iter().position(|p| !finite(p)) {
            return Err(Error::data(
                "",
                format!("prediction {i} is not finite: {:?}", pred[i]),
            ));
        }
        if let Some(i) = truth.iter().position(|p| !finite(p)) {
            return Err(Error::data(
                "",
                format!("true position {i} is not finite: {:?}", truth[i]),
            ));
        }
        let mut e = euclidean_errors(pred, truth);
        let n = e.len() as f64;
        let mae_m = e.iter().sum::<f64>() / n;
        let rmse_m = (e.iter().map(|x| x * x).sum::<f64>() / n).sqrt();
        let mae_x_m = pred
            .iter()
            .zip(truth)
            .map(|(p, t)| (p[0] - t[0]).abs())
            .sum::<f64>()
            / n;
        let mae_y_m = pred
            .iter()
            .zip(truth)
            .map(|(p, t)| (p[1] - t[1]).abs())
            .sum::<f64>()
            / n;
        e.sort_unstable_by(f64::total_cmp);
        Ok(ErrorStats {
            n: e.len(),
            mae_m,
            median_m: percentile_sorted(&e, 50.0),
            p90_m: percentile_sorted(&e, 90.0),
            p95_m: percentile_sorted(&e, 95.0),
            max_m: e.last().copied().unwrap_or(0.0),
            mae_x_m,
            mae_y_m,
            rmse_m,
        })
    }
}

/// Empirical CDF of errors: `fraction[i]` of the errors are `<= errors_m[i]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ErrorCdf {
    /// Errors, sorted ascending, metres.
    pub errors_m: Vec<f64>,
    /// `(i + 1) / n` for each sorted error.
    pub fraction: Vec<f64>,
}

impl ErrorCdf {
    /// The CDF of `errors` (NaNs are dropped).
    pub fn from_errors(errors: &[f64]) -> ErrorCdf {
        let mut errors_m: Vec<f64> = errors.iter().copied().filter(|e| !e.is_nan()).collect();
        errors_m.sort_unstable_by(f64::total_cmp);
        let n = errors_m.len() as f64;
        let fraction = (1..=errors_m.len()).map(|i| i as f64 / n).collect();
        ErrorCdf { errors_m, fraction }
    }

    /// Fraction of errors `<= x` (0 for an empty CDF).
    pub fn fraction_below(&self, x: f64) -> f64 {
        if self.errors_m.is_empty() {
            return 0.0;
        }
        self.errors_m.partition_point(|&e| e <= x) as f64 / self.errors_m.len() as f64
    }
}

/// The trivial baseline: predict the mean training target everywhere and score it on
/// `test_truth`. Errors when either slice is empty.
pub fn mean_position_guess(
    train_targets: &[[f64; 2]],
    test_truth: &[[f64; 2]],
) -> Result<ErrorStats> {
    if train_targets.is_empty() {
        return Err(Error::data(
            "",
            "no training targets for the mean-position baseline",
        ));
    }
    let n = train_targets.len() as f64;
    let mean = [
        train_targets.iter().map(|p| p[0]).sum::<f64>() / n,
        train_targets.iter().map(|p| p[1]).sum::<f64>() / n,
    ];
    ErrorStats::compute(&vec![mean; test_truth.len()], test_truth)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    // Reference values: numpy's documented examples and, for the rest, this pure-Python
    // transcription of numpy's default ('linear') percentile (numpy is not installed here):
    //
    //   def pct(a, q):
    //       a = sorted(a); n = len(a); h = (n - 1) * (q / 100)
    //       lo = min(int(h // 1), n - 1); hi = min(lo + 1, n - 1); t = h - lo
    //       d = a[hi] - a[lo]
    //       return a[hi] - d * (1 - t) if t >= 0.5 else a[lo] + d * t
    //
    // e.g. pct([10, 7, 4, 3, 2, 1], 50) == 3.5 (numpy docs), pct([1, 2, 3, 4], 25) == 1.75.
    #[test]
    fn percentile_matches_numpy_linear() {
        let cases: &[(&[f64], f64, f64)] = &[
            (&[10.0, 7.0, 4.0, 3.0, 2.0, 1.0], 50.0, 3.5),
            (&[1.0, 2.0, 3.0, 4.0], 25.0, 1.75),
            (&[1.0, 2.0, 3.0, 4.0], 0.0, 1.0),
            (&[1.0, 2.0, 3.0, 4.0], 100.0, 4.0),
            (&[15.0, 20.0, 35.0, 40.0, 50.0], 40.0, 29.0),
            (&[15.0, 20.0, 35.0, 40.0, 50.0], 90.0, 46.0),
            (
                &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0],
                90.0,
                9.1,
            ),
            (
                &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0],
                95.0,
                9.55,
            ),
            (&[3.0], 37.0, 3.0),
            (&[0.5, 0.25], 75.0, 0.4375),
        ];
        for &(v, q, want) in cases {
            let got = percentile(v, q);
            assert!(
                (got - want).abs() < 1e-12,
                "pct({v:?}, {q}) = {got}, numpy {want}"
            );
        }
        assert!(percentile(&[], 50.0).is_nan());
        assert!(percentile(&[1.0], 101.0).is_nan());
        assert!(percentile(&[1.0, f64::NAN], 50.0).is_nan());
    }

    #[test]
    fn stats_report_per_axis_and_rmse() {
        let truth = [[0.0, 0.0]; 4];
        let pred = [[3.0, 4.0], [0.0, 1.0], [-2.0, 0.0], [0.0, 0.0]];
        let s = ErrorStats::compute(&pred, &truth).unwrap();
        assert_eq!(s.n, 4);
        assert_eq!(s.mae_m, 2.0);
        assert_eq!(s.mae_x_m, 1.25);
        assert_eq!(s.mae_y_m, 1.25);
        assert_eq!(s.rmse_m, (30.0f64 / 4.0).sqrt());
        assert_eq!(s.median_m, 1.5);
        assert_eq!(s.max_m, 5.0);
    }

    #[test]
    fn empty_mismatched_or_nonfinite_inputs_are_errors() {
        assert!(ErrorStats::compute(&[], &[]).is_err());
        assert!(ErrorStats::compute(&[[0.0, 0.0]], &[]).is_err());
        assert!(ErrorStats::compute(&[[f64::NAN, 0.0]], &[[0.0, 0.0]]).is_err());
        assert!(mean_position_guess(&[], &[[0.0, 0.0]]).is_err());
    }

    #[test]
    fn mean_guess_predicts_the_training_centroid() {
        let s = mean_position_guess(
            &[[0.0, 0.0], [2.0, 0.0], [1.0, 3.0]],
            &[[1.0, 1.0], [1.0, 2.0]],
        )
        .unwrap();
        assert!((s.mae_m - 0.5).abs() < 1e-12);
    }

    #[test]
    fn cdf_counts_errors_at_most_x() {
        let c = ErrorCdf::from_errors(&[3.0, 1.0, 2.0, 2.0]);
        assert_eq!(c.errors_m, vec![1.0, 2.0, 2.0, 3.0]);
        assert_eq!(c.fraction, vec![0.25, 0.5, 0.75, 1.0]);
        assert_eq!(c.fraction_below(0.5), 0.0);
        assert_eq!(c.fraction_below(2.0), 0.75);
        assert_eq!(c.fraction_below(10.0), 1.0);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn metric_bounds_hold(pts in proptest::collection::vec(((-1e3..1e3f64, -1e3..1e3f64), (-1e3..1e3f64, -1e3..1e3f64)), 1..200)) {
            let pred: Vec<[f64; 2]> = pts.iter().map(|(p, _)| [p.0, p.1]).collect();
            let truth: Vec<[f64; 2]> = pts.iter().map(|(_, t)| [t.0, t.1]).collect();
            let s = ErrorStats::compute(&pred, &truth).unwrap();
            prop_assert!(s.mae_m >= 0.0 && s.median_m >= 0.0);
            prop_assert!(s.median_m <= s.p90_m && s.p90_m <= s.p95_m && s.p95_m <= s.max_m);
            prop_assert!(s.mae_m <= s.rmse_m * (1.0 + 1e-12) && s.rmse_m <= s.max_m * (1.0 + 1e-12));
            prop_assert!(s.mae_x_m.max(s.mae_y_m) <= s.mae_m * (1.0 + 1e-12));
            let cdf = ErrorCdf::from_errors(&euclidean_errors(&pred, &truth));
            prop_assert!(cdf.fraction_below(s.median_m) >= 0.5);
            prop_assert_eq!(cdf.fraction_below(s.max_m), 1.0);
        }
    }
}
