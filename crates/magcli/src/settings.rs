//! Settings resolve in one place: command-line flags over a TOML experiment file over defaults.
//! Unknown keys and bad values are errors naming the key and the allowed values.
use std::path::{Path, PathBuf};

use anyhow::Result;
use serde::{Deserialize, Serialize};

use crate::exit::usage;

/// A TOML experiment file (every key optional). Example:
///
/// ```toml
/// building = "sim-csl"
/// features = "inv"
/// model = "s"
/// epochs = 30
/// batch_size = 64
/// lr = 0.001
/// seed = 0
/// train_rotation = "random:5"
/// [gravity]
/// kind = "butterworth"
/// cutoff_hz = 0.5
/// zero_phase = true
/// ```
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentFile {
    /// Synthetic preset or MagPIE building.
    pub building: Option<String>,
    /// Data path.
    pub data: Option<PathBuf>,
    /// Data format: auto, magpie, ilc, csv.
    pub format: Option<String>,
    /// inv or raw.
    pub features: Option<String>,
    /// s, xl, cnn, lstm.
    pub model: Option<String>,
    /// Maximum epochs.
    pub epochs: Option<usize>,
    /// Batch size.
    pub batch_size: Option<usize>,
    /// Learning rate.
    pub lr: Option<f64>,
    /// Adam weight decay.
    pub weight_decay: Option<f64>,
    /// Early-stopping patience in epochs.
    pub patience: Option<usize>,
    /// Epochs before early stopping may end a run.
    pub min_epochs: Option<usize>,
    /// Learning-rate schedule spec (constant, cosine[:MIN_LR], step:EVERY:GAMMA,
    /// plateau[:FACTOR[:PATIENCE[:MIN_LR]]]).
    pub schedule: Option<String>,
    /// Validation rotation: none or train.
    pub val_rotation: Option<String>,
    /// Seed.
    pub seed: Option<u64>,
    /// Training rotation spec.
    pub train_rotation: Option<String>,
    /// Redraw random training rotations every epoch.
    pub redraw_rotation: Option<bool>,
    /// Training-window augmentation spec (none, or stretch=S,offset=UT,gain=G).
    pub augment: Option<String>,
    /// Window length in samples.
    pub window: Option<usize>,
    /// Training window stride.
    pub stride: Option<usize>,
    /// Average the features over blocks of this many samples (longer context; 1 = none).
    pub decimate: Option<usize>,
    /// Test window stride.
    pub test_stride: Option<usize>,
    /// Split: auto, fraction:TRAIN:VAL, or a manifest path.
    pub split: Option<String>,
    /// Gravity estimator.
    pub gravity: Option<magcore::gravity::GravityConfig>,
    /// Custom layer table of MagNet (filters, kernel, dilation per layer).
    pub layers: Option<Vec<magnet_model::ConvLayer>>,
    /// Cap on training windows per epoch (for quick runs).
    pub max_train_windows: Option<usize>,
    /// Cluster options of `magcli sweep --launcher slurm`.
    pub slurm: Option<SlurmFile>,
}

/// The `[slurm]` table of an experiment file: cluster options of `magcli sweep --launcher
/// slurm` (the flags of the same names override them). Example:
///
/// ```toml
/// [slurm]
/// partition = "cpu"
/// time = "02:00:00"
/// account = "proj-magloc"
/// cpus_per_task = 2
/// mem = "4G"
/// max_parallel = 100
/// extra = ["--qos=normal", "--constraint=avx2"]
/// ```
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlurmFile {
    /// Partition.
    pub partition: Option<String>,
    /// Time limit per task.
    pub time: Option<String>,
    /// Account.
    pub account: Option<String>,
    /// CPUs per task.
    pub cpus_per_task: Option<usize>,
    /// Memory per task.
    pub mem: Option<String>,
    /// Array tasks at once.
    pub max_parallel: Option<usize>,
    /// Extra sbatch lines.
    pub extra: Option<Vec<String>>,
}

impl ExperimentFile {
    /// Reads and checks a TOML file; unknown keys are errors naming the key.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| usage(format!("--config {}: {e}", path.display())))?;
        toml::from_str(&text).map_err(|e| usage(format!("--config {}: {e}", path.display())))
    }

    /// Reads the file if a path is given, else the empty file.
    pub fn load_opt(path: Option<&Path>) -> Result<Self> {
        path.map_or_else(|| Ok(Self::default()), Self::load)
    }

    /// These settings over `file`'s: each key set here wins, the others are the file's.
    pub fn over(self, file: ExperimentFile) -> ExperimentFile {
        ExperimentFile {
            building: self.building.or(file.building),
            data: self.data.or(file.data),
            format: self.format.or(file.format),
            features: self.features.or(file.features),
            model: self.model.or(file.model),
            epochs: self.epochs.or(file.epochs),
            batch_size: self.batch_size.or(file.batch_size),
            lr: self.lr.or(file.lr),
            weight_decay: self.weight_decay.or(file.weight_decay),
            patience: self.patience.or(file.patience),
            min_epochs: self.min_epochs.or(file.min_epochs),
            schedule: self.schedule.or(file.schedule),
            val_rotation: self.val_rotation.or(file.val_rotation),
            seed: self.seed.or(file.seed),
            train_rotation: self.train_rotation.or(file.train_rotation),
            redraw_rotation: self.redraw_rotation.or(file.redraw_rotation),
            augment: self.augment.or(file.augment),
            window: self.window.or(file.window),
            stride: self.stride.or(file.stride),
            decimate: self.decimate.or(file.decimate),
            test_stride: self.test_stride.or(file.test_stride),
            split: self.split.or(file.split),
            gravity: self.gravity.or(file.gravity),
            layers: self.layers.or(file.layers),
            max_train_windows: self.max_train_windows.or(file.max_train_windows),
            slurm: self.slurm.or(file.slurm),
        }
    }
}

/// Parses `v` with `FromStr`, naming the flag/key on error.
pub fn parse<T>(key: &str, v: &str) -> Result<T>
where
    T: std::str::FromStr,
    T::Err: std::fmt::Display,
{
    v.parse::<T>().map_err(|e| usage(format!("{key}: {e}")))
}

/// Splits a comma-separated list, trimming blanks.
pub fn list(v: &str) -> Vec<String> {
    v.split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(String::from)
        .collect()
}
