//! Normalization statistics: fitted on training traces only, stored in model artifacts,
//! applied at inference.
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::features::FeatureMatrix;
use crate::window::SequenceSet;

/// Per-channel feature mean/std and per-axis position mean/std.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Normalizer {
    /// Mean of each feature channel.
    pub feat_mean: Vec<f32>,
    /// Standard deviation of each feature channel (never 0).
    pub feat_std: Vec<f32>,
    /// Mean (x, y) of the training targets.
    pub pos_mean: [f64; 2],
    /// Standard deviation of x and y of the training targets (never 0).
    pub pos_std: [f64; 2],
}

impl Normalizer {
    /// Fits on the samples of the traces `train` of `set` (features) and their positions.
    pub fn fit(set: &SequenceSet, train: &[usize]) -> Result<Self> {
        let c = set.channels();
        if train.is_empty() || c == 0 {
            return Err(Error::data(
                "",
                "cannot fit normalization on an empty training set",
            ));
        }
        let mut sum = vec![0f64; c];
        let mut sq = vec![0f64; c];
        let mut n = 0f64;
        let mut psum = [0f64; 2];
        let mut psq = [0f64; 2];
        for &i in train {
            let f = &set.features[i];
            for ch in 0..c {
                for &v in f.channel(ch) {
                    sum[ch] += v as f64;
                    sq[ch] += (v as f64) * (v as f64);
                }
            }
            let positions = set.positions[i].as_ref().ok_or_else(|| {
                Error::data(
                    &set.trace_ids[i],
                    "the recording has no ground-truth positions (x, y), which training needs",
                )
            })?;
            for p in positions {
                for a in 0..2 {
                    psum[a] += p[a];
                    psq[a] += p[a] * p[a];
                }
            }
            n += f.n_samples as f64;
        }
        if n < 2.0 {
            return Err(Error::data("", "training set has fewer than 2 samples"));
        }
        let sd = |s: f64, q: f64| ((q / n - (s / n).powi(2)).max(0.0)).sqrt();
        let guard = |x: f64| if x > 1e-9 { x } else { 1.0 };
        Ok(Normalizer {
            feat_mean: sum.iter().map(|s| (s / n) as f32).collect(),
            feat_std: sum
                .iter()
                .zip(&sq)
                .map(|(s, q)| guard(sd(*s, *q)) as f32)
                .collect(),
            pos_mean: [psum[0] / n, psum[1] / n],
            pos_std: [guard(sd(psum[0], psq[0])), guard(sd(psum[1], psq[1]))],
        })
    }

    /// Normalizes features in place: `(v - mean) / std` per channel.
    pub fn apply(&self, f: &mut FeatureMatrix) -> Result<()> {
        if f.channels != self.feat_mean.len() {
            return Err(Error::data(
                "",
                format!(
                    "features have {} channels, normalization expects {}",
                    f.channels,
                    self.feat_mean.len()
                ),
            ));
        }
        let n = f.n_samples;
        for ch in 0..f.channels {
            let (m, s) = (self.feat_mean[ch], self.feat_std[ch]);
            for v in &mut f.data[ch * n..(ch + 1) * n] {
                *v = (*v - m) / s;
            }
        }
        Ok(())
    }

    /// Normalizes every trace of a set in place.
    pub fn apply_set(&self, set: &mut SequenceSet) -> Result<()> {
        set.features.iter_mut().try_for_each(|f| self.apply(f))
    }

    /// Position to normalized network target.
    pub fn pos_to_target(&self, p: [f64; 2]) -> [f32; 2] {
        [
            ((p[0] - self.pos_mean[0]) / self.pos_std[0]) as f32,
            ((p[1] - self.pos_mean[1]) / self.pos_std[1]) as f32,
        ]
    }

    /// Normalized network output to position in metres.
    pub fn target_to_pos(&self, t: [f32; 2]) -> [f64; 2] {
        [
            t[0] as f64 * self.pos_std[0] + self.pos_mean[0],
            t[1] as f64 * self.pos_std[1] + self.pos_mean[1],
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalized_training_features_have_zero_mean_unit_std() {
        let mut s = SequenceSet::default();
        let data: Vec<f32> = (0..20).map(|i| (i * i) as f32).collect();
        s.push(
            "a",
            FeatureMatrix {
                channels: 2,
                n_samples: 10,
                data,
            },
            Some(vec![[1.0, 2.0]; 10]),
        )
        .unwrap();
        let nz = Normalizer::fit(&s, &[0]).unwrap();
        nz.apply_set(&mut s).unwrap();
        let c0 = s.features[0].channel(0);
        let mean: f32 = c0.iter().sum::<f32>() / 10.0;
        let var: f32 = c0.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / 10.0;
        assert!(mean.abs() < 1e-5 && (var - 1.0).abs() < 1e-4);
        assert_eq!(nz.target_to_pos(nz.pos_to_target([1.0, 2.0])), [1.0, 2.0]);
    }
}
