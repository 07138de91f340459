//! [`Trace`]: one recording on a uniform clock, the type every reader and the simulator return.
use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// Default uniform sample rate of traces, in Hz (the paper works at 50 Hz).
pub const DEFAULT_RATE_HZ: f64 = 50.0;

/// The data set a trace comes from, which decides its split rule (MagPIE's own for
/// `magpie`). Stored (in caches, run records) by the names below.
///
/// ```
/// use magcore::trace::DatasetKind;
/// assert_eq!("ilc20".parse::<DatasetKind>().unwrap(), DatasetKind::Ilc20);
/// assert_eq!(serde_json::to_string(&DatasetKind::Synth).unwrap(), r#""synth""#);
/// assert!("ilc".parse::<DatasetKind>().unwrap_err().to_string().contains("magpie, ilc20, csv, synth"));
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DatasetKind {
    /// A MagPIE folder (io::magpie).
    Magpie,
    /// Indoor Location Competition 2.0 floors (io::ilc).
    Ilc20,
    /// A CSV recording (io::csv).
    #[default]
    Csv,
    /// The simulator (synth).
    Synth,
}

crate::named_enum!(DatasetKind, key = "dataset", error = Error, {
    Magpie => "magpie",
    Ilc20 => "ilc20",
    Csv => "csv",
    Synth => "synth",
});

/// Where a trace comes from.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TraceMeta {
    /// The data set.
    pub dataset: DatasetKind,
    /// Building or site (`csl`, `talbot`, `loomis`, an ILC site id, `sim-csl`, ...).
    pub building: String,
    /// Floor name when known (ILC `B1`, `F6`).
    pub floor: Option<String>,
    /// Trial / trace identifier, unique within the building.
    pub trial: String,
    /// `handheld`, `robot`, or `unknown`.
    pub platform: String,
    /// Device (brand and model) when known.
    pub device: Option<String>,
    /// MagPIE live loads flag when known.
    pub live_loads: Option<bool>,
    /// Source file or directory.
    pub source: String,
    /// Units detected or assumed by the reader, for reports (e.g. `mag=uT accel=m/s2 time=s`).
    pub units: String,
    /// Absolute start time (Unix seconds) when the source has one.
    pub t0_unix_s: Option<f64>,
    /// Span of the source's own ground truth in seconds (ILC: first to last waypoint), when
    /// it differs from the resampled duration.
    pub gt_span_s: Option<f64>,
    /// Path length of the source's own ground truth in metres (ILC: straight segments
    /// between waypoints), when known.
    pub gt_path_m: Option<f64>,
}

impl TraceMeta {
    /// The survey trial this trace is, when its [`TraceMeta::trial`] is a survey trial's name
    /// ([`SurveyTrial::name`]); `None` for any other trace.
    ///
    /// ```
    /// use magcore::trace::{SurveyTrial, TraceMeta};
    /// let meta = TraceMeta { trial: "p01-fwd-t4".into(), ..TraceMeta::default() };
    /// assert_eq!(meta.survey_trial(), Some(SurveyTrial { path: 1, reverse: false, trial: 4 }));
    /// ```
    pub fn survey_trial(&self) -> Option<SurveyTrial> {
        SurveyTrial::parse(&self.trial)
    }
}

/// The trial of a survey trace (a MagPIE-protocol survey: fixed paths walked both ways in
/// repeated trials): which path, which direction, which repetition. Its
/// [`name`](SurveyTrial::name) is the trace's `meta.trial`; the simulator names its survey
/// trials so, and the split reads them back with [`TraceMeta::survey_trial`].
///
/// ```
/// use magcore::trace::SurveyTrial;
/// let t = SurveyTrial { path: 3, reverse: true, trial: 2 };
/// assert_eq!(t.name(), "p03-rev-t2");
/// assert_eq!(SurveyTrial::parse("p03-rev-t2"), Some(t));
/// assert_eq!(SurveyTrial::parse("7"), None);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct SurveyTrial {
    /// Path index within the building.
    pub path: usize,
    /// Walked from the path's last point to its first.
    pub reverse: bool,
    /// Repetition within the path and direction, from 0.
    pub trial: usize,
}

impl SurveyTrial {
    /// `p<path, two digits>-<fwd|rev>-t<trial>`.
    pub fn name(&self) -> String {
        let dir = if self.reverse { "rev" } else { "fwd" };
        format!("p{:02}-{dir}-t{}", self.path, self.trial)
    }

    /// The trial named `name` by [`SurveyTrial::name`], `None` for any other text.
    pub fn parse(name: &str) -> Option<SurveyTrial> {
        let mut parts = name.split('-');
        let path = parts.next()?.strip_prefix('p')?.parse().ok()?;
        let reverse = match parts.next()? {
            "fwd" => false,
            "rev" => true,
            _ => return None,
        };
        let trial = parts.next()?.strip_prefix('t')?.parse().ok()?;
        parts.next().is_none().then_some(SurveyTrial {
            path,
            reverse,
            trial,
        })
    }
}

/// One recording, resampled to a uniform rate.
///
/// All per-sample vectors have the same length [`Trace::len`]. Sensor vectors are in the
/// sensor (device) frame with Android axes (x right, y up the screen, z out of the screen).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trace {
    /// Provenance.
    pub meta: TraceMeta,
    /// Uniform sample rate in Hz.
    pub rate_hz: f64,
    /// Time of each sample in seconds since the first sample (`t_s[0] == 0`).
    pub t_s: Vec<f64>,
    /// Magnetometer, µT, sensor frame.
    pub mag_ut: Vec<Vector3<f64>>,
    /// Accelerometer (specific force, gravity included, +9.81 on the up axis at rest), m/s².
    pub acc_ms2: Vec<Vector3<f64>>,
    /// Gyroscope, rad/s, when present.
    pub gyro_rads: Option<Vec<Vector3<f64>>>,
    /// Ground-truth position (x, y) in metres in the building frame, one per sample; `None`
    /// for a recording without ground truth (a phone in production: localize it, but do
    /// not train or evaluate on it, [`Trace::truth`]).
    pub pos_m: Option<Vec<[f64; 2]>>,
    /// Ground-truth height in metres, when known.
    pub z_m: Option<Vec<f64>>,
    /// Device attitude (world from device) when known: ILC rotation vector, simulator truth.
    pub world_from_device: Option<Vec<UnitQuaternion<f64>>>,
}

impl Trace {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    /// True when the trace has no samples.
    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }

    /// Duration in seconds (last minus first sample time).
    pub fn duration_s(&self) -> f64 {
        match (self.t_s.first(), self.t_s.last()) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        }
    }

    /// The ground-truth positions, or an error naming the trace's source and `purpose` (what
    /// needed them) when the recording has none.
    ///
    /// ```
    /// use magcore::{Trace, TraceMeta};
    /// let mut trace = Trace {
    ///     meta: TraceMeta::default(), rate_hz: 50.0, t_s: vec![0.0, 0.02],
    ///     mag_ut: vec![Default::default(); 2], acc_ms2: vec![Default::default(); 2],
    ///     gyro_rads: None, pos_m: Some(vec![[0.0, 0.0]; 2]), z_m: None, world_from_device: None,
    /// };
    /// assert_eq!(trace.truth("evaluation").unwrap().len(), 2);
    /// trace.pos_m = None;
    /// let e = trace.truth("evaluation").unwrap_err().to_string();
    /// assert!(e.contains("no ground-truth positions") && e.contains("evaluation"), "{e}");
    /// ```
    pub fn truth(&self, purpose: &str) -> Result<&[[f64; 2]]> {
        self.pos_m.as_deref().ok_or_else(|| {
            Error::data(
                &self.meta.source,
                format!(
                    "the recording has no ground-truth positions (x, y), which {purpose} needs"
                ),
            )
        })
    }

    /// Whether the trace has ground-truth positions.
    pub fn has_truth(&self) -> bool {
        self.pos_m.is_some()
    }

    /// Length of the ground-truth path in the (x, y) plane, metres (`None` without ground
    /// truth).
    pub fn distance_m(&self) -> Option<f64> {
        self.pos_m.as_deref().map(crate::geometry::path_length)
    }

    /// Checks that every per-sample vector has the trace's length and that values are finite.
    pub fn validate(&self) -> Result<()> {
        let n = self.len();
        let src = self.meta.source.clone();
        let check = |name: &str, len: usize| -> Result<()> {
            if len != n {
                return Err(Error::data(
                    &src,
                    format!("{name} has {len} samples, time has {n}"),
                ));
            }
            Ok(())
        };
        check("mag_ut", self.mag_ut.len())?;
        check("acc_ms2", self.acc_ms2.len())?;
        if let Some(p) = &self.pos_m {
            check("pos_m", p.len())?;
        }
        if let Some(g) = &self.gyro_rads {
            check("gyro_rads", g.len())?;
        }
        if let Some(z) = &self.z_m {
            check("z_m", z.len())?;
        }
        if let Some(q) = &self.world_from_device {
            check("world_from_device", q.len())?;
        }
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0) {
            return Err(Error::data(
                &src,
                format!("rate {} Hz is not a positive number", self.rate_hz),
            ));
        }
        let finite3 = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite());
        if let Some(i) = self.mag_ut.iter().position(|v| !finite3(v)) {
            return Err(Error::data(
                &src,
                format!("magnetometer sample {i} is not finite"),
            ));
        }
        if let Some(i) = self.acc_ms2.iter().position(|v| !finite3(v)) {
            return Err(Error::data(
                &src,
                format!("accelerometer sample {i} is not finite"),
            ));
        }
        if let Some(i) = self
            .pos_m
            .iter()
            .flatten()
            .position(|p| !(p[0].is_finite() && p[1].is_finite()))
        {
            return Err(Error::data(
                &src,
                format!("position sample {i} is not finite"),
            ));
        }
        Ok(())
    }

    /// A copy of samples `range` (times shifted so the first is 0).
    pub fn slice(&self, range: std::ops::Range<usize>) -> Trace {
        let t0 = self.t_s.get(range.start).copied().unwrap_or(0.0);
        Trace {
            meta: self.meta.clone(),
            rate_hz: self.rate_hz,
            t_s: self.t_s[range.clone()].iter().map(|t| t - t0).collect(),
            mag_ut: self.mag_ut[range.clone()].to_vec(),
            acc_ms2: self.acc_ms2[range.clone()].to_vec(),
            gyro_rads: self.gyro_rads.as_ref().map(|g| g[range.clone()].to_vec()),
            pos_m: self.pos_m.as_ref().map(|p| p[range.clone()].to_vec()),
            z_m: self.z_m.as_ref().map(|z| z[range.clone()].to_vec()),
            world_from_device: self
                .world_from_device
                .as_ref()
                .map(|q| q[range.clone()].to_vec()),
        }
    }
}
