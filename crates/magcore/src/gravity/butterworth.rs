//! Second-order Butterworth low-pass of the accelerometer (bilinear transform, one biquad).
//!
//! [`CausalButterworth`] is the streaming (on-device) form; [`up`] is the offline
//! forward-backward form (filtfilt-like, no lag, squared magnitude response).
use nalgebra::Vector3;

use crate::error::{Error, Result};

/// Coefficients of a normalized biquad `y = b0 x + b1 x1 + b2 x2 - a1 y1 - a2 y2`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Biquad {
    b0: f64,
    b1: f64,
    b2: f64,
    a1: f64,
    a2: f64,
}

impl Biquad {
    /// 2nd-order Butterworth low-pass at `cutoff_hz` for samples at `rate_hz` (pre-warped
    /// bilinear transform). Errors unless `0 < cutoff_hz < rate_hz / 2`.
    pub(crate) fn lowpass(cutoff_hz: f64, rate_hz: f64) -> Result<Self> {
        if !(rate_hz.is_finite() && rate_hz > 0.0) {
            return Err(Error::config(
                "gravity.rate_hz",
                format!("sample rate {rate_hz} Hz must be positive"),
            ));
        }
        if !(cutoff_hz.is_finite() && cutoff_hz > 0.0 && cutoff_hz < rate_hz / 2.0) {
            return Err(Error::config(
                "gravity.cutoff_hz",
                format!(
                    "cutoff {cutoff_hz} Hz must be in (0, {}) (half the {rate_hz} Hz sample rate)",
                    rate_hz / 2.0
                ),
            ));
        }
        let k = (std::f64::consts::PI * cutoff_hz / rate_hz).tan();
        let s2 = std::f64::consts::SQRT_2;
        let norm = 1.0 / (1.0 + s2 * k + k * k);
        let b0 = k * k * norm;
        Ok(Biquad {
            b0,
            b1: 2.0 * b0,
            b2: b0,
            a1: 2.0 * (k * k - 1.0) * norm,
            a2: (1.0 - s2 * k + k * k) * norm,
        })
    }
}

/// Transposed direct form II state of a biquad filtering 3-vectors.
#[derive(Debug, Clone, Copy, PartialEq)]
struct State {
    z1: Vector3<f64>,
    z2: Vector3<f64>,
}

impl State {
    /// The state in which a constant input `x` gives output `x` forever (DC gain is 1).
    fn steady(c: &Biquad, x: Vector3<f64>) -> Self {
        State {
            z1: x * (1.0 - c.b0),
            z2: x * (c.b2 - c.a2),
        }
    }

    #[inline]
    fn step(&mut self, c: &Biquad, x: Vector3<f64>) -> Vector3<f64> {
        let y = x * c.b0 + self.z1;
        self.z1 = x * c.b1 - y * c.a1 + self.z2;
        self.z2 = x * c.b2 - y * c.a2;
        y
    }
}

/// Streaming 2nd-order Butterworth low-pass of the accelerometer, returning the unit up-vector.
///
/// The first sample initializes the filter at its steady state (no start transient).
///
/// ```
/// use magcore::gravity::CausalButterworth;
/// use nalgebra::Vector3;
/// let mut f = CausalButterworth::new(0.5, 50.0).unwrap();
/// let up = f.update(Vector3::new(0.0, 9.81, 0.0)); // phone upright: y points up
/// assert!((up - Vector3::y()).norm() < 1e-12);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct CausalButterworth {
    coef: Biquad,
    state: Option<State>,
    last_up: Vector3<f64>,
}

impl CausalButterworth {
    /// A filter at `cutoff_hz` for samples at `rate_hz`; errors unless `0 < cutoff_hz < rate_hz / 2`.
    pub fn new(cutoff_hz: f64, rate_hz: f64) -> Result<Self> {
        Ok(CausalButterworth {
            coef: Biquad::lowpass(cutoff_hz, rate_hz)?,
            state: None,
            last_up: Vector3::z(),
        })
    }

    /// Feeds one accelerometer sample (m/s², specific force) and returns the low-passed
    /// direction as a unit vector pointing up in the sensor frame.
    ///
    /// If the low-passed vector vanishes (free fall) the previous up-vector is returned
    /// (`+z` before any valid sample).
    pub fn update(&mut self, acc_ms2: Vector3<f64>) -> Vector3<f64> {
        let coef = self.coef;
        let state = self
            .state
            .get_or_insert_with(|| State::steady(&coef, acc_ms2));
        let y = state.step(&coef, acc_ms2);
        if let Some(u) = y.try_normalize(1e-9) {
            self.last_up = u;
        }
        self.last_up
    }

    /// Forgets the state: the next sample re-initializes the filter.
    pub fn reset(&mut self) {
        self.state = None;
        self.last_up = Vector3::z();
    }
}

/// Number of samples averaged for the initial state: one filter time constant `1 / (2π fc)`.
fn init_len(cutoff_hz: f64, rate_hz: f64, n: usize) -> usize {
    let tau = (rate_hz / (2.0 * std::f64::consts::PI * cutoff_hz)).ceil();
    (tau as usize).clamp(1, n.max(1))
}

fn mean(v: &[Vector3<f64>]) -> Vector3<f64> {
    v.iter().sum::<Vector3<f64>>() / v.len().max(1) as f64
}

/// Normalizes the low-passed vectors in place; errors on a vanishing one (free fall).
fn normalize_all(v: &mut [Vector3<f64>]) -> Result<()> {
    for (i, x) in v.iter_mut().enumerate() {
        *x = x.try_normalize(1e-9).ok_or_else(|| {
            Error::data(
                "",
                format!(
                    "low-passed accelerometer vanishes at sample {i} (free fall?): no up direction"
                ),
            )
        })?;
    }
    Ok(())
}

/// The causal pass of `c` over `acc` (state initialized at the steady state of the mean of
/// the first `init_len` samples), not normalized.
fn forward(c: &Biquad, acc_ms2: &[Vector3<f64>], init_len: usize) -> Vec<Vector3<f64>> {
    let mut out = Vec::with_capacity(acc_ms2.len());
    if acc_ms2.is_empty() {
        return out;
    }
    let mut s = State::steady(c, mean(&acc_ms2[..init_len]));
    out.extend(acc_ms2.iter().map(|&x| s.step(c, x)));
    out
}

/// Low-passes `acc` and returns unit up-vectors. Causal (`zero_phase = false`): one forward
/// pass, the state initialized at the steady state of the mean of the first filter time
/// constant of samples. Zero-phase: then a backward pass over its output with the state
/// initialized at the steady state of the mean of its last samples; the magnitude response
/// is squared (−6 dB at the cutoff) and there is no lag.
pub fn up(
    acc_ms2: &[Vector3<f64>],
    cutoff_hz: f64,
    rate_hz: f64,
    zero_phase: bool,
) -> Result<Vec<Vector3<f64>>> {
    let c = Biquad::lowpass(cutoff_hz, rate_hz)?;
    let n = acc_ms2.len();
    let m = init_len(cutoff_hz, rate_hz, n);
    let mut out = forward(&c, acc_ms2, m);
    if zero_phase && n > 0 {
        let mut s = State::steady(&c, mean(&out[n - m..]));
        for y in out.iter_mut().rev() {
            *y = s.step(&c, *y);
        }
    }
    normalize_all(&mut out)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn butterworth_passes_dc() {
        let acc = vec![Vector3::new(1.0, -2.0, 9.0); 300];
        let want = acc[0].normalize();
        for up in [
            up(&acc, 0.5, 50.0, false).unwrap(),
            up(&acc, 0.5, 50.0, true).unwrap(),
        ] {
            assert!(up.iter().all(|u| (u - want).norm() < 1e-12));
        }
    }

    #[test]
    fn butterworth_has_minus_3db_at_cutoff() {
        let (fc, fs) = (2.0, 50.0);
        let c = Biquad::lowpass(fc, fs).unwrap();
        let w = 2.0 * std::f64::consts::PI * fc / fs;
        // |H(e^jw)| from the coefficients.
        let (cr, ci) = (w.cos(), -w.sin());
        let (c2r, c2i) = ((2.0 * w).cos(), -(2.0 * w).sin());
        let num =
            ((c.b0 + c.b1 * cr + c.b2 * c2r).powi(2) + (c.b1 * ci + c.b2 * c2i).powi(2)).sqrt();
        let den =
            ((1.0 + c.a1 * cr + c.a2 * c2r).powi(2) + (c.a1 * ci + c.a2 * c2i).powi(2)).sqrt();
        assert!((num / den - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-9);
    }

    #[test]
    fn butterworth_attenuates_high_frequency() {
        let fs = 50.0;
        let acc: Vec<_> = (0..2000)
            .map(|i| {
                Vector3::new(
                    3.0 * (2.0 * std::f64::consts::PI * 5.0 * i as f64 / fs).sin(),
                    0.0,
                    9.81,
                )
            })
            .collect();
        let up = up(&acc, 0.5, fs, false).unwrap();
        let max_tilt = up[500..].iter().map(|u| u.x.abs()).fold(0.0, f64::max);
        // 5 Hz is 10x the cutoff: 2nd order gives 1/100 of 3 m/s² = 0.03 m/s².
        assert!(max_tilt < 0.04 / 9.81, "{max_tilt}");
    }

    #[test]
    fn cutoff_at_or_above_nyquist_is_a_config_error() {
        for fc in [25.0, 30.0, 0.0, -1.0, f64::NAN] {
            match CausalButterworth::new(fc, 50.0) {
                Err(Error::Config { key, .. }) => assert_eq!(key, "gravity.cutoff_hz"),
                other => panic!("{fc}: {other:?}"),
            }
        }
    }

    #[test]
    fn cutoff_just_below_nyquist_is_stable() {
        let acc: Vec<_> = (0..500)
            .map(|i| Vector3::new(if i % 2 == 0 { 1.0 } else { -1.0 }, 0.0, 9.81))
            .collect();
        let up = up(&acc, 24.9, 50.0, false).unwrap();
        assert!(
            up.iter()
                .all(|u| u.iter().all(|x| x.is_finite()) && (u.norm() - 1.0).abs() < 1e-12)
        );
    }

    #[test]
    fn streaming_matches_first_sample_steady_state() {
        let acc: Vec<_> = (0..100)
            .map(|i| Vector3::new((i as f64 * 0.3).sin(), 0.0, 9.81))
            .collect();
        let mut f = CausalButterworth::new(1.0, 50.0).unwrap();
        let first = f.update(acc[0]);
        assert!((first - acc[0].normalize()).norm() < 1e-12);
        let ups: Vec<_> = acc[1..].iter().map(|a| f.update(*a)).collect();
        assert!(
            ups.iter()
                .all(|u| (u.norm() - 1.0).abs() < 1e-12 && u.z > 0.99)
        );
    }
}
