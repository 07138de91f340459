//! The rows of an ILC trace file: the `#` header fields, the row types the reader keeps and
//! their value counts and ranges, errors naming the file and line, and per-stream time order
//! (stable sort, repeated timestamps dropped).
use std::path::Path;

use super::lex::{find_byte, parse_f64, parse_i64};
use super::{IlcHeader, RawTrace};
use crate::error::{Error, Result};
use crate::io::ReadReport;

#[derive(Clone, Copy)]
pub(super) enum Kind {
    Acc,
    Mag,
    Gyro,
    Rot,
    Waypoint,
}

pub(super) fn parse_header(line: &[u8], h: &mut IlcHeader) {
    for part in line[1..].split(|&b| b == b'\t') {
        let Some(colon) = part.iter().position(|&b| b == b':') else {
            continue;
        };
        let key = &part[..colon];
        let val = String::from_utf8_lossy(&part[colon + 1..])
            .trim()
            .to_string();
        let set = |slot: &mut Option<String>| {
            if slot.is_none() {
                *slot = Some(val.clone());
            }
        };
        match key {
            b"startTime" => h.start_time_ms = h.start_time_ms.or_else(|| val.parse().ok()),
            b"endTime" => h.end_time_ms = h.end_time_ms.or_else(|| val.parse().ok()),
            b"SiteID" => set(&mut h.site_id),
            b"FloorName" => set(&mut h.floor_name),
            b"Brand" => set(&mut h.brand),
            b"Model" => set(&mut h.model),
            _ => {}
        }
    }
}

pub(super) fn row_error(path: &Path, line_no: u64, expected: &str, line: &[u8]) -> Error {
    Error::parse(path, line_no, expected, &String::from_utf8_lossy(line))
}

/// Parses the rows of one trace file and sorts each stream by time (stable). Unknown row
/// types are skipped; a known row with missing or non-numeric values is an error naming the
/// file and line.
pub fn parse_raw(bytes: &[u8], path: &Path) -> Result<RawTrace> {
    let mut raw = RawTrace::default();
    let mut pos = 0usize;
    let mut line_no = 0u64;
    let len = bytes.len();
    while pos < len {
        let end = find_byte(bytes, pos, b'\n').unwrap_or(len);
        let mut line = &bytes[pos..end];
        pos = end + 1;
        line_no += 1;
        if let [rest @ .., b'\r'] = line {
            line = rest;
        }
        match line.first() {
            None => continue,
            Some(b'#') => {
                parse_header(line, &mut raw.header);
                continue;
            }
            _ => {}
        }
        let Some(tab1) = find_byte(line, 0, b'\t') else {
            return Err(row_error(
                path,
                line_no,
                "timestamp<TAB>TYPE<TAB>values",
                line,
            ));
        };
        let tab2 = find_byte(line, tab1 + 1, b'\t').unwrap_or(line.len());
        let kind = match &line[tab1 + 1..tab2] {
            b"TYPE_ACCELEROMETER" => Kind::Acc,
            b"TYPE_MAGNETIC_FIELD" => Kind::Mag,
            b"TYPE_GYROSCOPE" => Kind::Gyro,
            b"TYPE_ROTATION_VECTOR" => Kind::Rot,
            b"TYPE_WAYPOINT" => Kind::Waypoint,
            _ => {
                raw.ignored_rows += 1;
                continue;
            }
        };
        let Some(ts) = parse_i64(&line[..tab1]) else {
            return Err(row_error(path, line_no, "an integer timestamp in ms", line));
        };
        let want = if matches!(kind, Kind::Waypoint) { 2 } else { 3 };
        let mut vals = [0.0f64; 3];
        let mut start = tab2 + 1;
        for (k, slot) in vals.iter_mut().enumerate().take(want) {
            if start > line.len() {
                return Err(row_error(
                    path,
                    line_no,
                    if want == 2 {
                        "2 values (x, y)"
                    } else {
                        "3 values (x, y, z)"
                    },
                    line,
                ));
            }
            let e = find_byte(line, start, b'\t').unwrap_or(line.len());
            let field = &line[start..e];
            *slot = parse_f64(field).ok_or_else(|| {
                let what = [
                    "a number in column 3",
                    "a number in column 4",
                    "a number in column 5",
                ][k];
                row_error(path, line_no, what, line)
            })?;
            start = e + 1;
        }
        let (max, what) = match kind {
            Kind::Acc => (1e3, "an accelerometer value of at most 1e3 m/s²"),
            Kind::Mag => (1e5, "a magnetometer value of at most 1e5 µT"),
            Kind::Gyro => (1e3, "a gyroscope value of at most 1e3 rad/s"),
            Kind::Rot => (
                2.0,
                "a rotation-vector component of at most 2 (unit quaternion)",
            ),
            Kind::Waypoint => (1e7, "a waypoint coordinate of at most 1e7 m"),
        };
        if vals.iter().any(|v| v.abs() > max) {
            return Err(row_error(path, line_no, what, line));
        }
        let v3 = (ts, vals);
        match kind {
            Kind::Acc => raw.acc.push(v3),
            Kind::Mag => raw.mag.push(v3),
            Kind::Gyro => raw.gyro.push(v3),
            Kind::Rot => raw.rotvec.push(v3),
            Kind::Waypoint => raw.waypoints.push((ts, [vals[0], vals[1]])),
        }
    }
    raw.sort();
    Ok(raw)
}

pub(super) fn sort_stream<T>(v: &mut [(i64, T)]) {
    if !v.is_sorted_by_key(|r| r.0) {
        v.sort_by_key(|r| r.0); // stable
    }
}

/// Drops rows whose timestamp repeats the previous one (the stream is sorted); returns how many.
pub(super) fn drop_repeated<T>(v: &mut Vec<(i64, T)>) -> usize {
    let before = v.len();
    let mut last: Option<i64> = None;
    v.retain(|r| {
        let keep = last.is_none_or(|l| r.0 > l);
        if keep {
            last = Some(r.0);
        }
        keep
    });
    before - v.len()
}

impl RawTrace {
    /// Sorts every stream by time (stable).
    pub(super) fn sort(&mut self) {
        sort_stream(&mut self.acc);
        sort_stream(&mut self.mag);
        sort_stream(&mut self.gyro);
        sort_stream(&mut self.rotvec);
        sort_stream(&mut self.waypoints);
    }

    /// Drops the rows that repeat their stream's previous timestamp (warned about and
    /// counted as `non_increasing_timestamps_dropped`); the streams are sorted.
    pub(super) fn drop_repeated(&mut self, path: &Path, report: &mut ReadReport) {
        let dropped = drop_repeated(&mut self.acc)
            + drop_repeated(&mut self.mag)
            + drop_repeated(&mut self.gyro)
            + drop_repeated(&mut self.rotvec)
            + drop_repeated(&mut self.waypoints);
        if dropped > 0 {
            report.warn(format!(
                "{}: dropped {dropped} rows with a repeated timestamp",
                path.display()
            ));
            report.repair("non_increasing_timestamps_dropped", dropped);
        }
    }
}
