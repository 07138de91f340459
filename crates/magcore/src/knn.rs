//! k-nearest-neighbour fingerprinting on windows: the classic non-learned baseline.
//!
//! Each window is reduced to every `decimate`-th sample ending at its last sample, per
//! channel, standardized with the training windows' per-channel mean and standard deviation
//! and flattened; a query predicts the (uniform or inverse-distance weighted) mean position
//! of the `k` nearest training windows (brute force, squared Euclidean distance, f32).
//!
//! ```
//! use magcore::knn::KnnFingerprint;
//! use magcore::{FeatureMatrix, SequenceSet, WindowConfig};
//! let n = 400;
//! let x: Vec<f64> = (0..n).map(|i| i as f64 * 0.05).collect();
//! let data: Vec<f32> = x.iter().map(|x| (x * 1.3).sin() as f32)
//!     .chain(x.iter().map(|x| (x * 0.4).cos() as f32)).collect();
//! let mut set = SequenceSet::default();
//! set.push("walk", FeatureMatrix { channels: 2, n_samples: n, data }, Some(x.iter().map(|x| [*x, 0.0]).collect())).unwrap();
//! let w = set.windows(WindowConfig { len: 50, stride: 1 }, None);
//! let knn = KnnFingerprint::fit(&set, &w, 50, 1, 5).unwrap();
//! let pred = knn.predict(&set, &w[100..101]).unwrap();
//! assert_eq!(pred[0], set.targets(&w[100..101])[0]); // a training window finds itself
//! ```
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::window::{SequenceSet, WindowRef};

/// How the k neighbours' positions are averaged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KnnWeighting {
    /// Plain mean.
    #[default]
    Uniform,
    /// Weights `1 / (distance + ε)`.
    InverseDistance,
}

/// A fitted k-NN fingerprint matcher.
#[derive(Debug, Clone, PartialEq)]
pub struct KnnFingerprint {
    k: usize,
    decimate: usize,
    window_len: usize,
    channels: usize,
    taps: usize,
    weighting: KnnWeighting,
    mean: Vec<f32>,
    inv_std: Vec<f32>,
    /// Training vectors, row-major `[n_train, channels * taps]`.
    data: Vec<f32>,
    targets: Vec<[f64; 2]>,
}

fn check_windows(set: &SequenceSet, windows: &[WindowRef], window_len: usize) -> Result<()> {
    for w in windows {
        let Some(f) = set.features.get(w.trace) else {
            return Err(Error::data(
                "",
                format!("window names trace {} of only {}", w.trace, set.len()),
            ));
        };
        if w.end >= f.n_samples || w.end + 1 < window_len {
            return Err(Error::data(
                "",
                format!(
                    "window ending at {} of trace {} does not fit {window_len} samples in {}",
                    w.end, w.trace, f.n_samples
                ),
            ));
        }
    }
    Ok(())
}

impl KnnFingerprint {
    /// Fits on the training `windows` of `set` (`window_len` samples each), keeping every
    /// `decimate`-th sample and matching the `k` nearest (k is capped at the number of
    /// training windows).
    pub fn fit(
        set: &SequenceSet,
        windows: &[WindowRef],
        window_len: usize,
        k: usize,
        decimate: usize,
    ) -> Result<Self> {
        if windows.is_empty() {
            return Err(Error::data("", "no training windows for k-NN"));
        }
        if window_len == 0 || k == 0 || decimate == 0 {
            return Err(Error::config(
                "knn",
                format!("window_len {window_len}, k {k}, decimate {decimate} must all be >= 1"),
            ));
        }
        check_windows(set, windows, window_len)?;
        let channels = set.channels();
        let taps = (window_len - 1) / decimate + 1;
        let mut knn = KnnFingerprint {
            k: k.min(windows.len()),
            decimate,
            window_len,
            channels,
            taps,
            weighting: KnnWeighting::Uniform,
            mean: vec![0.0; channels],
            inv_std: vec![1.0; channels],
            data: Vec::with_capacity(windows.len() * channels * taps),
            targets: set.targets(windows),
        };
        for w in windows {
            extract(set, w, taps, decimate, &mut knn.data);
        }
        // Per-channel standardization over all kept training samples.
        let dim = channels * taps;
        let rows = windows.len() as f64;
        for c in 0..channels {
            let (mut sum, mut sq) = (0f64, 0f64);
            for row in knn.data.chunks_exact(dim) {
                for &v in &row[c * taps..(c + 1) * taps] {
                    sum += v as f64;
                    sq += (v as f64) * (v as f64);
                }
            }
            let m = rows * taps as f64;
            let mean = sum / m;
            let sd = (sq / m - mean * mean).max(0.0).sqrt();
            knn.mean[c] = mean as f32;
            knn.inv_std[c] = if sd > 1e-9 { (1.0 / sd) as f32 } else { 1.0 };
        }
        let (mean, inv_std) = (knn.mean.clone(), knn.inv_std.clone());
        for row in knn.data.chunks_exact_mut(dim) {
            standardize(row, taps, &mean, &inv_std);
        }
        Ok(knn)
    }

    /// Uses `weighting` to average the neighbours' positions.
    pub fn with_weighting(mut self, weighting: KnnWeighting) -> Self {
        self.weighting = weighting;
        self
    }

    /// Number of training windows.
    pub fn len(&self) -> usize {
        self.targets.len()
    }

    /// True when fitted on no window (never, after a successful fit).
    pub fn is_empty(&self) -> bool {
        self.targets.is_empty()
    }

    /// Length of each fingerprint vector (`channels × ceil(window_len / decimate)`).
    pub fn dim(&self) -> usize {
        self.channels * self.taps
    }

    /// Predicted (x, y) of each window of `set` (same channels and window length as the fit).
    pub fn predict(&self, set: &SequenceSet, windows: &[WindowRef]) -> Result<Vec<[f64; 2]>> {
        if !windows.is_empty() && set.channels() != self.channels {
            return Err(Error::data(
                "",
                format!(
                    "{} feature channels, k-NN was fitted on {}",
                    set.channels(),
                    self.channels
                ),
            ));
        }
        check_windows(set, windows, self.window_len)?;
        let dim = self.dim();
        let mut q = Vec::with_capacity(dim);
        let mut best: Vec<(f32, usize)> = Vec::with_capacity(self.k + 1);
        let mut out = Vec::with_capacity(windows.len());
        for w in windows {
            q.clear();
            extract(set, w, self.taps, self.decimate, &mut q);
            standardize(&mut q, self.taps, &self.mean, &self.inv_std);
            best.clear();
            let mut worst = f32::INFINITY;
            for (i, row) in self.data.chunks_exact(dim).enumerate() {
                let d = sq_dist(row, &q);
                if best.len() < self.k || d < worst {
                    let pos = best.partition_point(|&(bd, _)| bd <= d);
                    best.insert(pos, (d, i));
                    best.truncate(self.k);
                    if best.len() == self.k {
                        worst = best[self.k - 1].0;
                    }
                }
            }
            out.push(self.average(&best));
        }
        Ok(out)
    }

    fn average(&self, best: &[(f32, usize)]) -> [f64; 2] {
        let (mut x, mut y, mut wsum) = (0f64, 0f64, 0f64);
        for &(d, i) in best {
            let w = match self.weighting {
                KnnWeighting::Uniform => 1.0,
                KnnWeighting::InverseDistance => 1.0 / (f64::from(d).max(0.0).sqrt() + 1e-6),
            };
            let t = self.targets[i];
            x += w * t[0];
            y += w * t[1];
            wsum += w;
        }
        if wsum > 0.0 {
            [x / wsum, y / wsum]
        } else {
            [f64::NAN, f64::NAN]
        }
    }
}

/// Appends the kept samples of window `w`, channel-major: channel c, taps ending at `w.end`.
fn extract(set: &SequenceSet, w: &WindowRef, taps: usize, decimate: usize, out: &mut Vec<f32>) {
    let f = &set.features[w.trace];
    for c in 0..f.channels {
        let ch = f.channel(c);
        out.extend((0..taps).map(|j| ch[w.end - (taps - 1 - j) * decimate]));
    }
}

fn standardize(row: &mut [f32], taps: usize, mean: &[f32], inv_std: &[f32]) {
    for (c, chunk) in row.chunks_exact_mut(taps).enumerate() {
        for v in chunk {
            *v = (*v - mean[c]) * inv_std[c];
        }
    }
}

/// Squared distance with 8 independent accumulators (lets the compiler vectorise).
#[inline]
fn sq_dist(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for l in 0..8 {
            let d = x[l] - y[l];
            acc[l] += d * d;
        }
    }
    let mut s: f32 = acc.iter().sum();
    for (x, y) in ra.iter().zip(rb) {
        s += (x - y) * (x - y);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::FeatureMatrix;
    use crate::window::WindowConfig;

    /// Two walks along the same curve, the second sampled half a step later; features are
    /// a smooth unique function of the position along the curve.
    fn walks() -> SequenceSet {
        let mut set = SequenceSet::default();
        for (id, offset) in [("train", 0.0), ("test", 0.5)] {
            let n = 1500;
            let s: Vec<f64> = (0..n).map(|i| (i as f64 + offset) * 0.05).collect();
            let pos: Vec<[f64; 2]> = s.iter().map(|s| [s * 0.8, 3.0 * (s * 0.2).sin()]).collect();
            let f0 = s
                .iter()
                .map(|s| (20.0 * (s * 0.9).sin() + 7.0 * (s * 2.3).cos() + 45.0) as f32);
            let f1 = s
                .iter()
                .map(|s| (15.0 * (s * 0.37).cos() - 10.0 * (s * 1.7).sin() - 40.0) as f32);
            let data: Vec<f32> = f0.chain(f1).collect();
            set.push(
                id,
                FeatureMatrix {
                    channels: 2,
                    n_samples: n,
                    data,
                },
                Some(pos),
            )
            .unwrap();
        }
        set
    }

    /// The two walks, the windows of walk 1 every `test_stride`, and k-NN (`k`, 10 cells per
    /// window) fitted on every window of walk 0; windows of `len` samples.
    fn fitted(
        len: usize,
        test_stride: usize,
        k: usize,
    ) -> (SequenceSet, Vec<WindowRef>, Vec<WindowRef>, KnnFingerprint) {
        let set = walks();
        let train = windows(&set, 0, len, 1);
        let test = windows(&set, 1, len, test_stride);
        let knn = KnnFingerprint::fit(&set, &train, len, k, 10).unwrap();
        (set, train, test, knn)
    }

    /// The windows of `len` samples every `stride` of walk `trace`.
    fn windows(set: &SequenceSet, trace: usize, len: usize, stride: usize) -> Vec<WindowRef> {
        set.windows(WindowConfig { len, stride }, Some(&[trace]))
    }

    #[test]
    fn knn_recovers_positions_when_features_are_unique() {
        let (set, _, test, knn) = fitted(100, 7, 2);
        assert_eq!(knn.dim(), 20);
        let pred = knn.predict(&set, &test).unwrap();
        let stats = crate::metrics::ErrorStats::compute(&pred, &set.targets(&test)).unwrap();
        // Neighbours are the two training windows half a step (0.04 m) either side.
        assert!(stats.max_m < 0.05, "{stats:?}");
        let idw = knn
            .with_weighting(KnnWeighting::InverseDistance)
            .predict(&set, &test)
            .unwrap();
        assert!(
            crate::metrics::ErrorStats::compute(&idw, &set.targets(&test))
                .unwrap()
                .max_m
                < 0.05
        );
    }

    #[test]
    fn k_larger_than_training_set_is_capped() {
        let set = walks();
        let train = windows(&set, 0, 100, 500);
        let knn = KnnFingerprint::fit(&set, &train, 100, 50, 10).unwrap();
        let pred = knn.predict(&set, &train[..1]).unwrap();
        let t = set.targets(&train);
        let mean = [
            t.iter().map(|p| p[0]).sum::<f64>() / 3.0,
            t.iter().map(|p| p[1]).sum::<f64>() / 3.0,
        ];
        assert!((pred[0][0] - mean[0]).abs() < 1e-9 && (pred[0][1] - mean[1]).abs() < 1e-9);
    }

    #[test]
    fn bad_inputs_are_errors_not_panics() {
        let set = walks();
        assert!(KnnFingerprint::fit(&set, &[], 100, 1, 1).is_err());
        assert!(KnnFingerprint::fit(&set, &[WindowRef { trace: 0, end: 10 }], 100, 1, 1).is_err());
        assert!(KnnFingerprint::fit(&set, &[WindowRef { trace: 9, end: 200 }], 100, 1, 1).is_err());
        assert!(KnnFingerprint::fit(&set, &[WindowRef { trace: 0, end: 200 }], 100, 0, 1).is_err());
        let knn =
            KnnFingerprint::fit(&set, &[WindowRef { trace: 0, end: 200 }], 100, 1, 1).unwrap();
        assert!(
            knn.predict(
                &set,
                &[WindowRef {
                    trace: 1,
                    end: 5000
                }]
            )
            .is_err()
        );
    }

    /// Brute-force speed; `cargo test --release -p magcore knn_throughput -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn knn_throughput() {
        let (set, train, test, knn) = fitted(200, 1, 5);
        let t0 = std::time::Instant::now();
        let _ = knn.predict(&set, &test).unwrap();
        let s = t0.elapsed().as_secs_f64();
        eprintln!(
            "k-NN: {} train x {} queries, dim {}: {:.1} M distances/s",
            train.len(),
            test.len(),
            knn.dim(),
            (train.len() * test.len()) as f64 / s / 1e6
        );
    }
}
