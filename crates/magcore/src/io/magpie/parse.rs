//! One MagPIE stream file's text -> [`RawStream`] (the line rules of the [`super`] doc):
//! numbers split on `[\s,;]+`, leading header lines skipped, extra columns ignored, exact
//! duplicate rows and non-increasing timestamps dropped, each counted in the report;
//! implausible values and short rows are errors naming the file and line.
use std::path::Path;

use nalgebra::Vector3;

use super::StreamKind;
use crate::error::{Error, Result};
use crate::io::ReadReport;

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

    pub(crate) fn vec3(&self, i: usize) -> Vector3<f64> {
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
    let mut parser = StreamParser::new(kind);
    for (i, line) in text.split('\n').enumerate() {
        let line_no = i as u64 + 1;
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') || line.starts_with('%') {
            continue;
        }
        parser.line(line, line_no, path, report)?;
    }
    parser.finish(path, report)
}

/// The state of [`parse_stream`] between lines.
struct StreamParser {
    out: RawStream,
    /// Values per row: 3, or for GT 7 (or 3) once the first data row has told.
    width: Option<usize>,
    /// The current line's numbers.
    row: Vec<f64>,
    data_started: bool,
    headers: usize,
    extra: usize,
    dups: usize,
    non_increasing: usize,
}

impl StreamParser {
    fn new(kind: StreamKind) -> StreamParser {
        StreamParser {
            out: RawStream {
                kind,
                t: Vec::new(),
                values: Vec::new(),
                width: 3,
            },
            width: (kind != StreamKind::Gt).then_some(3),
            row: Vec::with_capacity(8),
            data_started: false,
            headers: 0,
            extra: 0,
            dups: 0,
            non_increasing: 0,
        }
    }

    /// One non-empty, non-comment line.
    fn line(
        &mut self,
        line: &str,
        line_no: u64,
        path: &Path,
        report: &mut ReadReport,
    ) -> Result<()> {
        if !split_numbers(line, &mut self.row) {
            if !self.data_started {
                self.headers += 1;
                return Ok(());
            }
            return Err(Error::parse(
                path,
                line_no,
                "numbers separated by spaces, tabs, commas or semicolons",
                line,
            ));
        }
        self.data_started = true;
        check_range(self.out.kind, &self.row, path, line_no, line)?;
        let w = self.row_width(path, report);
        if self.row.len() < w + 1 {
            let expected = match (self.out.kind, w) {
                (StreamKind::Gt, 7) => "8 columns: t x y z qx qy qz qw",
                _ => "4 columns: t x y z",
            };
            return Err(Error::parse(path, line_no, expected, line));
        }
        if self.row.len() > w + 1 {
            self.extra += 1;
        }
        self.push(w);
        Ok(())
    }

    /// Values per row; the first GT data row decides between 7 (8 or more columns) and 3
    /// (exactly 4 columns, warned about).
    fn row_width(&mut self, path: &Path, report: &mut ReadReport) -> usize {
        match self.width {
            Some(w) => w,
            None if self.row.len() >= 8 => *self.width.insert(7),
            None if self.row.len() == 4 => {
                report.warn(format!(
                    "{}: ground truth has {} columns; reading t x y z without a quaternion",
                    path.display(),
                    self.row.len()
                ));
                *self.width.insert(3)
            }
            None => 7,
        }
    }

    /// Appends the current row (its first `w` values), or counts it as a duplicate or a
    /// non-increasing timestamp.
    fn push(&mut self, w: usize) {
        let (out, row) = (&mut self.out, &self.row);
        let t = row[0];
        if let Some(&last_t) = out.t.last() {
            let n = out.t.len();
            if t == last_t && out.values[(n - 1) * w..n * w] == row[1..=w] {
                self.dups += 1;
                return;
            }
            if t <= last_t {
                self.non_increasing += 1;
                return;
            }
        }
        out.t.push(t);
        out.values.extend_from_slice(&row[1..=w]);
    }

    /// Reports the repairs and requires two rows.
    fn finish(mut self, path: &Path, report: &mut ReadReport) -> Result<RawStream> {
        self.out.width = self.width.unwrap_or(3);
        let p = path.display();
        // (count, words before and after it in the warning, repair key)
        let counts = [
            (
                self.headers,
                "skipped",
                "leading header line(s)",
                "header_lines_skipped",
            ),
            (
                self.extra,
                "ignored extra columns on",
                "row(s)",
                "extra_column_rows",
            ),
            (
                self.dups,
                "dropped",
                "duplicated row(s)",
                "duplicate_rows_dropped",
            ),
            (
                self.non_increasing,
                "dropped",
                "row(s) with a non-increasing timestamp",
                "non_increasing_timestamps_dropped",
            ),
        ];
        for (n, before, after, key) in counts {
            if n > 0 {
                report.warn(format!("{p}: {before} {n} {after}"));
                report.repair(key, n);
            }
        }
        if self.out.t.len() < 2 {
            return Err(Error::data(
                path,
                format!("needs at least 2 data rows, found {}", self.out.t.len()),
            ));
        }
        Ok(self.out)
    }
}

/// Splits `line` on `[\s,;]+` into `row`; false at the first token that is not a finite
/// number.
fn split_numbers(line: &str, row: &mut Vec<f64>) -> bool {
    row.clear();
    for tok in line
        .split(|c: char| c.is_whitespace() || c == ',' || c == ';')
        .filter(|s| !s.is_empty())
    {
        match tok.parse::<f64>() {
            Ok(v) if v.is_finite() => row.push(v),
            _ => return false,
        }
    }
    true
}

/// A timestamp within [`MAX_ABS_TIME`] and values within [`max_abs`].
fn check_range(kind: StreamKind, row: &[f64], path: &Path, line_no: u64, line: &str) -> Result<()> {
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
    Ok(())
}
