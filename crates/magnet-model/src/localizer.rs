//! Inference from a run directory: [`Localizer`] (whole traces, window sets, raw windows),
//! its positions as [`Fix`]es; [`crate::stream::StreamLocator`] is the one-sample-at-a-time
//! form.
use std::path::Path;

use burn::prelude::*;
use magcore::features::FeatureSet;
use magcore::normalize::Normalizer;
use magcore::pipeline::Pipeline;
use magcore::rotation::RotationSpec;
use magcore::trace::Trace;
use magcore::window::{SequenceSet, WindowConfig, WindowRef};

use crate::artifact::{self, ArtifactConfig};
use crate::conv::ConvImpl;
use crate::error::{ModelError, Result};
use crate::network::Network;
use crate::numerics::Numerics;
use crate::uncertainty::{Estimate, HeadFitConfig, UNCERTAINTY_FILE, UncertaintyHead};

/// Windows per forward call in batched prediction.
pub const PREDICT_BATCH: usize = 256;

/// A position at a time: what [`Localizer::locate_estimates`] and
/// [`crate::stream::StreamLocator::push`] give.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Fix {
    /// Time of the window's last sample, s (the recording's own clock).
    pub t_s: f64,
    /// Position (x, y), m, in the building frame of the training data.
    pub pos_m: [f64; 2],
    /// Covariance of the position, m², from the run's uncertainty head (`None` when the run
    /// has none).
    pub cov_m2: Option<[[f64; 2]; 2]>,
}

impl Fix {
    /// The fix of a position with its uncertainty, at `t_s`.
    pub fn from_estimate(t_s: f64, e: &Estimate) -> Fix {
        let [sx, sy] = e.sd_m;
        let c = e.rho * sx * sy;
        Fix {
            t_s,
            pos_m: e.pos,
            cov_m2: Some([[sx * sx, c], [c, sy * sy]]),
        }
    }

    /// The positions of `fixes` as an `[n, 2]` array (x, y in m), the layout NumPy and
    /// PyTorch users hand on (the windows and targets are
    /// [`magcore::SequenceSet::windows_array`] and `targets_array`).
    ///
    /// ```
    /// use magnet_model::Fix;
    /// let f = |t_s, x, y| Fix { t_s, pos_m: [x, y], cov_m2: None };
    /// let a = Fix::positions_array(&[f(1.0, 2.0, 3.0), f(2.0, 4.0, 5.0)]);
    /// assert_eq!(a.shape(), [2, 2]);
    /// assert_eq!(a[[1, 0]], 4.0);
    /// ```
    pub fn positions_array(fixes: &[Fix]) -> ndarray::Array2<f64> {
        ndarray::Array2::from_shape_fn((fixes.len(), 2), |(i, j)| fixes[i].pos_m[j])
    }

    /// The position with its uncertainty, when the fix has a covariance.
    ///
    /// ```
    /// use magnet_model::{Fix, uncertainty::Estimate};
    /// let e = Estimate { pos: [1.0, 2.0], sd_m: [0.5, 2.0], rho: 0.25 };
    /// let f = Fix::from_estimate(3.0, &e);
    /// assert_eq!(f.cov_m2, Some([[0.25, 0.25], [0.25, 4.0]]));
    /// let back = f.estimate().unwrap();
    /// assert!((back.rho - 0.25).abs() < 1e-12 && back.sd_m == [0.5, 2.0]);
    /// ```
    pub fn estimate(&self) -> Option<Estimate> {
        let [[xx, xy], [_, yy]] = self.cov_m2?;
        let sd_m = [xx.sqrt(), yy.sqrt()];
        Some(Estimate {
            pos: self.pos_m,
            sd_m,
            rho: xy / (sd_m[0] * sd_m[1]),
        })
    }
}

// A service shares one localizer across its request threads.
const _: () = {
    const fn send_and_sync<T: Send + Sync>() {}
    send_and_sync::<Localizer>();
};

/// A trained network with its feature pipeline, window and normalizer. It is `Send + Sync`
/// (asserted at compile time): a service shares one across its request threads (the
/// `service` example).
#[derive(Debug, Clone)]
pub struct Localizer {
    config: ArtifactConfig,
    network: Network,
    head: Option<UncertaintyHead>,
    /// SHA-256 of the weights file the network was loaded from (`None` for in-memory
    /// networks: computed when a head is fitted).
    weights_sha256: Option<String>,
    device: Device,
}

impl Localizer {
    /// Loads a run directory (see [`artifact::load`] for the checks).
    pub fn load(dir: impl AsRef<Path>) -> Result<Localizer, ModelError> {
        let a = artifact::load(dir.as_ref())?;
        let head = UncertaintyHead::load(
            dir.as_ref(),
            &a.meta.sha256_weights,
            a.config.network.hidden(),
        )?;
        Ok(Localizer {
            config: a.config,
            network: a.network,
            head,
            weights_sha256: Some(a.meta.sha256_weights),
            device: Device::flex(),
        })
    }

    /// Wraps an in-memory network (e.g. right after training); no checks beyond channels.
    pub fn from_parts(config: ArtifactConfig, network: Network) -> Result<Localizer, ModelError> {
        if config.network.in_channels() != config.pipeline.features.channels() {
            return Err(ModelError::Input(
                "network and pipeline disagree on input channels".into(),
            ));
        }
        Ok(Localizer {
            config,
            network,
            head: None,
            weights_sha256: None,
            device: Device::flex(),
        })
    }

    /// Computes convolutions with `imp` (same results, different speed).
    pub fn with_conv_impl(mut self, imp: ConvImpl) -> Self {
        self.network = self.network.with_conv_impl(imp);
        self
    }

    /// The feature pipeline the model was trained with.
    pub fn pipeline(&self) -> &Pipeline {
        &self.config.pipeline
    }

    /// The training window (length = the network's input length).
    pub fn window(&self) -> WindowConfig {
        self.config.window
    }

    /// The normalizer fitted on the training traces.
    pub fn normalizer(&self) -> &Normalizer {
        &self.config.normalizer
    }

    /// The Gaussian uncertainty head (`uncertainty.json`), if the run has one.
    pub fn uncertainty(&self) -> Option<&UncertaintyHead> {
        self.head.as_ref()
    }

    /// Attaches (or removes) an uncertainty head; its width must match the network's.
    pub fn with_uncertainty(mut self, head: Option<UncertaintyHead>) -> Result<Self> {
        if let Some(h) = &head
            && h.hidden != self.config.network.hidden()
        {
            return Err(ModelError::Input(format!(
                "uncertainty head of width {} for a network of width {}",
                h.hidden,
                self.config.network.hidden()
            )));
        }
        self.head = head;
        Ok(self)
    }

    /// The full artifact configuration.
    pub fn config(&self) -> &ArtifactConfig {
        &self.config
    }

    /// The network.
    pub fn network(&self) -> &Network {
        &self.network
    }

    /// Errors with a clear message unless the model was trained on `expected` features.
    pub fn check_features(&self, expected: FeatureSet) -> Result<(), ModelError> {
        let model = self.config.pipeline.features;
        if model == expected {
            Ok(())
        } else {
            Err(ModelError::FeatureMismatch {
                model: model.to_string(),
                model_channels: model.channels(),
                input: expected.to_string(),
                input_channels: expected.channels(),
            })
        }
    }

    pub(crate) fn channels(&self) -> usize {
        self.config.in_channels
    }

    /// Normalizes a `[n, C, W]` buffer in place and runs the network: positions in metres
    /// and, with `embed`, the hidden activations (flat `[n, hidden]`; empty otherwise).
    fn forward_raw(
        &self,
        buf: &mut [f32],
        n: usize,
        embed: bool,
    ) -> Result<(Vec<[f64; 2]>, Vec<f32>)> {
        let (c, w) = (self.channels(), self.config.window.len);
        let nz = &self.config.normalizer;
        self.normalize(buf);
        let x = Tensor::<3>::from_data(TensorData::new(buf.to_vec(), [n, c, w]), &self.device);
        let vec = |t: Tensor<2>| {
            t.into_data()
                .try_into_vec::<f32>()
                .map_err(|e| ModelError::Input(format!("network output: {e:?}")))
        };
        let (y, h) = if embed {
            let (y, h) = self.network.forward_embed(x);
            (vec(y)?, vec(h)?)
        } else {
            (vec(self.network.forward(x))?, Vec::new())
        };
        let pos = y
            .chunks_exact(2)
            .map(|p| nz.target_to_pos([p[0], p[1]]))
            .collect();
        Ok((pos, h))
    }

    /// Normalizes `[n, C, W]` features in place.
    pub(crate) fn normalize(&self, buf: &mut [f32]) {
        let (c, w) = (self.channels(), self.config.window.len);
        let nz = &self.config.normalizer;
        for (i, v) in buf.iter_mut().enumerate() {
            let ch = (i / w) % c;
            *v = (*v - nz.feat_mean[ch]) / nz.feat_std[ch];
        }
    }

    /// The allocation-free one-window workspace of this network, when it is a MagNet
    /// computing with [`ConvImpl::Dilated`].
    pub(crate) fn plan(&self) -> Option<crate::dilated::plan::MagNetPlan> {
        match &self.network {
            Network::MagNet(n)
                if n.numerics == Numerics::Fast
                    && n.convs.iter().all(|c| c.imp == ConvImpl::Dilated) =>
            {
                crate::dilated::plan::MagNetPlan::new(n, self.config.window.len).ok()
            }
            _ => None,
        }
    }

    /// [`Localizer::forward_raw`] appending the positions to `out`.
    pub(crate) fn run_normalizing(
        &self,
        buf: &mut [f32],
        n: usize,
        out: &mut Vec<[f64; 2]>,
    ) -> Result<()> {
        out.extend(self.forward_raw(buf, n, false)?.0);
        Ok(())
    }

    /// Like `run_normalizing`, with the head's covariance for every window.
    pub(crate) fn run_normalizing_estimates(
        &self,
        head: &UncertaintyHead,
        buf: &mut [f32],
        n: usize,
        out: &mut Vec<Estimate>,
    ) -> Result<()> {
        let (pos, h) = self.forward_raw(buf, n, true)?;
        out.extend(
            pos.into_iter()
                .zip(h.chunks_exact(head.hidden))
                .map(|(p, e)| head.estimate(p, e)),
        );
        Ok(())
    }

    /// Fits a new uncertainty head on held-out windows `refs` of a raw `set` (not the
    /// training traces: see [`crate::uncertainty`]); attach it with
    /// [`Localizer::with_uncertainty`], store it with [`UncertaintyHead::save`].
    pub fn fit_uncertainty(
        &self,
        set: &SequenceSet,
        refs: &[WindowRef],
        cfg: HeadFitConfig,
    ) -> Result<UncertaintyHead> {
        self.check_set(set, refs)?;
        let len = self.config.window.len;
        let truth = set.targets(refs);
        let mut residual = Vec::with_capacity(refs.len());
        let mut emb = Vec::new();
        let mut buf = Vec::new();
        for chunk in refs.chunks(PREDICT_BATCH) {
            set.fill_inputs(chunk, len, &mut buf);
            let (pos, h) = self.forward_raw(&mut buf, chunk.len(), true)?;
            emb.extend(h);
            for (p, t) in pos.iter().zip(&truth[residual.len()..]) {
                residual.push([t[0] - p[0], t[1] - p[1]]);
            }
        }
        let sha = match &self.weights_sha256 {
            Some(s) => s.clone(),
            None => artifact::sha256_hex(&artifact::weights_bytes(&self.network)?),
        };
        let groups: Vec<usize> = refs.iter().map(|r| r.trace).collect();
        UncertaintyHead::fit_grouped(
            &emb,
            self.config.network.hidden(),
            &residual,
            &groups,
            cfg,
            &sha,
        )
    }

    /// Positions with their Gaussian uncertainty for the windows `refs` of a raw `set`;
    /// an error if the run has no uncertainty head.
    pub fn estimate_set(&self, set: &SequenceSet, refs: &[WindowRef]) -> Result<Vec<Estimate>> {
        let head = self.head.as_ref().ok_or_else(|| {
            ModelError::Input(format!(
                "the model has no uncertainty head ({UNCERTAINTY_FILE}); training fits one when it has a validation split"
            ))
        })?;
        self.batched(set, refs, |buf, n, out| {
            self.run_normalizing_estimates(head, buf, n, out)
        })
    }

    /// Checks `refs` against `set`, then runs `run(inputs, n, out)` on batches of windows.
    fn batched<T>(
        &self,
        set: &SequenceSet,
        refs: &[WindowRef],
        mut run: impl FnMut(&mut [f32], usize, &mut Vec<T>) -> Result<()>,
    ) -> Result<Vec<T>> {
        self.check_set(set, refs)?;
        let len = self.config.window.len;
        let mut out = Vec::with_capacity(refs.len());
        let mut buf = Vec::new();
        for chunk in refs.chunks(PREDICT_BATCH) {
            set.fill_inputs(chunk, len, &mut buf);
            run(&mut buf, chunk.len(), &mut out)?;
        }
        Ok(out)
    }

    /// [`Localizer::locate`] with the uncertainty of every position (an error when the run
    /// has no uncertainty head).
    pub fn locate_estimates(&self, trace: &Trace, stride: usize) -> Result<Vec<Fix>> {
        let (set, refs) = self.trace_windows(trace, stride)?;
        let est = self.estimate_set(&set, &refs)?;
        Ok(self
            .timed(trace, &refs, est)
            .into_iter()
            .map(|(t, e)| Fix::from_estimate(t, &e))
            .collect())
    }

    /// Positions (m) of `n` raw (unnormalized) feature windows laid out `[n, C, W]`
    /// channel-major, as [`SequenceSet::fill_inputs`] writes them.
    pub fn predict_windows(&self, inputs: &[f32], n: usize) -> Result<Vec<[f64; 2]>> {
        let per = self.channels() * self.config.window.len;
        if inputs.len() != n * per {
            return Err(ModelError::Input(format!(
                "{} input values for {n} windows of {} channels x {} samples (expected {})",
                inputs.len(),
                self.channels(),
                self.config.window.len,
                n * per
            )));
        }
        let mut out = Vec::with_capacity(n);
        let mut buf = Vec::with_capacity(PREDICT_BATCH * per);
        for chunk in inputs.chunks(PREDICT_BATCH * per) {
            buf.clear();
            buf.extend_from_slice(chunk);
            self.run_normalizing(&mut buf, chunk.len() / per, &mut out)?;
        }
        Ok(out)
    }

    /// Positions (m) of the windows `refs` of a raw (unnormalized) `set`, batched.
    pub fn predict_set(&self, set: &SequenceSet, refs: &[WindowRef]) -> Result<Vec<[f64; 2]>> {
        self.batched(set, refs, |buf, n, out| self.run_normalizing(buf, n, out))
    }

    /// Errors unless `set` has the model's channels and every window of `refs` fits it.
    fn check_set(&self, set: &SequenceSet, refs: &[WindowRef]) -> Result<()> {
        if !set.is_empty() && set.channels() != self.channels() {
            return Err(ModelError::Input(format!(
                "sequence set has {} channels, the model takes {} (`{}` features)",
                set.channels(),
                self.channels(),
                self.config.pipeline.features
            )));
        }
        let len = self.config.window.len;
        if let Some(r) = refs.iter().find(|r| {
            r.trace >= set.len() || r.end + 1 < len || r.end >= set.features[r.trace].n_samples
        }) {
            return Err(ModelError::Input(format!(
                "window {r:?} does not fit the set (window length {len})"
            )));
        }
        Ok(())
    }

    /// Positions along a trace every training stride ([`Localizer::locate`] with
    /// `window().stride`): `(t_s, [x, y])` in s and m.
    pub fn predict(&self, trace: &Trace) -> Result<Vec<(f64, [f64; 2])>> {
        self.locate(trace, self.config.window.stride)
    }

    /// Positions along a trace: features by the stored pipeline, a window ending every
    /// `stride` samples; returns (time of the window's last sample in s, position in m).
    pub fn locate(&self, trace: &Trace, stride: usize) -> Result<Vec<(f64, [f64; 2])>> {
        let (set, refs) = self.trace_windows(trace, stride)?;
        let pos = self.predict_set(&set, &refs)?;
        Ok(self.timed(trace, &refs, pos))
    }

    /// Pairs each window's value with the trace time of the window's last sample.
    fn timed<T>(&self, trace: &Trace, refs: &[WindowRef], values: Vec<T>) -> Vec<(f64, T)> {
        let p = &self.config.pipeline;
        refs.iter()
            .zip(values)
            .map(|(r, v)| (trace.t_s[p.source_index(r.end)], v))
            .collect()
    }

    /// The features of `trace` by the stored pipeline and a window ending every `stride`.
    fn trace_windows(&self, trace: &Trace, stride: usize) -> Result<(SequenceSet, Vec<WindowRef>)> {
        if stride == 0 {
            return Err(ModelError::config("stride", "must be at least 1"));
        }
        let prepared = self.config.pipeline.prepare(trace)?;
        let set = self.config.pipeline.sequences(
            std::slice::from_ref(&prepared),
            &RotationSpec::None,
            0,
        )?;
        let refs = set.windows(
            WindowConfig {
                len: self.config.window.len,
                stride,
            },
            None,
        );
        Ok((set, refs))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::artifact::Meta;
    use crate::testutil::{saved, toy_set, trace};

    #[test]
    fn predictions_survive_save_and_load() {
        let (dir, mem) = saved(FeatureSet::Inv);
        let loaded = Localizer::load(dir.path()).unwrap();
        assert_eq!(loaded.config(), mem.config());
        let set = toy_set(3, 40, 5);
        let refs = set.windows(loaded.window(), None);
        let a = mem.predict_set(&set, &refs).unwrap();
        assert_eq!(a, loaded.predict_set(&set, &refs).unwrap());
        let mut raw = Vec::new();
        set.fill_inputs(&refs, 16, &mut raw);
        assert_eq!(a, loaded.predict_windows(&raw, refs.len()).unwrap());
        assert!(loaded.predict_windows(&raw[1..], refs.len()).is_err());
    }

    #[test]
    fn a_run_written_before_numerics_existed_loads_and_predicts_the_same() {
        let (dir, mem) = saved(FeatureSet::Inv);
        let path = dir.path().join(artifact::CONFIG_FILE);
        let mut cfg: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
        let removed = cfg["network"].as_object_mut().unwrap().remove("numerics");
        assert_eq!(removed.as_ref().and_then(|v| v.as_str()), Some("fast"));
        std::fs::write(&path, serde_json::to_vec(&cfg).unwrap()).unwrap();
        let old = Localizer::load(dir.path()).unwrap();
        assert_eq!(old.config(), mem.config());
        let set = toy_set(3, 40, 5);
        let refs = set.windows(old.window(), None);
        assert_eq!(
            old.predict_set(&set, &refs).unwrap(),
            mem.predict_set(&set, &refs).unwrap()
        );
    }

    #[test]
    fn feature_mismatch_is_a_clear_error() {
        let (_d, loc) = saved(FeatureSet::Inv);
        assert!(loc.check_features(FeatureSet::Inv).is_ok());
        let e = loc.check_features(FeatureSet::Raw).unwrap_err().to_string();
        assert!(e.contains("trained on `inv`") && e.contains("`raw`"), "{e}");
        let mut set = SequenceSet::default();
        let f = magcore::FeatureMatrix {
            channels: 3,
            n_samples: 20,
            data: vec![0.0; 60],
        };
        set.push("a", f, Some(vec![[0.0, 0.0]; 20])).unwrap();
        assert!(
            loc.predict_set(&set, &set.windows(loc.window(), None))
                .is_err()
        );
    }

    #[test]
    fn truncated_weights_are_an_error_not_a_panic() {
        let (dir, _) = saved(FeatureSet::Inv);
        let w = dir.path().join(artifact::WEIGHTS_FILE);
        let bytes = std::fs::read(&w).unwrap();
        std::fs::write(&w, &bytes[..bytes.len() / 2]).unwrap();
        let e = Localizer::load(dir.path()).unwrap_err().to_string();
        assert!(
            e.contains("checksum mismatch: file corrupted or truncated"),
            "{e}"
        );
        // Even with a matching checksum, a truncated record is an error.
        let meta_path = dir.path().join(artifact::META_FILE);
        let mut meta: Meta = serde_json::from_slice(&std::fs::read(&meta_path).unwrap()).unwrap();
        meta.sha256_weights = artifact::sha256_hex(&bytes[..bytes.len() / 2]);
        std::fs::write(&meta_path, serde_json::to_vec(&meta).unwrap()).unwrap();
        assert!(Localizer::load(dir.path()).is_err());
    }

    #[test]
    fn other_format_version_is_refused() {
        let (dir, _) = saved(FeatureSet::Inv);
        let meta_path = dir.path().join(artifact::META_FILE);
        let mut meta: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&meta_path).unwrap()).unwrap();
        meta["format_version"] = 2.into();
        std::fs::write(&meta_path, serde_json::to_vec(&meta).unwrap()).unwrap();
        let e = Localizer::load(dir.path()).unwrap_err().to_string();
        assert!(
            e.contains("has format version 2, this build reads 1"),
            "{e}"
        );
        meta["format_version"] = 1.into();
        std::fs::write(&meta_path, serde_json::to_vec(&meta).unwrap()).unwrap();
        assert!(Localizer::load(dir.path()).is_ok());
        std::fs::write(dir.path().join(artifact::CONFIG_FILE), b"{\"arch\": \"s\"").unwrap();
        let e = Localizer::load(dir.path()).unwrap_err().to_string();
        assert!(e.contains("config.json"), "{e}");
        std::fs::remove_file(&meta_path).unwrap();
        assert!(
            Localizer::load(dir.path())
                .unwrap_err()
                .to_string()
                .contains("not a finished run directory")
        );
    }

    #[test]
    fn locate_gives_one_position_per_stride() {
        let (_d, loc) = saved(FeatureSet::Inv);
        let t = trace(300);
        let out = loc.locate(&t, 10).unwrap();
        assert_eq!(out.len(), (300 - 16) / 10 + 1);
        assert_eq!(out[0].0, t.t_s[15]);
        assert_eq!(out[1].0, t.t_s[25]);
        assert!(
            out.iter()
                .all(|(_, p)| p[0].is_finite() && p[1].is_finite())
        );
    }
}
