//! Madgwick's IMU filter (gyroscope + accelerometer, gradient-descent correction with gain β).
//!
//! The attitude `q` is world-from-sensor (Hamilton quaternion, world z up): a sensor-frame
//! vector `v` is `q·v` in the world. The up-vector in the sensor frame is `Rᵀ·(0, 0, 1)`.
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use crate::error::{Error, Result};

/// Streaming Madgwick IMU filter.
///
/// ```
/// use magcore::gravity::MadgwickImu;
/// use nalgebra::Vector3;
/// let mut f = MadgwickImu::new(0.05).unwrap();
/// let mut up = Vector3::zeros();
/// for _ in 0..100 {
///     up = f.update(Vector3::new(9.81, 0.0, 0.0), Vector3::zeros(), 0.02); // x points up
/// }
/// assert!((up - Vector3::x()).norm() < 1e-6);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct MadgwickImu {
    beta: f64,
    q: Option<UnitQuaternion<f64>>,
}

/// World-from-sensor attitude with zero yaw whose up-vector is `acc`'s direction.
pub(crate) fn attitude_from_up(acc: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(acc, &Vector3::z()).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
    })
}

impl MadgwickImu {
    /// A filter with gain `beta` (rad/s; 0.01-0.1 is typical, larger trusts the accelerometer
    /// more). Errors unless `beta` is finite and non-negative.
    pub fn new(beta: f64) -> Result<Self> {
        if !(beta.is_finite() && beta >= 0.0) {
            return Err(Error::config(
                "gravity.beta",
                format!("{beta} must be a finite number >= 0"),
            ));
        }
        Ok(MadgwickImu { beta, q: None })
    }

    /// Starts from a known attitude (world from sensor) instead of the first accelerometer sample.
    pub fn with_attitude(mut self, world_from_sensor: UnitQuaternion<f64>) -> Self {
        self.q = Some(world_from_sensor);
        self
    }

    /// Current attitude (world from sensor), `None` before the first sample.
    pub fn attitude(&self) -> Option<UnitQuaternion<f64>> {
        self.q
    }

    /// Feeds one accelerometer (m/s², specific force) and gyroscope (rad/s) sample taken
    /// `dt_s` after the previous one; returns the unit up-vector in the sensor frame.
    ///
    /// The first sample initializes the attitude from the accelerometer (zero yaw).
    pub fn update(
        &mut self,
        acc_ms2: Vector3<f64>,
        gyro_rads: Vector3<f64>,
        dt_s: f64,
    ) -> Vector3<f64> {
        let q = match self.q {
            None => {
                let q = attitude_from_up(&acc_ms2);
                self.q = Some(q);
                return q.inverse_transform_vector(&Vector3::z());
            }
            Some(q) => q,
        };
        let (w, x, y, z) = (q.w, q.i, q.j, q.k);
        // q̇ = ½ q ⊗ (0, ω)
        let omega = Quaternion::new(0.0, gyro_rads.x, gyro_rads.y, gyro_rads.z);
        let mut qdot = q.quaternion() * omega * 0.5;
        if let Some(a) = acc_ms2.try_normalize(1e-9) {
            // f = q̄ e_z q − â with the homogeneous quadratic form (equal to Madgwick's on unit
            // quaternions, but its gradient is equivariant: rotating the sensor data rotates
            // the estimate exactly). J = ∂f/∂(w, x, y, z); step along −Jᵀ f / |Jᵀ f|.
            let f = [
                2.0 * (x * z - w * y) - a.x,
                2.0 * (w * x + y * z) - a.y,
                w * w - x * x - y * y + z * z - a.z,
            ];
            let g = Quaternion::new(
                -2.0 * y * f[0] + 2.0 * x * f[1] + 2.0 * w * f[2],
                2.0 * z * f[0] + 2.0 * w * f[1] - 2.0 * x * f[2],
                -2.0 * w * f[0] + 2.0 * z * f[1] - 2.0 * y * f[2],
                2.0 * x * f[0] + 2.0 * y * f[1] + 2.0 * z * f[2],
            );
            let n = g.norm();
            if n > 1e-12 {
                qdot -= g * (self.beta / n);
            }
        }
        let next = q.quaternion() + qdot * dt_s;
        let q = UnitQuaternion::try_new(next, 1e-12).unwrap_or(q);
        self.q = Some(q);
        q.inverse_transform_vector(&Vector3::z())
    }
}

/// Runs the filter over a whole recording at `rate_hz`, the attitude initialized from the
/// mean of the first 0.5 s of accelerometer samples; returns unit up-vectors.
pub fn up_imu(
    acc_ms2: &[Vector3<f64>],
    gyro_rads: &[Vector3<f64>],
    rate_hz: f64,
    beta: f64,
) -> Result<Vec<Vector3<f64>>> {
    if gyro_rads.len() != acc_ms2.len() {
        return Err(Error::data(
            "",
            format!(
                "{} accelerometer but {} gyroscope samples",
                acc_ms2.len(),
                gyro_rads.len()
            ),
        ));
    }
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(Error::config(
            "gravity.rate_hz",
            format!("sample rate {rate_hz} Hz must be positive"),
        ));
    }
    let dt = 1.0 / rate_hz;
    let m = ((rate_hz * 0.5).ceil() as usize).clamp(1, acc_ms2.len().max(1));
    let a0: Vector3<f64> = acc_ms2.iter().take(m).sum();
    let mut f = MadgwickImu::new(beta)?;
    if a0.norm() > 1e-9 {
        f = f.with_attitude(attitude_from_up(&a0));
    }
    Ok(acc_ms2
        .iter()
        .zip(gyro_rads)
        .map(|(a, g)| f.update(*a, *g, dt))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn madgwick_converges_to_static_tilt() {
        let acc = Vector3::new(1.0, 2.0, 9.0);
        let mut f = MadgwickImu::new(0.1)
            .unwrap()
            .with_attitude(UnitQuaternion::identity());
        let mut up = Vector3::z();
        for _ in 0..2000 {
            up = f.update(acc, Vector3::zeros(), 0.02);
        }
        // A fixed-size normalized quaternion step of beta*dt chatters within about a rotation
        // of 2*beta*dt = 4e-3 rad of the optimum.
        let err = up.angle(&acc.normalize());
        assert!(err < 5e-3, "{err} rad");
    }

    #[test]
    fn negative_beta_is_a_config_error() {
        assert!(matches!(MadgwickImu::new(-0.1), Err(Error::Config { .. })));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn madgwick_attitude_stays_unit(
            ax in -20.0..20.0f64, ay in -20.0..20.0f64, az in -20.0..20.0f64,
            gx in -5.0..5.0f64, gy in -5.0..5.0f64, gz in -5.0..5.0f64,
        ) {
            let mut f = MadgwickImu::new(0.1).unwrap();
            for i in 0..50 {
                let s = (i as f64 * 0.37).sin();
                let up = f.update(Vector3::new(ax, ay + s, az), Vector3::new(gx * s, gy, gz), 0.02);
                prop_assert!((up.norm() - 1.0).abs() < 1e-9);
                prop_assert!((f.attitude().unwrap().quaternion().norm() - 1.0).abs() < 1e-9);
            }
        }
    }
}
