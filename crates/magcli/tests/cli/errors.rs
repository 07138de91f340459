//! Bad usage and bad input: exit code 2 and a message that says what to fix.
use predicates::prelude::*;

use crate::common::{magcli, shared_dir, tiny_config};

#[test]
fn unknown_flag_is_exit_2() {
    magcli()
        .args(["train", "--no-such-flag"])
        .assert()
        .code(2)
        .stderr(predicate::str::contains("--no-such-flag"));
}

#[test]
fn missing_data_path_is_exit_2_naming_it() {
    magcli()
        .args(["info", "--data", "/nonexistent/magloc-data"])
        .assert()
        .code(2)
        .stderr(predicate::str::contains("/nonexistent/magloc-data"));
}

#[test]
fn wrong_format_is_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("walk.txt");
    std::fs::write(&f, "this is not a trace\n1 2 3\n").unwrap();
    magcli()
        .args(["info", "--format", "ilc", "--data"])
        .arg(&f)
        .assert()
        .code(2)
        .stderr(predicate::str::contains("walk.txt"));
}

#[test]
fn unknown_toml_key_is_exit_2_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.toml");
    std::fs::write(&p, "epochs = 3\nlearning_rate = 0.1\n").unwrap();
    magcli()
        .args([
            "train",
            "--building",
            "sim-csl",
            "--features",
            "inv",
            "--config",
        ])
        .arg(&p)
        .assert()
        .code(2)
        .stderr(predicate::str::contains("learning_rate"));
}

#[test]
fn bad_feature_name_lists_allowed_values() {
    magcli()
        .args(["train", "--building", "sim-csl", "--features", "xyz"])
        .assert()
        .code(2)
        .stderr(predicate::str::contains("inv").and(predicate::str::contains("raw")));
}

#[test]
fn bad_rotation_spec_is_exit_2() {
    let cfg = tiny_config(shared_dir());
    magcli()
        .args([
            "train",
            "--building",
            "sim-csl",
            "--features",
            "raw",
            "--train-rotation",
            "spin:5",
            "--config",
        ])
        .arg(cfg)
        .assert()
        .code(2)
        .stderr(predicate::str::contains("random"));
}

#[test]
fn magpie_building_without_data_explains_itself() {
    magcli()
        .args(["info", "--building", "csl"])
        .assert()
        .code(2)
        .stderr(predicate::str::contains("--data"));
}

#[test]
fn not_a_run_directory_is_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    magcli()
        .args(["eval", "--model"])
        .arg(dir.path())
        .assert()
        .code(2);
}
