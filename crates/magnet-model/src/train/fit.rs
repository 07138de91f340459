//! The training loop on precomputed sequence sets: windows, epochs of shuffled batches,
//! validation in metres, early stopping, the best weights and the run's artifact.
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use magcore::normalize::Normalizer;
use magcore::pipeline::Pipeline;
use magcore::window::{SequenceSet, WindowConfig, WindowRef};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_pcg::Pcg64Mcg;

use super::average::Average;
use super::checkpoint::{CheckpointState, Progress, resume};
use super::config::{EpochReport, Loss, TrainConfig, TrainOutcome, ValidTrainConfig};
use super::epoch_seed;
use super::schedule::LrState;
use super::warm_start::starting_point;
use crate::adam::FusedAdam;
use crate::artifact::{self, ArtifactConfig, write_json};
use crate::error::{ModelError, Result};
use crate::network::{Network, NetworkConfig};
use crate::uncertainty::{HeadFitConfig, UNCERTAINTY_FILE, UncertaintyHead};

/// Mixes the batch index into the augmentation stream's seed.
const AUGMENT_SALT: u64 = 0xD1B5_4A32_D192_ED03;

/// Mixes the epoch's shuffle seed into the seed of its window offsets (`epoch_stride`).
const SHIFT_SALT: u64 = 0x6A09_E667_F3BC_C909;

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

/// Prepared windows of one set: normalized features, refs and normalized targets.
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
        let mut w = Windows {
            set,
            refs: Vec::new(),
            truth_m: Vec::new(),
            targets: Vec::new(),
        };
        w.set_refs(refs, nz);
        Ok(w)
    }

    /// Replaces the windows (and their targets) by `refs`.
    fn set_refs(&mut self, refs: Vec<WindowRef>, nz: &Normalizer) {
        self.truth_m = self.set.targets(&refs);
        self.targets = self.truth_m.iter().map(|&p| nz.pos_to_target(p)).collect();
        self.refs = refs;
    }
}

/// Sum of the Euclidean distances in metres between normalized outputs `out` (`[n, 2]` flat)
/// and `truth` (divide by the count for the mean).
fn distance_sum(nz: &Normalizer, out: &[f32], truth: &[[f64; 2]]) -> f64 {
    out.chunks_exact(2)
        .zip(truth)
        .map(|(o, t)| {
            let p = nz.target_to_pos([o[0], o[1]]);
            magcore::geometry::distance(p, *t)
        })
        .sum()
}

/// Normalized outputs (flat `[n, 2]`) and hidden activations (flat `[n, hidden]`, with
/// `hidden`) of `net` for `refs` of `set`, in batches of `batch`.
fn predict_normalized_embed(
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
        predict_normalized_embed(&net, &val.set, &val.refs, len, 256, &device)?;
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
/// What stays fixed during a run: the checked settings, the network, the normalizer.
struct Run<'a> {
    p: &'a ValidTrainConfig,
    pipeline: &'a Pipeline,
    network: NetworkConfig,
    nz: Normalizer,
    in_channels: usize,
    sub_seed: u64,
    run_dir: &'a Path,
    metrics_path: PathBuf,
    /// The weights a warm start begins from ([`TrainConfig::init_from`]).
    init_weights: Option<Vec<u8>>,
}

/// How an epoch's batches ended.
enum BatchesEnd {
    /// Every batch was done.
    Complete,
    /// `stop` was set: the epoch is incomplete (a checkpoint resumes it).
    Interrupted,
}

/// The training loop on precomputed (raw, unnormalized) sequence sets.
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
    let network = check_sets(p, pipeline, &train_set, &val_set)?;
    let (init_weights, nz) = starting_point(p, &network, pipeline, &train_set)?;
    let run = Run {
        p,
        pipeline,
        network,
        nz,
        init_weights,
        in_channels: train_set.channels(),
        sub_seed: p.seed ^ 0x0005_EED0_F5AB,
        run_dir,
        metrics_path: run_dir.join("metrics.jsonl"),
    };
    let mut train = run.windows(train_set, p.max_train_windows, run.sub_seed)?;
    let val = run.windows(val_set, p.max_val_windows, run.sub_seed.wrapping_add(1))?;
    if train.refs.is_empty() {
        return Err(ModelError::Input(format!(
            "the training traces have no window of {} samples",
            p.window.len
        )));
    }
    std::fs::create_dir_all(run_dir).map_err(|e| ModelError::io(run_dir, e))?;
    let mut resolved = (**p).clone();
    resolved.resume = false;
    write_json(&run_dir.join("train.json"), &resolved)?;

    let device = Device::flex().autodiff();
    device.seed(p.seed);
    let mut prog = run.start(&resolved, &device)?;
    let (mut interrupted, mut stopped_early, mut final_lr) = (false, false, None);
    while prog.st.epoch < p.epochs && !stopped_early {
        let epoch = prog.st.epoch;
        let prior_seconds = prog.st.train_seconds;
        let t0 = Instant::now();
        if let Some(redraw) = redraw.as_mut()
            && epoch > 0
        {
            train = run.windows(redraw(epoch)?, p.max_train_windows, run.sub_seed)?;
        }
        if let Some(epoch_stride) = p.epoch_stride {
            let cfg = WindowConfig {
                len: p.window.len,
                stride: epoch_stride,
            };
            let mut rng = Pcg64Mcg::seed_from_u64(epoch_seed(p.seed, epoch as u64) ^ SHIFT_SALT);
            let refs = train.set.windows_shifted(cfg, &mut rng);
            train.set_refs(refs, &run.nz);
        }
        let lr = prog.st.lr_state.get_or_insert(LrState::new(p.lr)).rate(
            &p.schedule,
            p.lr,
            epoch,
            p.epochs,
        );
        let end;
        (prog, end) = run.batches(prog, &train, lr, &device, stop)?;
        prog.st.train_seconds = prior_seconds + t0.elapsed().as_secs_f64();
        if let BatchesEnd::Interrupted = end {
            prog.save(run_dir)?;
            interrupted = true;
            break;
        }
        let report = run.end_epoch(&mut prog, &val, lr, prior_seconds, t0)?;
        on_epoch(&report);
        stopped_early = p.stops_early(prog.st.bad_epochs, epoch + 1);
        final_lr = Some(lr);
        prog.st.next_epoch();
        prog.save(run_dir)?;
        if stop.load(Ordering::Relaxed) {
            interrupted = prog.st.epoch < p.epochs && !stopped_early;
            break;
        }
    }
    run.finish(&prog, &val)?;
    Ok(TrainOutcome {
        run_dir: run_dir.to_path_buf(),
        best_epoch: prog.st.best_epoch,
        best_mae_m: prog.st.best_mae_m,
        epochs_done: prog.st.epoch,
        stopped_early,
        final_lr,
        interrupted,
    })
}

/// Checks the sets against each other and the pipeline; returns the network to train.
fn check_sets(
    p: &ValidTrainConfig,
    pipeline: &Pipeline,
    train_set: &SequenceSet,
    val_set: &SequenceSet,
) -> Result<NetworkConfig> {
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
    Ok(match p.arch.network(in_channels, p.layers.as_deref())? {
        NetworkConfig::MagNet(c) => {
            NetworkConfig::MagNet(c.with_imp(p.conv_impl).with_numerics(p.numerics))
        }
        other => other,
    })
}

impl CheckpointState {
    /// Moves the counters on to the next epoch.
    fn next_epoch(&mut self) {
        self.epoch += 1;
        self.next_batch = 0;
        self.loss_sum = 0.0;
        self.err_sum = 0.0;
        self.seen = 0;
        self.train_seconds = 0.0;
    }
}

impl Run<'_> {
    fn windows(&self, set: SequenceSet, max: Option<usize>, seed: u64) -> Result<Windows> {
        Windows::new(set, &self.nz, self.p.window, max, seed)
    }

    /// A freshly initialized network and optimizer, or the checkpoint's when resuming
    /// (a fresh start removes an old `metrics.jsonl`).
    fn start(&self, resolved: &TrainConfig, device: &Device) -> Result<Progress> {
        let p = self.p;
        let decay = (p.weight_decay > 0.0).then_some(p.weight_decay as f32);
        let optim: ModuleOptimizer = FusedAdam::new(decay).init();
        let model = match &self.init_weights {
            Some(w) => artifact::network_from_bytes(
                &self.network,
                w,
                device,
                p.init_from.as_deref().unwrap_or(Path::new("init_from")),
            )?,
            None => self.network.init_seeded(device, p.seed),
        };
        let fresh = Progress {
            model,
            optim,
            st: CheckpointState {
                config: resolved.clone(),
                network: self.network.clone(),
                normalizer: self.nz.clone(),
                epoch: 0,
                next_batch: 0,
                loss_sum: 0.0,
                err_sum: 0.0,
                seen: 0,
                train_seconds: 0.0,
                best_epoch: 0,
                best_mae_m: None,
                bad_epochs: 0,
                lr_state: Some(LrState::new(p.lr)),
                ema_steps: 0,
                seed_schedule: "epoch e shuffles with Pcg64Mcg(seed ^ (e+1)*0x9E3779B97F4A7C15)"
                    .into(),
            },
            best: None,
            average: None,
        };
        let fresh = Progress {
            average: p.ema.map(|decay| Average::new(decay, 0, &fresh.model)),
            ..fresh
        };
        if p.resume {
            let (prog, resumed) = resume(
                self.run_dir,
                resolved,
                &self.network,
                &self.nz,
                device,
                fresh,
            )?;
            if resumed {
                tracing::info!(
                    epoch = prog.st.epoch,
                    batch = prog.st.next_batch,
                    "resuming from checkpoint"
                );
                return Ok(prog);
            }
            return self.fresh_metrics().map(|()| prog);
        }
        self.fresh_metrics().map(|()| fresh)
    }

    fn fresh_metrics(&self) -> Result<()> {
        let path = &self.metrics_path;
        if path.exists() {
            std::fs::remove_file(path).map_err(|e| ModelError::io(path, e))?;
        }
        Ok(())
    }

    /// The remaining batches of the current epoch, in the epoch's shuffled order.
    fn batches(
        &self,
        mut prog: Progress,
        train: &Windows,
        lr: f64,
        device: &Device,
        stop: &AtomicBool,
    ) -> Result<(Progress, BatchesEnd)> {
        let (p, len, c) = (self.p, self.p.window.len, self.in_channels);
        let n_batches = train.refs.len().div_ceil(p.batch_size);
        let mut order: Vec<usize> = (0..train.refs.len()).collect();
        order.shuffle(&mut Pcg64Mcg::seed_from_u64(epoch_seed(
            p.seed,
            prog.st.epoch as u64,
        )));
        let (mut buf, mut tgt) = (Vec::new(), Vec::new());
        let mut batch_refs: Vec<WindowRef> = Vec::with_capacity(p.batch_size);
        let mut batch_truth: Vec<[f64; 2]> = Vec::with_capacity(p.batch_size);
        for b in prog.st.next_batch..n_batches {
            let idx = &order[b * p.batch_size..((b + 1) * p.batch_size).min(order.len())];
            batch_refs.clear();
            batch_truth.clear();
            tgt.clear();
            for &i in idx {
                batch_refs.push(train.refs[i]);
                batch_truth.push(train.truth_m[i]);
                tgt.extend_from_slice(&train.targets[i]);
            }
            if p.augment.is_none() {
                train.set.fill_inputs(&batch_refs, len, &mut buf);
            } else {
                // one stream per (seed, epoch, batch): a resumed epoch draws what it would have
                let mut rng = Pcg64Mcg::seed_from_u64(
                    epoch_seed(p.seed, prog.st.epoch as u64)
                        ^ (b as u64 + 1).wrapping_mul(AUGMENT_SALT),
                );
                p.augment
                    .fill(&train.set, &self.nz, &batch_refs, len, &mut rng, &mut buf);
            }
            let n = idx.len();
            let x = Tensor::<3>::from_data(TensorData::new(buf.clone(), [n, c, len]), device);
            let y = Tensor::<2>::from_data(TensorData::new(tgt.clone(), [n, 2]), device);
            let out = prog.model.forward(x);
            let diff = out.clone() - y;
            let loss = match p.loss {
                Loss::Mae => diff.abs().mean(),
                Loss::Mse => diff.powi_scalar(2).mean(),
            };
            let out_v = out
                .into_data()
                .try_into_vec::<f32>()
                .map_err(|e| ModelError::Input(format!("network output: {e:?}")))?;
            prog.st.err_sum += distance_sum(&self.nz, &out_v, &batch_truth);
            let grads = GradientsParams::from_grads(loss.backward(), &prog.model);
            prog.st.loss_sum += loss.into_scalar::<f32>() as f64 * n as f64;
            prog.model = prog.optim.step(lr, prog.model, grads);
            if let Some(avg) = prog.average.as_mut() {
                avg.update(&prog.model);
            }
            prog.st.seen += n;
            prog.st.next_batch = b + 1;
            if stop.load(Ordering::Relaxed) && prog.st.next_batch < n_batches {
                return Ok((prog, BatchesEnd::Interrupted));
            }
        }
        Ok((prog, BatchesEnd::Complete))
    }

    /// Validates, keeps the best weights, logs and appends the epoch's report.
    fn end_epoch(
        &self,
        prog: &mut Progress,
        val: &Windows,
        lr: f64,
        prior_seconds: f64,
        t0: Instant,
    ) -> Result<EpochReport> {
        let validated = prog.validated();
        let st = &mut prog.st;
        let val_mae = if val.refs.is_empty() {
            None
        } else {
            let (out, _, _) = predict_normalized_embed(
                &validated,
                &val.set,
                &val.refs,
                self.p.window.len,
                256,
                &Device::flex(),
            )?;
            Some(distance_sum(&self.nz, &out, &val.truth_m) / val.refs.len() as f64)
        };
        let seen = st.seen.max(1) as f64;
        let train_mae = st.err_sum / seen;
        let score = val_mae.unwrap_or(train_mae);
        let is_best = st.best_mae_m.is_none_or(|b| score < b);
        if is_best {
            st.best_mae_m = Some(score);
            st.best_epoch = st.epoch + 1;
            st.bad_epochs = 0;
            prog.best = Some(artifact::weights_bytes(&validated)?);
        } else {
            st.bad_epochs += 1;
        }
        st.lr_state
            .get_or_insert(LrState::new(self.p.lr))
            .end_epoch(&self.p.schedule, is_best);
        let report = EpochReport {
            epoch: st.epoch + 1,
            epochs: self.p.epochs,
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
        append_metrics(&self.metrics_path, &report)?;
        Ok(report)
    }

    /// Writes the artifact of the best weights (and its uncertainty head, fitted on the
    /// validation windows, before `meta.json`, the run's commit marker).
    fn finish(&self, prog: &Progress, val: &Windows) -> Result<()> {
        let Some(best) = &prog.best else {
            return Ok(());
        };
        let cfg = ArtifactConfig {
            arch: self.p.arch,
            in_channels: self.in_channels,
            network: self.network.clone(),
            pipeline: *self.pipeline,
            window: self.p.window,
            normalizer: self.nz.clone(),
        };
        artifact::remove_if_present(&self.run_dir.join(UNCERTAINTY_FILE))?;
        if !val.refs.is_empty() {
            match fit_uncertainty(
                &self.network,
                best,
                val,
                &self.nz,
                self.p.window.len,
                self.run_dir,
            ) {
                Ok(head) => head.save(self.run_dir)?,
                Err(e) => tracing::warn!("no uncertainty head: {e}"),
            }
        }
        artifact::save(self.run_dir, &cfg, best, self.p.seed)
    }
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
