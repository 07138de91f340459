//! Training settings: [`TrainConfig`] (TOML/JSON, checked into a [`ValidTrainConfig`]), the
//! loss and learning-rate schedule, and what a run reports ([`EpochReport`], [`TrainOutcome`]).
use std::path::PathBuf;

use magcore::augment::Augment;
use magcore::rotation::RotationSpec;
use magcore::window::WindowConfig;
use serde::{Deserialize, Serialize};

use super::schedule::Schedule;
use crate::conv::ConvImpl;
use crate::error::{ModelError, Result};
use crate::magnet::ConvLayer;
use crate::network::Arch;
use crate::numerics::Numerics;

/// Training loss on the normalized (x, y).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Loss {
    /// Mean absolute error (L1), as the PyTorch peer.
    #[default]
    Mae,
    /// Mean squared error.
    Mse,
}

/// The rotation regime of the validation traces.
///
/// `train` rotates them with the training rotation `train_rotation` (a fixed one as it is; a
/// random one drawn once, from a seed of its own derived from the run seed, and never redrawn,
/// so every epoch and every resumed run validates on the same windows).
///
/// ```
/// use magnet_model::train::ValRotation;
/// let v: ValRotation = "train".parse().unwrap();
/// assert_eq!((v, v.to_string()), (ValRotation::Train, "train".to_string()));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ValRotation {
    /// Unrotated validation traces.
    #[default]
    None,
    /// The training rotation.
    Train,
}

impl std::fmt::Display for ValRotation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ValRotation::None => "none",
            ValRotation::Train => "train",
        })
    }
}

impl std::str::FromStr for ValRotation {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "none" => Ok(ValRotation::None),
            "train" => Ok(ValRotation::Train),
            other => Err(format!("`{other}` is not one of: none, train")),
        }
    }
}

// The defaults, in one place: [`TrainConfig::new`], the serde defaults and magcli (its flags'
// help text and its resolved jobs) all read these.
impl TrainConfig {
    /// Maximum number of epochs. With averaged weights ([`Self::DEFAULT_EMA`]) the
    /// validation error falls smoothly and a run seldom stops early: batch 16 reaches the
    /// validation error that 60 epochs of batch 64 without averaging reached in about half
    /// the passes, and keeps improving past epoch 30 (seeds 0-2 of the main job: the best
    /// validation error at epochs 38, 32 and 35 of 45; docs/results.md, section 4c).
    pub const DEFAULT_EPOCHS: usize = 40;
    /// Windows per batch: 16 (four times the optimizer steps per epoch of 64, at about 11 %
    /// more time per window on 2 threads).
    pub const DEFAULT_BATCH_SIZE: usize = 16;
    /// Base learning rate (Adam).
    pub const DEFAULT_LR: f64 = 1e-3;
    /// Early-stopping patience: epochs without a new best validation error.
    pub const DEFAULT_PATIENCE: usize = 10;
    /// Epochs always trained before early stopping may end a run.
    pub const DEFAULT_MIN_EPOCHS: usize = 15;
    /// Learning-rate schedule: halve the rate after 4 epochs without a new best, down to
    /// 1e-5 (with patience 10, a run stops after two reductions gave nothing).
    pub const DEFAULT_SCHEDULE: Schedule = Schedule::Plateau {
        factor: 0.5,
        patience: 4,
        min_lr: 1e-5,
    };
    /// Window length W (the paper's 200 samples, 4 s at 50 Hz) and stride of the training
    /// windows (20 samples, 0.4 s: windows 10 samples apart add little but time on a 2-core
    /// CPU).
    pub const DEFAULT_WINDOW: WindowConfig = WindowConfig {
        len: 200,
        stride: 20,
    };
    /// Training windows per epoch: the fixed `window.stride` grid (None), or drawn anew
    /// every epoch at this stride from random offsets ([`TrainConfig::epoch_stride`]).
    pub const DEFAULT_EPOCH_STRIDE: Option<usize> = None;
    /// Averaged weights ([`TrainConfig::ema`]): an average over about the last 1,000 steps.
    /// (A config file without `ema` means none: files written before it existed had none.)
    pub const DEFAULT_EMA: Option<f64> = Some(0.999);
    /// Validation under the training rotation.
    pub const DEFAULT_VAL_ROTATION: ValRotation = ValRotation::Train;
}

fn default_epochs() -> usize {
    TrainConfig::DEFAULT_EPOCHS
}
fn default_batch() -> usize {
    TrainConfig::DEFAULT_BATCH_SIZE
}
fn default_lr() -> f64 {
    TrainConfig::DEFAULT_LR
}
fn default_patience() -> usize {
    TrainConfig::DEFAULT_PATIENCE
}
fn default_min_epochs() -> usize {
    TrainConfig::DEFAULT_MIN_EPOCHS
}
fn default_schedule() -> Schedule {
    TrainConfig::DEFAULT_SCHEDULE
}
fn default_window() -> WindowConfig {
    TrainConfig::DEFAULT_WINDOW
}
fn default_val_rotation() -> ValRotation {
    TrainConfig::DEFAULT_VAL_ROTATION
}
fn default_rotation() -> RotationSpec {
    RotationSpec::None
}

/// Training settings (TOML/JSON; unknown keys are an error). Validate with [`TrainConfig::check`].
///
/// ```
/// use magnet_model::train::{Schedule, TrainConfig};
/// let cfg: TrainConfig = serde_json::from_str(
///     r#"{"arch": "s", "epochs": 30, "schedule": {"kind": "step", "every": 10, "gamma": 0.5},
///         "train_rotation": "random:5:1"}"#,
/// )
/// .unwrap();
/// assert_eq!(cfg.schedule, Schedule::Step { every: 10, gamma: 0.5 });
/// let valid = cfg.check().unwrap(); // derefs to the TrainConfig
/// assert_eq!(valid.batch_size, 16);
/// assert_eq!(valid.ema, None); // absent: the raw weights (TrainConfig::new averages them)
/// let bad: TrainConfig = serde_json::from_str(r#"{"arch": "s", "lr": 0}"#).unwrap();
/// assert!(bad.check().unwrap_err().to_string().contains("`lr`"));
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Architecture.
    pub arch: Arch,
    /// Replaces the conv layer table of `s`/`xl`/`cnn`.
    #[serde(default)]
    pub layers: Option<Vec<ConvLayer>>,
    /// Maximum number of epochs.
    #[serde(default = "default_epochs")]
    pub epochs: usize,
    /// Windows per batch.
    #[serde(default = "default_batch")]
    pub batch_size: usize,
    /// Base learning rate (Adam).
    #[serde(default = "default_lr")]
    pub lr: f64,
    /// L2 penalty added to the gradient (Adam's weight decay); 0 = none.
    #[serde(default)]
    pub weight_decay: f64,
    /// Loss on normalized positions.
    #[serde(default)]
    pub loss: Loss,
    /// Epochs without validation improvement before stopping; 0 = never stop early.
    #[serde(default = "default_patience")]
    pub patience: usize,
    /// Epochs always trained before early stopping may end the run (0 = no minimum).
    #[serde(default = "default_min_epochs")]
    pub min_epochs: usize,
    /// Learning-rate schedule.
    #[serde(default = "default_schedule")]
    pub schedule: Schedule,
    /// Seed of initialization, shuffling, subsampling and training rotations.
    #[serde(default)]
    pub seed: u64,
    /// Window length and stride.
    #[serde(default = "default_window")]
    pub window: WindowConfig,
    /// Rotation applied to the training traces (and to the validation traces when
    /// `val_rotation` is `train`).
    #[serde(default = "default_rotation")]
    pub train_rotation: RotationSpec,
    /// Rotation regime of the validation traces: unrotated, or the training one.
    #[serde(default = "default_val_rotation")]
    pub val_rotation: ValRotation,
    /// false: the rotation is drawn once (the paper's protocol); true: redrawn every epoch.
    #[serde(default)]
    pub rotation_redraw: bool,
    /// Augmentation of the training windows (time stretch, offset, gain), drawn anew every
    /// epoch; none by default (and then left out of the serialized config).
    #[serde(default, skip_serializing_if = "Augment::is_none")]
    pub augment: Augment,
    /// Training windows drawn anew every epoch: the ends `epoch_stride` samples apart from
    /// a random offset per trace and epoch (seeded), instead of the fixed `window.stride`
    /// grid. With `window.stride` 20 and `epoch_stride` 80 an epoch visits a quarter of the
    /// windows, and over the run every start sample. Validation and test windows keep
    /// `window.stride`. None (left out of the serialized config): the fixed grid.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub epoch_stride: Option<usize>,
    /// Averaged weights: the decay in (0, 1) of an exponential moving average of the
    /// parameters, moved after every step (0.999: about the last 1,000 steps). The average
    /// is validated, kept as the best weights and written as the network. None (left out
    /// of the serialized config): the raw weights.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ema: Option<f64>,
    /// Random subset of at most this many training windows (fixed for the run).
    #[serde(default)]
    pub max_train_windows: Option<usize>,
    /// Random subset of at most this many validation windows.
    #[serde(default)]
    pub max_val_windows: Option<usize>,
    /// Convolution implementation (same results, different speed).
    #[serde(default)]
    pub conv_impl: ConvImpl,
    /// Order of the network's sums: `fast` (this CPU's fastest kernels; the default, left
    /// out of the serialized config) or `reproducible` (one fixed order, the same figures on
    /// every x86-64 machine; MagNet archs with the dilated convolution).
    #[serde(default, skip_serializing_if = "Numerics::is_fast")]
    pub numerics: Numerics,
    /// A warm start: a finished run directory whose weights the network starts from, and
    /// whose normalizer (fitted on its own training traces) the run keeps, instead of a
    /// seeded initialization and a normalizer fitted here. Its network must have the same
    /// architecture and input features. None (left out of the serialized config): a cold
    /// start.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init_from: Option<PathBuf>,
    /// Continue from `run_dir/checkpoint` when it exists.
    #[serde(default)]
    pub resume: bool,
}

impl TrainConfig {
    /// The defaults for `arch`: the paper's protocol as `magcli train` runs it (4 s windows
    /// at a 0.4 s stride, at most [`Self::DEFAULT_EPOCHS`] epochs with early stopping after
    /// [`Self::DEFAULT_MIN_EPOCHS`], reduce-on-plateau, batches of 16, averaged weights, no
    /// rotation, no augmentation). A run
    /// of fewer epochs than the minimum sets `min_epochs` too ([`TrainConfig::check`] says so).
    ///
    /// ```
    /// use magnet_model::{Arch, train::TrainConfig};
    /// let cfg = TrainConfig::new(Arch::S);
    /// assert_eq!((cfg.epochs, cfg.window.len, cfg.window.stride), (40, 200, 20));
    /// assert_eq!((cfg.batch_size, cfg.ema), (16, Some(0.999)));
    /// assert_eq!(cfg.schedule.to_string(), "plateau:0.5:4:0.00001");
    /// let short = TrainConfig { epochs: 2, min_epochs: 0, ..TrainConfig::new(Arch::S) };
    /// assert!(short.check().is_ok());
    /// ```
    pub fn new(arch: Arch) -> Self {
        TrainConfig {
            arch,
            layers: None,
            epochs: default_epochs(),
            batch_size: default_batch(),
            lr: default_lr(),
            weight_decay: 0.0,
            loss: Loss::Mae,
            patience: default_patience(),
            min_epochs: default_min_epochs(),
            schedule: default_schedule(),
            seed: 0,
            window: default_window(),
            train_rotation: RotationSpec::None,
            val_rotation: default_val_rotation(),
            rotation_redraw: false,
            augment: Augment::default(),
            epoch_stride: Self::DEFAULT_EPOCH_STRIDE,
            ema: Self::DEFAULT_EMA,
            max_train_windows: None,
            max_val_windows: None,
            conv_impl: ConvImpl::default(),
            numerics: Numerics::Fast,
            init_from: None,
            resume: false,
        }
    }

    /// Whether early stopping ends the run after `epochs_done` epochs, the last
    /// `bad_epochs` of them without a new best: `patience` flat epochs, never before
    /// `min_epochs`, and only before the maximum `epochs` (patience running out at the last
    /// epoch is a full run, not an early stop).
    ///
    /// ```
    /// use magnet_model::{Arch, train::TrainConfig};
    /// let mut cfg = TrainConfig::new(Arch::S);
    /// (cfg.patience, cfg.min_epochs, cfg.epochs) = (3, 10, 60);
    /// assert!(!cfg.stops_early(3, 8)); // flat long enough, but before the minimum
    /// assert!(cfg.stops_early(3, 10));
    /// assert!(!cfg.stops_early(2, 30));
    /// assert!(!cfg.stops_early(3, 60)); // the last epoch: the run ends anyway
    /// ```
    pub fn stops_early(&self, bad_epochs: usize, epochs_done: usize) -> bool {
        self.patience > 0
            && bad_epochs >= self.patience
            && epochs_done >= self.min_epochs
            && epochs_done < self.epochs
    }

    /// Validates every field; errors name the field.
    pub fn check(&self) -> Result<ValidTrainConfig> {
        let err = |k: &str, m: String| ModelError::config(k, m);
        if self.epochs == 0 {
            return Err(err("epochs", "must be at least 1".into()));
        }
        if self.batch_size == 0 {
            return Err(err("batch_size", "must be at least 1".into()));
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return Err(err("lr", format!("{} is not a positive number", self.lr)));
        }
        if !(self.weight_decay.is_finite() && self.weight_decay >= 0.0) {
            return Err(err(
                "weight_decay",
                format!("{} is not a number >= 0", self.weight_decay),
            ));
        }
        self.schedule.check(self.lr)?;
        if self.min_epochs > self.epochs {
            return Err(err(
                "min_epochs",
                format!("{} is more than epochs = {}", self.min_epochs, self.epochs),
            ));
        }
        self.window.check()?;
        self.augment.check().map_err(|e| err("augment", e))?;
        self.train_rotation
            .check()
            .map_err(|e| err("train_rotation", e.to_string()))?;
        if self.epoch_stride.is_some() && self.max_train_windows.is_some() {
            return Err(err(
                "epoch_stride",
                "draws the training windows every epoch; it does not combine with \
                 max_train_windows"
                    .into(),
            ));
        }
        if let Some(d) = self.ema
            && !(d > 0.0 && d < 1.0)
        {
            return Err(err("ema", format!("{d} is not in (0, 1)")));
        }
        for (key, v) in [
            ("epoch_stride", self.epoch_stride),
            ("max_train_windows", self.max_train_windows),
            ("max_val_windows", self.max_val_windows),
        ] {
            if v == Some(0) {
                return Err(err(key, "must be at least 1 when set".into()));
            }
        }
        if self.numerics == Numerics::Reproducible
            && (self.arch == Arch::Lstm || self.conv_impl != ConvImpl::Dilated)
        {
            return Err(err(
                "numerics",
                format!(
                    "`reproducible` needs a MagNet arch (s, xl, cnn) with the dilated \
                     convolution, not arch {} with conv_impl {}",
                    self.arch,
                    self.conv_impl.name()
                ),
            ));
        }
        if let Some(layers) = &self.layers {
            // Checks the table (and that the arch takes one) on a dummy channel count.
            self.arch.network(1, Some(layers))?;
        }
        Ok(ValidTrainConfig(self.clone()))
    }
}

/// A [`TrainConfig`] that passed [`TrainConfig::check`].
#[derive(Debug, Clone, PartialEq)]
pub struct ValidTrainConfig(TrainConfig);

impl std::ops::Deref for ValidTrainConfig {
    type Target = TrainConfig;
    fn deref(&self) -> &TrainConfig {
        &self.0
    }
}

/// What one epoch did (also one line of `metrics.jsonl`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochReport {
    /// 1-based epoch number.
    pub epoch: usize,
    /// Maximum number of epochs.
    pub epochs: usize,
    /// Mean training loss over the epoch's batches.
    pub train_loss: f64,
    /// Mean Euclidean training error in metres (model in training state, during the epoch).
    pub train_mae_m: f64,
    /// Mean Euclidean validation error in metres (`None` without validation windows).
    pub val_mae_m: Option<f64>,
    /// Learning rate of the epoch.
    pub lr: f64,
    /// Wall time of the epoch (training + validation), seconds.
    pub seconds: f64,
    /// Training windows per second over the epoch's training part.
    pub windows_per_s: f64,
    /// True when this epoch is the best so far (its weights are kept).
    pub is_best: bool,
    /// 1-based best epoch so far.
    pub best_epoch: usize,
}

/// Result of [`Training::run`](super::Training::run).
#[derive(Debug, Clone, PartialEq)]
pub struct TrainOutcome {
    /// The run directory (an artifact: config.json, weights.bpk = best weights, meta.json).
    pub run_dir: PathBuf,
    /// 1-based best epoch (0 if no epoch finished).
    pub best_epoch: usize,
    /// Its validation error in metres (training error when there is no validation set);
    /// `None` if no epoch finished.
    pub best_mae_m: Option<f64>,
    /// Epochs completed in total (resumed ones included).
    pub epochs_done: usize,
    /// Stopped by patience.
    pub stopped_early: bool,
    /// Learning rate of the last epoch.
    pub final_lr: Option<f64>,
    /// Stopped by the stop flag (resume with `resume = true`).
    pub interrupted: bool,
}
