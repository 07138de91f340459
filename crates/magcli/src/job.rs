//! A training job with every setting resolved (flags over TOML file over defaults). It is
//! written to `run.json` and read back by `--resume`, sweeps and `eval`.
use std::path::PathBuf;

use anyhow::Result;
use magcore::features::FeatureSet;
use magcore::gravity::GravityConfig;
use magcore::pipeline::{Pipeline, Prepared};
use magcore::rotation::{RotationMode, RotationSpec};
use magcore::split::Split;
use magcore::window::WindowConfig;
use magnet_model::Arch;
use magnet_model::train::TrainConfig;
use serde::{Deserialize, Serialize};

use crate::cli::TrainArgs;
use crate::data::{self, Loaded};
use crate::exit::usage;
use crate::settings::{ExperimentFile, parse};

/// Default stride of test windows (1 s at 50 Hz).
pub const DEFAULT_TEST_STRIDE: usize = 50;
/// Default number of epochs of `magcli train`.
pub const DEFAULT_EPOCHS: usize = 25;
/// Default stride of training windows (0.4 s): overlapping windows 10 samples apart add
/// little but time on a 2-core CPU.
pub const DEFAULT_TRAIN_STRIDE: usize = 20;

/// Everything a training run needs, resolved.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainJob {
    /// Synthetic preset or MagPIE building.
    pub building: Option<String>,
    /// Data path.
    pub data: Option<PathBuf>,
    /// Data format.
    pub format: String,
    /// Cache folder of generated data.
    pub data_dir: Option<PathBuf>,
    /// Split spec: auto, fraction:TRAIN:VAL, or a manifest path.
    pub split: String,
    /// Stride of test windows.
    pub test_stride: usize,
    /// Feature pipeline.
    pub pipeline: Pipeline,
    /// Training settings (network, optimiser, windows, rotation, seed).
    pub train: TrainConfig,
}

impl TrainJob {
    /// Resolves flags over the experiment file over defaults.
    pub fn resolve(a: &TrainArgs) -> Result<TrainJob> {
        let f = ExperimentFile::load_opt(a.config.as_deref())?;
        let building = a.source.building.clone().or(f.building.clone());
        let data = a.source.data.clone().or(f.data.clone());
        if building.is_none() && data.is_none() {
            return Err(usage(
                "give --building NAME or --data PATH (or set them in --config)",
            ));
        }
        let format = if a.source.format != "auto" {
            a.source.format.clone()
        } else {
            f.format.clone().unwrap_or_else(|| "auto".into())
        };
        let features: FeatureSet = parse(
            "--features",
            a.features
                .as_deref()
                .or(f.features.as_deref())
                .unwrap_or("inv"),
        )?;
        let arch: Arch = parse(
            "--model",
            a.model.as_deref().or(f.model.as_deref()).unwrap_or("s"),
        )?;
        let mut t = TrainConfig::new(arch);
        t.layers = f.layers.clone();
        t.epochs = a.epochs.or(f.epochs).unwrap_or(DEFAULT_EPOCHS);
        t.batch_size = a.batch_size.or(f.batch_size).unwrap_or(t.batch_size);
        t.lr = a.lr.or(f.lr).unwrap_or(t.lr);
        t.weight_decay = f.weight_decay.unwrap_or(t.weight_decay);
        t.patience = f.patience.unwrap_or(t.patience);
        t.seed = a.seed.or(f.seed).unwrap_or(0);
        t.window = WindowConfig {
            len: f.window.unwrap_or(200),
            stride: a.stride.or(f.stride).unwrap_or(DEFAULT_TRAIN_STRIDE),
        };
        t.train_rotation = parse::<RotationSpec>(
            "--train-rotation",
            a.train_rotation
                .as_deref()
                .or(f.train_rotation.as_deref())
                .unwrap_or("none"),
        )?;
        t.rotation_redraw = a.redraw_rotation || f.redraw_rotation.unwrap_or(false);
        t.max_train_windows = f.max_train_windows;
        t.check().map_err(|e| usage(e.to_string()))?;
        let pipeline = Pipeline {
            features,
            gravity: f.gravity.unwrap_or_else(GravityConfig::default),
            rotation_mode: RotationMode::MagAndGravity,
            decimate: a.decimate.or(f.decimate).unwrap_or(1),
        };
        if pipeline.decimate == 0 {
            return Err(usage("--decimate must be at least 1 (1 = no decimation)"));
        }
        Ok(TrainJob {
            building,
            data,
            format,
            data_dir: a.source.data_dir.clone(),
            split: f.split.clone().unwrap_or_else(|| "auto".into()),
            test_stride: f.test_stride.unwrap_or(DEFAULT_TEST_STRIDE),
            pipeline,
            train: t,
        })
    }

    /// Loads the job's data.
    pub fn load(&self) -> Result<Loaded> {
        data::load(
            self.building.as_deref(),
            self.data.as_deref(),
            &self.format,
            self.data_dir.as_deref(),
        )
    }

    /// A default run directory name.
    pub fn default_out(&self, label: &str) -> PathBuf {
        PathBuf::from("runs").join(format!(
            "{label}-{}-{}-seed{}",
            self.pipeline.features, self.train.arch, self.train.seed
        ))
    }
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

/// The split of a job: a manifest from the data or the spec, the MagPIE rule for MagPIE
/// data, else 70 % / 15 % / 15 % of the traces by seed.
pub fn split(spec: &str, loaded: &Loaded, ids: &[String], seed: u64) -> Result<Split> {
    let manifest = match spec {
        "auto" => loaded.manifest.clone(),
        s if s.starts_with("fraction:") => None,
        path => Some(PathBuf::from(path)),
    };
    if let Some(m) = manifest {
        let text = std::fs::read_to_string(&m)
            .map_err(|e| usage(format!("split manifest {}: {e}", m.display())))?;
        return Ok(Split::from_manifest(&text, ids, &m)?);
    }
    if let Some(rest) = spec.strip_prefix("fraction:") {
        let parts: Vec<&str> = rest.split(':').collect();
        let (tr, va) = match parts.as_slice() {
            [a, b] => (
                parse::<f64>("split train fraction", a)?,
                parse::<f64>("split val fraction", b)?,
            ),
            _ => {
                return Err(usage(format!(
                    "split `{spec}`: expected fraction:TRAIN:VAL, e.g. fraction:0.7:0.15"
                )));
            }
        };
        return Ok(Split::by_fraction(ids.len(), tr, va, seed)?);
    }
    if loaded.dataset == "magpie" {
        let keys: Vec<(Option<bool>, u32)> = loaded
            .traces
            .iter()
            .map(|t| {
                (
                    t.meta.live_loads,
                    t.meta
                        .trial
                        .split(['.', '-', '_'])
                        .next()
                        .and_then(|n| n.parse().ok())
                        .unwrap_or(0),
                )
            })
            .collect();
        return Ok(Split::magpie_rule(&keys));
    }
    Ok(Split::by_fraction(ids.len(), 0.7, 0.15, seed)?)
}
