//! `--help` of every command, against snapshots.
use crate::common::magcli;

/// Every subcommand (`export` is in every build; without the `onnx` feature it says how to
/// rebuild when run).
const COMMANDS: [&str; 12] = [
    "", "info", "synth", "prep", "train", "sweep", "eval", "predict", "plot", "bench", "pf",
    "export",
];

#[test]
fn the_first_help_line_lists_the_commands_help_lists_but_the_later_stages() {
    let out = magcli().arg("--help").output().expect("run magcli");
    let text = String::from_utf8_lossy(&out.stdout);
    let listed: Vec<&str> = text
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|n| !["pf", "export", "help"].contains(n))
        .collect();
    let first = text.lines().next().unwrap_or_default();
    assert_eq!(
        first,
        format!("magloc command line: {}", listed.join(", ")),
        "{text}"
    );
    // The line the issues name (a contract).
    assert_eq!(
        first,
        "magloc command line: info, synth, prep, train, sweep, eval, predict, plot, bench"
    );
}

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
