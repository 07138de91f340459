//! Segments -> [`Trace`] assembly, shared by the three readers (CSV, ILC, MagPIE).
//!
//! A reader turns its file into streams with times in seconds and finds where they overlap
//! without gaps ([`crate::resample::segments`]); from there the steps are the same for every
//! format, and live here once:
//!
//! 1. [`clocks`] lays a uniform clock at [`ReadOptions::rate_hz`] over each segment. A clock
//!    with fewer than [`ReadOptions::min_samples`] samples is dropped with a warning and
//!    counted as `short_segments_dropped`; more than one clock left is a split recording,
//!    warned about and counted as `segments_split` (clocks - 1).
//! 2. [`assemble`] samples every stream on each clock ([`crate::resample`]: linear, nlerp
//!    for attitudes) into one validated [`Trace`] per clock. The trial of a split recording's
//!    `k`-th trace (from 1) is `<trial>-s<k>`, its `t0_unix_s` is the recording's origin plus
//!    the clock's start, and the recording-wide `gt_span_s` / `gt_path_m` are left out.
use nalgebra::{UnitQuaternion, Vector3};

use super::{ReadOptions, ReadReport};
use crate::error::Result;
use crate::resample::{Segment, grid, interp_quat, interp_scalar, interp_vec3, interp_xy};
use crate::trace::{Trace, TraceMeta};

/// One stream of a recording: strictly increasing times in seconds (on the clocks' origin)
/// and one value per time.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Stream<'a, T> {
    /// Times, seconds.
    pub t_s: &'a [f64],
    /// Values, one per time.
    pub values: &'a [T],
}

impl<'a, T> Stream<'a, T> {
    /// The stream `(t_s, values)`.
    pub fn new(t_s: &'a [f64], values: &'a [T]) -> Self {
        Stream { t_s, values }
    }
}

/// The streams a [`Trace`] is sampled from, in the units of [`Trace`]'s fields.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Streams<'a> {
    /// Magnetometer, µT.
    pub mag_ut: Stream<'a, Vector3<f64>>,
    /// Accelerometer (gravity included), m/s².
    pub acc_ms2: Stream<'a, Vector3<f64>>,
    /// Gyroscope, rad/s, when recorded.
    pub gyro_rads: Option<Stream<'a, Vector3<f64>>>,
    /// Ground-truth position (x, y), metres, when the source has it.
    pub pos_m: Option<Stream<'a, [f64; 2]>>,
    /// Ground-truth height, metres, when recorded.
    pub z_m: Option<Stream<'a, f64>>,
    /// Attitude, world from device, when recorded.
    pub world_from_device: Option<Stream<'a, UnitQuaternion<f64>>>,
}

/// Uniform clocks over `segments` (step 1 of the module doc). `label` names the recording in
/// warnings (a file, or a MagPIE trial).
pub(crate) fn clocks(
    segments: &[Segment],
    opts: &ReadOptions,
    label: &str,
    report: &mut ReadReport,
) -> Vec<Vec<f64>> {
    let mut out = Vec::with_capacity(segments.len());
    for s in segments {
        let g = grid(*s, opts.rate_hz);
        if g.len() < opts.min_samples.max(1) {
            report.warn(format!(
                "{label}: dropped a {:.3} s segment (fewer than {} samples)",
                s.duration_s(),
                opts.min_samples
            ));
            report.repair("short_segments_dropped", 1);
            continue;
        }
        out.push(g);
    }
    if out.len() > 1 {
        report.warn(format!(
            "{label}: split into {} segments at gaps over {} s",
            out.len(),
            opts.max_gap_s
        ));
        report.repair("segments_split", out.len() - 1);
    }
    out
}

/// One validated [`Trace`] per clock (step 2 of the module doc). `meta` is the recording's
/// metadata (its `trial` unsplit); `t0_unix_s` is the Unix time of the clocks' origin, when
/// the recording has one.
pub(crate) fn assemble(
    clocks: &[Vec<f64>],
    meta: &TraceMeta,
    t0_unix_s: Option<f64>,
    streams: &Streams<'_>,
    rate_hz: f64,
) -> Result<Vec<Trace>> {
    let split = clocks.len() > 1;
    let mut out = Vec::with_capacity(clocks.len());
    for (k, g) in clocks.iter().enumerate() {
        let g0 = g[0];
        let mut meta = meta.clone();
        if split {
            meta.trial = format!("{}-s{}", meta.trial, k + 1);
            meta.gt_span_s = None;
            meta.gt_path_m = None;
        }
        meta.t0_unix_s = t0_unix_s.map(|t0| t0 + g0);
        let trace = Trace {
            meta,
            rate_hz,
            t_s: g.iter().map(|t| t - g0).collect(),
            mag_ut: interp_vec3(streams.mag_ut.t_s, streams.mag_ut.values, g),
            acc_ms2: interp_vec3(streams.acc_ms2.t_s, streams.acc_ms2.values, g),
            gyro_rads: streams.gyro_rads.map(|s| interp_vec3(s.t_s, s.values, g)),
            pos_m: streams.pos_m.map(|s| interp_xy(s.t_s, s.values, g)),
            z_m: streams.z_m.map(|s| interp_scalar(s.t_s, s.values, g)),
            world_from_device: streams
                .world_from_device
                .map(|s| interp_quat(s.t_s, s.values, g)),
        };
        trace.validate()?;
        out.push(trace);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seg(start_s: f64, end_s: f64) -> Segment {
        Segment { start_s, end_s }
    }

    #[test]
    fn short_clocks_are_dropped_warned_and_counted() {
        let mut report = ReadReport::default();
        let opts = ReadOptions {
            min_samples: 5,
            ..Default::default()
        };
        let c = clocks(
            &[seg(0.0, 1.0), seg(2.0, 2.05)],
            &opts,
            "f.csv",
            &mut report,
        );
        assert_eq!(c.len(), 1);
        assert_eq!(report.repairs.get("short_segments_dropped"), Some(&1));
        assert!(!report.repairs.contains_key("segments_split"));
        assert!(report.warnings[0].starts_with("f.csv: dropped a 0.050 s segment"));
    }

    #[test]
    fn two_clocks_are_a_counted_split() {
        let mut report = ReadReport::default();
        let c = clocks(
            &[seg(0.0, 1.0), seg(2.0, 3.0)],
            &ReadOptions::default(),
            "t",
            &mut report,
        );
        assert_eq!((c.len(), c[1].len()), (2, 51));
        assert_eq!(report.repairs.get("segments_split"), Some(&1));
        assert_eq!(report.warnings.len(), 1);
    }

    #[test]
    fn split_traces_are_named_by_segment_and_lose_the_recording_span() {
        let t = [0.0, 1.0, 2.0, 3.0];
        let v = [Vector3::new(20.0, 0.0, -40.0); 4];
        let a = [Vector3::new(0.0, 0.0, 9.8); 4];
        let p = [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]];
        let streams = Streams {
            mag_ut: Stream::new(&t, &v),
            acc_ms2: Stream::new(&t, &a),
            gyro_rads: None,
            pos_m: Some(Stream::new(&t, &p)),
            z_m: None,
            world_from_device: None,
        };
        let meta = TraceMeta {
            trial: "w".into(),
            gt_span_s: Some(3.0),
            ..Default::default()
        };
        let one = assemble(&[vec![0.0, 0.5]], &meta, Some(100.0), &streams, 2.0).unwrap();
        assert_eq!(one[0].meta.trial, "w");
        assert_eq!(one[0].meta.gt_span_s, Some(3.0));
        let two = assemble(
            &[vec![0.0, 0.5], vec![2.0, 2.5]],
            &meta,
            Some(100.0),
            &streams,
            2.0,
        )
        .unwrap();
        assert_eq!(two[1].meta.trial, "w-s2");
        assert_eq!(two[1].meta.gt_span_s, None);
        assert_eq!(two[1].meta.t0_unix_s, Some(102.0));
        assert_eq!(two[1].t_s, [0.0, 0.5]);
        assert_eq!(two[1].pos_m.as_ref().unwrap()[1], [2.5, 0.0]);
    }
}
