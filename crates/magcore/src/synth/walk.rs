//! Hand-held walks: a pedestrian on a random route of the corridor graph, with the phone's
//! true trajectory, attitude, specific force and body rates (docs/synthetic-data-physics.md
//! §4-5). The route and its filleted centre line come from the crate-private `route` module.
//!
//! The motion is written as positions and attitudes at 100 Hz by formula; the world
//! acceleration is their second difference and the body rate the first difference of the
//! attitude, so the inertial signals agree with the trajectory. Pairs of 100 Hz samples are
//! then averaged to 50 Hz (a 2-tap box FIR, not plain dropping).
use nalgebra::{UnitQuaternion, Vector2, Vector3};
use rand::RngExt;
use serde::{Deserialize, Serialize};

use super::SimRng;
use super::attitude::{DEG, HandDrift, HandHeldParams, Pose, Regrip, SmoothNoise, ramp, regrips};
use super::building::Building;
use super::checks::{Checks, within};
use super::random::{gauss, uniform};
use super::route::{CentreLine, route};
use crate::error::{Error, Result};

/// Standard gravity, m/s².
pub const GRAVITY_MS2: f64 = 9.81;

/// Parameters of the pedestrian and of the hand-held attitude.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WalkParams {
    /// Mean cruise speed over walks, m/s.
    pub speed_mean_ms: f64,
    /// Standard deviation of the cruise speed over walks, m/s.
    pub speed_sd_ms: f64,
    /// Clip range of the cruise speed, m/s.
    pub speed_range_ms: [f64; 2],
    /// Mean cadence (steps per second), Hz.
    pub cadence_mean_hz: f64,
    /// Standard deviation of the cadence over walks, Hz.
    pub cadence_sd_hz: f64,
    /// Turn law constant K in v = min(v_cruise, K·R^(1/3)), m^(2/3)/s.
    pub turn_k: f64,
    /// Corner fillet radius, metres.
    pub corner_radius_m: f64,
    /// Longitudinal acceleration limit of the speed profile, m/s².
    pub accel_limit_ms2: f64,
    /// Standing time at the start of each walk, s.
    pub stand_s: f64,
    /// Time to reach walking speed after standing, s.
    pub start_ramp_s: f64,
    /// Mean phone height, metres.
    pub z_hand_m: f64,
    /// Per-walker σ of the phone height, metres (clipped to ±2σ).
    pub z_hand_sd_m: f64,
    /// Vertical specific-force fundamental a_v1 (mean), m/s² (bounce A_z = a_v1 / (2πf)²).
    pub bounce_ms2: f64,
    /// Relative amplitude of the bounce's second harmonic.
    pub bounce_h2: f64,
    /// Lateral sway amplitude at f/2, metres.
    pub sway_m: f64,
    /// Step-synchronous surge (relative speed modulation at f).
    pub surge: f64,
    /// σ of the per-walk lateral offset from the corridor axis, metres.
    pub lateral_sd_m: f64,
    /// Time constant of the lateral offset drift, s.
    pub lateral_tau_s: f64,
    /// Hand pose.
    pub pose: Pose,
    /// The attitude of [`Pose::HandHeld`] (unused by the other poses).
    pub hand_held: HandHeldParams,
    /// σ of the per-walk heading offset, degrees.
    pub heading_offset_sd_deg: f64,
    /// σ of the heading OU drift, degrees.
    pub heading_drift_sd_deg: f64,
    /// Time constant of the heading drift, s.
    pub heading_drift_tau_s: f64,
    /// Pitch wobble rms at f, degrees.
    pub pitch_wobble_deg: f64,
    /// Roll wobble rms at f/2, degrees.
    pub roll_wobble_deg: f64,
    /// Yaw wobble rms at f/2, degrees.
    pub yaw_wobble_deg: f64,
    /// Re-grip rate (tilt changes of 10-16° within 2 s), per minute.
    pub regrips_per_min: f64,
}

impl Default for WalkParams {
    fn default() -> Self {
        WalkParams {
            speed_mean_ms: 1.14,
            speed_sd_ms: 0.2,
            speed_range_ms: [0.7, 1.6],
            cadence_mean_hz: 1.86,
            cadence_sd_hz: 0.08,
            turn_k: 1.0,
            corner_radius_m: 1.0,
            accel_limit_ms2: 0.5,
            stand_s: 1.0,
            start_ramp_s: 1.5,
            z_hand_m: 1.1,
            z_hand_sd_m: 0.05,
            bounce_ms2: 3.5,
            bounce_h2: 0.3,
            sway_m: 0.02,
            surge: 0.05,
            lateral_sd_m: 0.2,
            lateral_tau_s: 8.0,
            pose: Pose::SurveyFlat,
            hand_held: HandHeldParams::default(),
            heading_offset_sd_deg: 5.0,
            heading_drift_sd_deg: 3.0,
            heading_drift_tau_s: 5.0,
            pitch_wobble_deg: 2.5,
            roll_wobble_deg: 0.9,
            yaw_wobble_deg: 2.2,
            regrips_per_min: 0.85,
        }
    }
}

impl WalkParams {
    /// The re-grips of a walk of `duration` s, from the end of its start on.
    fn regrips(&self, duration: f64, rng: &mut SimRng) -> Vec<Regrip> {
        regrips(
            self.regrips_per_min,
            self.stand_s + self.start_ramp_s,
            duration,
            rng,
        )
    }

    /// Checks the ranges; errors name the key (`walk.<name>`).
    pub fn validate(&self) -> Result<()> {
        let check = Checks("walk.");
        let r = self.speed_range_ms;
        if !(r[0] >= 0.2 && r[0] <= r[1] && r[1] <= 3.0) {
            return check.bad("speed_range_ms", "must be [min, max] within 0.2-3 m/s");
        }
        if !(r[0]..=r[1]).contains(&self.speed_mean_ms) || !(0.0..=1.0).contains(&self.speed_sd_ms)
        {
            return check.bad(
                "speed_mean_ms",
                "mean must lie in speed_range_ms, sd 0-1 m/s",
            );
        }
        if !(1.0..=3.0).contains(&self.cadence_mean_hz)
            || !(0.0..=0.5).contains(&self.cadence_sd_hz)
        {
            return check.bad("cadence_mean_hz", "mean must be 1-3 Hz, sd 0-0.5 Hz");
        }
        within!(check, self.turn_k, 0.3..=3.0, "")?;
        within!(check, self.corner_radius_m, 0.3..=2.0, " m")?;
        within!(check, self.accel_limit_ms2, 0.1..=3.0, " m/s²")?;
        if !(0.0..=60.0).contains(&self.stand_s) || !(0.2..=10.0).contains(&self.start_ramp_s) {
            return check.bad("stand_s", "stand_s 0-60 s, start_ramp_s 0.2-10 s");
        }
        if !(0.5..=2.0).contains(&self.z_hand_m) || !(0.0..=0.2).contains(&self.z_hand_sd_m) {
            return check.bad("z_hand_m", "z_hand_m 0.5-2 m, z_hand_sd_m 0-0.2 m");
        }
        if !(0.0..=10.0).contains(&self.bounce_ms2) || !(0.0..=1.0).contains(&self.bounce_h2) {
            return check.bad("bounce_ms2", "bounce 0-10 m/s², second harmonic 0-1");
        }
        if !(0.0..=0.1).contains(&self.sway_m) || !(0.0..=0.3).contains(&self.surge) {
            return check.bad("sway_m", "sway 0-0.1 m, surge 0-0.3");
        }
        if !(0.0..=1.0).contains(&self.lateral_sd_m) || !(0.5..=100.0).contains(&self.lateral_tau_s)
        {
            return check.bad("lateral_sd_m", "lateral sd 0-1 m, tau 0.5-100 s");
        }
        for (k, v) in [
            ("heading_offset_sd_deg", self.heading_offset_sd_deg),
            ("heading_drift_sd_deg", self.heading_drift_sd_deg),
            ("pitch_wobble_deg", self.pitch_wobble_deg),
            ("roll_wobble_deg", self.roll_wobble_deg),
            ("yaw_wobble_deg", self.yaw_wobble_deg),
        ] {
            check.within(k, v, 0.0..=30.0, "°")?;
        }
        within!(check, self.heading_drift_tau_s, 0.5..=100.0, " s")?;
        within!(check, self.regrips_per_min, 0.0..=10.0, " per minute")?;
        self.hand_held.validate()
    }
}

/// The true motion of the phone at the output rate (50 Hz).
#[derive(Debug, Clone, PartialEq)]
pub struct WalkTruth {
    /// Phone position (world ENU), metres.
    pub pos_m: Vec<Vector3<f64>>,
    /// Attitude, world from device.
    pub world_from_device: Vec<UnitQuaternion<f64>>,
    /// Specific force in the device frame, m/s².
    pub specific_force_ms2: Vec<Vector3<f64>>,
    /// Body rates in the device frame, rad/s.
    pub body_rate_rads: Vec<Vector3<f64>>,
    /// Cruise speed of the walker, m/s.
    pub cruise_speed_ms: f64,
    /// Cadence, Hz.
    pub cadence_hz: f64,
}

/// Internal time step, seconds (100 Hz).
const H: f64 = 0.01;

/// Simulates one walk of `n_out` samples at 50 Hz in `building`, on a random route.
///
/// Steps (and the order of the random draws): the walker's cruise speed and cadence, a
/// route, the speed profile along it, the per-walk hand constants (`Gait`), the re-grips,
/// the 100 Hz trajectory, then the inertial signals averaged to 50 Hz.
pub fn simulate(
    building: &Building,
    p: &WalkParams,
    n_out: usize,
    rng: &mut SimRng,
) -> Result<WalkTruth> {
    let (v_cruise, f) = walker(p, rng);
    let n_int = 2 * n_out + 2;
    let duration = n_int as f64 * H;
    let line = CentreLine::from_polyline(
        &route(building, duration * v_cruise * 1.2 + 20.0, rng)?,
        p.corner_radius_m,
    );
    let speed = SpeedProfile::new(&line, v_cruise, p);
    let gait = Gait::draw(building, p, f, None, rng);
    let regrips = p.regrips(duration, rng);
    let (pos, att) = trajectory(
        &line,
        &speed,
        &gait,
        &regrips,
        p,
        Length::Samples(n_int),
        rng,
    );
    Ok(inertial_at_50_hz(&pos, &att, n_out, v_cruise, f))
}

/// Distance over which a walk along a fixed path slows to a stop at its end, metres.
pub const STOP_M: f64 = 2.0;

/// Simulates one walk along the fixed polyline `path` (metres, at least two points on the
/// corridor axes) from its first to its last point: the walker stands, starts, walks the
/// path and slows to a stop over its last [`STOP_M`] metres; the walk ends when the speed
/// is down to 5 % (about 0.3 m before the last point), so its length follows from the
/// walker's speed. `heading_offset_rad`, when given, replaces the per-walk heading offset
/// (the offset of a device, constant over its walks). Draws as [`simulate`], without the
/// route.
///
/// ```
/// use magcore::synth::{Building, BuildingParams, SimRng, WalkParams, walk};
/// use rand::SeedableRng;
/// let b = Building::generate("b", &BuildingParams::default(), &mut SimRng::seed_from_u64(1)).unwrap();
/// let c = &b.corridors[0];
/// let path = [b.nodes[c.a], b.nodes[c.b]];
/// let w = walk::simulate_path(&b, &WalkParams::default(), &path, None, &mut SimRng::seed_from_u64(2)).unwrap();
/// let end = w.pos_m.last().unwrap();
/// assert!((end.x - path[1][0]).hypot(end.y - path[1][1]) < 1.0);
/// ```
pub fn simulate_path(
    building: &Building,
    p: &WalkParams,
    path: &[[f64; 2]],
    heading_offset_rad: Option<f64>,
    rng: &mut SimRng,
) -> Result<WalkTruth> {
    if path.len() < 2 {
        return Err(Error::data("", "a survey path needs at least two points"));
    }
    let pts: Vec<Vector2<f64>> = path.iter().map(|q| Vector2::new(q[0], q[1])).collect();
    let (v_cruise, f) = walker(p, rng);
    let line = CentreLine::from_polyline(&pts, p.corner_radius_m);
    let speed = SpeedProfile::new(&line, v_cruise, p);
    let walking_s: f64 = speed.v.iter().map(|v| SpeedProfile::DS / v.max(0.1)).sum();
    let duration = p.stand_s + p.start_ramp_s + walking_s + 10.0 * STOP_M / v_cruise;
    let gait = Gait::draw(building, p, f, heading_offset_rad, rng);
    let regrips = p.regrips(duration, rng);
    let max = (duration / H).ceil() as usize + 2;
    let (pos, att) = trajectory(&line, &speed, &gait, &regrips, p, Length::PathEnd(max), rng);
    let n_out = pos.len().saturating_sub(2) / 2;
    if n_out < 2 {
        return Err(Error::data("", "survey path too short to walk"));
    }
    Ok(inertial_at_50_hz(&pos, &att, n_out, v_cruise, f))
}

/// The walker's cruise speed (m/s) and cadence (Hz).
fn walker(p: &WalkParams, rng: &mut SimRng) -> (f64, f64) {
    let v_cruise = (p.speed_mean_ms + p.speed_sd_ms * gauss(rng))
        .clamp(p.speed_range_ms[0], p.speed_range_ms[1]);
    let f = (p.cadence_mean_hz + p.cadence_sd_hz * gauss(rng))
        .clamp(p.cadence_mean_hz - 0.3, p.cadence_mean_hz + 0.3);
    (v_cruise, f)
}

/// How long the 100 Hz trajectory runs.
#[derive(Clone, Copy)]
enum Length {
    /// Exactly this many samples (a random route longer than the walk).
    Samples(usize),
    /// To the end of the line (slowing over [`STOP_M`]), at most this many samples.
    PathEnd(usize),
}

/// The walking speed over arc length: the turn law, then acceleration-limited both ways,
/// then a ±0.5 m moving average; sampled every [`SpeedProfile::DS`] metres.
struct SpeedProfile {
    v: Vec<f64>,
}

impl SpeedProfile {
    /// Arc-length step, metres.
    const DS: f64 = 0.05;

    fn new(line: &CentreLine, v_cruise: f64, p: &WalkParams) -> SpeedProfile {
        let ds = Self::DS;
        let ns = (line.total / ds).ceil() as usize + 1;
        let mut cursor = 0;
        let mut vmax: Vec<f64> = (0..ns)
            .map(|i| {
                let (_, _, r) = line.at(i as f64 * ds, &mut cursor);
                if r.is_finite() {
                    v_cruise.min(p.turn_k * r.cbrt())
                } else {
                    v_cruise
                }
            })
            .collect();
        let a2 = 2.0 * p.accel_limit_ms2 * ds;
        for i in 1..ns {
            vmax[i] = vmax[i].min((vmax[i - 1] * vmax[i - 1] + a2).sqrt());
        }
        for i in (0..ns - 1).rev() {
            vmax[i] = vmax[i].min((vmax[i + 1] * vmax[i + 1] + a2).sqrt());
        }
        let w = 10; // ±0.5 m moving average
        let mut prefix = vec![0.0; ns + 1];
        for i in 0..ns {
            prefix[i + 1] = prefix[i] + vmax[i];
        }
        let v = (0..ns)
            .map(|i| {
                let (lo, hi) = (i.saturating_sub(w), (i + w + 1).min(ns));
                (prefix[hi] - prefix[lo]) / (hi - lo) as f64
            })
            .collect();
        SpeedProfile { v }
    }

    /// Speed at arc length `s` metres (linear between samples), m/s.
    fn at(&self, s: f64) -> f64 {
        let ns = self.v.len();
        let x = (s / Self::DS).clamp(0.0, (ns - 1) as f64);
        let i = (x.floor() as usize).min(ns.saturating_sub(2));
        let u = x - i as f64;
        if ns < 2 {
            self.v[0]
        } else {
            self.v[i] * (1.0 - u) + self.v[i + 1] * u
        }
    }
}

/// The per-walk constants of the walker and the hand.
struct Gait {
    /// Cadence, Hz.
    f: f64,
    /// Largest lateral offset from the centre line, metres.
    d_max: f64,
    /// Phone height, metres.
    z_hand: f64,
    /// Bounce amplitude, metres.
    a_z: f64,
    /// Phases of the sway, bounce harmonic, surge, pitch, roll and yaw wobbles, radians.
    ph_l: f64,
    ph_2: f64,
    ph_f: f64,
    ph_p: f64,
    ph_r: f64,
    ph_y: f64,
    /// Lateral offset at the start, metres.
    lat0: f64,
    /// Pose tilt and heading offset, radians.
    pitch0: f64,
    roll0: f64,
    yaw0: f64,
    /// Wobble amplitudes, radians.
    a_p: f64,
    a_r: f64,
    a_y: f64,
    /// The slow pitch and roll drift of [`Pose::HandHeld`].
    hold: Option<HandDrift>,
}

impl Gait {
    /// Draws the constants; `heading_offset`, when given, replaces the drawn heading offset
    /// (radians; the draw still happens, so the other draws do not move).
    fn draw(
        building: &Building,
        p: &WalkParams,
        f: f64,
        heading_offset: Option<f64>,
        rng: &mut SimRng,
    ) -> Gait {
        let tau = std::f64::consts::TAU;
        let w_min = building.min_width_m();
        let d_max = (0.5 * w_min - 0.3 * p.corner_radius_m - 0.2 - p.sway_m).max(0.0);
        let z_hand = p.z_hand_m
            + (p.z_hand_sd_m * gauss(rng)).clamp(-2.0 * p.z_hand_sd_m, 2.0 * p.z_hand_sd_m);
        let a_z = (p.bounce_ms2 * uniform(rng, [0.8, 1.2])) / (tau * f).powi(2);
        let [ph_l, ph_2, ph_f, ph_p, ph_r, ph_y] = [(); 6].map(|_| tau * rng.random::<f64>());
        let lat0 = p.lateral_sd_m * gauss(rng);
        let (pitch0, roll0) = match p.pose {
            Pose::SurveyFlat => (
                (3.7 + 1.5 * gauss(rng)) * DEG,
                (-3.3 + 1.5 * gauss(rng)) * DEG,
            ),
            Pose::Reading => (
                (30.0 + 10.0 * gauss(rng)).clamp(10.0, 50.0) * DEG,
                3.0 * gauss(rng) * DEG,
            ),
            Pose::HandHeld => p.hand_held.draw_walk(rng),
        };
        let yaw0 = p.heading_offset_sd_deg * DEG * gauss(rng);
        let yaw0 = heading_offset.unwrap_or(yaw0);
        let roll_rms = match p.pose {
            Pose::HandHeld => p.roll_wobble_deg.hypot(p.hand_held.step_sway_deg),
            _ => p.roll_wobble_deg,
        };
        let amp = |rms: f64, rng: &mut SimRng| {
            rms * DEG * std::f64::consts::SQRT_2 * uniform(rng, [0.7, 1.3])
        };
        let a_p = amp(p.pitch_wobble_deg, rng);
        let a_r = amp(roll_rms, rng);
        let a_y = amp(p.yaw_wobble_deg, rng);
        let hold = (p.pose == Pose::HandHeld).then(|| HandDrift::new(&p.hand_held, rng));
        Gait {
            f,
            d_max,
            z_hand,
            a_z,
            ph_l,
            ph_2,
            ph_f,
            ph_p,
            ph_r,
            ph_y,
            lat0,
            pitch0,
            roll0,
            yaw0,
            a_p,
            a_r,
            a_y,
            hold,
        }
    }
}

/// The 100 Hz trajectory (from t = -H, as long as `length` says): positions and attitudes
/// by formula. The lateral offset and the heading drift are smooth OU-like processes (sums
/// of random sinusoids), so that their derivatives stay physical. To the end of the line,
/// every motion fades out with the speed over the last [`STOP_M`] metres.
fn trajectory(
    line: &CentreLine,
    speed: &SpeedProfile,
    g: &Gait,
    regrips: &[Regrip],
    p: &WalkParams,
    length: Length,
    rng: &mut SimRng,
) -> (Vec<Vector3<f64>>, Vec<UnitQuaternion<f64>>) {
    let (n_int, to_end) = match length {
        Length::Samples(n) => (n, false),
        Length::PathEnd(n) => (n, true),
    };
    let (tau, pi, f) = (std::f64::consts::TAU, std::f64::consts::PI, g.f);
    let lateral_drift = SmoothNoise::new(p.lateral_sd_m, p.lateral_tau_s, rng);
    let heading_drift = SmoothNoise::new(p.heading_drift_sd_deg * DEG, p.heading_drift_tau_s, rng);
    let mut s = 0.0;
    let mut cursor = 0;
    let (_, t0, _) = line.at(0.0, &mut cursor);
    let mut heading = Heading::new(t0.y.atan2(t0.x));
    let mut pos = Vec::with_capacity(n_int);
    let mut att = Vec::with_capacity(n_int);
    for k in 0..n_int {
        let t = (k as f64 - 1.0) * H;
        let mut env = ramp((t - p.stand_s) / p.start_ramp_s);
        if to_end {
            let stopping = ramp((line.total - s) / STOP_M);
            if stopping < 0.05 && k % 2 == 0 {
                break;
            }
            env *= stopping;
        }
        let (c, tan, _) = line.at(s, &mut cursor);
        let nrm = Vector2::new(-tan.y, tan.x);
        let lat_ou = lateral_drift.at(t) - lateral_drift.at(0.0);
        let d_soft = if g.d_max > 0.0 {
            g.d_max * ((g.lat0 + env * lat_ou) / g.d_max).tanh()
        } else {
            0.0
        };
        let lateral = d_soft + env * p.sway_m * (pi * f * t + g.ph_l).sin();
        let xy = c + nrm * lateral;
        let z = g.z_hand
            + env
                * g.a_z
                * ((tau * f * t).sin() + p.bounce_h2 * (2.0 * tau * f * t + g.ph_2).sin());
        pos.push(Vector3::new(xy.x, xy.y, z));
        let psi = heading.follow(tan.y.atan2(tan.x));
        let (mut rg_p, mut rg_r) = (0.0, 0.0);
        for r in regrips {
            if t >= r.t0 && t <= r.t0 + r.rise + r.hold + r.fall {
                let u = r.at(t);
                rg_p += r.pitch * u;
                rg_r += r.roll * u;
            }
        }
        let yaw = psi - std::f64::consts::FRAC_PI_2
            + g.yaw0
            + heading_drift.at(t)
            + env * g.a_y * (pi * f * t + g.ph_y).sin();
        let (hold_p, hold_r) = g.hold.as_ref().map_or((0.0, 0.0), |h| h.at(t));
        let pitch = g.pitch0 + hold_p + rg_p + env * g.a_p * (tau * f * t + g.ph_p).sin();
        let roll = g.roll0 + hold_r + rg_r + env * g.a_r * (pi * f * t + g.ph_r).sin();
        let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), pitch)
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), roll);
        att.push(q);
        // Advance.
        let v = env * speed.at(s) * (1.0 + env * p.surge * (tau * f * t + g.ph_f).sin());
        s += v * H;
    }
    (pos, att)
}

/// The walker's heading: the path tangent's direction, unwrapped and lagged by 0.25 s so
/// that the yaw rate is continuous.
struct Heading {
    psi: f64,
    path_prev: f64,
    path_unwrapped: f64,
}

impl Heading {
    fn new(psi: f64) -> Heading {
        Heading {
            psi,
            path_prev: psi,
            path_unwrapped: psi,
        }
    }

    /// One step towards the tangent direction `psi_path` (radians); returns the heading.
    fn follow(&mut self, psi_path: f64) -> f64 {
        let pi = std::f64::consts::PI;
        let mut dpsi = psi_path - self.path_prev;
        dpsi = (dpsi + pi).rem_euclid(std::f64::consts::TAU) - pi;
        self.path_unwrapped += dpsi;
        self.path_prev = psi_path;
        self.psi += (self.path_unwrapped - self.psi) * (H / 0.25);
        self.psi
    }
}

/// Inertial signals at 100 Hz (interior samples: second difference of the positions, first
/// difference of the attitudes), then pairs of samples averaged to `n_out` at 50 Hz.
fn inertial_at_50_hz(
    pos: &[Vector3<f64>],
    att: &[UnitQuaternion<f64>],
    n_out: usize,
    cruise_speed_ms: f64,
    cadence_hz: f64,
) -> WalkTruth {
    let g_w = Vector3::new(0.0, 0.0, -GRAVITY_MS2);
    let mut out = WalkTruth {
        pos_m: Vec::with_capacity(n_out),
        world_from_device: Vec::with_capacity(n_out),
        specific_force_ms2: Vec::with_capacity(n_out),
        body_rate_rads: Vec::with_capacity(n_out),
        cruise_speed_ms,
        cadence_hz,
    };
    let inertial = |k: usize| {
        let a_w = (pos[k + 1] - pos[k] * 2.0 + pos[k - 1]) / (H * H);
        let f_b = att[k].inverse_transform_vector(&(a_w - g_w));
        let dq = att[k - 1].inverse() * att[k + 1];
        let w_b = dq.scaled_axis() / (2.0 * H);
        (f_b, w_b)
    };
    for j in 0..n_out {
        let (ka, kb) = (2 * j + 1, 2 * j + 2);
        let (fa, wa) = inertial(ka);
        let (fb, wb) = inertial(kb);
        out.pos_m.push((pos[ka] + pos[kb]) * 0.5);
        out.world_from_device.push(att[ka].nlerp(&att[kb], 0.5));
        out.specific_force_ms2.push((fa + fb) * 0.5);
        out.body_rate_rads.push((wa + wb) * 0.5);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn walk(n: usize, seed: u64) -> (Building, WalkTruth) {
        let b = Building::for_tests(5);
        let w = simulate(
            &b,
            &WalkParams::default(),
            n,
            &mut SimRng::seed_from_u64(seed),
        )
        .unwrap();
        (b, w)
    }

    #[test]
    fn walker_stays_inside_the_corridors() {
        let (b, w) = walk(4000, 9);
        for p in &w.pos_m {
            assert!(
                b.contains([p.x, p.y]),
                "{p:?} outside corridors (wall distance {})",
                b.wall_distance([p.x, p.y])
            );
        }
        assert!(w.pos_m.iter().all(|p| (0.95..1.35).contains(&p.z)));
    }

    #[test]
    fn standing_walker_feels_only_gravity() {
        let (_, w) = walk(100, 2);
        for k in 2..40 {
            let f = w.specific_force_ms2[k];
            let up = w.world_from_device[k].inverse_transform_vector(&Vector3::new(
                0.0,
                0.0,
                GRAVITY_MS2,
            ));
            assert!((f - up).norm() < 1e-6, "sample {k}: {f:?} vs {up:?}");
        }
    }

    #[test]
    fn gyro_integrates_to_the_attitude() {
        let (_, w) = walk(3000, 4);
        let mut q = w.world_from_device[0];
        let mut worst: f64 = 0.0;
        for k in 1..w.pos_m.len() {
            let om = (w.body_rate_rads[k - 1] + w.body_rate_rads[k]) * 0.5;
            q *= UnitQuaternion::from_scaled_axis(om * 0.02);
            worst = worst.max(q.angle_to(&w.world_from_device[k]));
        }
        assert!(
            worst < 2.0_f64.to_radians(),
            "drift {} deg",
            worst.to_degrees()
        );
    }

    #[test]
    fn walk_speed_and_cadence_are_pedestrian() {
        let (_, w) = walk(4500, 6);
        let dist: f64 = w
            .pos_m
            .windows(2)
            .map(|p| (p[1].xy() - p[0].xy()).norm())
            .sum();
        let speed = dist / (4500.0 * 0.02);
        assert!((0.6..1.7).contains(&speed), "speed {speed}");
        assert!((1.5..2.2).contains(&w.cadence_hz));
    }
}
