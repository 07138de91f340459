//! The error curves of a sweep over σ (mean and seed band) and where one curve crosses another.
use std::collections::BTreeMap;

use super::{Row, Scenario};
use crate::features::FeatureSet;

/// The MAEs of (scenario, features, model) by σ (sorted), at the angles measured with every
/// seed of the curve (a finer grid run with fewer seeds would otherwise mix seed sets along
/// the curve).
fn by_sigma(
    rows: &[Row],
    scenario: Scenario,
    features: FeatureSet,
    model: &str,
) -> Vec<(f64, Vec<f64>)> {
    let mut by: BTreeMap<u64, (f64, Vec<f64>)> = BTreeMap::new();
    for r in rows
        .iter()
        .filter(|r| r.scenario == scenario && r.features == features && r.model == model)
    {
        by.entry((r.sigma * 1000.0).round() as u64)
            .or_insert((r.sigma, Vec::new()))
            .1
            .push(r.mae_m);
    }
    let full = by.values().map(|e| e.1.len()).max().unwrap_or(0);
    by.into_values().filter(|e| e.1.len() == full).collect()
}

/// Mean MAE over seeds of (scenario, features, model) as a function of σ, sorted by σ, at
/// the angles measured with every seed of the curve.
pub fn curve(
    rows: &[Row],
    scenario: Scenario,
    features: FeatureSet,
    model: &str,
) -> Vec<(f64, f64)> {
    by_sigma(rows, scenario, features, model)
        .into_iter()
        .map(|(sigma, v)| (sigma, v.iter().sum::<f64>() / v.len() as f64))
        .collect()
}

/// The seed range of [`curve`]: `(σ, lowest MAE, highest MAE)` over the seeds at each of its
/// angles (the band plots draw around the mean).
///
/// ```
/// use magcore::FeatureSet;
/// use magcore::sweep::{curve_band, Row, Scenario};
/// let row = |seed: u64, mae_m: f64| Row {
///     scenario: Scenario::Fix, features: FeatureSet::Raw, model: "s".into(), sigma: 5.0, seed,
///     mae_m, median_m: mae_m, p90_m: mae_m, n_windows: 1, mae_lo_m: None, mae_hi_m: None,
///     epochs: None,
/// };
/// assert_eq!(curve_band(&[row(0, 2.0), row(1, 3.0)], Scenario::Fix, FeatureSet::Raw, "s"), vec![(5.0, 2.0, 3.0)]);
/// ```
pub fn curve_band(
    rows: &[Row],
    scenario: Scenario,
    features: FeatureSet,
    model: &str,
) -> Vec<(f64, f64, f64)> {
    by_sigma(rows, scenario, features, model)
        .into_iter()
        .map(|(sigma, v)| {
            let (lo, hi) = min_max(&v);
            (sigma, lo, hi)
        })
        .collect()
}

/// The smallest and largest value (`(inf, -inf)` for none).
pub(super) fn min_max(v: &[f64]) -> (f64, f64) {
    v.iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        })
}

/// The value of the piecewise linear curve `c` (sorted by σ) at `s`, held constant beyond
/// its ends; NaN for an empty curve.
fn interpolate(c: &[(f64, f64)], s: f64) -> f64 {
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

/// Where a curve first reaches another (linear between grid points).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crossing {
    /// The angle σ in degrees.
    pub sigma_deg: f64,
    /// The raw (3D) curve's error there, metres.
    pub raw_mae_m: f64,
    /// The invariant (2D) curve's error there, metres.
    pub inv_mae_m: f64,
}

/// The first σ where `raw` reaches `inv` (both sorted by σ), interpolated linearly between
/// grid points; the first angle of `raw` when it starts at or above `inv`.
pub fn crossing(raw: &[(f64, f64)], inv: &[(f64, f64)]) -> Option<Crossing> {
    let inv_at = |s: f64| -> f64 { interpolate(inv, s) };
    let at = |s: f64, raw_mae_m: f64| Crossing {
        sigma_deg: s,
        raw_mae_m,
        inv_mae_m: inv_at(s),
    };
    let first = raw.first()?;
    if first.1 >= inv_at(first.0) {
        return Some(at(first.0, first.1));
    }
    raw.windows(2).find_map(|w| {
        let (d0, d1) = (w[0].1 - inv_at(w[0].0), w[1].1 - inv_at(w[1].0));
        (d0 < 0.0 && d1 >= 0.0).then(|| {
            let s = w[0].0 + d0 / (d0 - d1) * (w[1].0 - w[0].0);
            at(s, interpolate(raw, s))
        })
    })
}
