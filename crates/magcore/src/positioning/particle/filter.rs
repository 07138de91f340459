//! The filter itself: the particle state and [`run`] (settings in `config`), which
//! moves and weighs the particles step by step (start, resampling, motion, measurement) and
//! returns the online estimates with the smoothed ones from [`super::smoother`].
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};

use super::bad_input;
use super::config::{OffsetPrior, ParticleConfig, WindowFix};
use super::likelihood::{Measurement, step_means};
use super::smoother::{Genealogy, interpolate_steps};
use crate::error::{Error, Result};
use crate::positioning::floorplan::WalkableGrid;
use crate::positioning::magmap::MagMap;
use crate::positioning::pdr::Step;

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
    /// Particles at each step (constant without [`ParticleConfig::kld`]).
    pub step_particles: Vec<usize>,
    /// Particle positions (time of the step s, positions) after the steps chosen by
    /// [`ParticleConfig::snapshot_every`]; empty without it.
    pub snapshots: Vec<(f64, Vec<[f64; 2]>)>,
}

type Rng = rand_pcg::Pcg64Mcg;

fn normal(rng: &mut Rng) -> f64 {
    StandardNormal.sample(rng)
}

fn draw_offset(prior: OffsetPrior, rng: &mut Rng) -> f64 {
    match prior {
        OffsetPrior::Uniform => rng.random::<f64>() * std::f64::consts::TAU,
        OffsetPrior::Normal { mean_rad, sd_rad } => mean_rad + sd_rad * normal(rng),
    }
}

/// Normalized weights from log-weights; also the effective sample size.
fn normalize(logw: &[f64], w: &mut Vec<f64>) -> f64 {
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

/// Weighted mean position and the weighted standard distance from it, m.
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

/// Weighted circular mean of angles, rad.
fn circular_mean(angles: &[f64], w: &[f64]) -> f64 {
    let (cs, sn) = angles.iter().zip(w).fold((0.0, 0.0), |(a, b), (o, wi)| {
        (a + wi * o.cos(), b + wi * o.sin())
    });
    sn.atan2(cs)
}

/// Systematic resampling: the ancestor index of each of `n` new particles.
fn systematic(w: &[f64], n: usize, rng: &mut Rng) -> Vec<u32> {
    let step = 1.0 / n as f64;
    let mut u = rng.random::<f64>() * step;
    let mut out = Vec::with_capacity(n);
    let mut c = w[0];
    let mut j = 0usize;
    for _ in 0..n {
        while u > c && j + 1 < w.len() {
            j += 1;
            c += w[j];
        }
        out.push(j as u32);
        u += step;
    }
    out
}

/// The particle cloud: one entry per particle in each vector.
struct Particles {
    /// Position in the map frame, m.
    x: Vec<f64>,
    y: Vec<f64>,
    /// Heading offset between the PDR heading frame and the map frame, rad.
    off: Vec<f64>,
    /// Step-length scale.
    scale: Vec<f64>,
    /// Channel bias, `bias[channel][particle]`, channel units.
    bias: Vec<Vec<f64>>,
    /// Log-weight.
    logw: Vec<f64>,
}

impl Particles {
    /// The start: positions from [`ParticleConfig::start`] or uniform over the walkable
    /// area, offsets from the prior, scales around `length_scale`, biases around 0.
    fn draw(
        cfg: &ParticleConfig,
        walkable: &WalkableGrid,
        ch: usize,
        rng: &mut Rng,
    ) -> Result<Self> {
        let n = cfg.n_particles;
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
                Some([x, y, sd]) => [x + sd * normal(rng), y + sd * normal(rng)],
                None => walkable.sample(rng).ok_or_else(|| {
                    Error::data("", "particle filter: the walkable area is empty")
                })?,
            };
            p.x.push(q[0]);
            p.y.push(q[1]);
            p.off.push(draw_offset(cfg.offset_prior, rng));
            p.scale
                .push(cfg.length_scale * (1.0 + cfg.scale_sd * normal(rng)).max(0.3));
            for c in 0..ch {
                p.bias[c].push(cfg.bias_sd[c] * normal(rng));
            }
        }
        Ok(p)
    }

    /// Systematic resampling by the weights `w` (to the KLD count when
    /// [`ParticleConfig::kld`] is set), then `reinit_fraction · N` random particles re-seeded
    /// uniformly over the walkable area; returns each new particle's ancestor.
    fn resample(
        &mut self,
        w: &[f64],
        cfg: &ParticleConfig,
        walkable: &WalkableGrid,
        rng: &mut Rng,
    ) -> Vec<u32> {
        let mut a = systematic(w, w.len(), rng);
        if let Some(k) = cfg.kld {
            let bins = k.bins(&a, &self.x, &self.y, &self.off);
            let n = k.count(bins, cfg.n_particles);
            if n != a.len() {
                a = systematic(w, n, rng);
            }
        }
        let re = |v: &Vec<f64>| a.iter().map(|&i| v[i as usize]).collect::<Vec<f64>>();
        self.x = re(&self.x);
        self.y = re(&self.y);
        self.off = re(&self.off);
        self.scale = re(&self.scale);
        for b in self.bias.iter_mut() {
            *b = re(b);
        }
        self.logw.clear();
        self.logw.resize(a.len(), 0.0);
        let n = self.x.len();
        let k_new = (cfg.reinit_fraction * n as f64).round() as usize;
        for _ in 0..k_new {
            let i = rng.random_range(0..n);
            if let Some(q) = walkable.sample(rng) {
                self.x[i] = q[0];
                self.y[i] = q[1];
                self.off[i] = draw_offset(cfg.offset_prior, rng);
            }
        }
        a
    }

    /// Moves every particle by the step `st` (with noise) and adds the log-likelihood of the
    /// move ([`Measurement::log_likelihood`]) to its weight.
    fn advance(&mut self, cfg: &ParticleConfig, st: &Step, meas: &Measurement, rng: &mut Rng) {
        for i in 0..self.x.len() {
            let len = self.scale[i] * st.length_m * (1.0 + cfg.length_noise * normal(rng));
            let h = st.heading_rad + self.off[i] + cfg.heading_noise_rad * normal(rng);
            let from = [self.x[i], self.y[i]];
            let to = [from[0] + len * h.cos(), from[1] + len * h.sin()];
            self.x[i] = to[0];
            self.y[i] = to[1];
            self.off[i] += cfg.offset_walk_rad * normal(rng);
            self.scale[i] *= 1.0 + 0.01 * cfg.scale_sd * normal(rng);
            self.logw[i] += meas.log_likelihood(from, to, self.off[i], |c| self.bias[c][i]);
        }
    }

    fn positions(&self) -> Vec<[f64; 2]> {
        self.x.iter().zip(&self.y).map(|(&x, &y)| [x, y]).collect()
    }
}

/// Window fixes handed out step by step: each fix goes to the first step at or after its time.
struct FixQueue<'a> {
    windows: &'a [WindowFix],
    cursor: usize,
    prev_t: f64,
}

impl<'a> FixQueue<'a> {
    fn new(windows: Option<&'a [WindowFix]>) -> Self {
        FixQueue {
            windows: windows.unwrap_or(&[]),
            cursor: 0,
            prev_t: f64::NEG_INFINITY,
        }
    }

    /// The fixes with time in (previous step's time, `t_s`].
    fn until(&mut self, t_s: f64) -> Vec<&'a WindowFix> {
        let from = self.cursor;
        while self.cursor < self.windows.len() && self.windows[self.cursor].t_s <= t_s {
            self.cursor += 1;
        }
        let prev_t = self.prev_t;
        self.prev_t = t_s;
        self.windows[from..self.cursor]
            .iter()
            .filter(|f| f.t_s > prev_t)
            .collect()
    }
}

/// Errors unless every feature row has `channels` values and every step lies inside the
/// `features` samples.
fn check_inputs(steps: &[Step], features: &[Vec<f64>], channels: usize) -> Result<()> {
    let n_samples = features.len();
    if features.iter().any(|f| f.len() != channels) {
        return Err(bad_input(format!("features must have {channels} channels")));
    }
    if let Some(s) = steps
        .iter()
        .find(|s| s.index >= n_samples || s.start_index > s.index)
    {
        return Err(bad_input(format!(
            "step at sample {} is outside the {n_samples} feature samples",
            s.index
        )));
    }
    Ok(())
}

/// Per-sample online estimate: `init` before the first step, then held from the last step.
fn hold_steps(
    steps: &[Step],
    step_m: &[[f64; 2]],
    init: [f64; 2],
    n_samples: usize,
) -> Vec<[f64; 2]> {
    let mut out = vec![init; n_samples];
    let Some(first) = steps.first() else {
        return out;
    };
    let mut k = 0usize;
    for (i, o) in out.iter_mut().enumerate().skip(first.index) {
        while k + 1 < steps.len() && steps[k + 1].index <= i {
            k += 1;
        }
        *o = step_m[k];
    }
    out
}

/// Runs the filter over one trace.
///
/// `features[i]` are the map channels of sample `i` (e.g.
/// [`crate::positioning::magmap::map_features`]); `steps` come from
/// [`crate::positioning::pdr::detect_steps`] on the same trace; `windows` are optional window
/// predictions. Errors on bad config, empty walkable area, or lengths that disagree.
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
    check_inputs(steps, features, ch)?;
    let n = cfg.n_particles;
    let mut rng = Rng::seed_from_u64(cfg.seed);
    let mut p = Particles::draw(cfg, walkable, ch, &mut rng)?;
    let mut w = Vec::with_capacity(n);
    normalize(&p.logw, &mut w);
    let (init_mean, _) = weighted_mean(&p.x, &p.y, &w);

    let k_steps = steps.len();
    let mut genealogy = Genealogy::with_capacity(k_steps);
    let mut out = FilterOutput {
        step_t_s: Vec::with_capacity(k_steps),
        step_online_m: Vec::with_capacity(k_steps),
        step_spread_m: Vec::with_capacity(k_steps),
        step_smoothed_m: Vec::new(),
        online_m: Vec::new(),
        smoothed_m: Vec::new(),
        offset_rad: 0.0,
        resamples: 0,
        step_particles: Vec::with_capacity(k_steps),
        snapshots: Vec::new(),
    };
    let mut queue = FixQueue::new(windows);
    let mut meas = Measurement {
        cfg,
        map,
        walkable,
        obs: vec![0.0; ch],
        fixes: Vec::new(),
    };
    let mut ess = n as f64;
    for (k, st) in steps.iter().enumerate() {
        // Resample from the previous weights if degenerate.
        let ancestors = (ess < cfg.ess_fraction * p.x.len() as f64).then(|| {
            out.resamples += 1;
            p.resample(&w, cfg, walkable, &mut rng)
        });
        step_means(features, st, &mut meas.obs);
        meas.fixes = queue.until(st.t_s);
        p.advance(cfg, st, &meas, &mut rng);
        ess = normalize(&p.logw, &mut w);
        let (m, spread) = weighted_mean(&p.x, &p.y, &w);
        out.step_t_s.push(st.t_s);
        out.step_online_m.push(m);
        out.step_spread_m.push(spread);
        out.step_particles.push(p.x.len());
        if cfg.snapshot_every.is_some_and(|e| k % e == 0) {
            out.snapshots.push((st.t_s, p.positions()));
        }
        genealogy.record(&p.x, &p.y, ancestors);
    }
    out.step_smoothed_m = genealogy.smooth(&w);
    out.offset_rad = circular_mean(&p.off, &w);
    out.online_m = hold_steps(steps, &out.step_online_m, init_mean, features.len());
    out.smoothed_m = interpolate_steps(steps, &out.step_smoothed_m, init_mean, features.len());
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::super::trajectory::{TrajectoryMetrics, trajectory_metrics};
    use super::*;
    use crate::positioning::magmap::MagMapConfig;
    use crate::positioning::particle::{FieldModel, KldConfig};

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

    /// The corridors' map (of `field`) and walkable grid, the walk's steps, true positions and
    /// sample times.
    #[allow(clippy::type_complexity)]
    fn floor(
        field: impl Fn(f64, f64) -> [f64; 2],
    ) -> (MagMap, WalkableGrid, Vec<Step>, Vec<[f64; 2]>, Vec<f64>) {
        let train = corridors();
        let vals: Vec<Vec<f64>> = train.iter().map(|p| field(p[0], p[1]).to_vec()).collect();
        let map = MagMap::build(&MagMapConfig::default(), &train, &vals, 2).unwrap();
        let grid = WalkableGrid::from_positions(&train, 0.5, 1.5).unwrap();
        let (steps, pos, _) = walk();
        let t = (0..pos.len()).map(|i| i as f64 / 50.0).collect();
        (map, grid, steps, pos, t)
    }

    /// Scores an estimate: fix within 5 m for 5 s, no coverage.
    fn score(t: &[f64], est: &[[f64; 2]], truth: &[[f64; 2]]) -> TrajectoryMetrics {
        trajectory_metrics(t, est, truth, None, 5.0, 5.0).unwrap()
    }

    #[test]
    fn filter_converges_on_a_synthetic_map_with_unknown_start_and_heading() {
        let (map, grid, steps, pos, t) = floor(field);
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
        let online = score(&t, &out.online_m, &pos);
        let smooth = score(&t, &out.smoothed_m, &pos);
        let ttff = online.ttff_s.expect("the filter converges");
        assert!(ttff < 0.6 * t[t.len() - 1], "ttff {ttff}");
        assert!(online.after_fix_mean_m.unwrap() < 2.0, "{online:?}");
        assert!(smooth.mean_m < online.mean_m, "{smooth:?} vs {online:?}");
        assert!(smooth.mean_m < 3.0, "{smooth:?}");
        assert!(
            (crate::positioning::pdr::wrap_pi(out.offset_rad - 1.0)).abs() < 0.1,
            "{}",
            out.offset_rad
        );
        // Deterministic by seed.
        let again = run(&cfg, &map, &grid, &steps, &feats, None).unwrap();
        assert_eq!(again.online_m, out.online_m);
        assert!(out.snapshots.is_empty());
    }

    /// A 3-component field in the map frame (horizontal pair and vertical).
    fn field3(x: f64, y: f64) -> [f64; 3] {
        let [a, b] = field(x, y);
        [0.4 * a - 10.0, 15.0 + 3.0 * (x / 2.5).cos(), b]
    }

    /// The corridors' 3-channel map of `field3` and the walk's features in the PDR world
    /// frame (rotated by -1 rad from the map frame, as the PDR headings are).
    #[allow(clippy::type_complexity)]
    fn vector_floor() -> (
        MagMap,
        WalkableGrid,
        Vec<Step>,
        Vec<[f64; 2]>,
        Vec<f64>,
        Vec<Vec<f64>>,
    ) {
        let (_, grid, steps, pos, t) = floor(field);
        let train = corridors();
        let vals: Vec<Vec<f64>> = train.iter().map(|p| field3(p[0], p[1]).to_vec()).collect();
        let map = MagMap::build(&MagMapConfig::default(), &train, &vals, 3).unwrap();
        let feats = pos
            .iter()
            .map(|p| crate::positioning::vector::rotate_about_up(field3(p[0], p[1]), -1.0).to_vec())
            .collect();
        (map, grid, steps, pos, t, feats)
    }

    /// Settings for the 3-channel vector field: `n` particles, seed `seed`.
    fn vector_cfg(n: usize, seed: u64) -> ParticleConfig {
        ParticleConfig {
            n_particles: n,
            seed,
            field: FieldModel::Vector,
            noise: vec![1.0; 3],
            bias_sd: vec![0.0; 3],
            ..ParticleConfig::default()
        }
    }

    #[test]
    fn vector_filter_converges_and_finds_the_heading_offset() {
        let (map, grid, steps, pos, t, feats) = vector_floor();
        let cfg = ParticleConfig {
            student_nu: 4.0,
            ..vector_cfg(3000, 3)
        };
        let out = run(&cfg, &map, &grid, &steps, &feats, None).unwrap();
        let online = score(&t, &out.online_m, &pos);
        assert!(
            online.ttff_s.expect("converges") < 0.5 * t[t.len() - 1],
            "{online:?}"
        );
        assert!(online.after_fix_mean_m.unwrap() < 1.5, "{online:?}");
        let off = crate::positioning::pdr::wrap_pi(out.offset_rad - 1.0);
        assert!(off.abs() < 0.1, "{}", out.offset_rad);
        let again = run(&cfg, &map, &grid, &steps, &feats, None).unwrap();
        assert_eq!(again.online_m, out.online_m);
        // A 2-channel map is refused for the vector field.
        let (map2, ..) = floor(field);
        assert!(run(&cfg, &map2, &grid, &steps, &feats, None).is_err());
    }

    #[test]
    fn kld_sampling_sheds_particles_once_the_cloud_locks() {
        let (map, grid, steps, pos, t, feats) = vector_floor();
        let cfg = ParticleConfig {
            kld: Some(KldConfig {
                min_particles: 500,
                ..KldConfig::default()
            }),
            ..vector_cfg(8000, 5)
        };
        let out = run(&cfg, &map, &grid, &steps, &feats, None).unwrap();
        let online = score(&t, &out.online_m, &pos);
        assert!(online.after_fix_mean_m.unwrap() < 1.5, "{online:?}");
        assert_eq!(out.step_particles[0], 8000);
        let last = out.step_particles[out.step_particles.len() - 1];
        assert!(last < 2000, "{last}");
    }

    #[test]
    fn snapshots_keep_the_cloud_every_k_steps_without_changing_the_estimates() {
        let (map, grid, steps, pos, _) = floor(field);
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
        let (map, grid, steps, pos, t) = floor(|_, _| [45.0, -40.0]);
        let feats = vec![vec![45.0, -40.0]; pos.len()];
        let fixes: Vec<WindowFix> = (0..pos.len())
            .step_by(100)
            .map(|i| WindowFix {
                t_s: i as f64 / 50.0,
                pos_m: pos[i],
                sigma_m: 3.0,
            })
            .collect();
        let cfg = ParticleConfig {
            n_particles: 3000,
            ..ParticleConfig::default()
        };
        let with = run(&cfg, &map, &grid, &steps, &feats, Some(&fixes)).unwrap();
        let without = run(&cfg, &map, &grid, &steps, &feats, None).unwrap();
        let a = score(&t, &with.online_m, &pos);
        let b = score(&t, &without.online_m, &pos);
        assert!(a.mean_m < 3.0 && a.mean_m < 0.5 * b.mean_m, "{a:?} {b:?}");
    }

    #[test]
    fn known_start_tracks_dead_reckoning_on_a_flat_map() {
        let (map, grid, steps, pos, t) = floor(|_, _| [45.0, -40.0]);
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
        let m = score(&t, &out.online_m, &pos);
        assert!(m.mean_m < 2.0 && m.ttff_s == Some(0.0), "{m:?}");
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
