//! MagPIE trials: four text files `Output_{accel,gyro,mag,gt}<N>.txt` per trial, in folders
//! below a root (layout and rules: `shared/docs/magpie-format.md`).
//!
//! - Files are found recursively and matched case-insensitively against
//!   `output_(accel|gyro|mag|gt)(\d+).txt`; a trial is the group (directory, N) and is kept
//!   only when all four files exist (incomplete groups are warned about).
//! - Building (`csl`, `talbot`, `loomis`), platform (`handheld`, `robot`) and live loads come
//!   from the path (see [`infer_info`]), or from [`MagpieOptions::overrides`].
//! - Trials in [`MagpieOptions::exclusions`] (default: Loomis handheld 8–11) are skipped.
//! - Lines split on `[\s,;]+`; CRLF, empty lines and `#`/`%` lines are fine; leading header
//!   lines are skipped (warned); extra columns are ignored (warned); too few columns is an
//!   error naming the file and line. A GT file of `t x y z` rows only is accepted.
//!   Exact duplicate rows and non-increasing timestamps are dropped and counted.
//!   A value beyond every supported unit's range (|t| > 1e19, |accel| > 1e4, |gyro| > 1e5,
//!   |mag| > 1e8, |gt| > 1e9, see [`max_abs`]) is an error naming the file and line.
//! - Units are detected per trial (time from the median step, accel from the median norm,
//!   gyro from the 99th percentile norm, mag from the median norm, positions in cm from the
//!   median speed) and written to [`TraceMeta::units`]; [`UnitOverrides`] fixes any of them.
//! - Streams are resampled onto one uniform grid over their overlap and split at gaps.
//!
//! The GT quaternion's convention is unconfirmed, so it is parsed but not put into
//! [`Trace::world_from_device`] (which stays `None`).
use std::collections::BTreeMap;
use std::path::{Component, Path, PathBuf};

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::{DataSet, ReadOptions, ReadReport, TrialReport, count_gaps, read_bytes, walk_files};
use crate::error::{Error, Result};
use crate::resample::{grid, interp_scalar, interp_vec3, interp_xy, median_step, segments};
use crate::stats;
use crate::trace::{Trace, TraceMeta};

/// A trial to leave out: (building, platform, N), compared case-insensitively.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Exclusion {
    /// `csl`, `talbot` or `loomis`.
    pub building: String,
    /// `handheld` or `robot`.
    pub platform: String,
    /// Trial number N.
    pub trial: u32,
}

/// Metadata for the trials of one directory, replacing what the path suggests.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrialOverride {
    /// The trial directory (matched as a suffix of the directory's path).
    pub dir: PathBuf,
    /// Building to use.
    pub building: Option<String>,
    /// Platform to use.
    pub platform: Option<String>,
    /// Live-loads flag to use.
    pub live_loads: Option<bool>,
}

/// Fixed unit factors (multiply the file's values to get s, m/s², rad/s, µT, m). `None`
/// means detect.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnitOverrides {
    /// Time factor to seconds.
    pub time_to_s: Option<f64>,
    /// Accelerometer factor to m/s².
    pub accel_to_ms2: Option<f64>,
    /// Gyroscope factor to rad/s.
    pub gyro_to_rads: Option<f64>,
    /// Magnetometer factor to µT.
    pub mag_to_ut: Option<f64>,
    /// Position factor to metres.
    pub pos_to_m: Option<f64>,
}

/// MagPIE reading options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MagpieOptions {
    /// Trials to skip (default: Loomis handheld 8, 9, 10, 11, after the seed paper).
    pub exclusions: Vec<Exclusion>,
    /// Per-directory metadata overrides.
    pub overrides: Vec<TrialOverride>,
    /// Unit overrides.
    pub units: UnitOverrides,
}

impl Default for MagpieOptions {
    fn default() -> Self {
        MagpieOptions {
            exclusions: (8..=11)
                .map(|n| Exclusion {
                    building: "loomis".into(),
                    platform: "handheld".into(),
                    trial: n,
                })
                .collect(),
            overrides: Vec::new(),
            units: UnitOverrides::default(),
        }
    }
}

/// The four streams of a trial.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum StreamKind {
    /// `Output_accel<N>.txt`: `t ax ay az`.
    Accel,
    /// `Output_gyro<N>.txt`: `t gx gy gz`.
    Gyro,
    /// `Output_mag<N>.txt`: `t mx my mz`.
    Mag,
    /// `Output_gt<N>.txt`: `t x y z qx qy qz qw` (or `t x y z`).
    Gt,
}

impl StreamKind {
    /// The stream's name in file names.
    pub fn name(self) -> &'static str {
        match self {
            StreamKind::Accel => "accel",
            StreamKind::Gyro => "gyro",
            StreamKind::Mag => "mag",
            StreamKind::Gt => "gt",
        }
    }
}

/// Matches `output_(accel|gyro|mag|gt)(\d+).txt` case-insensitively; returns the stream and N.
///
/// ```
/// use magcore::io::magpie::{match_file_name, StreamKind};
/// assert_eq!(match_file_name("Output_mag12.txt"), Some((StreamKind::Mag, 12)));
/// assert_eq!(match_file_name("output_GT3.TXT"), Some((StreamKind::Gt, 3)));
/// assert_eq!(match_file_name("Output_mag.txt"), None);
/// ```
pub fn match_file_name(name: &str) -> Option<(StreamKind, u32)> {
    let lower = name.to_ascii_lowercase();
    let mid = lower.strip_prefix("output_")?.strip_suffix(".txt")?;
    let (kind, digits) = [
        StreamKind::Accel,
        StreamKind::Gyro,
        StreamKind::Mag,
        StreamKind::Gt,
    ]
    .into_iter()
    .find_map(|k| mid.strip_prefix(k.name()).map(|rest| (k, rest)))?;
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    Some((kind, digits.parse().ok()?))
}

/// One stream as read: times and values in the file's units.
#[derive(Debug, Clone, PartialEq)]
pub struct RawStream {
    /// Which stream.
    pub kind: StreamKind,
    /// Timestamps as written, strictly increasing.
    pub t: Vec<f64>,
    /// Values, `width` per row (3: x y z; 7 for GT: x y z qx qy qz qw).
    pub values: Vec<f64>,
    /// Values per row.
    pub width: usize,
}

impl RawStream {
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// True without rows.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    fn vec3(&self, i: usize) -> Vector3<f64> {
        let r = &self.values[i * self.width..];
        Vector3::new(r[0], r[1], r[2])
    }
}

/// Largest plausible magnitude of a stream's values in any unit the reader detects
/// (accel m/s² or g, gyro rad/s or deg/s, mag down to nT, positions in m or cm); the time
/// bound admits Unix nanoseconds.
pub fn max_abs(kind: StreamKind) -> f64 {
    match kind {
        StreamKind::Accel => 1e4,
        StreamKind::Gyro => 1e5,
        StreamKind::Mag => 1e8,
        StreamKind::Gt => 1e9,
    }
}

/// Largest plausible magnitude of a timestamp (Unix ns are about 1.7e18).
pub const MAX_ABS_TIME: f64 = 1e19;

/// Parses one stream file's text (liberal rules of the module doc). `path` names the file
/// in messages; warnings and repair counts go to `report`.
pub fn parse_stream(
    text: &str,
    path: &Path,
    kind: StreamKind,
    report: &mut ReadReport,
) -> Result<RawStream> {
    let mut out = RawStream {
        kind,
        t: Vec::new(),
        values: Vec::new(),
        width: 3,
    };
    let mut width: Option<usize> = if kind == StreamKind::Gt {
        None
    } else {
        Some(3)
    };
    let (mut headers, mut extra, mut dups, mut non_inc) = (0usize, 0usize, 0usize, 0usize);
    let mut row: Vec<f64> = Vec::with_capacity(8);
    let mut data_started = false;
    for (i, line) in text.split('\n').enumerate() {
        let line_no = i as u64 + 1;
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') || line.starts_with('%') {
            continue;
        }
        row.clear();
        let mut numeric = true;
        for tok in line
            .split(|c: char| c.is_whitespace() || c == ',' || c == ';')
            .filter(|s| !s.is_empty())
        {
            match tok.parse::<f64>() {
                Ok(v) if v.is_finite() => row.push(v),
                _ => {
                    numeric = false;
                    break;
                }
            }
        }
        if !numeric {
            if !data_started {
                headers += 1;
                continue;
            }
            return Err(Error::parse(
                path,
                line_no,
                "numbers separated by spaces, tabs, commas or semicolons",
                line,
            ));
        }
        data_started = true;
        if row.first().is_some_and(|t| t.abs() > MAX_ABS_TIME) {
            return Err(Error::parse(
                path,
                line_no,
                format!("a timestamp of at most {MAX_ABS_TIME:e} in magnitude"),
                line,
            ));
        }
        let max = max_abs(kind);
        if let Some(c) = row.iter().skip(1).position(|v| v.abs() > max) {
            return Err(Error::parse(
                path,
                line_no,
                format!(
                    "a {} value of at most {max:e} in magnitude (column {})",
                    kind.name(),
                    c + 2
                ),
                line,
            ));
        }
        let w = match width {
            Some(w) => w,
            None if row.len() >= 8 => *width.insert(7),
            None if row.len() == 4 => {
                report.warn(format!(
                    "{}: ground truth has {} columns; reading t x y z without a quaternion",
                    path.display(),
                    row.len()
                ));
                *width.insert(3)
            }
            None => 7,
        };
        if row.len() < w + 1 {
            let expected = match (kind, w) {
                (StreamKind::Gt, 7) => "8 columns: t x y z qx qy qz qw",
                (StreamKind::Gt, _) => "4 columns: t x y z",
                _ => "4 columns: t x y z",
            };
            return Err(Error::parse(path, line_no, expected, line));
        }
        if row.len() > w + 1 {
            extra += 1;
        }
        let t = row[0];
        if let Some(&last_t) = out.t.last() {
            let n = out.t.len();
            if t == last_t && out.values[(n - 1) * w..n * w] == row[1..=w] {
                dups += 1;
                continue;
            }
            if t <= last_t {
                non_inc += 1;
                continue;
            }
        }
        out.t.push(t);
        out.values.extend_from_slice(&row[1..=w]);
    }
    out.width = width.unwrap_or(3);
    let p = path.display();
    if headers > 0 {
        report.warn(format!("{p}: skipped {headers} leading header line(s)"));
        report.repair("header_lines_skipped", headers);
    }
    if extra > 0 {
        report.warn(format!("{p}: ignored extra columns on {extra} row(s)"));
        report.repair("extra_column_rows", extra);
    }
    if dups > 0 {
        report.warn(format!("{p}: dropped {dups} duplicated row(s)"));
        report.repair("duplicate_rows_dropped", dups);
    }
    if non_inc > 0 {
        report.warn(format!(
            "{p}: dropped {non_inc} row(s) with a non-increasing timestamp"
        ));
        report.repair("non_increasing_timestamps_dropped", non_inc);
    }
    if out.t.len() < 2 {
        return Err(Error::data(
            path,
            format!("needs at least 2 data rows, found {}", out.t.len()),
        ));
    }
    Ok(out)
}

/// The four files of one trial.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TrialFiles {
    /// Directory holding the files.
    pub dir: PathBuf,
    /// Trial number.
    pub n: u32,
    /// `Output_accel<N>.txt`.
    pub accel: PathBuf,
    /// `Output_gyro<N>.txt`.
    pub gyro: PathBuf,
    /// `Output_mag<N>.txt`.
    pub mag: PathBuf,
    /// `Output_gt<N>.txt`.
    pub gt: PathBuf,
}

/// Finds the complete trials below `root` (sorted by directory, then N); incomplete groups
/// are warned about and counted as `incomplete_trials`.
pub fn find_trials(root: &Path, report: &mut ReadReport) -> Result<Vec<TrialFiles>> {
    let mut groups: BTreeMap<(PathBuf, u32), BTreeMap<StreamKind, PathBuf>> = BTreeMap::new();
    for f in walk_files(root)? {
        let Some((kind, n)) = f
            .file_name()
            .and_then(|s| s.to_str())
            .and_then(match_file_name)
        else {
            continue;
        };
        let dir = f.parent().map(Path::to_path_buf).unwrap_or_default();
        let g = groups.entry((dir, n)).or_default();
        if let Some(prev) = g.get(&kind) {
            report.warn(format!(
                "{}: ignored, {} is the same stream",
                f.display(),
                prev.display()
            ));
            continue;
        }
        g.insert(kind, f);
    }
    let mut out = Vec::new();
    for ((dir, n), mut g) in groups {
        let mut take = |k| g.remove(&k);
        match (
            take(StreamKind::Accel),
            take(StreamKind::Gyro),
            take(StreamKind::Mag),
            take(StreamKind::Gt),
        ) {
            (Some(accel), Some(gyro), Some(mag), Some(gt)) => out.push(TrialFiles {
                dir,
                n,
                accel,
                gyro,
                mag,
                gt,
            }),
            (a, g2, m, t) => {
                let missing: Vec<&str> = [
                    (a.is_none(), "accel"),
                    (g2.is_none(), "gyro"),
                    (m.is_none(), "mag"),
                    (t.is_none(), "gt"),
                ]
                .into_iter()
                .filter_map(|(miss, name)| miss.then_some(name))
                .collect();
                report.warn(format!(
                    "{}: trial {n} lacks Output_{{{}}}{n}.txt, skipped",
                    dir.display(),
                    missing.join(",")
                ));
                report.repair("incomplete_trials", 1);
            }
        }
    }
    Ok(out)
}

/// Building, platform and live loads of a trial.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TrialInfo {
    /// `csl`, `talbot`, `loomis` or `unknown`.
    pub building: String,
    /// `handheld`, `robot` or `unknown`.
    pub platform: String,
    /// Live loads, when the path says.
    pub live_loads: Option<bool>,
}

/// Infers [`TrialInfo`] from the path of `dir` below `root`: the first component (below
/// the root, then the root's own from the end) containing `csl`/`talbot`/`loomis`, `hand`
/// versus `robot`/`wheel`, and `without`/`no_ll`/`noll` (false) before
/// `live`/`_ll`/`ll_`/`with` (true). An override whose `dir` is a suffix of `dir` wins.
pub fn infer_info(root: &Path, dir: &Path, overrides: &[TrialOverride]) -> TrialInfo {
    let names = |p: &Path| -> Vec<String> {
        p.components()
            .filter_map(|c| match c {
                Component::Normal(s) => Some(s.to_string_lossy().to_lowercase()),
                _ => None,
            })
            .collect()
    };
    let mut comps = dir.strip_prefix(root).map(names).unwrap_or_default();
    comps.extend(names(root).into_iter().rev());
    // A folder written by the simulator (`sim-csl`, ...) keeps its own name, so synthetic
    // buildings are never mistaken for MagPIE's (whose exclusions would then apply).
    let building = comps
        .iter()
        .find(|c| c.starts_with("sim-"))
        .cloned()
        .or_else(|| {
            comps.iter().find_map(|c| {
                ["csl", "talbot", "loomis"]
                    .into_iter()
                    .find(|b| c.contains(b))
                    .map(String::from)
            })
        })
        .unwrap_or_else(|| "unknown".to_string());
    let platform = comps
        .iter()
        .find_map(|c| {
            if c.contains("hand") {
                Some("handheld")
            } else if c.contains("robot") || c.contains("wheel") {
                Some("robot")
            } else {
                None
            }
        })
        .unwrap_or("unknown")
        .to_string();
    let live_loads = comps.iter().find_map(|c| {
        if ["without", "no_ll", "noll"].iter().any(|k| c.contains(k)) {
            Some(false)
        } else if ["live", "_ll", "ll_", "with"].iter().any(|k| c.contains(k)) {
            Some(true)
        } else {
            None
        }
    });
    let mut info = TrialInfo {
        building,
        platform,
        live_loads,
    };
    if let Some(o) = overrides
        .iter()
        .find(|o| dir.ends_with(&o.dir) || root.join(&o.dir) == dir)
    {
        if let Some(b) = &o.building {
            info.building = b.to_lowercase();
        }
        if let Some(p) = &o.platform {
            info.platform = p.to_lowercase();
        }
        if o.live_loads.is_some() {
            info.live_loads = o.live_loads;
        }
    }
    info
}

/// [`stats::percentile`], 0 for no values (a stream too short to judge passes no check).
fn percentile_or_zero(v: &[f64], q: f64) -> f64 {
    let p = stats::percentile(v, q);
    if p.is_nan() { 0.0 } else { p }
}

fn median_or_zero(v: &[f64]) -> f64 {
    percentile_or_zero(v, 50.0)
}

fn norms(s: &RawStream) -> Vec<f64> {
    (0..s.len()).map(|i| s.vec3(i).norm()).collect()
}

/// Time factor to seconds from the median step (doc §4).
fn time_unit(path: &Path, s: &RawStream, fixed: Option<f64>) -> Result<(f64, &'static str)> {
    if let Some(f) = fixed {
        return Ok((f, "fixed"));
    }
    let dt = median_step(&s.t).unwrap_or(0.0);
    match dt {
        d if (1e-3..=0.5).contains(&d) => Ok((1.0, "s")),
        d if (1.0..=500.0).contains(&d) => Ok((1e-3, "ms")),
        d if (1e3..=5e5).contains(&d) => Ok((1e-6, "us")),
        d if (1e6..=5e8).contains(&d) => Ok((1e-9, "ns")),
        d => Err(Error::data(
            path,
            format!(
                "median time step {d} fits no unit (s 1e-3..0.5, ms 1..500, us 1e3..5e5, ns 1e6..5e8); set the time unit explicitly"
            ),
        )),
    }
}

fn accel_unit(path: &Path, s: &RawStream, fixed: Option<f64>) -> Result<(f64, &'static str)> {
    if let Some(f) = fixed {
        return Ok((f, "fixed"));
    }
    match median_or_zero(&norms(s)) {
        m if (8.5..=11.0).contains(&m) => Ok((1.0, "m/s2")),
        m if (0.85..=1.15).contains(&m) => Ok((9.80665, "g")),
        m => Err(Error::data(
            path,
            format!("median |a| = {m} is neither m/s2 (8.5..11) nor g (0.85..1.15)"),
        )),
    }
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
    if let Some(f) = fixed {
        return Ok((f, "fixed"));
    }
    match median_or_zero(&norms(s)) {
        m if (15.0..=150.0).contains(&m) => Ok((1.0, "uT")),
        m if (0.15..=1.5).contains(&m) => Ok((100.0, "G")),
        m if (150.0..=1500.0).contains(&m) => Ok((0.1, "mG")),
        m if (1.5e-5..=1.5e-4).contains(&m) => Ok((1e6, "T")),
        m if (1.5e4..=1.5e5).contains(&m) => Ok((1e-3, "nT")),
        m => Err(Error::data(
            path,
            format!("median |m| = {m} fits no unit (uT, G, mG, T, nT)"),
        )),
    }
}

/// Builds the resampled traces of one trial from its four parsed streams: detects units,
/// runs the sanity checks, records the trial's [`TrialReport`] and resamples.
fn build_trial(
    files: &TrialFiles,
    info: &TrialInfo,
    streams: [RawStream; 4],
    opts: &ReadOptions,
    report: &mut ReadReport,
) -> Result<Vec<Trace>> {
    let [acc, gyro, mag, gt] = streams;
    let u = &opts.magpie.units;
    let (ts_acc, tu) = time_unit(&files.accel, &acc, u.time_to_s)?;
    let (ts_gyro, _) = time_unit(&files.gyro, &gyro, u.time_to_s)?;
    let (ts_mag, tu_mag) = time_unit(&files.mag, &mag, u.time_to_s)?;
    let (ts_gt, _) = time_unit(&files.gt, &gt, u.time_to_s)?;
    let (fa, au) = accel_unit(&files.accel, &acc, u.accel_to_ms2)?;
    let (fg, gu) = gyro_unit(&gyro, u.gyro_to_rads);
    let (fm, mu) = mag_unit(&files.mag, &mag, u.mag_to_ut)?;
    let label = format!("{} trial {}", files.dir.display(), files.n);
    if tu != tu_mag {
        report.warn(format!(
            "{label}: accel time looks like {tu}, mag time like {tu_mag}"
        ));
    }
    let scaled = |s: &RawStream, f: f64| -> Vec<f64> { s.t.iter().map(|t| t * f).collect() };
    let (mut t_acc, mut t_gyro, mut t_mag, mut t_gt) = (
        scaled(&acc, ts_acc),
        scaled(&gyro, ts_gyro),
        scaled(&mag, ts_mag),
        scaled(&gt, ts_gt),
    );
    let base = [t_acc[0], t_gyro[0], t_mag[0], t_gt[0]]
        .into_iter()
        .fold(f64::INFINITY, f64::min);
    let last_first = [t_acc[0], t_gyro[0], t_mag[0], t_gt[0]]
        .into_iter()
        .fold(f64::NEG_INFINITY, f64::max);
    for t in [&mut t_acc, &mut t_gyro, &mut t_mag, &mut t_gt] {
        t.iter_mut().for_each(|x| *x -= base);
    }
    // sanity checks (doc §7)
    if last_first - base > 1.0 {
        report.warn(format!(
            "{label}: stream start times differ by {:.2} s (over 1 s)",
            last_first - base
        ));
        report.repair("trials_with_start_offset", 1);
    }
    let (m0, m1) = (t_mag[0], t_mag[t_mag.len() - 1]);
    let (g0, g1) = (t_gt[0], t_gt[t_gt.len() - 1]);
    let cover = (m1.min(g1) - m0.max(g0)).max(0.0) / (m1 - m0).max(1e-9);
    if cover < 0.9 {
        report.warn(format!(
            "{label}: ground truth covers {:.0} % of the magnetometer's time range",
            cover * 100.0
        ));
        report.repair("trials_with_short_gt", 1);
    }
    // positions: m or cm from the median speed (doc §5)
    let gw = gt.width;
    let raw_xy: Vec<[f64; 2]> = (0..gt.len())
        .map(|i| [gt.values[i * gw], gt.values[i * gw + 1]])
        .collect();
    let raw_z: Vec<f64> = (0..gt.len()).map(|i| gt.values[i * gw + 2]).collect();
    let speeds: Vec<f64> = raw_xy
        .windows(2)
        .zip(t_gt.windows(2))
        .map(|(p, t)| crate::geometry::distance(p[1], p[0]) / (t[1] - t[0]))
        .collect();
    let speed = median_or_zero(&speeds);
    let (fp, pu) = match u.pos_to_m {
        Some(f) => (f, "fixed"),
        None if (30.0..=250.0).contains(&speed) => {
            report.warn(format!(
                "{label}: median speed {speed:.1} units/s looks like cm; converting to m"
            ));
            report.repair("positions_cm_converted", 1);
            (0.01, "cm")
        }
        None => {
            if info.platform == "handheld" && !(0.3..=2.5).contains(&speed) {
                report.warn(format!(
                    "{label}: median walking speed {speed:.2} m/s is outside 0.3..2.5"
                ));
            }
            (1.0, "m")
        }
    };
    let xy: Vec<[f64; 2]> = raw_xy.iter().map(|p| [p[0] * fp, p[1] * fp]).collect();
    let z: Vec<f64> = raw_z.iter().map(|v| v * fp).collect();
    let z_spread = z.iter().copied().fold(f64::NEG_INFINITY, f64::max)
        - z.iter().copied().fold(f64::INFINITY, f64::min);
    if z_spread > 1.5 {
        report.warn(format!(
            "{label}: height spread {z_spread:.2} m (over 1.5 m; several floors?)"
        ));
    }
    let units = format!("time={tu} accel={au} gyro={gu} mag={mu} pos={pu}");
    report.add_units(&units);
    let v3 = |s: &RawStream, f: f64| -> Vec<Vector3<f64>> {
        (0..s.len()).map(|i| s.vec3(i) * f).collect()
    };
    let (acc_v, gyro_v, mag_v) = (v3(&acc, fa), v3(&gyro, fg), v3(&mag, fm));

    let segs = segments(&[&t_acc, &t_gyro, &t_mag, &t_gt], opts.max_gap_s);
    if segs.is_empty() {
        report.warn(format!(
            "{label}: the four streams do not overlap in time, skipped"
        ));
        report.repair("trials_without_overlap", 1);
        return Ok(Vec::new());
    }
    let grids: Vec<Vec<f64>> = segs
        .iter()
        .map(|s| grid(*s, opts.rate_hz))
        .filter(|g| {
            let keep = g.len() >= opts.min_samples.max(1);
            if !keep {
                report.repair("short_segments_dropped", 1);
            }
            keep
        })
        .collect();
    if grids.len() > 1 {
        report.warn(format!(
            "{label}: split into {} segments at gaps over {} s",
            grids.len(),
            opts.max_gap_s
        ));
        report.repair("segments_split", grids.len() - 1);
    }
    let mut rates_hz = BTreeMap::new();
    for (name, t) in [
        ("accel", &t_acc),
        ("gyro", &t_gyro),
        ("mag", &t_mag),
        ("gt", &t_gt),
    ] {
        if let Some(r) = crate::resample::median_rate_hz(t) {
            rates_hz.insert(name.to_string(), r);
        }
    }
    report.trials.push(TrialReport {
        source: files.dir.display().to_string(),
        building: info.building.clone(),
        floor: None,
        platform: info.platform.clone(),
        live_loads: info.live_loads,
        trial: files.n.to_string(),
        duration_s: g1 - g0,
        path_m: crate::geometry::path_length(&xy),
        rates_hz,
        gaps: [&t_acc, &t_gyro, &t_mag, &t_gt]
            .iter()
            .map(|t| count_gaps(t, opts.max_gap_s))
            .sum(),
        segments: grids.len(),
    });
    let absolute = base > 1e8;
    let split = grids.len() > 1;
    let mut out = Vec::with_capacity(grids.len());
    for (k, g) in grids.iter().enumerate() {
        let g0 = g[0];
        let meta = TraceMeta {
            dataset: "magpie".into(),
            building: info.building.clone(),
            floor: None,
            trial: if split {
                format!("{}-s{}", files.n, k + 1)
            } else {
                files.n.to_string()
            },
            platform: info.platform.clone(),
            device: None,
            live_loads: info.live_loads,
            source: files.dir.display().to_string(),
            units: units.clone(),
            t0_unix_s: absolute.then_some(base + g0),
            gt_span_s: None,
            gt_path_m: None,
        };
        let trace = Trace {
            meta,
            rate_hz: opts.rate_hz,
            t_s: g.iter().map(|t| t - g0).collect(),
            mag_ut: interp_vec3(&t_mag, &mag_v, g),
            acc_ms2: interp_vec3(&t_acc, &acc_v, g),
            gyro_rads: Some(interp_vec3(&t_gyro, &gyro_v, g)),
            pos_m: interp_xy(&t_gt, &xy, g),
            z_m: Some(interp_scalar(&t_gt, &z, g)),
            world_from_device: None,
        };
        trace.validate()?;
        out.push(trace);
    }
    Ok(out)
}

fn read_stream(path: &Path, kind: StreamKind, report: &mut ReadReport) -> Result<RawStream> {
    let bytes = read_bytes(path)?;
    report.files += 1;
    report.bytes += bytes.len() as u64;
    parse_stream(&String::from_utf8_lossy(&bytes), path, kind, report)
}

/// Reads one trial from its files.
pub fn read_trial(
    root: &Path,
    files: &TrialFiles,
    opts: &ReadOptions,
    report: &mut ReadReport,
) -> Result<Vec<Trace>> {
    let info = infer_info(root, &files.dir, &opts.magpie.overrides);
    let streams = [
        read_stream(&files.accel, StreamKind::Accel, report)?,
        read_stream(&files.gyro, StreamKind::Gyro, report)?,
        read_stream(&files.mag, StreamKind::Mag, report)?,
        read_stream(&files.gt, StreamKind::Gt, report)?,
    ];
    build_trial(files, &info, streams, opts, report)
}

/// Parses a trial from four texts in memory (accel, gyro, mag, gt), as if its files were
/// `dir/Output_<stream><n>.txt`; for tests and fuzzing.
pub fn parse_trial_str(
    dir: &Path,
    n: u32,
    texts: [&str; 4],
    opts: &ReadOptions,
) -> Result<DataSet> {
    opts.check()?;
    let mut report = ReadReport::default();
    let f = |k: &str| dir.join(format!("Output_{k}{n}.txt"));
    let files = TrialFiles {
        dir: dir.to_path_buf(),
        n,
        accel: f("accel"),
        gyro: f("gyro"),
        mag: f("mag"),
        gt: f("gt"),
    };
    let info = infer_info(Path::new(""), dir, &opts.magpie.overrides);
    let streams = [
        parse_stream(texts[0], &files.accel, StreamKind::Accel, &mut report)?,
        parse_stream(texts[1], &files.gyro, StreamKind::Gyro, &mut report)?,
        parse_stream(texts[2], &files.mag, StreamKind::Mag, &mut report)?,
        parse_stream(texts[3], &files.gt, StreamKind::Gt, &mut report)?,
    ];
    let traces = build_trial(&files, &info, streams, opts, &mut report)?;
    Ok(DataSet { traces, report })
}

/// Reads every complete, non-excluded trial below `root`.
pub fn read(root: &Path, opts: &ReadOptions) -> Result<DataSet> {
    opts.check()?;
    if !root.is_dir() {
        return Err(Error::data(
            root,
            "a MagPIE input is a directory holding Output_{accel,gyro,mag,gt}<N>.txt files",
        ));
    }
    let mut report = ReadReport::default();
    let trials = find_trials(root, &mut report)?;
    if trials.is_empty() {
        let mut msg =
            "no complete MagPIE trial (Output_{accel,gyro,mag,gt}<N>.txt) found".to_string();
        for w in report.warnings.iter().take(5) {
            msg.push_str("; ");
            msg.push_str(w);
        }
        return Err(Error::data(root, msg));
    }
    let mut traces = Vec::new();
    for files in &trials {
        let info = infer_info(root, &files.dir, &opts.magpie.overrides);
        let excluded = opts.magpie.exclusions.iter().any(|e| {
            e.trial == files.n
                && e.building.eq_ignore_ascii_case(&info.building)
                && e.platform.eq_ignore_ascii_case(&info.platform)
        });
        if excluded {
            report.warn(format!(
                "{}: trial {} ({} {}) excluded by configuration",
                files.dir.display(),
                files.n,
                info.building,
                info.platform
            ));
            report.repair("excluded_trials", 1);
            continue;
        }
        traces.extend(read_trial(root, files, opts, &mut report)?);
    }
    Ok(DataSet { traces, report })
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// Fixture trial: 10 s of walking at 1 m/s along x, mag 100 Hz, accel/gyro 100 Hz offset
    /// by 1 ms, GT 30 Hz. Values in µT, m/s², rad/s, m, time in s from `t0`.
    struct Fx {
        t0: f64,
        t_scale: f64,
        mag_scale: f64,
        pos_scale: f64,
        sep: &'static str,
        gt4: bool,
    }

    impl Default for Fx {
        fn default() -> Self {
            Fx {
                t0: 1_496_345_678.0,
                t_scale: 1.0,
                mag_scale: 1.0,
                pos_scale: 1.0,
                sep: " ",
                gt4: false,
            }
        }
    }

    impl Fx {
        fn t(&self, t: f64) -> String {
            format!("{:.6}", (self.t0 + t) * self.t_scale)
        }

        fn texts(&self) -> [String; 4] {
            let s = self.sep;
            let mut acc = String::new();
            let mut gyro = String::new();
            let mut mag = String::new();
            let mut gt = String::new();
            for k in 0..1000 {
                let t = k as f64 * 0.01;
                let ta = self.t(t + 0.001);
                acc += &format!("{ta}{s}0.31{s}9.62{s}1.72\n");
                gyro += &format!("{ta}{s}0.012{s}-0.087{s}0.204\n");
                let m = [21.4 + t, -33.9, -28.7].map(|v| v / self.mag_scale);
                mag += &format!("{}{s}{:e}{s}{:e}{s}{:e}\n", self.t(t), m[0], m[1], m[2]);
            }
            for k in 0..300 {
                let t = k as f64 / 30.0;
                let x = (12.5 + t) * self.pos_scale;
                let y = -4.2 * self.pos_scale;
                if self.gt4 {
                    gt += &format!("{}{s}{x}{s}{y}{s}0.01\n", self.t(t));
                } else {
                    gt += &format!(
                        "{}{s}{x}{s}{y}{s}0.01{s}0.0123{s}-0.0071{s}0.7061{s}0.7080\n",
                        self.t(t)
                    );
                }
            }
            [acc, gyro, mag, gt]
        }

        fn parse(&self) -> Result<DataSet> {
            self.parse_texts(self.texts())
        }

        fn parse_texts(&self, t: [String; 4]) -> Result<DataSet> {
            parse_trial_str(
                Path::new("/d/Loomis/Handheld/with live loads"),
                3,
                [&t[0], &t[1], &t[2], &t[3]],
                &ReadOptions::default(),
            )
        }
    }

    fn check_reference(ds: &DataSet) {
        assert_eq!(ds.traces.len(), 1, "{:?}", ds.report);
        let tr = &ds.traces[0];
        // overlap: accel/gyro from 0.001 s, GT to 9.9667 s
        assert_eq!(tr.len(), ((9.9667 - 0.001) * 50.0f64).floor() as usize + 1);
        assert_relative_eq!(tr.rate_hz, 50.0);
        assert_relative_eq!(tr.t_s[1], 0.02, epsilon = 1e-9);
        // mag x = 21.4 + t at absolute t = 0.001 + k / 50
        assert_relative_eq!(tr.mag_ut[10].x, 21.4 + 0.001 + 0.2, epsilon = 1e-6);
        assert_relative_eq!(tr.acc_ms2[5].y, 9.62, epsilon = 1e-9);
        assert_relative_eq!(tr.pos_m[10][0], 12.5 + 0.201, epsilon = 1e-6);
        assert_relative_eq!(tr.pos_m[10][1], -4.2, epsilon = 1e-9);
        assert!(tr.world_from_device.is_none());
        assert_eq!(tr.meta.dataset, "magpie");
        assert_eq!(tr.meta.building, "loomis");
        assert_eq!(tr.meta.platform, "handheld");
        assert_eq!(tr.meta.live_loads, Some(true));
        assert_eq!(tr.meta.trial, "3");
    }

    #[test]
    fn space_separated_reference_trial_reads() {
        let ds = Fx::default().parse().unwrap();
        check_reference(&ds);
        let tr = &ds.traces[0];
        assert_eq!(tr.meta.units, "time=s accel=m/s2 gyro=rad/s mag=uT pos=m");
        let row = &ds.report.trials[0];
        assert_eq!(
            (
                row.building.as_str(),
                row.trial.as_str(),
                row.segments,
                row.gaps
            ),
            ("loomis", "3", 1, 0)
        );
        assert_relative_eq!(row.rates_hz["mag"], 100.0, epsilon = 1e-3);
        assert_relative_eq!(row.rates_hz["gt"], 30.0, epsilon = 1e-3);
        assert_relative_eq!(row.path_m, 299.0 / 30.0, epsilon = 1e-6);
        assert_relative_eq!(
            tr.meta.t0_unix_s.unwrap(),
            1_496_345_678.001,
            epsilon = 1e-6
        );
        assert!(ds.report.warnings.is_empty(), "{:?}", ds.report.warnings);
    }

    #[test]
    fn tab_separated_trial_reads() {
        check_reference(
            &Fx {
                sep: "\t",
                ..Default::default()
            }
            .parse()
            .unwrap(),
        );
    }

    #[test]
    fn comma_and_semicolon_separated_trials_read() {
        check_reference(
            &Fx {
                sep: ",",
                ..Default::default()
            }
            .parse()
            .unwrap(),
        );
        check_reference(
            &Fx {
                sep: " ; ",
                ..Default::default()
            }
            .parse()
            .unwrap(),
        );
    }

    #[test]
    fn header_lines_are_skipped_with_a_warning() {
        let fx = Fx::default();
        let mut t = fx.texts();
        t[2] = format!("% recorded 2017\ntime mx my mz\n{}", t[2]);
        let ds = fx.parse_texts(t).unwrap();
        check_reference(&ds);
        assert_eq!(ds.report.repairs.get("header_lines_skipped"), Some(&1));
        assert!(
            ds.report
                .warnings
                .iter()
                .any(|w| w.contains("Output_mag3.txt") && w.contains("header"))
        );
    }

    #[test]
    fn crlf_line_endings_read() {
        let fx = Fx::default();
        let t = fx.texts().map(|s| s.replace('\n', "\r\n"));
        check_reference(&fx.parse_texts(t).unwrap());
    }

    #[test]
    fn trailing_blank_and_duplicated_last_row_are_dropped() {
        let fx = Fx::default();
        let mut t = fx.texts();
        for s in &mut t {
            let last = s.lines().last().unwrap().to_string();
            s.push_str(&format!("{last}\n\n\n"));
        }
        let ds = fx.parse_texts(t).unwrap();
        check_reference(&ds);
        assert_eq!(ds.report.repairs.get("duplicate_rows_dropped"), Some(&4));
    }

    #[test]
    fn non_increasing_timestamps_are_dropped_and_counted() {
        let fx = Fx::default();
        let mut t = fx.texts();
        t[0].push_str(&format!("{} 0.3 9.6 1.7\n", fx.t(5.0)));
        let ds = fx.parse_texts(t).unwrap();
        check_reference(&ds);
        assert_eq!(
            ds.report.repairs.get("non_increasing_timestamps_dropped"),
            Some(&1)
        );
    }

    #[test]
    fn millisecond_timestamps_are_detected() {
        let ds = Fx {
            t_scale: 1000.0,
            ..Default::default()
        }
        .parse()
        .unwrap();
        check_reference(&ds);
        assert!(ds.traces[0].meta.units.starts_with("time=ms"));
    }

    #[test]
    fn relative_timestamps_from_zero_read() {
        let ds = Fx {
            t0: 0.0,
            ..Default::default()
        }
        .parse()
        .unwrap();
        check_reference(&ds);
        assert!(ds.traces[0].meta.t0_unix_s.is_none());
    }

    #[test]
    fn gauss_and_tesla_magnetometers_are_converted_to_ut() {
        let g = Fx {
            mag_scale: 100.0,
            ..Default::default()
        }
        .parse()
        .unwrap();
        check_reference(&g);
        assert!(g.traces[0].meta.units.contains("mag=G"));
        let t = Fx {
            mag_scale: 1e6,
            ..Default::default()
        }
        .parse()
        .unwrap();
        check_reference(&t);
        assert!(t.traces[0].meta.units.contains("mag=T "));
    }

    #[test]
    fn centimetre_positions_are_converted() {
        let ds = Fx {
            pos_scale: 100.0,
            ..Default::default()
        }
        .parse()
        .unwrap();
        check_reference(&ds);
        assert!(ds.traces[0].meta.units.ends_with("pos=cm"));
        assert_eq!(ds.report.repairs.get("positions_cm_converted"), Some(&1));
    }

    #[test]
    fn four_column_ground_truth_is_accepted() {
        let ds = Fx {
            gt4: true,
            ..Default::default()
        }
        .parse()
        .unwrap();
        check_reference(&ds);
        assert!(
            ds.report
                .warnings
                .iter()
                .any(|w| w.contains("without a quaternion"))
        );
    }

    #[test]
    fn extra_columns_are_ignored_with_a_warning() {
        let fx = Fx::default();
        let mut t = fx.texts();
        t[1] = t[1].replace('\n', " 7 8\n");
        let ds = fx.parse_texts(t).unwrap();
        check_reference(&ds);
        assert_eq!(ds.report.repairs.get("extra_column_rows"), Some(&1000));
    }

    #[test]
    fn too_few_columns_name_file_and_line() {
        let fx = Fx::default();
        let mut t = fx.texts();
        t[3] = t[3].replacen(" 0.7080\n", "\n", 1); // 7 columns: neither 8 nor 4
        let err = fx.parse_texts(t).unwrap_err();
        match &err {
            Error::Parse { path, line, .. } => {
                assert!(path.ends_with("Output_gt3.txt"));
                assert_eq!(*line, 1);
            }
            e => panic!("{e}"),
        }
        let mut t = fx.texts();
        let second = t[0].lines().nth(1).unwrap().to_string();
        t[0] = t[0].replacen(&second, second.rsplit_once(' ').unwrap().0, 1);
        let err = fx.parse_texts(t).unwrap_err().to_string();
        assert!(
            err.contains("Output_accel3.txt:2:") && err.contains("4 columns"),
            "{err}"
        );
    }

    #[test]
    fn text_after_data_is_an_error_with_its_line() {
        let fx = Fx::default();
        let mut t = fx.texts();
        t[2].push_str("end of file\n");
        let err = fx.parse_texts(t).unwrap_err().to_string();
        assert!(err.contains("Output_mag3.txt:1001:"), "{err}");
    }

    #[test]
    fn an_impossible_magnetometer_scale_is_an_error() {
        let err = Fx {
            mag_scale: 10.0,
            ..Default::default()
        }
        .parse()
        .unwrap_err()
        .to_string();
        assert!(err.contains("median |m|"), "{err}");
    }

    #[test]
    fn absurd_values_name_file_and_line() {
        let fx = Fx::default();
        let mut t = fx.texts();
        t[2] = format!("1496345678.0 21.4 -3.39e9 -28.7\n{}", t[2]);
        let err = fx.parse_texts(t).unwrap_err().to_string();
        assert!(
            err.contains("Output_mag3.txt:1:") && err.contains("mag value of at most 1e8"),
            "{err}"
        );
        let mut t = fx.texts();
        t[0] = format!("1e300 0.3 9.6 1.7\n{}", t[0]);
        let err = fx.parse_texts(t).unwrap_err().to_string();
        assert!(
            err.contains("Output_accel3.txt:1:") && err.contains("timestamp of at most 1e19"),
            "{err}"
        );
    }

    #[test]
    fn a_gap_splits_the_trial_into_segments() {
        let fx = Fx::default();
        let mut t = fx.texts();
        // remove magnetometer rows between 4 s and 5 s
        t[2] = t[2]
            .lines()
            .filter(|l| {
                let v: f64 = l.split(' ').next().unwrap().parse().unwrap();
                let r = v - fx.t0;
                !(4.0..5.0).contains(&r)
            })
            .map(|l| format!("{l}\n"))
            .collect();
        let ds = fx.parse_texts(t).unwrap();
        assert_eq!(ds.traces.len(), 2);
        assert_eq!(ds.traces[0].meta.trial, "3-s1");
        assert_eq!(ds.traces[1].meta.trial, "3-s2");
        assert_eq!(
            (ds.report.trials[0].gaps, ds.report.trials[0].segments),
            (1, 2)
        );
        assert!(ds.traces[0].duration_s() < 4.0 && ds.traces[1].duration_s() < 5.0);
    }

    #[test]
    fn file_names_match_case_insensitively_only_with_digits() {
        assert_eq!(
            match_file_name("OUTPUT_ACCEL0.TXT"),
            Some((StreamKind::Accel, 0))
        );
        assert_eq!(
            match_file_name("Output_gyro7.txt"),
            Some((StreamKind::Gyro, 7))
        );
        assert_eq!(match_file_name("Output_mag1a.txt"), None);
        assert_eq!(match_file_name("Output_mag1.csv"), None);
        assert_eq!(match_file_name("xOutput_mag1.txt"), None);
        assert_eq!(match_file_name("Output_mag99999999999.txt"), None);
    }

    #[test]
    fn path_gives_building_platform_and_live_loads() {
        let root = Path::new("/data/magpie");
        let i = infer_info(root, &root.join("CSL/Handheld/without live loads"), &[]);
        assert_eq!(
            (i.building.as_str(), i.platform.as_str(), i.live_loads),
            ("csl", "handheld", Some(false))
        );
        let i = infer_info(root, &root.join("talbot_wheeled_robot_LL_1"), &[]);
        assert_eq!(
            (i.building.as_str(), i.platform.as_str(), i.live_loads),
            ("talbot", "robot", Some(true))
        );
        let i = infer_info(root, &root.join("misc"), &[]);
        assert_eq!(
            (i.building.as_str(), i.platform.as_str(), i.live_loads),
            ("unknown", "unknown", None)
        );
        let o = TrialOverride {
            dir: "misc".into(),
            building: Some("Loomis".into()),
            platform: Some("handheld".into()),
            live_loads: Some(false),
        };
        let i = infer_info(root, &root.join("misc"), &[o]);
        assert_eq!(
            (i.building.as_str(), i.platform.as_str(), i.live_loads),
            ("loomis", "handheld", Some(false))
        );
    }

    fn write_trial(dir: &Path, n: u32, fx: &Fx, skip: Option<&str>) {
        std::fs::create_dir_all(dir).unwrap();
        for (name, text) in ["accel", "gyro", "mag", "gt"].into_iter().zip(fx.texts()) {
            if Some(name) != skip {
                std::fs::write(dir.join(format!("Output_{name}{n}.txt")), text).unwrap();
            }
        }
    }

    #[test]
    fn folder_walk_groups_trials_and_applies_exclusions() {
        let root = tempfile::tempdir().unwrap();
        let fx = Fx::default();
        let hand = root
            .path()
            .join("Loomis")
            .join("Hand held")
            .join("with live loads");
        write_trial(&hand, 3, &fx, None);
        write_trial(&hand, 9, &fx, None); // excluded by default
        write_trial(&root.path().join("CSL data").join("handheld"), 1, &fx, None);
        write_trial(
            &root.path().join("CSL data").join("handheld"),
            2,
            &fx,
            Some("gyro"),
        ); // incomplete
        let ds = super::super::read(root.path(), &ReadOptions::default()).unwrap();
        let ids: Vec<(String, String)> = ds
            .traces
            .iter()
            .map(|t| (t.meta.building.clone(), t.meta.trial.clone()))
            .collect();
        assert_eq!(
            ids,
            vec![
                ("csl".to_string(), "1".to_string()),
                ("loomis".to_string(), "3".to_string())
            ]
        );
        assert_eq!(ds.report.repairs.get("excluded_trials"), Some(&1));
        assert_eq!(ds.report.repairs.get("incomplete_trials"), Some(&1));
        assert!(
            ds.report
                .warnings
                .iter()
                .any(|w| w.contains("lacks Output_{gyro}2.txt"))
        );
        assert_eq!(ds.report.files, 8);
        assert!(ds.traces[1].meta.source.contains("Hand held"));
        // exclusions are configuration: with none, trial 9 is read
        let mut opts = ReadOptions::default();
        opts.magpie.exclusions.clear();
        assert_eq!(read(root.path(), &opts).unwrap().traces.len(), 3);
    }

    #[test]
    fn a_folder_without_complete_trials_is_an_error() {
        let root = tempfile::tempdir().unwrap();
        write_trial(root.path(), 1, &Fx::default(), Some("gt"));
        let err = read(root.path(), &ReadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(err.contains("no complete MagPIE trial"), "{err}");
        assert!(err.contains("trial 1 lacks Output_{gt}1.txt"), "{err}");
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
        #[test]
        fn arbitrary_text_never_panics(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..2000)) {
            let text = String::from_utf8_lossy(&bytes);
            let mut report = ReadReport::default();
            for kind in [StreamKind::Accel, StreamKind::Gt] {
                let _ = parse_stream(&text, Path::new("fuzz.txt"), kind, &mut report);
            }
            let _ = parse_trial_str(Path::new("fuzz"), 1, [&text, &text, &text, &text], &ReadOptions::default());
        }
    }
}
