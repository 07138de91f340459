//! The time-to-accuracy benchmark of issue 33 (hours of training: not in CI). For each model
//! and seed it trains the schedule of 2026-12-23 (the reference: batches of 64, the raw
//! weights, at most 60 epochs, [`REFERENCE`]) and a candidate (today's defaults plus
//! `TTA_FLAGS`) with `magcli train --building sim-csl-paths --features inv`, then prints, per
//! pair, the seconds of training until the validation error first comes within 5 % of the
//! reference's best, and both test errors. Run it alone on the machine (it times training):
//!
//! ```sh
//! TTA_OUT=runs/tta cargo test --release -p magcli --test cli \
//!     -- --ignored time_to_accuracy --nocapture
//! ```
//!
//! `TTA_FLAGS` (default none: the defaults themselves), `TTA_MODELS` (default `s`; `s,xl`),
//! `TTA_SEEDS` (default 3), `TTA_OUT` (default `runs/tta`; finished runs there are reused, so
//! the reference trains once). The seconds are the sum of the epochs' `seconds` in
//! `metrics.jsonl` (each epoch's training and validation), on every core of the machine.
use std::path::{Path, PathBuf};

use crate::common::ok;

/// The flags that turn today's defaults back into the schedule of 2026-12-23.
const REFERENCE: &[&str] = &["--batch-size", "64", "--ema", "0", "--epochs", "60"];

/// Per-epoch (cumulative training seconds, validation error) of a run directory.
fn curve(run: &Path) -> Vec<(f64, f64)> {
    let text = std::fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap_or_else(|e| panic!("{}: {e}", run.display()));
    let mut t = 0.0;
    text.lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).expect("a metrics line");
            t += v["seconds"].as_f64().expect("seconds");
            (t, v["val_mae_m"].as_f64().expect("a validation error"))
        })
        .collect()
}

/// Trains into `dir` unless a finished run is there; returns its test MAE.
fn train(dir: &Path, model: &str, seed: u64, flags: &[String]) -> f64 {
    let metrics = dir.join("metrics.json");
    if !metrics.exists() {
        // The real command, with the user's data cache (not the test's temporary one).
        let mut cmd = assert_cmd::Command::cargo_bin("magcli").expect("magcli binary");
        cmd.args([
            "train",
            "--building",
            "sim-csl-paths",
            "--features",
            "inv",
            "-q",
        ])
        .args(["--model", model, "--seed", &seed.to_string(), "--out"])
        .arg(dir)
        .args(flags);
        ok(&mut cmd);
    }
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&metrics).expect("metrics.json"))
            .expect("metrics JSON");
    m["test_mae_m"].as_f64().expect("test_mae_m")
}

#[test]
#[ignore = "benchmark: hours of training; run alone, see the module docs"]
fn time_to_accuracy() {
    let env = |k: &str, d: &str| std::env::var(k).unwrap_or_else(|_| d.to_string());
    let flags: Vec<String> = env("TTA_FLAGS", "")
        .split_whitespace()
        .map(String::from)
        .collect();
    let out = PathBuf::from(env("TTA_OUT", "runs/tta"));
    let seeds: u64 = env("TTA_SEEDS", "3").parse().expect("TTA_SEEDS: a count");
    let label = if flags.is_empty() {
        "defaults".to_string()
    } else {
        flags.join("_").replace(['-', ' '], "")
    };
    let reference_flags: Vec<String> = REFERENCE.iter().map(|s| s.to_string()).collect();
    println!(
        "| model | seed | reference s | candidate s | ratio | reference test m | candidate test m |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|");
    for model in env("TTA_MODELS", "s").split(',') {
        for seed in 0..seeds {
            let reference = out.join(format!("reference-{model}-{seed}"));
            let candidate = out.join(format!("{label}-{model}-{seed}"));
            let ref_test = train(&reference, model, seed, &reference_flags);
            let cand_test = train(&candidate, model, seed, &flags);
            let ref_curve = curve(&reference);
            let best = ref_curve.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
            let reach = |c: &[(f64, f64)]| c.iter().find(|p| p.1 <= 1.05 * best).map(|p| p.0);
            let (r, c) = (reach(&ref_curve), reach(&curve(&candidate)));
            let show = |s: Option<f64>| s.map_or("not reached".into(), |s| format!("{s:.0}"));
            let ratio = match (r, c) {
                (Some(r), Some(c)) => format!("{:.2}", c / r),
                _ => "-".into(),
            };
            println!(
                "| {model} | {seed} | {} | {} | {ratio} | {ref_test:.3} | {cand_test:.3} |",
                show(r),
                show(c)
            );
        }
    }
}
