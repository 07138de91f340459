//! Settings resolve in one place: command-line flags over a TOML experiment file over the
//! library's defaults ([`TrainSettings`]).
//! Unknown keys and bad values are errors naming the key and the allowed values.
// The doc comments of the clap structs here are the terminal help texts (plain text with
// <PLACEHOLDERS> and SPEC:GRAMMAR), not rustdoc markdown: its HTML and link checks do not
// apply to them.
#![allow(rustdoc::invalid_html_tags, rustdoc::broken_intra_doc_links)]
use std::path::{Path, PathBuf};

use anyhow::Result;
use clap::Args;
use magnet_model::TrainConfig;
use serde::{Deserialize, Serialize};

use crate::exit::usage;

/// The settings of a training: every key optional, `None` = not given. One type is both the
/// flags of `magcli train` (flattened into its arguments; the keys without a flag are
/// `arg(skip)`) and the TOML experiment file, and [`TrainSettings::over`] merges them by one
/// rule; the defaults are the library's ([`magnet_model::TrainConfig::new`]), which the help
/// text prints. Adding a training option is a field here plus its use. Example file:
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
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, Args)]
#[serde(deny_unknown_fields)]
pub struct TrainSettings {
    /// Synthetic preset or MagPIE building (the flag is `--building` of the data arguments).
    #[arg(skip)]
    pub building: Option<String>,
    /// Data path (the flag is `--data`).
    #[arg(skip)]
    pub data: Option<PathBuf>,
    /// Data format: auto, magpie, ilc, csv (the flag is `--format`).
    #[arg(skip)]
    pub format: Option<String>,
    /// Input features: inv = (|M|, M·g), rotation invariant; raw = (Mx, My, Mz).
    #[arg(long, value_name = "inv|raw")]
    pub features: Option<String>,
    /// Network: s = MagNetS, xl = MagNetXL, cnn = plain CNN baseline, lstm = LSTM baseline
    /// [default: s].
    #[arg(long, value_name = "s|xl|cnn|lstm")]
    pub model: Option<String>,
    /// Maximum epochs (early stopping may end sooner).
    #[arg(long, value_name = "N", help = format!(
        "Maximum epochs (early stopping may end sooner) [default: {}]", TrainConfig::DEFAULT_EPOCHS))]
    pub epochs: Option<usize>,
    /// Early stopping: end after N epochs without a new best validation error (0 = never).
    #[arg(long, value_name = "N", help = format!(
        "Early stopping: end after N epochs without a new best validation error (0 = never) \
         [default: {}]", TrainConfig::DEFAULT_PATIENCE))]
    pub patience: Option<usize>,
    /// Epochs always trained before early stopping may end the run.
    #[arg(long, value_name = "N", help = format!(
        "Epochs always trained before early stopping may end the run [default: {}, at most \
         --epochs]", TrainConfig::DEFAULT_MIN_EPOCHS))]
    pub min_epochs: Option<usize>,
    /// Learning-rate schedule: constant, cosine[:MIN_LR], step:EVERY:GAMMA or
    /// plateau[:FACTOR[:PATIENCE[:MIN_LR]]] (reduce on plateau).
    #[arg(long, value_name = "SPEC", help = format!(
        "Learning-rate schedule: constant, cosine[:MIN_LR], step:EVERY:GAMMA or \
         plateau[:FACTOR[:PATIENCE[:MIN_LR]]] (reduce on plateau) [default: {}]",
        TrainConfig::DEFAULT_SCHEDULE))]
    pub schedule: Option<String>,
    /// Validation data: none = unrotated, train = under the training rotation (a random one
    /// drawn once, seeded).
    #[arg(long, value_name = "none|train", help = format!(
        "Validation data: none = unrotated, train = under the training rotation (a random one \
         drawn once, seeded) [default: {}]", TrainConfig::DEFAULT_VAL_ROTATION))]
    pub val_rotation: Option<String>,
    /// Rotation of the training data: none, fixed:AXIS:DEG (AXIS x|y|z|all) or
    /// random:SIGMA_DEG[:PERIOD_S] [default: none].
    #[arg(long, value_name = "SPEC")]
    pub train_rotation: Option<String>,
    /// Redraw random training rotations every epoch (augmentation) instead of once.
    #[arg(long, num_args = 0, default_missing_value = "true")]
    pub redraw_rotation: Option<bool>,
    /// Augment the training windows, drawn anew every epoch: none, or comma-separated
    /// stretch=S (time stretch up to 1+S), offset=UT (per-window channel offset, µT s.d.),
    /// gain=G (per-window channel gain s.d.), e.g. stretch=0.15,offset=1.5 [default: none].
    #[arg(long, value_name = "SPEC")]
    pub augment: Option<String>,
    /// Seed of split, initialization and shuffling [default: 0].
    #[arg(long, value_name = "N")]
    pub seed: Option<u64>,
    /// Batch size.
    #[arg(long, value_name = "N", help = format!(
        "Batch size [default: {}]", TrainConfig::DEFAULT_BATCH_SIZE))]
    pub batch_size: Option<usize>,
    /// Learning rate.
    #[arg(long, value_name = "LR", help = format!(
        "Learning rate [default: {}]", TrainConfig::DEFAULT_LR))]
    pub lr: Option<f64>,
    /// Adam weight decay [default: 0].
    #[arg(skip)]
    pub weight_decay: Option<f64>,
    /// Window length in samples [default: the paper's 200].
    #[arg(skip)]
    pub window: Option<usize>,
    /// Window stride of the training windows in samples.
    #[arg(long, value_name = "N", help = format!(
        "Window stride of the training windows in samples [default: {}]",
        TrainConfig::DEFAULT_WINDOW.stride))]
    pub stride: Option<usize>,
    /// Training windows drawn anew every epoch, N samples apart from a random offset per
    /// trace (80 with --stride 20: a quarter of the windows per epoch, every start sample
    /// over the run); 0 = the fixed --stride grid every epoch. Validation and test keep
    /// --stride.
    #[arg(long, value_name = "N", help = format!(
        "Training windows drawn anew every epoch, N samples apart from a random offset per \
         trace (80 with --stride 20: a quarter of the windows per epoch, every start sample \
         over the run); 0 = the fixed --stride grid every epoch; validation and test keep \
         --stride [default: {}]",
        TrainConfig::DEFAULT_EPOCH_STRIDE.map_or(0, |n| n)))]
    pub epoch_stride: Option<usize>,
    /// Averaged weights: validate, keep and write an exponential moving average of the
    /// parameters with this decay per step (0.999: about the last 1,000 steps) instead of
    /// the raw weights; 0 = the raw weights.
    #[arg(long, value_name = "DECAY", help = format!(
        "Averaged weights: validate, keep and write an exponential moving average of the \
         parameters with this decay per step (0.999: about the last 1,000 steps) instead of \
         the raw weights; 0 = the raw weights [default: {}]",
        TrainConfig::DEFAULT_EMA.map_or(0.0, |d| d)))]
    pub ema: Option<f64>,
    /// Order of the network's sums: fast (this CPU's fastest kernels; a figure repeats to
    /// the digit on one machine) or reproducible (one fixed order: the same figures on every
    /// x86-64 machine, slower) [default: fast].
    #[arg(long, value_name = "fast|reproducible")]
    pub numerics: Option<String>,
    /// Longer context: average the features over blocks of N samples before windowing
    /// (5: 10 Hz, a 200-sample window spans 20 s; window, stride and test stride then
    /// count blocks) [default: 1, the paper's 50 Hz].
    #[arg(long, value_name = "N")]
    pub decimate: Option<usize>,
    /// Test window stride [default: 50, 1 s at 50 Hz].
    #[arg(skip)]
    pub test_stride: Option<usize>,
    /// Split: auto, fraction:TRAIN:VAL, by-path[:TRAIN:VAL], or a manifest path.
    #[arg(skip)]
    pub split: Option<String>,
    /// Gravity estimator.
    #[arg(skip)]
    pub gravity: Option<magcore::gravity::GravityConfig>,
    /// Custom layer table of MagNet (filters, kernel, dilation per layer).
    #[arg(skip)]
    pub layers: Option<Vec<magnet_model::ConvLayer>>,
    /// Cap on training windows per epoch (for quick runs).
    #[arg(skip)]
    pub max_train_windows: Option<usize>,
    /// Warm start: begin from the weights (and keep the normalizer) of this finished run,
    /// which must have the same network and features, instead of a seeded initialization.
    #[arg(long, value_name = "RUN_DIR")]
    pub init_from: Option<PathBuf>,
    /// Validate on a fixed random subset of at most N windows (cheaper validation; the
    /// subset is drawn once from the run seed) [default: every validation window].
    #[arg(long, value_name = "N")]
    pub max_val_windows: Option<usize>,
    /// Cluster options of `magcli sweep --launcher slurm`.
    #[arg(skip)]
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
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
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

impl TrainSettings {
    /// Reads and checks a TOML experiment file; unknown keys are errors naming the key.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| usage(format!("--config {}: {e}", path.display())))?;
        toml::from_str(&text).map_err(|e| usage(format!("--config {}: {e}", path.display())))
    }

    /// Reads the file if a path is given, else the empty file.
    pub fn load_opt(path: Option<&Path>) -> Result<Self> {
        path.map_or_else(|| Ok(Self::default()), Self::load)
    }

    /// These settings over `file`'s, the one merge rule: each key set here wins, the others
    /// are the file's (a table such as `gravity` is taken whole). It works on the serialized
    /// keys (TOML tables, which leave out what is not given and keep NaN a number), so a new
    /// field merges without code here.
    pub fn over(self, file: TrainSettings) -> Result<TrainSettings> {
        let table = |s: &TrainSettings| match toml::Value::try_from(s) {
            Ok(toml::Value::Table(t)) => Ok(t),
            Ok(other) => Err(usage(format!("settings: not a table: {other}"))),
            Err(e) => Err(usage(format!("settings: {e}"))),
        };
        let mut merged = table(&file)?;
        merged.extend(table(&self)?);
        toml::Value::Table(merged)
            .try_into()
            .map_err(|e| usage(format!("settings: {e}")))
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn given_keys_win_and_the_others_are_the_files() {
        let flags = TrainSettings {
            epochs: Some(5),
            lr: Some(f64::NAN),
            ..Default::default()
        };
        let file = TrainSettings {
            epochs: Some(30),
            batch_size: Some(16),
            gravity: Some(magcore::gravity::GravityConfig::default()),
            layers: Some(vec![magnet_model::ConvLayer {
                filters: 4,
                kernel: 3,
                dilation: 2,
            }]),
            ..Default::default()
        };
        let both = flags.over(file.clone()).unwrap();
        assert_eq!((both.epochs, both.batch_size), (Some(5), Some(16)));
        assert!(
            both.lr.unwrap().is_nan(),
            "a NaN given stays given (and is then refused)"
        );
        assert_eq!((&both.gravity, &both.layers), (&file.gravity, &file.layers));
        assert_eq!(TrainSettings::default().over(file.clone()).unwrap(), file);
    }
}
