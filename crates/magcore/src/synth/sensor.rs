//! Smartphone sensor errors (docs/synthetic-data-physics.md §6): magnetometer soft and hard
//! iron, noise and quantization; accelerometer and gyroscope noise, bias and quantization.
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use super::SimRng;
use super::random::gauss3;
use crate::error::{Error, Result};

/// Magnetometer error parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MagSensorParams {
    /// White noise σ per axis, µT.
    pub noise_ut: f64,
    /// Quantization step, µT (0 = none).
    pub lsb_ut: f64,
    /// Residual hard iron per walk, σ per axis, µT.
    pub hard_iron_sd_ut: f64,
    /// Soft iron: S = I + E, E symmetric with entries of this σ.
    pub soft_iron_sd: f64,
}

impl Default for MagSensorParams {
    fn default() -> Self {
        MagSensorParams {
            noise_ut: 0.5,
            lsb_ut: 0.15,
            hard_iron_sd_ut: 1.5,
            soft_iron_sd: 0.02,
        }
    }
}

/// Accelerometer or gyroscope error parameters (units of the sensor: m/s² or rad/s).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InertialSensorParams {
    /// White noise σ per axis at the output rate.
    pub noise: f64,
    /// Constant bias per walk, σ per axis.
    pub bias_sd: f64,
    /// Quantization step (0 = none).
    pub lsb: f64,
}

/// All sensor error parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorParams {
    /// Magnetometer.
    pub mag: MagSensorParams,
    /// Accelerometer, m/s² (default: 180 µg/√Hz ≈ 0.008 m/s² rms at 50 Hz, bias 0.05, LSB 0.0024).
    pub acc: InertialSensorParams,
    /// Gyroscope, rad/s (default: 0.035 °/s rms, bias 0.3 °/s, LSB 0.061 °/s).
    pub gyro: InertialSensorParams,
}

impl Default for SensorParams {
    fn default() -> Self {
        let d = std::f64::consts::PI / 180.0;
        SensorParams {
            mag: MagSensorParams::default(),
            acc: InertialSensorParams {
                noise: 0.008,
                bias_sd: 0.05,
                lsb: 0.0024,
            },
            gyro: InertialSensorParams {
                noise: 0.035 * d,
                bias_sd: 0.3 * d,
                lsb: 0.061 * d,
            },
        }
    }
}

impl SensorParams {
    /// Checks that every parameter is finite and non-negative; errors name the key.
    pub fn validate(&self) -> Result<()> {
        let m = &self.mag;
        let items = [
            ("sensor.mag.noise_ut", m.noise_ut, 50.0),
            ("sensor.mag.lsb_ut", m.lsb_ut, 10.0),
            ("sensor.mag.hard_iron_sd_ut", m.hard_iron_sd_ut, 500.0),
            ("sensor.mag.soft_iron_sd", m.soft_iron_sd, 0.3),
            ("sensor.acc.noise", self.acc.noise, 10.0),
            ("sensor.acc.bias_sd", self.acc.bias_sd, 10.0),
            ("sensor.acc.lsb", self.acc.lsb, 1.0),
            ("sensor.gyro.noise", self.gyro.noise, 1.0),
            ("sensor.gyro.bias_sd", self.gyro.bias_sd, 1.0),
            ("sensor.gyro.lsb", self.gyro.lsb, 0.1),
        ];
        for (k, v, max) in items {
            if !(0.0..=max).contains(&v) {
                return Err(Error::config(k, format!("must be 0-{max}")));
            }
        }
        Ok(())
    }
}

/// The errors of one phone during one walk (drawn once per walk).
#[derive(Debug, Clone, PartialEq)]
pub struct SensorModel {
    params: SensorParams,
    ideal: bool,
    soft_iron: Matrix3<f64>,
    hard_iron_ut: Vector3<f64>,
    acc_bias: Vector3<f64>,
    gyro_bias: Vector3<f64>,
}

fn quantize(v: Vector3<f64>, lsb: f64) -> Vector3<f64> {
    if lsb > 0.0 {
        v.map(|x| (x / lsb).round() * lsb)
    } else {
        v
    }
}

impl SensorModel {
    /// Draws the per-walk errors; `ideal` gives a perfect sensor (and draws nothing).
    pub fn draw(params: &SensorParams, ideal: bool, rng: &mut SimRng) -> SensorModel {
        let mut m = SensorModel {
            params: params.clone(),
            ideal,
            soft_iron: Matrix3::identity(),
            hard_iron_ut: Vector3::zeros(),
            acc_bias: Vector3::zeros(),
            gyro_bias: Vector3::zeros(),
        };
        if !ideal {
            let sd = params.mag.soft_iron_sd;
            let d = gauss3(rng) * sd;
            let o = gauss3(rng) * sd;
            m.soft_iron = Matrix3::new(
                1.0 + d.x,
                o.x,
                o.y,
                o.x,
                1.0 + d.y,
                o.z,
                o.y,
                o.z,
                1.0 + d.z,
            );
            m.hard_iron_ut = gauss3(rng) * params.mag.hard_iron_sd_ut;
            m.acc_bias = gauss3(rng) * params.acc.bias_sd;
            m.gyro_bias = gauss3(rng) * params.gyro.bias_sd;
        }
        m
    }

    /// Magnetometer reading for the true field `b_device_ut` (device frame), µT.
    pub fn magnetometer(&self, b_device_ut: Vector3<f64>, rng: &mut SimRng) -> Vector3<f64> {
        if self.ideal {
            return b_device_ut;
        }
        let p = &self.params.mag;
        quantize(
            self.soft_iron * b_device_ut + self.hard_iron_ut + gauss3(rng) * p.noise_ut,
            p.lsb_ut,
        )
    }

    /// Accelerometer reading for the true specific force (device frame), m/s².
    pub fn accelerometer(&self, f_ms2: Vector3<f64>, rng: &mut SimRng) -> Vector3<f64> {
        if self.ideal {
            return f_ms2;
        }
        let p = &self.params.acc;
        quantize(f_ms2 + self.acc_bias + gauss3(rng) * p.noise, p.lsb)
    }

    /// Gyroscope reading for the true body rate (device frame), rad/s.
    pub fn gyroscope(&self, w_rads: Vector3<f64>, rng: &mut SimRng) -> Vector3<f64> {
        if self.ideal {
            return w_rads;
        }
        let p = &self.params.gyro;
        quantize(w_rads + self.gyro_bias + gauss3(rng) * p.noise, p.lsb)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn ideal_sensor_is_exact() {
        let mut rng = SimRng::seed_from_u64(1);
        let m = SensorModel::draw(&SensorParams::default(), true, &mut rng);
        let v = Vector3::new(1.234567, -20.0, 44.4);
        assert_eq!(m.magnetometer(v, &mut rng), v);
        assert_eq!(m.accelerometer(v, &mut rng), v);
        assert_eq!(m.gyroscope(v, &mut rng), v);
    }

    #[test]
    fn magnetometer_is_quantized_and_noisy_with_the_configured_sigma() {
        let mut rng = SimRng::seed_from_u64(2);
        let params = SensorParams {
            mag: MagSensorParams {
                hard_iron_sd_ut: 0.0,
                soft_iron_sd: 0.0,
                ..Default::default()
            },
            ..Default::default()
        };
        let m = SensorModel::draw(&params, false, &mut rng);
        let truth = Vector3::new(10.0, 20.0, -45.0);
        let n = 20_000;
        let mut var = 0.0;
        for _ in 0..n {
            let r = m.magnetometer(truth, &mut rng);
            for x in r.iter() {
                let steps = x / 0.15;
                assert!((steps - steps.round()).abs() < 1e-6);
            }
            var += (r - truth).norm_squared() / 3.0;
        }
        let sd = (var / n as f64).sqrt();
        assert!((0.48..0.54).contains(&sd), "noise sd {sd}");
    }

    #[test]
    fn negative_parameters_are_rejected_by_name() {
        let mut p = SensorParams::default();
        p.gyro.noise = -1.0;
        assert!(
            p.validate()
                .unwrap_err()
                .to_string()
                .contains("sensor.gyro.noise")
        );
    }
}
