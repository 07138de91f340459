//! Bad-input corpus: every reader (CSV, MagPIE, ILC, trace cache) gets broken files made
//! here from valid fixtures. Each case expects EITHER a clear error (the message must
//! contain the listed fragments: file name, `file:line:` where there is a line, and what
//! was expected) OR a documented repair (the exact `ReadReport::repairs` map, the number of
//! warnings and traces). No case may panic: each runs under `catch_unwind`.
//!
//! The table is [`cases`]; a failing run lists every case that went wrong.
#![allow(clippy::unwrap_used)] // fixtures built here may panic; the code under test may not
use std::collections::BTreeMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use magcore::cache;
use magcore::io::{self, Format, ReadOptions};

#[path = "../../../tests/support/cases.rs"]
mod cases;
use cases::assert_no_failures;

/// What reading a case must give.
#[derive(Debug)]
enum Expect {
    /// An error whose message contains every fragment.
    Error(Vec<String>),
    /// Success with exactly these repairs, this many warnings and this many traces.
    Repaired {
        repairs: Vec<(&'static str, usize)>,
        warnings: usize,
        traces: usize,
    },
}

/// How a case is read.
#[derive(Debug, Clone, Copy)]
enum Via {
    /// `magcore::io::read` with this format.
    Read(Format),
    /// `magcore::cache::read_traces`.
    Cache,
}

/// One bad input: files to write (relative path, bytes), what to read and the outcome.
struct Case {
    name: &'static str,
    files: Vec<(String, Vec<u8>)>,
    /// Path read, relative to the temporary directory ("" = the directory itself).
    read: &'static str,
    via: Via,
    expect: Expect,
}

fn err(fragments: &[&str]) -> Expect {
    Expect::Error(fragments.iter().map(|s| s.to_string()).collect())
}

fn repaired(repairs: &[(&'static str, usize)], warnings: usize, traces: usize) -> Expect {
    Expect::Repaired {
        repairs: repairs.to_vec(),
        warnings,
        traces,
    }
}

// ---------------------------------------------------------------- text helpers

/// Lines of a text (without their `\n`).
fn lines(text: &str) -> Vec<String> {
    text.lines().map(str::to_string).collect()
}

fn join(lines: &[String]) -> String {
    let mut s = lines.join("\n");
    s.push('\n');
    s
}

/// Replaces 1-based line `n`.
fn set_line(text: &str, n: usize, new: &str) -> String {
    let mut l = lines(text);
    l[n - 1] = new.to_string();
    join(&l)
}

/// Inserts `new` as 1-based line `n` (the old line `n` moves down).
fn insert_line(text: &str, n: usize, new: &str) -> String {
    let mut l = lines(text);
    l.insert(n - 1, new.to_string());
    join(&l)
}

/// Replaces field `k` (0-based) of 1-based line `n`, fields split by `sep`.
fn set_field(text: &str, n: usize, sep: char, k: usize, new: &str) -> String {
    let l = lines(text);
    let mut f: Vec<&str> = l[n - 1].split(sep).collect();
    f[k] = new;
    set_line(text, n, &f.join(&sep.to_string()))
}

/// The first `n` lines, then `tail` without a newline (a file cut mid-row).
fn cut_after(text: &str, n: usize, tail: &str) -> String {
    let l = lines(text);
    let mut s = join(&l[..n]);
    s.push_str(tail);
    s
}

/// Inserts byte `b` into 1-based line `n` after its first `at` bytes.
fn insert_byte(text: &str, n: usize, at: usize, b: u8) -> Vec<u8> {
    let l = lines(text);
    let mut out = Vec::new();
    for (i, line) in l.iter().enumerate() {
        if i + 1 == n {
            out.extend_from_slice(&line.as_bytes()[..at]);
            out.push(b);
            out.extend_from_slice(&line.as_bytes()[at..]);
        } else {
            out.extend_from_slice(line.as_bytes());
        }
        out.push(b'\n');
    }
    out
}

/// Deterministic binary garbage (xorshift64*).
fn garbage(n: usize, seed: u64) -> Vec<u8> {
    let mut x = seed | 1;
    (0..n)
        .map(|_| {
            x ^= x >> 12;
            x ^= x << 25;
            x ^= x >> 27;
            (x.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 56) as u8
        })
        .collect()
}

// ---------------------------------------------------------------- CSV fixture

const CSV: &str = "walk.csv";

/// 3 s at 50 Hz: header on line 1, the row at time k / 50 on line k + 2.
fn csv_text() -> String {
    let mut s = String::from("t,mx,my,mz,ax,ay,az,gx,gy,gz,x,y\n");
    for k in 0..150 {
        let t = k as f64 / 50.0;
        s.push_str(&format!(
            "{t:.2},{:.3},-33.9,-28.7,0.31,9.62,1.72,0.012,-0.087,0.204,{:.3},-4.2\n",
            21.4 + t,
            12.5 + t
        ));
    }
    s
}

fn csv_case(name: &'static str, text: impl Into<Vec<u8>>, expect: Expect) -> Case {
    Case {
        name,
        files: vec![(CSV.into(), text.into())],
        read: CSV,
        via: Via::Read(Format::Csv),
        expect,
    }
}

/// Keeps only the named CSV columns.
fn csv_drop_columns(text: &str, drop: &[&str]) -> String {
    let l = lines(text);
    let header: Vec<&str> = l[0].split(',').collect();
    let keep: Vec<usize> = (0..header.len())
        .filter(|&i| !drop.contains(&header[i]))
        .collect();
    let out: Vec<String> = l
        .iter()
        .map(|line| {
            let f: Vec<&str> = line.split(',').collect();
            keep.iter().map(|&i| f[i]).collect::<Vec<_>>().join(",")
        })
        .collect();
    join(&out)
}

/// Scales the CSV columns `cols` (0-based) by `f`.
fn csv_scale(text: &str, cols: &[usize], f: f64) -> String {
    let l = lines(text);
    let mut out = vec![l[0].clone()];
    for line in &l[1..] {
        let mut v: Vec<String> = line.split(',').map(str::to_string).collect();
        for &c in cols {
            v[c] = format!("{:e}", v[c].parse::<f64>().unwrap() * f);
        }
        out.push(v.join(","));
    }
    join(&out)
}

fn csv_cases() -> Vec<Case> {
    let ok = csv_text();
    let no_gap: Vec<String> = lines(&ok)
        .into_iter()
        .enumerate()
        .filter(|(i, _)| !(52..102).contains(i)) // rows 1.00 s .. 1.98 s
        .map(|(_, l)| l)
        .collect();
    // the same gap with two rows 10 ms apart left inside it (1.50 s and 1.52 s moved to 1.51 s):
    // a segment shorter than two samples at 50 Hz
    let short_island: Vec<String> = lines(&ok)
        .into_iter()
        .enumerate()
        .filter(|(i, _)| !(52..102).contains(i) || (76..78).contains(i))
        .map(|(i, l)| {
            if i == 77 {
                l.replacen("1.52", "1.51", 1)
            } else {
                l
            }
        })
        .collect();
    vec![
        csv_case("csv_empty_file", "", err(&[CSV, "no header line t,mx"])),
        csv_case(
            "csv_header_only",
            "t,mx,my,mz,ax,ay,az,x,y\n",
            err(&[CSV, "needs at least 2 data rows, found 0"]),
        ),
        csv_case(
            "csv_one_row",
            cut_after(&ok, 2, ""),
            err(&[CSV, "needs at least 2 data rows, found 1"]),
        ),
        csv_case(
            "csv_row_cut_mid_number",
            cut_after(&ok, 11, "0.20,21.6,-3"),
            err(&["walk.csv:12:", "12 comma-separated numbers"]),
        ),
        csv_case(
            "csv_nan",
            set_field(&ok, 6, ',', 1, "NaN"),
            err(&["walk.csv:6:", "a number in column 2 (mx)", "\"NaN\""]),
        ),
        csv_case(
            "csv_infinity",
            set_field(&ok, 7, ',', 6, "inf"),
            err(&["walk.csv:7:", "a number in column 7 (az)", "\"inf\""]),
        ),
        csv_case(
            "csv_overflowing_number",
            set_field(&ok, 8, ',', 10, "1e400"),
            err(&["walk.csv:8:", "a number in column 11 (x)"]),
        ),
        csv_case(
            "csv_absurd_magnetometer",
            set_field(&ok, 9, ',', 2, "-1e300"),
            err(&["walk.csv:9:", "column 3 (my)", "at most 1e5"]),
        ),
        csv_case(
            "csv_absurd_position",
            set_field(&ok, 9, ',', 11, "4e15"),
            err(&["walk.csv:9:", "column 12 (y)", "at most 1e7"]),
        ),
        csv_case(
            "csv_absurd_time",
            set_field(&ok, 5, ',', 0, "1e300"),
            err(&["walk.csv:5:", "column 1 (t)", "at most 1e12"]),
        ),
        csv_case(
            "csv_time_going_back",
            insert_line(
                &ok,
                20,
                "0.05,21.4,-33.9,-28.7,0.31,9.62,1.72,0.012,-0.087,0.204,12.5,-4.2",
            ),
            repaired(&[("non_increasing_timestamps_dropped", 1)], 1, 1),
        ),
        csv_case(
            "csv_duplicate_timestamp",
            insert_line(&ok, 30, &lines(&ok)[29]),
            repaired(&[("non_increasing_timestamps_dropped", 1)], 1, 1),
        ),
        csv_case(
            "csv_gap_splits_the_trace",
            join(&no_gap),
            repaired(&[("segments_split", 1)], 1, 2),
        ),
        csv_case(
            "csv_short_segment_between_gaps_is_dropped",
            join(&short_island),
            repaired(
                &[("segments_split", 1), ("short_segments_dropped", 1)],
                2,
                2,
            ),
        ),
        csv_case(
            "csv_no_accelerometer",
            csv_drop_columns(&ok, &["ax", "ay", "az"]),
            err(&["walk.csv:1:", "a header with column ax"]),
        ),
        // A recording without ground truth reads (for localization), without positions.
        csv_case(
            "csv_no_ground_truth",
            csv_drop_columns(&ok, &["x", "y"]),
            repaired(&[], 0, 1),
        ),
        csv_case(
            "csv_x_without_y",
            csv_drop_columns(&ok, &["y"]),
            err(&["walk.csv:1:", "both of x,y or neither"]),
        ),
        csv_case(
            "csv_two_of_three_gyro_columns",
            csv_drop_columns(&ok, &["gz"]),
            err(&["walk.csv:1:", "all of gx,gy,gz or none"]),
        ),
        csv_case(
            "csv_semicolon_separated",
            ok.replace(',', ";"),
            err(&["walk.csv:1:", "column 1 is unknown"]),
        ),
        csv_case(
            "csv_mixed_separators",
            set_line(&ok, 8, &lines(&ok)[7].replace(',', ";")),
            err(&["walk.csv:8:", "a number in column 1 (t)"]),
        ),
        csv_case(
            "csv_header_again_mid_file",
            insert_line(&ok, 40, "t,mx,my,mz,ax,ay,az,gx,gy,gz,x,y"),
            err(&["walk.csv:40:", "a number in column 1 (t)", "\"t\""]),
        ),
        csv_case(
            "csv_unknown_column",
            ok.replacen("gz,x,y", "gz,x,y,speed", 1),
            err(&["walk.csv:1:", "column 13 is unknown"]),
        ),
        csv_case(
            "csv_accelerometer_in_g",
            csv_scale(&ok, &[4, 5, 6], 1.0 / 9.81),
            err(&[CSV, "median |a| = 0.997", "m/s²"]),
        ),
        csv_case(
            "csv_magnetometer_in_tesla",
            csv_scale(&ok, &[1, 2, 3], 1e-6),
            err(&[CSV, "median |m|", "µT"]),
        ),
        csv_case(
            "csv_byte_order_mark",
            format!("\u{feff}{ok}"),
            repaired(&[("byte_order_marks_skipped", 1)], 1, 1),
        ),
        csv_case(
            "csv_non_utf8_byte",
            insert_byte(&ok, 7, 3, 0xff),
            err(&["walk.csv:7:", "UTF-8"]),
        ),
        csv_case(
            "csv_binary_garbage",
            garbage(4096, 7),
            err(&["walk.csv:", "UTF-8"]),
        ),
    ]
}

// ---------------------------------------------------------------- MagPIE fixture

const TRIAL_DIR: &str = "csl/handheld/walk";
const T0: f64 = 1_496_345_678.0;

/// A 10 s MagPIE trial in µT, m/s², rad/s, m, s: accel/gyro/mag at 100 Hz (row k on line
/// k + 1, accel/gyro 1 ms after mag), GT at 30 Hz walking 1 m/s along x.
fn magpie_texts() -> [String; 4] {
    let (mut acc, mut gyro, mut mag, mut gt) =
        (String::new(), String::new(), String::new(), String::new());
    for k in 0..1000 {
        let t = k as f64 * 0.01;
        acc.push_str(&format!("{:.3} 0.31 9.62 1.72\n", T0 + t + 0.001));
        gyro.push_str(&format!("{:.3} 0.012 -0.087 0.204\n", T0 + t + 0.001));
        mag.push_str(&format!("{:.3} {:.3} -33.9 -28.7\n", T0 + t, 21.4 + t));
    }
    for k in 0..300 {
        let t = k as f64 / 30.0;
        gt.push_str(&format!(
            "{:.4} {:.4} -4.2 0.01 0.0123 -0.0071 0.7061 0.7080\n",
            T0 + t,
            12.5 + t
        ));
    }
    [acc, gyro, mag, gt]
}

const STREAMS: [&str; 4] = ["accel", "gyro", "mag", "gt"];

fn trial_files(n: u32, texts: [Vec<u8>; 4], skip: Option<&str>) -> Vec<(String, Vec<u8>)> {
    STREAMS
        .into_iter()
        .zip(texts)
        .filter(|(s, _)| Some(*s) != skip)
        .map(|(s, t)| (format!("{TRIAL_DIR}/Output_{s}{n}.txt"), t))
        .collect()
}

fn bytes4(t: [String; 4]) -> [Vec<u8>; 4] {
    t.map(String::into_bytes)
}

/// A MagPIE case: stream `i` of the fixture trial replaced by `edit(text)`.
fn magpie_case(
    name: &'static str,
    i: usize,
    edit: impl FnOnce(&str) -> Vec<u8>,
    expect: Expect,
) -> Case {
    let mut t = bytes4(magpie_texts());
    let text = String::from_utf8(std::mem::take(&mut t[i])).unwrap();
    t[i] = edit(&text);
    Case {
        name,
        files: trial_files(3, t, None),
        read: "",
        via: Via::Read(Format::Magpie),
        expect,
    }
}

/// Applies `f` to every line of a text.
fn map_lines(text: &str, f: impl Fn(usize, &str) -> String) -> Vec<u8> {
    let l: Vec<String> = lines(text)
        .iter()
        .enumerate()
        .map(|(i, s)| f(i, s))
        .collect();
    join(&l).into_bytes()
}

/// Multiplies the value columns (not the time) of every line by `f`.
fn scale_values(text: &str, f: f64) -> Vec<u8> {
    map_lines(text, |_, l| {
        let v: Vec<String> = l
            .split(' ')
            .enumerate()
            .map(|(c, x)| {
                if c == 0 {
                    x.to_string()
                } else {
                    format!("{:e}", x.parse::<f64>().unwrap() * f)
                }
            })
            .collect();
        v.join(" ")
    })
}

fn magpie_cases() -> Vec<Case> {
    let b = |s: String| s.into_bytes();
    vec![
        Case {
            name: "magpie_trial_missing_its_gt_file",
            files: trial_files(3, bytes4(magpie_texts()), Some("gt")),
            read: "",
            via: Via::Read(Format::Magpie),
            expect: err(&[
                "no complete MagPIE trial",
                "trial 3",
                "lacks Output_{gt}3.txt",
            ]),
        },
        Case {
            name: "magpie_second_trial_missing_accel",
            files: [
                trial_files(3, bytes4(magpie_texts()), None),
                trial_files(4, bytes4(magpie_texts()), Some("accel")),
            ]
            .concat(),
            read: "",
            via: Via::Read(Format::Magpie),
            expect: repaired(&[("incomplete_trials", 1)], 1, 1),
        },
        Case {
            name: "magpie_trial_labels_not_json",
            files: [
                trial_files(3, bytes4(magpie_texts()), None),
                vec![(
                    format!("{TRIAL_DIR}/magloc-trials.json"),
                    b"[\n{\"n\": 3, \"trial\": \"p00-fwd-t0\",}\n]".to_vec(),
                )],
            ]
            .concat(),
            read: "",
            via: Via::Read(Format::Magpie),
            expect: err(&["magloc-trials.json", "line 2", "expected a JSON array"]),
        },
        Case {
            name: "magpie_trial_labels_for_absent_trials_are_unused",
            files: [
                trial_files(3, bytes4(magpie_texts()), None),
                vec![(
                    format!("{TRIAL_DIR}/magloc-trials.json"),
                    b"[{\"n\": 7, \"trial\": \"p00-fwd-t0\"}]".to_vec(),
                )],
            ]
            .concat(),
            read: "",
            via: Via::Read(Format::Magpie),
            expect: repaired(&[], 0, 1),
        },
        Case {
            name: "magpie_empty_folder",
            files: vec![("csl/notes.md".into(), b"nothing here".to_vec())],
            read: "",
            via: Via::Read(Format::Auto),
            expect: err(&["no readable data found", "magpie", "ilc", "csv"]),
        },
        Case {
            name: "magpie_one_stream_file_given",
            files: trial_files(3, bytes4(magpie_texts()), None),
            read: "csl/handheld/walk/Output_mag3.txt",
            via: Via::Read(Format::Auto),
            expect: err(&["Output_mag3.txt", "one MagPIE stream file", "directory"]),
        },
        magpie_case(
            "magpie_empty_mag_file",
            2,
            |_| Vec::new(),
            err(&["Output_mag3.txt", "needs at least 2 data rows, found 0"]),
        ),
        magpie_case(
            "magpie_row_cut_mid_number",
            0,
            |t| b(cut_after(t, 500, "1496345683.001 0.31 9.")),
            err(&["Output_accel3.txt:501:", "4 columns: t x y z"]),
        ),
        magpie_case(
            "magpie_truncated_gt_row",
            3,
            |t| b(cut_after(t, 150, "1496345683.0000 17.5000 -4.2 0.01")),
            err(&["Output_gt3.txt:151:", "8 columns: t x y z qx qy qz qw"]),
        ),
        magpie_case(
            "magpie_nan",
            0,
            |t| b(set_field(t, 200, ' ', 2, "nan")),
            err(&["Output_accel3.txt:200:", "numbers separated by"]),
        ),
        magpie_case(
            "magpie_infinity",
            2,
            |t| b(set_field(t, 300, ' ', 1, "inf")),
            err(&["Output_mag3.txt:300:", "numbers separated by"]),
        ),
        magpie_case(
            "magpie_absurd_magnetometer",
            2,
            |t| b(set_field(t, 300, ' ', 1, "1e300")),
            err(&["Output_mag3.txt:300:", "at most 1e8"]),
        ),
        magpie_case(
            "magpie_absurd_timestamp",
            0,
            |t| b(set_field(t, 300, ' ', 0, "1e300")),
            err(&["Output_accel3.txt:300:", "a timestamp of at most 1e19"]),
        ),
        magpie_case(
            "magpie_time_going_back",
            0,
            |t| b(format!("{t}1496345683.000 0.31 9.62 1.72\n")),
            repaired(&[("non_increasing_timestamps_dropped", 1)], 1, 1),
        ),
        magpie_case(
            "magpie_repeated_timestamp_other_values",
            1,
            |t| b(insert_line(t, 51, "1496345678.491 0.5 0.5 0.5")),
            repaired(&[("non_increasing_timestamps_dropped", 1)], 1, 1),
        ),
        magpie_case(
            "magpie_duplicated_rows",
            1,
            |t| {
                let l = lines(t);
                let dup: Vec<String> = l[..100]
                    .iter()
                    .chain(&l[90..100])
                    .chain(&l[100..])
                    .cloned()
                    .collect();
                b(join(&dup))
            },
            // rows 91..100 repeated after row 100: rows 91..99 go back in time, the repeat
            // of row 100 is an exact duplicate of the row before it
            repaired(
                &[
                    ("duplicate_rows_dropped", 1),
                    ("non_increasing_timestamps_dropped", 9),
                ],
                2,
                1,
            ),
        ),
        magpie_case(
            "magpie_each_row_twice",
            1,
            |t| map_lines(t, |_, l| format!("{l}\n{l}")),
            repaired(&[("duplicate_rows_dropped", 1000)], 1, 1),
        ),
        magpie_case(
            "magpie_gap_splits_the_trial",
            2,
            |t| {
                let l: Vec<String> = lines(t)
                    .into_iter()
                    .enumerate()
                    .filter(|(i, _)| !(400..500).contains(i))
                    .map(|(_, l)| l)
                    .collect();
                b(join(&l))
            },
            repaired(&[("segments_split", 1)], 1, 2),
        ),
        magpie_case(
            "magpie_accelerometer_in_cm_s2",
            0,
            |t| scale_values(t, 100.0),
            err(&["Output_accel3.txt", "median |a| = 9", "neither m/s2"]),
        ),
        magpie_case(
            "magpie_magnetometer_unit_unknown",
            2,
            |t| scale_values(t, 0.1), // 5 "units": between G and µT
            err(&["Output_mag3.txt", "median |m| =", "fits no unit"]),
        ),
        magpie_case(
            "magpie_time_step_fits_no_unit",
            2,
            // a step of 0.6 is too long for seconds and too short for milliseconds
            |t| {
                map_lines(t, |i, l| {
                    format!("{:.1} {}", i as f64 * 0.6, l.split_once(' ').unwrap().1)
                })
            },
            err(&["Output_mag3.txt", "median time step", "fits no unit"]),
        ),
        magpie_case(
            "magpie_positions_in_cm",
            3,
            |t| {
                map_lines(t, |_, l| {
                    let v: Vec<String> = l
                        .split(' ')
                        .enumerate()
                        .map(|(c, x)| {
                            let f: f64 = x.parse().unwrap();
                            if (1..=3).contains(&c) {
                                format!("{}", f * 100.0)
                            } else {
                                x.into()
                            }
                        })
                        .collect();
                    v.join(" ")
                })
            },
            repaired(&[("positions_cm_converted", 1)], 1, 1),
        ),
        magpie_case(
            "magpie_header_line",
            0,
            |t| b(format!("time ax ay az\n{t}")),
            repaired(&[("header_lines_skipped", 1)], 1, 1),
        ),
        magpie_case(
            "magpie_text_mid_file",
            2,
            |t| b(insert_line(t, 500, "end of part 1")),
            err(&[
                "Output_mag3.txt:500:",
                "numbers separated by spaces, tabs, commas or semicolons",
                "end of part 1",
            ]),
        ),
        magpie_case(
            "magpie_byte_order_mark",
            0,
            // the first row, glued to the mark, is not numeric: skipped as a header
            |t| b(format!("\u{feff}{t}")),
            repaired(&[("header_lines_skipped", 1)], 1, 1),
        ),
        magpie_case(
            "magpie_line_of_separators_only",
            0,
            |t| b(set_line(t, 10, ",,;;\t,")),
            err(&["Output_accel3.txt:10:", "4 columns: t x y z"]),
        ),
        magpie_case(
            "magpie_mixed_separators",
            0,
            |t| {
                map_lines(t, |i, l| {
                    let sep = [" ", ",", "\t", " ; "][i % 4];
                    l.replace(' ', sep)
                })
            },
            repaired(&[], 0, 1), // documented: lines split on [\s,;]+
        ),
        magpie_case(
            "magpie_extra_columns",
            1,
            |t| map_lines(t, |_, l| format!("{l} 7 8")),
            repaired(&[("extra_column_rows", 1000)], 1, 1),
        ),
        magpie_case(
            "magpie_gt_with_seven_columns",
            3,
            |t| map_lines(t, |_, l| l.rsplit_once(' ').unwrap().0.to_string()),
            err(&["Output_gt3.txt:1:", "8 columns: t x y z qx qy qz qw"]),
        ),
        magpie_case(
            "magpie_non_utf8_byte",
            2,
            |t| insert_byte(t, 50, 5, 0xff),
            err(&["Output_mag3.txt:50:", "numbers separated by"]),
        ),
        magpie_case(
            "magpie_binary_garbage",
            0,
            |_| garbage(4096, 11),
            err(&["Output_accel3.txt"]),
        ),
        magpie_case(
            "magpie_streams_do_not_overlap",
            3,
            |t| map_lines(t, |_, l| l.replacen("14963456", "14963466", 1)),
            repaired(
                &[
                    ("trials_with_short_gt", 1),
                    ("trials_with_start_offset", 1),
                    ("trials_without_overlap", 1),
                ],
                3,
                0,
            ),
        ),
    ]
}

// ---------------------------------------------------------------- ILC fixture

const ILC: &str = "site1/F1/path_data_files/trace1.txt";
const ILC_NAME: &str = "trace1.txt";

/// A 4 s ILC trace: three header lines, waypoints at 0..4 s (one per second), then for
/// each 20 ms step k (from 10 ms) the rows accel (line 5 + 4k), mag, gyro, rotation vector
/// (line 8 + 4k); waypoints at 1..4 s come after the sensor rows.
fn ilc_text() -> String {
    let mut s = String::from(
        "#\tstartTime:1000000\n#\tSiteID:siteX\tFloorName:F1\n#\tBrand:ACME\tModel:P1\n",
    );
    s.push_str("1000000\tTYPE_WAYPOINT\t0.0\t0.0\n");
    for k in 0..200 {
        let t = 1_000_010 + k * 20;
        let x = 20.0 + k as f64 * 0.05;
        s.push_str(&format!("{t}\tTYPE_ACCELEROMETER\t0.1\t0.2\t9.8\t3\n"));
        s.push_str(&format!(
            "{t}\tTYPE_MAGNETIC_FIELD\t{x:.2}\t-30.0\t-40.0\t3\n"
        ));
        s.push_str(&format!("{t}\tTYPE_GYROSCOPE\t0.0\t0.0\t0.01\t3\n"));
        s.push_str(&format!("{t}\tTYPE_ROTATION_VECTOR\t0.0\t0.0\t0.1\t3\n"));
    }
    for k in 1..=4 {
        s.push_str(&format!(
            "{}\tTYPE_WAYPOINT\t{k}.0\t{}.0\n",
            1_000_000 + k * 1000,
            2 * k
        ));
    }
    s
}

/// Line of the accel (0), mag (1), gyro (2) or rotation-vector (3) row of step k.
fn ilc_line(k: usize, stream: usize) -> usize {
    5 + 4 * k + stream
}

fn ilc_case(name: &'static str, bytes: impl Into<Vec<u8>>, expect: Expect) -> Case {
    Case {
        name,
        files: vec![(ILC.into(), bytes.into())],
        read: ILC,
        via: Via::Read(Format::Ilc),
        expect,
    }
}

fn ilc_without(text: &str, ty: &str) -> String {
    let l: Vec<String> = lines(text)
        .into_iter()
        .filter(|l| !l.contains(ty))
        .collect();
    join(&l)
}

fn ilc_cases() -> Vec<Case> {
    let ok = ilc_text();
    let at = |k, s| format!("{ILC_NAME}:{}:", ilc_line(k, s));
    let gap: Vec<String> = lines(&ok)
        .into_iter()
        .enumerate()
        .filter(|(i, _)| !(ilc_line(75, 0) - 1..ilc_line(125, 0) - 1).contains(i))
        .map(|(_, l)| l)
        .collect();
    vec![
        ilc_case(
            "ilc_empty_file",
            "",
            err(&[ILC_NAME, "needs 2 TYPE_WAYPOINT rows, found 0"]),
        ),
        Case {
            name: "ilc_empty_file_auto_detected",
            files: vec![(ILC.into(), Vec::new())],
            read: ILC,
            via: Via::Read(Format::Auto),
            expect: err(&[ILC_NAME, "not a recognized file", "ilc"]),
        },
        ilc_case(
            "ilc_row_cut_mid_number",
            cut_after(
                &ok,
                ilc_line(50, 1) - 1,
                "1001010\tTYPE_MAGNETIC_FIELD\t22.50\t-3",
            ),
            err(&[&at(50, 1), "3 values (x, y, z)"]),
        ),
        ilc_case(
            "ilc_nan",
            set_field(&ok, ilc_line(10, 0), '\t', 3, "NaN"),
            err(&[&at(10, 0), "a number in column 4"]),
        ),
        ilc_case(
            "ilc_infinity",
            set_field(&ok, ilc_line(11, 1), '\t', 4, "-inf"),
            err(&[&at(11, 1), "a number in column 5"]),
        ),
        ilc_case(
            "ilc_absurd_magnetometer",
            set_field(&ok, ilc_line(12, 1), '\t', 2, "1e300"),
            err(&[&at(12, 1), "at most 1e5"]),
        ),
        ilc_case(
            "ilc_absurd_waypoint",
            set_field(&ok, 4, '\t', 3, "-3e200"),
            err(&[&format!("{ILC_NAME}:4:"), "at most 1e7"]),
        ),
        ilc_case(
            "ilc_rotation_vector_not_a_unit_quaternion_part",
            set_field(&ok, ilc_line(13, 3), '\t', 2, "1e200"),
            err(&[&at(13, 3), "at most 2"]),
        ),
        ilc_case(
            "ilc_timestamp_overflows_i64",
            set_field(&ok, ilc_line(14, 0), '\t', 0, "99999999999999999999999"),
            err(&[&at(14, 0), "an integer timestamp in ms"]),
        ),
        ilc_case(
            "ilc_timestamps_in_seconds",
            set_field(&ok, ilc_line(15, 2), '\t', 0, "1000.31"),
            err(&[&at(15, 2), "an integer timestamp in ms"]),
        ),
        ilc_case(
            "ilc_repeated_timestamps",
            {
                let mut l = lines(&ok);
                for k in 20..25 {
                    let row = l[ilc_line(k, 1) - 1].clone();
                    l.push(row.replace("\t3", "\t2"));
                }
                join(&l)
            },
            repaired(&[("non_increasing_timestamps_dropped", 5)], 1, 1),
        ),
        ilc_case(
            "ilc_rows_out_of_order",
            {
                let mut l = lines(&ok);
                l.swap(ilc_line(30, 0) - 1, ilc_line(60, 0) - 1);
                join(&l)
            },
            repaired(&[], 0, 1), // documented: each stream is stable-sorted on its own
        ),
        ilc_case(
            "ilc_gap_splits_the_trace",
            join(&gap),
            repaired(&[("segments_split", 1)], 1, 2),
        ),
        ilc_case(
            "ilc_no_accelerometer",
            ilc_without(&ok, "TYPE_ACCELEROMETER"),
            err(&[ILC_NAME, "no TYPE_ACCELEROMETER rows"]),
        ),
        ilc_case(
            "ilc_no_magnetometer",
            ilc_without(&ok, "TYPE_MAGNETIC_FIELD"),
            err(&[ILC_NAME, "no TYPE_MAGNETIC_FIELD rows"]),
        ),
        ilc_case(
            "ilc_no_ground_truth",
            ilc_without(&ok, "TYPE_WAYPOINT"),
            err(&[ILC_NAME, "needs 2 TYPE_WAYPOINT rows, found 0"]),
        ),
        ilc_case(
            "ilc_spaces_instead_of_tabs",
            {
                let l: Vec<String> = lines(&ok)
                    .into_iter()
                    .map(|l| {
                        if l.starts_with('#') {
                            l
                        } else {
                            l.replace('\t', " ")
                        }
                    })
                    .collect();
                join(&l)
            },
            err(&[&format!("{ILC_NAME}:4:"), "timestamp<TAB>TYPE<TAB>values"]),
        ),
        ilc_case(
            "ilc_mixed_separators",
            {
                let l = lines(&ok)[ilc_line(40, 0) - 1].clone();
                let (head, vals) = l.split_once("TYPE_ACCELEROMETER\t").unwrap();
                let row = format!("{head}TYPE_ACCELEROMETER\t{}", vals.replace('\t', ","));
                set_line(&ok, ilc_line(40, 0), &row)
            },
            err(&[&at(40, 0), "a number in column 3"]),
        ),
        ilc_case(
            "ilc_non_utf8_byte",
            insert_byte(&ok, ilc_line(41, 2), 24, 0xfe),
            err(&[&at(41, 2), "a number in column"]),
        ),
        ilc_case("ilc_binary_garbage", garbage(4096, 3), err(&[ILC_NAME])),
        Case {
            name: "ilc_binary_garbage_auto_detected",
            files: vec![(ILC.into(), garbage(4096, 5))],
            read: ILC,
            via: Via::Read(Format::Auto),
            expect: err(&[ILC_NAME, "not a recognized file"]),
        },
    ]
}

// ---------------------------------------------------------------- cache fixture

const CACHE: &str = "traces.mtc";

fn cache_bytes() -> Vec<u8> {
    let ds = io::csv::parse_str(&csv_text(), Path::new(CSV), &ReadOptions::default()).unwrap();
    cache::to_bytes(&ds.traces).unwrap()
}

/// Header length and the JSON header of a cache.
fn cache_header(b: &[u8]) -> (usize, serde_json::Value) {
    let hl = u64::from_le_bytes(b[8..16].try_into().unwrap()) as usize;
    (hl, serde_json::from_slice(&b[16..16 + hl]).unwrap())
}

/// The cache with its JSON header replaced.
fn cache_with_header(b: &[u8], h: &serde_json::Value) -> Vec<u8> {
    let (hl, _) = cache_header(b);
    let json = serde_json::to_vec(h).unwrap();
    [
        &b[..8],
        &(json.len() as u64).to_le_bytes(),
        &json,
        &b[16 + hl..],
    ]
    .concat()
}

/// The cache with the f32 (or f64) at byte `offset` of the arrays set to NaN.
fn cache_nan_at(b: &[u8], offset: usize, f64_wide: bool) -> Vec<u8> {
    let (hl, _) = cache_header(b);
    let mut out = b.to_vec();
    let at = 16 + hl + offset;
    if f64_wide {
        out[at..at + 8].copy_from_slice(&f64::NAN.to_le_bytes());
    } else {
        out[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    }
    out
}

fn cache_case(name: &'static str, bytes: Vec<u8>, expect: Expect) -> Case {
    Case {
        name,
        files: vec![(CACHE.into(), bytes)],
        read: CACHE,
        via: Via::Cache,
        expect,
    }
}

fn cache_cases() -> Vec<Case> {
    let ok = cache_bytes();
    let (_, header) = cache_header(&ok);
    let n = header["traces"][0]["n"].as_u64().unwrap() as usize;
    let mut v2 = header.clone();
    v2["version"] = 2.into();
    let mut huge = header.clone();
    huge["traces"][0]["n"] = (u64::MAX / 4).into();
    let mut unknown = header.clone();
    unknown["compression"] = "zstd".into();
    vec![
        cache_case(
            "cache_empty_file",
            Vec::new(),
            err(&[CACHE, "cache truncated at byte 0"]),
        ),
        cache_case(
            "cache_truncated_in_half",
            ok[..ok.len() / 2].to_vec(),
            err(&[CACHE, "cache truncated at byte"]),
        ),
        cache_case(
            "cache_last_byte_missing",
            ok[..ok.len() - 1].to_vec(),
            err(&[CACHE, "cache truncated at byte"]),
        ),
        cache_case(
            "cache_foreign_png_file",
            [b"\x89PNG\r\n\x1a\n".as_slice(), &garbage(200, 9)].concat(),
            err(&[CACHE, "not a magloc trace cache (bad magic bytes)"]),
        ),
        cache_case(
            "cache_text_file",
            csv_text().into_bytes(),
            err(&[CACHE, "bad magic bytes"]),
        ),
        cache_case(
            "cache_header_not_json",
            [b"MAGTRC01".as_slice(), &10u64.to_le_bytes(), b"not json!!"].concat(),
            err(&[CACHE, "cache header does not parse"]),
        ),
        cache_case(
            "cache_header_length_huge",
            [b"MAGTRC01".as_slice(), &u64::MAX.to_le_bytes(), b"{}"].concat(),
            err(&[CACHE, "cache truncated at byte 16"]),
        ),
        cache_case(
            "cache_header_unknown_key",
            cache_with_header(&ok, &unknown),
            err(&[CACHE, "cache header does not parse", "compression"]),
        ),
        cache_case(
            "cache_format_version_2",
            cache_with_header(&ok, &v2),
            err(&[CACHE, "cache format version 2 but this build reads 1"]),
        ),
        cache_case(
            "cache_trace_length_huge",
            cache_with_header(&ok, &huge),
            err(&[CACHE, "cache"]),
        ),
        cache_case(
            "cache_trailing_bytes",
            [ok.as_slice(), b"xyz"].concat(),
            err(&[CACHE, "3 trailing bytes after the last trace"]),
        ),
        cache_case(
            "cache_nan_magnetometer",
            cache_nan_at(&ok, n * 8 + 12 * 5, false),
            err(&[CACHE, "magnetometer sample 5 is not finite"]),
        ),
        cache_case(
            "cache_nan_gyroscope",
            cache_nan_at(&ok, n * 8 + 24 * n + 12 * 7 + 4, false),
            err(&[CACHE, "gyroscope sample 7 is not finite"]),
        ),
        cache_case(
            "cache_nan_time",
            cache_nan_at(&ok, 8 * 9, true),
            err(&[CACHE, "time sample 9 is not finite"]),
        ),
    ]
}

// ---------------------------------------------------------------- runner

fn cases() -> Vec<Case> {
    [
        csv_cases(),
        magpie_cases(),
        ilc_cases(),
        cache_cases(),
        fuzz_regressions(),
    ]
    .into_iter()
    .flatten()
    .collect()
}

/// Inputs the fuzz targets (fuzz/) crashed on, kept as regression cases. None so far: the
/// runs recorded in fuzz/README.md found no crash (the bugs the cases above found were fixed
/// before fuzzing). Add each new crashing input here with the error or repair it now gives.
fn fuzz_regressions() -> Vec<Case> {
    Vec::new()
}

/// Runs one case; `Err` says what went wrong.
fn run(case: &Case) -> Result<(), String> {
    let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
    for (rel, bytes) in &case.files {
        let p = dir.path().join(rel);
        std::fs::create_dir_all(p.parent().unwrap()).map_err(|e| e.to_string())?;
        std::fs::write(&p, bytes).map_err(|e| e.to_string())?;
    }
    let target = dir.path().join(case.read);
    let via = case.via;
    let outcome = catch_unwind(AssertUnwindSafe(|| match via {
        Via::Read(format) => {
            let opts = ReadOptions {
                format,
                ..Default::default()
            };
            io::read(&target, &opts)
                .map(|ds| (ds.traces.len(), ds.report.repairs, ds.report.warnings))
        }
        Via::Cache => cache::read_traces(&target).map(|t| (t.len(), BTreeMap::new(), Vec::new())),
    }))
    .map_err(|_| "PANICKED".to_string())?;
    match (&case.expect, outcome) {
        (Expect::Error(frags), Err(e)) => {
            let msg = e.to_string();
            let missing: Vec<&String> =
                frags.iter().filter(|f| !msg.contains(f.as_str())).collect();
            if missing.is_empty() {
                Ok(())
            } else {
                Err(format!("error {msg:?} lacks {missing:?}"))
            }
        }
        (Expect::Error(frags), Ok((n, repairs, warnings))) => Err(format!(
            "expected an error with {frags:?}, got {n} traces, repairs {repairs:?}, warnings {warnings:?}"
        )),
        (Expect::Repaired { .. }, Err(e)) => Err(format!("expected a repair, got error: {e}")),
        (
            Expect::Repaired {
                repairs,
                warnings,
                traces,
            },
            Ok((n, got_repairs, got_warnings)),
        ) => {
            let want: BTreeMap<String, usize> =
                repairs.iter().map(|(k, v)| (k.to_string(), *v)).collect();
            if want != got_repairs || *warnings != got_warnings.len() || *traces != n {
                Err(format!(
                    "expected repairs {want:?}, {warnings} warnings, {traces} traces; got {got_repairs:?}, {got_warnings:?}, {n} traces"
                ))
            } else {
                Ok(())
            }
        }
    }
}

#[test]
fn the_fixtures_themselves_read_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    for (rel, bytes) in [
        (CSV.to_string(), csv_text().into_bytes()),
        (ILC.to_string(), ilc_text().into_bytes()),
        (CACHE.to_string(), cache_bytes()),
    ]
    .into_iter()
    .chain(trial_files(3, bytes4(magpie_texts()), None))
    {
        let p = dir.path().join(rel);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, bytes).unwrap();
    }
    for (rel, format, traces) in [
        (CSV, Format::Csv, 1),
        (ILC, Format::Ilc, 1),
        ("csl", Format::Magpie, 1),
    ] {
        let ds = io::read(
            &dir.path().join(rel),
            &ReadOptions {
                format,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(ds.traces.len(), traces, "{rel}");
        assert!(
            ds.report.repairs.is_empty(),
            "{rel}: {:?}",
            ds.report.repairs
        );
        assert!(
            ds.report.warnings.is_empty(),
            "{rel}: {:?}",
            ds.report.warnings
        );
        assert!(ds.traces[0].len() > 100, "{rel}");
    }
    assert_eq!(
        cache::read_traces(&dir.path().join(CACHE)).unwrap().len(),
        1
    );
}

#[test]
fn every_bad_input_gives_a_clear_error_or_a_counted_repair() {
    let cases = cases();
    let mut names: Vec<&str> = cases.iter().map(|c| c.name).collect();
    names.sort_unstable();
    names.dedup();
    assert_eq!(names.len(), cases.len(), "case names must be unique");
    assert!(cases.len() >= 30, "only {} cases", cases.len());
    println!("{} bad-input cases", cases.len());
    assert_no_failures(cases.iter().map(|c| (c.name, run(c))));
}

/// With `MAGLOC_FUZZ_SEEDS=<dir>` set, writes small valid inputs of each fuzz target to
/// `<dir>/<target>/` (the seed corpora of fuzz/README.md); otherwise does nothing.
#[test]
fn write_fuzz_seeds_when_asked() {
    let Some(root) = std::env::var_os("MAGLOC_FUZZ_SEEDS") else {
        return;
    };
    let root = Path::new(&root);
    let head = |text: &str, n: usize| join(&lines(text)[..n]);
    let csv = head(&csv_text(), 6);
    let traces = io::csv::parse_str(&csv, Path::new(CSV), &ReadOptions::default())
        .unwrap()
        .traces;
    let [acc, _, mag, gt] = magpie_texts();
    let seeds: Vec<(&str, &str, Vec<u8>)> = vec![
        ("csv", "walk.csv", csv.clone().into_bytes()),
        ("ilc", "trace.txt", head(&ilc_text(), 40).into_bytes()),
        ("magpie_stream", "accel.txt", head(&acc, 30).into_bytes()),
        ("magpie_stream", "gt.txt", head(&gt, 30).into_bytes()),
        (
            "magpie_stream",
            "trial.txt",
            // odd first byte: split at \u{1} into accel, gyro, mag, gt
            format!(
                "\u{1}{}\u{1}{}\u{1}{}\u{1}{}",
                head(&acc, 60),
                head(&acc, 60),
                head(&mag, 60),
                head(&gt, 20)
            )
            .into_bytes(),
        ),
        ("cache", "traces.mtc", cache::to_bytes(&traces).unwrap()),
        (
            "synth_config",
            "default.toml",
            magcore::synth::SynthConfig::default()
                .to_toml()
                .into_bytes(),
        ),
    ];
    for (target, name, bytes) in seeds {
        let d = root.join(target);
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join(name), bytes).unwrap();
    }
}
