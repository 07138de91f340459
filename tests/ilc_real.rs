//! End-to-end check of the ILC 2.0 reader and the positioning floor on the real floors in
//! `../shared/data/ilc20` (relative to the project root): trace counts, minutes and metres
//! must reproduce the folder README's summary table to its printed precision, and each floor
//! must give the PDR calibration and coverage measured in docs/results.md §3.
//!
//! When the folder is absent the tests say so on stderr (past the test harness's capture)
//! and pass; with `MAGLOC_REQUIRE_ILC=1` (a CI that has the data) they fail instead.
use std::io::Write;
use std::path::{Path, PathBuf};

use magcore::io::{ReadOptions, read, summarize};
use magcore::positioning::particle::{EvalConfig, Floor, TraceFeatures};
use magcore::split::Split;

/// The data folder, or `None` after saying loudly why the test is skipped; panics instead
/// when `MAGLOC_REQUIRE_ILC=1`.
fn root() -> Option<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/ilc20");
    if root.is_dir() {
        return Some(root);
    }
    let why = format!(
        "{} is absent, so the ILC 2.0 real-data test is SKIPPED. To run it, put the Indoor \
         Location Competition 2.0 sample data there (https://github.com/location-competition/\
         indoor-location-competition-20, folder data/, commit 8ab177c: site1/B1, site2/B1, \
         site2/F6, each with path_data_files/); set MAGLOC_REQUIRE_ILC=1 to make its absence \
         a failure.",
        root.display()
    );
    if std::env::var("MAGLOC_REQUIRE_ILC").is_ok_and(|v| v == "1") {
        panic!("MAGLOC_REQUIRE_ILC=1: {why}");
    }
    // Straight to the stderr handle: libtest captures `eprintln!` of passing tests.
    let _ = writeln!(std::io::stderr(), "warning: {why}");
    None
}

/// floor, traces, minutes (2 dp), metres (1 dp), median raw magnetometer Hz (2 dp).
const TABLE: [(&str, usize, &str, &str, &str); 3] = [
    ("site1/B1", 55, "40.61", "2760.7", "49.67"),
    ("site2/B1", 58, "32.48", "2230.9", "50.36"),
    ("site2/F6", 61, "37.79", "2643.8", "50.66"),
];

#[test]
fn each_floor_reproduces_the_readme_table() {
    let Some(root) = root() else { return };
    for (floor, traces, minutes, metres, hz) in TABLE {
        let ds = read(&root.join(floor), &ReadOptions::default()).unwrap();
        let s = summarize(&ds.traces);
        assert_eq!(s.traces, traces, "{floor}");
        assert_eq!(format!("{:.2}", s.minutes), minutes, "{floor}");
        assert_eq!(format!("{:.1}", s.distance_m), metres, "{floor}");
        assert_eq!(format!("{:.2}", s.rate_hz), hz, "{floor}");
        assert!((49.0..51.0).contains(&s.rate_hz), "{floor}");
        assert!(
            ds.report.warnings.is_empty(),
            "{floor}: {:?}",
            ds.report.warnings
        );
        for t in &ds.traces {
            t.validate().unwrap();
            assert_eq!(t.meta.dataset, magloc::magcore::DatasetKind::Ilc20);
            assert_eq!(t.rate_hz, 50.0);
            assert!(
                t.len() >= 200,
                "{}: every trace holds a 4 s window",
                t.meta.trial
            );
        }
    }
}

#[test]
fn the_whole_root_reads_as_three_floors() {
    let Some(root) = root() else { return };
    let ds = read(&root, &ReadOptions::default()).unwrap();
    let s = summarize(&ds.traces);
    assert_eq!(s.traces, 174);
    assert_eq!(format!("{:.2}", s.minutes), "110.89");
    assert_eq!(format!("{:.1}", s.distance_m), "7635.4");
    let floors: Vec<(String, Option<String>, usize)> = s
        .groups
        .iter()
        .map(|g| (g.building.clone(), g.floor.clone(), g.traces))
        .collect();
    assert_eq!(
        floors,
        [
            ("site1".to_string(), Some("B1".to_string()), 55),
            ("site2".to_string(), Some("B1".to_string()), 58),
            ("site2".to_string(), Some("F6".to_string()), 61)
        ]
    );
    assert_eq!(
        ds.report.units,
        ["time=ms accel=m/s2 gyro=rad/s mag=uT pos=m"]
    );
}

/// floor, PDR heading offset ° (1 dp), step-length scale (3 dp), covered test samples % (1 dp)
/// (docs/results.md §3: 70 % of the traces for training by split seed 0).
const FLOORS: [(&str, &str, &str, &str); 3] = [
    ("site1/B1", "1.3", "1.064", "46.4"),
    ("site2/B1", "4.0", "1.103", "59.6"),
    ("site2/F6", "0.9", "1.027", "65.7"),
];

#[test]
fn each_floor_gives_the_calibration_and_coverage_of_the_results() {
    let Some(root) = root() else { return };
    let cfg = EvalConfig::default();
    for (floor, offset_deg, scale, covered_pct) in FLOORS {
        let ds = read(&root.join(floor), &ReadOptions::default()).unwrap();
        let split = Split::by_fraction(ds.traces.len(), 0.7, 0.0, 0).unwrap();
        let features: Vec<TraceFeatures> = ds
            .traces
            .iter()
            .map(|t| TraceFeatures::compute(&cfg.gravity, t).unwrap())
            .collect();
        let f = Floor::build(&cfg, &ds.traces, &features, &split.train).unwrap();
        let cal = f.calibration;
        assert_eq!(
            format!("{:.1}", cal.offset_rad.to_degrees()),
            offset_deg,
            "{floor}"
        );
        assert_eq!(format!("{:.3}", cal.length_scale), scale, "{floor}");
        let (covered, samples) = split.test.iter().fold((0, 0), |(c, n), &i| {
            let cov = f.covered(ds.traces[i].pos_m.as_deref().unwrap());
            (c + cov.iter().filter(|&&b| b).count(), n + cov.len())
        });
        let pct = 100.0 * covered as f64 / samples as f64;
        assert_eq!(format!("{pct:.1}"), covered_pct, "{floor}");
    }
}
