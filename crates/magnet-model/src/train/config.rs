//! Training settings: [`TrainConfig`] (TOML/JSON, checked into a [`ValidTrainConfig`]), the
//! loss and learning-rate schedule, and what a run reports ([`EpochReport`], [`TrainOutcome`]).
use std::path::PathBuf;

use magcore::rotation::RotationSpec;
use magcore::window::WindowConfig;
use serde::{Deserialize, Serialize};

use crate::conv::ConvImpl;
use crate::error::{ModelError, Result};
use crate::magnet::ConvLayer;
use crate::network::Arch;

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

/// Learning-rate schedule, evaluated once per epoch.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Schedule {
    /// The base rate every epoch.
    #[default]
    Constant,
    /// Cosine decay from the base rate (epoch 0) towards `min_lr` (after the last epoch).
    Cosine {
        /// Final rate.
        #[serde(default)]
        min_lr: f64,
    },
    /// Multiply by `gamma` every `every` epochs.
    Step {
        /// Epochs between decays.
        every: usize,
        /// Factor per decay, in (0, 1].
        gamma: f64,
    },
}

impl Schedule {
    /// Learning rate of 0-based `epoch` out of `epochs`.
    pub fn lr(&self, base: f64, epoch: usize, epochs: usize) -> f64 {
        match *self {
            Schedule::Constant => base,
            Schedule::Cosine { min_lr } => {
                let f = epoch as f64 / epochs.max(1) as f64;
                min_lr + 0.5 * (base - min_lr) * (1.0 + (std::f64::consts::PI * f).cos())
            }
            Schedule::Step { every, gamma } => base * gamma.powi((epoch / every.max(1)) as i32),
        }
    }
}

fn default_epochs() -> usize {
    100
}
fn default_batch() -> usize {
    64
}
fn default_lr() -> f64 {
    1e-3
}
fn default_patience() -> usize {
    10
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
/// assert_eq!(valid.batch_size, 64);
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
    /// Learning-rate schedule.
    #[serde(default)]
    pub schedule: Schedule,
    /// Seed of initialization, shuffling, subsampling and training rotations.
    #[serde(default)]
    pub seed: u64,
    /// Window length and stride.
    #[serde(default)]
    pub window: WindowConfig,
    /// Rotation applied to the training traces only (validation is never rotated).
    #[serde(default = "default_rotation")]
    pub train_rotation: RotationSpec,
    /// false: the rotation is drawn once (the paper's protocol); true: redrawn every epoch.
    #[serde(default)]
    pub rotation_redraw: bool,
    /// Random subset of at most this many training windows (fixed for the run).
    #[serde(default)]
    pub max_train_windows: Option<usize>,
    /// Random subset of at most this many validation windows.
    #[serde(default)]
    pub max_val_windows: Option<usize>,
    /// Convolution implementation (same results, different speed).
    #[serde(default)]
    pub conv_impl: ConvImpl,
    /// Continue from `run_dir/checkpoint` when it exists.
    #[serde(default)]
    pub resume: bool,
}

impl TrainConfig {
    /// Defaults for `arch`.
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
            schedule: Schedule::Constant,
            seed: 0,
            window: WindowConfig::default(),
            train_rotation: RotationSpec::None,
            rotation_redraw: false,
            max_train_windows: None,
            max_val_windows: None,
            conv_impl: ConvImpl::default(),
            resume: false,
        }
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
        match self.schedule {
            Schedule::Constant => {}
            Schedule::Cosine { min_lr } => {
                if !(min_lr.is_finite() && min_lr >= 0.0 && min_lr <= self.lr) {
                    return Err(err(
                        "schedule.min_lr",
                        format!("{min_lr} is not in [0, lr = {}]", self.lr),
                    ));
                }
            }
            Schedule::Step { every, gamma } => {
                if every == 0 {
                    return Err(err("schedule.every", "must be at least 1".into()));
                }
                if !(gamma.is_finite() && gamma > 0.0 && gamma <= 1.0) {
                    return Err(err("schedule.gamma", format!("{gamma} is not in (0, 1]")));
                }
            }
        }
        self.window.check()?;
        self.train_rotation
            .check()
            .map_err(|e| err("train_rotation", e.to_string()))?;
        for (key, v) in [
            ("max_train_windows", self.max_train_windows),
            ("max_val_windows", self.max_val_windows),
        ] {
            if v == Some(0) {
                return Err(err(key, "must be at least 1 when set".into()));
            }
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

/// Result of [`train`].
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
    /// Stopped by the stop flag (resume with `resume = true`).
    pub interrupted: bool,
}
