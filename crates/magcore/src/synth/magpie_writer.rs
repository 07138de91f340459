//! Writes [`SynthData`] in MagPIE's on-disk layout (docs/magpie-format.md §2-3):
//! `<out>/<building>/handheld/Output_{accel,gyro,mag,gt}<N>.txt`, whitespace-separated, no
//! header, `t` in seconds from 0, fixed `{:.6}` formatting (byte-identical for the same
//! config and seed), plus `<out>/building.json` and the trials' names, phones and live-load
//! flags in `handheld/magloc-trials.json` ([`crate::io::magpie::labels`]). GT rows are
//! `t x y z qx qy qz qw` (scalar last, world from device, Hamilton).
use std::fmt::Write as _;
use std::path::Path;

use super::SynthData;
use crate::durable;
use crate::error::{Error, Result};
use crate::io::magpie::{TrialLabel, write_labels};

/// Writes `data` under `out` in the MagPIE layout (trial N = walk index).
pub fn write_magpie(data: &SynthData, out: &Path) -> Result<()> {
    let dir = out.join(&data.building.name).join("handheld");
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    for (n, tr) in data.traces.iter().enumerate() {
        let len = tr.len();
        let pos = tr.truth("a MagPIE ground-truth file")?;
        let (mut acc, mut gyro, mut mag, mut gt) = (
            String::with_capacity(len * 40),
            String::with_capacity(len * 40),
            String::with_capacity(len * 40),
            String::with_capacity(len * 80),
        );
        for (k, &p) in pos.iter().enumerate().take(len) {
            let t = tr.t_s[k];
            let a = tr.acc_ms2[k];
            let m = tr.mag_ut[k];
            // Writing to a String cannot fail.
            let _ = writeln!(acc, "{t:.6} {:.6} {:.6} {:.6}", a.x, a.y, a.z);
            let _ = writeln!(mag, "{t:.6} {:.6} {:.6} {:.6}", m.x, m.y, m.z);
            if let Some(g) = tr.gyro_rads.as_ref().and_then(|g| g.get(k)) {
                let _ = writeln!(gyro, "{t:.6} {:.6} {:.6} {:.6}", g.x, g.y, g.z);
            }
            let z = tr
                .z_m
                .as_ref()
                .and_then(|z| z.get(k))
                .copied()
                .unwrap_or(0.0);
            let q = tr
                .world_from_device
                .as_ref()
                .and_then(|q| q.get(k))
                .map(|q| *q.quaternion())
                .unwrap_or(nalgebra::Quaternion::identity());
            let _ = writeln!(
                gt,
                "{t:.6} {:.6} {:.6} {:.6} {:.6} {:.6} {:.6} {:.6}",
                p[0], p[1], z, q.i, q.j, q.k, q.w
            );
        }
        durable::write_atomic(&dir.join(format!("Output_accel{n}.txt")), acc.as_bytes())?;
        durable::write_atomic(&dir.join(format!("Output_gyro{n}.txt")), gyro.as_bytes())?;
        durable::write_atomic(&dir.join(format!("Output_mag{n}.txt")), mag.as_bytes())?;
        durable::write_atomic(&dir.join(format!("Output_gt{n}.txt")), gt.as_bytes())?;
    }
    let labels: Vec<TrialLabel> = (0u32..)
        .zip(&data.traces)
        .map(|(n, tr)| TrialLabel {
            n,
            trial: tr.meta.trial.clone(),
            device: tr.meta.device.clone(),
            live_loads: tr.meta.live_loads,
        })
        .collect();
    write_labels(&dir, &labels)?;
    durable::write_atomic(
        &out.join("building.json"),
        data.building.to_json().as_bytes(),
    )?;
    tracing::info!(dir = %dir.display(), trials = data.traces.len(), "wrote MagPIE layout");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{Preset, generate};

    fn small() -> SynthData {
        let mut cfg = Preset::SimCsl.config();
        cfg.walks = 2;
        cfg.walk_duration_s = [8.0, 8.0];
        generate(&cfg, 5).unwrap()
    }

    #[test]
    fn writes_the_magpie_file_set_with_documented_columns() {
        let dir = tempfile::tempdir().unwrap();
        let data = small();
        write_magpie(&data, dir.path()).unwrap();
        let hh = dir.path().join("sim-csl/handheld");
        for n in 0..2 {
            for (kind, cols) in [("accel", 4), ("gyro", 4), ("mag", 4), ("gt", 8)] {
                let text =
                    std::fs::read_to_string(hh.join(format!("Output_{kind}{n}.txt"))).unwrap();
                let lines: Vec<&str> = text.lines().collect();
                assert_eq!(lines.len(), 400);
                assert!(lines.iter().all(|l| l.split(' ').count() == cols), "{kind}");
            }
        }
        let gt = std::fs::read_to_string(hh.join("Output_gt0.txt")).unwrap();
        let row: Vec<f64> = gt
            .lines()
            .nth(10)
            .unwrap()
            .split(' ')
            .map(|v| v.parse().unwrap())
            .collect();
        let q = data.traces[0].world_from_device.as_ref().unwrap()[10];
        assert!(
            (row[7] - q.w).abs() < 1e-6 && (row[4] - q.i).abs() < 1e-6,
            "scalar last"
        );
        assert!(dir.path().join("building.json").exists());
        assert!(
            !std::fs::read_dir(&hh).unwrap().any(|e| e
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "tmp"))
        );
    }

    #[test]
    fn magpie_reader_reads_back_the_written_traces() {
        let dir = tempfile::tempdir().unwrap();
        let data = small();
        write_magpie(&data, dir.path()).unwrap();
        let read = crate::io::read(dir.path(), &crate::io::ReadOptions::default()).unwrap();
        assert_eq!(read.traces.len(), data.traces.len());
        for orig in &data.traces {
            let got = read
                .traces
                .iter()
                .find(|t| t.meta.trial == orig.meta.trial)
                .unwrap();
            assert_eq!(got.meta.platform, "handheld");
            assert!(
                got.len().abs_diff(orig.len()) <= 1,
                "{} vs {} samples",
                got.len(),
                orig.len()
            );
            let n = got.len().min(orig.len());
            let close =
                |a: &nalgebra::Vector3<f64>, b: &nalgebra::Vector3<f64>| (a - b).amax() < 2e-6;
            for k in 0..n {
                assert!(close(&got.mag_ut[k], &orig.mag_ut[k]), "mag {k}");
                assert!(close(&got.acc_ms2[k], &orig.acc_ms2[k]), "acc {k}");
                assert!(
                    close(
                        &got.gyro_rads.as_ref().unwrap()[k],
                        &orig.gyro_rads.as_ref().unwrap()[k]
                    ),
                    "gyro {k}"
                );
                let (p, q) = (
                    got.pos_m.as_ref().unwrap()[k],
                    orig.pos_m.as_ref().unwrap()[k],
                );
                assert!(
                    (p[0] - q[0]).abs() < 2e-6 && (p[1] - q[1]).abs() < 2e-6,
                    "pos {k}"
                );
                assert!(
                    (got.z_m.as_ref().unwrap()[k] - orig.z_m.as_ref().unwrap()[k]).abs() < 2e-6
                );
                assert!((got.t_s[k] - orig.t_s[k]).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn same_seed_writes_identical_bytes() {
        let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        write_magpie(&small(), a.path()).unwrap();
        write_magpie(&small(), b.path()).unwrap();
        for f in ["Output_mag1.txt", "Output_gt0.txt", "Output_accel1.txt"] {
            let p = format!("sim-csl/handheld/{f}");
            assert_eq!(
                std::fs::read(a.path().join(&p)).unwrap(),
                std::fs::read(b.path().join(&p)).unwrap()
            );
        }
    }

    #[test]
    fn survey_names_phones_and_live_loads_survive_the_round_trip() {
        let mut cfg = Preset::SimCslPaths.config();
        cfg.building.live_loads = 4;
        cfg.building.live_load_sessions = 2;
        cfg.survey = Some(crate::synth::SurveyParams {
            minutes: 2.0,
            path_length_m: [15.0, 20.0],
            live_load_share: 0.34,
            ..Default::default()
        });
        let data = generate(&cfg, 3).unwrap();
        let dir = tempfile::tempdir().unwrap();
        write_magpie(&data, dir.path()).unwrap();
        let opts = crate::io::ReadOptions::default();
        let read = crate::io::read(dir.path(), &opts).unwrap().traces;
        let meta = |t: &[crate::trace::Trace]| -> Vec<_> {
            t.iter()
                .map(|t| {
                    (
                        t.meta.trial.clone(),
                        t.meta.device.clone(),
                        t.meta.live_loads,
                    )
                })
                .collect()
        };
        assert_eq!(meta(&read), meta(&data.traces));
        assert!(read.iter().any(|t| t.meta.live_loads == Some(true)));
        let ids: Vec<String> = read.iter().map(|t| t.meta.trial.clone()).collect();
        let split = crate::split::Split::by_path(&read, &ids, 0.7, 0.15, 0).unwrap();
        assert!(!split.test.is_empty() && !split.train.is_empty());

        // Without the labels the trials are their numbers again, as in MagPIE.
        let hh = dir.path().join("sim-csl-paths/handheld");
        std::fs::remove_file(hh.join(crate::io::magpie::LABELS_FILE)).unwrap();
        let bare = crate::io::read(dir.path(), &opts).unwrap().traces;
        assert_eq!(bare[0].meta.trial, "0");
        assert_eq!(bare[0].meta.device, None);
        assert!(crate::split::Split::by_path(&bare, &ids, 0.7, 0.15, 0).is_err());
    }
}
