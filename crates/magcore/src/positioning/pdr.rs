//! Pedestrian dead reckoning: steps from the accelerometer, their length, and the walking
//! heading from the attitude (rotation vector) or the gyroscope.
//!
//! **Steps.** The accelerometer magnitude minus its mean is low-passed (zero-phase 2nd-order
//! Butterworth, default 3 Hz); a step is a local maximum above an adaptive threshold (a
//! fraction of the running standard deviation, never below a floor) at least
//! `min_step_interval_s` after the previous one (of two close peaks the larger wins).
//!
//! **Length.** Constant or Weinberg's `K·(a_max − a_min)^(1/4)` over the step's samples.
//!
//! **Heading** (radians, counter-clockwise from the heading frame's x axis, z up): the
//! direction of the device's y axis (top of the screen) projected on the horizontal plane.
//! With an attitude ([`Trace::world_from_device`]) the heading frame is the attitude's world
//! frame (ILC: East-North-Up with magnetic north, so x = east); with the gyroscope only it
//! is the yaw rate about the up axis (`ω·ĝ`, [`crate::gravity`]) integrated from 0 at the
//! first sample. Either way the heading frame differs from a map frame by an unknown
//! rotation: see [`HeadingCalibration`] and [`crate::positioning::particle`].
//!
//! ```
//! use magcore::positioning::pdr::{detect_steps, PdrConfig};
//! use magcore::synth::{generate, Preset};
//! let mut cfg = Preset::SimCsl.config();
//! cfg.walks = 1;
//! cfg.walk_duration_s = [30.0, 30.0];
//! let trace = &generate(&cfg, 3).unwrap().traces[0];
//! let steps = detect_steps(&PdrConfig::default(), trace).unwrap();
//! let cadence = steps.len() as f64 / trace.duration_s();
//! assert!(cadence > 1.5 && cadence < 2.0, "{cadence}");
//! ```
use std::f64::consts::{PI, TAU};

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::gravity::{GravityConfig, estimate_up};
use crate::trace::Trace;

/// How step lengths are computed.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum StepLength {
    /// Every step has the same length, metres.
    Constant {
        /// Step length, m.
        length_m: f64,
    },
    /// Weinberg: `k · (a_max − a_min)^(1/4)` of the filtered magnitude over the step, m.
    Weinberg {
        /// Constant K, m / (m/s²)^(1/4).
        k: f64,
    },
}

/// Where the heading comes from.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum HeadingSource {
    /// Attitude when the trace has one, else the gyroscope.
    #[default]
    Auto,
    /// The yaw of [`Trace::world_from_device`].
    Attitude,
    /// The gyroscope integrated about the up axis.
    Gyro,
}

/// Step detection settings.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct PdrConfig {
    /// Low-pass cutoff of the accelerometer magnitude, Hz.
    pub lowpass_hz: f64,
    /// Shortest time between two steps, s.
    pub min_step_interval_s: f64,
    /// Longest time between two steps of one walking bout, s: a longer gap ends the bout
    /// (the length of the first step after it is taken from the next interval's peak).
    pub max_step_interval_s: f64,
    /// A peak must exceed this fraction of the running standard deviation of the filtered
    /// magnitude.
    pub threshold_sd: f64,
    /// ... and this absolute floor, m/s².
    pub threshold_min_ms2: f64,
    /// Length of the running standard deviation window, s.
    pub threshold_window_s: f64,
    /// Step length model.
    pub step_length: StepLength,
    /// Heading source.
    pub heading: HeadingSource,
    /// Up-vector estimator for the gyroscope heading.
    pub gravity: GravityConfig,
}

impl Default for PdrConfig {
    fn default() -> Self {
        PdrConfig {
            lowpass_hz: 3.0,
            min_step_interval_s: 0.3,
            max_step_interval_s: 1.5,
            threshold_sd: 0.5,
            threshold_min_ms2: 0.4,
            threshold_window_s: 2.0,
            step_length: StepLength::Weinberg { k: 0.35 },
            heading: HeadingSource::Auto,
            gravity: GravityConfig::default(),
        }
    }
}

impl PdrConfig {
    /// Checks the ranges; errors name the key (`pdr.<name>`).
    pub fn check(&self, rate_hz: f64) -> Result<()> {
        let bad = |k: &str, m: String| Err(Error::config(format!("pdr.{k}"), m));
        if !(self.lowpass_hz > 0.0 && self.lowpass_hz < rate_hz / 2.0) {
            return bad(
                "lowpass_hz",
                format!("{} must be in (0, {})", self.lowpass_hz, rate_hz / 2.0),
            );
        }
        if !(self.min_step_interval_s > 0.0 && self.min_step_interval_s < self.max_step_interval_s)
        {
            return bad(
                "min_step_interval_s",
                format!(
                    "{} must be positive and below max_step_interval_s {}",
                    self.min_step_interval_s, self.max_step_interval_s
                ),
            );
        }
        if !(self.threshold_sd >= 0.0 && self.threshold_min_ms2 >= 0.0) {
            return bad("threshold_sd", "thresholds must be >= 0".into());
        }
        if self.threshold_window_s.is_nan() || self.threshold_window_s <= 0.0 {
            return bad("threshold_window_s", "must be positive".into());
        }
        match self.step_length {
            StepLength::Constant { length_m } if !(length_m > 0.0 && length_m < 3.0) => bad(
                "step_length.length_m",
                format!("{length_m} not in (0, 3) m"),
            ),
            StepLength::Weinberg { k } if !(k > 0.0 && k < 3.0) => {
                bad("step_length.k", format!("{k} not in (0, 3)"))
            }
            _ => Ok(()),
        }
    }
}

/// One detected step.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct Step {
    /// Sample index of the step (the acceleration peak).
    pub index: usize,
    /// Time of the step, s.
    pub t_s: f64,
    /// Sample index where the step's interval starts (previous step, or its start).
    pub start_index: usize,
    /// Step length, m.
    pub length_m: f64,
    /// Mean heading over the step's interval, rad, in the heading frame (unwrapped:
    /// continuous from step to step).
    pub heading_rad: f64,
    /// Heading change since the previous step, rad (0 for the first).
    pub dheading_rad: f64,
}

/// Zero-phase 2nd-order Butterworth low-pass of a scalar signal.
fn lowpass_zero_phase(x: &[f64], cutoff_hz: f64, rate_hz: f64) -> Vec<f64> {
    let k = (PI * cutoff_hz / rate_hz).tan();
    let s2 = std::f64::consts::SQRT_2;
    let norm = 1.0 / (1.0 + s2 * k + k * k);
    let b0 = k * k * norm;
    let (b1, b2) = (2.0 * b0, b0);
    let a1 = 2.0 * (k * k - 1.0) * norm;
    let a2 = (1.0 - s2 * k + k * k) * norm;
    let pass = |input: &mut dyn Iterator<Item = f64>, x0: f64| -> Vec<f64> {
        // Transposed direct form II, started at the steady state of x0.
        let mut z1 = x0 * (1.0 - b0);
        let mut z2 = x0 * (b2 - a2);
        input
            .map(|v| {
                let y = b0 * v + z1;
                z1 = b1 * v - a1 * y + z2;
                z2 = b2 * v - a2 * y;
                y
            })
            .collect()
    };
    let Some(&first) = x.first() else {
        return Vec::new();
    };
    let fwd = pass(&mut x.iter().copied(), first);
    let last = fwd.last().copied().unwrap_or(first);
    let mut bwd = pass(&mut fwd.iter().rev().copied(), last);
    bwd.reverse();
    bwd
}

/// Heading (rad, unwrapped) of every sample of `trace` from `source`.
///
/// Errors when the requested source is missing (no attitude, or no gyroscope).
pub fn headings(cfg: &PdrConfig, trace: &Trace) -> Result<Vec<f64>> {
    let use_attitude = match cfg.heading {
        HeadingSource::Attitude => true,
        HeadingSource::Gyro => false,
        HeadingSource::Auto => trace.world_from_device.is_some(),
    };
    let mut h = Vec::with_capacity(trace.len());
    if use_attitude {
        let q = trace.world_from_device.as_ref().ok_or_else(|| {
            Error::data(
                &trace.meta.source,
                "heading from attitude: the trace has none",
            )
        })?;
        for r in q {
            let y = r.transform_vector(&Vector3::y());
            h.push(y.y.atan2(y.x));
        }
        unwrap_in_place(&mut h);
    } else {
        let g = trace.gyro_rads.as_ref().ok_or_else(|| {
            Error::data(
                &trace.meta.source,
                "heading from gyroscope: the trace has none (and no attitude)",
            )
        })?;
        let up = estimate_up(&cfg.gravity, trace)?;
        let dt = 1.0 / trace.rate_hz;
        let mut acc = 0.0;
        for (i, (w, u)) in g.iter().zip(&up).enumerate() {
            if i > 0 {
                acc += w.dot(u) * dt;
            }
            h.push(acc);
        }
    }
    Ok(h)
}

/// Unwraps an angle sequence so consecutive values differ by less than π.
pub fn unwrap_in_place(h: &mut [f64]) {
    for i in 1..h.len() {
        let d = wrap_pi(h[i] - h[i - 1]);
        h[i] = h[i - 1] + d;
    }
}

/// Wraps an angle to [−π, π).
pub fn wrap_pi(a: f64) -> f64 {
    (a + PI).rem_euclid(TAU) - PI
}

/// Detects the steps of `trace`; see the module doc.
pub fn detect_steps(cfg: &PdrConfig, trace: &Trace) -> Result<Vec<Step>> {
    cfg.check(trace.rate_hz)?;
    let n = trace.len();
    if n < 3 {
        return Ok(Vec::new());
    }
    let heading = headings(cfg, trace)?;
    let mag: Vec<f64> = trace.acc_ms2.iter().map(|a| a.norm()).collect();
    let mean = mag.iter().sum::<f64>() / n as f64;
    let centred: Vec<f64> = mag.iter().map(|m| m - mean).collect();
    let f = lowpass_zero_phase(&centred, cfg.lowpass_hz, trace.rate_hz);
    // Running standard deviation (centred window) by prefix sums.
    let half = ((cfg.threshold_window_s * trace.rate_hz / 2.0).round() as usize).max(1);
    let mut s1 = vec![0.0; n + 1];
    let mut s2 = vec![0.0; n + 1];
    for i in 0..n {
        s1[i + 1] = s1[i] + f[i];
        s2[i + 1] = s2[i] + f[i] * f[i];
    }
    let sd_at = |i: usize| {
        let (a, b) = (i.saturating_sub(half), (i + half + 1).min(n));
        let k = (b - a) as f64;
        let m = (s1[b] - s1[a]) / k;
        ((s2[b] - s2[a]) / k - m * m).max(0.0).sqrt()
    };
    let min_gap = (cfg.min_step_interval_s * trace.rate_hz).round() as usize;
    let mut peaks: Vec<usize> = Vec::new();
    for i in 1..n - 1 {
        if !(f[i] > f[i - 1] && f[i] >= f[i + 1]) {
            continue;
        }
        let thr = (cfg.threshold_sd * sd_at(i)).max(cfg.threshold_min_ms2);
        if f[i] < thr {
            continue;
        }
        match peaks.last_mut() {
            Some(last) if i - *last < min_gap => {
                if f[i] > f[*last] {
                    *last = i;
                }
            }
            _ => peaks.push(i),
        }
    }
    let max_gap = (cfg.max_step_interval_s * trace.rate_hz).round() as usize;
    // The median gap between steps (rounded to a sample), for the start of a first step.
    let typical_gap = {
        let gaps: Vec<f64> = peaks
            .windows(2)
            .map(|w| w[1] - w[0])
            .filter(|&g| g <= max_gap)
            .map(|g| g as f64)
            .collect();
        match crate::stats::median(&gaps) {
            m if m.is_nan() => (trace.rate_hz / 1.8) as usize,
            m => m.round() as usize,
        }
    };
    let mut steps = Vec::with_capacity(peaks.len());
    let mut prev_heading: Option<f64> = None;
    for (k, &p) in peaks.iter().enumerate() {
        let start = match k {
            0 => p.saturating_sub(typical_gap),
            _ if p - peaks[k - 1] > max_gap => p.saturating_sub(typical_gap),
            _ => peaks[k - 1],
        };
        let seg = &f[start..=p];
        let (lo, hi) = seg
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| {
                (l.min(v), h.max(v))
            });
        let length_m = match cfg.step_length {
            StepLength::Constant { length_m } => length_m,
            StepLength::Weinberg { k } => k * (hi - lo).max(0.0).powf(0.25),
        };
        let hseg = &heading[start..=p];
        let h = hseg.iter().sum::<f64>() / hseg.len() as f64;
        let dh = prev_heading.map_or(0.0, |ph| h - ph);
        prev_heading = Some(h);
        steps.push(Step {
            index: p,
            t_s: trace.t_s[p],
            start_index: start,
            length_m,
            heading_rad: h,
            dheading_rad: dh,
        });
    }
    tracing::debug!(source = %trace.meta.source, steps = steps.len(), "steps detected");
    Ok(steps)
}

/// Rotation and scale between a trace's PDR and its ground truth, learned on training traces.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct HeadingCalibration {
    /// Map heading minus PDR heading, rad (circular mean weighted by step displacement).
    pub offset_rad: f64,
    /// Circular standard deviation of the per-trace offsets, rad.
    pub spread_rad: f64,
    /// Ground-truth distance over PDR distance (sum over traces).
    pub length_scale: f64,
    /// Traces used.
    pub traces: usize,
}

/// Per-trace (offset rad, weight m, ground-truth distance m, PDR distance m) of one trace:
/// the direction of the true displacement over each step against the step's heading.
pub fn trace_offset(steps: &[Step], trace: &Trace) -> Option<(f64, f64, f64, f64)> {
    let (mut c, mut s, mut w, mut gt, mut pdr) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for st in steps {
        let truth = trace.pos_m.as_deref()?;
        let a = truth.get(st.start_index)?;
        let b = truth.get(st.index)?;
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let d = crate::geometry::distance(*b, *a);
        gt += d;
        pdr += st.length_m;
        if d < 0.2 {
            continue;
        }
        let off = dy.atan2(dx) - st.heading_rad;
        c += d * off.cos();
        s += d * off.sin();
        w += d;
    }
    (w > 0.0).then(|| (s.atan2(c), w, gt, pdr))
}

/// Learns the heading offset and step-length scale between PDR and ground truth over
/// `traces` (which must have reliable positions). Errors when no trace has a step with a
/// usable displacement.
pub fn calibrate(cfg: &PdrConfig, traces: &[&Trace]) -> Result<HeadingCalibration> {
    let (mut c, mut s, mut gt, mut pdr, mut count) = (0.0, 0.0, 0.0, 0.0, 0usize);
    let mut offs = Vec::new();
    for t in traces {
        let steps = detect_steps(cfg, t)?;
        if let Some((off, w, g, p)) = trace_offset(&steps, t) {
            c += w * off.cos();
            s += w * off.sin();
            gt += g;
            pdr += p;
            count += 1;
            offs.push(off);
        }
    }
    if count == 0 || pdr <= 0.0 {
        return Err(Error::data(
            "",
            "PDR calibration: no trace with usable steps",
        ));
    }
    let offset = s.atan2(c);
    let (mc, ms) = offs.iter().fold((0.0, 0.0), |(a, b), o| {
        (a + (o - offset).cos(), b + (o - offset).sin())
    });
    let r = (mc.hypot(ms) / offs.len() as f64).clamp(1e-12, 1.0);
    Ok(HeadingCalibration {
        offset_rad: offset,
        spread_rad: (-2.0 * r.ln()).sqrt(),
        length_scale: gt / pdr,
        traces: count,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{Preset, generate};

    fn walks(ideal: bool, n: usize, seed: u64) -> Vec<Trace> {
        let mut cfg = Preset::SimCsl.config();
        cfg.walks = n;
        cfg.walk_duration_s = [40.0, 40.0];
        cfg.ideal_sensors = ideal;
        generate(&cfg, seed).unwrap().traces
    }

    /// The simulator draws each walk's speed (σ 18%) independently of its bounce amplitude,
    /// so no accelerometer model can get one walk's length right: per walk the step count
    /// must match the cadence, and over several walks the distance must be within 10%.
    #[test]
    fn step_count_matches_cadence_and_distance_within_ten_percent() {
        for ideal in [true, false] {
            let (mut pdr_sum, mut truth_sum) = (0.0, 0.0);
            for t in walks(ideal, 6, 11) {
                let steps = detect_steps(&PdrConfig::default(), &t).unwrap();
                // Walking time: the walk stands still for 1 s and ramps up over 1.5 s.
                let cadence = steps.len() as f64 / (t.duration_s() - 1.75);
                assert!((1.7..2.05).contains(&cadence), "cadence {cadence}");
                let pdr: f64 = steps.iter().map(|s| s.length_m).sum();
                assert!(
                    (pdr / t.distance_m().unwrap() - 1.0).abs() < 0.4,
                    "{pdr} {:?}",
                    t.distance_m()
                );
                pdr_sum += pdr;
                truth_sum += t.distance_m().unwrap();
            }
            let r = pdr_sum / truth_sum;
            assert!((r - 1.0).abs() < 0.1, "ideal {ideal}: ratio {r}");
        }
    }

    #[test]
    fn calibrated_distance_is_within_ten_percent_on_new_walks() {
        let cfg = PdrConfig::default();
        let train = walks(false, 6, 21);
        let refs: Vec<&Trace> = train.iter().collect();
        let cal = calibrate(&cfg, &refs).unwrap();
        let (mut pdr, mut truth) = (0.0, 0.0);
        for t in walks(false, 6, 22) {
            let steps = detect_steps(&cfg, &t).unwrap();
            pdr += steps.iter().map(|s| s.length_m).sum::<f64>() * cal.length_scale;
            truth += t.distance_m().unwrap();
        }
        assert!((pdr / truth - 1.0).abs() < 0.1, "{pdr} vs {truth}");
        // Simulator attitude is in the building frame: offset near zero.
        assert!(wrap_pi(cal.offset_rad).abs() < 0.15, "{cal:?}");
    }

    #[test]
    fn gyro_heading_follows_attitude_heading_changes() {
        let t = &walks(true, 1, 5)[0];
        let att = headings(&PdrConfig::default(), t).unwrap();
        let cfg = PdrConfig {
            heading: HeadingSource::Gyro,
            ..PdrConfig::default()
        };
        let gyr = headings(&cfg, t).unwrap();
        let worst = att
            .iter()
            .zip(&gyr)
            .map(|(a, g)| ((a - att[0]) - g).abs())
            .fold(0.0, f64::max);
        assert!(worst < 0.15, "worst {worst}");
    }

    #[test]
    fn bad_config_names_the_key() {
        let cfg = PdrConfig {
            min_step_interval_s: 2.0,
            ..PdrConfig::default()
        };
        let e = cfg.check(50.0).unwrap_err().to_string();
        assert!(e.contains("min_step_interval_s"), "{e}");
    }
}
