//! From a parsed ILC trace to resampled traces: the time base (seconds from the first
//! waypoint), the span between the first and last waypoint, positions interpolated between
//! waypoints, the streams cut into gap-free segments, and the traces' metadata.
use std::path::Path;

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use super::{IlcHeader, RawTrace, UNITS};
use crate::error::{Error, Result};
use crate::io::assemble::{self, Stream, Streams};
use crate::io::{ReadOptions, ReadReport, TrialReport, count_gaps, median_rates_hz};
use crate::resample::{Segment, segments};
use crate::trace::{DatasetKind, Trace, TraceMeta};

/// Raw magnetometer rate: `(rows - 1) / (last - first timestamp)` over all rows, in Hz.
pub fn raw_mag_rate_hz(raw: &RawTrace) -> Option<f64> {
    let (first, last) = (raw.mag.first()?.0, raw.mag.last()?.0);
    (last > first).then(|| (raw.mag.len() - 1) as f64 * 1000.0 / (last - first) as f64)
}

/// Length of the straight segments between consecutive waypoints (time order), metres.
pub fn waypoint_path_m(raw: &RawTrace) -> f64 {
    let xy: Vec<[f64; 2]> = raw.waypoints.iter().map(|w| w.1).collect();
    crate::geometry::path_length(&xy)
}

/// (site, floor) folder names when `path` is `<site>/<floor>/path_data_files/<file>`.
pub(super) fn site_floor_from_path(path: &Path) -> (Option<String>, Option<String>) {
    let parent = path.parent();
    let is_pdf = parent
        .and_then(|p| p.file_name())
        .is_some_and(|n| n == "path_data_files");
    if !is_pdf {
        return (None, None);
    }
    let floor_dir = parent.and_then(Path::parent);
    let floor = floor_dir
        .and_then(|p| p.file_name())
        .map(|n| n.to_string_lossy().into_owned());
    let site = floor_dir
        .and_then(Path::parent)
        .and_then(|p| p.file_name())
        .map(|n| n.to_string_lossy().into_owned());
    (site, floor)
}

pub(super) fn secs(v: &[(i64, [f64; 3])], base: i64) -> (Vec<f64>, Vec<Vector3<f64>>) {
    let t = v.iter().map(|r| (r.0 - base) as f64 * 1e-3).collect();
    let x = v
        .iter()
        .map(|r| Vector3::new(r.1[0], r.1[1], r.1[2]))
        .collect();
    (t, x)
}

/// Turns a parsed trace into resampled [`Trace`]s (one per gap-free segment). Streams are
/// (re)sorted by time first, so a hand-built [`RawTrace`] may be in any order.
pub fn to_traces(
    mut raw: RawTrace,
    path: &Path,
    opts: &ReadOptions,
    report: &mut ReadReport,
) -> Result<Vec<Trace>> {
    raw.sort();
    let raw_rate = raw_mag_rate_hz(&raw);
    if raw.waypoints.len() < 2 {
        return Err(Error::data(
            path,
            format!("needs 2 TYPE_WAYPOINT rows, found {}", raw.waypoints.len()),
        ));
    }
    let gt_path_m = waypoint_path_m(&raw);
    raw.drop_repeated(path, report);
    let streams = Clocked::new(&raw, path)?;
    let meta = trace_meta(&raw.header, path, raw_rate, streams.span_s, gt_path_m);
    report.add_units(UNITS);
    let label = path.display().to_string();
    let clocks = assemble::clocks(&streams.segments(opts), opts, &label, report);
    if clocks.is_empty() {
        report.warn(format!(
            "{label}: no usable samples between the first and last waypoint"
        ));
        return Ok(Vec::new());
    }
    report
        .trials
        .push(streams.trial_report(&meta, raw_rate, opts, clocks.len()));
    assemble::assemble(
        &clocks,
        &meta,
        Some(streams.base_ms as f64 * 1e-3),
        &streams.streams(),
        opts.rate_hz,
    )
}

/// The metadata shared by a trace file's traces (trial unsplit, no `t0_unix_s`).
pub(super) fn trace_meta(
    h: &IlcHeader,
    path: &Path,
    raw_rate: Option<f64>,
    span_s: f64,
    gt_path_m: f64,
) -> TraceMeta {
    let (site, floor_dir) = site_floor_from_path(path);
    let device = match (&h.brand, &h.model) {
        (Some(b), Some(m)) => Some(format!("{b} {m}")),
        (Some(b), None) => Some(b.clone()),
        (None, Some(m)) => Some(m.clone()),
        _ => None,
    };
    TraceMeta {
        dataset: DatasetKind::Ilc20,
        building: site
            .or_else(|| h.site_id.clone())
            .unwrap_or_else(|| "unknown".into()),
        floor: h.floor_name.clone().or(floor_dir),
        trial: path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default(),
        platform: "handheld".into(),
        device,
        live_loads: None,
        source: path.display().to_string(),
        units: match raw_rate {
            Some(r) => format!("{UNITS} raw_mag_hz={r}"),
            None => UNITS.to_string(),
        },
        t0_unix_s: None,
        gt_span_s: Some(span_s),
        gt_path_m: Some(gt_path_m),
    }
}

/// A trace file's streams in seconds from the first waypoint.
pub(super) struct Clocked {
    /// The first waypoint's timestamp, Unix ms: the origin of every time below.
    base_ms: i64,
    /// First to last waypoint, seconds.
    span_s: f64,
    acc_t: Vec<f64>,
    acc_v: Vec<Vector3<f64>>,
    mag_t: Vec<f64>,
    mag_v: Vec<Vector3<f64>>,
    /// Empty without `TYPE_GYROSCOPE` rows.
    gyro_t: Vec<f64>,
    gyro_v: Vec<Vector3<f64>>,
    /// Empty without `TYPE_ROTATION_VECTOR` rows.
    rot_t: Vec<f64>,
    rot_q: Vec<UnitQuaternion<f64>>,
    wp_t: Vec<f64>,
    wp_xy: Vec<[f64; 2]>,
}

impl Clocked {
    /// Converts the sorted, de-duplicated streams; the magnetometer, the accelerometer and
    /// two waypoints are required.
    pub(super) fn new(raw: &RawTrace, path: &Path) -> Result<Clocked> {
        if raw.mag.is_empty() {
            return Err(Error::data(path, "no TYPE_MAGNETIC_FIELD rows"));
        }
        if raw.acc.is_empty() {
            return Err(Error::data(path, "no TYPE_ACCELEROMETER rows"));
        }
        let (wp0, wp1) = match (raw.waypoints.first(), raw.waypoints.last()) {
            (Some(a), Some(b)) => (a.0, b.0),
            _ => return Err(Error::data(path, "needs 2 TYPE_WAYPOINT rows")),
        };
        let base = wp0;
        let (acc_t, acc_v) = secs(&raw.acc, base);
        let (mag_t, mag_v) = secs(&raw.mag, base);
        let (gyro_t, gyro_v) = secs(&raw.gyro, base);
        let (rot_t, rot_xyz) = secs(&raw.rotvec, base);
        let rot_q = rot_xyz
            .iter()
            .map(|v| {
                let w = (1.0 - v.norm_squared()).max(0.0).sqrt();
                UnitQuaternion::from_quaternion(Quaternion::new(w, v.x, v.y, v.z))
            })
            .collect();
        Ok(Clocked {
            base_ms: base,
            span_s: (wp1 - wp0) as f64 * 1e-3,
            acc_t,
            acc_v,
            mag_t,
            mag_v,
            gyro_t,
            gyro_v,
            rot_t,
            rot_q,
            wp_t: raw
                .waypoints
                .iter()
                .map(|r| (r.0 - base) as f64 * 1e-3)
                .collect(),
            wp_xy: raw.waypoints.iter().map(|r| r.1).collect(),
        })
    }

    /// The gap-free overlap of the sensor streams inside the waypoint span.
    pub(super) fn segments(&self, opts: &ReadOptions) -> Vec<Segment> {
        let mut streams: Vec<&[f64]> = vec![&self.acc_t, &self.mag_t];
        if !self.gyro_t.is_empty() {
            streams.push(&self.gyro_t);
        }
        if !self.rot_t.is_empty() {
            streams.push(&self.rot_t);
        }
        segments(&streams, opts.max_gap_s)
            .into_iter()
            .filter_map(|s| s.clip(0.0, self.span_s))
            .collect()
    }

    /// The file's row of [`ReadReport::trials`].
    pub(super) fn trial_report(
        &self,
        meta: &TraceMeta,
        raw_rate: Option<f64>,
        opts: &ReadOptions,
        segments: usize,
    ) -> TrialReport {
        let mut rates_hz = median_rates_hz(&[
            ("acc", &self.acc_t),
            ("gyro", &self.gyro_t),
            ("rotvec", &self.rot_t),
        ]);
        if let Some(r) = raw_rate {
            rates_hz.insert("mag".to_string(), r);
        }
        TrialReport {
            source: meta.source.clone(),
            building: meta.building.clone(),
            floor: meta.floor.clone(),
            platform: meta.platform.clone(),
            live_loads: None,
            trial: meta.trial.clone(),
            duration_s: self.span_s,
            path_m: meta.gt_path_m.unwrap_or_default(),
            rates_hz,
            gaps: count_gaps(
                &[&self.acc_t, &self.mag_t, &self.gyro_t, &self.rot_t],
                opts.max_gap_s,
            ),
            segments,
        }
    }

    /// The streams [`assemble::assemble`] samples.
    pub(super) fn streams(&self) -> Streams<'_> {
        Streams {
            mag_ut: Stream::new(&self.mag_t, &self.mag_v),
            acc_ms2: Stream::new(&self.acc_t, &self.acc_v),
            gyro_rads: (!self.gyro_t.is_empty()).then(|| Stream::new(&self.gyro_t, &self.gyro_v)),
            pos_m: Some(Stream::new(&self.wp_t, &self.wp_xy)),
            z_m: None,
            world_from_device: (!self.rot_t.is_empty())
                .then(|| Stream::new(&self.rot_t, &self.rot_q)),
        }
    }
}
