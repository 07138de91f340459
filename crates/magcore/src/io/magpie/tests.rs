//! Tests of the MagPIE reader, on a fixture trial built in memory.
use super::*;
use crate::testing::err_containing;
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
    /// The default fixture changed by `edit`.
    fn with(edit: impl FnOnce(&mut Fx)) -> Fx {
        let mut fx = Fx::default();
        edit(&mut fx);
        fx
    }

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
        self.parse_edited(|_| {})
    }

    /// Parses the fixture's texts (accel, gyro, mag, gt) after `edit` changed them.
    fn parse_edited(&self, edit: impl FnOnce(&mut [String; 4])) -> Result<DataSet> {
        let mut t = self.texts();
        edit(&mut t);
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
    assert_relative_eq!(
        tr.pos_m.as_ref().unwrap()[10][0],
        12.5 + 0.201,
        epsilon = 1e-6
    );
    assert_relative_eq!(tr.pos_m.as_ref().unwrap()[10][1], -4.2, epsilon = 1e-9);
    assert!(tr.world_from_device.is_none());
    assert_eq!(tr.meta.dataset, crate::trace::DatasetKind::Magpie);
    assert_eq!(tr.meta.building, "loomis");
    assert_eq!(tr.meta.platform, "handheld");
    assert_eq!(tr.meta.live_loads, Some(true));
    assert_eq!(tr.meta.trial, "3");
}

/// The data of a parse, checked to read as the reference trial.
fn reference(parsed: Result<DataSet>) -> DataSet {
    let ds = parsed.unwrap();
    check_reference(&ds);
    ds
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
    reference(Fx::with(|f| f.sep = "\t").parse());
}

#[test]
fn comma_and_semicolon_separated_trials_read() {
    reference(Fx::with(|f| f.sep = ",").parse());
    reference(Fx::with(|f| f.sep = " ; ").parse());
}

#[test]
fn header_lines_are_skipped_with_a_warning() {
    let header = |t: &mut [String; 4]| t[2] = format!("% recorded 2017\ntime mx my mz\n{}", t[2]);
    let ds = reference(Fx::default().parse_edited(header));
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
    let crlf = |t: &mut [String; 4]| t.iter_mut().for_each(|s| *s = s.replace('\n', "\r\n"));
    reference(Fx::default().parse_edited(crlf));
}

#[test]
fn trailing_blank_and_duplicated_last_row_are_dropped() {
    let ds = reference(Fx::default().parse_edited(|t| {
        for s in t {
            let last = s.lines().last().unwrap().to_string();
            s.push_str(&format!("{last}\n\n\n"));
        }
    }));
    assert_eq!(ds.report.repairs.get("duplicate_rows_dropped"), Some(&4));
}

#[test]
fn non_increasing_timestamps_are_dropped_and_counted() {
    let fx = Fx::default();
    let ds = reference(fx.parse_edited(|t| t[0].push_str(&format!("{} 0.3 9.6 1.7\n", fx.t(5.0)))));
    assert_eq!(
        ds.report.repairs.get("non_increasing_timestamps_dropped"),
        Some(&1)
    );
}

#[test]
fn millisecond_timestamps_are_detected() {
    let ds = reference(Fx::with(|f| f.t_scale = 1000.0).parse());
    assert!(ds.traces[0].meta.units.starts_with("time=ms"));
}

#[test]
fn relative_timestamps_from_zero_read() {
    let ds = reference(Fx::with(|f| f.t0 = 0.0).parse());
    assert!(ds.traces[0].meta.t0_unix_s.is_none());
}

#[test]
fn gauss_and_tesla_magnetometers_are_converted_to_ut() {
    let g = reference(Fx::with(|f| f.mag_scale = 100.0).parse());
    assert!(g.traces[0].meta.units.contains("mag=G"));
    let t = reference(Fx::with(|f| f.mag_scale = 1e6).parse());
    assert!(t.traces[0].meta.units.contains("mag=T "));
}

#[test]
fn centimetre_positions_are_converted() {
    let ds = reference(Fx::with(|f| f.pos_scale = 100.0).parse());
    assert!(ds.traces[0].meta.units.ends_with("pos=cm"));
    assert_eq!(ds.report.repairs.get("positions_cm_converted"), Some(&1));
}

#[test]
fn four_column_ground_truth_is_accepted() {
    let ds = reference(Fx::with(|f| f.gt4 = true).parse());
    assert!(
        ds.report
            .warnings
            .iter()
            .any(|w| w.contains("without a quaternion"))
    );
}

#[test]
fn extra_columns_are_ignored_with_a_warning() {
    let ds = reference(Fx::default().parse_edited(|t| t[1] = t[1].replace('\n', " 7 8\n")));
    assert_eq!(ds.report.repairs.get("extra_column_rows"), Some(&1000));
}

#[test]
fn too_few_columns_name_file_and_line() {
    let fx = Fx::default();
    // 7 columns: neither 8 nor 4
    let err = fx
        .parse_edited(|t| t[3] = t[3].replacen(" 0.7080\n", "\n", 1))
        .unwrap_err();
    match &err {
        Error::Parse { path, line, .. } => {
            assert!(path.ends_with("Output_gt3.txt"));
            assert_eq!(*line, 1);
        }
        e => panic!("{e}"),
    }
    let short_second_row = |t: &mut [String; 4]| {
        let second = t[0].lines().nth(1).unwrap().to_string();
        t[0] = t[0].replacen(&second, second.rsplit_once(' ').unwrap().0, 1);
    };
    let short = fx.parse_edited(short_second_row);
    err_containing(short, &["Output_accel3.txt:2:", "4 columns"]);
}

#[test]
fn text_after_data_is_an_error_with_its_line() {
    let trailing = Fx::default().parse_edited(|t| t[2].push_str("end of file\n"));
    err_containing(trailing, &["Output_mag3.txt:1001:"]);
}

#[test]
fn an_impossible_magnetometer_scale_is_an_error() {
    err_containing(Fx::with(|f| f.mag_scale = 10.0).parse(), &["median |m|"]);
}

#[test]
fn absurd_values_name_file_and_line() {
    let fx = Fx::default();
    let mag = fx.parse_edited(|t| t[2] = format!("1496345678.0 21.4 -3.39e9 -28.7\n{}", t[2]));
    err_containing(mag, &["Output_mag3.txt:1:", "mag value of at most 1e8"]);
    let time = fx.parse_edited(|t| t[0] = format!("1e300 0.3 9.6 1.7\n{}", t[0]));
    err_containing(time, &["Output_accel3.txt:1:", "timestamp of at most 1e19"]);
}

#[test]
fn a_gap_splits_the_trial_into_segments() {
    let fx = Fx::default();
    // remove magnetometer rows between 4 s and 5 s
    let ds = fx
        .parse_edited(|t| {
            t[2] = t[2]
                .lines()
                .filter(|l| {
                    let v: f64 = l.split(' ').next().unwrap().parse().unwrap();
                    let r = v - fx.t0;
                    !(4.0..5.0).contains(&r)
                })
                .map(|l| format!("{l}\n"))
                .collect()
        })
        .unwrap();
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
    let missing = ["no complete MagPIE trial", "trial 1 lacks Output_{gt}1.txt"];
    err_containing(read(root.path(), &ReadOptions::default()), &missing);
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
