//! Network input features: `raw` = (Mx, My, Mz) and the rotation-invariant `inv` = (Mn, Mg).
//!
//! Sign convention: ĝ is the unit vector of the low-passed accelerometer, i.e. it points
//! **up** (Android reports +9.81 m/s² on the up axis at rest). Hence `Mg = M·ĝ` is the
//! upward field component, about -49 µT at Urbana where the field points down.
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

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

    /// Name as used on the command line and in configs.
    pub fn name(self) -> &'static str {
        match self {
            FeatureSet::Raw => "raw",
            FeatureSet::Inv => "inv",
        }
    }
}

impl std::str::FromStr for FeatureSet {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "raw" => Ok(FeatureSet::Raw),
            "inv" => Ok(FeatureSet::Inv),
            other => Err(Error::config(
                "features",
                format!("`{other}` is not one of: inv, raw"),
            )),
        }
    }
}

impl std::fmt::Display for FeatureSet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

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

/// Computes features from magnetometer samples and unit up-vectors `g_up` (same frame).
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
    let mut data = vec![0f32; channels * n];
    match set {
        FeatureSet::Raw => {
            for (t, m) in mag_ut.iter().enumerate() {
                for c in 0..3 {
                    data[c * n + t] = m[c] as f32;
                }
            }
        }
        FeatureSet::Inv => {
            for (t, (m, g)) in mag_ut.iter().zip(g_up).enumerate() {
                data[t] = m.norm() as f32;
                data[n + t] = m.dot(g) as f32;
            }
        }
    }
    Ok(FeatureMatrix {
        channels,
        n_samples: n,
        data,
    })
}
