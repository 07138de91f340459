//! End-to-end check of the ILC 2.0 reader on the real floors in `../shared/data/ilc20`
//! (relative to the project root): trace counts, minutes and metres must reproduce the
//! folder README's summary table to its printed precision. Skips (passes with a note) when
//! the folder is absent, as on machines without the shared data.
use std::path::{Path, PathBuf};

use magcore::io::{ReadOptions, read, summarize};

fn root() -> Option<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/ilc20");
    if root.is_dir() {
        Some(root)
    } else {
        eprintln!(
            "note: {} is absent; skipping the ILC real-data test",
            root.display()
        );
        None
    }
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
            assert_eq!(t.meta.dataset, "ilc20");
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
