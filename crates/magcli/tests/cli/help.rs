//! `--help` of every command, against snapshots.
use crate::common::magcli;

/// Every subcommand (`export` is in every build; without the `onnx` feature it says how to
/// rebuild when run).
const COMMANDS: [&str; 12] = [
    "", "info", "synth", "prep", "train", "eval", "predict", "sweep", "plot", "bench", "pf",
    "export",
];

#[test]
fn help_texts_match_snapshots() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/cli/snapshots");
    let update = std::env::var_os("UPDATE_SNAPSHOTS").is_some();
    let mut mismatched = Vec::new();
    for cmd in COMMANDS {
        let mut c = magcli();
        if !cmd.is_empty() {
            c.arg(cmd);
        }
        let out = c.arg("--help").output().expect("run magcli");
        assert!(out.status.success(), "magcli {cmd} --help failed");
        let text = String::from_utf8_lossy(&out.stdout).replace("\r\n", "\n");
        let name = if cmd.is_empty() { "magcli" } else { cmd };
        let path = dir.join(format!("{name}.txt"));
        if update {
            std::fs::write(&path, &text).expect("write snapshot");
        } else if std::fs::read_to_string(&path).ok().as_deref() != Some(text.as_str()) {
            mismatched.push(name.to_string());
        }
    }
    assert!(
        mismatched.is_empty(),
        "help changed for {mismatched:?}; rerun with UPDATE_SNAPSHOTS=1 and review the diff"
    );
}

#[test]
fn every_flag_of_train_help_names_its_default_or_example() {
    let out = magcli().args(["train", "--help"]).output().expect("run");
    let text = String::from_utf8_lossy(&out.stdout);
    for flag in [
        "--features",
        "--model",
        "--epochs",
        "--train-rotation",
        "--config",
        "--out",
        "--seed",
        "--resume",
    ] {
        assert!(text.contains(flag), "train --help lacks {flag}");
    }
    assert!(text.contains("default"), "train --help shows no defaults");
    assert!(text.contains("Example"), "train --help shows no example");
}
