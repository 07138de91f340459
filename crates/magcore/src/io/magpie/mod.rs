//! MagPIE trials: four text files `Output_{accel,gyro,mag,gt}<N>.txt` per trial, in folders
//! below a root (layout and rules: `shared/docs/magpie-format.md`).
//!
//! - Files are found recursively and matched case-insensitively against
//!   `output_(accel|gyro|mag|gt)(\d+).txt`; a trial is the group (directory, N) and is kept
//!   only when all four files exist (incomplete groups are warned about).
//! - Building (`csl`, `talbot`, `loomis`), platform (`handheld`, `robot`) and live loads come
//!   from the path (see [`infer_info`]), or from [`MagpieOptions::overrides`].
//! - An optional `magloc-trials.json` beside the files (written by the simulator, see
//!   [`labels`]) names the trials and their phones; without it a trial is called N.
//! - Trials in [`MagpieOptions::exclusions`] (default: Loomis handheld 8–11) are skipped.
//! - Lines split on `[\s,;]+`; CRLF, empty lines and `#`/`%` lines are fine; leading header
//!   lines are skipped (warned); extra columns are ignored (warned); too few columns is an
//!   error naming the file and line. A GT file of `t x y z` rows only is accepted.
//!   Exact duplicate rows and non-increasing timestamps are dropped and counted.
//!   A value beyond every supported unit's range (|t| > 1e19, |accel| > 1e4, |gyro| > 1e5,
//!   |mag| > 1e8, |gt| > 1e9, see [`max_abs`]) is an error naming the file and line.
//! - Units are detected per trial (time from the median step, accel from the median norm,
//!   gyro from the 99th percentile norm, mag from the median norm, positions in cm from the
//!   median speed) and written to [`TraceMeta::units`](crate::TraceMeta::units); [`UnitOverrides`] fixes any of them.
//! - Streams are resampled onto one uniform grid over their overlap and split at gaps.
//!
//! The reader's jobs, one module each: [`discover`] (file names, trial groups, building and
//! platform from the path), [`parse`] (one stream file's text), `units` (unit detection)
//! and `trial` (one trial's streams -> traces, through the readers' shared segment
//! assembly). Their public items are re-exported here.
//!
//! The GT quaternion's convention is unconfirmed, so it is parsed but not put into
//! [`Trace::world_from_device`] (which stays `None`).
use std::collections::BTreeMap;
use std::collections::btree_map::Entry;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{DataSet, ReadOptions, ReadReport, read_bytes};
use crate::error::{Error, Result};
use crate::trace::Trace;

pub mod discover;
pub mod labels;
pub mod parse;
mod trial;
mod units;

pub use discover::{TrialFiles, TrialInfo, find_trials, infer_info, match_file_name};
pub use labels::{LABELS_FILE, TrialLabel, read_labels, write_labels};
pub use parse::{MAX_ABS_TIME, RawStream, max_abs, parse_stream};
use trial::build_trial;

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

/// Reads and parses one stream file, counting its bytes.
fn read_stream(path: &Path, kind: StreamKind, report: &mut ReadReport) -> Result<RawStream> {
    let bytes = read_bytes(path)?;
    report.files += 1;
    report.bytes += bytes.len() as u64;
    parse_stream(&String::from_utf8_lossy(&bytes), path, kind, report)
}

/// Reads one trial from its files (named by its directory's [`LABELS_FILE`], if any).
pub fn read_trial(
    root: &Path,
    files: &TrialFiles,
    opts: &ReadOptions,
    report: &mut ReadReport,
) -> Result<Vec<Trace>> {
    let labels = read_labels(&files.dir)?;
    let info = trial_info(root, files, opts, &labels);
    read_labelled_trial(files, &info, opts, report)
}

/// The trial's info from its path, its label in `labels` (by N) and the overrides.
fn trial_info(
    root: &Path,
    files: &TrialFiles,
    opts: &ReadOptions,
    labels: &BTreeMap<u32, TrialLabel>,
) -> TrialInfo {
    let label = labels.get(&files.n);
    discover::labelled_info(root, &files.dir, label, &opts.magpie.overrides)
}

/// Reads one trial's files as the trial `info`.
fn read_labelled_trial(
    files: &TrialFiles,
    info: &TrialInfo,
    opts: &ReadOptions,
    report: &mut ReadReport,
) -> Result<Vec<Trace>> {
    let streams = [
        read_stream(&files.accel, StreamKind::Accel, report)?,
        read_stream(&files.gyro, StreamKind::Gyro, report)?,
        read_stream(&files.mag, StreamKind::Mag, report)?,
        read_stream(&files.gt, StreamKind::Gt, report)?,
    ];
    build_trial(files, info, streams, opts, report)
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
    // Each directory's labels, read once.
    let mut labels: BTreeMap<PathBuf, BTreeMap<u32, TrialLabel>> = BTreeMap::new();
    for files in &trials {
        let dir_labels = match labels.entry(files.dir.clone()) {
            Entry::Occupied(e) => e.into_mut(),
            Entry::Vacant(e) => e.insert(read_labels(&files.dir)?),
        };
        let info = trial_info(root, files, opts, dir_labels);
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
        traces.extend(read_labelled_trial(files, &info, opts, &mut report)?);
    }
    Ok(DataSet { traces, report })
}

#[cfg(test)]
mod tests;
