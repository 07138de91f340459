//! The random harmonic features of a synthetic field (docs/synthetic-data-physics.md §3a):
//! plane-wave potentials sourced below the floor or above the ceiling, curl- and
//! divergence-free, drawn per length scale and calibrated to a target σ|B| along the
//! corridors. `field` composes them with the Earth field, the offset and the dipoles.
use nalgebra::Vector3;
use rand::RngExt;
use serde::{Deserialize, Serialize};

use super::SimRng;
use super::building::Building;
use super::random::gauss;

/// One scale of random harmonic features.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeatureScale {
    /// Squared-exponential length scale ℓ, metres.
    pub length_m: f64,
    /// Target standard deviation of |B| at the reference height, µT.
    pub sigma_ut: f64,
    /// Number of features (>= 256 for a nearly Gaussian field).
    pub count: usize,
}

/// One harmonic feature with precomputed constants.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Feature {
    pub(super) kx: f64,
    pub(super) ky: f64,
    /// Signed decay rate: -κ for floor sources, +κ for ceiling sources (E = exp(decay·Δz)).
    pub(super) decay: f64,
    pub(super) phase: f64,
    /// a·kx, a·ky, a·κ·(+1 floor, -1 ceiling).
    pub(super) ax: f64,
    pub(super) ay: f64,
    pub(super) az: f64,
    /// a (for the potential).
    pub(super) a: f64,
}

/// Rescales `features` so that the standard deviation of their first-order |B| change
/// (b̂0·ΔB) sampled along the corridor axes of `building` at `z` equals `sigma`: the
/// building then has its target σ whatever the draw (scaling keeps curl and div at 0).
pub(super) fn calibrate(
    features: &mut [Feature],
    sigma: f64,
    building: &Building,
    b0_hat: Vector3<f64>,
    z: f64,
) {
    let mut vals = Vec::new();
    for c in &building.corridors {
        let (a, b) = (building.nodes[c.a], building.nodes[c.b]);
        let l = crate::geometry::distance(a, b);
        let n = (l / 0.25).ceil().max(1.0) as usize;
        for i in 0..n {
            let u = (i as f64 + 0.5) / n as f64;
            let p = Vector3::new(a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1]), z);
            let (mut bx, mut by, mut bz) = (0.0, 0.0, 0.0);
            for f in features.iter() {
                let (s, co) = (f.kx * p.x + f.ky * p.y + f.phase).sin_cos();
                bx += f.ax * s;
                by += f.ay * s;
                bz += f.az * co;
            }
            vals.push(b0_hat.dot(&Vector3::new(bx, by, bz)));
        }
    }
    if vals.len() < 2 {
        return;
    }
    let mean = vals.iter().sum::<f64>() / vals.len() as f64;
    let sd = (vals.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / vals.len() as f64).sqrt();
    if sd > 1e-12 {
        let k = sigma / sd;
        for f in features.iter_mut() {
            f.ax *= k;
            f.ay *= k;
            f.az *= k;
            f.a *= k;
        }
    }
}

/// The inclination factor F_I = cos²I/4 + sin²I/2 of the Earth field `b0` (physics notes
/// §3a: Var(δ|B|) = a²κ²·F_I per feature).
pub(super) fn inclination_factor(b0: Vector3<f64>) -> f64 {
    // Inclination: sin I = -Bz/|B| (down component over total).
    let sin_i = (-b0.z / b0.norm().max(1e-9)).clamp(-1.0, 1.0);
    (1.0 - sin_i * sin_i) / 4.0 + sin_i * sin_i / 2.0
}

/// `scale.count` random harmonic features of length scale `scale.length_m` aiming at σ|B|
/// `sigma` (before calibration), a fraction `ceiling_fraction` of them ceiling-sourced;
/// wavenumbers below `k_min` are redrawn.
pub(super) fn scale_features(
    scale: &FeatureScale,
    sigma: f64,
    ceiling_fraction: f64,
    k_min: f64,
    f_i: f64,
    rng: &mut SimRng,
) -> Vec<Feature> {
    let n = scale.count;
    let mut features = Vec::with_capacity(n);
    while features.len() < n {
        let kx = gauss(rng) / scale.length_m;
        let ky = gauss(rng) / scale.length_m;
        let kappa = kx.hypot(ky);
        if kappa < k_min {
            continue;
        }
        let phase = rng.random::<f64>() * std::f64::consts::TAU;
        let ceiling = rng.random::<f64>() < ceiling_fraction;
        let a = sigma / (kappa * (n as f64 * f_i).sqrt());
        let (decay, sz) = if ceiling {
            (kappa, -1.0)
        } else {
            (-kappa, 1.0)
        };
        features.push(Feature {
            kx,
            ky,
            decay,
            phase,
            ax: a * kx,
            ay: a * ky,
            az: sz * a * kappa,
            a,
        });
    }
    features
}

/// The shortest wavenumber of a feature in `building`: longer waves belong in the offset.
pub(super) fn k_min(building: &Building) -> f64 {
    let l_building = building.footprint_m[0].max(building.footprint_m[1]);
    2.0 * std::f64::consts::PI / l_building
}
