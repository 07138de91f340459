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
//!
//! **Evaluation**: [`evaluate_traces`] learns a [`Floor`] (map, walkable grid, PDR
//! calibration) from training traces and localises and scores every test trace.
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use nalgebra::Vector3;

use crate::error::{Error, Result};
use crate::floorplan::WalkableGrid;
use crate::gravity::{GravityConfig, estimate_up};
use crate::magmap::{MagMap, MagMapConfig, map_features};
use crate::metrics::mean_position_guess;
use crate::pdr::{
    HeadingCalibration, PdrConfig, Step, calibrate, detect_steps, trace_offset, wrap_pi,
};
use crate::trace::Trace;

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
    /// Keep the particle positions after every `k`-th step (steps 0, k, 2k, ...) in
    /// [`FilterOutput::snapshots`], e.g. to draw the cloud; `None` keeps none.
    pub snapshot_every: Option<usize>,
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
    /// Particle positions (time of the step s, positions) after the steps chosen by
    /// [`ParticleConfig::snapshot_every`]; empty without it.
    pub snapshots: Vec<(f64, Vec<[f64; 2]>)>,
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
        snapshots: Vec::new(),
    };
    let windows = windows.unwrap_or(&[]);
    let mut win_cursor = 0usize;
    let mut prev_t = f64::NEG_INFINITY;
    let mut obs = vec![0.0; ch];
    let mut ess = n as f64;
    for (k, st) in steps.iter().enumerate() {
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
        if cfg.snapshot_every.is_some_and(|e| k % e == 0) {
            let cloud = p.x.iter().zip(&p.y).map(|(&x, &y)| [x, y]).collect();
            out.snapshots.push((st.t_s, cloud));
        }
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
        .map(|(p, q)| crate::geometry::distance(*p, *q))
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

/// Settings of a trajectory-level evaluation ([`evaluate_traces`]): how the floor is learned
/// from training traces and how test traces are localised and scored.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct EvalConfig {
    /// Filter settings. `length_scale` and (with `learned_offset`) `offset_prior` are
    /// replaced by the PDR calibration; trace `k` of the test list runs with seed `seed + k`.
    pub particle: ParticleConfig,
    /// Step detection.
    pub pdr: PdrConfig,
    /// Magnetic map.
    pub map: MagMapConfig,
    /// Up-direction estimate of the map features.
    pub gravity: GravityConfig,
    /// Cell of the walkable grid, m.
    pub walkable_cell_m: f64,
    /// Dilation of the training positions into the walkable grid, m.
    pub walkable_radius_m: f64,
    /// A test sample is "covered" within this distance of a training position, m.
    pub cover_radius_m: f64,
    /// Error radius of a fix, m ([`TrajectoryMetrics::ttff_s`]).
    pub fix_radius_m: f64,
    /// How long the error must stay within the radius for a fix, s.
    pub hold_s: f64,
    /// Heading-offset prior from the calibration (`true`) or uniform (`false`).
    pub learned_offset: bool,
    /// Smallest standard deviation of the learned offset prior, rad.
    pub min_offset_sd_rad: f64,
    /// Tracking instead of global localisation: start at the true first position with this
    /// standard deviation, m.
    pub start_from_truth_sd_m: Option<f64>,
    /// The first this many test traces keep particle snapshots.
    pub snapshot_traces: usize,
    /// Snapshots per such trace (evenly spaced over its steps, the first step included).
    pub snapshots_per_trace: usize,
}

impl Default for EvalConfig {
    fn default() -> Self {
        EvalConfig {
            particle: ParticleConfig::default(),
            pdr: PdrConfig::default(),
            map: MagMapConfig::default(),
            gravity: GravityConfig::default(),
            walkable_cell_m: 0.5,
            walkable_radius_m: 3.0,
            cover_radius_m: 3.0,
            fix_radius_m: 5.0,
            hold_s: 5.0,
            learned_offset: true,
            min_offset_sd_rad: 0.1,
            start_from_truth_sd_m: None,
            snapshot_traces: 0,
            snapshots_per_trace: 4,
        }
    }
}

/// Up-vectors and map channels (`[Mn, Mg]`, [`map_features`]) of one trace.
#[derive(Clone, Debug, PartialEq)]
pub struct TraceFeatures {
    /// Unit up-vector of every sample (sensor frame).
    pub up: Vec<Vector3<f64>>,
    /// Map channels of every sample.
    pub feats: Vec<Vec<f64>>,
}

impl TraceFeatures {
    /// Estimates gravity and computes the map channels of `trace`.
    pub fn compute(gravity: &GravityConfig, trace: &Trace) -> Result<TraceFeatures> {
        let up = estimate_up(gravity, trace)?;
        let feats = map_features(trace, &up)?
            .into_iter()
            .map(|f| f.to_vec())
            .collect();
        Ok(TraceFeatures { up, feats })
    }
}

/// What the training traces give the filter: map, walkable area, coverage and PDR calibration.
#[derive(Clone, Debug)]
pub struct Floor {
    /// Magnetic map of the training features.
    pub map: MagMap,
    /// Training positions dilated by [`EvalConfig::walkable_radius_m`].
    pub walkable: WalkableGrid,
    /// Training positions dilated by [`EvalConfig::cover_radius_m`] (0.25 m cells).
    pub cover: WalkableGrid,
    /// Heading offset and step-length scale learned on the training traces.
    pub calibration: HeadingCalibration,
    /// All training positions.
    pub train_pos: Vec<[f64; 2]>,
}

impl Floor {
    /// Learns the floor from `traces[i]` for `i` in `train`, `features[i]` being their
    /// [`TraceFeatures`]. Errors on an empty or out-of-range training list and on what the
    /// map, grid and calibration reject.
    pub fn build(
        cfg: &EvalConfig,
        traces: &[Trace],
        features: &[TraceFeatures],
        train: &[usize],
    ) -> Result<Floor> {
        check_indices(traces, features, train, "training")?;
        let tr: Vec<&Trace> = train.iter().map(|&i| &traces[i]).collect();
        let calibration = calibrate(&cfg.pdr, &tr)?;
        let mut pos = Vec::new();
        let mut vals = Vec::new();
        for &i in train {
            pos.extend_from_slice(&traces[i].pos_m);
            vals.extend(features[i].feats.iter().cloned());
        }
        let map = MagMap::build(&cfg.map, &pos, &vals, 2)?;
        let walkable =
            WalkableGrid::from_positions(&pos, cfg.walkable_cell_m, cfg.walkable_radius_m)?;
        let cover = WalkableGrid::from_positions(&pos, 0.25, cfg.cover_radius_m)?;
        Ok(Floor {
            map,
            walkable,
            cover,
            calibration,
            train_pos: pos,
        })
    }

    /// The filter settings of test trace number `k` (seed, calibration, start).
    pub fn particle_config(&self, cfg: &EvalConfig, k: usize, trace: &Trace) -> ParticleConfig {
        let cal = &self.calibration;
        let mut p = ParticleConfig {
            seed: cfg.particle.seed.wrapping_add(k as u64),
            length_scale: cal.length_scale,
            ..cfg.particle.clone()
        };
        if cfg.learned_offset {
            p.offset_prior = OffsetPrior::Normal {
                mean_rad: cal.offset_rad,
                sd_rad: cal.spread_rad.max(cfg.min_offset_sd_rad),
            };
        }
        if let (Some(sd), Some(p0)) = (cfg.start_from_truth_sd_m, trace.pos_m.first()) {
            p.start = Some([p0[0], p0[1], sd]);
        }
        p
    }

    /// Localises `traces[i]` for `i` in `test` from an unknown start and scores the online
    /// and smoothed estimates; `progress` is called after each trace.
    ///
    /// `fixes[k]`, when given, are window predictions on `traces[test[k]]` (e.g. a CNN's,
    /// with its uncertainty) that weight the particles beside the map.
    pub fn localise(
        &self,
        cfg: &EvalConfig,
        traces: &[Trace],
        features: &[TraceFeatures],
        test: &[usize],
        fixes: Option<&[Vec<WindowFix>]>,
        mut progress: impl FnMut(&Localisation),
    ) -> Result<Evaluation> {
        check_indices(traces, features, test, "test")?;
        if let Some(f) = fixes
            && f.len() != test.len()
        {
            return Err(Error::data(
                "",
                format!(
                    "{} window-fix lists for {} test traces",
                    f.len(),
                    test.len()
                ),
            ));
        }
        let mut out = Vec::with_capacity(test.len());
        for (k, &i) in test.iter().enumerate() {
            let t = &traces[i];
            let steps = detect_steps(&cfg.pdr, t)?;
            let mut pc = self.particle_config(cfg, k, t);
            if k < cfg.snapshot_traces {
                let per = cfg.snapshots_per_trace.max(1);
                pc.snapshot_every = Some(steps.len().div_ceil(per).max(1));
            }
            let output = run(
                &pc,
                &self.map,
                &self.walkable,
                &steps,
                &features[i].feats,
                fixes.map(|f| f[k].as_slice()),
            )?;
            let covered: Vec<bool> = t
                .pos_m
                .iter()
                .map(|p| self.cover.is_walkable(p[0], p[1]))
                .collect();
            let score = |pred: &[[f64; 2]]| {
                trajectory_metrics(
                    &t.t_s,
                    pred,
                    &t.pos_m,
                    Some(&covered),
                    cfg.fix_radius_m,
                    cfg.hold_s,
                )
            };
            let online = score(&output.online_m)?;
            let smoothed = score(&output.smoothed_m)?;
            let offset_error_rad =
                trace_offset(&steps, t).map(|(o, _, _, _)| wrap_pi(output.offset_rad - o).abs());
            let loc = Localisation {
                trace: i,
                output,
                covered,
                online,
                smoothed,
                offset_error_rad,
            };
            progress(&loc);
            out.push(loc);
        }
        let truth: Vec<[f64; 2]> = test
            .iter()
            .flat_map(|&i| traces[i].pos_m.iter().copied())
            .collect();
        let guess_mae_m = mean_position_guess(&self.train_pos, &truth)?.mae_m;
        let summary = EvalSummary::pool(guess_mae_m, &out);
        Ok(Evaluation {
            traces: out,
            summary,
        })
    }
}

fn check_indices(
    traces: &[Trace],
    features: &[TraceFeatures],
    idx: &[usize],
    what: &str,
) -> Result<()> {
    if features.len() != traces.len() {
        return Err(Error::data(
            "",
            format!(
                "{} feature sets for {} traces",
                features.len(),
                traces.len()
            ),
        ));
    }
    if idx.is_empty() {
        return Err(Error::data("", format!("no {what} traces")));
    }
    if let Some(i) = idx.iter().find(|&&i| i >= traces.len()) {
        return Err(Error::data(
            "",
            format!("{what} trace {i} out of {} traces", traces.len()),
        ));
    }
    Ok(())
}

/// One localised test trace.
#[derive(Clone, Debug)]
pub struct Localisation {
    /// Index of the trace in the data.
    pub trace: usize,
    /// The filter's estimates (and snapshots, if asked for).
    pub output: FilterOutput,
    /// Which samples are covered by training positions.
    pub covered: Vec<bool>,
    /// Scores of the online estimate.
    pub online: TrajectoryMetrics,
    /// Scores of the smoothed estimate.
    pub smoothed: TrajectoryMetrics,
    /// |estimated − true| heading offset, rad (`None` without usable steps).
    pub offset_error_rad: Option<f64>,
}

/// Metrics pooled over the samples of all test traces.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct EvalSummary {
    /// Mean error of the mean-training-position guess, m.
    pub mean_guess_mae_m: f64,
    /// Online estimate, all samples, m.
    pub pf_online_mae_m: f64,
    /// Online estimate from the first fix on (converged traces only), m.
    pub pf_online_after_fix_mae_m: Option<f64>,
    /// Online estimate, covered samples, m.
    pub pf_online_covered_mae_m: Option<f64>,
    /// Smoothed estimate, all samples, m.
    pub pf_smoothed_mae_m: f64,
    /// Smoothed estimate, covered samples, m.
    pub pf_smoothed_covered_mae_m: Option<f64>,
    /// Median time to first fix of the converged traces, s.
    pub ttff_median_s: Option<f64>,
    /// Test traces with a fix.
    pub converged_traces: usize,
    /// Test traces.
    pub test_traces: usize,
    /// Fraction of test samples covered by training positions.
    pub covered_fraction: f64,
    /// Median heading-offset error, degrees.
    pub offset_error_median_deg: Option<f64>,
}

impl EvalSummary {
    /// Pools per-trace metrics (sample-weighted means).
    pub fn pool(mean_guess_mae_m: f64, locs: &[Localisation]) -> EvalSummary {
        let pooled = |f: &dyn Fn(&TrajectoryMetrics) -> Option<(f64, usize)>, on: bool| {
            let (s, n) = locs
                .iter()
                .filter_map(|l| f(if on { &l.online } else { &l.smoothed }))
                .fold((0.0, 0usize), |(s, n), (m, k)| (s + m * k as f64, n + k));
            (n > 0).then(|| s / n as f64)
        };
        let all = |m: &TrajectoryMetrics| Some((m.mean_m, m.samples));
        let fix = |m: &TrajectoryMetrics| m.after_fix_mean_m.map(|a| (a, m.after_fix_samples));
        let cov = |m: &TrajectoryMetrics| m.covered_mean_m.map(|c| (c, m.covered_samples));
        let median = |v: Vec<f64>| Some(crate::stats::median(&v)).filter(|m| !m.is_nan());
        let samples: usize = locs.iter().map(|l| l.online.samples).sum();
        let covered: usize = locs.iter().map(|l| l.online.covered_samples).sum();
        EvalSummary {
            mean_guess_mae_m,
            pf_online_mae_m: pooled(&all, true).unwrap_or(f64::NAN),
            pf_online_after_fix_mae_m: pooled(&fix, true),
            pf_online_covered_mae_m: pooled(&cov, true),
            pf_smoothed_mae_m: pooled(&all, false).unwrap_or(f64::NAN),
            pf_smoothed_covered_mae_m: pooled(&cov, false),
            ttff_median_s: median(locs.iter().filter_map(|l| l.online.ttff_s).collect()),
            converged_traces: locs.iter().filter(|l| l.online.ttff_s.is_some()).count(),
            test_traces: locs.len(),
            covered_fraction: covered as f64 / samples.max(1) as f64,
            offset_error_median_deg: median(
                locs.iter()
                    .filter_map(|l| l.offset_error_rad.map(f64::to_degrees))
                    .collect(),
            ),
        }
    }
}

/// The test traces localised, with pooled metrics.
#[derive(Clone, Debug)]
pub struct Evaluation {
    /// Per test trace, in the order of the test list.
    pub traces: Vec<Localisation>,
    /// Pooled metrics.
    pub summary: EvalSummary,
}

/// Learns the floor from the `train` traces and localises every `test` trace from an
/// unknown start: map features, [`Floor::build`], [`Floor::localise`].
pub fn evaluate_traces(
    cfg: &EvalConfig,
    traces: &[Trace],
    train: &[usize],
    test: &[usize],
    fixes: Option<&[Vec<WindowFix>]>,
    progress: impl FnMut(&Localisation),
) -> Result<(Floor, Evaluation)> {
    let features = traces
        .iter()
        .map(|t| TraceFeatures::compute(&cfg.gravity, t))
        .collect::<Result<Vec<_>>>()?;
    let floor = Floor::build(cfg, traces, &features, train)?;
    let ev = floor.localise(cfg, traces, &features, test, fixes, progress)?;
    Ok((floor, ev))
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
        assert!(out.snapshots.is_empty());
    }

    #[test]
    fn snapshots_keep_the_cloud_every_k_steps_without_changing_the_estimates() {
        let train = corridors();
        let vals: Vec<Vec<f64>> = train.iter().map(|p| field(p[0], p[1]).to_vec()).collect();
        let map = MagMap::build(&MagMapConfig::default(), &train, &vals, 2).unwrap();
        let grid = WalkableGrid::from_positions(&train, 0.5, 1.5).unwrap();
        let (steps, pos, _) = walk();
        let feats: Vec<Vec<f64>> = pos.iter().map(|p| field(p[0], p[1]).to_vec()).collect();
        let cfg = ParticleConfig {
            n_particles: 500,
            ..ParticleConfig::default()
        };
        let plain = run(&cfg, &map, &grid, &steps, &feats, None).unwrap();
        let every = ParticleConfig {
            snapshot_every: Some(40),
            ..cfg.clone()
        };
        let out = run(&every, &map, &grid, &steps, &feats, None).unwrap();
        assert_eq!(out.online_m, plain.online_m);
        assert_eq!(out.snapshots.len(), steps.len().div_ceil(40));
        assert_eq!(out.snapshots[1].0, steps[40].t_s);
        assert!(out.snapshots.iter().all(|(_, c)| c.len() == 500));
        // The first cloud is spread over the floor, the last one is tight.
        let spread = |c: &[[f64; 2]]| {
            let n = c.len() as f64;
            let (mx, my) = (
                c.iter().map(|p| p[0]).sum::<f64>() / n,
                c.iter().map(|p| p[1]).sum::<f64>() / n,
            );
            (c.iter()
                .map(|p| (p[0] - mx).powi(2) + (p[1] - my).powi(2))
                .sum::<f64>()
                / n)
                .sqrt()
        };
        let first = spread(&out.snapshots[0].1);
        let last = spread(&out.snapshots[out.snapshots.len() - 1].1);
        assert!(first > 5.0 && last < 0.5 * first, "{first} {last}");
        let zero = ParticleConfig {
            snapshot_every: Some(0),
            ..cfg
        };
        assert!(
            zero.check(2)
                .unwrap_err()
                .to_string()
                .contains("snapshot_every")
        );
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
    fn evaluate_traces_localises_simulated_walks_from_an_unknown_start() {
        let mut sc = crate::synth::Preset::SimCsl.config();
        sc.walks = 14;
        sc.walk_duration_s = [120.0, 150.0];
        let traces = crate::synth::generate(&sc, 5).unwrap().traces;
        let train: Vec<usize> = (0..11).collect();
        let test = [11, 12, 13];
        let cfg = EvalConfig {
            particle: ParticleConfig {
                n_particles: 1500,
                ..ParticleConfig::default()
            },
            snapshot_traces: 1,
            snapshots_per_trace: 3,
            ..EvalConfig::default()
        };
        let mut seen = Vec::new();
        let (floor, ev) =
            evaluate_traces(&cfg, &traces, &train, &test, None, |l| seen.push(l.trace)).unwrap();
        assert_eq!(seen, test);
        let s = ev.summary;
        assert_eq!(s.test_traces, 3);
        assert!(s.pf_smoothed_mae_m < 0.5 * s.mean_guess_mae_m, "{s:?}");
        assert!(
            s.covered_fraction > 0.5 && s.covered_fraction <= 1.0,
            "{s:?}"
        );
        assert!(floor.walkable.area_m2() > 0.0);
        assert_eq!(ev.traces[0].output.snapshots.len(), 3);
        assert!(ev.traces[1].output.snapshots.is_empty());
        // Pooled means are sample-weighted per-trace means.
        let n: usize = ev.traces.iter().map(|l| l.online.samples).sum();
        let pooled: f64 = ev
            .traces
            .iter()
            .map(|l| l.online.mean_m * l.online.samples as f64)
            .sum::<f64>()
            / n as f64;
        assert!((pooled - s.pf_online_mae_m).abs() < 1e-9);
        // Bad index lists are errors, not panics.
        assert!(evaluate_traces(&cfg, &traces, &train, &[], None, |_| {}).is_err());
        assert!(evaluate_traces(&cfg, &traces, &train, &[99], None, |_| {}).is_err());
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
