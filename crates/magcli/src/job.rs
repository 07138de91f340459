//! A training job with every setting resolved (given settings over TOML file over defaults),
//! independent of clap: commands fill [`TrainOverrides`] from their flags. It is written to
//! `job.json` (and `run.json`) and read back by `--resume`, sweeps and `eval`.
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use magcore::features::FeatureSet;
use magcore::io::Format;
use magcore::pipeline::{Pipeline, Prepared};
use magcore::rotation::{RotationMode, RotationSpec};
use magcore::split::SplitSpec;
use magcore::window::WindowConfig;
use magnet_model::Arch;
use magnet_model::train::{Schedule, TrainConfig};
use serde::{Deserialize, Serialize};

use crate::cli::DataArgs;
use crate::data::{self, Loaded, MAGPIE_BUILDINGS};
use crate::exit::usage;
use crate::settings::{TrainSettings, parse};

/// Default stride of test windows (1 s at 50 Hz).
pub const DEFAULT_TEST_STRIDE: usize = 50;
/// Name of the resolved job inside a run directory.
pub const JOB_FILE: &str = "job.json";

/// The settings given for one training (flags, a sweep's grid) over the experiment file's.
#[derive(Debug, Clone, Default)]
pub struct TrainOverrides {
    /// Where the data come from.
    pub source: DataArgs,
    /// TOML experiment file.
    pub config: Option<PathBuf>,
    /// The given settings under the experiment file's keys; `None` = not given, so the
    /// file's value or the default applies.
    pub given: TrainSettings,
}

/// Everything a training run needs, resolved.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainJob {
    /// Synthetic preset or MagPIE building.
    pub building: Option<String>,
    /// Data path.
    pub data: Option<PathBuf>,
    /// Data format.
    pub format: Format,
    /// Cache folder of generated data.
    pub data_dir: Option<PathBuf>,
    /// Split rule: auto, fraction:TRAIN:VAL, by-path:TRAIN:VAL, or a manifest path.
    pub split: SplitSpec,
    /// Stride of test windows.
    pub test_stride: usize,
    /// Feature pipeline.
    pub pipeline: Pipeline,
    /// Training settings (network, optimizer, windows, rotation, seed).
    pub train: TrainConfig,
}

impl TrainJob {
    /// Resolves the given settings over the experiment file over defaults. A MagPIE
    /// building without a data path resolves to the MagPIE folder holding it
    /// ([`data::magpie_copy`]), so the job names its data.
    pub fn resolve(a: &TrainOverrides) -> Result<TrainJob> {
        let f = a
            .given
            .clone()
            .over(TrainSettings::load_opt(a.config.as_deref())?)?;
        let building = a.source.building.clone().or(f.building.clone());
        let mut data = a.source.data.clone().or(f.data.clone());
        match (&building, &data) {
            (None, None) => {
                return Err(usage(
                    "give --building NAME or --data PATH (or set them in --config)",
                ));
            }
            (Some(b), None) if MAGPIE_BUILDINGS.contains(&b.as_str()) => {
                data = Some(data::magpie_copy(b, a.source.magpie_dir.as_deref())?);
            }
            _ => {}
        }
        let format = match data::format(&a.source.format)? {
            Format::Auto => match &f.format {
                Some(s) => data::format(s)?,
                None => Format::Auto,
            },
            given => given,
        };
        let features: FeatureSet = parse("--features", f.features.as_deref().unwrap_or("inv"))?;
        let train = resolve_train(&f)?;
        let pipeline = resolve_pipeline(features, &f)?;
        Ok(TrainJob {
            building,
            data,
            format,
            data_dir: a.source.data_dir.clone(),
            split: f.split.as_deref().unwrap_or("auto").parse::<SplitSpec>()?,
            test_stride: f.test_stride.unwrap_or(DEFAULT_TEST_STRIDE),
            pipeline,
            train,
        })
    }

    /// Reads the job of a run directory written by `magcli train` (`what` names the flag
    /// that named the folder, for the error).
    pub fn read(dir: &Path, what: &str) -> Result<TrainJob> {
        let path = dir.join(JOB_FILE);
        let text = std::fs::read_to_string(&path).map_err(|e| {
            usage(format!(
                "{what} {}: not a run directory of magcli train ({JOB_FILE}: {e})",
                dir.display()
            ))
        })?;
        serde_json::from_str(&text).with_context(|| format!("reading {}", path.display()))
    }

    /// Where the job's data come from.
    pub fn source(&self) -> DataArgs {
        DataArgs {
            building: self.building.clone(),
            data: self.data.clone(),
            format: self.format.to_string(),
            data_dir: self.data_dir.clone(),
            magpie_dir: None,
        }
    }

    /// Loads the job's data.
    pub fn load(&self) -> Result<Loaded> {
        data::load(&self.source())
    }

    /// A default run directory name.
    pub fn default_out(&self, label: &str) -> PathBuf {
        PathBuf::from("runs").join(format!(
            "{label}-{}-{}-seed{}",
            self.pipeline.features, self.train.arch, self.train.seed
        ))
    }
}

/// The training settings: network, optimizer, windows, rotation, seed. What is not given is
/// the library's default ([`TrainConfig::new`]); two defaults bend to what is given (given
/// values are checked as given): the minimum epochs to at most `epochs`, the plateau
/// schedule's floor to at most `lr`.
pub(crate) fn resolve_train(f: &TrainSettings) -> Result<TrainConfig> {
    let arch: Arch = parse("--model", f.model.as_deref().unwrap_or("s"))?;
    let d = TrainConfig::new(arch);
    let mut t = TrainConfig {
        layers: f.layers.clone(),
        epochs: f.epochs.unwrap_or(d.epochs),
        batch_size: f.batch_size.unwrap_or(d.batch_size),
        lr: f.lr.unwrap_or(d.lr),
        weight_decay: f.weight_decay.unwrap_or(d.weight_decay),
        patience: f.patience.unwrap_or(d.patience),
        seed: f.seed.unwrap_or(d.seed),
        window: WindowConfig {
            len: f.window.unwrap_or(d.window.len),
            stride: f.stride.unwrap_or(d.window.stride),
        },
        rotation_redraw: f.redraw_rotation.unwrap_or(d.rotation_redraw),
        epoch_stride: match f.epoch_stride {
            Some(0) => None,
            Some(n) => Some(n),
            None => d.epoch_stride,
        },
        ema: match f.ema {
            Some(0.0) => None,
            Some(decay) => Some(decay),
            None => d.ema,
        },
        max_train_windows: f.max_train_windows.or(d.max_train_windows),
        max_val_windows: f.max_val_windows.or(d.max_val_windows),
        init_from: f.init_from.clone().or(d.init_from),
        ..d
    };
    t.min_epochs = f.min_epochs.unwrap_or(d.min_epochs.min(t.epochs));
    t.schedule = match f.schedule.as_deref() {
        Some(s) => parse("--schedule", s)?,
        None => match d.schedule {
            Schedule::Plateau {
                factor,
                patience,
                min_lr,
            } => Schedule::Plateau {
                factor,
                patience,
                min_lr: min_lr.min(t.lr),
            },
            other => other,
        },
    };
    if let Some(v) = &f.val_rotation {
        t.val_rotation = parse("--val-rotation", v)?;
    }
    if let Some(r) = &f.train_rotation {
        t.train_rotation = parse::<RotationSpec>("--train-rotation", r)?;
    }
    if let Some(a) = &f.augment {
        t.augment = parse("--augment", a)?;
    }
    if let Some(n) = &f.numerics {
        t.numerics = parse("--numerics", n)?;
    }
    t.check().map_err(|e| usage(e.to_string()))?;
    Ok(t)
}

/// The feature pipeline of `features`: gravity, decimation.
fn resolve_pipeline(features: FeatureSet, f: &TrainSettings) -> Result<Pipeline> {
    let pipeline = Pipeline {
        features,
        gravity: f.gravity.unwrap_or_default(),
        rotation_mode: RotationMode::MagAndGravity,
        decimate: f.decimate.unwrap_or(1),
    };
    if pipeline.decimate == 0 {
        return Err(usage("--decimate must be at least 1 (1 = no decimation)"));
    }
    Ok(pipeline)
}

/// Prepares every trace (gravity once per trace).
pub fn prepare(pipeline: &Pipeline, loaded: &Loaded) -> Result<Vec<Prepared>> {
    let pb = crate::progress::bar(loaded.traces.len() as u64, "preparing");
    let out = loaded
        .traces
        .iter()
        .map(|t| {
            pb.inc(1);
            pipeline.prepare(t)
        })
        .collect::<magcore::Result<Vec<_>>>()?;
    pb.finish_and_clear();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_given_setting_reaches_the_job_and_the_rest_are_the_librarys() {
        let given = TrainSettings {
            epochs: Some(5),
            max_val_windows: Some(7),
            redraw_rotation: Some(true),
            ..Default::default()
        };
        let t = resolve_train(&given).unwrap();
        let d = TrainConfig::new(Arch::S);
        assert_eq!(
            (t.epochs, t.max_val_windows, t.rotation_redraw),
            (5, Some(7), true)
        );
        // The bent default: at most the epochs given.
        assert_eq!(t.min_epochs, 5);
        assert_eq!(
            TrainConfig {
                epochs: d.epochs,
                min_epochs: d.min_epochs,
                max_val_windows: None,
                rotation_redraw: false,
                ..t
            },
            d
        );
    }

    #[test]
    fn ema_zero_means_the_raw_weights_and_absent_means_the_default() {
        let ema = |v: Option<f64>| {
            let f = TrainSettings {
                ema: v,
                ..Default::default()
            };
            resolve_train(&f).unwrap().ema
        };
        assert_eq!(ema(None), TrainConfig::DEFAULT_EMA);
        assert_eq!(ema(Some(0.0)), None);
        assert_eq!(ema(Some(0.99)), Some(0.99));
    }
}
