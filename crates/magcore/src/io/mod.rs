//! Readers: MagPIE trial folders, ILC 2.0 trace files and a plain CSV, all returning
//! [`Trace`]s on a uniform clock.
//!
//! [`read`] takes a file or a directory, detects its format (or uses
//! [`ReadOptions::format`]) and returns a [`DataSet`]: the traces plus a [`ReadReport`] of
//! warnings, repairs (rows dropped, headers skipped, ...) and the units found. Each format
//! module also parses from memory (`magpie::parse_stream`, `ilc::parse_bytes`,
//! `csv::parse_str`), which is what the fuzz tests call. All three turn their gap-free
//! segments into traces the same way (the crate-private `assemble` module: one clock per
//! segment, short segments dropped and counted as `short_segments_dropped`, a split counted
//! as `segments_split` and named `<trial>-s<k>`).
//!
//! ```no_run
//! use magcore::io::{read, ReadOptions};
//! let data = read("../shared/data/ilc20/site2/F6".as_ref(), &ReadOptions::default())?;
//! let summary = magcore::io::summary::summarize(&data.traces);
//! println!("{} traces, {:.2} min", summary.traces, summary.minutes);
//! # Ok::<(), magcore::Error>(())
//! ```
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::resample::DEFAULT_MAX_GAP_S;
use crate::trace::{DEFAULT_RATE_HZ, Trace};

mod assemble;
pub mod csv;
pub mod ilc;
pub mod magpie;
pub mod summary;

pub use magpie::MagpieOptions;
pub use summary::{GroupSummary, Summary, summarize};

/// Input format of [`read`]. Serialized by its name; read back from any of its names (as
/// the command line takes them: `ilc20` too, any case).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", try_from = "String")]
pub enum Format {
    /// Detect from the path: MagPIE folder, ILC trace, or `.csv`.
    #[default]
    Auto,
    /// MagPIE `Output_{accel,gyro,mag,gt}<N>.txt` trial folders.
    Magpie,
    /// ILC 2.0 trace files (`path_data_files/*.txt`).
    Ilc,
    /// The plain CSV of [`csv`].
    Csv,
}

crate::named_enum!(Format, key = "format", error = Error, ignore_case = true, {
    Auto => "auto",
    Magpie => "magpie",
    Ilc => "ilc" | "ilc20",
    Csv => "csv",
});

impl TryFrom<String> for Format {
    type Error = Error;

    fn try_from(s: String) -> Result<Format> {
        s.parse()
    }
}

/// Options of [`read`] (serde: all keys optional, unknown keys rejected).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReadOptions {
    /// Format, or [`Format::Auto`].
    pub format: Format,
    /// Uniform output rate in Hz (default 50).
    pub rate_hz: f64,
    /// Longest step in any stream, in seconds, that interpolation bridges; longer steps split
    /// the recording into segments (default 0.2).
    pub max_gap_s: f64,
    /// Segments with fewer resampled samples are dropped with a warning (default 2).
    pub min_samples: usize,
    /// MagPIE-specific options (exclusions, overrides, units).
    pub magpie: MagpieOptions,
}

impl Default for ReadOptions {
    fn default() -> Self {
        ReadOptions {
            format: Format::Auto,
            rate_hz: DEFAULT_RATE_HZ,
            max_gap_s: DEFAULT_MAX_GAP_S,
            min_samples: 2,
            magpie: MagpieOptions::default(),
        }
    }
}

impl ReadOptions {
    /// Checks the numeric settings.
    pub fn check(&self) -> Result<()> {
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= 10_000.0) {
            return Err(Error::config(
                "rate_hz",
                format!("{} is not in (0, 10000] Hz", self.rate_hz),
            ));
        }
        if !(self.max_gap_s.is_finite() && self.max_gap_s > 0.0) {
            return Err(Error::config(
                "max_gap_s",
                format!("{} is not a positive number of seconds", self.max_gap_s),
            ));
        }
        Ok(())
    }
}

/// What a reader noticed and repaired.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ReadReport {
    /// Human-readable warnings (each also logged with `tracing::warn!`).
    pub warnings: Vec<String>,
    /// Repair counters, e.g. `duplicate_rows_dropped`, `non_increasing_timestamps_dropped`,
    /// `header_lines_skipped`, `extra_column_rows`, `incomplete_trials`, `excluded_trials`.
    pub repairs: BTreeMap<String, usize>,
    /// Distinct unit descriptions found (e.g. `time=s accel=m/s2 gyro=rad/s mag=uT pos=m`).
    pub units: Vec<String>,
    /// One row per trial or trace file read: the table of doc §7 (building, platform,
    /// live loads, N, duration, per-stream rates, gaps, path length).
    pub trials: Vec<TrialReport>,
    /// Files read.
    pub files: usize,
    /// Bytes read.
    pub bytes: u64,
}

impl ReadReport {
    /// Records a warning.
    pub fn warn(&mut self, msg: impl Into<String>) {
        let msg = msg.into();
        tracing::warn!("{msg}");
        self.warnings.push(msg);
    }

    /// Adds `n` to the repair counter `key` (nothing when `n == 0`).
    pub fn repair(&mut self, key: &str, n: usize) {
        if n > 0 {
            *self.repairs.entry(key.to_string()).or_insert(0) += n;
        }
    }

    /// Records a units description once.
    pub fn add_units(&mut self, units: &str) {
        if !self.units.iter().any(|u| u == units) {
            self.units.push(units.to_string());
        }
    }

    /// Adds everything of `other` to `self`.
    pub fn merge(&mut self, other: ReadReport) {
        self.warnings.extend(other.warnings);
        for (k, v) in other.repairs {
            *self.repairs.entry(k).or_insert(0) += v;
        }
        for u in other.units {
            self.add_units(&u);
        }
        self.trials.extend(other.trials);
        self.files += other.files;
        self.bytes += other.bytes;
    }
}

/// What one trial (MagPIE) or trace file (ILC) held before resampling.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct TrialReport {
    /// Trial directory or trace file.
    pub source: String,
    /// Building or site.
    pub building: String,
    /// Floor, when known.
    pub floor: Option<String>,
    /// Platform (`handheld`, `robot`, `unknown`).
    pub platform: String,
    /// Live loads, when known.
    pub live_loads: Option<bool>,
    /// Trial number or trace id.
    pub trial: String,
    /// Ground-truth time span, seconds.
    pub duration_s: f64,
    /// Ground-truth path length in the (x, y) plane, metres.
    pub path_m: f64,
    /// Measured rate per stream (median 1/Δt; ILC `mag`: (rows - 1) / span), Hz.
    pub rates_hz: BTreeMap<String, f64>,
    /// Steps longer than `max_gap_s` over all sensor streams.
    pub gaps: usize,
    /// Traces produced (segments after gap splitting).
    pub segments: usize,
}

/// Number of steps longer than `max_gap_s` over all the time lists ([`TrialReport::gaps`]).
pub(crate) fn count_gaps(streams: &[&[f64]], max_gap_s: f64) -> usize {
    streams
        .iter()
        .map(|t_s| t_s.windows(2).filter(|w| w[1] - w[0] > max_gap_s).count())
        .sum()
}

/// Median rate per named stream ([`TrialReport::rates_hz`]); streams too short for a rate
/// are left out.
pub(crate) fn median_rates_hz(streams: &[(&str, &[f64])]) -> BTreeMap<String, f64> {
    streams
        .iter()
        .filter_map(|(name, t_s)| {
            crate::resample::median_rate_hz(t_s).map(|r| (name.to_string(), r))
        })
        .collect()
}

/// Traces read from one path, with the report of the reading.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DataSet {
    /// The traces, in path order (then trial and segment order).
    pub traces: Vec<Trace>,
    /// Warnings, repairs and units.
    pub report: ReadReport,
}

/// Reads a file or directory in `opts.format` (detected when [`Format::Auto`]).
///
/// Auto-detection: a directory holding `Output_{accel,gyro,mag,gt}<N>.txt` files (at any
/// depth) is MagPIE; a `.txt` file, or a directory of `.txt` files, whose text looks like an
/// ILC trace (`#\tstartTime` header or `\tTYPE_` rows) is ILC; a `.csv` file or a directory
/// of them is CSV. Anything else is an error naming the formats tried.
pub fn read(path: &Path, opts: &ReadOptions) -> Result<DataSet> {
    opts.check()?;
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    let format = match opts.format {
        Format::Auto => detect(path, meta.is_dir())?,
        f => f,
    };
    tracing::debug!(path = %path.display(), %format, "reading");
    match format {
        Format::Magpie => magpie::read(path, opts),
        Format::Ilc => ilc::read(path, opts),
        Format::Csv => csv::read(path, opts),
        Format::Auto => Err(Error::data(path, "format detection failed")),
    }
}

/// Detects the format of a path (see [`read`]).
pub fn detect(path: &Path, is_dir: bool) -> Result<Format> {
    if !is_dir {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase());
        if ext.as_deref() == Some("csv") {
            return Ok(Format::Csv);
        }
        if ilc::looks_like_ilc_file(path) {
            return Ok(Format::Ilc);
        }
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if magpie::match_file_name(name).is_some() {
            return Err(Error::data(
                path,
                "this is one MagPIE stream file; pass the directory holding the trial's four files",
            ));
        }
        return Err(Error::data(
            path,
            "not a recognized file: tried magpie (directory), ilc (trace .txt), csv (.csv)",
        ));
    }
    let files = walk_files(path)?;
    if files.iter().any(|f| {
        f.file_name()
            .and_then(|n| n.to_str())
            .and_then(magpie::match_file_name)
            .is_some()
    }) {
        return Ok(Format::Magpie);
    }
    if files
        .iter()
        .any(|f| has_ext(f, "txt") && ilc::looks_like_ilc_file(f))
    {
        return Ok(Format::Ilc);
    }
    if files.iter().any(|f| has_ext(f, "csv")) {
        return Ok(Format::Csv);
    }
    Err(Error::data(
        path,
        "no readable data found: tried magpie (Output_<stream><N>.txt), ilc (trace .txt with TYPE_ rows), csv (*.csv)",
    ))
}

/// True when the file name ends in `.ext` (case-insensitive).
pub(crate) fn has_ext(path: &Path, ext: &str) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case(ext))
}

/// All regular files below `root` (recursively, symlinked directories not followed), sorted.
pub(crate) fn walk_files(root: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        let entries = std::fs::read_dir(&dir).map_err(|e| Error::io(&dir, e))?;
        for entry in entries {
            let entry = entry.map_err(|e| Error::io(&dir, e))?;
            let ft = entry.file_type().map_err(|e| Error::io(entry.path(), e))?;
            if ft.is_dir() {
                stack.push(entry.path());
            } else if ft.is_file() || (ft.is_symlink() && entry.path().is_file()) {
                out.push(entry.path());
            }
        }
    }
    out.sort();
    Ok(out)
}

/// Largest input file the readers load (2 GiB). Parsing holds the text and its streams in
/// memory (about 3x the file size at the peak), so a larger recording is rejected with a
/// message instead of risking an out-of-memory crash: split it into several files.
pub const MAX_FILE_BYTES: u64 = 2 << 30;

/// Reads a whole file of at most [`MAX_FILE_BYTES`].
pub(crate) fn read_bytes(path: &Path) -> Result<Vec<u8>> {
    let len = std::fs::metadata(path)
        .map_err(|e| Error::io(path, e))?
        .len();
    check_size(path, len, MAX_FILE_BYTES)?;
    std::fs::read(path).map_err(|e| Error::io(path, e))
}

fn check_size(path: &Path, len: u64, limit: u64) -> Result<()> {
    if len > limit {
        return Err(Error::data(
            path,
            format!(
                "file is {len} bytes, more than the {limit}-byte limit of the readers; \
                 split the recording into several files"
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::err_containing;

    #[test]
    fn oversized_file_is_rejected_with_a_message() {
        err_containing(
            check_size(Path::new("big.txt"), 11, 10),
            &["big.txt", "split"],
        );
        assert!(check_size(Path::new("ok.txt"), 10, 10).is_ok());
    }

    #[test]
    fn format_parses_its_four_names() {
        assert_eq!("auto".parse::<Format>().unwrap(), Format::Auto);
        assert_eq!("MagPIE".parse::<Format>().unwrap(), Format::Magpie);
        assert_eq!("ilc".parse::<Format>().unwrap(), Format::Ilc);
        assert_eq!("ilc20".parse::<Format>().unwrap(), Format::Ilc);
        assert_eq!("csv".parse::<Format>().unwrap(), Format::Csv);
        assert_eq!(Format::Ilc.to_string(), "ilc");
        let hdf5 = "hdf5".parse::<Format>();
        err_containing(hdf5, &["`hdf5` is not one of: auto, magpie, ilc, csv"]);
    }

    #[test]
    fn options_reject_bad_rates() {
        let o = ReadOptions {
            rate_hz: 0.0,
            ..Default::default()
        };
        assert!(o.check().is_err());
        let o = ReadOptions {
            max_gap_s: f64::NAN,
            ..Default::default()
        };
        assert!(o.check().is_err());
        assert!(ReadOptions::default().check().is_ok());
    }

    #[test]
    fn options_deserialize_with_defaults_and_reject_typos() {
        let o: ReadOptions = serde_json::from_str(r#"{"format":"ilc","rate_hz":100.0}"#).unwrap();
        assert_eq!(
            (o.format, o.rate_hz, o.max_gap_s),
            (Format::Ilc, 100.0, DEFAULT_MAX_GAP_S)
        );
        assert_eq!(o.magpie, MagpieOptions::default());
        let typo = serde_json::from_str::<ReadOptions>(r#"{"rate":100.0}"#);
        err_containing(typo, &["unknown field"]);
    }

    #[test]
    fn unknown_directory_names_the_formats_tried() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("notes.md"), "hello").unwrap();
        let read_dir = read(dir.path(), &ReadOptions::default());
        err_containing(read_dir, &["magpie", "ilc", "csv"]);
    }

    #[test]
    fn unknown_file_names_the_formats_tried() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.txt");
        std::fs::write(&p, "1 2 3\n").unwrap();
        err_containing(read(&p, &ReadOptions::default()), &["magpie", "ilc", "csv"]);
    }

    #[test]
    fn missing_path_is_an_io_error_naming_it() {
        let missing = read(Path::new("/nonexistent/zzz"), &ReadOptions::default());
        err_containing(missing, &["/nonexistent/zzz"]);
    }

    #[test]
    fn report_merge_adds_counters() {
        let mut a = ReadReport::default();
        a.repair("x", 2);
        let mut b = ReadReport::default();
        b.repair("x", 3);
        b.repair("y", 0);
        b.add_units("u");
        a.merge(b);
        assert_eq!(a.repairs.get("x"), Some(&5));
        assert!(!a.repairs.contains_key("y"));
        assert_eq!(a.units, vec!["u".to_string()]);
    }
}
