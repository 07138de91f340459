//! Bad usage and bad input: exit code 2 and a message that says what to fix.

use crate::common::{shared_dir, tiny_config, usage_error, write_file};

/// `magcli train --building sim-csl` followed by `args` must exit with 2 and name every one
/// of `needles`.
fn train_usage_error(args: &[&str], needles: &[&str]) {
    usage_error(
        &[&["train", "--building", "sim-csl"][..], args].concat(),
        needles,
    );
}

#[test]
fn unknown_flag_is_exit_2() {
    usage_error(&["train", "--no-such-flag"], &["--no-such-flag"]);
}

#[test]
fn missing_data_path_is_exit_2_naming_it() {
    usage_error(
        &["info", "--data", "/nonexistent/magloc-data"],
        &["/nonexistent/magloc-data"],
    );
}

#[test]
fn wrong_format_is_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let f = write_file(dir.path(), "walk.txt", "this is not a trace\n1 2 3\n");
    let f = f.to_str().unwrap();
    usage_error(&["info", "--format", "ilc", "--data", f], &["walk.txt"]);
}

#[test]
fn unknown_toml_key_is_exit_2_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let p = write_file(dir.path(), "bad.toml", "epochs = 3\nlearning_rate = 0.1\n");
    train_usage_error(
        &["--features", "inv", "--config", p.to_str().unwrap()],
        &["learning_rate"],
    );
}

#[test]
fn bad_field_level_lists_the_levels() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("b");
    let args = [
        "synth",
        "--preset",
        "sim-csl",
        "--field-level",
        "rough",
        "--out",
    ];
    usage_error(
        &[&args[..], &[out.to_str().unwrap()]].concat(),
        &["--field-level", "knee-height, near-floor"],
    );
    assert!(!out.exists(), "nothing is written on a usage error");
}

#[test]
fn a_sweep_refuses_one_init_from_for_all_its_networks() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = write_file(
        dir.path(),
        "warm.toml",
        "epochs = 1\ninit_from = \"runs/x\"\n",
    );
    let out = dir.path().join("sweep");
    let args = [
        "sweep",
        "--building",
        "sim-csl",
        "--sigmas",
        "0",
        "--config",
    ];
    usage_error(
        &[
            &args[..],
            &[cfg.to_str().unwrap(), "--out", out.to_str().unwrap()],
        ]
        .concat(),
        &["init_from", "--warm-start"],
    );
}

#[test]
fn bad_feature_name_lists_allowed_values() {
    train_usage_error(&["--features", "xyz"], &["inv", "raw"]);
}

#[test]
fn bad_rotation_spec_is_exit_2() {
    let cfg = tiny_config(shared_dir());
    let cfg = cfg.to_str().unwrap();
    let args = [
        "--features",
        "raw",
        "--train-rotation",
        "spin:5",
        "--config",
        cfg,
    ];
    train_usage_error(&args, &["random"]);
}

#[test]
fn bad_augment_spec_is_exit_2_naming_the_key() {
    let cfg = tiny_config(shared_dir());
    let cfg = cfg.to_str().unwrap();
    for (spec, says) in [
        ("speed=2", "stretch, offset, gain"),
        ("stretch=0.9", "stretch"),
    ] {
        let args = ["--features", "inv", "--augment", spec, "--config", cfg];
        train_usage_error(&args, &[says]);
    }
}

#[test]
fn magpie_building_without_data_explains_itself() {
    usage_error(
        &["info", "--building", "csl"],
        &["--data", "MAGLOC_MAGPIE_DIR"],
    );
}

#[test]
fn not_a_run_directory_is_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    usage_error(&["eval", "--model", dir.path().to_str().unwrap()], &[]);
}
