//! One MagPIE trial's four parsed streams -> resampled [`Trace`]s: units, one clock for all
//! streams, the sanity checks of doc §7, positions, the trial's [`TrialReport`], then the
//! shared segment assembly ([`crate::io::assemble`]).
use nalgebra::Vector3;

use super::parse::RawStream;
use super::units::{SensorUnits, median_or_zero, position_unit};
use super::{TrialFiles, TrialInfo};
use crate::error::Result;
use crate::io::assemble::{self, Stream, Streams};
use crate::io::{ReadOptions, ReadReport, TrialReport, count_gaps, median_rates_hz};
use crate::resample::segments;
use crate::trace::{DatasetKind, Trace, TraceMeta};

/// Builds the resampled traces of one trial from its four parsed streams (accel, gyro, mag,
/// gt): detects units, runs the sanity checks, records the trial's [`TrialReport`] and
/// resamples.
pub(super) fn build_trial(
    files: &TrialFiles,
    info: &TrialInfo,
    streams: [RawStream; 4],
    opts: &ReadOptions,
    report: &mut ReadReport,
) -> Result<Vec<Trace>> {
    let label = format!("{} trial {}", files.dir.display(), files.n);
    let units = SensorUnits::detect(files, &streams, &opts.magpie.units, &label, report)?;
    let [acc, gyro, mag, gt] = streams;
    let times = Times::new([&acc, &gyro, &mag, &gt], units.time_to_s);
    times.check(&label, report);
    let pos = Positions::new(&gt, &times.gt, info, opts, &label, report);
    let [tu, au, gu, mu] = units.names;
    let unit_names = format!("time={tu} accel={au} gyro={gu} mag={mu} pos={}", pos.unit);
    report.add_units(&unit_names);
    let v3 = |s: &RawStream, f: f64| -> Vec<Vector3<f64>> {
        (0..s.len()).map(|i| s.vec3(i) * f).collect()
    };
    let (acc_v, gyro_v, mag_v) = (
        v3(&acc, units.accel_to_ms2),
        v3(&gyro, units.gyro_to_rads),
        v3(&mag, units.mag_to_ut),
    );

    let segs = segments(&times.all(), opts.max_gap_s);
    if segs.is_empty() {
        report.warn(format!(
            "{label}: the four streams do not overlap in time, skipped"
        ));
        report.repair("trials_without_overlap", 1);
        return Ok(Vec::new());
    }
    let clocks = assemble::clocks(&segs, opts, &label, report);
    report
        .trials
        .push(times.trial_report(files, info, &pos, opts, clocks.len()));
    let meta = TraceMeta {
        dataset: DatasetKind::Magpie,
        building: info.building.clone(),
        trial: info.trial.clone().unwrap_or_else(|| files.n.to_string()),
        platform: info.platform.clone(),
        device: info.device.clone(),
        live_loads: info.live_loads,
        source: files.dir.display().to_string(),
        units: unit_names,
        ..Default::default()
    };
    let streams = Streams {
        mag_ut: Stream::new(&times.mag, &mag_v),
        acc_ms2: Stream::new(&times.acc, &acc_v),
        gyro_rads: Some(Stream::new(&times.gyro, &gyro_v)),
        pos_m: Some(Stream::new(&times.gt, &pos.xy)),
        z_m: Some(Stream::new(&times.gt, &pos.z)),
        world_from_device: None,
    };
    // Unix timestamps (after 1973) keep their origin; relative clocks have none.
    let t0_unix_s = (times.base > 1e8).then_some(times.base);
    assemble::assemble(&clocks, &meta, t0_unix_s, &streams, opts.rate_hz)
}

/// The four streams' times in seconds from the earliest first sample.
struct Times {
    acc: Vec<f64>,
    gyro: Vec<f64>,
    mag: Vec<f64>,
    gt: Vec<f64>,
    /// The earliest first sample, seconds in the file's clock (the origin of the above).
    base: f64,
    /// The latest first sample, seconds in the file's clock.
    last_first: f64,
}

impl Times {
    /// Scales each stream's times by its factor and moves them onto one origin.
    fn new(streams: [&RawStream; 4], time_to_s: [f64; 4]) -> Times {
        let [mut acc, mut gyro, mut mag, mut gt] = [0, 1, 2, 3]
            .map(|k| -> Vec<f64> { streams[k].t.iter().map(|t| t * time_to_s[k]).collect() });
        let firsts = [acc[0], gyro[0], mag[0], gt[0]];
        let base = firsts.into_iter().fold(f64::INFINITY, f64::min);
        let last_first = firsts.into_iter().fold(f64::NEG_INFINITY, f64::max);
        for t in [&mut acc, &mut gyro, &mut mag, &mut gt] {
            t.iter_mut().for_each(|x| *x -= base);
        }
        Times {
            acc,
            gyro,
            mag,
            gt,
            base,
            last_first,
        }
    }

    /// Accel, gyro, mag, gt.
    fn all(&self) -> [&[f64]; 4] {
        [&self.acc, &self.gyro, &self.mag, &self.gt]
    }

    /// The sanity checks of doc §7: streams starting more than 1 s apart
    /// (`trials_with_start_offset`) and ground truth covering less than 90 % of the
    /// magnetometer's time range (`trials_with_short_gt`) are warned about and counted.
    fn check(&self, label: &str, report: &mut ReadReport) {
        if self.last_first - self.base > 1.0 {
            report.warn(format!(
                "{label}: stream start times differ by {:.2} s (over 1 s)",
                self.last_first - self.base
            ));
            report.repair("trials_with_start_offset", 1);
        }
        let (m0, m1) = (self.mag[0], self.mag[self.mag.len() - 1]);
        let (g0, g1) = self.gt_range();
        let cover = (m1.min(g1) - m0.max(g0)).max(0.0) / (m1 - m0).max(1e-9);
        if cover < 0.9 {
            report.warn(format!(
                "{label}: ground truth covers {:.0} % of the magnetometer's time range",
                cover * 100.0
            ));
            report.repair("trials_with_short_gt", 1);
        }
    }

    /// First and last ground-truth time.
    fn gt_range(&self) -> (f64, f64) {
        (self.gt[0], self.gt[self.gt.len() - 1])
    }

    /// The trial's row of [`ReadReport::trials`].
    fn trial_report(
        &self,
        files: &TrialFiles,
        info: &TrialInfo,
        pos: &Positions,
        opts: &ReadOptions,
        segments: usize,
    ) -> TrialReport {
        let (g0, g1) = self.gt_range();
        TrialReport {
            source: files.dir.display().to_string(),
            building: info.building.clone(),
            floor: None,
            platform: info.platform.clone(),
            live_loads: info.live_loads,
            trial: files.n.to_string(),
            duration_s: g1 - g0,
            path_m: crate::geometry::path_length(&pos.xy),
            rates_hz: median_rates_hz(&[
                ("accel", &self.acc),
                ("gyro", &self.gyro),
                ("mag", &self.mag),
                ("gt", &self.gt),
            ]),
            gaps: count_gaps(&self.all(), opts.max_gap_s),
            segments,
        }
    }
}

/// Ground-truth positions in metres.
struct Positions {
    xy: Vec<[f64; 2]>,
    z: Vec<f64>,
    /// Name of the file's position unit (`m`, `cm`, `fixed`).
    unit: &'static str,
}

impl Positions {
    /// Converts the GT stream's (x, y, z) with [`position_unit`] (from the median speed);
    /// a height spread over 1.5 m is warned about.
    fn new(
        gt: &RawStream,
        t_gt: &[f64],
        info: &TrialInfo,
        opts: &ReadOptions,
        label: &str,
        report: &mut ReadReport,
    ) -> Positions {
        let gw = gt.width;
        let raw_xy: Vec<[f64; 2]> = (0..gt.len())
            .map(|i| [gt.values[i * gw], gt.values[i * gw + 1]])
            .collect();
        let speeds: Vec<f64> = raw_xy
            .windows(2)
            .zip(t_gt.windows(2))
            .map(|(p, t)| crate::geometry::distance(p[1], p[0]) / (t[1] - t[0]))
            .collect();
        let (fp, unit) = position_unit(
            median_or_zero(&speeds),
            opts.magpie.units.pos_to_m,
            &info.platform,
            label,
            report,
        );
        let xy: Vec<[f64; 2]> = raw_xy.iter().map(|p| [p[0] * fp, p[1] * fp]).collect();
        let z: Vec<f64> = (0..gt.len()).map(|i| gt.values[i * gw + 2] * fp).collect();
        let z_spread = z.iter().copied().fold(f64::NEG_INFINITY, f64::max)
            - z.iter().copied().fold(f64::INFINITY, f64::min);
        if z_spread > 1.5 {
            report.warn(format!(
                "{label}: height spread {z_spread:.2} m (over 1.5 m; several floors?)"
            ));
        }
        Positions { xy, z, unit }
    }
}
