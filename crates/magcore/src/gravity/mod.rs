//! Gravity (up-direction) estimation from the accelerometer, optionally aided by the gyroscope.
//!
//! **Sign convention.** Every estimator returns *unit vectors pointing up* in the sensor
//! frame: the direction of the low-passed accelerometer (Android reports the specific force,
//! +9.81 m/s² on the up axis at rest). Hence `Mg = M·ĝ` is the upward field component,
//! about −49 µT at Urbana where the Earth's field points down.
//!
//! ```
//! use magcore::gravity::{estimate_up_from, GravityConfig};
//! use nalgebra::Vector3;
//! let acc = vec![Vector3::new(0.0, 0.0, 9.81); 100]; // flat on a table, screen up
//! let up = estimate_up_from(&GravityConfig::default(), &acc, None, 50.0).unwrap();
//! let m = Vector3::new(0.0, 20.0, -49.0); // Urbana-like field, sensor aligned with ENU
//! assert!((m.dot(&up[50]) + 49.0).abs() < 1e-9); // Mg is negative
//! ```
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::trace::Trace;

pub mod butterworth;
pub mod madgwick;

pub use butterworth::CausalButterworth;
pub use madgwick::MadgwickImu;

/// How the up-direction is estimated.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum GravityConfig {
    /// 2nd-order Butterworth low-pass of the accelerometer.
    Butterworth {
        /// Cutoff frequency in Hz, below half the sample rate.
        cutoff_hz: f64,
        /// Forward-backward (offline, no lag) when true; causal (streaming) when false.
        zero_phase: bool,
    },
    /// Madgwick IMU filter (gyroscope + accelerometer); needs a gyroscope.
    Madgwick {
        /// Gradient-descent gain in rad/s (0.01-0.1 typical; 0.041 is Madgwick's suggestion
        /// and gave 1.4° rms on a simulated hand-held walk).
        beta: f64,
    },
}

impl Default for GravityConfig {
    /// `Butterworth { cutoff_hz: 0.5, zero_phase: true }`: the paper-style offline estimator.
    fn default() -> Self {
        GravityConfig::Butterworth {
            cutoff_hz: 0.5,
            zero_phase: true,
        }
    }
}

/// Unit up-vectors (sensor frame) of every sample of `trace`.
///
/// Errors: invalid cutoff/beta ([`Error::Config`]), Madgwick on a trace without gyroscope,
/// or a vanishing low-passed accelerometer ([`Error::Data`], naming the trace source).
pub fn estimate_up(cfg: &GravityConfig, trace: &Trace) -> Result<Vec<Vector3<f64>>> {
    estimate_up_from(
        cfg,
        &trace.acc_ms2,
        trace.gyro_rads.as_deref(),
        trace.rate_hz,
    )
    .map_err(|e| match e {
        Error::Data { path, message } if path.as_os_str().is_empty() => {
            Error::data(&trace.meta.source, message)
        }
        other => other,
    })
}

/// Like [`estimate_up`] on bare sample slices at `rate_hz`.
pub fn estimate_up_from(
    cfg: &GravityConfig,
    acc_ms2: &[Vector3<f64>],
    gyro_rads: Option<&[Vector3<f64>]>,
    rate_hz: f64,
) -> Result<Vec<Vector3<f64>>> {
    match *cfg {
        GravityConfig::Butterworth {
            cutoff_hz,
            zero_phase,
        } => butterworth::up(acc_ms2, cutoff_hz, rate_hz, zero_phase),
        GravityConfig::Madgwick { beta } => match gyro_rads {
            Some(g) => madgwick::up_imu(acc_ms2, g, rate_hz, beta),
            None => Err(Error::data(
                "",
                "the Madgwick gravity estimator needs a gyroscope and this trace has none: use \
                 gravity kind = \"butterworth\"",
            )),
        },
    }
}

/// The causal up-vector estimator of a stream, one sample at a time: the streaming form of a
/// [`GravityConfig`]. A zero-phase Butterworth becomes the causal Butterworth of the same
/// cutoff (its first seconds therefore differ from the offline estimate); Madgwick is causal
/// already and needs the gyroscope.
///
/// ```
/// use magcore::gravity::{GravityConfig, StreamGravity};
/// let mut g = StreamGravity::new(&GravityConfig::default(), 50.0).unwrap();
/// let up = g.push(0.0, [0.0, 0.0, 9.81].into(), None).unwrap();
/// assert!((up.z - 1.0).abs() < 1e-9);
/// ```
#[derive(Debug, Clone)]
pub enum StreamGravity {
    /// Causal Butterworth low-pass of the accelerometer.
    Butterworth(CausalButterworth),
    /// Madgwick IMU filter and the time of its last sample.
    Madgwick {
        /// The filter.
        filter: MadgwickImu,
        /// Time of the previous sample, s.
        last_t: Option<f64>,
        /// Nominal sample rate for the first step, Hz.
        rate_hz: f64,
    },
}

impl StreamGravity {
    /// The causal estimator of `cfg` for samples at `rate_hz`.
    pub fn new(cfg: &GravityConfig, rate_hz: f64) -> Result<Self> {
        Ok(match *cfg {
            GravityConfig::Butterworth { cutoff_hz, .. } => {
                StreamGravity::Butterworth(CausalButterworth::new(cutoff_hz, rate_hz)?)
            }
            GravityConfig::Madgwick { beta } => StreamGravity::Madgwick {
                filter: MadgwickImu::new(beta)?,
                last_t: None,
                rate_hz,
            },
        })
    }

    /// Feeds one sample (time s, accelerometer m/s², gyroscope rad/s for Madgwick); returns
    /// the unit up-vector in the sensor frame.
    pub fn push(
        &mut self,
        t_s: f64,
        acc_ms2: Vector3<f64>,
        gyro_rads: Option<Vector3<f64>>,
    ) -> Result<Vector3<f64>> {
        match self {
            StreamGravity::Butterworth(f) => Ok(f.update(acc_ms2)),
            StreamGravity::Madgwick {
                filter,
                last_t,
                rate_hz,
            } => {
                let gyro = gyro_rads.ok_or_else(|| {
                    Error::data(
                        "",
                        "this pipeline uses Madgwick gravity: push gyroscope samples",
                    )
                })?;
                let dt = last_t.map_or(1.0 / *rate_hz, |l| (t_s - l).max(0.0));
                *last_t = Some(t_s);
                Ok(filter.update(acc_ms2, gyro, dt))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::err_containing;
    use crate::trace::TraceMeta;
    use nalgebra::UnitQuaternion;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    use std::f64::consts::PI;

    /// A hand-held-like phone: tilt oscillations, a 15° re-grip, a slow turn, walking wobble,
    /// gyro bias and strong high-frequency shaking of the specific force; returns the trace
    /// and the true up-vectors. Measured rms errors: zero-phase Butterworth 0.5 Hz 2.6° (the
    /// wobble it cannot follow dominates), causal 3.4°, Madgwick β = 0.041 1.4°, raw
    /// accelerometer direction > 8°.
    fn shaking_trace() -> (Trace, Vec<Vector3<f64>>) {
        let fs = 50.0;
        let n = 3000;
        let dt = 1.0 / fs;
        let deg = PI / 180.0;
        let att = |t: f64| {
            let step = 15.0
                * deg
                * (((t - 30.0) / 0.8).clamp(0.0, 1.0) * PI / 2.0)
                    .sin()
                    .powi(2);
            // Walking wobble (physics doc §5): pitch 2.5° rms at the step frequency, roll
            // 0.9° and yaw 2.2° at the stride frequency.
            let (fstep, fstride) = (1.8, 0.9);
            let roll = 8.0 * deg * (2.0 * PI * 0.1 * t).sin()
                + step
                + 1.3 * deg * (2.0 * PI * fstride * t).sin();
            let pitch = 30.0 * deg
                + 5.0 * deg * (2.0 * PI * 0.07 * t).cos()
                + 3.5 * deg * (2.0 * PI * fstep * t + 0.3).sin();
            let yaw = 0.2 * t + 3.1 * deg * (2.0 * PI * fstride * t).cos();
            UnitQuaternion::from_euler_angles(roll, pitch, yaw)
        };
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(7);
        let noise = Normal::new(0.0, 0.05).unwrap();
        let gnoise = Normal::new(0.0, 0.002).unwrap();
        // Residual gyro bias of about 0.3 °/s per axis (physics doc §6).
        let gyro_bias = Vector3::new(0.3, -0.25, 0.35) * deg;
        let (mut acc, mut gyro, mut truth, mut t_s) = (vec![], vec![], vec![], vec![]);
        for i in 0..n {
            let t = i as f64 * dt;
            let q = att(t);
            // Body rate from the attitude change over the previous step (what the gyro integrates).
            let dq = att(t - dt).inverse() * q;
            let w = dq.scaled_axis() / dt;
            let shake = Vector3::new(
                1.5 * (2.0 * PI * 1.8 * t).sin() + 0.8 * (2.0 * PI * 4.3 * t).sin(),
                1.2 * (2.0 * PI * 2.3 * t + 1.0).sin(),
                2.0 * (2.0 * PI * 1.8 * t + 0.5).sin(),
            );
            let f_world = shake + Vector3::new(0.0, 0.0, 9.81);
            let f = q.inverse_transform_vector(&f_world);
            acc.push(f + Vector3::from_fn(|_, _| noise.sample(&mut rng)));
            gyro.push(w + gyro_bias + Vector3::from_fn(|_, _| gnoise.sample(&mut rng)));
            truth.push(q.inverse_transform_vector(&Vector3::z()));
            t_s.push(t);
        }
        let trace = Trace {
            meta: TraceMeta {
                source: "synthetic".into(),
                ..Default::default()
            },
            rate_hz: fs,
            mag_ut: vec![Vector3::new(0.0, 20.0, -49.0); n],
            pos_m: Some(vec![[0.0, 0.0]; n]),
            t_s,
            acc_ms2: acc,
            gyro_rads: Some(gyro),
            z_m: None,
            world_from_device: None,
        };
        (trace, truth)
    }

    fn rms_deg(est: &[Vector3<f64>], truth: &[Vector3<f64>]) -> f64 {
        let s: f64 = est.iter().zip(truth).map(|(a, b)| a.angle(b).powi(2)).sum();
        (s / est.len() as f64).sqrt().to_degrees()
    }

    /// The rms direction error of `cfg`'s up-vectors on the shaking phone, degrees.
    fn shaking_error_deg(cfg: &GravityConfig) -> f64 {
        let (trace, truth) = shaking_trace();
        let e = rms_deg(&estimate_up(cfg, &trace).unwrap(), &truth);
        eprintln!("{cfg:?}: rms direction error {e:.3}°");
        e
    }

    #[test]
    fn zero_phase_butterworth_tracks_a_shaking_phone_within_3_degrees() {
        let e = shaking_error_deg(&GravityConfig::default());
        assert!(e < 3.0, "rms {e}°");
    }

    #[test]
    fn causal_butterworth_lags_more_than_zero_phase() {
        let e_c = shaking_error_deg(&GravityConfig::Butterworth {
            cutoff_hz: 0.5,
            zero_phase: false,
        });
        let e_z = shaking_error_deg(&GravityConfig::default());
        assert!(e_c > e_z && e_c < 6.0, "causal {e_c}°, zero-phase {e_z}°");
    }

    #[test]
    fn madgwick_tracks_a_shaking_phone_within_2_degrees() {
        let e = shaking_error_deg(&GravityConfig::Madgwick { beta: 0.041 });
        assert!(e < 2.0, "rms {e}°");
    }

    #[test]
    fn raw_accelerometer_direction_is_far_worse() {
        let (trace, truth) = shaking_trace();
        let raw: Vec<_> = trace.acc_ms2.iter().map(|a| a.normalize()).collect();
        assert!(rms_deg(&raw, &truth) > 8.0);
    }

    #[test]
    fn madgwick_without_gyro_says_use_butterworth() {
        let (mut trace, _) = shaking_trace();
        trace.gyro_rads = None;
        let madgwick = GravityConfig::Madgwick { beta: 0.05 };
        err_containing(
            estimate_up(&madgwick, &trace),
            &["butterworth", "synthetic"],
        );
    }

    #[test]
    fn up_vectors_are_unit() {
        let (trace, _) = shaking_trace();
        for cfg in [
            GravityConfig::default(),
            GravityConfig::Madgwick { beta: 0.05 },
        ] {
            assert!(
                estimate_up(&cfg, &trace)
                    .unwrap()
                    .iter()
                    .all(|u| (u.norm() - 1.0).abs() < 1e-9)
            );
        }
    }

    #[test]
    fn config_round_trips_through_toml_and_rejects_unknown_fields() {
        let cfg = GravityConfig::Madgwick { beta: 0.04 };
        let text = toml::to_string(&cfg).unwrap();
        assert!(text.contains("kind = \"madgwick\""), "{text}");
        assert_eq!(toml::from_str::<GravityConfig>(&text).unwrap(), cfg);
        let bad = "kind = \"butterworth\"\ncutoff_hz = 1.0\nzero_phase = true\ncutof = 2.0\n";
        err_containing(toml::from_str::<GravityConfig>(bad), &["unknown field"]);
    }
}
