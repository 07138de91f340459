//! Sliding windows over traces: W samples, a stride, target = position at the last sample.
//!
//! Windows never cross a trace boundary: a [`WindowRef`] names one trace and the index of
//! its last sample.
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::features::FeatureMatrix;

/// Window length and stride, in samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WindowConfig {
    /// Samples per window (paper: 200 = 4 s at 50 Hz).
    pub len: usize,
    /// Samples between the ends of consecutive windows.
    pub stride: usize,
}

impl Default for WindowConfig {
    fn default() -> Self {
        WindowConfig {
            len: 200,
            stride: 10,
        }
    }
}

impl WindowConfig {
    /// Checks that both numbers are positive.
    pub fn check(self) -> Result<Self> {
        if self.len == 0 {
            return Err(Error::config("window.len", "must be at least 1"));
        }
        if self.stride == 0 {
            return Err(Error::config("window.stride", "must be at least 1"));
        }
        Ok(self)
    }

    /// Number of windows in a trace of `n` samples: `(n - len) / stride + 1`, or 0.
    pub fn count(self, n: usize) -> usize {
        if n < self.len || self.stride == 0 {
            0
        } else {
            (n - self.len) / self.stride + 1
        }
    }

    /// Last-sample indices of the windows in a trace of `n` samples.
    pub fn ends(self, n: usize) -> impl Iterator<Item = usize> {
        let (len, stride) = (self.len, self.stride.max(1));
        (0..self.count(n)).map(move |i| i * stride + len - 1)
    }
}

/// One window: trace index in its [`SequenceSet`] and the index of its last sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct WindowRef {
    /// Index of the trace in the set.
    pub trace: usize,
    /// Index of the window's last sample (inclusive) in that trace.
    pub end: usize,
}

/// Per-trace features and positions, ready to be cut into windows.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SequenceSet {
    /// Features of each trace.
    pub features: Vec<FeatureMatrix>,
    /// Ground-truth (x, y) of each sample of each trace (`None` for a recording without
    /// ground truth: its windows can be localized, not scored).
    pub positions: Vec<Option<Vec<[f64; 2]>>>,
    /// Identifier of each trace (for reports and split manifests).
    pub trace_ids: Vec<String>,
}

impl SequenceSet {
    /// Number of traces.
    pub fn len(&self) -> usize {
        self.features.len()
    }

    /// True when there is no trace.
    pub fn is_empty(&self) -> bool {
        self.features.is_empty()
    }

    /// Channels of the features (0 when empty).
    pub fn channels(&self) -> usize {
        self.features.first().map_or(0, |f| f.channels)
    }

    /// Adds one trace's features and positions (`None` without ground truth).
    pub fn push(
        &mut self,
        id: impl Into<String>,
        features: FeatureMatrix,
        positions: Option<Vec<[f64; 2]>>,
    ) -> Result<()> {
        if let Some(positions) = positions.as_ref().filter(|p| p.len() != features.n_samples) {
            return Err(Error::data(
                "",
                format!(
                    "{} feature samples but {} positions",
                    features.n_samples,
                    positions.len()
                ),
            ));
        }
        if !self.is_empty() && features.channels != self.channels() {
            return Err(Error::data(
                "",
                format!(
                    "{} channels, expected {}",
                    features.channels,
                    self.channels()
                ),
            ));
        }
        self.trace_ids.push(id.into());
        self.features.push(features);
        self.positions.push(positions);
        Ok(())
    }

    /// All windows of the traces listed in `traces` (all traces when `None`).
    pub fn windows(&self, cfg: WindowConfig, traces: Option<&[usize]>) -> Vec<WindowRef> {
        let all: Vec<usize>;
        let list = match traces {
            Some(l) => l,
            None => {
                all = (0..self.len()).collect();
                &all
            }
        };
        let mut out = Vec::new();
        for &trace in list {
            let n = self.features[trace].n_samples;
            out.extend(cfg.ends(n).map(|end| WindowRef { trace, end }));
        }
        out
    }

    /// The windows of every trace on the grid of `cfg.stride` shifted by a random offset in
    /// `0..cfg.stride` per trace, drawn from `rng` in trace order: one epoch's draw when
    /// the training windows move every epoch (over many draws every start sample occurs,
    /// where [`SequenceSet::windows`] always starts at sample 0).
    ///
    /// ```
    /// use magcore::{FeatureMatrix, SequenceSet, WindowConfig};
    /// use rand::SeedableRng;
    /// let mut set = SequenceSet::default();
    /// let f = FeatureMatrix { channels: 1, n_samples: 100, data: vec![0.0; 100] };
    /// set.push("t", f, None).unwrap();
    /// let cfg = WindowConfig { len: 20, stride: 40 };
    /// let w = set.windows_shifted(cfg, &mut rand_pcg::Pcg64Mcg::seed_from_u64(1));
    /// let offset = w[0].end + 1 - 20;
    /// assert!(offset < 40 && w.len() == (100 - offset - 20) / 40 + 1);
    /// assert!(w.windows(2).all(|p| p[1].end - p[0].end == 40));
    /// ```
    pub fn windows_shifted(
        &self,
        cfg: WindowConfig,
        rng: &mut impl rand::RngExt,
    ) -> Vec<WindowRef> {
        let stride = cfg.stride.max(1);
        let mut out = Vec::new();
        for (trace, f) in self.features.iter().enumerate() {
            let offset = rng.random_range(0..stride);
            let rest = f.n_samples.saturating_sub(offset);
            out.extend(cfg.ends(rest).map(|end| WindowRef {
                trace,
                end: end + offset,
            }));
        }
        out
    }

    /// Whether every trace of the set has ground-truth positions.
    pub fn has_truth(&self) -> bool {
        self.positions.iter().all(Option::is_some)
    }

    /// Target (position at the last sample) of each window; NaN for a window of a trace
    /// without ground truth (training and evaluation refuse such sets first,
    /// [`SequenceSet::has_truth`]).
    pub fn targets(&self, refs: &[WindowRef]) -> Vec<[f64; 2]> {
        refs.iter()
            .map(|r| {
                self.positions[r.trace]
                    .as_ref()
                    .map_or([f64::NAN; 2], |p| p[r.end])
            })
            .collect()
    }

    /// The windows `refs` of `len` samples as an array `[windows, channels, samples]` (raw
    /// features, as [`SequenceSet::fill_inputs`] lays them out): the face a NumPy or
    /// PyTorch user is handed.
    ///
    /// ```
    /// use magcore::{FeatureMatrix, SequenceSet, WindowConfig};
    /// let mut set = SequenceSet::default();
    /// let f = FeatureMatrix { channels: 2, n_samples: 5, data: (0..10).map(|i| i as f32).collect() };
    /// set.push("a", f, Some((0..5).map(|i| [i as f64, 0.0]).collect())).unwrap();
    /// let refs = set.windows(WindowConfig { len: 3, stride: 2 }, None);
    /// let x = set.windows_array(&refs, 3);
    /// assert_eq!(x.shape(), &[2, 2, 3]);
    /// assert_eq!(x[[1, 1, 2]], 9.0); // second window, channel 1, its last sample
    /// assert_eq!(set.targets_array(&refs).row(1).to_vec(), vec![4.0, 0.0]);
    /// ```
    pub fn windows_array(&self, refs: &[WindowRef], len: usize) -> ndarray::Array3<f32> {
        let mut buf = Vec::new();
        self.fill_inputs(refs, len, &mut buf);
        ndarray::Array3::from_shape_vec((refs.len(), self.channels(), len), buf)
            .expect("fill_inputs writes windows x channels x len values")
    }

    /// The targets of `refs` as an array `[windows, 2]` (x, y in metres; NaN for a trace
    /// without ground truth, as [`SequenceSet::targets`]).
    pub fn targets_array(&self, refs: &[WindowRef]) -> ndarray::Array2<f64> {
        let t = self.targets(refs);
        ndarray::Array2::from_shape_fn((t.len(), 2), |(i, j)| t[i][j])
    }

    /// Writes the windows as a `[refs.len(), channels, len]` row-major buffer into `out`.
    ///
    /// `out` is cleared and resized; reusing it across batches avoids allocation.
    pub fn fill_inputs(&self, refs: &[WindowRef], len: usize, out: &mut Vec<f32>) {
        let c = self.channels();
        out.clear();
        out.reserve(refs.len() * c * len);
        for r in refs {
            let f = &self.features[r.trace];
            let start = r.end + 1 - len;
            for ch in 0..c {
                out.extend_from_slice(&f.channel(ch)[start..=r.end]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set() -> SequenceSet {
        let mut s = SequenceSet::default();
        for (id, n) in [("a", 10usize), ("b", 7)] {
            let data = (0..2 * n).map(|i| i as f32).collect();
            let f = FeatureMatrix {
                channels: 2,
                n_samples: n,
                data,
            };
            s.push(id, f, Some((0..n).map(|i| [i as f64, 0.0]).collect()))
                .unwrap();
        }
        s
    }

    #[test]
    fn shifted_windows_stay_inside_their_trace_and_cover_every_offset() {
        use rand::SeedableRng;
        let s = set();
        let cfg = WindowConfig { len: 4, stride: 3 };
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(7);
        let mut starts = std::collections::BTreeSet::new();
        for _ in 0..50 {
            let w = s.windows_shifted(cfg, &mut rng);
            for r in &w {
                assert!(r.end + 1 >= 4 && r.end < s.features[r.trace].n_samples);
                starts.insert((r.trace, (r.end + 1 - 4) % 3));
            }
            // every window that fits after the offset: none missing at the end
            for t in 0..s.len() {
                let last = w
                    .iter()
                    .filter(|r| r.trace == t)
                    .map(|r| r.end)
                    .max()
                    .unwrap();
                assert!(last + 3 >= s.features[t].n_samples);
            }
        }
        assert_eq!(
            starts.len(),
            6,
            "every offset of both traces occurs: {starts:?}"
        );
    }

    #[test]
    fn windows_never_cross_traces() {
        let s = set();
        let cfg = WindowConfig { len: 4, stride: 3 };
        let w = s.windows(cfg, None);
        assert_eq!(w.len(), cfg.count(10) + cfg.count(7));
        assert!(
            w.iter()
                .all(|r| r.end + 1 >= 4 && r.end < s.features[r.trace].n_samples)
        );
    }

    #[test]
    fn target_is_last_sample_position() {
        let s = set();
        let w = s.windows(WindowConfig { len: 4, stride: 1 }, Some(&[0]));
        assert_eq!(s.targets(&w[..1]), vec![[3.0, 0.0]]);
    }

    #[test]
    fn fill_inputs_is_channel_major() {
        let s = set();
        let w = [WindowRef { trace: 0, end: 3 }];
        let mut out = Vec::new();
        s.fill_inputs(&w, 4, &mut out);
        assert_eq!(out, vec![0.0, 1.0, 2.0, 3.0, 10.0, 11.0, 12.0, 13.0]);
    }
}
