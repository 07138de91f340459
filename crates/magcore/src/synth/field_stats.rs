//! Along-corridor statistics of a building's field: the mean, σ and the 1/e
//! autocorrelation length of |B| and of each world component (east, north, up), sampled
//! every [`STEP_M`] along the corridor axes ([`along_corridors`]), and the pooled estimator
//! behind them ([`series_stats`], usable on any uniformly sampled series, e.g. |B| along
//! recorded walks resampled by distance).
//!
//! These are the figures the physics notes compare with the real floors
//! (`docs/synthetic-data-physics.md` §2 and §10: σ|B| and the lag where the autocorrelation
//! of |B| along the track falls below 1/e). Along the corridor axes they differ a little
//! from those along the walks (which wander up to about half a metre off the axis and
//! weight corridors by how often they are walked): the default `sim-csl` has a 1/e length
//! of 3.5 m along its axes and 3.3 m along its walks.
use nalgebra::Vector3;

use super::building::Building;
use super::field::Field;
use crate::error::{Error, Result};
use crate::geometry::distance;

/// Spacing of the samples along the corridor axes, metres.
pub const STEP_M: f64 = 0.05;

/// Longest lag searched for the 1/e length, metres.
pub const MAX_LAG_M: f64 = 20.0;

/// Mean, standard deviation and 1/e autocorrelation length of one quantity sampled at a
/// uniform spacing along several lines (pooled over the lines).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeriesStats {
    /// Mean over all samples, in the quantity's unit.
    pub mean: f64,
    /// Standard deviation about that mean (population form), in the quantity's unit.
    pub sd: f64,
    /// The smallest lag at which the pooled autocorrelation falls below 1/e, metres
    /// (a multiple of the spacing); `None` when it does not within the longest lag.
    pub corr_len_m: Option<f64>,
}

/// The statistics of `series` (each sampled every `step_m` metres), pooled: one mean and
/// variance over all samples, and the autocorrelation at lag k as the mean of
/// `(s[i] - mean)(s[i + k] - mean)` over every pair within a series, over the variance; the
/// 1/e length is the first lag (up to `max_lag_m`) where it falls below 1/e. `None` with
/// fewer than 2 samples, a spacing that is not positive and finite, or a non-finite sample.
///
/// ```
/// use magcore::synth::field_stats::series_stats;
/// // A cosine of period 8 m sampled every 0.1 m: correlation cos(2π s / 8) < 1/e from 1.53 m.
/// let s: Vec<f64> = (0..4000).map(|i| (std::f64::consts::TAU * i as f64 * 0.1 / 8.0).cos()).collect();
/// let st = series_stats(&[s], 0.1, 20.0).unwrap();
/// assert!((st.sd - 0.5f64.sqrt()).abs() < 1e-3);
/// assert_eq!(st.corr_len_m.map(|l| (l * 10.0).round() / 10.0), Some(1.6));
/// ```
pub fn series_stats(series: &[Vec<f64>], step_m: f64, max_lag_m: f64) -> Option<SeriesStats> {
    let n: usize = series.iter().map(Vec::len).sum();
    let finite = series.iter().flatten().all(|v| v.is_finite());
    if n < 2 || !finite || !(step_m > 0.0 && step_m.is_finite()) {
        return None;
    }
    let mean = series.iter().flatten().sum::<f64>() / n as f64;
    let var = series
        .iter()
        .flatten()
        .map(|v| (v - mean).powi(2))
        .sum::<f64>()
        / n as f64;
    let max_lag = if max_lag_m.is_finite() && max_lag_m > 0.0 {
        (max_lag_m / step_m).round() as usize
    } else {
        0
    };
    let mut corr_len_m = None;
    for lag in 1..max_lag {
        let (mut acc, mut count) = (0.0, 0usize);
        for s in series {
            for i in 0..s.len().saturating_sub(lag) {
                acc += (s[i] - mean) * (s[i + lag] - mean);
                count += 1;
            }
        }
        if count == 0 || var <= 0.0 {
            break;
        }
        if acc / count as f64 / var < (-1.0f64).exp() {
            corr_len_m = Some(lag as f64 * step_m);
            break;
        }
    }
    Some(SeriesStats {
        mean,
        sd: var.sqrt(),
        corr_len_m,
    })
}

/// The field along a building's corridor axes at one height.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CorridorStats {
    /// Height of the samples, metres.
    pub height_m: f64,
    /// Number of straight runs sampled (collinear corridors meeting end to end form one).
    pub runs: usize,
    /// Total length of the runs, metres.
    pub length_m: f64,
    /// |B|, µT.
    pub magnitude_ut: SeriesStats,
    /// B east (world x), µT.
    pub east_ut: SeriesStats,
    /// B north (world y), µT.
    pub north_ut: SeriesStats,
    /// B up (world z), µT.
    pub up_ut: SeriesStats,
}

/// The static field of `field` sampled every [`STEP_M`] along the axes of `building`'s
/// corridors at height `z_m` (each straight run of collinear corridors is one series, so
/// lags span junctions where the corridor goes straight on): σ and 1/e length (up to
/// [`MAX_LAG_M`]) of |B| and of each world ENU component, by [`series_stats`]. Hand height
/// is [`Field::z_ref_m`].
///
/// ```
/// use magcore::synth::{along_corridors, generate, Preset};
/// let mut cfg = Preset::SimCsl.config();
/// cfg.walks = 1;
/// cfg.walk_duration_s = [5.0, 5.0];
/// let data = generate(&cfg, Preset::SimCsl.default_seed()).unwrap();
/// let st = along_corridors(&data.building, &data.field, data.field.z_ref_m()).unwrap();
/// assert!((4.0..9.0).contains(&st.magnitude_ut.sd));
/// assert!(st.magnitude_ut.corr_len_m.is_some_and(|l| (2.0..5.5).contains(&l)));
/// ```
pub fn along_corridors(building: &Building, field: &Field, z_m: f64) -> Result<CorridorStats> {
    if !z_m.is_finite() {
        return Err(Error::config("z_m", "must be a finite height in metres"));
    }
    let runs = straight_runs(building);
    let sample = |r: usize| -> Vec<Vector3<f64>> {
        let (a, b) = runs[r];
        let n = (distance(a, b) / STEP_M).floor() as usize + 1;
        let len = distance(a, b).max(1e-12);
        (0..n)
            .map(|i| {
                let u = (i as f64 * STEP_M / len).min(1.0);
                let p = Vector3::new(a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1]), z_m);
                field.b_ut(p)
            })
            .collect()
    };
    let values: Vec<Vec<Vector3<f64>>> = super::parallel_map(runs.len(), 4, sample)
        .into_iter()
        .collect::<Option<_>>()
        .ok_or_else(|| Error::data("", "a field sampling thread failed"))?;
    let stats = |f: &dyn Fn(&Vector3<f64>) -> f64| {
        let series: Vec<Vec<f64>> = values.iter().map(|s| s.iter().map(f).collect()).collect();
        series_stats(&series, STEP_M, MAX_LAG_M).ok_or_else(|| {
            Error::data(
                "",
                format!(
                    "building `{}`: too few finite field samples along the corridors",
                    building.name
                ),
            )
        })
    };
    Ok(CorridorStats {
        height_m: z_m,
        runs: runs.len(),
        length_m: runs.iter().map(|(a, b)| distance(*a, *b)).sum(),
        magnitude_ut: stats(&|b| b.norm())?,
        east_ut: stats(&|b| b.x)?,
        north_ut: stats(&|b| b.y)?,
        up_ut: stats(&|b| b.z)?,
    })
}

/// The corridors joined into straight runs: a corridor continues into the one that leaves
/// its end node in the same direction. Each run as its two end points.
fn straight_runs(building: &Building) -> Vec<([f64; 2], [f64; 2])> {
    let dir = |a: [f64; 2], b: [f64; 2]| {
        let l = distance(a, b).max(1e-12);
        [(b[0] - a[0]) / l, (b[1] - a[1]) / l]
    };
    let nodes = &building.nodes;
    let mut used = vec![false; building.corridors.len()];
    let mut runs = Vec::new();
    for first in 0..building.corridors.len() {
        if used[first] {
            continue;
        }
        used[first] = true;
        let c = &building.corridors[first];
        let (mut start, mut end) = (c.a, c.b);
        // Forward from `end`, then backward from `start` (direction reversed).
        for forward in [true, false] {
            loop {
                let (from, towards) = if forward { (start, end) } else { (end, start) };
                let d = dir(nodes[from], nodes[towards]);
                let next = building.corridors.iter().enumerate().find(|(k, c)| {
                    let other = if c.a == towards { c.b } else { c.a };
                    let e = dir(nodes[towards], nodes[other]);
                    !used[*k]
                        && (c.a == towards || c.b == towards)
                        && (d[0] * e[1] - d[1] * e[0]).abs() < 1e-9
                        && d[0] * e[0] + d[1] * e[1] > 0.0
                });
                let Some((k, c)) = next else { break };
                used[k] = true;
                let other = if c.a == towards { c.b } else { c.a };
                if forward {
                    end = other;
                } else {
                    start = other;
                }
            }
        }
        runs.push((nodes[start], nodes[end]));
    }
    runs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn collinear_corridors_join_into_runs_covering_the_network() {
        let b = Building::for_tests(5);
        let runs = straight_runs(&b);
        let total: f64 = runs.iter().map(|(a, q)| distance(*a, *q)).sum();
        assert!((total - b.network_length_m()).abs() < 1e-6, "{total}");
        assert!(runs.len() < b.corridors.len(), "{} runs", runs.len());
        // The perimeter's sides are straight runs of the building's full width or height.
        let longest = runs
            .iter()
            .map(|(a, q)| distance(*a, *q))
            .fold(0.0, f64::max);
        assert!(
            (longest - (b.footprint_m[0] - 5.0)).abs() < 1e-6,
            "{longest}"
        );
    }

    #[test]
    fn white_noise_decorrelates_within_one_step_and_a_constant_has_no_length() {
        let mut x = 0.3f64;
        let noise: Vec<f64> = (0..5000)
            .map(|_| {
                x = (x * 3.999 * (1.0 - x)).fract();
                x
            })
            .collect();
        let st = series_stats(&[noise], 0.1, 20.0).unwrap();
        assert_eq!(st.corr_len_m, Some(0.1));
        let flat = series_stats(&[vec![2.0; 100]], 0.1, 20.0).unwrap();
        assert_eq!((flat.mean, flat.sd, flat.corr_len_m), (2.0, 0.0, None));
        assert!(series_stats(&[vec![1.0]], 0.1, 20.0).is_none());
        assert!(series_stats(&[vec![1.0, f64::NAN]], 0.1, 20.0).is_none());
        assert!(series_stats(&[vec![1.0, 2.0]], 0.0, 20.0).is_none());
    }

    #[test]
    fn a_uniform_field_has_no_spread_and_no_length_over_the_whole_network() {
        let b = Building::for_tests(5);
        let params = crate::synth::FieldParams {
            coarse: crate::synth::FeatureScale {
                length_m: 2.5,
                sigma_ut: 0.0,
                count: 0,
            },
            fine: crate::synth::FeatureScale {
                length_m: 0.8,
                sigma_ut: 0.0,
                count: 0,
            },
            sigma_jitter_ut: 0.0,
            offset_sigma_ut: 0.0,
            column_moment_am2: 0.0,
            column_remanent_am2: 0.0,
            elevator_moment_am2: [0.0, 0.0],
            stair_moment_am2: [0.0, 0.0],
            ..Default::default()
        };
        let rng = &mut <crate::synth::SimRng as rand::SeedableRng>::seed_from_u64(1);
        let f = crate::synth::Field::new(&params, &b, rng).unwrap();
        let st = along_corridors(&b, &f, 1.1).unwrap();
        let b0 = nalgebra::Vector3::from(params.b0_enu_ut);
        assert!((st.magnitude_ut.mean - b0.norm()).abs() < 1e-9);
        for (s, v) in [(st.east_ut, b0.x), (st.north_ut, b0.y), (st.up_ut, b0.z)] {
            assert!((s.mean - v).abs() < 1e-9 && s.sd < 1e-9, "{s:?}");
        }
        assert_eq!(st.magnitude_ut.corr_len_m, None);
        assert!((st.length_m - b.network_length_m()).abs() < 1e-6);
        assert_eq!((st.height_m, st.runs), (1.1, straight_runs(&b).len()));
    }

    #[test]
    fn a_non_finite_height_is_an_error_naming_it() {
        let b = Building::for_tests(5);
        let f = crate::synth::Field::new(
            &crate::synth::FieldParams::default(),
            &b,
            &mut <crate::synth::SimRng as rand::SeedableRng>::seed_from_u64(1),
        )
        .unwrap();
        let e = along_corridors(&b, &f, f64::NAN).unwrap_err().to_string();
        assert!(e.contains("z_m"), "{e}");
    }
}
