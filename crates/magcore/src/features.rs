//! Network input features: `raw` = (Mx, My, Mz) and the rotation-invariant `inv` = (Mn, Mg).
//!
//! The one feature kernel of the workspace: training ([`crate::pipeline`]), the magnetic map
//! ([`crate::positioning::magmap`]), the particle filter and the streaming locator all compute their
//! features here ([`inv`], [`raw`], [`compute_into`], [`decimate`] and, one sample at a
//! time, [`StreamFeatures`]), so training and serving cannot drift apart.
//!
//! Sign convention: ĝ is the unit vector of the low-passed accelerometer, i.e. it points
//! **up** (Android reports +9.81 m/s² on the up axis at rest). Hence `Mg = M·ĝ` is the
//! upward field component, about -49 µT at Urbana where the field points down.
use nalgebra::{Rotation3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::gravity::{GravityConfig, StreamGravity};

/// Which features feed the network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FeatureSet {
    /// (Mx, My, Mz) in the sensor frame: 3 channels.
    Raw,
    /// (|M|, M·ĝ): 2 channels, invariant to any rotation of the phone.
    Inv,
}

impl FeatureSet {
    /// Number of channels.
    pub fn channels(self) -> usize {
        match self {
            FeatureSet::Raw => 3,
            FeatureSet::Inv => 2,
        }
    }
}

crate::named_enum!(FeatureSet, key = "features", error = Error, {
    Inv => "inv",
    Raw => "raw",
});

/// Features of one trace, channel-major: `data[c * n_samples + t]`.
///
/// Channel-major storage lets a window of channel `c` be copied as one contiguous slice
/// into a `[batch, channels, time]` tensor buffer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeatureMatrix {
    /// Number of channels.
    pub channels: usize,
    /// Number of samples (time steps).
    pub n_samples: usize,
    /// Values, channel-major.
    pub data: Vec<f32>,
}

impl FeatureMatrix {
    /// The samples of channel `c`.
    pub fn channel(&self, c: usize) -> &[f32] {
        &self.data[c * self.n_samples..(c + 1) * self.n_samples]
    }
}

/// The invariant features of one sample: `[Mn, Mg] = [|M|, M·ĝ]` in µT, with `up` the unit
/// up-vector in the magnetometer's frame.
///
/// ```
/// use nalgebra::Vector3;
/// let [mn, mg] = magcore::features::inv(&Vector3::new(0.0, 20.0, -49.0), &Vector3::z());
/// assert!((mn - 52.92).abs() < 0.01 && mg == -49.0);
/// ```
#[inline]
pub fn inv(mag_ut: &Vector3<f64>, up: &Vector3<f64>) -> [f64; 2] {
    [mag_ut.norm(), mag_ut.dot(up)]
}

/// The raw features of one sample: `[Mx, My, Mz]` in µT, sensor frame.
#[inline]
pub fn raw(mag_ut: &Vector3<f64>) -> [f64; 3] {
    [mag_ut.x, mag_ut.y, mag_ut.z]
}

/// Writes the features of one sample into `out` (`set.channels()` values).
#[inline]
fn sample_into(set: FeatureSet, m: &Vector3<f64>, up: Option<&Vector3<f64>>, out: &mut [f32]) {
    match (set, up) {
        (FeatureSet::Inv, Some(g)) => {
            let f = inv(m, g);
            out[0] = f[0] as f32;
            out[1] = f[1] as f32;
        }
        _ => {
            for (o, v) in out.iter_mut().zip(raw(m)) {
                *o = v as f32;
            }
        }
    }
}

/// Computes features from magnetometer samples and unit up-vectors `g_up` (same frame;
/// ignored by `raw`).
///
/// ```
/// use magcore::features::{compute, FeatureSet};
/// use nalgebra::Vector3;
/// let m = [Vector3::new(0.0, 20.0, -49.0)];
/// let g = [Vector3::new(0.0, 0.0, 1.0)];
/// let f = compute(FeatureSet::Inv, &m, &g).unwrap();
/// assert!((f.channel(1)[0] + 49.0).abs() < 1e-5); // Mg: upward component
/// ```
pub fn compute(
    set: FeatureSet,
    mag_ut: &[Vector3<f64>],
    g_up: &[Vector3<f64>],
) -> Result<FeatureMatrix> {
    let mut out = FeatureMatrix {
        channels: set.channels(),
        n_samples: 0,
        data: Vec::new(),
    };
    compute_into(set, mag_ut, g_up, None, &mut out)?;
    Ok(out)
}

/// Like [`compute`], reusing `out`'s buffer, with an optional per-sample rotation: sample
/// `i` is computed from `(R_i·m_i, R_i·ĝ_i)` where `R_i = rotation(i)`.
pub fn compute_into(
    set: FeatureSet,
    mag_ut: &[Vector3<f64>],
    g_up: &[Vector3<f64>],
    rotation: Option<&dyn Fn(usize) -> Rotation3<f64>>,
    out: &mut FeatureMatrix,
) -> Result<()> {
    let n = mag_ut.len();
    if set == FeatureSet::Inv && g_up.len() != n {
        return Err(Error::data(
            "",
            format!(
                "{} magnetometer samples but {} gravity samples",
                n,
                g_up.len()
            ),
        ));
    }
    let channels = set.channels();
    out.channels = channels;
    out.n_samples = n;
    out.data.clear();
    out.data.resize(channels * n, 0.0);
    let mut v = [0f32; 3];
    for (t, m) in mag_ut.iter().enumerate() {
        let up = g_up.get(t).filter(|_| set == FeatureSet::Inv);
        match rotation {
            None => sample_into(set, m, up, &mut v),
            Some(r) => {
                let r = r(t);
                let up = up.map(|g| r * g);
                sample_into(set, &(r * m), up.as_ref(), &mut v);
            }
        }
        for (c, &x) in v[..channels].iter().enumerate() {
            out.data[c * n + t] = x;
        }
    }
    Ok(())
}

/// Block means over `d` samples, one sample at a time: the decimation of both the offline
/// path ([`decimate`]) and the streaming path ([`StreamFeatures`]). Sums in f64 in sample
/// order, so both paths give bit-identical values.
#[derive(Debug, Clone)]
pub struct BlockMean {
    d: usize,
    n: usize,
    sums: Vec<f64>,
}

impl BlockMean {
    /// Means over blocks of `d` samples (`d >= 1`) of `channels` values.
    pub fn new(channels: usize, d: usize) -> Result<Self> {
        if d == 0 {
            return Err(Error::config(
                "decimate",
                "must be at least 1 (1 = no decimation)",
            ));
        }
        Ok(BlockMean {
            d,
            n: 0,
            sums: vec![0.0; channels],
        })
    }

    /// Adds one sample; when it completes a block, writes the block's means into `out` and
    /// returns true.
    pub fn push(&mut self, values: &[f32], out: &mut [f32]) -> bool {
        for (s, &v) in self.sums.iter_mut().zip(values) {
            *s += f64::from(v);
        }
        self.n += 1;
        if self.n < self.d {
            return false;
        }
        for (o, s) in out.iter_mut().zip(self.sums.iter_mut()) {
            *o = (*s / self.d as f64) as f32;
            *s = 0.0;
        }
        self.n = 0;
        true
    }
}

/// Block means of `f` over `d` samples and the positions at each block's last sample, when
/// there are positions (an incomplete last block is dropped).
///
/// ```
/// use magcore::features::{decimate, FeatureMatrix};
/// let f = FeatureMatrix { channels: 1, n_samples: 5, data: vec![1.0, 2.0, 3.0, 4.0, 5.0] };
/// let pos: Vec<[f64; 2]> = (0..5).map(|i| [i as f64, 0.0]).collect();
/// let (g, p) = decimate(&f, Some(&pos), 2).unwrap();
/// assert_eq!(g.data, vec![1.5, 3.5]);
/// assert_eq!(p, Some(vec![[1.0, 0.0], [3.0, 0.0]]));
/// ```
pub fn decimate(
    f: &FeatureMatrix,
    pos: Option<&[[f64; 2]]>,
    d: usize,
) -> Result<(FeatureMatrix, Option<Vec<[f64; 2]>>)> {
    let mut block = BlockMean::new(f.channels, d)?;
    let m = f.n_samples.min(pos.map_or(usize::MAX, <[_]>::len)) / d;
    let mut data = vec![0f32; f.channels * m];
    let (mut sample, mut mean) = (vec![0f32; f.channels], vec![0f32; f.channels]);
    let mut k = 0;
    for t in 0..m * d {
        for (c, s) in sample.iter_mut().enumerate() {
            *s = f.data[c * f.n_samples + t];
        }
        if block.push(&sample, &mut mean) {
            for (c, &v) in mean.iter().enumerate() {
                data[c * m + k] = v;
            }
            k += 1;
        }
    }
    let pos = pos.map(|pos| (0..m).map(|k| pos[k * d + d - 1]).collect());
    Ok((
        FeatureMatrix {
            channels: f.channels,
            n_samples: m,
            data,
        },
        pos,
    ))
}

/// One sample as a phone's sensors deliver it, sensor frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSample {
    /// Time, s.
    pub t_s: f64,
    /// Magnetometer, µT.
    pub mag_ut: [f64; 3],
    /// Accelerometer (specific force, gravity included), m/s².
    pub acc_ms2: [f64; 3],
    /// Gyroscope, rad/s (needed when the gravity estimator is Madgwick).
    pub gyro_rads: Option<[f64; 3]>,
}

/// Features one sample at a time, as a phone delivers them: causal gravity
/// ([`StreamGravity`]), the kernel of [`compute`], then the decimation of [`decimate`].
///
/// ```
/// use magcore::features::{FeatureSet, ImuSample, StreamFeatures};
/// use magcore::gravity::GravityConfig;
/// let mut s = StreamFeatures::new(FeatureSet::Inv, &GravityConfig::default(), 50.0, 2).unwrap();
/// let mut out = [0f32; 2];
/// let mut sample = ImuSample { t_s: 0.0, mag_ut: [0.0, 20.0, -49.0], acc_ms2: [0.0, 0.0, 9.81], gyro_rads: None };
/// let first = s.push(&sample, &mut out).unwrap();
/// sample.t_s = 0.02;
/// let second = s.push(&sample, &mut out).unwrap();
/// assert!(!first && second); // one decimated sample per two inputs
/// assert!((out[1] + 49.0).abs() < 1e-3);
/// ```
#[derive(Debug, Clone)]
pub struct StreamFeatures {
    set: FeatureSet,
    gravity: Option<StreamGravity>,
    block: BlockMean,
    sample: [f32; 3],
}

impl StreamFeatures {
    /// A stream of `set` features with `gravity`'s causal variant at `rate_hz`, block
    /// means over `decimate` samples.
    pub fn new(
        set: FeatureSet,
        gravity: &GravityConfig,
        rate_hz: f64,
        decimate: usize,
    ) -> Result<Self> {
        let gravity = match set {
            FeatureSet::Inv => Some(StreamGravity::new(gravity, rate_hz)?),
            FeatureSet::Raw => None,
        };
        Ok(StreamFeatures {
            set,
            gravity,
            block: BlockMean::new(set.channels(), decimate)?,
            sample: [0.0; 3],
        })
    }

    /// Number of channels written by [`StreamFeatures::push`].
    pub fn channels(&self) -> usize {
        self.set.channels()
    }

    /// Feeds one sample. Returns true when a (decimated) feature sample is complete; it is
    /// then in `out[..channels]`.
    pub fn push(&mut self, s: &ImuSample, out: &mut [f32]) -> Result<bool> {
        let up = match &mut self.gravity {
            Some(g) => Some(g.push(s.t_s, s.acc_ms2.into(), s.gyro_rads.map(Into::into))?),
            None => None,
        };
        let c = self.set.channels();
        sample_into(self.set, &s.mag_ut.into(), up.as_ref(), &mut self.sample);
        Ok(self.block.push(&self.sample[..c], &mut out[..c]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn block_means_of_the_offline_path_equal_the_streaming_path() {
        let n = 23;
        let f = FeatureMatrix {
            channels: 2,
            n_samples: n,
            data: (0..2 * n).map(|i| (i as f32 * 0.37).sin() * 40.0).collect(),
        };
        let pos: Vec<[f64; 2]> = (0..n).map(|i| [i as f64, 0.0]).collect();
        let (g, _) = decimate(&f, Some(&pos), 4).unwrap();
        let mut b = BlockMean::new(2, 4).unwrap();
        let mut out = [0f32; 2];
        let mut got = vec![Vec::new(); 2];
        for t in 0..n {
            if b.push(&[f.data[t], f.data[n + t]], &mut out) {
                got[0].push(out[0]);
                got[1].push(out[1]);
            }
        }
        assert_eq!(g.n_samples, 5);
        assert_eq!(g.channel(0), &got[0][..]);
        assert_eq!(g.channel(1), &got[1][..]);
        assert!(BlockMean::new(2, 0).is_err());
    }

    #[test]
    fn rotation_leaves_inv_unchanged_and_moves_raw() {
        let m = [
            Vector3::new(12.0, -20.0, -41.0),
            Vector3::new(3.0, 25.0, -44.0),
        ];
        let g = [Vector3::new(0.1, 0.2, 0.97).normalize(); 2];
        let r = Rotation3::from_euler_angles(0.3, -0.7, 1.1);
        let rot = move |_: usize| r;
        let mut a = FeatureMatrix {
            channels: 0,
            n_samples: 0,
            data: Vec::new(),
        };
        let mut b = a.clone();
        compute_into(FeatureSet::Inv, &m, &g, None, &mut a).unwrap();
        compute_into(FeatureSet::Inv, &m, &g, Some(&rot), &mut b).unwrap();
        for (x, y) in a.data.iter().zip(&b.data) {
            assert!((x - y).abs() < 1e-4, "{x} vs {y}");
        }
        compute_into(FeatureSet::Raw, &m, &[], None, &mut a).unwrap();
        compute_into(FeatureSet::Raw, &m, &[], Some(&rot), &mut b).unwrap();
        assert!(a.data.iter().zip(&b.data).any(|(x, y)| (x - y).abs() > 1.0));
    }

    #[test]
    fn inv_needs_one_up_vector_per_sample() {
        let m = [Vector3::new(1.0, 2.0, 3.0); 3];
        let err = compute(FeatureSet::Inv, &m, &[Vector3::z()]).unwrap_err();
        assert!(
            err.to_string()
                .contains("3 magnetometer samples but 1 gravity"),
            "{err}"
        );
    }
}
