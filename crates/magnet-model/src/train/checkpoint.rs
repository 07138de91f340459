//! The resumable checkpoint of a run (`checkpoint/`: model, optimizer, best weights and
//! `state.json`), written after every epoch and on interruption, replaced atomically.
use std::path::Path;

use burn::module::Module;
use burn::optim::ModuleOptimizer;
use magcore::normalize::Normalizer;
use serde::{Deserialize, Serialize};

use super::average::Average;
use super::config::TrainConfig;
use super::schedule::LrState;
use crate::artifact::{self, read_json, write_json};
use crate::error::{ModelError, Result};
use crate::network::{Network, NetworkConfig};

/// Directory of the resumable checkpoint inside a run directory.
pub const CHECKPOINT_DIR: &str = "checkpoint";

/// The averaged weights inside the checkpoint.
const EMA_FILE: &str = "ema.bpk";

/// Resumable state (checkpoint/state.json).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(super) struct CheckpointState {
    /// Resolved training config (`resume` excluded from the comparison).
    pub(super) config: TrainConfig,
    pub(super) network: NetworkConfig,
    pub(super) normalizer: Normalizer,
    /// 0-based epoch in progress or next.
    pub(super) epoch: usize,
    /// Batches of `epoch` already done (0 = epoch not started).
    pub(super) next_batch: usize,
    pub(super) loss_sum: f64,
    pub(super) err_sum: f64,
    pub(super) seen: usize,
    pub(super) train_seconds: f64,
    pub(super) best_epoch: usize,
    pub(super) best_mae_m: Option<f64>,
    pub(super) bad_epochs: usize,
    /// The learning-rate schedule's state (reduce-on-plateau); absent in older checkpoints.
    #[serde(default)]
    pub(super) lr_state: Option<LrState>,
    /// Optimizer steps in the averaged weights (`config.ema`; 0 without).
    #[serde(default)]
    pub(super) ema_steps: u64,
    /// Shuffle seed of each epoch is `epoch_seed(config.seed, epoch)`.
    pub(super) seed_schedule: String,
}

pub(super) struct Checkpoint {
    pub(super) state: CheckpointState,
    pub(super) model: Vec<u8>,
    pub(super) optim: Vec<u8>,
    pub(super) best: Option<Vec<u8>>,
    /// The averaged weights (`config.ema`).
    pub(super) ema: Option<Vec<u8>>,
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
    if let Some(ema) = &ck.ema {
        magcore::durable::write_atomic(&tmp.join(EMA_FILE), ema)?;
    }
    write_json(&tmp.join("state.json"), &ck.state)?;
    magcore::durable::replace_dir(&tmp, &dir, &old)?;
    Ok(())
}

pub(super) fn checkpoint_read(run_dir: &Path) -> Result<Option<Checkpoint>> {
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
    let ema = if dir.join(EMA_FILE).exists() {
        Some(read(EMA_FILE)?)
    } else {
        None
    };
    Ok(Some(Checkpoint {
        state,
        model: read("model.bpk")?,
        optim: read("optim.bpk")?,
        best,
        ema,
    }))
}

/// Equal up to JSON float round-off (serde_json's default parser may be one ulp off).
pub(super) fn normalizers_match(a: &Normalizer, b: &Normalizer) -> bool {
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

/// Everything a training run carries from batch to batch: the network, the optimizer, the
/// counters and the best weights so far. What [`Progress::save`] writes and [`resume`] reads.
pub(super) struct Progress {
    pub(super) model: Network,
    pub(super) optim: ModuleOptimizer,
    pub(super) st: CheckpointState,
    pub(super) best: Option<Vec<u8>>,
    /// The averaged weights, when the run has them (`config.ema`).
    pub(super) average: Option<Average>,
}

impl Progress {
    /// The network to validate and keep: the averaged weights when the run has them, else
    /// the raw ones (without autodiff).
    pub(super) fn validated(&self) -> Network {
        let raw = self.model.valid();
        match &self.average {
            Some(avg) => avg.network(raw),
            None => raw,
        }
    }

    /// Writes the checkpoint of this progress into `run_dir`.
    pub(super) fn save(&self, run_dir: &Path) -> Result<()> {
        let ck_path = run_dir.join(CHECKPOINT_DIR);
        let optim = self
            .optim
            .into_bytes()
            .map_err(|e| ModelError::record(ck_path.join("optim.bpk"), e))?
            .to_vec();
        let ema = match &self.average {
            Some(_) => Some(artifact::weights_bytes(&self.validated())?),
            None => None,
        };
        let ck = Checkpoint {
            state: CheckpointState {
                ema_steps: self.average.as_ref().map_or(0, |a| a.steps),
                ..self.st.clone()
            },
            model: artifact::weights_bytes(&self.model)?,
            optim,
            best: self.best.clone(),
            ema,
        };
        checkpoint_write(run_dir, &ck)
    }
}

/// Restores `prog` from the checkpoint of `run_dir`, after checking that it was written by
/// the same training configuration (only epochs, patience and min_epochs may change), network and
/// data. Returns it unchanged, with false, when there is no checkpoint.
pub(super) fn resume(
    run_dir: &Path,
    resolved: &TrainConfig,
    network: &NetworkConfig,
    nz: &Normalizer,
    device: &burn::prelude::Device,
    prog: Progress,
) -> Result<(Progress, bool)> {
    let Some(ck) = checkpoint_read(run_dir)? else {
        return Ok((prog, false));
    };
    let ck_path = run_dir.join(CHECKPOINT_DIR);
    let mut theirs = ck.state.config.clone();
    theirs.epochs = resolved.epochs;
    theirs.patience = resolved.patience;
    theirs.min_epochs = resolved.min_epochs;
    let differs = [
        (&theirs != resolved, "training configuration"),
        (&ck.state.network != network, "network"),
        (
            !normalizers_match(&ck.state.normalizer, nz),
            "data (normalization statistics)",
        ),
    ];
    if let Some((_, what)) = differs.iter().find(|d| d.0) {
        return Err(ModelError::config(
            "resume",
            format!(
                "{} was written with a different {what} (only epochs, patience and min_epochs may change)",
                ck_path.display()
            ),
        ));
    }
    let model =
        artifact::network_from_bytes(network, &ck.model, device, &ck_path.join("model.bpk"))?;
    let optim = prog
        .optim
        .from_bytes(burn::tensor::Bytes::from_bytes_vec(ck.optim))
        .map_err(|e| ModelError::record(ck_path.join("optim.bpk"), e))?;
    let average = match (resolved.ema, &ck.ema) {
        (None, _) => None,
        (Some(decay), Some(bytes)) => {
            let path = ck_path.join(EMA_FILE);
            let net = artifact::network_from_bytes(network, bytes, device, &path)?;
            Some(Average::new(decay, ck.state.ema_steps, &net))
        }
        (Some(_), None) => {
            return Err(ModelError::config(
                "resume",
                format!("{} has no {EMA_FILE} for `ema`", ck_path.display()),
            ));
        }
    };
    let st = CheckpointState {
        config: resolved.clone(),
        ..ck.state
    };
    Ok((
        Progress {
            model,
            optim,
            st,
            best: ck.best,
            average,
        },
        true,
    ))
}
