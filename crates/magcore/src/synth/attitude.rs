//! The hand-held attitude (docs/synthetic-data-physics.md §5): how the phone is held
//! ([`Pose`], [`HandHeldParams`]), its slow drifts and re-grips. The step-synchronous
//! wobble and the heading follow the walk in `walk`.
use rand::RngExt;
use serde::{Deserialize, Serialize};

use super::SimRng;
use super::checks::{Checks, within};
use super::random::{gauss, uniform};
use crate::error::Result;

/// Degrees to radians.
pub(super) const DEG: f64 = std::f64::consts::PI / 180.0;

/// Minimum-jerk ramp from 0 (x <= 0) to 1 (x >= 1).
pub(super) fn ramp(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)
}

/// How the phone is held.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Pose {
    /// Survey pose, screen up and nearly level (tilt about 6°).
    SurveyFlat,
    /// Reading pose, top edge raised by about 30°.
    Reading,
    /// A person holding the phone in front of them: pitch and roll of tens of degrees,
    /// drawn per walk and drifting slowly within it, rolling with the steps
    /// ([`HandHeldParams`]).
    HandHeld,
}

/// The attitude of [`Pose::HandHeld`]: a person holding the phone in front of them, screen
/// up, top edge raised. Pitch (top edge up from level) and roll are drawn once per walk, then
/// drift slowly within it, and the phone rolls with the body's sway at the stride frequency
/// on top of the common wobble (`WalkParams::roll_wobble_deg`).
///
/// Assumptions (no measurement of a free hand-held hold was reachable): the mean pitch is
/// the reading pose's 30° (head flexion 31-38° while browsing and texting \[S14\]); the
/// per-walk spread (12° pitch, 10° roll) and the drift (8° / 6°, τ 10 s) make pitch and
/// roll vary by tens of degrees over a survey, as the issue asks for; the sway adds 3° rms.
///
/// ```
/// use magcore::synth::{HandHeldParams, Pose, WalkParams};
/// let walk = WalkParams { pose: Pose::HandHeld, ..WalkParams::default() };
/// assert_eq!(walk.hand_held, HandHeldParams::default());
/// walk.validate().unwrap();
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HandHeldParams {
    /// Mean pitch over walks, degrees.
    pub pitch_mean_deg: f64,
    /// σ of the per-walk pitch, degrees (clipped to ±2.5σ).
    pub pitch_walk_sd_deg: f64,
    /// σ of the per-walk roll, degrees (mean 0, clipped to ±2.5σ).
    pub roll_walk_sd_deg: f64,
    /// σ of the slow pitch drift within a walk, degrees.
    pub pitch_drift_sd_deg: f64,
    /// σ of the slow roll drift within a walk, degrees.
    pub roll_drift_sd_deg: f64,
    /// Time constant of both drifts, s.
    pub drift_tau_s: f64,
    /// Roll sway with the steps (at f/2, added in quadrature to the roll wobble), rms degrees.
    pub step_sway_deg: f64,
}

impl Default for HandHeldParams {
    fn default() -> Self {
        HandHeldParams {
            pitch_mean_deg: 30.0,
            pitch_walk_sd_deg: 12.0,
            roll_walk_sd_deg: 10.0,
            pitch_drift_sd_deg: 8.0,
            roll_drift_sd_deg: 6.0,
            drift_tau_s: 10.0,
            step_sway_deg: 3.0,
        }
    }
}

impl HandHeldParams {
    /// Checks the ranges; errors name the key (`walk.hand_held.<name>`).
    pub fn validate(&self) -> Result<()> {
        let check = Checks("walk.hand_held.");
        within!(check, self.pitch_mean_deg, -20.0..=70.0, "°")?;
        for (k, v) in [
            ("pitch_walk_sd_deg", self.pitch_walk_sd_deg),
            ("roll_walk_sd_deg", self.roll_walk_sd_deg),
            ("pitch_drift_sd_deg", self.pitch_drift_sd_deg),
            ("roll_drift_sd_deg", self.roll_drift_sd_deg),
            ("step_sway_deg", self.step_sway_deg),
        ] {
            check.within(k, v, 0.0..=20.0, "°")?;
        }
        within!(check, self.drift_tau_s, 0.5..=100.0, " s")?;
        Ok(())
    }

    /// The per-walk pitch and roll, radians.
    pub(super) fn draw_walk(&self, rng: &mut SimRng) -> (f64, f64) {
        let clip = |sd: f64, z: f64| sd * z.clamp(-2.5, 2.5);
        let pitch = self.pitch_mean_deg + clip(self.pitch_walk_sd_deg, gauss(rng));
        let roll = clip(self.roll_walk_sd_deg, gauss(rng));
        (pitch * DEG, roll * DEG)
    }
}

/// The slow pitch and roll drift of a hand-held phone within one walk.
pub(super) struct HandDrift {
    pitch: SmoothNoise,
    roll: SmoothNoise,
}

impl HandDrift {
    pub(super) fn new(p: &HandHeldParams, rng: &mut SimRng) -> HandDrift {
        HandDrift {
            pitch: SmoothNoise::new(p.pitch_drift_sd_deg * DEG, p.drift_tau_s, rng),
            roll: SmoothNoise::new(p.roll_drift_sd_deg * DEG, p.drift_tau_s, rng),
        }
    }

    /// Pitch and roll drift at `t` seconds, radians.
    pub(super) fn at(&self, t: f64) -> (f64, f64) {
        (self.pitch.at(t), self.roll.at(t))
    }
}

/// A smooth stationary random process with standard deviation `sd` and an OU-like
/// (Lorentzian) spectrum of time constant `tau`, truncated at 3/τ rad/s: a sum of random
/// sinusoids, differentiable everywhere.
pub(super) struct SmoothNoise {
    terms: Vec<(f64, f64)>,
    amp: f64,
}

impl SmoothNoise {
    const TERMS: usize = 12;

    pub(super) fn new(sd: f64, tau: f64, rng: &mut SimRng) -> SmoothNoise {
        let terms = (0..Self::TERMS)
            .map(|_| {
                // Cauchy-distributed angular frequency (OU spectrum), truncated.
                let lim = (3.0f64).atan();
                let w = (lim * rng.random::<f64>()).tan() / tau;
                (w, std::f64::consts::TAU * rng.random::<f64>())
            })
            .collect();
        SmoothNoise {
            terms,
            amp: sd * (2.0 / Self::TERMS as f64).sqrt(),
        }
    }

    pub(super) fn at(&self, t: f64) -> f64 {
        self.amp
            * self
                .terms
                .iter()
                .map(|(w, ph)| (w * t + ph).cos())
                .sum::<f64>()
    }
}

/// A re-grip: a tilt pulse on a random device axis.
pub(super) struct Regrip {
    pub(super) t0: f64,
    pub(super) rise: f64,
    pub(super) hold: f64,
    pub(super) fall: f64,
    pub(super) pitch: f64,
    pub(super) roll: f64,
}

impl Regrip {
    pub(super) fn at(&self, t: f64) -> f64 {
        let up = ramp((t - self.t0) / self.rise);
        let down = ramp((t - self.t0 - self.rise - self.hold) / self.fall);
        up - down
    }
}

/// Re-grips from `from_s` (the end of the start) to `duration`, s: each pulse is two tilt
/// changes (away and back), so pulses come at half of `per_min` (the walk's
/// `regrips_per_min`).
pub(super) fn regrips(per_min: f64, from_s: f64, duration: f64, rng: &mut SimRng) -> Vec<Regrip> {
    let tau = std::f64::consts::TAU;
    let mut regrips = Vec::new();
    let rate = per_min / 60.0 / 2.0;
    if rate > 0.0 {
        let mut t = from_s;
        loop {
            t += -(1.0 - rng.random::<f64>()).ln() / rate;
            if t >= duration {
                break;
            }
            let mag = uniform(rng, [10.0, 16.0]) * DEG;
            let beta = tau * rng.random::<f64>();
            let g = Regrip {
                t0: t,
                rise: uniform(rng, [0.5, 1.0]),
                hold: uniform(rng, [1.0, 3.0]),
                fall: uniform(rng, [0.5, 1.0]),
                pitch: mag * beta.cos(),
                roll: mag * beta.sin(),
            };
            t += g.rise + g.hold + g.fall;
            regrips.push(g);
        }
    }
    regrips
}
