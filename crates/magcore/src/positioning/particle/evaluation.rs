//! Trajectory-level evaluation: a [`Floor`] (map, walkable area, coverage, PDR calibration)
//! learned from training traces, every test trace localized with [`super::run`] and scored
//! with [`trajectory_metrics`] (time to first fix, error after it, error where the training
//! traces cover the floor), and the scores pooled into an [`EvalSummary`].
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::bad_input;
use super::config::FieldModel;
use super::config::{OffsetPrior, ParticleConfig, WindowFix};
use super::filter::{FilterOutput, run};
use super::trajectory::{TrajectoryMetrics, trajectory_metrics};
use crate::error::Result;
use crate::geometry::NearestIndex;
use crate::gravity::{GravityConfig, estimate_up};
use crate::metrics::mean_position_guess;
use crate::positioning::floorplan::WalkableGrid;
use crate::positioning::gpmap::{GpMap, GpMapConfig, TraceField};
use crate::positioning::magmap::{MagMap, MagMapConfig, map_features};
use crate::positioning::pdr::{
    HeadingCalibration, PdrConfig, Step, calibrate, detect_steps, trace_offset, wrap_pi,
};
use crate::positioning::vector::{map_frame_field, world_field};
use crate::trace::Trace;

/// Settings of a trajectory-level evaluation ([`evaluate_traces`]): how the floor is learned
/// from training traces and how test traces are localized and scored.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct EvalConfig {
    /// Filter settings. `length_scale` and (with `learned_offset`) `offset_prior` are
    /// replaced by the PDR calibration; trace `k` of the test list runs with seed `seed + k`.
    pub particle: ParticleConfig,
    /// Step detection.
    pub pdr: PdrConfig,
    /// Magnetic map of the invariants (the fallback of traces without an attitude).
    pub map: MagMapConfig,
    /// Which field the filter weighs: the vector GP map (traces with an attitude) or the
    /// invariant map. `particle.field` is set from it per trace.
    pub field: FieldModel,
    /// The vector GP map.
    pub gp: GpMapConfig,
    /// Sensor noise of the vector channels, in units of the GP's fitted noise σ_n.
    pub vector_noise_scale: f64,
    /// Standard deviation of the per-trace bias state of each vector channel, µT (0 = none).
    pub vector_bias_sd_ut: f64,
    /// The vector's attitude-to-map rotation: each particle's heading offset (and each
    /// training trace's own offset for the map) when `true`; the floor's calibrated mean
    /// offset, one angle for all traces, when `false`.
    pub vector_rotation_per_particle: bool,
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
    /// Tracking instead of global localization: start at the true first position with this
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
            field: FieldModel::Invariant,
            gp: GpMapConfig::default(),
            vector_noise_scale: 1.0,
            vector_bias_sd_ut: 0.0,
            vector_rotation_per_particle: false,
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

/// Up-vectors and map channels (`[Mn, Mg]`, [`map_features`]) of one trace, and its field
/// in the attitude's world frame when it has an attitude.
#[derive(Clone, Debug, PartialEq)]
pub struct TraceFeatures {
    /// Unit up-vector of every sample (sensor frame).
    pub up: Vec<Vector3<f64>>,
    /// Map channels of every sample.
    pub feats: Vec<Vec<f64>>,
    /// The magnetometer in the attitude's world frame ([`world_field`]), µT.
    pub world: Option<Vec<[f64; 3]>>,
}

impl TraceFeatures {
    /// Estimates gravity and computes the map channels of `trace`.
    pub fn compute(gravity: &GravityConfig, trace: &Trace) -> Result<TraceFeatures> {
        let up = estimate_up(gravity, trace)?;
        let feats = map_features(trace, &up)?
            .into_iter()
            .map(|f| f.to_vec())
            .collect();
        Ok(TraceFeatures {
            up,
            feats,
            world: world_field(trace),
        })
    }

    /// [`TraceFeatures::compute`] of every trace, in order.
    pub fn compute_all(gravity: &GravityConfig, traces: &[Trace]) -> Result<Vec<TraceFeatures>> {
        traces.iter().map(|t| Self::compute(gravity, t)).collect()
    }
}

/// What the training traces give the filter: map, walkable area, coverage and PDR calibration.
#[derive(Clone, Debug)]
pub struct Floor {
    /// Magnetic map of the training features.
    pub map: MagMap,
    /// Training positions dilated by [`EvalConfig::walkable_radius_m`].
    pub walkable: WalkableGrid,
    /// The training positions, for coverage ([`Floor::covered`]).
    pub cover: NearestIndex,
    /// A position is covered within this distance of a training position
    /// ([`EvalConfig::cover_radius_m`]), m.
    pub cover_radius_m: f64,
    /// Heading offset and step-length scale learned on the training traces.
    pub calibration: HeadingCalibration,
    /// All training positions.
    pub train_pos: Vec<[f64; 2]>,
    /// The vector GP map, when [`EvalConfig::field`] asks for it and every training trace has
    /// an attitude.
    pub vector: Option<GpMap>,
}

/// The vector GP map of the training traces: each trace's world-frame field rotated into the
/// map frame by its own heading offset against the ground truth ([`trace_offset`]) or by
/// the floor's `calibrated_rad` ([`EvalConfig::vector_rotation_per_particle`]). `None` when a
/// training trace has no attitude or no usable steps.
fn vector_map(
    cfg: &EvalConfig,
    traces: &[Trace],
    features: &[TraceFeatures],
    train: &[usize],
    calibrated_rad: f64,
) -> Result<Option<GpMap>> {
    let mut fields: Vec<Vec<[f64; 3]>> = Vec::with_capacity(train.len());
    for &i in train {
        let Some(world) = &features[i].world else {
            return Ok(None);
        };
        let steps = detect_steps(&cfg.pdr, &traces[i])?;
        let Some((own, _, _, _)) = trace_offset(&steps, &traces[i]) else {
            return Ok(None);
        };
        let off = if cfg.vector_rotation_per_particle {
            own
        } else {
            calibrated_rad
        };
        let b = map_frame_field(world, off)
            .into_iter()
            .map(|v| [v[0], v[1], v[2]])
            .collect();
        fields.push(b);
    }
    let refs: Vec<TraceField> = train
        .iter()
        .zip(&fields)
        .map(|(&i, b)| Ok((traces[i].truth("the vector map")?, b.as_slice())))
        .collect::<Result<_>>()?;
    Ok(Some(GpMap::fit(&cfg.gp, &refs)?))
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
            pos.extend_from_slice(traces[i].truth("the magnetic map")?);
            vals.extend(features[i].feats.iter().cloned());
        }
        let map = MagMap::build(&cfg.map, &pos, &vals, 2)?;
        let vector = match cfg.field {
            FieldModel::Vector => vector_map(cfg, traces, features, train, calibration.offset_rad)?,
            FieldModel::Invariant => None,
        };
        let walkable =
            WalkableGrid::from_positions(&pos, cfg.walkable_cell_m, cfg.walkable_radius_m)?;
        Ok(Floor {
            map,
            walkable,
            cover: NearestIndex::new(&pos),
            cover_radius_m: cfg.cover_radius_m,
            calibration,
            train_pos: pos,
            vector,
        })
    }

    /// Whether each of `pos_m` lies within [`Floor::cover_radius_m`] of a training position
    /// (exact nearest neighbour, [`NearestIndex::covers`]).
    pub fn covered(&self, pos_m: &[[f64; 2]]) -> Vec<bool> {
        pos_m
            .iter()
            .map(|&p| self.cover.covers(p, self.cover_radius_m))
            .collect()
    }

    /// The map and the per-sample channels test trace `features` is localized with: the
    /// vector GP map and the world-frame field when `cfg` asks for them and both exist, else
    /// the invariant map.
    pub fn channels_of<'a>(
        &'a self,
        cfg: &EvalConfig,
        features: &TraceFeatures,
    ) -> (&'a MagMap, FieldModel, Vec<Vec<f64>>) {
        match (cfg.field, &self.vector, &features.world) {
            (FieldModel::Vector, Some(gp), Some(w)) => (
                &gp.map,
                FieldModel::Vector,
                w.iter().map(|v| v.to_vec()).collect(),
            ),
            _ => (&self.map, FieldModel::Invariant, features.feats.clone()),
        }
    }

    /// The filter settings of test trace number `k` (seed, calibration, start) with the
    /// field model `field` (vector: noise from the GP fit, bias state per channel).
    pub fn particle_config(
        &self,
        cfg: &EvalConfig,
        k: usize,
        trace: &Trace,
        field: FieldModel,
    ) -> ParticleConfig {
        let cal = &self.calibration;
        let mut p = ParticleConfig {
            seed: cfg.particle.seed.wrapping_add(k as u64),
            length_scale: cal.length_scale,
            field,
            ..cfg.particle.clone()
        };
        if let (FieldModel::Vector, Some(gp)) = (field, &self.vector) {
            p.noise = vec![gp.report.hyper.noise_ut * cfg.vector_noise_scale; 3];
            p.bias_sd = vec![cfg.vector_bias_sd_ut; 3];
            p.field_rotation_rad = (!cfg.vector_rotation_per_particle).then_some(cal.offset_rad);
        }
        if cfg.learned_offset {
            p.offset_prior = OffsetPrior::Normal {
                mean_rad: cal.offset_rad,
                sd_rad: cal.spread_rad.max(cfg.min_offset_sd_rad),
            };
        }
        let p0 = trace.pos_m.as_deref().and_then(<[_]>::first);
        if let (Some(sd), Some(p0)) = (cfg.start_from_truth_sd_m, p0) {
            p.start = Some([p0[0], p0[1], sd]);
        }
        p
    }

    /// Runs the filter from an unknown start on `trace`, number `k` of the traces being
    /// localized (its seed is `cfg.particle.seed + k`; the first
    /// [`EvalConfig::snapshot_traces`] keep snapshots), with `features` its
    /// [`TraceFeatures`] and `fixes` optional window predictions on it. The trace needs no
    /// ground truth: this is the production path, [`Floor::localize`] scores it.
    pub fn track(
        &self,
        cfg: &EvalConfig,
        k: usize,
        trace: &Trace,
        features: &TraceFeatures,
        fixes: Option<&[WindowFix]>,
    ) -> Result<FilterOutput> {
        let steps = detect_steps(&cfg.pdr, trace)?;
        self.track_steps(cfg, k, trace, &steps, features, fixes)
    }

    /// [`Floor::track`] on the already detected `steps` of `trace`.
    fn track_steps(
        &self,
        cfg: &EvalConfig,
        k: usize,
        trace: &Trace,
        steps: &[Step],
        features: &TraceFeatures,
        fixes: Option<&[WindowFix]>,
    ) -> Result<FilterOutput> {
        let (map, field, channels) = self.channels_of(cfg, features);
        let mut pc = self.particle_config(cfg, k, trace, field);
        if k < cfg.snapshot_traces {
            let per = cfg.snapshots_per_trace.max(1);
            pc.snapshot_every = Some(steps.len().div_ceil(per).max(1));
        }
        run(&pc, map, &self.walkable, steps, &channels, fixes)
    }

    /// Localizes `traces[i]` for `i` in `test` from an unknown start and scores the online
    /// and smoothed estimates; `progress` is called after each trace.
    ///
    /// `fixes[k]`, when given, are window predictions on `traces[test[k]]` (e.g. a CNN's,
    /// with its uncertainty) that weight the particles beside the map.
    pub fn localize(
        &self,
        cfg: &EvalConfig,
        traces: &[Trace],
        features: &[TraceFeatures],
        test: &[usize],
        fixes: Option<&[Vec<WindowFix>]>,
        mut progress: impl FnMut(&Localization),
    ) -> Result<Evaluation> {
        check_indices(traces, features, test, "test")?;
        if let Some(f) = fixes
            && f.len() != test.len()
        {
            return Err(bad_input(format!(
                "{} window-fix lists for {} test traces",
                f.len(),
                test.len()
            )));
        }
        let mut out = Vec::with_capacity(test.len());
        for (k, &i) in test.iter().enumerate() {
            let t = &traces[i];
            let truth = t.truth("scoring the filter")?;
            let steps = detect_steps(&cfg.pdr, t)?;
            let fix = fixes.map(|f| f[k].as_slice());
            let output = self.track_steps(cfg, k, t, &steps, &features[i], fix)?;
            let covered = self.covered(truth);
            let score = |pred: &[[f64; 2]]| {
                trajectory_metrics(
                    &t.t_s,
                    pred,
                    truth,
                    Some(&covered),
                    cfg.fix_radius_m,
                    cfg.hold_s,
                )
            };
            let online = score(&output.online_m)?;
            let smoothed = score(&output.smoothed_m)?;
            let offset_error_rad =
                trace_offset(&steps, t).map(|(o, _, _, _)| wrap_pi(output.offset_rad - o).abs());
            let loc = Localization {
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
            .flat_map(|&i| traces[i].pos_m.iter().flatten().copied())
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
        return Err(bad_input(format!(
            "{} feature sets for {} traces",
            features.len(),
            traces.len()
        )));
    }
    if idx.is_empty() {
        return Err(bad_input(format!("no {what} traces")));
    }
    if let Some(i) = idx.iter().find(|&&i| i >= traces.len()) {
        return Err(bad_input(format!(
            "{what} trace {i} out of {} traces",
            traces.len()
        )));
    }
    Ok(())
}

/// One localized test trace.
#[derive(Clone, Debug)]
pub struct Localization {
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
    pub fn pool(mean_guess_mae_m: f64, locs: &[Localization]) -> EvalSummary {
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

/// The test traces localized, with pooled metrics.
#[derive(Clone, Debug)]
pub struct Evaluation {
    /// Per test trace, in the order of the test list.
    pub traces: Vec<Localization>,
    /// Pooled metrics.
    pub summary: EvalSummary,
}

/// Learns the floor from the `train` traces and localizes every `test` trace from an
/// unknown start: map features, [`Floor::build`], [`Floor::localize`].
pub fn evaluate_traces(
    cfg: &EvalConfig,
    traces: &[Trace],
    train: &[usize],
    test: &[usize],
    fixes: Option<&[Vec<WindowFix>]>,
    progress: impl FnMut(&Localization),
) -> Result<(Floor, Evaluation)> {
    let features = TraceFeatures::compute_all(&cfg.gravity, traces)?;
    let floor = Floor::build(cfg, traces, &features, train)?;
    let ev = floor.localize(cfg, traces, &features, test, fixes, progress)?;
    Ok((floor, ev))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn evaluate_traces_localizes_simulated_walks_from_an_unknown_start() {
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
        // The same walk without its ground truth: `track` gives the estimates `localize`
        // scored; scoring it is an error that names what needs the truth.
        let mut blind = traces[11].clone();
        blind.pos_m = None;
        let feats = TraceFeatures::compute(&cfg.gravity, &blind).unwrap();
        let out = floor.track(&cfg, 0, &blind, &feats, None).unwrap();
        assert_eq!(out.online_m, ev.traces[0].output.online_m);
        assert_eq!(out.smoothed_m, ev.traces[0].output.smoothed_m);
        let mut with_blind = traces.clone();
        with_blind[12] = blind;
        let err = evaluate_traces(&cfg, &with_blind, &train, &[12], None, |_| {}).unwrap_err();
        assert!(err.to_string().contains("scoring the filter"), "{err}");
        // Bad index lists are errors, not panics.
        assert!(evaluate_traces(&cfg, &traces, &train, &[], None, |_| {}).is_err());
        assert!(evaluate_traces(&cfg, &traces, &train, &[99], None, |_| {}).is_err());
    }
}
