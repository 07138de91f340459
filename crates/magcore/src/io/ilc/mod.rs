//! Indoor Location Competition 2.0 trace files (`<site>/<floor>/path_data_files/<id>.txt`).
//!
//! A trace is TAB-separated text: `#` header lines (`startTime`, `SiteID`, `FloorName`,
//! `Brand`, `Model`, ...), then rows `timestamp_ms<TAB>TYPE<TAB>values...` whose types
//! are interleaved and not in time order. The reader keeps `TYPE_ACCELEROMETER` (m/s²,
//! gravity included), `TYPE_MAGNETIC_FIELD` (µT, calibrated), `TYPE_GYROSCOPE` (rad/s),
//! `TYPE_ROTATION_VECTOR` (x, y, z of the device-to-world unit quaternion; w =
//! sqrt(max(0, 1 - x² - y² - z²))) and `TYPE_WAYPOINT` (x, y in metres, map frame) and
//! ignores every other type. Each stream is stable-sorted on its own; repeated timestamps
//! are dropped (counted in the report). Positions come from linear interpolation in time
//! between waypoints, and only the span from the first to the last waypoint is used; the
//! streams are resampled onto a uniform grid ([`crate::resample`]).
//!
//! Values beyond any sensor's range are errors naming the file and line: |accel| > 1e3
//! m/s², |mag| > 1e5 µT, |gyro| > 1e3 rad/s, a rotation-vector component > 2 (it is part of
//! a unit quaternion), |waypoint| > 1e7 m.
//!
//! Parsing works on the bytes of the whole file with a hand-rolled line and field
//! splitter and an exact fast path for short decimals (Clinger's), falling back to
//! `str::parse::<f64>` for anything longer.
//!
//! Split by job: `lex` (bytes to fields and numbers), `rows` (header, row types, time
//! order), `clock` (time base, segments, metadata, the resampled traces); the entry points
//! and the format detection are here.
use std::path::{Path, PathBuf};

use super::{DataSet, ReadOptions, ReadReport, has_ext, read_bytes, walk_files};
use crate::error::{Error, Result};

mod clock;
mod lex;
mod rows;

pub use clock::{raw_mag_rate_hz, to_traces, waypoint_path_m};
pub use rows::parse_raw;

/// Units of every ILC trace, as written into [`TraceMeta::units`](crate::TraceMeta::units) (before the raw rate).
pub const UNITS: &str = "time=ms accel=m/s2 gyro=rad/s mag=uT pos=m";

/// The `#` header fields the reader uses.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct IlcHeader {
    /// `startTime` (Unix ms).
    pub start_time_ms: Option<i64>,
    /// `endTime` (Unix ms, footer).
    pub end_time_ms: Option<i64>,
    /// `SiteID`.
    pub site_id: Option<String>,
    /// `FloorName`.
    pub floor_name: Option<String>,
    /// `Brand`.
    pub brand: Option<String>,
    /// `Model`.
    pub model: Option<String>,
}

/// The streams of one trace file as written (timestamps in Unix ms), each sorted by time
/// after [`parse_raw`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RawTrace {
    /// Header fields.
    pub header: IlcHeader,
    /// `TYPE_ACCELEROMETER` rows.
    pub acc: Vec<(i64, [f64; 3])>,
    /// `TYPE_MAGNETIC_FIELD` rows.
    pub mag: Vec<(i64, [f64; 3])>,
    /// `TYPE_GYROSCOPE` rows.
    pub gyro: Vec<(i64, [f64; 3])>,
    /// `TYPE_ROTATION_VECTOR` rows (x, y, z).
    pub rotvec: Vec<(i64, [f64; 3])>,
    /// `TYPE_WAYPOINT` rows (x, y).
    pub waypoints: Vec<(i64, [f64; 2])>,
    /// Rows of other types, ignored.
    pub ignored_rows: usize,
}

/// True when the first 4 KiB of `bytes` look like an ILC trace: a `#\tstartTime` header or a
/// `<TAB>TYPE_` row.
pub fn looks_like_ilc(bytes: &[u8]) -> bool {
    let head = &bytes[..bytes.len().min(4096)];
    head.starts_with(b"#\tstartTime") || head.windows(6).any(|w| w == b"\tTYPE_")
}

/// [`looks_like_ilc`] on the start of a file; false when it cannot be read.
pub fn looks_like_ilc_file(path: &Path) -> bool {
    use std::io::Read;
    let Ok(mut f) = std::fs::File::open(path) else {
        return false;
    };
    let mut buf = vec![0u8; 4096];
    let mut n = 0;
    while n < buf.len() {
        match f.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(_) => return false,
        }
    }
    looks_like_ilc(&buf[..n])
}

/// Parses one trace file held in memory; `path` is used for messages and metadata.
pub fn parse_bytes(bytes: &[u8], path: &Path, opts: &ReadOptions) -> Result<DataSet> {
    opts.check()?;
    let mut report = ReadReport {
        files: 1,
        bytes: bytes.len() as u64,
        ..Default::default()
    };
    let raw = parse_raw(bytes, path)?;
    let traces = to_traces(raw, path, opts, &mut report)?;
    Ok(DataSet { traces, report })
}

/// [`parse_bytes`] on text.
pub fn parse_str(text: &str, path: &Path, opts: &ReadOptions) -> Result<DataSet> {
    parse_bytes(text.as_bytes(), path, opts)
}

/// Reads one trace file.
pub fn read_file(path: &Path, opts: &ReadOptions) -> Result<DataSet> {
    let bytes = read_bytes(path)?;
    parse_bytes(&bytes, path, opts)
}

/// Reads a trace file, a floor folder (`<floor>/path_data_files/*.txt`), or any directory
/// holding trace files at any depth (a whole `<site>/<floor>/path_data_files` root).
/// `.txt` files that do not look like ILC traces are skipped with a warning. Files are read
/// in parallel and returned in path order.
pub fn read(path: &Path, opts: &ReadOptions) -> Result<DataSet> {
    opts.check()?;
    if !path.is_dir() {
        return read_file(path, opts);
    }
    let files: Vec<PathBuf> = walk_files(path)?
        .into_iter()
        .filter(|f| has_ext(f, "txt"))
        .collect();
    let threads = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
        .clamp(1, 8)
        .min(files.len().max(1));
    let chunk = files.len().div_ceil(threads).max(1);
    let results: Vec<Result<Option<DataSet>>> = std::thread::scope(|s| {
        let handles: Vec<_> = files
            .chunks(chunk)
            .map(|part| {
                s.spawn(move || {
                    part.iter()
                        .map(|f| {
                            let bytes = read_bytes(f)?;
                            if !looks_like_ilc(&bytes) {
                                return Ok(None);
                            }
                            parse_bytes(&bytes, f, opts).map(Some)
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| {
                h.join()
                    .unwrap_or_else(|_| vec![Err(Error::data(path, "a reader thread panicked"))])
            })
            .collect()
    });
    let mut out = DataSet::default();
    let mut any = false;
    for (f, r) in files.iter().zip(results) {
        match r? {
            Some(ds) => {
                any = true;
                out.traces.extend(ds.traces);
                out.report.merge(ds.report);
            }
            None => out
                .report
                .warn(format!("{}: not an ILC trace, skipped", f.display())),
        }
    }
    if !any {
        return Err(Error::data(
            path,
            "no ILC trace files (.txt with TYPE_ rows) found",
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::lex::*;
    use super::rows::*;
    use super::*;
    use crate::testing::err_containing;
    use approx::assert_relative_eq;
    use nalgebra::Vector3;

    const FIXTURE: &str = "#\tstartTime:1000000\n\
#\tSiteID:siteX\tSiteName:Somewhere\tFloorId:f\tFloorName:F2\n\
#\tBrand:ACME\tModel:Phone1\tAndroidName:8.1.0\tAPILevel:27\t\n\
1000000\tTYPE_WAYPOINT\t0.0\t0.0\n\
1000005\tTYPE_DIST1\t0.1\t0.2\t0.3\n\
1000020\tTYPE_WIFI\tssid\t00:11\t-50\t2412\t1000\n";

    /// Writes a 2.02 s trace: sensors every 20 ms from t = 10 ms, waypoints at 0, 1, 2 s
    /// (the last written after the sensor rows, as in the real files), one row out of order.
    fn fixture() -> String {
        let mut s = FIXTURE.to_string();
        let mut rows = Vec::new();
        for k in 0..101 {
            let t = 1_000_010 + k * 20;
            let x = k as f64 * 0.1;
            rows.push(format!("{t}\tTYPE_ACCELEROMETER\t0.1\t0.2\t9.8\t3"));
            rows.push(format!("{t}\tTYPE_MAGNETIC_FIELD\t{x}\t-30.0\t-40.0\t3"));
            rows.push(format!("{t}\tTYPE_GYROSCOPE\t0.0\t0.0\t0.01\t3"));
            rows.push(format!("{t}\tTYPE_ROTATION_VECTOR\t0.0\t0.0\t0.0\t3"));
            rows.push(format!(
                "{t}\tTYPE_BEACON\tuuid\t1\t2\t-59\t-80\t1.5\tmac\t{t}"
            ));
        }
        rows.swap(1, 11); // a magnetometer row behind later rows
        rows.insert(250, "1001000\tTYPE_WAYPOINT\t3.0\t4.0".into());
        for r in rows {
            s.push_str(&r);
            s.push('\n');
        }
        s.push_str("1002000\tTYPE_WAYPOINT\t3.0\t10.0\n#\tendTime:1002100\n");
        s
    }

    fn path() -> PathBuf {
        PathBuf::from("/data/siteA/F2/path_data_files/abc.txt")
    }

    /// Parses `text` as the file [`path`] with the default options.
    fn parse(text: &str) -> Result<DataSet> {
        parse_str(text, &path(), &ReadOptions::default())
    }

    /// Parses the fixture with every `from` replaced by `to`.
    fn parse_replacing(from: &str, to: &str) -> DataSet {
        parse(&fixture().replace(from, to)).unwrap()
    }

    /// The fixture without the rows for which `drop` holds.
    fn fixture_without(drop: impl Fn(&str) -> bool) -> String {
        fixture()
            .lines()
            .filter(|l| !drop(l))
            .map(|l| format!("{l}\n"))
            .collect()
    }

    #[test]
    fn fixture_gives_one_trace_inside_the_waypoint_span() {
        let ds = parse(&fixture()).unwrap();
        assert_eq!(ds.traces.len(), 1);
        let t = &ds.traces[0];
        assert_eq!(t.meta.dataset, crate::trace::DatasetKind::Ilc20);
        assert_eq!(t.meta.building, "siteA");
        assert_eq!(t.meta.floor.as_deref(), Some("F2"));
        assert_eq!(t.meta.trial, "abc");
        assert_eq!(t.meta.device.as_deref(), Some("ACME Phone1"));
        assert_relative_eq!(t.meta.gt_span_s.unwrap(), 2.0);
        assert_relative_eq!(t.meta.gt_path_m.unwrap(), 11.0);
        assert_relative_eq!(t.meta.t0_unix_s.unwrap(), 1000.01, epsilon = 1e-9);
        // grid from the first sensor sample (10 ms) to the last waypoint (2000 ms)
        assert_eq!(t.len(), 100);
        assert_relative_eq!(t.rate_hz, 50.0);
        // mag x = 0.1 per 20 ms, so at grid time k*20 ms + 10 ms it is 0.1 k
        assert_relative_eq!(t.mag_ut[7].x, 0.7, epsilon = 1e-9);
        // position: (0,0) at 0 s -> (3,4) at 1 s; sample 0 is at 10 ms
        assert_relative_eq!(t.pos_m.as_ref().unwrap()[0][0], 0.03, epsilon = 1e-9);
        assert_relative_eq!(t.pos_m.as_ref().unwrap()[0][1], 0.04, epsilon = 1e-9);
        assert!(t.gyro_rads.is_some());
        let tr = &ds.report.trials[0];
        assert_eq!((tr.trial.as_str(), tr.segments, tr.gaps), ("abc", 1, 0));
        assert_relative_eq!(tr.rates_hz["mag"], 50.0, epsilon = 1e-9);
        assert_relative_eq!(tr.path_m, 11.0);
        let q = t.world_from_device.as_ref().unwrap();
        assert_relative_eq!(q[0].angle(), 0.0, epsilon = 1e-12);
        t.validate().unwrap();
    }

    #[test]
    fn unknown_types_are_counted_not_parsed() {
        let raw = parse_raw(fixture().as_bytes(), &path()).unwrap();
        assert_eq!(raw.ignored_rows, 2 + 101);
        assert_eq!(raw.mag.len(), 101);
        assert!(raw.mag.is_sorted_by_key(|r| r.0));
        assert_eq!(raw.header.start_time_ms, Some(1_000_000));
        assert_eq!(raw.header.end_time_ms, Some(1_002_100));
        assert_eq!(raw.header.site_id.as_deref(), Some("siteX"));
    }

    #[test]
    fn header_site_is_used_outside_a_site_floor_layout() {
        let ds = parse_str(&fixture(), Path::new("loose.txt"), &ReadOptions::default()).unwrap();
        assert_eq!(ds.traces[0].meta.building, "siteX");
        assert_eq!(ds.traces[0].meta.floor.as_deref(), Some("F2"));
    }

    #[test]
    fn rotation_vector_w_is_reconstructed_device_to_world() {
        let ds = parse_replacing(
            "TYPE_ROTATION_VECTOR\t0.0\t0.0\t0.0",
            "TYPE_ROTATION_VECTOR\t0.0\t0.0\t0.5",
        );
        let q = ds.traces[0].world_from_device.as_ref().unwrap()[3];
        // rotation about z by 2 asin(0.5) = 60 degrees
        assert_relative_eq!(q.angle(), std::f64::consts::FRAC_PI_3, epsilon = 1e-9);
        let x_world = q * Vector3::x();
        assert_relative_eq!(
            x_world.y,
            (std::f64::consts::FRAC_PI_3).sin(),
            epsilon = 1e-9
        );
    }

    #[test]
    fn repeated_timestamps_are_dropped_and_counted() {
        let ds = parse_replacing(
            "1000030\tTYPE_MAGNETIC_FIELD",
            "1000030\tTYPE_MAGNETIC_FIELD\t1\t2\t3\t3\n1000030\tTYPE_MAGNETIC_FIELD",
        );
        assert_eq!(
            ds.report.repairs.get("non_increasing_timestamps_dropped"),
            Some(&1)
        );
    }

    #[test]
    fn bad_number_names_file_and_line() {
        let s = fixture().replacen("TYPE_MAGNETIC_FIELD\t0", "TYPE_MAGNETIC_FIELD\tx0", 1);
        let err = err_containing(parse(&s), &["column 3"]);
        assert!(
            err.starts_with("/data/siteA/F2/path_data_files/abc.txt:"),
            "{err}"
        );
    }

    #[test]
    fn short_row_and_missing_tab_are_errors_with_line() {
        let s = format!("{FIXTURE}1000100\tTYPE_GYROSCOPE\t0.1\n");
        let err = parse(&s).unwrap_err();
        assert!(matches!(err, Error::Parse { line: 7, .. }), "{err}");
        let s = format!("{FIXTURE}garbage\n");
        let err = parse(&s).unwrap_err();
        assert!(matches!(err, Error::Parse { line: 7, .. }), "{err}");
    }

    #[test]
    fn out_of_range_values_name_file_and_line() {
        let text = fixture().replacen("\t-30.0\t", "\t-3e9\t", 1);
        err_containing(
            parse(&text),
            &["abc.txt:", "magnetometer value of at most 1e5"],
        );
        let text = fixture().replacen("TYPE_ROTATION_VECTOR\t0.0", "TYPE_ROTATION_VECTOR\t7.5", 1);
        err_containing(parse(&text), &["rotation-vector component of at most 2"]);
    }

    #[test]
    fn missing_magnetometer_is_a_data_error() {
        let s = fixture_without(|l| l.contains("TYPE_MAGNETIC_FIELD"));
        err_containing(parse(&s), &["TYPE_MAGNETIC_FIELD"]);
    }

    #[test]
    fn a_gap_splits_the_trace_into_segments() {
        let s = fixture_without(|l| {
            let t: i64 = l
                .split('\t')
                .next()
                .and_then(|x| x.parse().ok())
                .unwrap_or(0);
            (1_000_500..1_000_900).contains(&t) && !l.contains("WAYPOINT")
        });
        let ds = parse(&s).unwrap();
        assert_eq!(ds.traces.len(), 2);
        assert_eq!(ds.traces[1].meta.trial, "abc-s2");
        assert_eq!(ds.report.repairs.get("segments_split"), Some(&1));
    }

    #[test]
    fn crlf_files_parse_like_lf() {
        let lf = parse(&fixture()).unwrap();
        let crlf = parse_str(
            &fixture().replace('\n', "\r\n"),
            &path(),
            &ReadOptions::default(),
        )
        .unwrap();
        assert_eq!(lf.traces, crlf.traces);
    }

    #[test]
    fn fast_float_path_matches_std_parse() {
        for s in [
            "0",
            "-0.5",
            "14.083862",
            "-35.39734",
            "0.0023956299",
            "+3.25",
            "123456789.123456",
            "1e-5",
            "9007199254740993",
            "1.5E3",
        ] {
            assert_eq!(parse_f64(s.as_bytes()), s.parse::<f64>().ok(), "{s}");
        }
        for s in ["", "-", ".", "1.2.3", "inf", "NaN", "1,5"] {
            assert_eq!(parse_f64(s.as_bytes()), None, "{s}");
        }
    }

    #[test]
    fn reading_a_floor_folder_finds_its_traces() {
        let dir = tempfile::tempdir().unwrap();
        let pdf = dir.path().join("siteZ").join("B2").join("path_data_files");
        std::fs::create_dir_all(&pdf).unwrap();
        std::fs::write(pdf.join("t1.txt"), fixture()).unwrap();
        std::fs::write(pdf.join("t2.txt"), fixture()).unwrap();
        std::fs::write(
            dir.path().join("siteZ").join("B2").join("floor_info.json"),
            "{}",
        )
        .unwrap();
        let opts = ReadOptions::default();
        let floor = super::super::read(&dir.path().join("siteZ").join("B2"), &opts).unwrap();
        assert_eq!(floor.traces.len(), 2);
        assert_eq!(floor.traces[0].meta.building, "siteZ");
        let root = super::super::read(dir.path(), &opts).unwrap();
        assert_eq!(root.traces.len(), 2);
        assert_eq!(root.report.files, 2);
        let one = super::super::read(&pdf.join("t2.txt"), &opts).unwrap();
        assert_eq!(one.traces[0].meta.trial, "t2");
    }

    /// The shared ILC 2.0 floors (`/work/shared/data/ilc20`), or `None` (with a note) when absent.
    fn real_root() -> Option<PathBuf> {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/ilc20");
        if root.is_dir() {
            Some(root)
        } else {
            eprintln!(
                "note: {} is absent; skipping the real-data check",
                root.display()
            );
            None
        }
    }

    #[test]
    fn real_floors_reproduce_the_readme_table() {
        let Some(root) = real_root() else { return };
        // floor, traces, minutes (2 dp), metres (1 dp), median raw mag Hz (2 dp)
        let table = [
            ("site1/B1", 55, "40.61", "2760.7", "49.67"),
            ("site2/B1", 58, "32.48", "2230.9", "50.36"),
            ("site2/F6", 61, "37.79", "2643.8", "50.66"),
        ];
        for (floor, n, minutes, metres, hz) in table {
            let ds = super::super::read(&root.join(floor), &ReadOptions::default()).unwrap();
            let s = crate::io::summarize(&ds.traces);
            eprintln!(
                "{floor}: {} traces, {:.2} min, {:.1} m, {:.2} Hz, {} samples",
                s.traces, s.minutes, s.distance_m, s.rate_hz, s.samples
            );
            assert_eq!(s.traces, n, "{floor}");
            assert_eq!(format!("{:.2}", s.minutes), minutes, "{floor}");
            assert_eq!(format!("{:.1}", s.distance_m), metres, "{floor}");
            assert_eq!(format!("{:.2}", s.rate_hz), hz, "{floor}");
            assert_eq!(s.groups.len(), 1);
            let (site, fl) = floor.split_once('/').unwrap();
            assert_eq!(s.groups[0].building, site);
            assert_eq!(s.groups[0].floor.as_deref(), Some(fl));
            assert!(ds.report.warnings.is_empty(), "{:?}", ds.report.warnings);
            for t in &ds.traces {
                assert_eq!(t.meta.device.as_deref(), Some("OPPO PBCM10"));
                assert!(t.world_from_device.is_some() && t.gyro_rads.is_some());
                let m = t.mag_ut.iter().map(|v| v.norm()).sum::<f64>() / t.len() as f64;
                assert!((20.0..100.0).contains(&m), "{}: mean |M| {m}", t.meta.trial);
                // resampled duration stays inside the waypoint span, within the first-sample lag
                let span = t.meta.gt_span_s.unwrap();
                assert!(
                    t.duration_s() <= span && t.duration_s() > span - 0.2,
                    "{}",
                    t.meta.trial
                );
            }
        }
    }

    #[test]
    fn real_unfiltered_traces_read_despite_extra_row_types() {
        let Some(root) = real_root() else { return };
        let f = root.join("site1/B1/path_data_files/5ddb93099191710006b5763d.txt");
        let ds = read_file(&f, &ReadOptions::default()).unwrap();
        assert_eq!(ds.traces.len(), 1);
        assert!((ds.traces[0].meta.gt_span_s.unwrap() - 8.10).abs() < 0.01);
        // world-up from the rotation vector agrees with the accelerometer direction
        let t = &ds.traces[0];
        let mut cos = Vec::new();
        for (q, a) in t.world_from_device.as_ref().unwrap().iter().zip(&t.acc_ms2) {
            let up_device = q.inverse() * Vector3::z();
            cos.push(up_device.dot(&a.normalize()));
        }
        cos.sort_by(f64::total_cmp);
        assert!(
            cos[cos.len() / 2] > 0.95,
            "median cos {}",
            cos[cos.len() / 2]
        );
    }

    /// Single-core parse throughput on the real files (run with `--ignored --nocapture`).
    #[test]
    #[ignore]
    fn real_parse_throughput() {
        let Some(root) = real_root() else { return };
        let files: Vec<Vec<u8>> = walk_files(&root)
            .unwrap()
            .into_iter()
            .filter(|f| has_ext(f, "txt"))
            .map(|f| std::fs::read(f).unwrap())
            .collect();
        let bytes: usize = files.iter().map(Vec::len).sum();
        let p = Path::new("x.txt");
        for round in 0..3 {
            let t0 = std::time::Instant::now();
            let mut rows = 0;
            for b in &files {
                rows += parse_raw(b, p).unwrap().mag.len();
            }
            let dt = t0.elapsed().as_secs_f64();
            let t1 = std::time::Instant::now();
            let opts = ReadOptions::default();
            let mut n = 0;
            for b in &files {
                n += parse_bytes(b, p, &opts).unwrap().traces.len();
            }
            let dt_full = t1.elapsed().as_secs_f64();
            eprintln!(
                "round {round}: {:.1} MB in {:.3} s: parse_raw {:.0} MB/s ({rows} mag rows); parse+resample {:.0} MB/s ({n} traces)",
                bytes as f64 / 1e6,
                dt,
                bytes as f64 / 1e6 / dt,
                bytes as f64 / 1e6 / dt_full
            );
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..2000)) {
            let _ = parse_bytes(&bytes, Path::new("fuzz.txt"), &ReadOptions::default());
        }

        #[test]
        fn mutated_fixture_never_panics(cut in 0usize..20000, byte in proptest::num::u8::ANY) {
            let mut b = fixture().into_bytes();
            let i = cut % b.len();
            b[i] = byte;
            b.truncate(cut.max(i + 1));
            let _ = parse_bytes(&b, Path::new("fuzz.txt"), &ReadOptions::default());
        }
    }
}
