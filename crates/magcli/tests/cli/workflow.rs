//! The whole workflow on small synthetic data: synth -> info, prep, train -> predict -> eval,
//! plot, sweep, bench.
use std::path::PathBuf;
use std::sync::OnceLock;

use predicates::prelude::*;

use crate::common::{magcli, ok, ok_json, shared_dir, tiny_config, write_file};

/// A tiny model trained once on sim-csl (`inv` features), shared by the tests below.
fn tiny_run() -> &'static PathBuf {
    static RUN: OnceLock<PathBuf> = OnceLock::new();
    RUN.get_or_init(|| {
        let run = shared_dir().join("run-inv");
        let cfg = tiny_config(shared_dir());
        let m = ok_json(
            magcli()
                .args("train --building sim-csl --features inv --json --config".split(' '))
                .arg(&cfg)
                .arg("--out")
                .arg(&run),
        );
        for key in [
            "test_mae_m",
            "test_median_m",
            "test_p90_m",
            "mean_guess_mae_m",
            "epochs",
            "train_seconds",
        ] {
            assert!(m.get(key).is_some(), "metrics lack {key}: {m}");
        }
        // sim-csl's automatic split has validation traces, so the run has an uncertainty
        // head and its test calibration is reported.
        let u = &m["uncertainty"]["head"];
        for key in ["inside_68", "inside_95"] {
            let v = u[key].as_f64().unwrap_or_else(|| panic!("no {key}: {m}"));
            assert!((0.0..=1.0).contains(&v), "{m}");
        }
        assert!(u["inside_95"].as_f64() >= u["inside_68"].as_f64(), "{m}");
        assert!(u["median_sd_m"].as_f64().is_some_and(|s| s > 0.0), "{m}");
        assert!(m["uncertainty"]["constant"]["mean_nll"].is_f64(), "{m}");
        run
    })
}

/// Runs `magcli <args> --out <shared dir>/<name>`, then `magcli info` on the data folder it
/// wrote; returns the folder and info's JSON.
fn data_folder(args: &[&str], name: &str) -> (PathBuf, serde_json::Value) {
    let out = shared_dir().join(name);
    ok(magcli().args(args).arg("--out").arg(&out));
    let info = ok_json(magcli().args(["info", "--json", "--data"]).arg(&out));
    (out, info)
}

#[test]
fn synth_writes_magpie_layout_that_info_reads() {
    let (out, v) = data_folder(&["synth", "--preset", "sim-csl"], "synth-csl");
    assert!(out.join("building.json").exists() && out.join("map.png").exists());
    for key in ["traces", "samples", "minutes", "distance_m", "rate_hz"] {
        assert!(v.get(key).is_some(), "info lacks {key}");
    }
    assert!(v["traces"].as_u64().unwrap() >= 10);
    assert!((v["rate_hz"].as_f64().unwrap() - 50.0).abs() < 0.5);
}

#[test]
fn a_survey_written_to_disk_keeps_its_preset_and_its_by_path_split() {
    // A short survey: the config changes one key, the rest stays sim-csl-paths'. Its paths
    // cover the building whatever `minutes` says, so this is the floor: 4 paths x 2
    // directions x 3 trials (`min_trials`), 24 walks of about 19 min (sim-loomis-paths'
    // floor is over 50 min). MagPIE's rule would split them 15/5/4, by path 8/8/8.
    let cfg = write_file(
        shared_dir(),
        "short-survey.toml",
        "[survey]\nminutes = 2.0\n",
    );
    let out = shared_dir().join("synth-csl-paths");
    let printed = ok(magcli()
        .args(["synth", "--preset", "sim-csl-paths", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&out));
    // The steady hold's statistics: one line with the trial-to-trial spread of each angle.
    let printed = String::from_utf8_lossy(&printed.stdout);
    let hold = printed
        .lines()
        .find(|l| l.starts_with("hold over 24 trials"))
        .unwrap_or_else(|| panic!("no hold line in {printed}"));
    assert!(hold.contains("trial-to-trial spread"), "{hold}");
    assert!(
        out.join("sim-csl-paths/handheld/magloc-trials.json")
            .exists()
    );
    // `auto` (no --split) splits the files by path, as the building generated in memory.
    let split_of = |name: &str, split: &[&str]| {
        let cache = shared_dir().join(name);
        ok(magcli()
            .arg("prep")
            .args(split)
            .arg("--data")
            .arg(&out)
            .arg("--out")
            .arg(&cache));
        std::fs::read_to_string(cache.join("split.json")).unwrap()
    };
    let manifest = split_of("prep-csl-paths", &["--split", "by-path"]);
    for id in ["sim-csl-paths/p00-fwd-t0", "sim-csl-paths/p00-rev-t0"] {
        assert!(manifest.contains(id), "{id} not in {manifest}");
    }
    assert_eq!(split_of("prep-csl-paths-auto", &[]), manifest);
}

#[test]
fn a_field_level_is_written_to_synth_toml_which_makes_the_same_data_again() {
    // A short survey at the `knee-height` field level; its synth.toml, given back as the
    // config, writes the same files (the level's sources are in it, and the seed in its
    // header).
    let cfg = write_file(
        shared_dir(),
        "level-survey.toml",
        "[survey]\nminutes = 2.0\n",
    );
    let first = shared_dir().join("synth-knee-height");
    ok(magcli()
        .args([
            "synth",
            "--preset",
            "sim-csl-paths",
            "--field-level",
            "knee-height",
        ])
        .arg("--config")
        .arg(&cfg)
        .arg("--out")
        .arg(&first));
    let written = std::fs::read_to_string(first.join("synth.toml")).unwrap();
    assert!(
        written.contains("[field.doors]") && written.contains("--seed 206643223"),
        "{written}"
    );
    let again = shared_dir().join("synth-knee-height-again");
    ok(magcli()
        .args([
            "synth",
            "--preset",
            "sim-csl-paths",
            "--seed",
            "206643223",
            "--config",
        ])
        .arg(first.join("synth.toml"))
        .arg("--out")
        .arg(&again));
    let trials = "sim-csl-paths/handheld";
    for f in ["Output_mag0.txt", "Output_gt5.txt", "magloc-trials.json"] {
        let read = |d: &std::path::Path| std::fs::read(d.join(trials).join(f)).unwrap();
        assert!(read(&first) == read(&again), "{f} differs");
    }
    // Without the level the field differs.
    let today = shared_dir().join("synth-today");
    ok(magcli()
        .args(["synth", "--preset", "sim-csl-paths", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&today));
    let mag = |d: &std::path::Path| std::fs::read(d.join(trials).join("Output_mag0.txt")).unwrap();
    assert!(mag(&today) != mag(&first));
}

#[test]
fn sweep_seeds_redraw_the_split_with_no_trial_in_two_sets() {
    // The short survey (24 walks: 4 paths x 2 directions x 3 trials) on disk, swept over
    // two seeds: each seed's network keeps the split it was trained on in its split.json.
    let cfg = write_file(
        shared_dir(),
        "seeds-survey.toml",
        "[survey]\nminutes = 2.0\n",
    );
    let data = shared_dir().join("synth-csl-paths-seeds");
    ok(magcli()
        .args(["synth", "--preset", "sim-csl-paths", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&data));
    let out = shared_dir().join("sweep-seeds");
    ok(magcli()
        .args("sweep --scenarios test --sigmas 0 --features inv --seeds 2 --data".split(' '))
        .arg(data.join("sim-csl-paths"))
        .arg("--config")
        .arg(tiny_config(shared_dir()))
        .arg("--out")
        .arg(&out));
    let split_of = |seed: u64| -> serde_json::Value {
        let dirs: Vec<PathBuf> = std::fs::read_dir(out.join("models"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| {
                let name = p.file_name().unwrap().to_string_lossy().into_owned();
                name.contains(&format!("-s{seed}-"))
            })
            .collect();
        assert_eq!(dirs.len(), 1, "one network of seed {seed}: {dirs:?}");
        serde_json::from_str(&std::fs::read_to_string(dirs[0].join("split.json")).unwrap()).unwrap()
    };
    let (a, b) = (split_of(0), split_of(1));
    assert_ne!(a, b, "the two seeds drew the same split");
    for s in [&a, &b] {
        let mut seen = std::collections::BTreeSet::new();
        for part in ["train", "val", "test"] {
            for id in s[part].as_array().unwrap() {
                assert!(
                    seen.insert(id.as_str().unwrap().to_string()),
                    "{id} twice in {s}"
                );
            }
        }
        assert_eq!(seen.len(), 24, "{s}");
    }
}

#[test]
fn train_writes_a_complete_run_directory() {
    let run = tiny_run();
    for f in [
        "config.json",
        "weights.bpk",
        "meta.json",
        "metrics.json",
        "run.json",
        "job.json",
        "split.json",
        "log.txt",
        "test_errors.csv",
        "uncertainty.json",
    ] {
        assert!(run.join(f).exists(), "run dir lacks {f}");
    }
    let rec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("run.json")).unwrap()).unwrap();
    assert!(
        rec["data"]["fingerprint"]
            .as_str()
            .is_some_and(|s| s.len() == 64)
    );
    assert!(rec["seed"].is_u64());
}

/// `--numerics reproducible` and `--epoch-stride` are recorded in the run (train.json, and
/// the network's config.json, from which eval computes in the same mode); two runs write
/// the same weights, and eval gives the training's test figure.
#[test]
fn reproducible_numerics_and_moving_windows_are_recorded_and_repeat() {
    let cfg = write_file(
        shared_dir(),
        "repro.toml",
        "epochs = 2\nbatch_size = 32\nepoch_stride = 400\ntest_stride = 200\n\
         [[layers]]\nfilters = 4\nkernel = 3\ndilation = 1\n",
    );
    let train = |name: &str| {
        let run = shared_dir().join(name);
        let m = ok_json(
            magcli()
                .args(
                    "train --building sim-csl --features raw --json --numerics reproducible"
                        .split(' '),
                )
                .args(["--config"])
                .arg(&cfg)
                .arg("--out")
                .arg(&run),
        );
        (run, m)
    };
    let ((a, ma), (b, mb)) = (train("repro-a"), train("repro-b"));
    assert_eq!(ma["test_mae_m"], mb["test_mae_m"], "{ma} / {mb}");
    let bytes = |run: &PathBuf| std::fs::read(run.join("weights.bpk")).unwrap();
    assert!(bytes(&a) == bytes(&b), "weights.bpk differ");
    let json = |run: &PathBuf, f: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(run.join(f)).unwrap()).unwrap()
    };
    let t = json(&a, "train.json");
    assert_eq!(
        (t["numerics"].as_str(), t["epoch_stride"].as_u64()),
        (Some("reproducible"), Some(400)),
        "{t}"
    );
    let c = json(&a, "config.json");
    assert_eq!(c["network"]["numerics"], "reproducible", "{c}");
    let e = ok_json(magcli().args(["eval", "--json", "--model"]).arg(&a));
    assert_eq!(e["test_mae_m"], ma["test_mae_m"], "eval {e} / train {ma}");
}

#[test]
fn eval_reports_metrics_and_rejects_feature_mismatch() {
    let run = tiny_run();
    let v = ok_json(
        magcli()
            .args(["eval", "--json", "--rotation", "random:10", "--model"])
            .arg(run),
    );
    assert!(v["test_mae_m"].as_f64().is_some_and(|x| x > 0.0));
    assert!(v.get("mean_guess_mae_m").is_some());
    magcli()
        .args(["eval", "--features", "raw", "--model"])
        .arg(run)
        .assert()
        .code(2)
        .stderr(predicate::str::contains("feature mismatch"));
}

#[test]
fn predict_writes_positions_with_truth() {
    let run = tiny_run();
    let data = shared_dir().join("predict-data");
    magcli()
        .args(["synth", "--preset", "sim-csl", "--seed", "5", "--out"])
        .arg(&data)
        .assert()
        .success();
    let out = shared_dir().join("positions.csv");
    magcli()
        .args(["predict", "--model"])
        .arg(run)
        .arg("--data")
        .arg(&data)
        .arg("--out")
        .arg(&out)
        .assert()
        .success();
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("trace,t_s,x,y,x_true,y_true,error_m"));
    assert!(lines.count() > 10);
    let png = shared_dir().join("traj.png");
    magcli()
        .args(["plot", "trajectory", "--input"])
        .arg(&out)
        .arg("--out")
        .arg(&png)
        .assert()
        .success();
    assert!(std::fs::metadata(&png).unwrap().len() > 1000);
}

#[test]
fn predict_localizes_a_csv_recording_without_ground_truth_and_eval_refuses_it() {
    let run = tiny_run();
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("live.csv");
    let mut text = String::from("t,mx,my,mz,ax,ay,az\n");
    for i in 0..600 {
        let t = i as f64 / 50.0;
        text.push_str(&format!(
            "{t},{},{},-45,0.1,0.2,9.8\n",
            20.0 + (t * 2.0).sin(),
            3.0 + (t * 0.7).cos()
        ));
    }
    std::fs::write(&data, text).unwrap();
    let out = dir.path().join("pos.csv");
    magcli()
        .args(["predict", "--model"])
        .arg(run)
        .arg("--data")
        .arg(&data)
        .arg("--out")
        .arg(&out)
        .assert()
        .success();
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("trace,t_s,x,y,x_true,y_true,error_m"));
    let rows: Vec<&str> = lines.collect();
    assert!(rows.len() > 5, "{text}");
    for r in rows {
        let f: Vec<&str> = r.split(',').collect();
        assert_eq!(f.len(), 7, "{r}");
        assert!(
            f[2].parse::<f64>().is_ok() && f[3].parse::<f64>().is_ok(),
            "{r}"
        );
        assert_eq!(&f[4..], ["", "", ""], "no truth, no error: {r}");
    }
    magcli()
        .args(["eval", "--model"])
        .arg(run)
        .arg("--data")
        .arg(&data)
        .assert()
        .code(2)
        .stderr(predicate::str::contains("no ground-truth positions"));
}

#[test]
fn predict_stream_answers_as_samples_arrive() {
    let run = tiny_run();
    let mut input = String::from("t,mx,my,mz,ax,ay,az\n");
    for i in 0..450 {
        let t = i as f64 / 50.0;
        input.push_str(&format!(
            "{t},{},{},-45,0.1,0.2,9.8\n",
            20.0 + (t * 2.0).sin(),
            3.0
        ));
    }
    let o = ok(magcli()
        .args(["predict", "--stream", "--stride", "50", "--model"])
        .arg(run)
        .write_stdin(input));
    let text = String::from_utf8_lossy(&o.stdout);
    // A full window after 200 samples, then one every 50: samples 200, 250, ..., 450.
    assert_eq!(text.lines().count(), 1 + 6, "{text}");
}

#[test]
fn plot_cdf_of_test_errors() {
    let run = tiny_run();
    let png = shared_dir().join("cdf.svg");
    magcli()
        .args(["plot", "cdf", "--input"])
        .arg(run.join("test_errors.csv"))
        .arg("--out")
        .arg(&png)
        .assert()
        .success();
    assert!(std::fs::read_to_string(&png).unwrap().contains("<svg"));
}

#[test]
fn prep_npy_writes_the_windows_training_sees() {
    let out = shared_dir().join("prep-csl-npy");
    ok(magcli()
        .args(["prep", "--building", "sim-csl", "--npy", "--out"])
        .arg(&out));
    let npy = out.join("npy");
    // The windows training cuts: the cache's traces, the default pipeline, W = 200 at a
    // stride of 20 on the split's training traces, in split order.
    let traces = magcore::cache::read_traces(&out.join("traces.trc")).unwrap();
    let ids: Vec<String> = traces
        .iter()
        .map(|t| magcore::pipeline::trace_id(&t.meta))
        .collect();
    let manifest = std::fs::read_to_string(out.join("split.json")).unwrap();
    let split = magcore::split::Split::from_manifest(&manifest, &ids, "split.json").unwrap();
    let window = magnet_model::TrainConfig::DEFAULT_WINDOW;
    for f in [magcore::FeatureSet::Inv, magcore::FeatureSet::Raw] {
        let pipeline = magcore::pipeline::Pipeline {
            features: f,
            ..Default::default()
        };
        let prepared: Vec<_> = traces
            .iter()
            .map(|t| pipeline.prepare(t).unwrap())
            .collect();
        let set = pipeline
            .sequences(&prepared, &magcore::rotation::RotationSpec::None, 0)
            .unwrap();
        for (part, list) in [("train", &split.train), ("test", &split.test)] {
            let refs = set.windows(window, Some(list));
            let x: ndarray::Array3<f32> =
                ndarray_npy::read_npy(npy.join(format!("{part}_{}_windows.npy", f.name())))
                    .unwrap();
            assert_eq!(x.shape(), &[refs.len(), f.channels(), 200]);
            assert!(refs.len() > 50, "{part}: {}", refs.len());
            assert_eq!(x, set.windows_array(&refs, 200), "{part} {}", f.name());
            let y: ndarray::Array2<f64> =
                ndarray_npy::read_npy(npy.join(format!("{part}_targets.npy"))).unwrap();
            assert_eq!(y, set.targets_array(&refs));
        }
    }
    let index: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(npy.join("index.json")).unwrap()).unwrap();
    assert_eq!(index["window"]["stride"], 20);
}

#[test]
fn prep_cache_is_read_by_train() {
    let (cache, _) = data_folder(&["prep", "--building", "sim-csl"], "prep-csl");
    assert!(cache.join("prep.json").exists() && cache.join("split.json").exists());
    let cfg = tiny_config(shared_dir());
    let run = shared_dir().join("run-prep");
    ok(magcli()
        .args(["train", "--features", "raw", "--json", "--data"])
        .arg(&cache)
        .arg("--config")
        .arg(&cfg)
        .arg("--out")
        .arg(&run));
    // The run used the cache's split manifest.
    assert_eq!(
        std::fs::read_to_string(run.join("split.json")).unwrap(),
        std::fs::read_to_string(cache.join("split.json")).unwrap()
    );
}

/// Runs a two-angle sweep of sim-csl with the tiny config into `out`; returns its sweep.csv.
fn small_sweep(out: &std::path::Path, scenarios: &str, jobs: &str) -> String {
    magcli()
        .args([
            "sweep",
            "--building",
            "sim-csl",
            "--sigmas",
            "0,10",
            "--scenarios",
            scenarios,
            "--jobs",
            jobs,
            "--config",
        ])
        .arg(tiny_config(shared_dir()))
        .arg("--out")
        .arg(out)
        .assert()
        .success();
    std::fs::read_to_string(out.join("sweep.csv")).expect("sweep.csv written")
}

/// Three units on two workers: the worker left without a unit pauses the training still
/// running, which continues from its checkpoint on both cores ("continuing on more
/// threads" in the log, when the timing makes it happen: the pause comes whenever the last
/// unit is still training as the other worker finishes). The figures and weights equal a
/// serial sweep's either way.
#[test]
fn a_sweeps_last_training_takes_the_free_cores_to_the_same_figures() {
    let cfg = write_file(
        shared_dir(),
        "handover.toml",
        "epochs = 6\nbatch_size = 32\nmax_train_windows = 4000\ntest_stride = 200\n\
         [[layers]]\nfilters = 8\nkernel = 3\ndilation = 1\n\
         [[layers]]\nfilters = 8\nkernel = 3\ndilation = 4\n",
    );
    let sweep = |name: &str, jobs: &str| {
        let out = shared_dir().join(name);
        let run = ok(magcli()
            .args(
                "sweep --building sim-csl --sigmas 0,10 --scenarios test,fix -v --jobs".split(' '),
            )
            .arg(jobs)
            .arg("--config")
            .arg(&cfg)
            .arg("--out")
            .arg(&out));
        let log = String::from_utf8_lossy(&run.stderr).into_owned();
        (out, log)
    };
    let ((two, log), (one, _)) = (sweep("handover-2", "2"), sweep("handover-1", "1"));
    eprintln!(
        "handed over: {}",
        log.contains("continuing on more threads")
    );
    let read = |p: PathBuf| std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    assert!(read(two.join("sweep.csv")) == read(one.join("sweep.csv")));
    let models = std::fs::read_dir(one.join("models")).unwrap();
    let mut n = 0;
    for m in models {
        let name = m.unwrap().file_name();
        let w = |d: &PathBuf| read(d.join("models").join(&name).join("weights.bpk"));
        assert!(w(&one) == w(&two), "{name:?}: weights differ");
        n += 1;
    }
    assert_eq!(n, 3, "three networks");
}

/// `magcli sweep` of raw `test+train` at σ = 10° only (its unrotated network is then no
/// measurement), with `extra` flags; returns the model folders' names.
fn test_train_sweep(out: &std::path::Path, extra: &[&str]) -> Vec<String> {
    ok(magcli()
        .args(["sweep", "--building", "sim-csl", "--sigmas", "10"])
        .args([
            "--scenarios",
            "test+train",
            "--features",
            "raw",
            "--jobs",
            "2",
        ])
        .args(extra)
        .arg("--config")
        .arg(tiny_config(shared_dir()))
        .arg("--out")
        .arg(out));
    let mut names: Vec<String> = std::fs::read_dir(out.join("models"))
        .expect("the sweep's models folder")
        .map(|e| {
            e.expect("a folder entry")
                .file_name()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    names.sort();
    names
}

#[test]
fn a_warm_started_sweep_trains_the_unrotated_network_first_and_begins_from_it() {
    let warm = shared_dir().join("sweep-warm");
    let names = test_train_sweep(&warm, &["--warm-start"]);
    // The source, trained though no row needs it, and the warm network.
    assert_eq!(names.len(), 2, "{names:?}");
    let (source, rotated) = (&names[0], &names[1]);
    assert!(source.starts_with("raw-s-none-s0-") && rotated.starts_with("raw-s-random_10"));
    let train: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(warm.join("models").join(rotated).join("train.json")).unwrap(),
    )
    .unwrap();
    let init = train["init_from"].as_str().unwrap_or_default();
    assert!(init.ends_with(source.as_str()), "init_from {init}");
    let csv = std::fs::read_to_string(warm.join("sweep.csv")).unwrap();
    assert_eq!(
        csv.lines()
            .filter(|l| l.starts_with("test+train,raw,"))
            .count(),
        3,
        "{csv}"
    );
    // Cold, the rotated network is another unit (and no unrotated one is trained).
    let cold = test_train_sweep(&shared_dir().join("sweep-cold"), &[]);
    assert_eq!(cold.len(), 1, "{cold:?}");
    assert!(cold[0].starts_with("raw-s-random_10") && cold[0] != *rotated);
}

/// The rows of `csv` whose scenario is `scenario`, without that first column, sorted.
fn rows_of(csv: &str, scenario: &str) -> Vec<String> {
    let mut v: Vec<String> = csv
        .lines()
        .filter_map(|l| l.strip_prefix(&format!("{scenario},")).map(String::from))
        .collect();
    v.sort();
    v
}

#[test]
fn a_second_scenario_reuses_the_unrotated_networks_rows_without_their_weights() {
    let out = shared_dir().join("sweep-reuse");
    let first = small_sweep(&out, "test", "2");
    // The weights are a cache: without them, `test+train` still needs no unrotated network.
    std::fs::remove_dir_all(out.join("models")).unwrap();
    let both = small_sweep(&out, "test,test+train", "2");
    let trained: Vec<String> = std::fs::read_dir(out.join("models"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        trained.len(),
        1,
        "only raw under the 10° rotation: {trained:?}"
    );
    assert!(trained[0].starts_with("raw-s-random_10"), "{trained:?}");
    assert_eq!(rows_of(&both, "test"), rows_of(&first, "test"));
    // The reused rows are those a sweep computes from nothing.
    let fresh = small_sweep(&shared_dir().join("sweep-reuse-fresh"), "test+train", "2");
    let reused = rows_of(&both, "test+train");
    assert_eq!(reused, rows_of(&fresh, "test+train"));
    // inv at both σ and raw at 0 (3 x 3 rows) are the `test` rows relabelled.
    let unrotated = |rows: Vec<String>| -> Vec<String> {
        rows.into_iter()
            .filter(|r| r.starts_with("inv,") || r.split(',').nth(2) == Some("0"))
            .collect()
    };
    let same = unrotated(rows_of(&first, "test"));
    assert_eq!(same.len(), 9, "{same:?}");
    assert_eq!(unrotated(reused.clone()), same);
    assert_eq!(reused.len(), 12, "{reused:?}");
}

#[test]
fn small_sweep_writes_csv_thresholds_and_plots() {
    let out = shared_dir().join("sweep");
    let csv = small_sweep(&out, "test,fix,axes", "2");
    assert_eq!(
        csv.lines().next(),
        Some(
            "scenario,features,model,sigma,seed,mae_m,median_m,p90_m,n_windows,mae_lo,mae_hi,epochs"
        )
    );
    // Every network row has its bootstrap interval and its epochs; baselines no epochs.
    for l in csv.lines().skip(1) {
        let f: Vec<&str> = l.split(',').collect();
        let num = |i: usize| f[i].parse::<f64>().unwrap();
        assert!(num(9) <= num(5) && num(5) <= num(10), "{l}");
        assert_eq!(f[11].is_empty(), f[2] != "s", "{l}");
    }
    // 2 scenarios x 2 features x 2 sigmas x (MagNetS, k-NN, mean-position guess).
    assert_eq!(csv.lines().count(), 1 + 24, "{csv}");
    for model in ["s", "knn", "guess"] {
        let n = csv
            .lines()
            .filter(|l| l.split(',').nth(2) == Some(model))
            .count();
        assert_eq!(n, 8, "{model} rows in {csv}");
    }
    let t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("threshold.json")).unwrap())
            .unwrap();
    assert!(
        t["inv_rotation_max_feature_diff"].as_f64().unwrap() < 1e-3,
        "{t}"
    );
    assert!(out.join("axes.csv").exists() && out.join("sweep_test.png").exists());
    let md = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        md.contains("## `knn`") && md.contains("| fix | raw |"),
        "{md}"
    );
    // A second run reuses every trained model and row, and computes the same thresholds
    // (from the units' exact numbers, not sweep.csv's printed ones).
    assert_eq!(small_sweep(&out, "test,fix", "2"), csv);
    let again: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("threshold.json")).unwrap())
            .unwrap();
    assert_eq!(again["thresholds"], t["thresholds"]);
    // Another recipe into the same folder is refused (its rows would stay beside the new
    // ones), naming the setting, and leaves the record and the rows as they were.
    let record = std::fs::read(out.join("run.json")).unwrap();
    magcli()
        .args(["sweep", "--building", "sim-csl", "--sigmas", "0,10"])
        .args(["--scenarios", "test", "--epochs", "2", "--config"])
        .arg(tiny_config(shared_dir()))
        .arg("--out")
        .arg(&out)
        .assert()
        .code(2)
        .stderr(predicates::str::contains("run.json"))
        .stderr(predicates::str::contains(
            "train.epochs is 1 there and 2 now",
        ));
    assert!(std::fs::read(out.join("run.json")).unwrap() == record);
    assert_eq!(std::fs::read_to_string(out.join("sweep.csv")).unwrap(), csv);
    // Trained one at a time on all cores, from nothing: the same numbers as two at a time.
    assert_eq!(
        small_sweep(&shared_dir().join("sweep-serial"), "test,fix", "1"),
        csv
    );
}

#[test]
fn bench_prints_peer_bench_keys() {
    let v = ok_json(magcli().args([
        "bench",
        "--model",
        "s",
        "--threads",
        "1",
        "--seconds",
        "0",
        "--warmup",
        "0",
        "--window",
        "64",
        "--json",
    ]));
    for key in [
        "params",
        "infer_b1_ms",
        "infer_b256_samples_per_s",
        "train_b64_samples_per_s",
        "threads",
        "model",
    ] {
        assert!(v.get(key).is_some(), "bench lacks {key}: {v}");
    }
    assert_eq!(v["params"], 362_434);
    assert_eq!(v["threads"], 1);
}

/// `magcli train --building sim-csl --features inv --quiet --config CFG --out RUN` in the
/// background (to be signalled), its stdout dropped and its stderr to `stderr`.
fn spawn_training(
    cfg: &std::path::Path,
    run: &std::path::Path,
    stderr: std::process::Stdio,
) -> std::process::Child {
    std::process::Command::new(assert_cmd::cargo::cargo_bin("magcli"))
        .env("MAGLOC_DATA_DIR", shared_dir().join("cache"))
        .args("train --building sim-csl --features inv --quiet --config".split(' '))
        .arg(cfg)
        .arg("--out")
        .arg(run)
        .stdout(std::process::Stdio::null())
        .stderr(stderr)
        .spawn()
        .expect("spawn magcli train")
}

#[test]
fn sigkilled_training_resumes_from_its_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = write_file(
        dir.path(),
        "slow.toml",
        "epochs = 4\nbatch_size = 16\nmax_train_windows = 1500\nstride = 5\ntest_stride = 200\npatience = 0\n\
         [[layers]]\nfilters = 16\nkernel = 5\ndilation = 1\n[[layers]]\nfilters = 16\nkernel = 5\ndilation = 4\n",
    );
    let run = dir.path().join("run");
    let mut child = spawn_training(&cfg, &run, std::process::Stdio::inherit());
    // Wait for the first epoch's checkpoint, then kill the process mid-way through epoch 2.
    let state = run.join("checkpoint").join("state.json");
    let t0 = std::time::Instant::now();
    while !state.exists() {
        assert!(t0.elapsed().as_secs() < 240, "no checkpoint after 240 s");
        if let Some(s) = child.try_wait().unwrap() {
            panic!("training ended ({s}) before it could be killed; make the config slower");
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    std::thread::sleep(std::time::Duration::from_millis(300));
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    assert!(
        !run.join("metrics.json").exists(),
        "the killed run must not look finished"
    );
    let done_before: usize = std::fs::read_to_string(run.join("metrics.jsonl"))
        .map(|t| t.lines().count())
        .unwrap_or(0);
    assert!(done_before >= 1);

    let m = ok_json(magcli().args(["train", "--json", "--resume"]).arg(&run));
    assert_eq!(m["epochs"], 4, "{m}");
    // Every epoch is recorded; at most the one epoch in flight at the kill was redone.
    let mut epochs: Vec<u64> = std::fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["epoch"]
                .as_u64()
                .unwrap()
        })
        .collect();
    assert!(epochs.len() <= 5, "{epochs:?}");
    epochs.dedup();
    assert_eq!(epochs, vec![1, 2, 3, 4]);
    // The training's seconds count the epochs before the kill too.
    let seconds: f64 = std::fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["seconds"]
                .as_f64()
                .unwrap()
        })
        .sum();
    let recorded = m["train_seconds"].as_f64().unwrap();
    assert!(
        (recorded - seconds).abs() < 1e-6,
        "{recorded} s, epochs {seconds} s"
    );
    // The artifact is complete and loads.
    magcli()
        .args(["eval", "--model"])
        .arg(&run)
        .assert()
        .success();
    // The same training uninterrupted writes the same weights, byte for byte (parameter ids
    // included), so meta.json's checksum fingerprints a reproduced run.
    let again = dir.path().join("again");
    let m2 = ok_json(
        magcli()
            .args("train --building sim-csl --features inv --json --config".split(' '))
            .arg(&cfg)
            .arg("--out")
            .arg(&again),
    );
    assert_eq!(m2["test_mae_m"], m["test_mae_m"], "{m2} vs {m}");
    let weights = |d: &std::path::Path| std::fs::read(d.join("weights.bpk")).unwrap();
    assert!(weights(&again) == weights(&run), "weights.bpk differ");
    let sha = |d: &std::path::Path| {
        let meta: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("meta.json")).unwrap()).unwrap();
        meta["sha256_weights"].clone()
    };
    assert!(sha(&run).is_string());
    assert_eq!(sha(&again), sha(&run));
}

#[test]
fn ctrl_c_before_the_first_epoch_ends_says_how_to_resume() {
    let dir = tempfile::tempdir().unwrap();
    // One long epoch (the stop flag is read after every batch), so the signal lands inside it.
    let cfg = write_file(
        dir.path(),
        "long.toml",
        "epochs = 1\nbatch_size = 8\nmax_train_windows = 20000\nstride = 1\ntest_stride = 200\npatience = 0\n\
         [[layers]]\nfilters = 16\nkernel = 5\ndilation = 1\n[[layers]]\nfilters = 16\nkernel = 5\ndilation = 4\n",
    );
    let run = dir.path().join("run");
    let child = spawn_training(&cfg, &run, std::process::Stdio::piped());
    // train.json is written when the network starts training, after the Ctrl-C handler.
    let t0 = std::time::Instant::now();
    while !run.join("train.json").exists() {
        assert!(
            t0.elapsed().as_secs() < 240,
            "training did not start in 240 s"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let sent = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !run.join("metrics.jsonl").exists(),
        "the first epoch ended before the signal; make the config slower ({stderr})"
    );
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("interrupted before the first epoch")
            && stderr.contains("magcli train --resume")
            && !stderr.contains("meta.json"),
        "{stderr}"
    );
    // The advice works: the run resumes and finishes.
    let m = ok_json(magcli().args(["train", "--json", "--resume"]).arg(&run));
    assert_eq!(m["epochs"], 1, "{m}");
}

#[test]
fn pf_with_a_model_weights_particles_by_its_windows() {
    let run = tiny_run();
    let dir = shared_dir().join("pf-model");
    let m = ok_json(
        magcli()
            .args("pf --building sim-csl --particles 1000 --trace-plots 0".split(' '))
            .args(["--json", "--model"])
            .arg(run)
            .arg("--out")
            .arg(&dir),
    );
    assert!(
        m["window_only_mae_m"].as_f64().is_some_and(|v| v > 0.0),
        "{m}"
    );
    assert!(
        m["window_only_windows"].as_u64().is_some_and(|v| v > 0),
        "{m}"
    );
    // The model's own split: its test traces.
    let split: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("split.json")).unwrap()).unwrap();
    let n_test = split["test"].as_array().map(Vec::len).unwrap();
    assert_eq!(m["test_traces"].as_u64(), Some(n_test as u64), "{m}");
    assert!(m["pf_online_mae_m"].as_f64().is_some(), "{m}");
    magcli()
        .args(["pf", "--building", "sim-csl", "--no-map", "--out"])
        .arg(shared_dir().join("pf-nomap"))
        .assert()
        .code(2)
        .stderr(predicate::str::contains("--model"));
}
