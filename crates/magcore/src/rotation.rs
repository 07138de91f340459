//! Rotations of the sensor data, as in the paper's experiments: none, fixed, or the random
//! process (per-axis angles ~ N(0, σ) at knots every T seconds, linearly interpolated).
//!
//! A rotation `R` maps every sensor-frame vector `v` to `R·v` (the phone is turned by `Rᵀ`).
//! Angles compose as `R = Rz(γ)·Ry(β)·Rx(α)`: first about x by α, then about y by β, then
//! about z by γ (all about the fixed sensor axes; nalgebra's `from_euler_angles(α, β, γ)`).
//!
//! Rotating the magnetometer and the up-vector together leaves the `inv` features unchanged:
//!
//! ```
//! use magcore::features::{compute, FeatureSet};
//! use magcore::rotation::{rotations, RotationSpec};
//! use nalgebra::Vector3;
//! let t_s: Vec<f64> = (0..100).map(|i| i as f64 / 50.0).collect();
//! let mag: Vec<_> = (0..100).map(|i| Vector3::new(10.0 + i as f64 * 0.1, 20.0, -45.0)).collect();
//! let up = vec![Vector3::new(0.1, 0.2, 0.97).normalize(); 100];
//! let spec: RotationSpec = "random:30".parse().unwrap();
//! let rots = rotations(&spec, &t_s, 42);
//! let rmag: Vec<_> = mag.iter().zip(&rots).map(|(m, r)| r * m).collect();
//! let rup: Vec<_> = up.iter().zip(&rots).map(|(g, r)| r * g).collect();
//! let before = compute(FeatureSet::Inv, &mag, &up).unwrap();
//! let after = compute(FeatureSet::Inv, &rmag, &rup).unwrap();
//! for (a, b) in before.data.iter().zip(&after.data) {
//!     assert!((a - b).abs() < 1e-3);
//! }
//! let raw_after = compute(FeatureSet::Raw, &rmag, &rup).unwrap();
//! assert!(raw_after != compute(FeatureSet::Raw, &mag, &up).unwrap()); // raw features change
//! ```
use std::fmt;
use std::str::FromStr;

use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::error::{Error, Result};
use crate::trace::Trace;

const FORMS: &str = "none, fixed:AXIS:DEG (AXIS = x|y|z|all), random:SIGMA_DEG[:PERIOD_S]";

/// Axis of a fixed rotation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Axis {
    /// Sensor x.
    X,
    /// Sensor y.
    Y,
    /// Sensor z.
    Z,
    /// About x, then y, then z, by the same angle: `Rz(d)·Ry(d)·Rx(d)`.
    All,
}

impl Axis {
    fn name(self) -> &'static str {
        match self {
            Axis::X => "x",
            Axis::Y => "y",
            Axis::Z => "z",
            Axis::All => "all",
        }
    }
}

/// Which rotation is applied to a trace.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RotationSpec {
    /// Identity.
    None,
    /// The same rotation for every sample.
    Fixed {
        /// Rotation axis.
        axis: Axis,
        /// Angle in degrees.
        deg: f64,
    },
    /// The paper's random process: per-axis angles ~ N(0, σ) drawn at knots `t = nT`
    /// (t = 0 at the trace's first sample, knots covering the whole trace), linearly
    /// interpolated, composed as `Rz(γ)·Ry(β)·Rx(α)`.
    Random {
        /// Standard deviation of each angle, degrees.
        sigma_deg: f64,
        /// Knot spacing T, seconds (default 1).
        period_s: f64,
    },
}

impl RotationSpec {
    /// Checks the numbers (finite angle; σ ≥ 0; T > 0).
    pub fn check(self) -> Result<Self> {
        match self {
            RotationSpec::Fixed { deg, .. } if !deg.is_finite() => Err(Error::config(
                "rotation",
                format!("angle {deg} must be a finite number of degrees"),
            )),
            RotationSpec::Random { sigma_deg, .. }
                if !(sigma_deg.is_finite() && sigma_deg >= 0.0) =>
            {
                Err(Error::config(
                    "rotation",
                    format!("sigma {sigma_deg} must be a finite number >= 0 of degrees"),
                ))
            }
            RotationSpec::Random { period_s, .. } if !(period_s.is_finite() && period_s > 0.0) => {
                Err(Error::config(
                    "rotation",
                    format!("period {period_s} must be a positive number of seconds"),
                ))
            }
            ok => Ok(ok),
        }
    }

    /// True for [`RotationSpec::None`] and for rotations that are exactly the identity.
    pub fn is_identity(&self) -> bool {
        match *self {
            RotationSpec::None => true,
            RotationSpec::Fixed { deg, .. } => deg == 0.0,
            RotationSpec::Random { sigma_deg, .. } => sigma_deg == 0.0,
        }
    }
}

impl FromStr for RotationSpec {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        let bad = |why: &str| {
            Error::config(
                "rotation",
                format!("`{s}`: {why}; expected one of: {FORMS}"),
            )
        };
        let num = |x: &str, what: &str| {
            x.trim()
                .parse::<f64>()
                .map_err(|_| bad(&format!("`{x}` is not a number ({what})")))
        };
        let parts: Vec<&str> = s.trim().split(':').collect();
        let spec = match parts.as_slice() {
            ["none"] => RotationSpec::None,
            ["fixed", axis, deg] => {
                let axis = match axis.trim() {
                    "x" => Axis::X,
                    "y" => Axis::Y,
                    "z" => Axis::Z,
                    "all" => Axis::All,
                    other => return Err(bad(&format!("axis `{other}` is not x, y, z or all"))),
                };
                RotationSpec::Fixed {
                    axis,
                    deg: num(deg, "degrees")?,
                }
            }
            ["random", sigma] => RotationSpec::Random {
                sigma_deg: num(sigma, "sigma in degrees")?,
                period_s: 1.0,
            },
            ["random", sigma, period] => RotationSpec::Random {
                sigma_deg: num(sigma, "sigma in degrees")?,
                period_s: num(period, "period in seconds")?,
            },
            _ => return Err(bad("unknown form")),
        };
        spec.check().map_err(|e| match e {
            Error::Config { message, .. } => bad(&message),
            other => other,
        })
    }
}

impl fmt::Display for RotationSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RotationSpec::None => f.write_str("none"),
            RotationSpec::Fixed { axis, deg } => write!(f, "fixed:{}:{deg}", axis.name()),
            RotationSpec::Random {
                sigma_deg,
                period_s,
            } => write!(f, "random:{sigma_deg}:{period_s}"),
        }
    }
}

impl Serialize for RotationSpec {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for RotationSpec {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

/// What a rotation is applied to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RotationMode {
    /// Rotate the magnetometer and the gravity estimate by the same rotation: the `inv`
    /// features are then exactly invariant (up to rounding).
    #[default]
    MagAndGravity,
    /// Rotate the raw accelerometer and gyroscope (and the magnetometer), then re-estimate
    /// gravity from them: what a real phone held differently would report.
    RawAccel,
}

crate::named_enum!(RotationMode, key = "rotation_mode", error = Error, {
    MagAndGravity => "mag_and_gravity",
    RawAccel => "raw_accel",
});

/// `Rz(γ)·Ry(β)·Rx(α)` from angles in radians.
fn xyz(a: [f64; 3]) -> Rotation3<f64> {
    Rotation3::from_euler_angles(a[0], a[1], a[2])
}

/// A rotation process evaluated at any time: a lazy alternative to [`rotations`].
#[derive(Debug, Clone, PartialEq)]
pub enum RotationProcess {
    /// The same rotation at all times.
    Constant(Rotation3<f64>),
    /// Knot angles `(α, β, γ)` in radians at `t = k·period_s`.
    Knots {
        /// Knot spacing, seconds.
        period_s: f64,
        /// Angles at each knot.
        angles: Vec<[f64; 3]>,
    },
}

impl RotationProcess {
    /// The process of `spec` for a trace lasting `duration_s` seconds (from t = 0).
    ///
    /// Random: `floor(duration / T) + 2` knots; their angles are drawn knot by knot, in the
    /// order α, β, γ, from `Pcg64Mcg::seed_from_u64(seed)`, so a longer trace extends a
    /// shorter one with the same seed.
    pub fn new(spec: &RotationSpec, duration_s: f64, seed: u64) -> Self {
        match *spec {
            RotationSpec::None => RotationProcess::Constant(Rotation3::identity()),
            RotationSpec::Fixed { axis, deg } => {
                let a = deg.to_radians();
                RotationProcess::Constant(match axis {
                    Axis::X => xyz([a, 0.0, 0.0]),
                    Axis::Y => xyz([0.0, a, 0.0]),
                    Axis::Z => xyz([0.0, 0.0, a]),
                    Axis::All => xyz([a, a, a]),
                })
            }
            RotationSpec::Random {
                sigma_deg,
                period_s,
            } => {
                let period_s = if period_s.is_finite() && period_s > 0.0 {
                    period_s
                } else {
                    1.0
                };
                let d = if duration_s.is_finite() {
                    duration_s.max(0.0)
                } else {
                    0.0
                };
                let n = (d / period_s).floor() as usize + 2;
                let sigma = if sigma_deg.is_finite() {
                    sigma_deg.abs().to_radians()
                } else {
                    0.0
                };
                let normal = Normal::new(0.0, sigma)
                    .unwrap_or_else(|_| Normal::new(0.0, 0.0).expect("σ = 0 is valid"));
                let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
                let angles = (0..n)
                    .map(|_| {
                        let a = normal.sample(&mut rng);
                        let b = normal.sample(&mut rng);
                        [a, b, normal.sample(&mut rng)]
                    })
                    .collect();
                RotationProcess::Knots { period_s, angles }
            }
        }
    }

    /// True when the rotation does not depend on time.
    pub fn is_constant(&self) -> bool {
        matches!(self, RotationProcess::Constant(_))
    }

    /// The rotation at time `t_s` (clamped to the knots' span).
    #[inline]
    pub fn at(&self, t_s: f64) -> Rotation3<f64> {
        match self {
            RotationProcess::Constant(r) => *r,
            RotationProcess::Knots { period_s, angles } => {
                let last = angles.len().saturating_sub(1);
                if last == 0 {
                    return angles.first().map_or_else(Rotation3::identity, |a| xyz(*a));
                }
                let u = (t_s / period_s).clamp(0.0, last as f64);
                let k = (u.floor() as usize).min(last - 1);
                let w = u - k as f64;
                let (a, b) = (angles[k], angles[k + 1]);
                xyz([
                    a[0] + w * (b[0] - a[0]),
                    a[1] + w * (b[1] - a[1]),
                    a[2] + w * (b[2] - a[2]),
                ])
            }
        }
    }
}

/// The rotation of every sample time `t_s` (fixed: the same one; none: identity).
///
/// ```
/// use magcore::rotation::{rotations, RotationSpec};
/// let r = rotations(&"fixed:z:90".parse().unwrap(), &[0.0, 0.02], 0);
/// let v = r[1] * nalgebra::Vector3::x();
/// assert!((v - nalgebra::Vector3::y()).norm() < 1e-12);
/// ```
pub fn rotations(spec: &RotationSpec, t_s: &[f64], seed: u64) -> Vec<Rotation3<f64>> {
    let p = RotationProcess::new(spec, t_s.last().copied().unwrap_or(0.0), seed);
    t_s.iter().map(|&t| p.at(t)).collect()
}

/// Rotates the gyroscope consistently with a time-varying rotation: `ω' = R_k·ω − ω_R`,
/// where `ω_R` is the rotation rate of `R` itself (`log(R_k·R_{k−1}ᵀ)/dt`, zero when fixed).
pub(crate) fn rotate_gyro(
    gyro: &[Vector3<f64>],
    rots: &[Rotation3<f64>],
    rate_hz: f64,
    out: &mut Vec<Vector3<f64>>,
) {
    out.clear();
    let n = rots.len();
    for (i, w) in gyro.iter().enumerate() {
        let r = rot_at(rots, i);
        let mut v = r * w;
        if n > 1 && rate_hz > 0.0 {
            let (a, b) = if i == 0 {
                (rot_at(rots, 0), rot_at(rots, 1))
            } else {
                (rot_at(rots, i - 1), r)
            };
            v -= (b * a.inverse()).scaled_axis() * rate_hz;
        }
        out.push(v);
    }
}

#[inline]
fn rot_at(rots: &[Rotation3<f64>], i: usize) -> Rotation3<f64> {
    rots.get(i)
        .or(rots.last())
        .copied()
        .unwrap_or_else(Rotation3::identity)
}

/// A copy of `trace` with magnetometer, accelerometer and gyroscope rotated, `v → R_i·v`.
///
/// `rots[i]` applies to sample `i`; when `rots` is shorter than the trace its last rotation
/// applies to the rest (so one rotation rotates everything; none leaves the trace as is).
/// The gyroscope also gets the rotation rate of a time-varying `R` (`ω' = R·ω − ω_R`) so
/// that it stays consistent with the rotated accelerometer; the known attitude, when present,
/// becomes `Q·Rᵀ`.
pub fn rotate_trace(trace: &Trace, rots: &[Rotation3<f64>]) -> Trace {
    let mut out = trace.clone();
    for (i, v) in out.mag_ut.iter_mut().enumerate() {
        *v = rot_at(rots, i) * *v;
    }
    for (i, v) in out.acc_ms2.iter_mut().enumerate() {
        *v = rot_at(rots, i) * *v;
    }
    if let Some(g) = &trace.gyro_rads {
        let mut rotated = Vec::with_capacity(g.len());
        rotate_gyro(g, rots, trace.rate_hz, &mut rotated);
        out.gyro_rads = Some(rotated);
    }
    if let Some(q) = out.world_from_device.as_mut() {
        for (i, qi) in q.iter_mut().enumerate() {
            *qi *= UnitQuaternion::from_rotation_matrix(&rot_at(rots, i).inverse());
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn specs_parse_and_print_round_trip() {
        for (text, want) in [
            ("none", RotationSpec::None),
            (
                "fixed:x:30",
                RotationSpec::Fixed {
                    axis: Axis::X,
                    deg: 30.0,
                },
            ),
            (
                "fixed:all:-12.5",
                RotationSpec::Fixed {
                    axis: Axis::All,
                    deg: -12.5,
                },
            ),
            (
                "random:10",
                RotationSpec::Random {
                    sigma_deg: 10.0,
                    period_s: 1.0,
                },
            ),
            (
                "random:10:0.5",
                RotationSpec::Random {
                    sigma_deg: 10.0,
                    period_s: 0.5,
                },
            ),
        ] {
            let spec: RotationSpec = text.parse().unwrap();
            assert_eq!(spec, want);
            assert_eq!(spec.to_string().parse::<RotationSpec>().unwrap(), want);
        }
        assert_eq!(
            RotationSpec::Random {
                sigma_deg: 10.0,
                period_s: 1.0
            }
            .to_string(),
            "random:10:1"
        );
    }

    #[test]
    fn bad_specs_name_the_allowed_forms() {
        for bad in [
            "",
            "fixed:w:30",
            "fixed:x",
            "random",
            "random:-1",
            "random:5:0",
            "random:a",
            "turn:30",
        ] {
            let msg = bad.parse::<RotationSpec>().unwrap_err().to_string();
            assert!(
                msg.contains("fixed:AXIS:DEG") && msg.contains("random:SIGMA_DEG"),
                "{bad}: {msg}"
            );
        }
    }

    #[test]
    fn spec_serializes_as_its_string() {
        #[derive(Serialize, Deserialize)]
        struct C {
            rot: RotationSpec,
            mode: RotationMode,
        }
        let c = C {
            rot: "fixed:y:45".parse().unwrap(),
            mode: RotationMode::RawAccel,
        };
        let j = serde_json::to_string(&c).unwrap();
        assert_eq!(j, r#"{"rot":"fixed:y:45","mode":"raw_accel"}"#);
        let back: C = serde_json::from_str(&j).unwrap();
        assert_eq!(back.rot, c.rot);
        assert!(serde_json::from_str::<C>(r#"{"rot":"fixed:q:1","mode":"raw_accel"}"#).is_err());
    }

    #[test]
    fn all_axis_rotates_about_x_then_y_then_z() {
        let r = RotationProcess::new(&"fixed:all:90".parse().unwrap(), 0.0, 0).at(0.0);
        let want = Rotation3::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2)
            * Rotation3::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2)
            * Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
        assert!((r.matrix() - want.matrix()).norm() < 1e-12);
    }

    #[test]
    fn random_rotation_interpolates_knot_angles_linearly() {
        let spec = RotationSpec::Random {
            sigma_deg: 20.0,
            period_s: 1.0,
        };
        let p = RotationProcess::new(&spec, 3.0, 9);
        let RotationProcess::Knots { angles, .. } = &p else {
            panic!("knots expected")
        };
        assert_eq!(angles.len(), 5);
        let mid = [0, 1, 2].map(|c| 0.75 * angles[1][c] + 0.25 * angles[2][c]);
        assert!((p.at(1.25).matrix() - xyz(mid).matrix()).norm() < 1e-12);
        assert!((p.at(2.0).matrix() - xyz(angles[2]).matrix()).norm() < 1e-12);
    }

    #[test]
    fn random_rotation_is_deterministic_by_seed_and_prefix_stable() {
        let spec: RotationSpec = "random:15".parse().unwrap();
        let t: Vec<f64> = (0..500).map(|i| i as f64 * 0.02).collect();
        assert_eq!(rotations(&spec, &t, 3), rotations(&spec, &t, 3));
        assert_ne!(rotations(&spec, &t, 3), rotations(&spec, &t, 4));
        assert_eq!(
            rotations(&spec, &t[..100], 3),
            rotations(&spec, &t, 3)[..100]
        );
    }

    #[test]
    fn random_angles_have_the_requested_spread() {
        let p = RotationProcess::new(&"random:10".parse().unwrap(), 20_000.0, 1);
        let RotationProcess::Knots { angles, .. } = p else {
            panic!("knots expected")
        };
        let sd = (angles.iter().map(|a| a[1] * a[1]).sum::<f64>() / angles.len() as f64)
            .sqrt()
            .to_degrees();
        assert!((sd - 10.0).abs() < 0.3, "{sd}");
    }

    #[test]
    fn rotate_trace_keeps_gyro_consistent_with_the_attitude() {
        // A phone at rest; a rotation about z growing at 0.5 rad/s must appear as -0.5 rad/s.
        let n = 50;
        let t: Vec<f64> = (0..n).map(|i| i as f64 * 0.02).collect();
        let rots: Vec<_> = t
            .iter()
            .map(|&t| Rotation3::from_axis_angle(&Vector3::z_axis(), 0.5 * t))
            .collect();
        let trace = Trace {
            meta: Default::default(),
            rate_hz: 50.0,
            t_s: t,
            mag_ut: vec![Vector3::x(); n],
            acc_ms2: vec![Vector3::new(0.0, 0.0, 9.81); n],
            gyro_rads: Some(vec![Vector3::zeros(); n]),
            pos_m: Some(vec![[0.0, 0.0]; n]),
            z_m: None,
            world_from_device: Some(vec![UnitQuaternion::identity(); n]),
        };
        let r = rotate_trace(&trace, &rots);
        let g = r.gyro_rads.as_ref().unwrap();
        assert!(
            g.iter()
                .all(|w| (w - Vector3::new(0.0, 0.0, -0.5)).norm() < 1e-9)
        );
        // World vectors are unchanged: Q'·(R·v) = Q·v.
        let q = r.world_from_device.as_ref().unwrap();
        assert!((q[20] * r.mag_ut[20] - Vector3::x()).norm() < 1e-12);
        assert!((r.mag_ut[20] - rots[20] * Vector3::x()).norm() < 1e-12);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn rotation_matrices_are_orthonormal(sigma in 0.0..180.0f64, period in 0.1..5.0f64, seed: u64, deg in -720.0..720.0f64) {
            let t: Vec<f64> = (0..300).map(|i| i as f64 * 0.02).collect();
            let specs = [
                RotationSpec::Random { sigma_deg: sigma, period_s: period },
                RotationSpec::Fixed { axis: Axis::All, deg },
                RotationSpec::Fixed { axis: Axis::Y, deg },
            ];
            for spec in specs {
                for r in rotations(&spec, &t, seed) {
                    let m = r.matrix();
                    prop_assert!((m.transpose() * m - nalgebra::Matrix3::identity()).norm() < 1e-12);
                    prop_assert!((m.determinant() - 1.0).abs() < 1e-12);
                }
            }
        }
    }
}
