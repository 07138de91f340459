//! What one step measures and how a particle's move is scored against it: the map channels
//! averaged over the step (invariants, or the world-frame vector rotated by the particle's
//! own heading offset), the map's mean and variance plus the sensor noise, a robust
//! per-channel term (clipped Gaussian or Student-t), the walkable area and window fixes.

use super::config::{FieldModel, ParticleConfig, WindowFix};
use crate::positioning::floorplan::WalkableGrid;
use crate::positioning::magmap::MagMap;
use crate::positioning::pdr::Step;
use crate::positioning::vector::rotate_about_up;

/// What one step measures: the map features averaged over the step's samples, the window
/// fixes that arrived since the previous step, and what scores a move against them.
pub(super) struct Measurement<'a> {
    pub(super) cfg: &'a ParticleConfig,
    pub(super) map: &'a MagMap,
    pub(super) walkable: &'a WalkableGrid,
    /// Channel means over the step's samples.
    pub(super) obs: Vec<f64>,
    pub(super) fixes: Vec<&'a WindowFix>,
}

impl Measurement<'_> {
    /// Log-likelihood of a move `from → to` by a particle with heading offset `offset_rad`:
    /// the off-map penalty, the robust term of each channel at the midpoint (residual after
    /// `bias(channel)`), the clipped Gaussian of each window fix at the end point; all but
    /// the fixes raised to `likelihood_power`.
    pub(super) fn log_likelihood(
        &self,
        from: [f64; 2],
        to: [f64; 2],
        offset_rad: f64,
        bias: impl Fn(usize) -> f64,
    ) -> f64 {
        let cfg = self.cfg;
        let rz2 = cfg.robust_z * cfg.robust_z;
        let lp = cfg.likelihood_power;
        let mut ll = 0.0;
        if !self.walkable.segment_walkable(from, to) {
            ll += cfg.offmap_penalty.ln();
        }
        let (mx, my) = (0.5 * (from[0] + to[0]), 0.5 * (from[1] + to[1]));
        let rotated;
        let obs: &[f64] = match cfg.field {
            FieldModel::Vector if self.obs.len() == 3 => {
                let angle = cfg.field_rotation_rad.unwrap_or(offset_rad);
                rotated = rotate_about_up([self.obs[0], self.obs[1], self.obs[2]], angle);
                &rotated
            }
            _ => &self.obs,
        };
        for (c, o) in obs.iter().enumerate() {
            let (m, v) = self.map.predict(mx, my, c);
            let var = v + cfg.noise[c] * cfg.noise[c];
            let r = o - bias(c) - m;
            ll += lp * robust_term(r * r / var, cfg.student_nu, rz2) - lp * 0.5 * var.ln();
        }
        for f in &self.fixes {
            let s = f.sigma_m.max(cfg.window_sigma_min_m);
            let d2 = ((to[0] - f.pos_m[0]).powi(2) + (to[1] - f.pos_m[1]).powi(2)) / (s * s);
            ll += -0.5 * d2.min(rz2 * 2.0);
        }
        ll
    }
}

/// The log-density of a standardized squared residual `z2` without its normalization: a
/// Student-t with `nu` degrees of freedom when `nu > 0`, else a Gaussian clipped at `rz2`.
#[inline]
fn robust_term(z2: f64, nu: f64, rz2: f64) -> f64 {
    if nu > 0.0 {
        -0.5 * (nu + 1.0) * (z2 / nu).ln_1p()
    } else {
        -0.5 * z2.min(rz2)
    }
}

/// Channel means of `features` over the samples of step `st`, into `obs`.
pub(super) fn step_means(features: &[Vec<f64>], st: &Step, obs: &mut [f64]) {
    let seg = &features[st.start_index..=st.index];
    for (c, o) in obs.iter_mut().enumerate() {
        *o = seg.iter().map(|f| f[c]).sum::<f64>() / seg.len() as f64;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn student_t_costs_less_than_the_gaussian_far_out_and_the_same_near_zero() {
        assert_eq!(robust_term(0.0, 4.0, 9.0), 0.0);
        assert!((robust_term(0.01, 1e6, 9.0) - robust_term(0.01, 0.0, 9.0)).abs() < 1e-6);
        assert!(robust_term(100.0, 4.0, 1e9) > robust_term(100.0, 0.0, 1e9));
        assert_eq!(robust_term(100.0, 0.0, 9.0), -4.5);
    }
}
