//! A particle filter over a whole trace: no known start, PDR steps as motion, the magnetic
//! map as measurement, the walkable grid as constraint; causal (online) estimates and a
//! genealogy smoother; and trajectory metrics.
//!
//! **State** per particle: position (x, y) in the map frame, heading offset θ between the
//! PDR heading frame and the map frame, a step-length scale s and, optionally, a bias b per
//! map channel (magnetometer calibration differing between traces).
//! **Start**: positions uniform over the walkable area, θ from [`OffsetPrior`], s around
//! [`ParticleConfig::length_scale`].
//! **Motion** per PDR [`Step`]: `p += s·L·(1 + ε_L)·(cos, sin)(h + θ + ε_h)`, then θ and s
//! random-walk a little.
//! **Measurement**: the map features averaged over the step's samples against the map at the
//! midpoint of the particle's move, Gaussian with the map's variance plus the sensor noise,
//! clipped at [`ParticleConfig::robust_z`] standard deviations (outliers cost a bounded
//! amount) and raised to [`ParticleConfig::likelihood_power`] (neighbouring steps see
//! correlated map errors). A move through a non-walkable cell multiplies the weight by
//! [`ParticleConfig::offmap_penalty`]. Optional window predictions `(t_s, [x, y], σ_m)` (a
//! CNN) add a clipped Gaussian term at the steps that follow them.
//! **Resampling**: systematic, when the effective sample size falls below
//! `ess_fraction · N`, re-seeding `reinit_fraction` of the particles uniformly (recovery from
//! a wrong early lock).
//! **Outputs**: per step the weighted mean (online, causal) and the smoothed mean (the final
//! weights carried back along each particle's ancestry: the genealogy smoother); per sample,
//! the online estimate held from the last step and the smoothed one interpolated between
//! steps. Deterministic by [`ParticleConfig::seed`].
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::floorplan::WalkableGrid;
use crate::magmap::MagMap;
use crate::pdr::Step;

/// Initial distribution of the heading offset (map heading minus PDR heading).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum OffsetPrior {
    /// Uniform on [0, 2π): nothing is known.
    Uniform,
    /// Gaussian, e.g. learned on training traces ([`crate::pdr::calibrate`]).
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
    /// Number of particles.
    pub n_particles: usize,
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
    /// Clip of the per-channel standardised residual.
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
    /// localisation); `reinit_fraction` still re-seeds uniformly.
    pub start: Option<[f64; 3]>,
}

impl Default for ParticleConfig {
    fn default() -> Self {
        ParticleConfig {
            n_particles: 10_000,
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
        if let OffsetPrior::Normal { mean_rad, sd_rad } = self.offset_prior
            && !(mean_rad.is_finite() && sd_rad.is_finite() && sd_rad >= 0.0)
        {
            return bad("offset_prior", format!("mean {mean_rad}, sd {sd_rad}"));
        }
        Ok(())
    }
}

/// One window prediction used as an extra measurement: (time s, position, σ m).
pub type WindowFix = (f64, [f64; 2], f64);

/// What [`run`] returns.
#[derive(Debug, Clone, PartialEq)]
pub struct FilterOutput {
    /// Time of each step, s.
    pub step_t_s: Vec<f64>,
    /// Online (causal) weighted mean after each step.
    pub step_online_m: Vec<[f64; 2]>,
    /// Weighted standard distance of the particles from the online mean, m.
    pub step_spread_m: Vec<f64>,
    /// Smoothed mean at each step.
    pub step_smoothed_m: Vec<[f64; 2]>,
    /// Online estimate per sample (held from the last step; the initial mean before it).
    pub online_m: Vec<[f64; 2]>,
    /// Smoothed estimate per sample (interpolated between steps).
    pub smoothed_m: Vec<[f64; 2]>,
    /// Weighted circular mean of the final heading offsets, rad.
    pub offset_rad: f64,
    /// Number of resamplings.
    pub resamples: usize,
}

struct Particles {
    x: Vec<f64>,
    y: Vec<f64>,
    off: Vec<f64>,
    scale: Vec<f64>,
    bias: Vec<Vec<f64>>,
    logw: Vec<f64>,
}

fn normal(rng: &mut rand_pcg::Pcg64Mcg) -> f64 {
    StandardNormal.sample(rng)
}

fn draw_offset(prior: OffsetPrior, rng: &mut rand_pcg::Pcg64Mcg) -> f64 {
    match prior {
        OffsetPrior::Uniform => rng.random::<f64>() * std::f64::consts::TAU,
        OffsetPrior::Normal { mean_rad, sd_rad } => mean_rad + sd_rad * normal(rng),
    }
}

/// Normalised weights from log-weights; also the effective sample size.
fn normalise(logw: &[f64], w: &mut Vec<f64>) -> f64 {
    let mx = logw.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    w.clear();
    w.extend(logw.iter().map(|l| (l - mx).exp()));
    let s: f64 = w.iter().sum();
    let s = if s > 0.0 && s.is_finite() { s } else { 1.0 };
    let mut s2 = 0.0;
    for v in w.iter_mut() {
        *v /= s;
        s2 += *v * *v;
    }
    if s2 > 0.0 { 1.0 / s2 } else { 0.0 }
}

fn weighted_mean(x: &[f64], y: &[f64], w: &[f64]) -> ([f64; 2], f64) {
    let (mut mx, mut my) = (0.0, 0.0);
    for i in 0..w.len() {
        mx += w[i] * x[i];
        my += w[i] * y[i];
    }
    let mut v = 0.0;
    for i in 0..w.len() {
        v += w[i] * ((x[i] - mx).powi(2) + (y[i] - my).powi(2));
    }
    ([mx, my], v.max(0.0).sqrt())
}

/// Systematic resampling: the ancestor index of each new particle.
fn systematic(w: &[f64], rng: &mut rand_pcg::Pcg64Mcg) -> Vec<u32> {
    let n = w.len();
    let step = 1.0 / n as f64;
    let mut u = rng.random::<f64>() * step;
    let mut out = Vec::with_capacity(n);
    let mut c = w[0];
    let mut j = 0usize;
    for _ in 0..n {
        while u > c && j + 1 < n {
            j += 1;
            c += w[j];
        }
        out.push(j as u32);
        u += step;
    }
    out
}

/// Runs the filter over one trace.
///
/// `features[i]` are the map channels of sample `i` (e.g. [`crate::magmap::map_features`]);
/// `steps` come from [`crate::pdr::detect_steps`] on the same trace; `windows` are optional
/// window predictions. Errors on bad config, empty walkable area, or lengths that disagree.
pub fn run(
    cfg: &ParticleConfig,
    map: &MagMap,
    walkable: &WalkableGrid,
    steps: &[Step],
    features: &[Vec<f64>],
    windows: Option<&[WindowFix]>,
) -> Result<FilterOutput> {
    let ch = map.channels;
    cfg.check(ch)?;
    let n_samples = features.len();
    if features.iter().any(|f| f.len() != ch) {
        return Err(Error::data("", format!("features must have {ch} channels")));
    }
    if let Some(s) = steps
        .iter()
        .find(|s| s.index >= n_samples || s.start_index > s.index)
    {
        return Err(Error::data(
            "",
            format!(
                "step at sample {} is outside the {n_samples} feature samples",
                s.index
            ),
        ));
    }
    let n = cfg.n_particles;
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(cfg.seed);
    let mut p = Particles {
        x: Vec::with_capacity(n),
        y: Vec::with_capacity(n),
        off: Vec::with_capacity(n),
        scale: Vec::with_capacity(n),
        bias: vec![Vec::with_capacity(n); ch],
        logw: vec![0.0; n],
    };
    for _ in 0..n {
        let q = match cfg.start {
            Some([x, y, sd]) => [x + sd * normal(&mut rng), y + sd * normal(&mut rng)],
            None => walkable
                .sample(&mut rng)
                .ok_or_else(|| Error::data("", "particle filter: the walkable area is empty"))?,
        };
        p.x.push(q[0]);
        p.y.push(q[1]);
        p.off.push(draw_offset(cfg.offset_prior, &mut rng));
        p.scale
            .push(cfg.length_scale * (1.0 + cfg.scale_sd * normal(&mut rng)).max(0.3));
        for c in 0..ch {
            p.bias[c].push(cfg.bias_sd[c] * normal(&mut rng));
        }
    }
    let mut w = Vec::with_capacity(n);
    normalise(&p.logw, &mut w);
    let (init_mean, _) = weighted_mean(&p.x, &p.y, &w);

    let k_steps = steps.len();
    let mut hist_x: Vec<Vec<f32>> = Vec::with_capacity(k_steps);
    let mut hist_y: Vec<Vec<f32>> = Vec::with_capacity(k_steps);
    let mut hist_anc: Vec<Option<Vec<u32>>> = Vec::with_capacity(k_steps);
    let mut out = FilterOutput {
        step_t_s: Vec::with_capacity(k_steps),
        step_online_m: Vec::with_capacity(k_steps),
        step_spread_m: Vec::with_capacity(k_steps),
        step_smoothed_m: Vec::new(),
        online_m: Vec::new(),
        smoothed_m: Vec::new(),
        offset_rad: 0.0,
        resamples: 0,
    };
    let windows = windows.unwrap_or(&[]);
    let mut win_cursor = 0usize;
    let mut prev_t = f64::NEG_INFINITY;
    let mut obs = vec![0.0; ch];
    let mut ess = n as f64;
    for st in steps {
        // Resample from the previous weights if degenerate.
        let anc = if ess < cfg.ess_fraction * n as f64 {
            out.resamples += 1;
            let a = systematic(&w, &mut rng);
            let re = |v: &Vec<f64>| a.iter().map(|&i| v[i as usize]).collect::<Vec<f64>>();
            p.x = re(&p.x);
            p.y = re(&p.y);
            p.off = re(&p.off);
            p.scale = re(&p.scale);
            for c in 0..ch {
                p.bias[c] = re(&p.bias[c]);
            }
            p.logw.iter_mut().for_each(|l| *l = 0.0);
            let k_new = (cfg.reinit_fraction * n as f64).round() as usize;
            for _ in 0..k_new {
                let i = rng.random_range(0..n);
                if let Some(q) = walkable.sample(&mut rng) {
                    p.x[i] = q[0];
                    p.y[i] = q[1];
                    p.off[i] = draw_offset(cfg.offset_prior, &mut rng);
                }
            }
            Some(a)
        } else {
            None
        };
        // Observation: channel means over the step's samples.
        let seg = &features[st.start_index..=st.index];
        for (c, o) in obs.iter_mut().enumerate() {
            *o = seg.iter().map(|f| f[c]).sum::<f64>() / seg.len() as f64;
        }
        let fixes_from = win_cursor;
        while win_cursor < windows.len() && windows[win_cursor].0 <= st.t_s {
            win_cursor += 1;
        }
        let fixes: Vec<&WindowFix> = windows[fixes_from..win_cursor]
            .iter()
            .filter(|f| f.0 > prev_t)
            .collect();
        prev_t = st.t_s;
        let rz2 = cfg.robust_z * cfg.robust_z;
        let lp = cfg.likelihood_power;
        let log_pen = cfg.offmap_penalty.ln();
        for i in 0..n {
            let len = p.scale[i] * st.length_m * (1.0 + cfg.length_noise * normal(&mut rng));
            let h = st.heading_rad + p.off[i] + cfg.heading_noise_rad * normal(&mut rng);
            let (x0, y0) = (p.x[i], p.y[i]);
            let (x1, y1) = (x0 + len * h.cos(), y0 + len * h.sin());
            p.x[i] = x1;
            p.y[i] = y1;
            p.off[i] += cfg.offset_walk_rad * normal(&mut rng);
            p.scale[i] *= 1.0 + 0.01 * cfg.scale_sd * normal(&mut rng);
            let mut ll = 0.0;
            if !walkable.segment_walkable([x0, y0], [x1, y1]) {
                ll += log_pen;
            }
            let (mx, my) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
            for (c, o) in obs.iter().enumerate() {
                let (m, v) = map.predict(mx, my, c);
                let var = v + cfg.noise[c] * cfg.noise[c];
                let r = o - p.bias[c][i] - m;
                ll += lp * (-0.5 * (r * r / var).min(rz2) - 0.5 * var.ln());
            }
            for f in &fixes {
                let s = f.2.max(cfg.window_sigma_min_m);
                let d2 = ((x1 - f.1[0]).powi(2) + (y1 - f.1[1]).powi(2)) / (s * s);
                ll += -0.5 * d2.min(rz2 * 2.0);
            }
            p.logw[i] += ll;
        }
        ess = normalise(&p.logw, &mut w);
        let (m, spread) = weighted_mean(&p.x, &p.y, &w);
        out.step_t_s.push(st.t_s);
        out.step_online_m.push(m);
        out.step_spread_m.push(spread);
        hist_x.push(p.x.iter().map(|&v| v as f32).collect());
        hist_y.push(p.y.iter().map(|&v| v as f32).collect());
        hist_anc.push(anc);
    }
    // Genealogy smoother: final weights carried back along the ancestry.
    let mut cur: Vec<u32> = (0..n as u32).collect();
    let mut smoothed = vec![[0.0; 2]; k_steps];
    for k in (0..k_steps).rev() {
        let (mut sx, mut sy) = (0.0, 0.0);
        for (i, &c) in cur.iter().enumerate() {
            sx += w[i] * f64::from(hist_x[k][c as usize]);
            sy += w[i] * f64::from(hist_y[k][c as usize]);
        }
        smoothed[k] = [sx, sy];
        if let Some(a) = &hist_anc[k] {
            for c in cur.iter_mut() {
                *c = a[*c as usize];
            }
        }
    }
    out.step_smoothed_m = smoothed;
    let (cs, sn) = p.off.iter().zip(&w).fold((0.0, 0.0), |(a, b), (o, wi)| {
        (a + wi * o.cos(), b + wi * o.sin())
    });
    out.offset_rad = sn.atan2(cs);
    // Per-sample outputs.
    out.online_m = vec![init_mean; n_samples];
    out.smoothed_m = vec![init_mean; n_samples];
    if let (Some(first), Some(last)) = (steps.first(), steps.last()) {
        let mut k = 0usize;
        for i in 0..n_samples {
            while k + 1 < k_steps && steps[k + 1].index <= i {
                k += 1;
            }
            if i >= first.index {
                out.online_m[i] = out.step_online_m[k];
            }
            out.smoothed_m[i] = if i <= first.index {
                out.step_smoothed_m[0]
            } else if i >= last.index {
                out.step_smoothed_m[k_steps - 1]
            } else {
                let (a, b) = (steps[k].index, steps[k + 1].index);
                let u = (i - a) as f64 / (b - a).max(1) as f64;
                let (pa, pb) = (out.step_smoothed_m[k], out.step_smoothed_m[k + 1]);
                [pa[0] + u * (pb[0] - pa[0]), pa[1] + u * (pb[1] - pa[1])]
            };
        }
    }
    Ok(out)
}

/// Errors of one estimated trajectory.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Default)]
pub struct TrajectoryMetrics {
    /// Samples scored.
    pub samples: usize,
    /// Mean error over all samples, m.
    pub mean_m: f64,
    /// Time to first fix: the first sample time t such that the error stays below
    /// `fix_radius_m` at every sample in [t, t + hold_s], a window that must end inside the
    /// trace; `None` when that never happens.
    pub ttff_s: Option<f64>,
    /// Samples from the first fix on.
    pub after_fix_samples: usize,
    /// Mean error over those samples (later divergences included), m.
    pub after_fix_mean_m: Option<f64>,
    /// Samples whose true position is "covered" (e.g. within 3 m of a training position).
    pub covered_samples: usize,
    /// Mean error over the covered samples, m.
    pub covered_mean_m: Option<f64>,
}

/// Scores `pred` against `truth` at times `t_s`; `covered[i]` flags samples for the covered
/// subset. See [`TrajectoryMetrics`] for the definitions. Errors on mismatched lengths.
pub fn trajectory_metrics(
    t_s: &[f64],
    pred: &[[f64; 2]],
    truth: &[[f64; 2]],
    covered: Option<&[bool]>,
    fix_radius_m: f64,
    hold_s: f64,
) -> Result<TrajectoryMetrics> {
    let n = t_s.len();
    if pred.len() != n || truth.len() != n || covered.is_some_and(|c| c.len() != n) {
        return Err(Error::data(
            "",
            format!(
                "trajectory metrics: {n} times, {} predictions, {} truths",
                pred.len(),
                truth.len()
            ),
        ));
    }
    let err: Vec<f64> = pred
        .iter()
        .zip(truth)
        .map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1]))
        .collect();
    let mut m = TrajectoryMetrics {
        samples: n,
        ..Default::default()
    };
    if n == 0 {
        return Ok(m);
    }
    m.mean_m = err.iter().sum::<f64>() / n as f64;
    // next_bad[i]: first index >= i whose error is >= the radius (n if none).
    let mut next_bad = vec![n; n + 1];
    for i in (0..n).rev() {
        next_bad[i] = if err[i] >= fix_radius_m {
            i
        } else {
            next_bad[i + 1]
        };
    }
    let t_end = t_s[n - 1];
    let mut j = 0usize;
    for i in 0..n {
        if t_s[i] + hold_s > t_end + 1e-9 {
            break;
        }
        while j < n && t_s[j] <= t_s[i] + hold_s + 1e-9 {
            j += 1;
        }
        // Samples i..j are the window.
        if next_bad[i] >= j {
            m.ttff_s = Some(t_s[i]);
            m.after_fix_samples = n - i;
            m.after_fix_mean_m = Some(err[i..].iter().sum::<f64>() / (n - i) as f64);
            break;
        }
    }
    if let Some(c) = covered {
        let (s, k) = err
            .iter()
            .zip(c)
            .filter(|(_, c)| **c)
            .fold((0.0, 0usize), |(s, k), (e, _)| (s + e, k + 1));
        m.covered_samples = k;
        m.covered_mean_m = (k > 0).then(|| s / k as f64);
    }
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::magmap::MagMapConfig;

    /// A synthetic field with structure at a few metres.
    fn field(x: f64, y: f64) -> [f64; 2] {
        [
            45.0 + 6.0 * (x / 3.0).sin() * (y / 4.0).cos() + 3.0 * (0.7 * x + 0.4 * y).cos(),
            -40.0 + 5.0 * (y / 3.5).sin() + 4.0 * (x / 5.0 + 1.0).cos() * (y / 2.5).sin(),
        ]
    }

    /// A grid of corridors, 40 x 30 m, as a dense set of positions.
    fn corridors() -> Vec<[f64; 2]> {
        let mut v = Vec::new();
        for k in 0..=4 {
            for i in 0..=400 {
                v.push([i as f64 * 0.1, k as f64 * 7.5]);
            }
        }
        for k in 0..=4 {
            for i in 0..=300 {
                v.push([k as f64 * 10.0, i as f64 * 0.1]);
            }
        }
        v
    }

    /// A walk along corridors: east on y = 7.5, north on x = 30, west on y = 22.5, south on
    /// x = 10 ... with 0.7 m steps at 2 Hz, samples at 50 Hz.
    fn walk() -> (Vec<Step>, Vec<[f64; 2]>, Vec<f64>) {
        let corners = [
            [2.0, 7.5],
            [30.0, 7.5],
            [30.0, 22.5],
            [10.0, 22.5],
            [10.0, 0.0],
            [38.0, 0.0],
        ];
        let mut pos = vec![corners[0]];
        let mut steps = Vec::new();
        let mut heading = Vec::new();
        let per_step = 25; // samples per step
        let mut idx = 0;
        for c in corners.windows(2) {
            let (dx, dy): (f64, f64) = (c[1][0] - c[0][0], c[1][1] - c[0][1]);
            let d = dx.hypot(dy);
            let h = dy.atan2(dx);
            let k = (d / 0.7).round() as usize;
            for s in 0..k {
                let start = idx;
                for j in 1..=per_step {
                    let u = (s as f64 + j as f64 / per_step as f64) / k as f64;
                    pos.push([c[0][0] + u * dx, c[0][1] + u * dy]);
                    heading.push(h);
                }
                idx += per_step;
                steps.push(Step {
                    index: idx,
                    t_s: idx as f64 / 50.0,
                    start_index: start,
                    length_m: d / k as f64,
                    // The PDR frame is rotated by 1 rad from the map frame.
                    heading_rad: h - 1.0,
                    dheading_rad: 0.0,
                });
            }
        }
        heading.insert(0, heading[0]);
        (steps, pos, heading)
    }

    #[test]
    fn filter_converges_on_a_synthetic_map_with_unknown_start_and_heading() {
        let train = corridors();
        let vals: Vec<Vec<f64>> = train.iter().map(|p| field(p[0], p[1]).to_vec()).collect();
        let map = MagMap::build(&MagMapConfig::default(), &train, &vals, 2).unwrap();
        let grid = WalkableGrid::from_positions(&train, 0.5, 1.5).unwrap();
        let (steps, pos, _) = walk();
        let feats: Vec<Vec<f64>> = pos
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let f = field(p[0], p[1]);
                let e = 0.5 * ((i as f64) * 1.3).sin();
                vec![f[0] + e, f[1] - e]
            })
            .collect();
        let cfg = ParticleConfig {
            n_particles: 5000,
            seed: 3,
            ..ParticleConfig::default()
        };
        let out = run(&cfg, &map, &grid, &steps, &feats, None).unwrap();
        let t: Vec<f64> = (0..pos.len()).map(|i| i as f64 / 50.0).collect();
        let online = trajectory_metrics(&t, &out.online_m, &pos, None, 5.0, 5.0).unwrap();
        let smooth = trajectory_metrics(&t, &out.smoothed_m, &pos, None, 5.0, 5.0).unwrap();
        let ttff = online.ttff_s.expect("the filter converges");
        assert!(ttff < 0.6 * t[t.len() - 1], "ttff {ttff}");
        assert!(online.after_fix_mean_m.unwrap() < 2.0, "{online:?}");
        assert!(smooth.mean_m < online.mean_m, "{smooth:?} vs {online:?}");
        assert!(smooth.mean_m < 3.0, "{smooth:?}");
        assert!(
            (crate::pdr::wrap_pi(out.offset_rad - 1.0)).abs() < 0.1,
            "{}",
            out.offset_rad
        );
        // Deterministic by seed.
        let again = run(&cfg, &map, &grid, &steps, &feats, None).unwrap();
        assert_eq!(again.online_m, out.online_m);
    }

    #[test]
    fn window_fixes_pull_the_filter_to_the_truth_on_a_flat_map() {
        let train = corridors();
        let vals: Vec<Vec<f64>> = train.iter().map(|_| vec![45.0, -40.0]).collect();
        let map = MagMap::build(&MagMapConfig::default(), &train, &vals, 2).unwrap();
        let grid = WalkableGrid::from_positions(&train, 0.5, 1.5).unwrap();
        let (steps, pos, _) = walk();
        let feats = vec![vec![45.0, -40.0]; pos.len()];
        let fixes: Vec<WindowFix> = (0..pos.len())
            .step_by(100)
            .map(|i| (i as f64 / 50.0, pos[i], 3.0))
            .collect();
        let cfg = ParticleConfig {
            n_particles: 3000,
            ..ParticleConfig::default()
        };
        let t: Vec<f64> = (0..pos.len()).map(|i| i as f64 / 50.0).collect();
        let with = run(&cfg, &map, &grid, &steps, &feats, Some(&fixes)).unwrap();
        let without = run(&cfg, &map, &grid, &steps, &feats, None).unwrap();
        let a = trajectory_metrics(&t, &with.online_m, &pos, None, 5.0, 5.0).unwrap();
        let b = trajectory_metrics(&t, &without.online_m, &pos, None, 5.0, 5.0).unwrap();
        assert!(a.mean_m < 3.0 && a.mean_m < 0.5 * b.mean_m, "{a:?} {b:?}");
    }

    #[test]
    fn known_start_tracks_dead_reckoning_on_a_flat_map() {
        let train = corridors();
        let vals: Vec<Vec<f64>> = train.iter().map(|_| vec![45.0, -40.0]).collect();
        let map = MagMap::build(&MagMapConfig::default(), &train, &vals, 2).unwrap();
        let grid = WalkableGrid::from_positions(&train, 0.5, 1.5).unwrap();
        let (steps, pos, _) = walk();
        let feats = vec![vec![45.0, -40.0]; pos.len()];
        let cfg = ParticleConfig {
            n_particles: 2000,
            start: Some([pos[0][0], pos[0][1], 0.5]),
            offset_prior: OffsetPrior::Normal {
                mean_rad: 1.0,
                sd_rad: 0.05,
            },
            ..ParticleConfig::default()
        };
        let out = run(&cfg, &map, &grid, &steps, &feats, None).unwrap();
        let t: Vec<f64> = (0..pos.len()).map(|i| i as f64 / 50.0).collect();
        let m = trajectory_metrics(&t, &out.online_m, &pos, None, 5.0, 5.0).unwrap();
        assert!(m.mean_m < 2.0 && m.ttff_s == Some(0.0), "{m:?}");
    }

    #[test]
    fn first_fix_needs_the_error_to_stay_small_for_the_hold_time() {
        let t: Vec<f64> = (0..100).map(|i| i as f64 * 0.1).collect();
        let truth = vec![[0.0, 0.0]; 100];
        // Error 10 m, then 1 m from 2 s, a 6 m blip at 3 s, 1 m from 3.1 s on.
        let pred: Vec<[f64; 2]> = (0..100)
            .map(|i| match i {
                0..20 => [10.0, 0.0],
                30 => [6.0, 0.0],
                _ => [1.0, 0.0],
            })
            .collect();
        let covered: Vec<bool> = (0..100).map(|i| i >= 50).collect();
        let m = trajectory_metrics(&t, &pred, &truth, Some(&covered), 5.0, 5.0).unwrap();
        assert_eq!(m.ttff_s, Some(3.1));
        assert_eq!(m.after_fix_samples, 69);
        assert!((m.after_fix_mean_m.unwrap() - 1.0).abs() < 1e-12);
        assert!((m.covered_mean_m.unwrap() - 1.0).abs() < 1e-12);
        let m = trajectory_metrics(&t, &pred, &truth, None, 5.0, 20.0).unwrap();
        assert_eq!(m.ttff_s, None);
    }

    #[test]
    fn bad_channel_count_names_the_key() {
        let cfg = ParticleConfig {
            noise: vec![1.0],
            ..ParticleConfig::default()
        };
        assert!(
            cfg.check(2)
                .unwrap_err()
                .to_string()
                .contains("particle.noise")
        );
    }
}
