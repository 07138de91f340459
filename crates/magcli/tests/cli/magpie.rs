//! `--building csl|talbot|loomis` without `--data`: the default MagPIE folder
//! (`data/magpie/`, or `MAGLOC_MAGPIE_DIR`), and what the error says when it is empty.
use predicates::prelude::*;

use crate::common::{magcli, ok_json, tiny_config};

#[test]
fn magpie_building_without_a_copy_says_where_to_put_it() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("magpie");
    magcli()
        .env("MAGLOC_MAGPIE_DIR", &empty)
        .args(["info", "--building", "csl"])
        .assert()
        .code(2)
        .stderr(
            predicate::str::contains(empty.display().to_string())
                .and(predicate::str::contains("csl/handheld/Output_mag1.txt"))
                .and(predicate::str::contains("MAGLOC_MAGPIE_DIR"))
                .and(predicate::str::contains("--data PATH"))
                .and(predicate::str::contains("sim-csl")),
        );
    // Without the variable the default place is named, relative to the current folder.
    magcli()
        .env_remove("MAGLOC_MAGPIE_DIR")
        .current_dir(dir.path())
        .args(["train", "--building", "loomis", "--features", "inv"])
        .assert()
        .code(2)
        .stderr(
            predicate::str::contains("data/magpie")
                .and(predicate::str::contains("loomis/handheld/Output_mag1.txt")),
        );
}

#[test]
fn magpie_building_is_found_in_the_default_folder() {
    // A synthetic building written in the MagPIE layout, renamed as MagPIE's Loomis.
    let dir = tempfile::tempdir().unwrap();
    let generated = dir.path().join("generated");
    magcli()
        .args(["synth", "--preset", "sim-csl", "--out"])
        .arg(&generated)
        .assert()
        .success();
    let magpie = dir.path().join("data").join("magpie");
    std::fs::create_dir_all(&magpie).unwrap();
    std::fs::rename(generated.join("sim-csl"), magpie.join("loomis")).unwrap();

    let v = ok_json(magcli().env("MAGLOC_MAGPIE_DIR", &magpie).args([
        "info",
        "--json",
        "--building",
        "loomis",
    ]));
    assert_eq!(v["dataset"], "magpie", "{v}");
    assert!(v["traces"].as_u64().is_some_and(|n| n >= 10), "{v}");

    // The user's example, from the folder holding data/magpie/.
    let run = dir.path().join("run");
    let m = ok_json(
        magcli()
            .env_remove("MAGLOC_MAGPIE_DIR")
            .current_dir(dir.path())
            .args([
                "train",
                "--building",
                "loomis",
                "--features",
                "inv",
                "--json",
            ])
            .arg("--config")
            .arg(tiny_config(dir.path()))
            .arg("--out")
            .arg(&run),
    );
    assert!(m["test_mae_m"].is_f64(), "{m}");
    let job: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("job.json")).unwrap()).unwrap();
    assert_eq!(job["data"], "data/magpie", "{job}");
    assert_eq!(job["building"], "loomis", "{job}");
}
