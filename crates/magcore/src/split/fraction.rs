//! The fraction split: shuffle the traces by seed and cut.
use rand::{RngExt, SeedableRng};

use super::Split;
use crate::error::{Error, Result};

impl Split {
    /// Shuffles `0..n_traces` with `seed` and cuts it: `round(n·train_frac)` traces for
    /// training, `round(n·val_frac)` for validation, the rest for test.
    ///
    /// Requires `0 < train_frac`, `0 <= val_frac`, `train_frac + val_frac <= 1`. When
    /// `n >= 3`, every part whose fraction is positive (test: `1 − train − val`) gets at
    /// least one trace, taken from the largest part. With fewer traces, training is filled
    /// first, then test, then validation.
    pub fn by_fraction(
        n_traces: usize,
        train_frac: f64,
        val_frac: f64,
        seed: u64,
    ) -> Result<Split> {
        if n_traces == 0 {
            return Err(Error::data("", "cannot split zero traces"));
        }
        if !(train_frac.is_finite() && train_frac > 0.0 && train_frac <= 1.0) {
            return Err(Error::config(
                "split.train",
                format!("fraction {train_frac} must be in (0, 1]"),
            ));
        }
        if !(val_frac.is_finite() && val_frac >= 0.0 && train_frac + val_frac <= 1.0 + 1e-9) {
            return Err(Error::config(
                "split.val",
                format!(
                    "fraction {val_frac} must be >= 0 with train + val <= 1 (train is {train_frac})"
                ),
            ));
        }
        let test_frac = 1.0 - train_frac - val_frac;
        let n = n_traces;
        let mut counts = [
            (n as f64 * train_frac).round() as usize,
            (n as f64 * val_frac).round() as usize,
            0,
        ];
        counts[0] = counts[0].clamp(1, n);
        counts[1] = counts[1].min(n - counts[0]);
        counts[2] = n - counts[0] - counts[1];
        // Minimum one trace per positive part, in priority order train, test, val.
        let wanted = [(0, true), (2, test_frac > 1e-9), (1, val_frac > 0.0)];
        for (part, positive) in wanted {
            if positive && counts[part] == 0 {
                let donor = (0..3)
                    .filter(|&p| p != part)
                    .max_by_key(|&p| counts[p])
                    .unwrap_or(0);
                if counts[donor] > 1 {
                    counts[donor] -= 1;
                    counts[part] += 1;
                }
            }
        }
        let mut idx: Vec<usize> = (0..n).collect();
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
        for i in (1..n).rev() {
            let j = rng.random_range(0..=i);
            idx.swap(i, j);
        }
        let mut take = |k: usize| {
            let mut part: Vec<usize> = idx.drain(..k).collect();
            part.sort_unstable();
            part
        };
        let train = take(counts[0]);
        let val = take(counts[1]);
        let test = take(counts[2]);
        Ok(Split { train, val, test })
    }
}
