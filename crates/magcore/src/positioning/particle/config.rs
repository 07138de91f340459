//! The filter's settings and inputs beside the map and the steps: [`ParticleConfig`] (with
//! its checks), the heading-offset prior [`OffsetPrior`], what the map channels are
//! ([`FieldModel`]) and a window prediction used as a measurement ([`WindowFix`]). Both the
//! filter (`filter`) and the measurement model (`likelihood`) read them from here.
use serde::{Deserialize, Serialize};

use super::kld::KldConfig;
use crate::error::{Error, Result};

/// What the map channels are.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum FieldModel {
    /// Rotation-invariant channels (e.g. `|M|`, `M·ĝ`): compared as they are.
    #[default]
    Invariant,
    /// The vector `[Bx, By, Bz]` in the trace's attitude frame
    /// ([`crate::positioning::vector::world_field`]); each particle rotates the horizontal
    /// pair by its heading offset into the map frame before the comparison.
    Vector,
}

/// Initial distribution of the heading offset (map heading minus PDR heading).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum OffsetPrior {
    /// Uniform on [0, 2π): nothing is known.
    Uniform,
    /// Gaussian, e.g. learned on training traces ([`crate::positioning::pdr::calibrate`]).
    Normal {
        /// Mean, rad.
        mean_rad: f64,
        /// Standard deviation, rad.
        sd_rad: f64,
    },
}

/// Particle filter settings.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ParticleConfig {
    /// Number of particles (with [`ParticleConfig::kld`]: at the start, and the most).
    pub n_particles: usize,
    /// What the map channels are; [`FieldModel::Vector`] needs a 3-channel map.
    pub field: FieldModel,
    /// With [`FieldModel::Vector`]: rotate every observation into the map frame by this fixed
    /// angle (the floor's attitude-to-map rotation) instead of by each particle's heading
    /// offset, rad.
    pub field_rotation_rad: Option<f64>,
    /// Degrees of freedom of a Student-t per-channel likelihood; 0 = the Gaussian clipped at
    /// [`ParticleConfig::robust_z`].
    pub student_nu: f64,
    /// KLD sampling: the particle count adapts at each resampling; `None` keeps it fixed.
    pub kld: Option<KldConfig>,
    /// Random seed.
    pub seed: u64,
    /// Mean step-length scale applied to PDR lengths.
    pub length_scale: f64,
    /// Standard deviation of the per-particle step-length scale (relative).
    pub scale_sd: f64,
    /// Per-step relative step-length noise.
    pub length_noise: f64,
    /// Per-step heading noise, rad.
    pub heading_noise_rad: f64,
    /// Per-step random walk of the heading offset, rad.
    pub offset_walk_rad: f64,
    /// Heading offset prior.
    pub offset_prior: OffsetPrior,
    /// Sensor noise added to the map variance, per map channel, in channel units (µT).
    pub noise: Vec<f64>,
    /// Standard deviation of the per-particle channel bias, per channel (0 = no bias state).
    pub bias_sd: Vec<f64>,
    /// Clip of the per-channel standardized residual.
    pub robust_z: f64,
    /// Exponent of the measurement likelihood (1 = plain Bayes).
    pub likelihood_power: f64,
    /// Weight factor of a move through a non-walkable cell.
    pub offmap_penalty: f64,
    /// Resample when the effective sample size falls below this fraction of N.
    pub ess_fraction: f64,
    /// Fraction of particles re-seeded uniformly at each resampling.
    pub reinit_fraction: f64,
    /// Smallest σ of window predictions, m.
    pub window_sigma_min_m: f64,
    /// A known start `[x, y, σ_m]` (tracking) instead of a uniform start (global
    /// localization); `reinit_fraction` still re-seeds uniformly.
    pub start: Option<[f64; 3]>,
    /// Keep the particle positions after every `k`-th step (steps 0, k, 2k, ...) in
    /// [`FilterOutput::snapshots`](super::FilterOutput::snapshots), e.g. to draw the cloud; `None` keeps none.
    pub snapshot_every: Option<usize>,
}

impl Default for ParticleConfig {
    fn default() -> Self {
        ParticleConfig {
            n_particles: 10_000,
            field: FieldModel::Invariant,
            field_rotation_rad: None,
            student_nu: 0.0,
            kld: None,
            seed: 0,
            length_scale: 1.0,
            scale_sd: 0.1,
            length_noise: 0.1,
            heading_noise_rad: 0.05,
            offset_walk_rad: 0.01,
            offset_prior: OffsetPrior::Uniform,
            noise: vec![1.0, 1.0],
            bias_sd: vec![0.0, 0.0],
            robust_z: 3.0,
            likelihood_power: 0.5,
            offmap_penalty: 0.01,
            ess_fraction: 0.5,
            reinit_fraction: 0.0,
            window_sigma_min_m: 1.0,
            start: None,
            snapshot_every: None,
        }
    }
}

impl ParticleConfig {
    /// Checks the settings against a map of `channels` channels; errors name the key.
    pub fn check(&self, channels: usize) -> Result<()> {
        let bad = |k: &str, m: String| Err(Error::config(format!("particle.{k}"), m));
        if self.n_particles < 2 || self.n_particles > 10_000_000 {
            return bad(
                "n_particles",
                format!("{} not in [2, 1e7]", self.n_particles),
            );
        }
        if self.noise.len() != channels || self.bias_sd.len() != channels {
            return bad(
                "noise",
                format!(
                    "noise and bias_sd need {channels} values (the map's channels), have {} and {}",
                    self.noise.len(),
                    self.bias_sd.len()
                ),
            );
        }
        let nonneg = [
            ("length_scale", self.length_scale),
            ("scale_sd", self.scale_sd),
            ("length_noise", self.length_noise),
            ("heading_noise_rad", self.heading_noise_rad),
            ("offset_walk_rad", self.offset_walk_rad),
            ("robust_z", self.robust_z),
            ("likelihood_power", self.likelihood_power),
            ("window_sigma_min_m", self.window_sigma_min_m),
            ("student_nu", self.student_nu),
        ];
        for (k, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return bad(k, format!("{v} must be a number >= 0"));
            }
        }
        if self
            .noise
            .iter()
            .chain(&self.bias_sd)
            .any(|v| !(v.is_finite() && *v >= 0.0))
        {
            return bad("noise", "noise and bias_sd must be >= 0".into());
        }
        if !(self.offmap_penalty > 0.0 && self.offmap_penalty <= 1.0) {
            return bad(
                "offmap_penalty",
                format!("{} not in (0, 1]", self.offmap_penalty),
            );
        }
        if !(0.0..=1.0).contains(&self.ess_fraction) || !(0.0..1.0).contains(&self.reinit_fraction)
        {
            return bad(
                "ess_fraction",
                "ess_fraction in [0, 1], reinit_fraction in [0, 1)".into(),
            );
        }
        if let Some(st) = self.start
            && !(st.iter().all(|v| v.is_finite()) && st[2] >= 0.0)
        {
            return bad("start", format!("{st:?} must be finite with sd >= 0"));
        }
        if self.field == FieldModel::Vector && channels != 3 {
            return bad(
                "field",
                format!("the vector field needs 3 map channels, has {channels}"),
            );
        }
        if let Some(k) = self.kld
            && !(k.min_particles >= 2
                && k.bin_m > 0.0
                && k.bin_rad > 0.0
                && k.epsilon > 0.0
                && k.z.is_finite())
        {
            return bad(
                "kld",
                format!("{k:?}: min_particles >= 2, positive bins and epsilon"),
            );
        }
        if self.snapshot_every == Some(0) {
            return bad("snapshot_every", "must be >= 1 (or absent)".into());
        }
        if let OffsetPrior::Normal { mean_rad, sd_rad } = self.offset_prior
            && !(mean_rad.is_finite() && sd_rad.is_finite() && sd_rad >= 0.0)
        {
            return bad("offset_prior", format!("mean {mean_rad}, sd {sd_rad}"));
        }
        Ok(())
    }
}

/// One window prediction used as an extra measurement (a CNN's fix at the window's last
/// sample).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct WindowFix {
    /// Time of the window's last sample, s.
    pub t_s: f64,
    /// Predicted position `[x, y]` in the map frame, m.
    pub pos_m: [f64; 2],
    /// Standard deviation of the prediction, m (floored at
    /// [`ParticleConfig::window_sigma_min_m`]).
    pub sigma_m: f64,
}
