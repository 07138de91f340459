//! End to end, as a linking service would call the libraries: simulated walks -> gravity and
//! features -> windows -> a (tiny) MagNet -> run directory -> `Localizer` -> metrics.

use magloc::magcore::metrics::{ErrorStats, mean_position_guess};
use magloc::magcore::pipeline::Pipeline;
use magloc::magcore::rotation::RotationSpec;
use magloc::magcore::split::Split;
use magloc::magcore::synth::{self, Preset};
use magloc::magcore::{FeatureSet, WindowConfig};
use magloc::magnet_model::train::{Schedule, TrainConfig, Training, ValRotation};
use magloc::magnet_model::{Arch, ConvLayer, Localizer};

fn tiny_config() -> TrainConfig {
    let mut cfg = TrainConfig::new(Arch::S);
    cfg.layers = Some(vec![
        ConvLayer {
            filters: 8,
            kernel: 5,
            dilation: 1,
        },
        ConvLayer {
            filters: 8,
            kernel: 5,
            dilation: 4,
        },
        ConvLayer {
            filters: 8,
            kernel: 5,
            dilation: 16,
        },
    ]);
    (cfg.epochs, cfg.min_epochs) = (12, 0);
    cfg.schedule = Schedule::Constant;
    cfg.val_rotation = ValRotation::None;
    cfg.lr = 3e-3;
    cfg.patience = 0;
    cfg.batch_size = 32;
    cfg.window = WindowConfig {
        len: 200,
        stride: 25,
    };
    cfg.max_train_windows = Some(600);
    cfg.seed = 3;
    cfg
}

#[test]
fn simulated_walks_train_save_load_and_locate() {
    let mut sc = Preset::SimCsl.config();
    sc.walks = 8;
    let data = synth::generate(&sc, 11).unwrap();
    let pipeline = Pipeline {
        features: FeatureSet::Inv,
        ..Pipeline::default()
    };
    let prepared: Vec<_> = data
        .traces
        .iter()
        .map(|t| pipeline.prepare(t).unwrap())
        .collect();
    let split = Split::by_fraction(prepared.len(), 0.6, 0.2, 0).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let cfg = tiny_config();
    let mut losses = Vec::new();
    let out = Training::new(&prepared, &split, &pipeline, &cfg)
        .on_epoch(&mut |r| losses.push(r.train_loss))
        .run(&run)
        .unwrap();
    assert_eq!(out.epochs_done, 12);

    // A service only needs the run directory.
    let loc = Localizer::load(&run).unwrap();
    loc.check_features(FeatureSet::Inv).unwrap();
    assert!(loc.check_features(FeatureSet::Raw).is_err());
    let test: Vec<_> = split.test.iter().map(|&i| prepared[i].clone()).collect();
    let set = loc
        .pipeline()
        .sequences(&test, &RotationSpec::None, 0)
        .unwrap();
    let refs = set.windows(
        WindowConfig {
            len: 200,
            stride: 50,
        },
        None,
    );
    let pred = loc.predict_set(&set, &refs).unwrap();
    let truth = set.targets(&refs);
    let stats = ErrorStats::compute(&pred, &truth).unwrap();
    // Positions come out in metres, inside the building's footprint (with slack).
    let [w, h] = data.building.footprint_m;
    assert!(
        pred.iter()
            .all(|p| p[0] > -w && p[0] < 2.0 * w && p[1] > -h && p[1] < 2.0 * h)
    );

    // The same trace located directly gives the same positions.
    let trace = &data.traces[split.test[0]];
    let located = loc.locate(trace, 50).unwrap();
    let n0 = refs.iter().filter(|r| r.trace == 0).count();
    assert_eq!(located.len(), n0);
    for ((_, a), b) in located.iter().zip(&pred) {
        assert!((a[0] - b[0]).abs() < 1e-6 && (a[1] - b[1]).abs() < 1e-6);
    }

    // A recording without ground truth (a phone in production) locates to the same positions.
    let live = magloc::magcore::Trace {
        pos_m: None,
        ..trace.clone()
    };
    assert_eq!(loc.locate(&live, 50).unwrap(), located);
    assert!(live.truth("scoring").is_err());

    // Invariant features: the model's answer does not move when the test phone is rotated.
    let rotated = loc
        .pipeline()
        .sequences(&test, &"random:20".parse().unwrap(), 5)
        .unwrap();
    let pred_rot = loc.predict_set(&rotated, &refs).unwrap();
    for (a, b) in pred.iter().zip(&pred_rot) {
        assert!((a[0] - b[0]).hypot(a[1] - b[1]) < 0.05, "{a:?} vs {b:?}");
    }

    // The baseline is computed on the same windows.
    let train_set = pipeline
        .sequences(&prepared, &RotationSpec::None, 0)
        .unwrap();
    let train_refs = train_set.windows(cfg.window, Some(&split.train));
    let guess = mean_position_guess(&train_set.targets(&train_refs), &truth).unwrap();
    // The metrics are the mean Euclidean errors, recomputed here by hand.
    let by_hand = |p: &[[f64; 2]], t: &[[f64; 2]]| {
        p.iter()
            .zip(t)
            .map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1]))
            .sum::<f64>()
            / t.len() as f64
    };
    assert!((stats.mae_m - by_hand(&pred, &truth)).abs() < 1e-9);
    let targets = train_set.targets(&train_refs);
    let mean = [0, 1].map(|k| targets.iter().map(|t| t[k]).sum::<f64>() / targets.len() as f64);
    assert!((guess.mae_m - by_hand(&vec![mean; truth.len()], &truth)).abs() < 1e-9);
    // Training learns: the training loss of the last epoch is clearly below the first
    // (measured: 0.855 -> 0.788 on this tiny network; a network that does not update, or
    // a loss not wired to the weights, stays flat).
    assert_eq!(losses.len(), 12);
    assert!(
        losses[11] < 0.95 * losses[0],
        "training loss did not fall: {losses:?}"
    );
}
