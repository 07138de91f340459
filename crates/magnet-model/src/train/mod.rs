//! Training: an explicit loop (Adam, MAE or MSE on normalized (x, y), per-epoch LR
//! schedule, early stopping on validation error in metres), deterministic by seed and
//! resumable from a checkpoint written after every epoch (and on interruption).
//!
//! Per epoch: windows shuffled by `Pcg64Mcg` seeded from (seed, epoch); batches are
//! filled into one reusable buffer by [`SequenceSet::fill_inputs`]. Features are computed
//! once, unless `rotation_redraw` draws a new training rotation every epoch.
//!
//! The parts: [`config`] (settings and reports), `schedule` (the learning rate,
//! [`Schedule`]), `average` (averaged weights, `TrainConfig::ema`), `checkpoint` (the
//! resumable state), `warm_start` and `fit` (the loop, [`fit()`]).
use std::path::Path;
use std::sync::atomic::AtomicBool;

use magcore::pipeline::{Pipeline, Prepared};
use magcore::rotation::RotationSpec;
use magcore::split::Split;
use magcore::window::SequenceSet;

use crate::error::{ModelError, Result};

mod average;
mod checkpoint;
pub mod config;
mod fit;
mod schedule;
mod warm_start;

pub use checkpoint::CHECKPOINT_DIR;
pub use config::{EpochReport, Loss, TrainConfig, TrainOutcome, ValRotation, ValidTrainConfig};
pub use fit::fit;
pub use schedule::{LrState, Schedule};

/// A training run, built in steps as burn's learner is: the data and its split, the feature
/// pipeline, the settings (which name the network), then optionally a progress callback and
/// a cancellation flag; [`Training::run`] trains and writes the run directory.
///
/// [`Training::run`] trains on the traces `split.train` of `data`, validates on `split.val`,
/// and writes `run_dir` (artifact, `metrics.jsonl`, `train.json`, `checkpoint/`). Features
/// follow the pipeline; the training rotation applies to the training traces, and to the
/// validation traces when `val_rotation` is `train` ([`validation_set`]). The normalizer is
/// fitted on the (rotated) training traces.
///
/// ```
/// use magcore::pipeline::Pipeline;
/// use magcore::split::Split;
/// use magcore::window::WindowConfig;
/// use magcore::{Trace, TraceMeta};
/// use magnet_model::train::{TrainConfig, Training};
/// use magnet_model::{Arch, ConvLayer};
///
/// // Six short toy walks whose field encodes the position.
/// let walk = |k: usize| {
///     let (n, x0) = (60, 2.0 * k as f64);
///     Trace {
///         meta: TraceMeta { trial: k.to_string(), ..TraceMeta::default() },
///         rate_hz: 50.0,
///         t_s: (0..n).map(|i| i as f64 / 50.0).collect(),
///         mag_ut: (0..n).map(|i| [20.0 + x0, (i as f64 * 0.05).sin(), -45.0].into()).collect(),
///         acc_ms2: vec![[0.0, 0.0, 9.81].into(); n],
///         gyro_rads: None,
///         pos_m: Some((0..n).map(|i| [x0, i as f64 * 0.02]).collect()),
///         z_m: None,
///         world_from_device: None,
///     }
/// };
/// let pipeline = Pipeline::default();
/// let data: Vec<_> = (0..6).map(|k| pipeline.prepare(&walk(k)).unwrap()).collect();
/// let split = Split { train: vec![0, 1, 2, 3], val: vec![4], test: vec![5] };
/// let mut cfg = TrainConfig::new(Arch::S);
/// cfg.layers = Some(vec![ConvLayer { filters: 4, kernel: 3, dilation: 1 }]);
/// cfg.window = WindowConfig { len: 16, stride: 8 };
/// (cfg.epochs, cfg.min_epochs) = (2, 0);
///
/// let dir = tempfile::tempdir().unwrap();
/// let mut epochs = 0;
/// let out = Training::new(&data, &split, &pipeline, &cfg)
///     .on_epoch(&mut |_report| epochs += 1)
///     .run(dir.path())
///     .unwrap();
/// assert_eq!((out.epochs_done, epochs), (2, 2));
/// ```
pub struct Training<'a> {
    data: &'a [Prepared],
    split: &'a Split,
    pipeline: &'a Pipeline,
    cfg: &'a TrainConfig,
    on_epoch: Option<&'a mut dyn FnMut(&EpochReport)>,
    stop: Option<&'a AtomicBool>,
}

impl<'a> Training<'a> {
    /// A training of `data` split by `split`, featurized by `pipeline`, with the settings
    /// `cfg`; no progress callback, never cancelled.
    pub fn new(
        data: &'a [Prepared],
        split: &'a Split,
        pipeline: &'a Pipeline,
        cfg: &'a TrainConfig,
    ) -> Training<'a> {
        Training {
            data,
            split,
            pipeline,
            cfg,
            on_epoch: None,
            stop: None,
        }
    }

    /// Calls `f` after every epoch with its report.
    pub fn on_epoch(mut self, f: &'a mut dyn FnMut(&EpochReport)) -> Training<'a> {
        self.on_epoch = Some(f);
        self
    }

    /// Ends training after the current batch, with a checkpoint, once `flag` is set (Ctrl-C,
    /// a scheduler's signal); the outcome says it was interrupted.
    pub fn stop_on(mut self, flag: &'a AtomicBool) -> Training<'a> {
        self.stop = Some(flag);
        self
    }

    /// Trains and writes the run directory `run_dir`.
    pub fn run(self, run_dir: &Path) -> Result<TrainOutcome> {
        let never = AtomicBool::new(false);
        let mut quiet = |_: &EpochReport| {};
        let on_epoch: &mut dyn FnMut(&EpochReport) = match self.on_epoch {
            Some(f) => f,
            None => &mut quiet,
        };
        train(
            self.cfg,
            self.pipeline,
            self.data,
            self.split,
            run_dir,
            on_epoch,
            self.stop.unwrap_or(&never),
        )
    }
}

/// The training behind [`Training::run`].
fn train(
    cfg: &TrainConfig,
    pipeline: &Pipeline,
    data: &[Prepared],
    split: &Split,
    run_dir: &Path,
    on_epoch: &mut dyn FnMut(&EpochReport),
    stop: &AtomicBool,
) -> Result<TrainOutcome> {
    let p = cfg.check()?;
    let pick = |idx: &[usize], what: &str| -> Result<Vec<Prepared>> {
        idx.iter()
            .map(|&i| {
                let p = data.get(i).ok_or_else(|| {
                    ModelError::Input(format!(
                        "split.{what} names trace {i}, but there are {} traces",
                        data.len()
                    ))
                })?;
                if p.pos_m.is_none() {
                    return Err(ModelError::Input(format!(
                        "{}: the recording has no ground-truth positions (x, y), which \
                         training needs (split.{what})",
                        p.id
                    )));
                }
                Ok(p.clone())
            })
            .collect()
    };
    let train_prep = pick(&split.train, "train")?;
    let val_prep = pick(&split.val, "val")?;
    let train_set = pipeline.sequences(&train_prep, &p.train_rotation, p.seed)?;
    let val_set = validation_set(&p, pipeline, &val_prep)?;
    let mut redraw = |epoch: usize| -> Result<SequenceSet> {
        Ok(pipeline.sequences(
            &train_prep,
            &p.train_rotation,
            epoch_seed(p.seed, epoch as u64),
        )?)
    };
    let redraw: Option<&mut dyn FnMut(usize) -> Result<SequenceSet>> =
        if p.rotation_redraw && p.train_rotation != RotationSpec::None {
            Some(&mut redraw)
        } else {
            None
        };
    fit(
        &p, pipeline, train_set, val_set, redraw, run_dir, on_epoch, stop,
    )
}

/// The validation sequences under the regime `val_rotation`: unrotated, or rotated by the
/// training rotation drawn once from the seed `seed ^ VAL_ROTATION_SALT` (fixed for the run,
/// never redrawn, and another draw than the training traces').
pub fn validation_set(
    p: &ValidTrainConfig,
    pipeline: &Pipeline,
    val: &[Prepared],
) -> Result<SequenceSet> {
    let rot = match p.val_rotation {
        ValRotation::None => RotationSpec::None,
        ValRotation::Train => p.train_rotation,
    };
    Ok(pipeline.sequences(val, &rot, p.seed ^ VAL_ROTATION_SALT)?)
}

/// Mixed into the run seed for the validation rotation.
const VAL_ROTATION_SALT: u64 = 0x7A1D_A7E0_0000_0001;

/// Seed of epoch `epoch`'s shuffle (and redrawn rotation), from the run seed.
fn epoch_seed(seed: u64, epoch: u64) -> u64 {
    seed ^ (epoch.wrapping_add(1)).wrapping_mul(0x9E37_79B9_7F4A_7C15)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::artifact::read_json;
    use crate::network::Arch;
    use crate::testutil::{params_of, tiny_config, toy_set};
    use crate::{Localizer, artifact};

    /// [`fit`] of `cfg` on the toy training (12 traces) and validation (4) sets into `dir`.
    fn fit_toy(
        cfg: &TrainConfig,
        dir: &Path,
        on_epoch: &mut dyn FnMut(&EpochReport),
        stop: &AtomicBool,
    ) -> Result<TrainOutcome> {
        let p = cfg.check().unwrap();
        let (train, val) = (toy_set(12, 40, 1), toy_set(4, 40, 2));
        fit(
            &p,
            &Pipeline::default(),
            train,
            val,
            None,
            dir,
            on_epoch,
            stop,
        )
    }

    fn run(cfg: &TrainConfig, dir: &Path, stop: &AtomicBool) -> TrainOutcome {
        let mut reports = Vec::new();
        let mut on_epoch = |r: &EpochReport| reports.push(r.clone());
        let out = fit_toy(cfg, dir, &mut on_epoch, stop).unwrap();
        assert_eq!(
            reports.len(),
            out.epochs_done - reports.first().map_or(out.epochs_done, |r| r.epoch - 1)
        );
        out
    }

    /// The models saved in `a` and `b`, after asserting that their weights are equal.
    fn same_weights(a: &Path, b: &Path) -> (Localizer, Localizer) {
        let (la, lb) = (Localizer::load(a).unwrap(), Localizer::load(b).unwrap());
        assert!(
            params_of(la.network()) == params_of(lb.network()),
            "weights differ"
        );
        (la, lb)
    }

    fn tiny() -> TrainConfig {
        let mut cfg = tiny_config();
        cfg.max_train_windows = Some(64);
        cfg
    }

    #[test]
    fn same_seed_gives_identical_weights() {
        let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let no = AtomicBool::new(false);
        run(&tiny(), a.path(), &no);
        run(&tiny(), b.path(), &no);
        let (la, lb) = same_weights(a.path(), b.path());
        let set = toy_set(3, 40, 9);
        let refs = set.windows(la.window(), None);
        assert_eq!(
            la.predict_set(&set, &refs).unwrap(),
            lb.predict_set(&set, &refs).unwrap()
        );
        let mut other = tiny();
        other.seed += 1;
        let c = tempfile::tempdir().unwrap();
        run(&other, c.path(), &no);
        assert_ne!(
            params_of(la.network()),
            params_of(Localizer::load(c.path()).unwrap().network())
        );
    }

    #[test]
    fn a_warm_start_begins_from_the_source_weights_and_keeps_its_normalizer() {
        let (src, warm, cold) = (
            tempfile::tempdir().unwrap(),
            tempfile::tempdir().unwrap(),
            tempfile::tempdir().unwrap(),
        );
        let no = AtomicBool::new(false);
        run(&tiny(), src.path(), &no);
        // One epoch of Adam steps of 1e-9 leaves every weight within 1e-6 of its start.
        let mut still = tiny();
        (still.epochs, still.min_epochs, still.lr, still.seed) = (1, 0, 1e-9, 7);
        still.schedule = Schedule::Constant;
        still.init_from = Some(src.path().to_path_buf());
        run(&still, warm.path(), &no);
        let (ls, lw) = (
            Localizer::load(src.path()).unwrap(),
            Localizer::load(warm.path()).unwrap(),
        );
        let gap = |a: &Localizer, b: &Localizer| {
            params_of(a.network())
                .iter()
                .zip(params_of(b.network()))
                .map(|(x, y)| (x - y).abs())
                .fold(0f32, f32::max)
        };
        assert!(gap(&ls, &lw) < 1e-6, "warm start moved {}", gap(&ls, &lw));
        assert_eq!(lw.normalizer(), ls.normalizer());
        let written: TrainConfig = read_json(&warm.path().join("train.json")).unwrap();
        assert_eq!(written.init_from.as_deref(), Some(src.path()));
        // The same run without the warm start begins elsewhere.
        still.init_from = None;
        run(&still, cold.path(), &no);
        let lc = Localizer::load(cold.path()).unwrap();
        assert!(gap(&ls, &lc) > 1e-2);
        // A source with another network is refused, naming it.
        let mut wide = still.clone();
        wide.layers.as_mut().unwrap()[0].filters = 9;
        wide.init_from = Some(src.path().to_path_buf());
        let d = tempfile::tempdir().unwrap();
        let e = fit_toy(&wide, d.path(), &mut |_| {}, &no)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(&src.path().display().to_string()) && e.contains("differs"),
            "{e}"
        );
    }

    #[test]
    fn interrupted_then_resumed_equals_uninterrupted() {
        let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let mut cfg = tiny();
        cfg.patience = 0;
        let straight = run(&cfg, a.path(), &AtomicBool::new(false));
        assert_eq!(straight.epochs_done, 2);
        // Stop after the first batch: checkpoint, no model yet.
        let cut = run(&cfg, b.path(), &AtomicBool::new(true));
        assert!(cut.interrupted && cut.epochs_done == 0);
        assert!(b.path().join(CHECKPOINT_DIR).join("state.json").exists());
        assert!(Localizer::load(b.path()).is_err());
        cfg.resume = true;
        let resumed = run(&cfg, b.path(), &AtomicBool::new(false));
        assert!(!resumed.interrupted && resumed.epochs_done == 2);
        same_weights(a.path(), b.path());
        let lines = |d: &Path| {
            std::fs::read_to_string(d.join("metrics.jsonl"))
                .unwrap()
                .lines()
                .count()
        };
        assert_eq!(lines(a.path()), 2);
        assert_eq!(lines(b.path()), 2);
    }

    #[test]
    fn averaged_run_resumed_equals_uninterrupted_and_writes_the_average() {
        let (a, b, c) = (
            tempfile::tempdir().unwrap(),
            tempfile::tempdir().unwrap(),
            tempfile::tempdir().unwrap(),
        );
        let mut cfg = tiny();
        cfg.patience = 0;
        cfg.ema = None;
        run(&cfg, c.path(), &AtomicBool::new(false));
        cfg.ema = Some(0.9);
        run(&cfg, a.path(), &AtomicBool::new(false));
        // Interrupted after the first batch: the checkpoint holds the average so far.
        let cut = run(&cfg, b.path(), &AtomicBool::new(true));
        assert!(cut.interrupted);
        assert!(b.path().join(CHECKPOINT_DIR).join("ema.bpk").exists());
        cfg.resume = true;
        run(&cfg, b.path(), &AtomicBool::new(false));
        let (la, _) = same_weights(a.path(), b.path());
        // The written network is the average, not the raw weights of the same steps.
        let raw: Vec<f32> = params_of(Localizer::load(c.path()).unwrap().network());
        assert_ne!(params_of(la.network()), raw, "the average changed nothing");
        let t: TrainConfig = read_json(&a.path().join("train.json")).unwrap();
        assert_eq!(t.ema, Some(0.9));
        cfg.ema = Some(1.0);
        assert!(cfg.check().unwrap_err().to_string().contains("`ema`"));
    }

    #[test]
    fn augmented_run_resumed_equals_uninterrupted_and_differs_from_plain() {
        let (a, b, c) = (
            tempfile::tempdir().unwrap(),
            tempfile::tempdir().unwrap(),
            tempfile::tempdir().unwrap(),
        );
        let mut cfg = tiny();
        cfg.patience = 0;
        run(&cfg, c.path(), &AtomicBool::new(false));
        cfg.augment = "stretch=0.2,offset=1,gain=0.05".parse().unwrap();
        run(&cfg, a.path(), &AtomicBool::new(false));
        let cut = run(&cfg, b.path(), &AtomicBool::new(true));
        assert!(cut.interrupted);
        cfg.resume = true;
        run(&cfg, b.path(), &AtomicBool::new(false));
        let (la, _) = same_weights(a.path(), b.path());
        assert_ne!(
            params_of(la.network()),
            params_of(Localizer::load(c.path()).unwrap().network()),
            "augmentation changed nothing"
        );
        let t: TrainConfig = read_json(&a.path().join("train.json")).unwrap();
        assert_eq!(t.augment, cfg.augment);
    }

    #[test]
    fn resume_with_a_different_config_is_refused() {
        let d = tempfile::tempdir().unwrap();
        let mut cfg = tiny();
        cfg.epochs = 1;
        run(&cfg, d.path(), &AtomicBool::new(false));
        cfg.resume = true;
        cfg.lr *= 2.0;
        let err = fit_toy(&cfg, d.path(), &mut |_| {}, &AtomicBool::new(false)).unwrap_err();
        assert!(
            err.to_string().contains("different training configuration"),
            "{err}"
        );
    }

    #[test]
    fn metrics_and_run_dir_are_written() {
        let d = tempfile::tempdir().unwrap();
        run(&tiny(), d.path(), &AtomicBool::new(false));
        let line = std::fs::read_to_string(d.path().join("metrics.jsonl")).unwrap();
        let r: EpochReport = serde_json::from_str(line.lines().next().unwrap()).unwrap();
        assert_eq!((r.epoch, r.epochs), (1, 2));
        assert!(r.val_mae_m.unwrap().is_finite() && r.train_loss.is_finite());
        let a = artifact::load(d.path()).unwrap();
        assert_eq!(a.meta.seed, 11);
        let t: TrainConfig = read_json(&d.path().join("train.json")).unwrap();
        assert_eq!(t, tiny());
    }

    #[test]
    fn config_rejects_unknown_fields_and_names_bad_ones() {
        let e = serde_json::from_str::<TrainConfig>(r#"{"arch": "s", "epoch": 3}"#).unwrap_err();
        assert!(e.to_string().contains("unknown field `epoch`"), "{e}");
        let c: TrainConfig =
            serde_json::from_str(r#"{"arch": "xl", "schedule": {"kind": "cosine", "min_lr": 1e-5}, "train_rotation": "random:5:1"}"#)
                .unwrap();
        assert_eq!(c.schedule, Schedule::Cosine { min_lr: 1e-5 });
        assert_eq!(c.epochs, TrainConfig::DEFAULT_EPOCHS);
        for (edit, key) in [
            (
                &(|c: &mut TrainConfig| c.batch_size = 0) as &dyn Fn(&mut TrainConfig),
                "batch_size",
            ),
            (&|c| c.epochs = 0, "epochs"),
            (&|c| c.lr = -1.0, "lr"),
            (&|c| c.weight_decay = f64::NAN, "weight_decay"),
            (
                &|c| {
                    c.schedule = Schedule::Step {
                        every: 0,
                        gamma: 0.5,
                    }
                },
                "schedule.every",
            ),
            (&|c| c.max_train_windows = Some(0), "max_train_windows"),
            (&|c| c.window.len = 0, "window.len"),
        ] {
            let mut c = TrainConfig::new(Arch::S);
            edit(&mut c);
            let e = c.check().unwrap_err().to_string();
            assert!(e.contains(key), "{key}: {e}");
        }
        let mut c = TrainConfig::new(Arch::Lstm);
        c.layers = Some(vec![]);
        assert!(c.check().unwrap_err().to_string().contains("layers"));
    }

    #[test]
    fn min_epochs_is_checked_against_epochs_and_kept_by_resume() {
        let mut c = TrainConfig::new(Arch::S);
        (c.epochs, c.min_epochs) = (5, 6);
        assert!(c.check().unwrap_err().to_string().contains("min_epochs"));
        c.schedule = Schedule::Plateau {
            factor: 1.5,
            patience: 2,
            min_lr: 0.0,
        };
        c.min_epochs = 2;
        assert!(
            c.check()
                .unwrap_err()
                .to_string()
                .contains("schedule.factor")
        );
    }

    #[test]
    fn plateau_run_resumed_equals_uninterrupted_and_keeps_its_state() {
        let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let mut cfg = tiny();
        (cfg.patience, cfg.epochs, cfg.min_epochs) = (0, 3, 3);
        cfg.schedule = Schedule::Plateau {
            factor: 0.5,
            patience: 1,
            min_lr: 1e-5,
        };
        let straight = run(&cfg, a.path(), &AtomicBool::new(false));
        let cut = run(&cfg, b.path(), &AtomicBool::new(true));
        assert!(cut.interrupted);
        cfg.resume = true;
        let resumed = run(&cfg, b.path(), &AtomicBool::new(false));
        assert_eq!(resumed.epochs_done, 3);
        assert_eq!(resumed.final_lr, straight.final_lr);
        same_weights(a.path(), b.path());
        let ck = checkpoint::checkpoint_read(b.path()).unwrap().unwrap();
        assert!(ck.state.lr_state.is_some());
    }

    #[test]
    fn validation_is_rotated_by_the_training_regime_when_asked_and_always_alike() {
        // Raw features: the invariant ones would not show a rotation.
        let pipe = Pipeline {
            features: magcore::FeatureSet::Raw,
            ..Pipeline::default()
        };
        let prepared: Vec<Prepared> = traces(2, 120)
            .iter()
            .map(|t| pipe.prepare(t).unwrap())
            .collect();
        let mut cfg = tiny();
        cfg.train_rotation = "random:20:1".parse().unwrap();
        let plain = validation_set(&cfg.check().unwrap(), &pipe, &prepared).unwrap();
        assert_eq!(
            plain,
            pipe.sequences(&prepared, &RotationSpec::None, 0).unwrap()
        );
        cfg.val_rotation = ValRotation::Train;
        let p = cfg.check().unwrap();
        let rotated = validation_set(&p, &pipe, &prepared).unwrap();
        assert_ne!(rotated, plain);
        assert_eq!(rotated, validation_set(&p, &pipe, &prepared).unwrap());
        // Its own draw, not the training traces' one.
        let as_train = pipe
            .sequences(&prepared, &p.train_rotation, p.seed)
            .unwrap();
        assert_ne!(rotated, as_train);
    }

    #[test]
    fn mse_and_lstm_train_without_error() {
        let d = tempfile::tempdir().unwrap();
        let mut cfg = tiny();
        cfg.loss = Loss::Mse;
        cfg.epochs = 1;
        run(&cfg, d.path(), &AtomicBool::new(false));
        let mut cfg = tiny();
        cfg.arch = Arch::Lstm;
        cfg.layers = None;
        cfg.epochs = 1;
        cfg.max_train_windows = Some(16);
        let d = tempfile::tempdir().unwrap();
        run(&cfg, d.path(), &AtomicBool::new(false));
        assert!(Localizer::load(d.path()).is_ok());
    }

    fn traces(n: usize, len: usize) -> Vec<magcore::Trace> {
        (0..n)
            .map(|k| {
                let x0 = 2.0 * k as f64;
                magcore::Trace {
                    meta: magcore::TraceMeta {
                        building: "toy".into(),
                        trial: format!("{k}"),
                        ..Default::default()
                    },
                    rate_hz: 50.0,
                    t_s: (0..len).map(|i| i as f64 / 50.0).collect(),
                    mag_ut: (0..len)
                        .map(|i| [20.0 + x0, 5.0 * (i as f64 * 0.05).sin(), -45.0].into())
                        .collect(),
                    acc_ms2: (0..len)
                        .map(|i| [0.3 * (i as f64 * 0.3).sin(), 0.0, 9.81].into())
                        .collect(),
                    gyro_rads: None,
                    pos_m: Some((0..len).map(|i| [x0, i as f64 * 0.02]).collect()),
                    z_m: None,
                    world_from_device: None,
                }
            })
            .collect()
    }

    #[test]
    fn train_from_traces_writes_a_loadable_run() {
        let pipe = Pipeline::default();
        let prepared: Vec<Prepared> = traces(6, 80)
            .iter()
            .map(|t| pipe.prepare(t).unwrap())
            .collect();
        let split = Split {
            train: vec![0, 1, 2, 3],
            val: vec![4],
            test: vec![5],
        };
        for (redraw, rot) in [(false, "none"), (true, "random:20:1")] {
            let d = tempfile::tempdir().unwrap();
            let mut cfg = tiny();
            cfg.train_rotation = rot.parse().unwrap();
            cfg.rotation_redraw = redraw;
            let mut n = 0;
            let out = Training::new(&prepared, &split, &pipe, &cfg)
                .on_epoch(&mut |_| n += 1)
                .run(d.path())
                .unwrap();
            assert_eq!((n, out.epochs_done), (2, 2));
            let loc = Localizer::load(d.path()).unwrap();
            assert_eq!(loc.pipeline(), &pipe);
            assert_eq!(
                loc.locate(&traces(6, 80)[5], 8).unwrap().len(),
                (80 - 16) / 8 + 1
            );
        }
        let bad = Split {
            train: vec![0],
            val: vec![9],
            test: vec![],
        };
        let d = tempfile::tempdir().unwrap();
        let e = Training::new(&prepared, &bad, &pipe, &tiny())
            .run(d.path())
            .unwrap_err();
        assert!(e.to_string().contains("split.val names trace 9"), "{e}");
    }

    /// Validation error well below the mean-position guess on toy data where the features
    /// encode the position.
    #[test]
    fn magnet_learns_toy_positions() {
        let d = tempfile::tempdir().unwrap();
        let mut cfg = tiny();
        cfg.max_train_windows = None;
        cfg.epochs = 25;
        cfg.lr = 1e-2;
        cfg.patience = 0;
        let p = cfg.check().unwrap();
        let (train, val) = (toy_set(40, 40, 3), toy_set(10, 40, 4));
        let refs = val.windows(cfg.window, None);
        let truth = val.targets(&refs);
        let all = train.targets(&train.windows(cfg.window, None));
        let mean = [
            all.iter().map(|p| p[0]).sum::<f64>() / all.len() as f64,
            all.iter().map(|p| p[1]).sum::<f64>() / all.len() as f64,
        ];
        let guess = truth
            .iter()
            .map(|t| magcore::geometry::distance(*t, mean))
            .sum::<f64>()
            / truth.len() as f64;
        let out = fit(
            &p,
            &Pipeline::default(),
            train,
            val.clone(),
            None,
            d.path(),
            &mut |_: &EpochReport| {},
            &AtomicBool::new(false),
        )
        .unwrap();
        let loc = Localizer::load(d.path()).unwrap();
        let pred = loc.predict_set(&val, &refs).unwrap();
        let err = pred
            .iter()
            .zip(&truth)
            .map(|(p, t)| magcore::geometry::distance(*p, *t))
            .sum::<f64>()
            / truth.len() as f64;
        assert!(
            (err - out.best_mae_m.unwrap()).abs() < 1e-3,
            "{err} vs {:?}",
            out.best_mae_m
        );
        assert!(
            err < 0.3 * guess,
            "val error {err:.2} m vs mean-position guess {guess:.2} m"
        );
    }
}
