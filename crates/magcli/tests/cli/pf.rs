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
