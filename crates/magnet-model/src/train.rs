//! Training: an explicit loop (Adam, MAE or MSE on normalised (x, y), per-epoch LR
//! schedule, early stopping on validation error in metres), deterministic by seed and
//! resumable from a checkpoint written after every epoch (and on interruption).
//!
//! Per epoch: windows shuffled by `Pcg64Mcg` seeded from (seed, epoch); batches are
//! filled into one reusable buffer by [`SequenceSet::fill_inputs`]. Features are computed
//! once, unless `rotation_redraw` draws a new training rotation every epoch.
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use burn::module::Module;
use burn::optim::decay::WeightDecayConfig;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use magcore::normalize::Normalizer;
use magcore::pipeline::{Pipeline, Prepared};
use magcore::rotation::RotationSpec;
use magcore::split::Split;
use magcore::window::{SequenceSet, WindowConfig, WindowRef};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Serialize};

use crate::artifact::{self, ArtifactConfig, read_json, write_json};
use crate::conv::ConvImpl;
use crate::error::{ModelError, Result};
use crate::magnet::ConvLayer;
use crate::network::{Arch, Network, NetworkConfig};
use crate::uncertainty::{HeadFitConfig, UNCERTAINTY_FILE, UncertaintyHead};

/// Training loss on the normalised (x, y).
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
    /// Loss on normalised positions.
    #[serde(default)]
    pub loss: Loss,
    /// Epochs without validation improvement before stopping; 0 = never stop early.
    #[serde(default = "default_patience")]
    pub patience: usize,
    /// Learning-rate schedule.
    #[serde(default)]
    pub schedule: Schedule,
    /// Seed of initialisation, shuffling, subsampling and training rotations.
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

/// Trains on the traces `split.train` of `data`, validates on `split.val`, and writes the
/// run directory `run_dir` (artifact, `metrics.jsonl`, `train.json`, `checkpoint/`).
///
/// Features follow `pipeline`; the training rotation applies to the training traces only.
/// The normaliser is fitted on the (rotated) training traces. `on_epoch` is called after
/// every epoch; setting `stop` ends training after the current batch, with a checkpoint.
pub fn train(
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
                data.get(i).cloned().ok_or_else(|| {
                    ModelError::Input(format!(
                        "split.{what} names trace {i}, but there are {} traces",
                        data.len()
                    ))
                })
            })
            .collect()
    };
    let train_prep = pick(&split.train, "train")?;
    let val_prep = pick(&split.val, "val")?;
    let train_set = pipeline.sequences(&train_prep, &p.train_rotation, p.seed)?;
    let val_set = pipeline.sequences(&val_prep, &RotationSpec::None, p.seed)?;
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

/// Seed of epoch `epoch`'s shuffle (and redrawn rotation), from the run seed.
fn epoch_seed(seed: u64, epoch: u64) -> u64 {
    seed ^ (epoch.wrapping_add(1)).wrapping_mul(0x9E37_79B9_7F4A_7C15)
}

/// Directory of the resumable checkpoint inside a run directory.
pub const CHECKPOINT_DIR: &str = "checkpoint";

/// Resumable state (checkpoint/state.json).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct CheckpointState {
    /// Resolved training config (`resume` excluded from the comparison).
    config: TrainConfig,
    network: NetworkConfig,
    normalizer: Normalizer,
    /// 0-based epoch in progress or next.
    epoch: usize,
    /// Batches of `epoch` already done (0 = epoch not started).
    next_batch: usize,
    loss_sum: f64,
    err_sum: f64,
    seen: usize,
    train_seconds: f64,
    best_epoch: usize,
    best_mae_m: Option<f64>,
    bad_epochs: usize,
    /// Shuffle seed of each epoch is `epoch_seed(config.seed, epoch)`.
    seed_schedule: String,
}

struct Checkpoint {
    state: CheckpointState,
    model: Vec<u8>,
    optim: Vec<u8>,
    best: Option<Vec<u8>>,
}

fn checkpoint_write(run_dir: &Path, ck: &Checkpoint) -> Result<()> {
    let dir = run_dir.join(CHECKPOINT_DIR);
    let tmp = run_dir.join("checkpoint.tmp");
    let old = run_dir.join("checkpoint.old");
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(|e| ModelError::io(&tmp, e))?;
    }
    magcore::durable::write_atomic(&tmp.join("model.bpk"), &ck.model)?;
    magcore::durable::write_atomic(&tmp.join("optim.bpk"), &ck.optim)?;
    if let Some(best) = &ck.best {
        magcore::durable::write_atomic(&tmp.join("best.bpk"), best)?;
    }
    write_json(&tmp.join("state.json"), &ck.state)?;
    magcore::durable::replace_dir(&tmp, &dir, &old)?;
    Ok(())
}

fn checkpoint_read(run_dir: &Path) -> Result<Option<Checkpoint>> {
    let mut dir = run_dir.join(CHECKPOINT_DIR);
    if !dir.join("state.json").exists() {
        // A crash between the two renames leaves the previous checkpoint as .old.
        dir = run_dir.join("checkpoint.old");
        if !dir.join("state.json").exists() {
            return Ok(None);
        }
    }
    let read =
        |name: &str| std::fs::read(dir.join(name)).map_err(|e| ModelError::io(dir.join(name), e));
    let state: CheckpointState = read_json(&dir.join("state.json"))?;
    let best = if dir.join("best.bpk").exists() {
        Some(read("best.bpk")?)
    } else {
        None
    };
    Ok(Some(Checkpoint {
        state,
        model: read("model.bpk")?,
        optim: read("optim.bpk")?,
        best,
    }))
}

/// Random subset of at most `max` windows, in their original order.
fn subsample(mut w: Vec<WindowRef>, max: Option<usize>, seed: u64) -> Vec<WindowRef> {
    if let Some(max) = max
        && w.len() > max
    {
        let mut idx: Vec<usize> = (0..w.len()).collect();
        idx.shuffle(&mut Pcg64Mcg::seed_from_u64(seed));
        idx.truncate(max);
        idx.sort_unstable();
        w = idx.into_iter().map(|i| w[i]).collect();
    }
    w
}

/// Prepared windows of one set: normalised features, refs and normalised targets.
struct Windows {
    set: SequenceSet,
    refs: Vec<WindowRef>,
    truth_m: Vec<[f64; 2]>,
    targets: Vec<[f32; 2]>,
}

impl Windows {
    fn new(
        mut set: SequenceSet,
        nz: &Normalizer,
        window: WindowConfig,
        max: Option<usize>,
        seed: u64,
    ) -> Result<Self> {
        nz.apply_set(&mut set)?;
        let refs = subsample(set.windows(window, None), max, seed);
        let truth_m = set.targets(&refs);
        let targets = truth_m.iter().map(|&p| nz.pos_to_target(p)).collect();
        Ok(Windows {
            set,
            refs,
            truth_m,
            targets,
        })
    }
}

/// Mean Euclidean distance in metres between normalised outputs `out` (`[n, 2]` flat) and truth.
fn euclid_sum(nz: &Normalizer, out: &[f32], truth: &[[f64; 2]]) -> f64 {
    out.chunks_exact(2)
        .zip(truth)
        .map(|(o, t)| {
            let p = nz.target_to_pos([o[0], o[1]]);
            magcore::geometry::distance(p, *t)
        })
        .sum()
}

/// Normalised outputs (flat `[n, 2]`) and hidden activations (flat `[n, hidden]`, with
/// `hidden`) of `net` for `refs` of `set`, in batches of `batch`.
pub(crate) fn predict_normalised_embed(
    net: &Network,
    set: &SequenceSet,
    refs: &[WindowRef],
    len: usize,
    batch: usize,
    device: &Device,
) -> Result<(Vec<f32>, Vec<f32>, usize)> {
    let c = set.channels();
    let mut buf = Vec::new();
    let mut out = Vec::with_capacity(refs.len() * 2);
    let mut emb = Vec::new();
    let mut hidden = 0;
    let vec = |t: Tensor<2>| {
        t.into_data()
            .try_into_vec::<f32>()
            .map_err(|e| ModelError::Input(format!("network output: {e:?}")))
    };
    for chunk in refs.chunks(batch.max(1)) {
        set.fill_inputs(chunk, len, &mut buf);
        let x = Tensor::<3>::from_data(TensorData::new(buf.clone(), [chunk.len(), c, len]), device);
        let (y, h) = net.forward_embed(x);
        hidden = h.dims()[1];
        out.extend_from_slice(&vec(y)?);
        emb.extend_from_slice(&vec(h)?);
    }
    Ok((out, emb, hidden))
}

/// Fits the Gaussian uncertainty head of the best weights on the validation windows.
fn fit_uncertainty(
    network: &NetworkConfig,
    best: &[u8],
    val: &Windows,
    nz: &Normalizer,
    len: usize,
    run_dir: &Path,
) -> Result<UncertaintyHead> {
    let device = Device::flex();
    let what = run_dir.join(artifact::WEIGHTS_FILE);
    let net = artifact::network_from_bytes(network, best, &device, &what)?;
    let (out, emb, hidden) =
        predict_normalised_embed(&net, &val.set, &val.refs, len, 256, &device)?;
    let residual: Vec<[f64; 2]> = out
        .chunks_exact(2)
        .zip(&val.truth_m)
        .map(|(o, t)| {
            let p = nz.target_to_pos([o[0], o[1]]);
            [t[0] - p[0], t[1] - p[1]]
        })
        .collect();
    let groups: Vec<usize> = val.refs.iter().map(|r| r.trace).collect();
    UncertaintyHead::fit_grouped(
        &emb,
        hidden,
        &residual,
        &groups,
        HeadFitConfig::default(),
        &artifact::sha256_hex(best),
    )
}

/// The training loop on precomputed (raw, unnormalised) sequence sets.
///
/// `redraw(epoch)` (when given) returns a freshly rotated training set for epochs after
/// the first; it must have the same traces and lengths.
#[allow(clippy::too_many_arguments)]
pub fn fit(
    p: &ValidTrainConfig,
    pipeline: &Pipeline,
    train_set: SequenceSet,
    val_set: SequenceSet,
    mut redraw: Option<&mut dyn FnMut(usize) -> Result<SequenceSet>>,
    run_dir: &Path,
    on_epoch: &mut dyn FnMut(&EpochReport),
    stop: &AtomicBool,
) -> Result<TrainOutcome> {
    let in_channels = train_set.channels();
    if train_set.is_empty() {
        return Err(ModelError::Input("no training traces".into()));
    }
    if in_channels != pipeline.features.channels() {
        return Err(ModelError::FeatureMismatch {
            model: pipeline.features.to_string(),
            model_channels: pipeline.features.channels(),
            input: format!("{in_channels}-channel"),
            input_channels: in_channels,
        });
    }
    if !val_set.is_empty() && val_set.channels() != in_channels {
        return Err(ModelError::Input(format!(
            "validation set has {} channels, training set {in_channels}",
            val_set.channels()
        )));
    }
    let network = p.arch.network(in_channels, p.layers.as_deref())?;
    let network = match network {
        NetworkConfig::MagNet(c) => NetworkConfig::MagNet(c.with_imp(p.conv_impl)),
        other => other,
    };
    let train_ids: Vec<usize> = (0..train_set.len()).collect();
    let nz = Normalizer::fit(&train_set, &train_ids)?;
    let len = p.window.len;
    let sub_seed = p.seed ^ 0x0005_EED0_F5AB;
    let mut train = Windows::new(train_set, &nz, p.window, p.max_train_windows, sub_seed)?;
    let val = Windows::new(
        val_set,
        &nz,
        p.window,
        p.max_val_windows,
        sub_seed.wrapping_add(1),
    )?;
    if train.refs.is_empty() {
        return Err(ModelError::Input(format!(
            "the training traces have no window of {len} samples"
        )));
    }

    std::fs::create_dir_all(run_dir).map_err(|e| ModelError::io(run_dir, e))?;
    let mut resolved = (**p).clone();
    resolved.resume = false;
    write_json(&run_dir.join("train.json"), &resolved)?;

    let device = Device::flex().autodiff();
    device.seed(p.seed);
    let mut model = network.init_seeded(&device, p.seed);
    let mut optim: ModuleOptimizer = {
        let mut a = AdamConfig::new();
        if p.weight_decay > 0.0 {
            a = a.with_weight_decay(Some(WeightDecayConfig::new(p.weight_decay as f32)));
        }
        a.init()
    };
    let mut st = CheckpointState {
        config: resolved.clone(),
        network: network.clone(),
        normalizer: nz.clone(),
        epoch: 0,
        next_batch: 0,
        loss_sum: 0.0,
        err_sum: 0.0,
        seen: 0,
        train_seconds: 0.0,
        best_epoch: 0,
        best_mae_m: None,
        bad_epochs: 0,
        seed_schedule: "epoch e shuffles with Pcg64Mcg(seed ^ (e+1)*0x9E3779B97F4A7C15)".into(),
    };
    let mut best: Option<Vec<u8>> = None;
    let metrics_path = run_dir.join("metrics.jsonl");
    if p.resume
        && let Some(ck) = checkpoint_read(run_dir)?
    {
        let ck_path = run_dir.join(CHECKPOINT_DIR);
        let mut theirs = ck.state.config.clone();
        theirs.epochs = resolved.epochs;
        theirs.patience = resolved.patience;
        let differs = [
            (theirs != resolved, "training configuration"),
            (ck.state.network != network, "network"),
            (
                !normalizers_match(&ck.state.normalizer, &nz),
                "data (normalisation statistics)",
            ),
        ];
        if let Some((_, what)) = differs.iter().find(|d| d.0) {
            return Err(ModelError::config(
                "resume",
                format!(
                    "{} was written with a different {what} (only epochs and patience may change)",
                    ck_path.display()
                ),
            ));
        }
        model =
            artifact::network_from_bytes(&network, &ck.model, &device, &ck_path.join("model.bpk"))?;
        optim = optim
            .from_bytes(burn::tensor::Bytes::from_bytes_vec(ck.optim))
            .map_err(|e| ModelError::record(ck_path.join("optim.bpk"), e))?;
        best = ck.best;
        st = CheckpointState {
            config: resolved.clone(),
            ..ck.state
        };
        tracing::info!(
            epoch = st.epoch,
            batch = st.next_batch,
            "resuming from checkpoint"
        );
    } else if metrics_path.exists() {
        std::fs::remove_file(&metrics_path).map_err(|e| ModelError::io(&metrics_path, e))?;
    }

    let mut buf: Vec<f32> = Vec::new();
    let mut tgt: Vec<f32> = Vec::new();
    let c = in_channels;
    let mut interrupted = false;
    let mut stopped_early = false;
    let n_batches = train.refs.len().div_ceil(p.batch_size);
    while st.epoch < p.epochs && !stopped_early {
        let epoch = st.epoch;
        let prior_seconds = st.train_seconds;
        let t0 = Instant::now();
        if let Some(redraw) = redraw.as_mut()
            && epoch > 0
        {
            train = Windows::new(redraw(epoch)?, &nz, p.window, p.max_train_windows, sub_seed)?;
        }
        let lr = p.schedule.lr(p.lr, epoch, p.epochs);
        let mut order: Vec<usize> = (0..train.refs.len()).collect();
        order.shuffle(&mut Pcg64Mcg::seed_from_u64(epoch_seed(
            p.seed,
            epoch as u64,
        )));
        let mut batch_refs: Vec<WindowRef> = Vec::with_capacity(p.batch_size);
        let mut batch_truth: Vec<[f64; 2]> = Vec::with_capacity(p.batch_size);
        for b in st.next_batch..n_batches {
            let idx = &order[b * p.batch_size..((b + 1) * p.batch_size).min(order.len())];
            batch_refs.clear();
            batch_truth.clear();
            tgt.clear();
            for &i in idx {
                batch_refs.push(train.refs[i]);
                batch_truth.push(train.truth_m[i]);
                tgt.extend_from_slice(&train.targets[i]);
            }
            train.set.fill_inputs(&batch_refs, len, &mut buf);
            let n = idx.len();
            let x = Tensor::<3>::from_data(TensorData::new(buf.clone(), [n, c, len]), &device);
            let y = Tensor::<2>::from_data(TensorData::new(tgt.clone(), [n, 2]), &device);
            let out = model.forward(x);
            let diff = out.clone() - y;
            let loss = match p.loss {
                Loss::Mae => diff.abs().mean(),
                Loss::Mse => diff.powi_scalar(2).mean(),
            };
            let out_v = out
                .into_data()
                .try_into_vec::<f32>()
                .map_err(|e| ModelError::Input(format!("network output: {e:?}")))?;
            st.err_sum += euclid_sum(&nz, &out_v, &batch_truth);
            let grads = GradientsParams::from_grads(loss.backward(), &model);
            st.loss_sum += loss.into_scalar::<f32>() as f64 * n as f64;
            model = optim.step(lr, model, grads);
            st.seen += n;
            st.next_batch = b + 1;
            if stop.load(Ordering::Relaxed) && st.next_batch < n_batches {
                interrupted = true;
                break;
            }
        }
        st.train_seconds = prior_seconds + t0.elapsed().as_secs_f64();
        if interrupted {
            save_checkpoint(run_dir, &st, &model, &optim, &best)?;
            break;
        }
        let val_mae = if val.refs.is_empty() {
            None
        } else {
            let v = model.valid();
            let (out, _, _) =
                predict_normalised_embed(&v, &val.set, &val.refs, len, 256, &Device::flex())?;
            Some(euclid_sum(&nz, &out, &val.truth_m) / val.refs.len() as f64)
        };
        let seen = st.seen.max(1) as f64;
        let train_mae = st.err_sum / seen;
        let score = val_mae.unwrap_or(train_mae);
        let is_best = st.best_mae_m.is_none_or(|b| score < b);
        if is_best {
            st.best_mae_m = Some(score);
            st.best_epoch = epoch + 1;
            st.bad_epochs = 0;
            best = Some(artifact::weights_bytes(&model.valid())?);
        } else {
            st.bad_epochs += 1;
        }
        let report = EpochReport {
            epoch: epoch + 1,
            epochs: p.epochs,
            train_loss: st.loss_sum / seen,
            train_mae_m: train_mae,
            val_mae_m: val_mae,
            lr,
            seconds: prior_seconds + t0.elapsed().as_secs_f64(),
            windows_per_s: st.seen as f64 / st.train_seconds.max(1e-9),
            is_best,
            best_epoch: st.best_epoch,
        };
        tracing::info!(
            epoch = report.epoch,
            train_loss = report.train_loss,
            train_mae_m = report.train_mae_m,
            val_mae_m = ?report.val_mae_m,
            lr,
            "epoch done"
        );
        append_metrics(&metrics_path, &report)?;
        on_epoch(&report);
        stopped_early = p.patience > 0 && st.bad_epochs >= p.patience;
        st.epoch += 1;
        st.next_batch = 0;
        st.loss_sum = 0.0;
        st.err_sum = 0.0;
        st.seen = 0;
        st.train_seconds = 0.0;
        save_checkpoint(run_dir, &st, &model, &optim, &best)?;
        if stop.load(Ordering::Relaxed) {
            interrupted = st.epoch < p.epochs && !stopped_early;
            break;
        }
    }
    if let Some(best) = &best {
        let cfg = ArtifactConfig {
            arch: p.arch,
            in_channels,
            network: network.clone(),
            pipeline: *pipeline,
            window: p.window,
            normalizer: nz.clone(),
        };
        // The head is written before meta.json, the run's commit marker.
        artifact::remove_if_present(&run_dir.join(UNCERTAINTY_FILE))?;
        if !val.refs.is_empty() {
            match fit_uncertainty(&network, best, &val, &nz, len, run_dir) {
                Ok(head) => head.save(run_dir)?,
                Err(e) => tracing::warn!("no uncertainty head: {e}"),
            }
        }
        artifact::save(run_dir, &cfg, best, p.seed)?;
    }
    Ok(TrainOutcome {
        run_dir: run_dir.to_path_buf(),
        best_epoch: st.best_epoch,
        best_mae_m: st.best_mae_m,
        epochs_done: st.epoch,
        stopped_early,
        interrupted,
    })
}

fn save_checkpoint(
    run_dir: &Path,
    st: &CheckpointState,
    model: &Network,
    optim: &ModuleOptimizer,
    best: &Option<Vec<u8>>,
) -> Result<()> {
    let ck_path = run_dir.join(CHECKPOINT_DIR);
    let optim = optim
        .into_bytes()
        .map_err(|e| ModelError::record(ck_path.join("optim.bpk"), e))?
        .to_vec();
    let ck = Checkpoint {
        state: st.clone(),
        model: artifact::weights_bytes(model)?,
        optim,
        best: best.clone(),
    };
    checkpoint_write(run_dir, &ck)
}

/// Equal up to JSON float round-off (serde_json's default parser may be one ulp off).
fn normalizers_match(a: &Normalizer, b: &Normalizer) -> bool {
    let close = |x: f64, y: f64| (x - y).abs() <= 1e-9 * x.abs().max(y.abs()).max(1.0);
    let f32s = |x: &[f32], y: &[f32]| {
        x.len() == y.len() && x.iter().zip(y).all(|(p, q)| close(*p as f64, *q as f64))
    };
    f32s(&a.feat_mean, &b.feat_mean)
        && f32s(&a.feat_std, &b.feat_std)
        && a.pos_mean
            .iter()
            .zip(&b.pos_mean)
            .all(|(p, q)| close(*p, *q))
        && a.pos_std.iter().zip(&b.pos_std).all(|(p, q)| close(*p, *q))
}

fn append_metrics(path: &Path, report: &EpochReport) -> Result<()> {
    let mut line = serde_json::to_vec(report).map_err(|e| ModelError::parse(path, e))?;
    line.push(b'\n');
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(|e| ModelError::io(path, e))?;
    f.write_all(&line).map_err(|e| ModelError::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::{params_of, tiny_config, toy_set};
    use crate::{Localizer, artifact};

    fn run(cfg: &TrainConfig, dir: &Path, stop: &AtomicBool) -> TrainOutcome {
        let p = cfg.check().unwrap();
        let mut reports = Vec::new();
        let out = fit(
            &p,
            &Pipeline::default(),
            toy_set(12, 40, 1),
            toy_set(4, 40, 2),
            None,
            dir,
            &mut |r: &EpochReport| reports.push(r.clone()),
            stop,
        )
        .unwrap();
        assert_eq!(
            reports.len(),
            out.epochs_done - reports.first().map_or(out.epochs_done, |r| r.epoch - 1)
        );
        out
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
        let (la, lb) = (
            Localizer::load(a.path()).unwrap(),
            Localizer::load(b.path()).unwrap(),
        );
        assert!(
            params_of(la.network()) == params_of(lb.network()),
            "weights differ"
        );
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
        let (la, lb) = (
            Localizer::load(a.path()).unwrap(),
            Localizer::load(b.path()).unwrap(),
        );
        assert!(
            params_of(la.network()) == params_of(lb.network()),
            "weights differ"
        );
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
    fn resume_with_a_different_config_is_refused() {
        let d = tempfile::tempdir().unwrap();
        let mut cfg = tiny();
        cfg.epochs = 1;
        run(&cfg, d.path(), &AtomicBool::new(false));
        cfg.resume = true;
        cfg.lr *= 2.0;
        let p = cfg.check().unwrap();
        let err = fit(
            &p,
            &Pipeline::default(),
            toy_set(12, 40, 1),
            toy_set(4, 40, 2),
            None,
            d.path(),
            &mut |_: &EpochReport| {},
            &AtomicBool::new(false),
        )
        .unwrap_err();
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
        assert_eq!(c.epochs, 100);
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
    fn schedules_start_at_base_rate() {
        let cos = Schedule::Cosine { min_lr: 0.0 };
        assert_eq!(cos.lr(1.0, 0, 10), 1.0);
        assert!((cos.lr(1.0, 5, 10) - 0.5).abs() < 1e-12);
        assert_eq!(
            Schedule::Step {
                every: 2,
                gamma: 0.5
            }
            .lr(1.0, 5, 10),
            0.25
        );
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
                    pos_m: (0..len).map(|i| [x0, i as f64 * 0.02]).collect(),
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
            let out = train(
                &cfg,
                &pipe,
                &prepared,
                &split,
                d.path(),
                &mut |_| n += 1,
                &AtomicBool::new(false),
            )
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
        let e = train(
            &tiny(),
            &pipe,
            &prepared,
            &bad,
            d.path(),
            &mut |_| {},
            &AtomicBool::new(false),
        )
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
