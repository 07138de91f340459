//! `magcli pf`: the particle filter on sim-csl from an unknown start.
use crate::common::{magcli, ok_json, shared_dir};

#[test]
fn pf_on_sim_csl_beats_the_mean_guess_and_writes_metrics_positions_and_figures() {
    let dir = shared_dir().join("pf-csl");
    let m = ok_json(
        magcli()
            .args("pf --building sim-csl --particles 2000 --trace-plots 2 --json --out".split(' '))
            .arg(&dir),
    );
    for key in [
        "mean_guess_mae_m",
        "pf_online_mae_m",
        "pf_online_after_fix_mae_m",
        "pf_online_covered_mae_m",
        "pf_smoothed_mae_m",
        "pf_smoothed_covered_mae_m",
        "ttff_median_s",
        "converged_traces",
        "test_traces",
        "covered_fraction",
    ] {
        assert!(m.get(key).is_some(), "metrics lack {key}: {m}");
    }
    let f = |k: &str| {
        m[k].as_f64()
            .unwrap_or_else(|| panic!("{k} is not a number: {m}"))
    };
    assert!(f("pf_online_mae_m") < 0.5 * f("mean_guess_mae_m"), "{m}");
    assert!(f("pf_smoothed_mae_m") < f("pf_online_mae_m"), "{m}");
    assert!(
        f("converged_traces") >= 1.0 && f("test_traces") >= f("converged_traces"),
        "{m}"
    );
    let file: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("pf_metrics.json")).unwrap())
            .unwrap();
    assert_eq!(file["pf_online_mae_m"], m["pf_online_mae_m"]);
    assert!(dir.join("run.json").exists());

    let csv = std::fs::read_to_string(dir.join("pf_positions.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some(
            "trace,t_s,x_true,y_true,x_online,y_online,x_smoothed,y_smoothed,error_online_m,error_smoothed_m"
        )
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').skip(1).map(|v| v.parse().unwrap()).collect())
        .collect();
    assert!(rows.len() > 1000 && rows.iter().all(|r| r.len() == 9));
    // The error column is the distance of the online estimate to the truth, and the pooled
    // mean of that column is the reported online MAE.
    let r = &rows[rows.len() / 2];
    assert!(
        ((r[3] - r[1]).hypot(r[4] - r[2]) - r[7]).abs() < 0.01,
        "{r:?}"
    );
    let mean_err = rows.iter().map(|r| r[7]).sum::<f64>() / rows.len() as f64;
    assert!(
        (mean_err - f("pf_online_mae_m")).abs() < 0.01,
        "{mean_err} vs {m}"
    );

    for k in 0..2 {
        let png = std::fs::read(dir.join(format!("pf_trace{k}.png"))).unwrap();
        assert_eq!(&png[1..4], b"PNG");
    }
    assert!(!dir.join("pf_trace2.png").exists());
}

#[test]
fn pf_rejects_a_split_without_test_traces() {
    let out = magcli()
        .args([
            "pf",
            "--building",
            "sim-csl",
            "--split",
            "fraction:1.0:0.0",
            "--out",
        ])
        .arg(shared_dir().join("pf-bad"))
        .output()
        .expect("run pf");
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The online (x, y) columns of one trace's rows of a pf_positions.csv, and whether every
/// row of it has truth cells.
fn online_track(csv: &str, trace: &str) -> (Vec<String>, bool) {
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| f[0] == trace)
        .collect();
    let truth = rows.iter().all(|f| !f[2].is_empty() && !f[8].is_empty());
    (
        rows.iter().map(|f| format!("{},{}", f[4], f[5])).collect(),
        truth,
    )
}

/// `t` as a plain CSV recording (the cache's values exactly), with or without its `x,y`.
fn csv_of(t: &magcore::Trace, with_truth: bool) -> String {
    let mut text = String::from("t,mx,my,mz,ax,ay,az,gx,gy,gz");
    text += if with_truth { ",x,y\n" } else { "\n" };
    let gyro = t
        .gyro_rads
        .as_ref()
        .expect("simulated traces have a gyroscope");
    for i in 0..t.len() {
        let (m, a, g) = (t.mag_ut[i], t.acc_ms2[i], gyro[i]);
        text += &format!(
            "{},{},{},{},{},{},{},{},{},{}",
            t.t_s[i], m.x, m.y, m.z, a.x, a.y, a.z, g.x, g.y, g.z
        );
        if let Some(p) = t.pos_m.as_ref().filter(|_| with_truth) {
            text += &format!(",{},{}", p[i][0], p[i][1]);
        }
        text.push('\n');
    }
    text
}

#[test]
fn pf_localizes_a_recording_without_ground_truth_as_it_localizes_the_same_test_trace() {
    // Fourteen sim-csl walks as a CSV data set (no attitude, as a CSV recording has none).
    magcli()
        .args(["info", "--building", "sim-csl"])
        .assert()
        .success();
    let trc = std::fs::read_dir(shared_dir().join("cache"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| {
            let n = p.file_name().unwrap().to_string_lossy();
            n.starts_with("sim-csl-seed") && n.ends_with(".trc")
        })
        .expect("sim-csl is cached");
    let traces = magcore::cache::read_traces(&trc).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("walks");
    std::fs::create_dir(&data).unwrap();
    for (k, t) in traces.iter().take(14).enumerate() {
        std::fs::write(data.join(format!("walk{k:02}.csv")), csv_of(t, true)).unwrap();
    }
    let pf = |extra: &[&std::ffi::OsStr], out: &std::path::Path| {
        ok_json(
            magcli()
                .args(["pf", "--split", "fraction:0.7:0.0", "--particles", "1000"])
                .args(["--trace-plots", "1", "--json", "--data"])
                .arg(&data)
                .args(extra)
                .arg("--out")
                .arg(out),
        )
    };
    let scored_dir = dir.path().join("scored");
    pf(&[], &scored_dir);
    let scored = std::fs::read_to_string(scored_dir.join("pf_positions.csv")).unwrap();
    let first = scored
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .next()
        .unwrap()
        .to_string();
    let (want, had_truth) = online_track(&scored, &first);
    assert!(had_truth && want.len() > 1000);

    // That first test walk again, without x,y; the floor of the same training walks, and the
    // recording is the first trace localized, so it runs with the same filter seed.
    let k: usize = first.trim_start_matches(|c: char| !c.is_ascii_digit())[..2]
        .parse()
        .unwrap_or_else(|_| panic!("trace id {first}"));
    let rec = dir.path().join("live.csv");
    std::fs::write(&rec, csv_of(&traces[k], false)).unwrap();
    let out = dir.path().join("pf-rec");
    let m = pf(&["--recording".as_ref(), rec.as_os_str()], &out);
    assert_eq!(m["scored"], false, "{m}");
    assert_eq!(m["with_truth"], 0, "{m}");
    assert_eq!(m["samples"].as_u64(), Some(want.len() as u64), "{m}");
    assert!(m.get("pf_online_mae_m").is_none(), "nothing is scored: {m}");
    let csv = std::fs::read_to_string(out.join("pf_positions.csv")).unwrap();
    let row = csv.lines().nth(1).unwrap();
    assert_eq!(row.split(',').nth(2), Some(""), "no truth cells: {row}");
    assert_eq!(row.split(',').nth(8), Some(""), "no error cells: {row}");
    let id = row.split(',').next().unwrap();
    let (got, has_truth) = online_track(&csv, id);
    assert!(!has_truth);
    let diff = got.iter().zip(&want).position(|(a, b)| a != b);
    assert!(
        got.len() == want.len() && diff.is_none(),
        "the same samples, floor and seed give the same track: {} vs {} rows, first difference at {diff:?}",
        got.len(),
        want.len()
    );
    let png = std::fs::read(out.join("pf_trace0.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");

    // A missing recording is a usage error naming the flag.
    magcli()
        .args(["pf", "--building", "sim-csl", "--recording"])
        .arg(dir.path().join("none.csv"))
        .assert()
        .code(2)
        .stderr(predicates::str::contains("--recording"));
}
