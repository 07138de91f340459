//! A plain CSV trace: one trace per file, for data from anywhere else.
//!
//! Format:
//! - UTF-8 text, comma-separated, LF or CRLF. Empty lines and lines starting with `#` are
//!   skipped; a leading byte-order mark (spreadsheet exports) is skipped and counted.
//! - The first other line is the header: `t,mx,my,mz,ax,ay,az[,gx,gy,gz][,x,y]`. Names are
//!   case-insensitive and may come in any order; `gx,gy,gz` are optional (all three or
//!   none), and so are the ground-truth positions `x,y` (both or none: a recording without
//!   them is localized but not trained or scored on, [`Trace::truth`]); any other name is an
//!   error.
//! - Units: `t` seconds (any origin, increasing), `m*` µT, `a*` m/s² (specific force,
//!   gravity included: +9.81 on the up axis at rest), `g*` rad/s, `x,y` metres. Sensor axes
//!   are the device's (Android: x right, y up the screen, z out of the screen).
//! - Every row has one number per header column. Rows whose time does not increase are
//!   dropped and counted.
//! - Plausibility: a value beyond any sensor's range (|t| > 1e12 s, |m| > 1e5 µT,
//!   |a| > 1e3 m/s², |g| > 1e3 rad/s, |x|, |y| > 1e7 m) is an error naming its line and
//!   column, and so is a file whose median |a| is outside 5..15 m/s² (g units, or gravity
//!   removed) or whose median |m| is outside 1..1000 µT (G, T or nT).
//! - The trace is resampled to [`ReadOptions::rate_hz`] and split at steps over
//!   [`ReadOptions::max_gap_s`] (`<stem>-s<k>`, counted as `segments_split`); a segment
//!   with fewer than [`ReadOptions::min_samples`] samples is dropped and counted as
//!   `short_segments_dropped`, as in the other readers (`io::assemble`).
//!
//! Example file:
//! ```text
//! # walk 1, phone in hand
//! t,mx,my,mz,ax,ay,az,gx,gy,gz,x,y
//! 0.00,21.4,-33.9,-28.7,0.31,9.62,1.72,0.012,-0.087,0.204,12.50,-4.20
//! 0.02,21.6,-34.1,-28.5,0.28,9.70,1.65,0.015,-0.079,0.198,12.52,-4.20
//! 0.04,21.9,-34.0,-28.8,0.35,9.58,1.80,0.009,-0.091,0.211,12.54,-4.19
//! ```
//!
//! ```
//! use magcore::io::{csv, ReadOptions};
//! let text = "t,mx,my,mz,ax,ay,az,x,y\n0,20,0,-40,0,0,9.8,0,0\n1,21,0,-40,0,0,9.8,1,0\n";
//! let opts = ReadOptions { max_gap_s: 2.0, ..Default::default() }; // rows are 1 s apart
//! let ds = csv::parse_str(text, "walk.csv".as_ref(), &opts)?;
//! assert_eq!(ds.traces[0].len(), 51);
//! # Ok::<(), magcore::Error>(())
//! ```
use std::path::{Path, PathBuf};

use nalgebra::Vector3;

use super::assemble::{self, Stream, Streams};
use super::{DataSet, ReadOptions, ReadReport, has_ext, read_bytes, walk_files};
use crate::error::{Error, Result};
use crate::resample::segments;
use crate::trace::{DatasetKind, Trace, TraceMeta};

/// Units of the CSV format.
pub const UNITS: &str = "time=s accel=m/s2 gyro=rad/s mag=uT pos=m";

const REQUIRED: [&str; 7] = ["t", "mx", "my", "mz", "ax", "ay", "az"];
const POSITION: [&str; 2] = ["x", "y"];
const GYRO: [&str; 3] = ["gx", "gy", "gz"];
/// The header of the format, for messages.
const HEADER_FORM: &str = "t,mx,my,mz,ax,ay,az[,gx,gy,gz][,x,y]";

/// Largest plausible magnitude of a column's values (see the module doc) and its unit.
fn bound(name: &str) -> (f64, &'static str) {
    match name.as_bytes().first() {
        Some(b't') => (1e12, "s"),
        Some(b'm') => (1e5, "µT"),
        Some(b'a') => (1e3, "m/s²"),
        Some(b'g') => (1e3, "rad/s"),
        _ => (1e7, "m"),
    }
}

/// Median vector norm (0 for no samples).
fn median_norm(v: &[Vector3<f64>]) -> f64 {
    let n: Vec<f64> = v.iter().map(|x| x.norm()).collect();
    if n.is_empty() {
        0.0
    } else {
        crate::stats::median(&n)
    }
}

/// Parses one CSV trace from text; `path` names it in messages and metadata.
pub fn parse_str(text: &str, path: &Path, opts: &ReadOptions) -> Result<DataSet> {
    opts.check()?;
    let mut report = ReadReport {
        files: 1,
        bytes: text.len() as u64,
        ..Default::default()
    };
    let text = skip_byte_order_mark(text, path, &mut report);
    let rows = Rows::parse(text, path)?;
    if rows.dropped > 0 {
        report.warn(format!(
            "{}: dropped {} row(s) with a non-increasing time",
            path.display(),
            rows.dropped
        ));
        report.repair("non_increasing_timestamps_dropped", rows.dropped);
    }
    rows.check(path)?;
    report.add_units(UNITS);
    let traces = rows.to_traces(path, opts, &mut report)?;
    Ok(DataSet { traces, report })
}

/// `text` without a leading byte-order mark (skipping one is warned about and counted).
fn skip_byte_order_mark<'a>(text: &'a str, path: &Path, report: &mut ReadReport) -> &'a str {
    match text.strip_prefix('\u{feff}') {
        Some(rest) => {
            report.warn(format!("{}: skipped a byte-order mark", path.display()));
            report.repair("byte_order_marks_skipped", 1);
            rest
        }
        None => text,
    }
}

/// The header line: column names and where each of `REQUIRED`, `POSITION` then `GYRO`
/// stands.
struct Header {
    names: Vec<String>,
    /// Column of `REQUIRED[k]` at `k`, of `POSITION[k]` at 7 + k, of `GYRO[k]` at 9 + k.
    idx: [usize; 12],
    has_gyro: bool,
    has_pos: bool,
}

impl Header {
    /// Parses the header line `line_no` (rules of the module doc).
    fn parse(line: &str, line_no: u64, path: &Path) -> Result<Header> {
        let names: Vec<String> = line
            .split(',')
            .map(|s| s.trim().to_ascii_lowercase())
            .collect();
        for (c, n) in names.iter().enumerate() {
            let known = [&REQUIRED[..], &POSITION, &GYRO]
                .iter()
                .any(|k| k.contains(&n.as_str()));
            if !known {
                let expected = format!("a header of {HEADER_FORM} (column {} is unknown)", c + 1);
                return Err(Error::parse(path, line_no, expected, line));
            }
            if names[..c].contains(n) {
                let expected = format!("each column once (column {} repeats {n})", c + 1);
                return Err(Error::parse(path, line_no, expected, line));
            }
        }
        let mut idx = [0usize; 12];
        for (k, want) in REQUIRED.iter().chain(&POSITION).chain(&GYRO).enumerate() {
            match names.iter().position(|n| n == want) {
                Some(p) => idx[k] = p,
                None if k < REQUIRED.len() => {
                    let expected = format!("a header with column {want}");
                    return Err(Error::parse(path, line_no, expected, line));
                }
                None => {}
            }
        }
        let count = |group: &[&str]| {
            group
                .iter()
                .filter(|g| names.iter().any(|n| n == *g))
                .count()
        };
        let (n_gyro, n_pos) = (count(&GYRO), count(&POSITION));
        if n_gyro != 0 && n_gyro != 3 {
            return Err(Error::parse(path, line_no, "all of gx,gy,gz or none", line));
        }
        if n_pos == 1 {
            return Err(Error::parse(path, line_no, "both of x,y or neither", line));
        }
        Ok(Header {
            names,
            idx,
            has_gyro: n_gyro == 3,
            has_pos: n_pos == 2,
        })
    }

    /// Parses data line `line_no` into `row`: one plausible number per column.
    fn parse_row(&self, line: &str, line_no: u64, path: &Path, row: &mut Vec<f64>) -> Result<()> {
        row.clear();
        for (c, field) in line.split(',').enumerate() {
            let field = field.trim();
            let name = self.names.get(c).map_or("extra", String::as_str);
            match field.parse::<f64>() {
                Ok(v) if v.is_finite() => {
                    let (max, unit) = bound(name);
                    if v.abs() > max {
                        let expected = format!(
                            "a value of at most {max:e} {unit} in column {} ({name})",
                            c + 1
                        );
                        return Err(Error::parse(path, line_no, expected, field));
                    }
                    row.push(v);
                }
                _ => {
                    let expected = format!("a number in column {} ({name})", c + 1);
                    return Err(Error::parse(path, line_no, expected, field));
                }
            }
        }
        if row.len() != self.names.len() {
            let expected = format!("{} comma-separated numbers", self.names.len());
            return Err(Error::parse(path, line_no, expected, line));
        }
        Ok(())
    }
}

/// The data rows in file order, rows whose time does not increase left out.
#[derive(Default)]
struct Rows {
    t_s: Vec<f64>,
    mag_ut: Vec<Vector3<f64>>,
    acc_ms2: Vec<Vector3<f64>>,
    /// Empty without gyroscope columns.
    gyro_rads: Vec<Vector3<f64>>,
    /// Empty without position columns.
    pos_m: Vec<[f64; 2]>,
    has_gyro: bool,
    has_pos: bool,
    /// Rows left out for a non-increasing time.
    dropped: usize,
}

impl Rows {
    /// Reads the header and every data row of `text`.
    fn parse(text: &str, path: &Path) -> Result<Rows> {
        let mut header: Option<Header> = None;
        let mut rows = Rows::default();
        let mut row: Vec<f64> = Vec::with_capacity(12);
        for (i, line) in text.split('\n').enumerate() {
            let line_no = i as u64 + 1;
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let Some(h) = &header else {
                let h = Header::parse(line, line_no, path)?;
                (rows.has_gyro, rows.has_pos) = (h.has_gyro, h.has_pos);
                header = Some(h);
                continue;
            };
            h.parse_row(line, line_no, path, &mut row)?;
            rows.push(&row, h);
        }
        if header.is_none() {
            return Err(Error::data(path, format!("no header line {HEADER_FORM}")));
        }
        Ok(rows)
    }

    /// Appends one parsed row, or counts it when its time does not increase.
    fn push(&mut self, row: &[f64], h: &Header) {
        let v = |k: usize| row[h.idx[k]];
        if self.t_s.last().is_some_and(|&last| v(0) <= last) {
            self.dropped += 1;
            return;
        }
        self.t_s.push(v(0));
        self.mag_ut.push(Vector3::new(v(1), v(2), v(3)));
        self.acc_ms2.push(Vector3::new(v(4), v(5), v(6)));
        if h.has_pos {
            self.pos_m.push([v(7), v(8)]);
        }
        if h.has_gyro {
            self.gyro_rads.push(Vector3::new(v(9), v(10), v(11)));
        }
    }

    /// At least two rows, accelerometer and magnetometer in the documented units.
    fn check(&self, path: &Path) -> Result<()> {
        if self.t_s.len() < 2 {
            return Err(Error::data(
                path,
                format!("needs at least 2 data rows, found {}", self.t_s.len()),
            ));
        }
        let a = median_norm(&self.acc_ms2);
        let m = median_norm(&self.mag_ut);
        let wrong_units = if !(5.0..=15.0).contains(&a) {
            format!(
                "median |a| = {a:.3} m/s² is outside 5..15: ax,ay,az must be m/s² with gravity included (about 9.81 at rest), not g or gravity-free"
            )
        } else if !(1.0..=1000.0).contains(&m) {
            format!(
                "median |m| = {m:.3e} µT is outside 1..1000: mx,my,mz must be µT (not G, T or nT)"
            )
        } else {
            return Ok(());
        };
        Err(Error::data(path, wrong_units))
    }

    /// The resampled traces, one per gap-free segment ([`super::assemble`]).
    fn to_traces(
        &self,
        path: &Path,
        opts: &ReadOptions,
        report: &mut ReadReport,
    ) -> Result<Vec<Trace>> {
        let name = |p: Option<&std::ffi::OsStr>| p.map(|s| s.to_string_lossy().into_owned());
        let meta = TraceMeta {
            dataset: DatasetKind::Csv,
            building: name(path.parent().and_then(|p| p.file_name()))
                .unwrap_or_else(|| "unknown".into()),
            trial: name(path.file_stem()).unwrap_or_default(),
            platform: "unknown".into(),
            source: path.display().to_string(),
            units: UNITS.into(),
            ..Default::default()
        };
        let label = path.display().to_string();
        let clocks = assemble::clocks(
            &segments(&[&self.t_s], opts.max_gap_s),
            opts,
            &label,
            report,
        );
        if clocks.is_empty() {
            report.warn(format!(
                "{label}: no stretch without gaps over {} s holds {} samples",
                opts.max_gap_s, opts.min_samples
            ));
        }
        let streams = Streams {
            mag_ut: Stream::new(&self.t_s, &self.mag_ut),
            acc_ms2: Stream::new(&self.t_s, &self.acc_ms2),
            gyro_rads: self
                .has_gyro
                .then(|| Stream::new(&self.t_s, &self.gyro_rads)),
            pos_m: self.has_pos.then(|| Stream::new(&self.t_s, &self.pos_m)),
            z_m: None,
            world_from_device: None,
        };
        assemble::assemble(&clocks, &meta, None, &streams, opts.rate_hz)
    }
}

/// Reads a CSV file, or every `.csv` file below a directory (sorted by path).
pub fn read(path: &Path, opts: &ReadOptions) -> Result<DataSet> {
    let files: Vec<PathBuf> = if path.is_dir() {
        walk_files(path)?
            .into_iter()
            .filter(|f| has_ext(f, "csv"))
            .collect()
    } else {
        vec![path.to_path_buf()]
    };
    if files.is_empty() {
        return Err(Error::data(path, "no .csv files found"));
    }
    let mut out = DataSet::default();
    for f in files {
        let bytes = read_bytes(&f)?;
        let text = std::str::from_utf8(&bytes).map_err(|e| {
            let ok = &bytes[..e.valid_up_to()];
            let line = ok.iter().filter(|&&b| b == b'\n').count() as u64 + 1;
            let start = ok.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
            let found = String::from_utf8_lossy(&bytes[start..(start + 60).min(bytes.len())]);
            Error::parse(&f, line, "UTF-8 text", found.lines().next().unwrap_or(""))
        })?;
        let ds = parse_str(text, &f, opts)?;
        out.traces.extend(ds.traces);
        out.report.merge(ds.report);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::err_containing;
    use approx::assert_relative_eq;

    /// The error of parsing `text` as the file `name`, checked to contain each of `fragments`.
    fn parse_err(text: &str, name: &str, fragments: &[&str]) -> String {
        let o = ReadOptions::default();
        err_containing(parse_str(text, Path::new(name), &o), fragments)
    }

    const EXAMPLE: &str = "# walk 1\nt,mx,my,mz,ax,ay,az,gx,gy,gz,x,y\n\
0.00,21.4,-33.9,-28.7,0.31,9.62,1.72,0.012,-0.087,0.204,12.50,-4.20\n\
0.02,21.6,-34.1,-28.5,0.28,9.70,1.65,0.015,-0.079,0.198,12.52,-4.20\n\
0.04,21.9,-34.0,-28.8,0.35,9.58,1.80,0.009,-0.091,0.211,12.54,-4.19\n";

    #[test]
    fn documented_example_reads_with_gyro() {
        let ds = parse_str(
            EXAMPLE,
            Path::new("/x/site/walk1.csv"),
            &ReadOptions::default(),
        )
        .unwrap();
        let t = &ds.traces[0];
        assert_eq!(t.len(), 3);
        assert_eq!(t.meta.dataset, DatasetKind::Csv);
        assert_eq!(t.meta.trial, "walk1");
        assert_eq!(t.meta.building, "site");
        assert_relative_eq!(t.mag_ut[1].x, 21.6, epsilon = 1e-9);
        assert_relative_eq!(t.gyro_rads.as_ref().unwrap()[2].z, 0.211, epsilon = 1e-9);
        assert_relative_eq!(t.pos_m.as_ref().unwrap()[2][1], -4.19, epsilon = 1e-9);
    }

    #[test]
    fn columns_may_come_in_any_order_and_crlf() {
        let text =
            "Y,X,t,az,ay,ax,mz,my,mx\r\n1,2,0,9.8,0,0,-40,0,20\r\n1,4,1,9.8,0,0,-40,0,22\r\n";
        let ds = parse_str(
            text,
            Path::new("a.csv"),
            &ReadOptions {
                max_gap_s: 2.0,
                ..Default::default()
            },
        )
        .unwrap();
        let t = &ds.traces[0];
        assert!(t.gyro_rads.is_none());
        assert_relative_eq!(t.pos_m.as_ref().unwrap()[25][0], 3.0, epsilon = 1e-9);
        assert_relative_eq!(t.mag_ut[25].x, 21.0, epsilon = 1e-9);
    }

    #[test]
    fn rows_further_apart_than_max_gap_give_no_trace_and_a_warning() {
        let text = "t,mx,my,mz,ax,ay,az,x,y\n0,20,0,-40,0,0,9.8,0,0\n1,21,0,-40,0,0,9.8,1,0\n";
        let ds = parse_str(text, Path::new("g.csv"), &ReadOptions::default()).unwrap();
        assert!(ds.traces.is_empty());
        assert_eq!(ds.report.warnings.len(), 1);
    }

    #[test]
    fn a_bad_number_names_file_line_and_column() {
        let err = parse_err(
            &EXAMPLE.replace("9.70", "nine"),
            "w.csv",
            &["column 6 (ay)"],
        );
        assert!(err.starts_with("w.csv:4:"), "{err}");
    }

    #[test]
    fn a_recording_without_positions_reads_without_ground_truth() {
        let text = "t,mx,my,mz,ax,ay,az\n0,20,0,-40,0,0,9.8\n0.02,21,0,-40,0,0,9.8\n0.04,21,1,-40,0,0,9.8\n";
        let ds = parse_str(text, "live.csv".as_ref(), &ReadOptions::default()).unwrap();
        let t = &ds.traces[0];
        assert_eq!((t.len(), t.has_truth()), (3, false));
        t.validate().unwrap();
        let e = t.truth("evaluation").unwrap_err().to_string();
        assert!(
            e.contains("live.csv") && e.contains("no ground-truth positions"),
            "{e}"
        );
    }

    #[test]
    fn header_problems_are_errors() {
        parse_err(
            "t,mx,my,mz,ax,ay,az,x\n",
            "h.csv",
            &["h.csv:1:", "both of x,y or neither"],
        );
        parse_err(
            "t,mx,my,mz,ax,ay,x,y\n",
            "h.csv",
            &["h.csv:1:", "column az"],
        );
        parse_err(
            "t,mx,my,mz,ax,ay,az,x,y,speed\n",
            "h.csv",
            &["column 10 is unknown"],
        );
        parse_err("t,mx,my,mz,ax,ay,az,x,y,gx\n", "h.csv", &["gx,gy,gz"]);
        parse_err("", "h.csv", &[]);
    }

    #[test]
    fn short_rows_and_backwards_time() {
        let o = ReadOptions::default();
        let text = format!("{EXAMPLE}0.06,1,2\n");
        parse_err(&text, "r.csv", &["r.csv:6:", "12 comma-separated"]);
        let text = format!(
            "{EXAMPLE}0.01,21.4,-33.9,-28.7,0.31,9.62,1.72,0.012,-0.087,0.204,12.50,-4.20\n"
        );
        let ds = parse_str(&text, Path::new("r.csv"), &o).unwrap();
        assert_eq!(
            ds.report.repairs.get("non_increasing_timestamps_dropped"),
            Some(&1)
        );
    }

    #[test]
    fn directory_of_csv_files_reads_through_io_read() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("b.csv"), EXAMPLE).unwrap();
        std::fs::write(dir.path().join("a.csv"), EXAMPLE).unwrap();
        let ds = super::super::read(dir.path(), &ReadOptions::default()).unwrap();
        let ids: Vec<&str> = ds.traces.iter().map(|t| t.meta.trial.as_str()).collect();
        assert_eq!(ids, ["a", "b"]);
    }

    #[test]
    fn out_of_range_values_name_line_and_column() {
        let text = EXAMPLE.replace("-34.1", "-3.41e7");
        parse_err(
            &text,
            "b.csv",
            &["b.csv:4:", "at most 1e5 µT in column 3 (my)"],
        );
    }

    #[test]
    fn a_byte_order_mark_is_skipped_and_counted() {
        let ds = parse_str(
            &format!("\u{feff}{EXAMPLE}"),
            Path::new("b.csv"),
            &ReadOptions::default(),
        )
        .unwrap();
        assert_eq!(ds.traces[0].len(), 3);
        assert_eq!(ds.report.repairs.get("byte_order_marks_skipped"), Some(&1));
    }

    #[test]
    fn wrong_units_are_errors() {
        let g = "t,mx,my,mz,ax,ay,az,x,y\n0,20,0,-40,0,0,1,0,0\n0.02,20,0,-40,0,0,1,0,0\n";
        parse_err(g, "g.csv", &["median |a| = 1.000 m/s²"]);
        let t =
            "t,mx,my,mz,ax,ay,az,x,y\n0,2e-5,0,-4e-5,0,0,9.8,0,0\n0.02,2e-5,0,-4e-5,0,0,9.8,0,0\n";
        parse_err(t, "t.csv", &["median |m| = 4.472e-5 µT"]);
    }

    #[test]
    fn non_utf8_file_names_its_line() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("u.csv");
        let mut bytes = EXAMPLE.as_bytes().to_vec();
        bytes.insert(EXAMPLE.find("0.02").unwrap() + 1, 0xff);
        std::fs::write(&p, bytes).unwrap();
        err_containing(
            read(&p, &ReadOptions::default()),
            &["u.csv:4:", "UTF-8 text"],
        );
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
        #[test]
        fn arbitrary_text_never_panics(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..2000)) {
            let text = String::from_utf8_lossy(&bytes);
            let _ = parse_str(&text, Path::new("fuzz.csv"), &ReadOptions::default());
            let with_header = format!("t,mx,my,mz,ax,ay,az,x,y\n{text}");
            let _ = parse_str(&with_header, Path::new("fuzz.csv"), &ReadOptions::default());
        }
    }
}
