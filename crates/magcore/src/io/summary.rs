//! Totals of a set of traces, overall and per (building, floor): the numbers the ILC README
//! table and `magcli info` print.
//!
//! Minutes and metres use the source's own ground truth when the reader recorded it
//! ([`TraceMeta::gt_span_s`], [`TraceMeta::gt_path_m`]: ILC first-to-last waypoint span and
//! straight waypoint segments), else the resampled duration and path. `rate_hz` is the
//! median over traces of the raw magnetometer rate when the reader measured it (ILC:
//! `raw_mag_hz=` in [`TraceMeta::units`]), else of the uniform rate.
use std::collections::BTreeMap;

use serde::Serialize;

use crate::stats;
use crate::trace::{Trace, TraceMeta};

/// Totals of a group of traces.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GroupSummary {
    /// Building or site.
    pub building: String,
    /// Floor, when known.
    pub floor: Option<String>,
    /// Distinct unit descriptions of the group's traces, `; `-separated.
    pub units: String,
    /// Number of traces.
    pub traces: usize,
    /// Resampled samples.
    pub samples: usize,
    /// Minutes of ground truth.
    pub minutes: f64,
    /// Metres of ground-truth path.
    pub distance_m: f64,
    /// Median raw magnetometer rate (or uniform rate), Hz.
    pub rate_hz: f64,
}

/// Totals of all traces plus one [`GroupSummary`] per (building, floor), sorted.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Number of traces.
    pub traces: usize,
    /// Resampled samples.
    pub samples: usize,
    /// Minutes of ground truth.
    pub minutes: f64,
    /// Metres of ground-truth path.
    pub distance_m: f64,
    /// Median raw magnetometer rate (or uniform rate) over all traces, Hz.
    pub rate_hz: f64,
    /// Per (building, floor).
    pub groups: Vec<GroupSummary>,
}

/// The raw magnetometer rate a reader recorded as `raw_mag_hz=<value>` in the units.
pub fn raw_rate_hz(meta: &TraceMeta) -> Option<f64> {
    meta.units
        .split_whitespace()
        .find_map(|w| w.strip_prefix("raw_mag_hz="))
        .and_then(|v| v.parse().ok())
}

/// The units description without measured values (`raw_mag_hz=`).
pub fn units_only(meta: &TraceMeta) -> String {
    meta.units
        .split_whitespace()
        .filter(|w| !w.starts_with("raw_mag_hz="))
        .collect::<Vec<_>>()
        .join(" ")
}

fn minutes(t: &Trace) -> f64 {
    t.meta.gt_span_s.unwrap_or_else(|| t.duration_s()) / 60.0
}

fn metres(t: &Trace) -> f64 {
    t.meta.gt_path_m.or_else(|| t.distance_m()).unwrap_or(0.0)
}

fn rate(t: &Trace) -> f64 {
    raw_rate_hz(&t.meta).unwrap_or(t.rate_hz)
}

/// Summarizes traces overall and per (building, floor).
///
/// ```
/// use magcore::{Trace, TraceMeta};
/// use magcore::io::summarize;
/// let meta = TraceMeta { building: "b".into(), gt_span_s: Some(120.0), gt_path_m: Some(80.0), ..Default::default() };
/// let t = Trace { meta, rate_hz: 50.0, t_s: vec![0.0, 0.02], mag_ut: vec![Default::default(); 2],
///     acc_ms2: vec![Default::default(); 2], gyro_rads: None, pos_m: Some(vec![[0.0, 0.0]; 2]), z_m: None,
///     world_from_device: None };
/// let s = summarize(&[t.clone(), t]);
/// assert_eq!((s.traces, s.samples), (2, 4));
/// assert!((s.minutes - 4.0).abs() < 1e-12 && (s.distance_m - 160.0).abs() < 1e-12);
/// assert_eq!(s.groups.len(), 1);
/// ```
pub fn summarize(traces: &[Trace]) -> Summary {
    let mut groups: BTreeMap<(String, Option<String>), Vec<&Trace>> = BTreeMap::new();
    for t in traces {
        groups
            .entry((t.meta.building.clone(), t.meta.floor.clone()))
            .or_default()
            .push(t);
    }
    let groups = groups
        .into_iter()
        .map(|((building, floor), ts)| {
            let mut units: Vec<String> = Vec::new();
            for t in &ts {
                let u = units_only(&t.meta);
                if !units.contains(&u) {
                    units.push(u);
                }
            }
            GroupSummary {
                building,
                floor,
                units: units.join("; "),
                traces: ts.len(),
                samples: ts.iter().map(|t| t.len()).sum(),
                minutes: ts.iter().map(|t| minutes(t)).sum(),
                distance_m: ts.iter().map(|t| metres(t)).sum(),
                rate_hz: stats::median(&ts.iter().map(|t| rate(t)).collect::<Vec<_>>()),
            }
        })
        .collect();
    Summary {
        traces: traces.len(),
        samples: traces.iter().map(Trace::len).sum(),
        minutes: traces.iter().map(minutes).sum(),
        distance_m: traces.iter().map(metres).sum(),
        rate_hz: stats::median(&traces.iter().map(rate).collect::<Vec<_>>()),
        groups,
    }
}

impl Summary {
    /// A Markdown table: one row per group and a total row.
    pub fn to_table(&self) -> String {
        let mut s = String::from(
            "| building | floor | traces | samples | minutes | metres | rate Hz |\n|---|---|---|---|---|---|---|\n",
        );
        for g in &self.groups {
            s += &format!(
                "| {} | {} | {} | {} | {:.2} | {:.1} | {:.2} |\n",
                g.building,
                g.floor.as_deref().unwrap_or("-"),
                g.traces,
                g.samples,
                g.minutes,
                g.distance_m,
                g.rate_hz
            );
        }
        s += &format!(
            "| total | | {} | {} | {:.2} | {:.1} | {:.2} |\n",
            self.traces, self.samples, self.minutes, self.distance_m, self.rate_hz
        );
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn trace(building: &str, floor: Option<&str>, n: usize, units: &str) -> Trace {
        Trace {
            meta: TraceMeta {
                building: building.into(),
                floor: floor.map(Into::into),
                units: units.into(),
                ..Default::default()
            },
            rate_hz: 50.0,
            t_s: (0..n).map(|k| k as f64 / 50.0).collect(),
            mag_ut: vec![Vector3::zeros(); n],
            acc_ms2: vec![Vector3::zeros(); n],
            gyro_rads: None,
            pos_m: Some((0..n).map(|k| [k as f64 * 0.02, 0.0]).collect()),
            z_m: None,
            world_from_device: None,
        }
    }

    #[test]
    fn without_gt_meta_duration_and_path_are_used() {
        let s = summarize(&[trace("a", None, 3001, "u")]);
        assert!((s.minutes - 1.0).abs() < 1e-9);
        assert!((s.distance_m - 60.0).abs() < 1e-9);
        assert_eq!(s.rate_hz, 50.0);
    }

    #[test]
    fn groups_are_per_building_and_floor_with_raw_rate_median() {
        let s = summarize(&[
            trace("s1", Some("B1"), 10, "mag=uT raw_mag_hz=49.0"),
            trace("s1", Some("B1"), 10, "mag=uT raw_mag_hz=50.0"),
            trace("s1", Some("F2"), 10, "mag=uT raw_mag_hz=51.0"),
        ]);
        assert_eq!(s.groups.len(), 2);
        assert_eq!(s.groups[0].traces, 2);
        assert_eq!(s.groups[0].units, "mag=uT");
        assert!((s.groups[0].rate_hz - 49.5).abs() < 1e-12);
        assert!((s.rate_hz - 50.0).abs() < 1e-12);
        assert!(s.to_table().contains("| s1 | F2 | 1 | 10 |"));
    }

    #[test]
    fn json_keys_are_the_documented_ones() {
        let v = serde_json::to_value(summarize(&[trace("a", Some("F"), 5, "u")])).unwrap();
        for k in [
            "traces",
            "samples",
            "minutes",
            "distance_m",
            "rate_hz",
            "groups",
        ] {
            assert!(v.get(k).is_some(), "{k}");
        }
        for k in [
            "building",
            "floor",
            "units",
            "traces",
            "samples",
            "minutes",
            "distance_m",
            "rate_hz",
        ] {
            assert!(v["groups"][0].get(k).is_some(), "{k}");
        }
    }
}
