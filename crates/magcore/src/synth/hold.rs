//! How the phone is held in a survey ([`Hold`]) and what a data set's true attitudes say of
//! it ([`HoldStats`]): the mean pitch, roll, heading offset from the walking direction and
//! screen tilt of each trial, their spread between trials and within them.
use nalgebra::UnitQuaternion;
use serde::{Deserialize, Serialize};

use super::attitude::Pose;
use super::config::SynthConfig;
use super::walk::WalkParams;
use crate::trace::Trace;

/// How the phone is held in a survey preset.
///
/// - [`Hold::Steady`], the survey presets' default, is what the paper says of MagPIE: "the
///   data do not show much variance in rotation and only limited influence from phone
///   movements ... the training, validation, and test data only contain these two rotations"
///   (the two walking directions). One phone (MagPIE: one Moto Z Play, per a secondary
///   summary of its paper), so its residual iron (`sensor.mag`, what is left after the
///   calibration onto a sphere MagPIE did) and its heading offset from the walking direction
///   (N(0, 5°), drawn once) are the same in every trial; held flat in front of the body as
///   the ILC surveyors did ([`Pose::SurveyFlat`]: pitch 3.7° and roll -3.3° with a per-trial
///   σ of 1.5° each, measured on the shared ILC walks, docs/synthetic-data-physics.md §5);
///   the step wobble measured there (pitch 2.5°, roll 0.9°, yaw 2.2° rms); a heading drift
///   within a trial (σ 3°, τ 5 s, an assumption) and no re-grips ("only limited influence
///   from phone movements"). `magcli info` prints the measured spreads ([`HoldStats`]).
/// - [`Hold::HandHeld`], the `-handheld` variants: three phones (each its own iron and
///   heading offset) held freely ([`Pose::HandHeld`]: pitch 30° + N(0, 12°), roll N(0, 10°)
///   per trial, drifts of 8° / 6° within it, re-grips of 10-16° 0.85 times a minute): a
///   harder regime than MagPIE's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Hold {
    /// One phone, one attitude relative to the walking direction (MagPIE, per the paper).
    Steady,
    /// Three phones held freely in the hand.
    HandHeld,
}

impl Hold {
    /// Sets the pose, re-grips and phones of the survey `cfg` (a `survey` table must be set
    /// for the phones to change).
    ///
    /// ```
    /// use magcore::synth::{Hold, Pose, Preset};
    /// let mut cfg = Preset::SimCslPaths.config();
    /// Hold::HandHeld.apply(&mut cfg);
    /// cfg.name = "sim-csl-paths-handheld".into();
    /// assert_eq!(cfg, Preset::SimCslPathsHandheld.config());
    /// assert_eq!(cfg.walk.pose, Pose::HandHeld);
    /// ```
    pub fn apply(self, cfg: &mut SynthConfig) {
        let (pose, regrips_per_min, devices) = match self {
            Hold::Steady => (Pose::SurveyFlat, 0.0, 1),
            Hold::HandHeld => (Pose::HandHeld, WalkParams::default().regrips_per_min, 3),
        };
        cfg.walk.pose = pose;
        cfg.walk.regrips_per_min = regrips_per_min;
        if let Some(s) = cfg.survey.as_mut() {
            s.devices = devices;
        }
    }
}

/// Pitch, roll, heading offset and screen tilt, degrees.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct HoldAngles {
    /// Top edge up from level (rotation about the device x axis).
    pub pitch_deg: f64,
    /// Rotation about the device y axis (right edge down positive).
    pub roll_deg: f64,
    /// Heading of the device's top edge from the walking direction, counter-clockwise.
    pub yaw_offset_deg: f64,
    /// Angle of the screen normal from the vertical.
    pub tilt_deg: f64,
}

impl HoldAngles {
    fn of(v: [f64; 4]) -> HoldAngles {
        HoldAngles {
            pitch_deg: v[0],
            roll_deg: v[1],
            yaw_offset_deg: v[2],
            tilt_deg: v[3],
        }
    }
}

/// The hold of a data set, from the true attitudes of its traces (synthetic data carry them).
///
/// Only samples while walking straight count: horizontal speed above 0.5 m/s and a walking
/// direction that turns by less than 5° over ±0.5 s (at corners the phone's heading lags
/// the path's). The angles decompose world-from-device as yaw·pitch·roll about z, x, y (the
/// simulator's order).
///
/// ```
/// use magcore::synth::{generate, HoldStats, Preset};
/// let mut cfg = Preset::SimCslPaths.config();
/// cfg.survey.as_mut().unwrap().minutes = 2.0;
/// let data = generate(&cfg, 3).unwrap();
/// let h = HoldStats::of(&data.traces).unwrap();
/// assert_eq!(h.trials, data.traces.len());
/// // The steady hold: pitch and roll of the trials' means spread by about 1.5°.
/// assert!(h.trial_spread.pitch_deg < 4.0 && h.trial_spread.roll_deg < 4.0);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HoldStats {
    /// Trials with a true attitude and enough straight walking (at least 2 s).
    pub trials: usize,
    /// Mean over trials of each trial's mean.
    pub mean: HoldAngles,
    /// Standard deviation over trials of each trial's mean: the trial-to-trial spread.
    pub trial_spread: HoldAngles,
    /// Mean over trials of the standard deviation within each trial.
    pub within_trial_sd: HoldAngles,
}

/// Samples a trial needs while walking straight to count (2 s at 50 Hz).
const MIN_SAMPLES: usize = 100;

impl HoldStats {
    /// The statistics of `traces`; `None` when fewer than 2 trials carry a true attitude.
    pub fn of(traces: &[Trace]) -> Option<HoldStats> {
        let per_trial: Vec<([f64; 4], [f64; 4])> = traces.iter().filter_map(trial_angles).collect();
        if per_trial.len() < 2 {
            return None;
        }
        let means: Vec<[f64; 4]> = per_trial.iter().map(|t| t.0).collect();
        let (mean, spread) = mean_sd(&means);
        let within = mean_sd(&per_trial.iter().map(|t| t.1).collect::<Vec<_>>()).0;
        Some(HoldStats {
            trials: per_trial.len(),
            mean: HoldAngles::of(mean),
            trial_spread: HoldAngles::of(spread),
            within_trial_sd: HoldAngles::of(within),
        })
    }

    /// One line for reports: trial-to-trial spread and within-trial σ.
    pub fn describe(&self) -> String {
        let (m, s, w) = (&self.mean, &self.trial_spread, &self.within_trial_sd);
        format!(
            "hold over {} trials: mean pitch {:.1}°, roll {:.1}°, heading offset {:.1}°, tilt {:.1}°; \
             trial-to-trial spread (σ of trial means) pitch {:.2}°, roll {:.2}°, heading offset {:.2}°, \
             tilt {:.2}°; within a trial σ pitch {:.2}°, roll {:.2}°, heading offset {:.2}°",
            self.trials,
            m.pitch_deg,
            m.roll_deg,
            m.yaw_offset_deg,
            m.tilt_deg,
            s.pitch_deg,
            s.roll_deg,
            s.yaw_offset_deg,
            s.tilt_deg,
            w.pitch_deg,
            w.roll_deg,
            w.yaw_offset_deg,
        )
    }
}

/// Per-component mean and sample standard deviation of `v` (at least one row).
fn mean_sd(v: &[[f64; 4]]) -> ([f64; 4], [f64; 4]) {
    let n = v.len() as f64;
    let mut mean = [0.0; 4];
    let mut sd = [0.0; 4];
    for j in 0..4 {
        mean[j] = v.iter().map(|r| r[j]).sum::<f64>() / n;
        let ss: f64 = v.iter().map(|r| (r[j] - mean[j]).powi(2)).sum();
        sd[j] = if v.len() > 1 {
            (ss / (n - 1.0)).sqrt()
        } else {
            0.0
        };
    }
    (mean, sd)
}

/// Wraps an angle to (-π, π].
fn wrap(a: f64) -> f64 {
    let (pi, tau) = (std::f64::consts::PI, std::f64::consts::TAU);
    let w = (a + pi).rem_euclid(tau) - pi;
    if w <= -pi { w + tau } else { w }
}

/// Pitch, roll, heading offset from `walk_dir` (radians) and tilt of `q`, degrees.
fn angles(q: &UnitQuaternion<f64>, walk_dir: f64) -> [f64; 4] {
    let r = q.to_rotation_matrix();
    let m = r.matrix();
    // R = Rz(yaw) Rx(pitch) Ry(roll): the device y axis is (-sinψ cosθ, cosψ cosθ, sinθ)
    // and the world-z row is (-cosθ sinφ, sinθ, cosθ cosφ).
    let pitch = m[(2, 1)].clamp(-1.0, 1.0).asin();
    let roll = (-m[(2, 0)]).atan2(m[(2, 2)]);
    let top_dir = m[(1, 1)].atan2(m[(0, 1)]);
    let tilt = m[(2, 2)].clamp(-1.0, 1.0).acos();
    [pitch, roll, wrap(top_dir - walk_dir), tilt].map(f64::to_degrees)
}

/// The trial's mean angles and their standard deviation within it, over its samples while
/// walking straight; `None` without a true attitude or with too few such samples.
fn trial_angles(t: &Trace) -> Option<([f64; 4], [f64; 4])> {
    let q = t.world_from_device.as_ref()?;
    let pos = t.pos_m.as_deref()?;
    let half = (0.5 * t.rate_hz).round().max(1.0) as usize;
    let dir_at = |k: usize| {
        let (a, b) = (pos[k - half], pos[k + half]);
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        (dy.atan2(dx), dx.hypot(dy) / (2.0 * half as f64 / t.rate_hz))
    };
    let n = t.len().min(q.len());
    let mut rows = Vec::new();
    let end = n.saturating_sub(2 * half);
    for (k, qk) in q.iter().enumerate().take(end).skip(2 * half) {
        let (dir, speed) = dir_at(k);
        let turn = wrap(dir_at(k + half).0 - dir_at(k - half).0).abs();
        if speed > 0.5 && turn < 5f64.to_radians() {
            rows.push(angles(qk, dir));
        }
    }
    if rows.len() < MIN_SAMPLES {
        return None;
    }
    // The heading offset is averaged as an angle (its samples sit far from ±180°).
    Some(mean_sd(&rows))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{Preset, generate};
    use nalgebra::Vector3;

    #[test]
    fn angles_invert_the_simulators_composition() {
        let (yaw, pitch, roll) = (0.7f64, 0.3f64, -0.2f64);
        let walk = 1.1f64;
        let q = UnitQuaternion::from_axis_angle(
            &Vector3::z_axis(),
            walk - std::f64::consts::FRAC_PI_2 + yaw,
        ) * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), pitch)
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), roll);
        let a = angles(&q, walk);
        for (got, want) in a.iter().zip([pitch, roll, yaw].map(f64::to_degrees)) {
            assert!((got - want).abs() < 1e-9, "{a:?}");
        }
        let tilt = (pitch.cos() * roll.cos()).acos().to_degrees();
        assert!((a[3] - tilt).abs() < 1e-9, "{a:?} tilt {tilt}");
    }

    fn short(p: Preset) -> SynthConfig {
        let mut cfg = p.config();
        if let Some(s) = cfg.survey.as_mut() {
            s.minutes = 2.0;
        }
        cfg
    }

    #[test]
    fn steady_survey_spreads_at_most_two_degrees_between_trials_and_hand_held_far_more() {
        // The whole preset (152 trials, about 4 s to generate): a 24-trial sample of a
        // 1.5° per-trial σ can measure above 2° by chance.
        let p = Preset::SimCslPaths;
        let steady =
            HoldStats::of(&generate(&p.config(), p.default_seed()).unwrap().traces).unwrap();
        assert_eq!(steady.trials, 152, "{}", steady.describe());
        let s = steady.trial_spread;
        for v in [s.pitch_deg, s.roll_deg, s.yaw_offset_deg, s.tilt_deg] {
            assert!(v <= 2.0, "{}", steady.describe());
        }
        assert!(
            steady.within_trial_sd.pitch_deg < 5.0,
            "{}",
            steady.describe()
        );
        let hand = HoldStats::of(
            &generate(&short(Preset::SimCslPathsHandheld), 5)
                .unwrap()
                .traces,
        )
        .unwrap();
        let h = hand.trial_spread;
        assert!(h.pitch_deg > 6.0 && h.roll_deg > 5.0, "{}", hand.describe());
        assert!(
            (hand.mean.pitch_deg - 30.0).abs() < 5.0,
            "{}",
            hand.describe()
        );
    }

    #[test]
    fn traces_without_attitude_give_no_statistics() {
        let mut data = generate(&short(Preset::SimCslPaths), 5).unwrap();
        for t in &mut data.traces {
            t.world_from_device = None;
        }
        assert_eq!(HoldStats::of(&data.traces), None);
    }
}
