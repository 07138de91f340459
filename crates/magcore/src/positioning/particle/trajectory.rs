//! Scores of one estimated trajectory against its ground truth: mean error, time to first
//! fix, error after it and over the samples the training traces cover.
use serde::{Deserialize, Serialize};

use super::bad_input;
use crate::error::Result;

/// Errors of one estimated trajectory.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Default)]
pub struct TrajectoryMetrics {
    /// Samples scored.
    pub samples: usize,
    /// Mean error over all samples, m.
    pub mean_m: f64,
    /// Time to first fix: the first sample time t such that the error stays below
    /// `fix_radius_m` at every sample in [t, t + hold_s], a window that must end inside the
    /// trace; `None` when that never happens.
    pub ttff_s: Option<f64>,
    /// Samples from the first fix on.
    pub after_fix_samples: usize,
    /// Mean error over those samples (later divergences included), m.
    pub after_fix_mean_m: Option<f64>,
    /// Samples whose true position is "covered" (e.g. within 3 m of a training position).
    pub covered_samples: usize,
    /// Mean error over the covered samples, m.
    pub covered_mean_m: Option<f64>,
}

/// Scores `pred` against `truth` at times `t_s`; `covered[i]` flags samples for the covered
/// subset. See [`TrajectoryMetrics`] for the definitions. Errors on mismatched lengths.
pub fn trajectory_metrics(
    t_s: &[f64],
    pred: &[[f64; 2]],
    truth: &[[f64; 2]],
    covered: Option<&[bool]>,
    fix_radius_m: f64,
    hold_s: f64,
) -> Result<TrajectoryMetrics> {
    let n = t_s.len();
    if pred.len() != n || truth.len() != n || covered.is_some_and(|c| c.len() != n) {
        return Err(bad_input(format!(
            "trajectory metrics: {n} times, {} predictions, {} truths",
            pred.len(),
            truth.len()
        )));
    }
    let err: Vec<f64> = pred
        .iter()
        .zip(truth)
        .map(|(p, q)| crate::geometry::distance(*p, *q))
        .collect();
    let mut m = TrajectoryMetrics {
        samples: n,
        ..Default::default()
    };
    if n == 0 {
        return Ok(m);
    }
    m.mean_m = err.iter().sum::<f64>() / n as f64;
    // next_bad[i]: first index >= i whose error is >= the radius (n if none).
    let mut next_bad = vec![n; n + 1];
    for i in (0..n).rev() {
        next_bad[i] = if err[i] >= fix_radius_m {
            i
        } else {
            next_bad[i + 1]
        };
    }
    let t_end = t_s[n - 1];
    let mut j = 0usize;
    for i in 0..n {
        if t_s[i] + hold_s > t_end + 1e-9 {
            break;
        }
        while j < n && t_s[j] <= t_s[i] + hold_s + 1e-9 {
            j += 1;
        }
        // Samples i..j are the window.
        if next_bad[i] >= j {
            m.ttff_s = Some(t_s[i]);
            m.after_fix_samples = n - i;
            m.after_fix_mean_m = Some(err[i..].iter().sum::<f64>() / (n - i) as f64);
            break;
        }
    }
    if let Some(c) = covered {
        let (s, k) = err
            .iter()
            .zip(c)
            .filter(|(_, c)| **c)
            .fold((0.0, 0usize), |(s, k), (e, _)| (s + e, k + 1));
        m.covered_samples = k;
        m.covered_mean_m = (k > 0).then(|| s / k as f64);
    }
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_fix_needs_the_error_to_stay_small_for_the_hold_time() {
        let t: Vec<f64> = (0..100).map(|i| i as f64 * 0.1).collect();
        let truth = vec![[0.0, 0.0]; 100];
        // Error 10 m, then 1 m from 2 s, a 6 m blip at 3 s, 1 m from 3.1 s on.
        let pred: Vec<[f64; 2]> = (0..100)
            .map(|i| match i {
                0..20 => [10.0, 0.0],
                30 => [6.0, 0.0],
                _ => [1.0, 0.0],
            })
            .collect();
        let covered: Vec<bool> = (0..100).map(|i| i >= 50).collect();
        let m = trajectory_metrics(&t, &pred, &truth, Some(&covered), 5.0, 5.0).unwrap();
        assert_eq!(m.ttff_s, Some(3.1));
        assert_eq!(m.after_fix_samples, 69);
        assert!((m.after_fix_mean_m.unwrap() - 1.0).abs() < 1e-12);
        assert!((m.covered_mean_m.unwrap() - 1.0).abs() < 1e-12);
        let m = trajectory_metrics(&t, &pred, &truth, None, 5.0, 20.0).unwrap();
        assert_eq!(m.ttff_s, None);
    }
}
