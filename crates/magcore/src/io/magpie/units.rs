//! MagPIE unit detection (doc §4-5 of `shared/docs/magpie-format.md`): time from the median
//! step, accelerometer from the median norm, gyroscope from the 99th percentile norm,
//! magnetometer from the median norm, positions in cm from the median speed. Every factor
//! multiplies the file's values into s, m/s², rad/s, µT or m; [`UnitOverrides`] fixes any.
use std::ops::RangeInclusive;
use std::path::Path;

use super::parse::RawStream;
use super::{TrialFiles, UnitOverrides};
use crate::error::{Error, Result};
use crate::io::ReadReport;
use crate::resample::median_step;
use crate::stats;

/// The sensor units of one trial: factors and names.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct SensorUnits {
    /// Time factor to seconds per stream (accel, gyro, mag, gt).
    pub time_to_s: [f64; 4],
    /// Accelerometer factor to m/s².
    pub accel_to_ms2: f64,
    /// Gyroscope factor to rad/s.
    pub gyro_to_rads: f64,
    /// Magnetometer factor to µT.
    pub mag_to_ut: f64,
    /// Names of the accelerometer's time, accel, gyro and mag units (`s`, `m/s2`, ...).
    pub names: [&'static str; 4],
}

impl SensorUnits {
    /// Detects (or takes from `fixed`) the units of the four streams (accel, gyro, mag,
    /// gt); `label` names the trial in the warning about accelerometer and magnetometer
    /// clocks that disagree.
    pub fn detect(
        files: &TrialFiles,
        streams: &[RawStream; 4],
        fixed: &UnitOverrides,
        label: &str,
        report: &mut ReadReport,
    ) -> Result<SensorUnits> {
        let [acc, gyro, mag, gt] = streams;
        let (ts_acc, tu) = time_unit(&files.accel, acc, fixed.time_to_s)?;
        let (ts_gyro, _) = time_unit(&files.gyro, gyro, fixed.time_to_s)?;
        let (ts_mag, tu_mag) = time_unit(&files.mag, mag, fixed.time_to_s)?;
        let (ts_gt, _) = time_unit(&files.gt, gt, fixed.time_to_s)?;
        let (fa, au) = accel_unit(&files.accel, acc, fixed.accel_to_ms2)?;
        let (fg, gu) = gyro_unit(gyro, fixed.gyro_to_rads);
        let (fm, mu) = mag_unit(&files.mag, mag, fixed.mag_to_ut)?;
        if tu != tu_mag {
            report.warn(format!(
                "{label}: accel time looks like {tu}, mag time like {tu_mag}"
            ));
        }
        Ok(SensorUnits {
            time_to_s: [ts_acc, ts_gyro, ts_mag, ts_gt],
            accel_to_ms2: fa,
            gyro_to_rads: fg,
            mag_to_ut: fm,
            names: [tu, au, gu, mu],
        })
    }
}

/// Position factor to metres and its name from the median speed in file units per second
/// (doc §5): 30..250 is cm (converted, warned and counted as `positions_cm_converted`);
/// otherwise metres, with a warning when a hand-held walk is not 0.3..2.5 m/s.
pub(super) fn position_unit(
    speed: f64,
    fixed: Option<f64>,
    platform: &str,
    label: &str,
    report: &mut ReadReport,
) -> (f64, &'static str) {
    match fixed {
        Some(f) => (f, "fixed"),
        None if (30.0..=250.0).contains(&speed) => {
            report.warn(format!(
                "{label}: median speed {speed:.1} units/s looks like cm; converting to m"
            ));
            report.repair("positions_cm_converted", 1);
            (0.01, "cm")
        }
        None => {
            if platform == "handheld" && !(0.3..=2.5).contains(&speed) {
                report.warn(format!(
                    "{label}: median walking speed {speed:.2} m/s is outside 0.3..2.5"
                ));
            }
            (1.0, "m")
        }
    }
}

/// [`stats::percentile`], 0 for no values (a stream too short to judge passes no check).
fn percentile_or_zero(v: &[f64], q: f64) -> f64 {
    let p = stats::percentile(v, q);
    if p.is_nan() { 0.0 } else { p }
}

/// [`percentile_or_zero`] at 50 %.
pub(super) fn median_or_zero(v: &[f64]) -> f64 {
    percentile_or_zero(v, 50.0)
}

/// The norm of each row's first three values.
fn norms(s: &RawStream) -> Vec<f64> {
    (0..s.len()).map(|i| s.vec3(i).norm()).collect()
}

/// A unit a stream may be in: the range of its statistic that the unit explains, its factor
/// to the reader's unit, its name.
type Unit = (RangeInclusive<f64>, f64, &'static str);

/// `(fixed, "fixed")` when the unit is given, else the first of `units` whose range holds
/// `statistic()`; otherwise the statistic, for the error.
fn detect(
    fixed: Option<f64>,
    statistic: impl FnOnce() -> f64,
    units: &[Unit],
) -> std::result::Result<(f64, &'static str), f64> {
    if let Some(f) = fixed {
        return Ok((f, "fixed"));
    }
    let v = statistic();
    units
        .iter()
        .find(|(range, _, _)| range.contains(&v))
        .map(|&(_, factor, name)| (factor, name))
        .ok_or(v)
}

/// Time units by median step (doc §4).
const TIME_UNITS: [Unit; 4] = [
    (1e-3..=0.5, 1.0, "s"),
    (1.0..=500.0, 1e-3, "ms"),
    (1e3..=5e5, 1e-6, "us"),
    (1e6..=5e8, 1e-9, "ns"),
];
/// Accelerometer units by median |a|.
const ACCEL_UNITS: [Unit; 2] = [(8.5..=11.0, 1.0, "m/s2"), (0.85..=1.15, 9.80665, "g")];
/// Magnetometer units by median |m|.
const MAG_UNITS: [Unit; 5] = [
    (15.0..=150.0, 1.0, "uT"),
    (0.15..=1.5, 100.0, "G"),
    (150.0..=1500.0, 0.1, "mG"),
    (1.5e-5..=1.5e-4, 1e6, "T"),
    (1.5e4..=1.5e5, 1e-3, "nT"),
];

/// Time factor to seconds from the median step (doc §4).
fn time_unit(path: &Path, s: &RawStream, fixed: Option<f64>) -> Result<(f64, &'static str)> {
    detect(fixed, || median_step(&s.t).unwrap_or(0.0), &TIME_UNITS).map_err(|d| {
        Error::data(
            path,
            format!(
                "median time step {d} fits no unit (s 1e-3..0.5, ms 1..500, us 1e3..5e5, ns 1e6..5e8); set the time unit explicitly"
            ),
        )
    })
}

fn accel_unit(path: &Path, s: &RawStream, fixed: Option<f64>) -> Result<(f64, &'static str)> {
    detect(fixed, || median_or_zero(&norms(s)), &ACCEL_UNITS).map_err(|m| {
        Error::data(
            path,
            format!("median |a| = {m} is neither m/s2 (8.5..11) nor g (0.85..1.15)"),
        )
    })
}

fn gyro_unit(s: &RawStream, fixed: Option<f64>) -> (f64, &'static str) {
    if let Some(f) = fixed {
        return (f, "fixed");
    }
    if percentile_or_zero(&norms(s), 99.0) <= 10.0 {
        (1.0, "rad/s")
    } else {
        (std::f64::consts::PI / 180.0, "deg/s")
    }
}

fn mag_unit(path: &Path, s: &RawStream, fixed: Option<f64>) -> Result<(f64, &'static str)> {
    detect(fixed, || median_or_zero(&norms(s)), &MAG_UNITS).map_err(|m| {
        Error::data(
            path,
            format!("median |m| = {m} fits no unit (uT, G, mG, T, nT)"),
        )
    })
}
