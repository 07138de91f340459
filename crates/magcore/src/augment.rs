//! Training-time augmentation of input windows: time stretch, per-window channel offset and
//! gain.
//!
//! Trials of one survey path differ in ways the network should not learn by heart: the
//! walker's speed (a 4 s window covers 3.7-5.5 m at the simulator's 1.14 ± 0.2 m/s), and a
//! phone's residual hard and soft iron, which shift `|M|` and `M·ĝ` by a few µT that stay
//! nearly constant over a window (they change with the slowly drifting hold). Each training
//! window is therefore drawn anew every epoch:
//!
//! - **stretch** `s`: the window is resampled (linear interpolation) at a rate `r`, log-uniform
//!   in `[1/(1+s), 1+s]` (`r > 1` reads `r·(W-1)` samples into `W`, like walking faster);
//!   `r` is capped so the window never reaches before the trace's first sample;
//! - **offset** `o` µT: each channel gets `N(0, o²)` added over the whole window;
//! - **gain** `g`: each channel is scaled by `1 + N(0, g²)` (soft iron).
//!
//! Validation and test windows are never augmented. Draws come from the caller's RNG, so a
//! run seeded per (seed, epoch, batch) is reproducible and resumable.
//!
//! ```
//! use magcore::augment::Augment;
//! let a: Augment = "stretch=0.15,offset=1.5".parse().unwrap();
//! assert_eq!((a.stretch, a.offset_ut, a.gain), (0.15, 1.5, 0.0));
//! assert_eq!(a.to_string(), "stretch=0.15,offset=1.5");
//! assert!("none".parse::<Augment>().unwrap().is_none());
//! assert!("stretch=2".parse::<Augment>().unwrap_err().contains("stretch"));
//! ```
use rand::RngExt;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Serialize};

use crate::normalize::Normalizer;
use crate::window::{SequenceSet, WindowRef};

/// Augmentation strengths (all 0 = none, the default).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Augment {
    /// Largest relative time stretch (0-0.5): rates in `[1/(1+s), 1+s]`.
    #[serde(default)]
    pub stretch: f64,
    /// Standard deviation of the per-window, per-channel offset, µT (0-20).
    #[serde(default)]
    pub offset_ut: f64,
    /// Standard deviation of the per-window, per-channel relative gain (0-0.2).
    #[serde(default)]
    pub gain: f64,
}

impl Augment {
    /// True when nothing is augmented.
    pub fn is_none(&self) -> bool {
        self.stretch == 0.0 && self.offset_ut == 0.0 && self.gain == 0.0
    }

    /// Checks the ranges; the message names the key.
    pub fn check(&self) -> Result<(), String> {
        for (key, v, max) in [
            ("stretch", self.stretch, 0.5),
            ("offset", self.offset_ut, 20.0),
            ("gain", self.gain, 0.2),
        ] {
            if !(v.is_finite() && (0.0..=max).contains(&v)) {
                return Err(format!("augment {key}={v}: expected a number in 0-{max}"));
            }
        }
        Ok(())
    }

    /// Writes the windows `refs` of the normalized `set` as a `[refs.len(), channels, len]`
    /// buffer into `out`, each window augmented with fresh draws from `rng`; `nz` is the
    /// normalizer that was applied to `set` (offsets and gains act in µT).
    ///
    /// With [`Augment::is_none`] the output equals [`SequenceSet::fill_inputs`]'s.
    ///
    /// ```
    /// use magcore::augment::Augment;
    /// use magcore::features::FeatureMatrix;
    /// use magcore::normalize::Normalizer;
    /// use magcore::window::{SequenceSet, WindowRef};
    /// use rand::SeedableRng;
    /// let mut set = SequenceSet::default();
    /// let f = FeatureMatrix { channels: 1, n_samples: 8, data: (0..8).map(|i| i as f32).collect() };
    /// set.push("a", f, Some(vec![[0.0, 0.0]; 8])).unwrap();
    /// let nz = Normalizer { feat_mean: vec![0.0], feat_std: vec![1.0], pos_mean: [0.0; 2], pos_std: [1.0; 2] };
    /// let refs = [WindowRef { trace: 0, end: 7 }];
    /// let mut out = Vec::new();
    /// let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(1);
    /// let a = Augment { stretch: 0.3, ..Augment::default() };
    /// a.fill(&set, &nz, &refs, 4, &mut rng, &mut out);
    /// assert_eq!(out.len(), 4);
    /// assert_eq!(out[3], 7.0); // the window still ends at its last sample
    /// let step = out[3] - out[2]; // a ramp stays a ramp, with the slope of the rate
    /// assert!((1.0 / 1.3 - 1e-6..=1.3 + 1e-6).contains(&(step as f64)));
    /// ```
    pub fn fill(
        &self,
        set: &SequenceSet,
        nz: &Normalizer,
        refs: &[WindowRef],
        len: usize,
        rng: &mut Pcg64Mcg,
        out: &mut Vec<f32>,
    ) {
        let c = set.channels();
        out.clear();
        out.reserve(refs.len() * c * len);
        let log_max = (1.0 + self.stretch).ln();
        for r in refs {
            let f = &set.features[r.trace];
            let mut rate = if self.stretch > 0.0 {
                rng.random_range(-log_max..=log_max).exp()
            } else {
                1.0
            };
            if len > 1 {
                rate = rate.min(r.end as f64 / (len - 1) as f64);
            }
            for ch in 0..c {
                let x = f.channel(ch);
                let (mean, sd) = (nz.feat_mean[ch] as f64, nz.feat_std[ch] as f64);
                let z_offset: f64 = StandardNormal.sample(rng);
                let z_gain: f64 = StandardNormal.sample(rng);
                let gain = 1.0 + self.gain * z_gain;
                // µT' = µT·gain + offset, in normalized units: v' = v·gain + shift
                let shift = (mean * (gain - 1.0) + self.offset_ut * z_offset) / sd;
                for k in 0..len {
                    let v = sample_at(x, r.end as f64 - (len - 1 - k) as f64 * rate);
                    out.push((v * gain + shift) as f32);
                }
            }
        }
    }
}

/// Linear interpolation of `x` at fractional index `t` (`0 <= t <= x.len() - 1`).
fn sample_at(x: &[f32], t: f64) -> f64 {
    let i = (t.floor() as usize).min(x.len() - 1);
    let frac = t - i as f64;
    if frac <= 0.0 || i + 1 >= x.len() {
        x[i] as f64
    } else {
        x[i] as f64 * (1.0 - frac) + x[i + 1] as f64 * frac
    }
}

impl std::fmt::Display for Augment {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.is_none() {
            return f.write_str("none");
        }
        let parts: Vec<String> = [
            ("stretch", self.stretch),
            ("offset", self.offset_ut),
            ("gain", self.gain),
        ]
        .iter()
        .filter(|(_, v)| *v != 0.0)
        .map(|(k, v)| format!("{k}={v}"))
        .collect();
        f.write_str(&parts.join(","))
    }
}

impl std::str::FromStr for Augment {
    type Err = String;

    /// `none`, or comma-separated `stretch=S`, `offset=µT`, `gain=G` (any subset).
    fn from_str(s: &str) -> Result<Self, String> {
        let mut a = Augment::default();
        if s.trim() == "none" {
            return Ok(a);
        }
        for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let (key, value) = part.split_once('=').ok_or_else(|| {
                format!("`{part}`: expected KEY=VALUE with KEY one of stretch, offset, gain")
            })?;
            let v: f64 = value
                .trim()
                .parse()
                .map_err(|_| format!("`{part}`: `{value}` is not a number"))?;
            match key.trim() {
                "stretch" => a.stretch = v,
                "offset" => a.offset_ut = v,
                "gain" => a.gain = v,
                other => {
                    return Err(format!(
                        "`{other}` is not one of: stretch, offset, gain (or `none`)"
                    ));
                }
            }
        }
        a.check()?;
        Ok(a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::FeatureMatrix;
    use rand::SeedableRng;

    fn set() -> (SequenceSet, Normalizer) {
        let mut s = SequenceSet::default();
        let n = 50;
        let data: Vec<f32> = (0..n)
            .map(|i| (i as f32 * 0.3).sin())
            .chain((0..n).map(|i| i as f32))
            .collect();
        let f = FeatureMatrix {
            channels: 2,
            n_samples: n,
            data,
        };
        s.push("a", f, Some(vec![[0.0, 0.0]; n])).unwrap();
        let nz = Normalizer {
            feat_mean: vec![40.0, -30.0],
            feat_std: vec![6.0, 4.0],
            pos_mean: [0.0; 2],
            pos_std: [1.0; 2],
        };
        (s, nz)
    }

    #[test]
    fn none_is_fill_inputs() {
        let (s, nz) = set();
        let refs = [
            WindowRef { trace: 0, end: 20 },
            WindowRef { trace: 0, end: 49 },
        ];
        let (mut a, mut b) = (Vec::new(), Vec::new());
        s.fill_inputs(&refs, 10, &mut a);
        let mut rng = Pcg64Mcg::seed_from_u64(3);
        Augment::default().fill(&s, &nz, &refs, 10, &mut rng, &mut b);
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() < 1e-6, "{x} vs {y}");
        }
    }

    #[test]
    fn offsets_have_the_asked_spread_in_microtesla() {
        let (s, nz) = set();
        let refs = vec![WindowRef { trace: 0, end: 49 }; 4000];
        let (mut plain, mut aug) = (Vec::new(), Vec::new());
        s.fill_inputs(&refs[..1], 10, &mut plain);
        let mut rng = Pcg64Mcg::seed_from_u64(5);
        let a = Augment {
            offset_ut: 2.0,
            ..Augment::default()
        };
        a.fill(&s, &nz, &refs, 10, &mut rng, &mut aug);
        for (ch, sd) in [(0usize, 6.0f64), (1, 4.0)] {
            // the whole window moves by one offset: first and last sample agree
            let shifts: Vec<f64> = aug
                .chunks(20)
                .map(|w| {
                    let d0 = (w[ch * 10] - plain[ch * 10]) as f64 * sd;
                    let d9 = (w[ch * 10 + 9] - plain[ch * 10 + 9]) as f64 * sd;
                    assert!((d0 - d9).abs() < 1e-3);
                    d0
                })
                .collect();
            let rms = (shifts.iter().map(|d| d * d).sum::<f64>() / shifts.len() as f64).sqrt();
            assert!((rms - 2.0).abs() < 0.1, "channel {ch}: rms offset {rms} µT");
        }
    }

    #[test]
    fn stretch_never_reads_before_the_trace() {
        let (s, nz) = set();
        // window of 10 ending at sample 9: no room to stretch beyond rate 1
        let refs = vec![WindowRef { trace: 0, end: 9 }; 200];
        let mut out = Vec::new();
        let mut rng = Pcg64Mcg::seed_from_u64(7);
        let a = Augment {
            stretch: 0.5,
            ..Augment::default()
        };
        a.fill(&s, &nz, &refs, 10, &mut rng, &mut out);
        // channel 1 holds the sample index (the set's values come back in the set's units)
        for w in out.chunks(20) {
            assert!(w[10] >= -1e-4, "read before the trace: {}", w[10]);
            assert!(
                (w[19] - 9.0).abs() < 1e-4,
                "the window must end at its last sample"
            );
        }
        // and some windows were compressed (rate < 1 is allowed)
        assert!(out.chunks(20).any(|w| w[10] > 0.5));
    }

    #[test]
    fn specs_round_trip_and_bad_ones_name_the_key() {
        for s in [
            "none",
            "stretch=0.2",
            "offset=1.5,gain=0.02",
            "stretch=0.1,offset=2,gain=0.05",
        ] {
            let a: Augment = s.parse().unwrap();
            assert_eq!(a.to_string().parse::<Augment>().unwrap(), a);
        }
        for (bad, key) in [
            ("stretch=0.9", "stretch"),
            ("offset=-1", "offset"),
            ("gain=x", "gain=x"),
            ("speed=1", "speed"),
            ("stretch", "KEY=VALUE"),
        ] {
            let e = bad.parse::<Augment>().unwrap_err();
            assert!(e.contains(key), "{bad}: {e}");
        }
    }
}
