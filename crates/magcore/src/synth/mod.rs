//! Synthetic buildings, magnetic fields and hand-held walks, standing in for MagPIE.
//!
//! [`generate`] builds a [`Building`] (corridor graph and steel), its [`Field`] (Earth field
//! plus a curl- and divergence-free anomaly), and `walks` hand-held walks recorded by a
//! simulated phone at 50 Hz. The physics and its numbers are in
//! `docs/synthetic-data-physics.md`; [`write_magpie`] writes the result in MagPIE's layout.
//!
//! Presets (measured with their default seeds, generator version 1):
//!
//! | preset | footprint | corridor network | walks | data | steel dipoles | |B| mean / σ / 1/e length |
//! |---|---|---|---|---|---|---|
//! | `sim-csl` | 40 x 25 m | 175 m | 24 x 60-90 s | 29.9 min, 1.9 km | 177 | 53.3 / 4.8 µT / 3.3 m |
//! | `sim-talbot` | 70 x 40 m | 316 m | 28 x 60-90 s | 34.9 min, 2.2 km | 847 | 49.5 / 6.4 µT / 3.3 m |
//! | `sim-loomis` | 110 x 60 m | 592 m | 30 x 75-105 s | 44.4 min, 2.9 km | 1257 | 55.0 / 5.1 µT / 3.2 m |
//!
//! Generation takes about 1.5 s (`sim-csl`) to 3 s (`sim-loomis`) in release on 2 busy
//! cores: walks run in parallel threads (each walk has its own RNG stream, so the result does
//! not depend on the thread count), and the exact analytic field (512 features + the dipoles,
//! 10-30 µs per point) is evaluated at 25 Hz along each walk and Catmull-Rom interpolated to
//! 50 Hz ([`SynthConfig::field_eval_stride`], error below 0.01 µT).
//!
//! Each trace has `meta.dataset = "synth"`, `meta.building` = the config name,
//! `meta.platform = "handheld"`, `meta.trial` = the walk index, 50 Hz, the true position
//! (`pos_m`, `z_m`) and the true attitude (`world_from_device`).
//!
//! ```
//! use magcore::synth::{generate, Preset};
//! let mut cfg = Preset::SimCsl.config();
//! cfg.walks = 2;
//! cfg.walk_duration_s = [10.0, 10.0];
//! let data = generate(&cfg, 1).unwrap();
//! assert_eq!(data.traces.len(), 2);
//! assert_eq!(data.traces[0].len(), 500);
//! ```
use nalgebra::Vector3;
use rand::RngExt;

use crate::error::{Error, Result};
use crate::trace::{DatasetKind, Trace, TraceMeta};
use survey::{Device, Survey};

mod attitude;
pub mod building;
mod checks;
pub mod config;
pub mod field;
pub mod field_level;
pub mod field_sources;
pub mod field_stats;
mod harmonic;
pub mod hold;
pub mod magpie_writer;
pub mod presets;
mod random;
mod route;
pub mod sensor;
pub mod survey;
pub mod walk;

/// Kept here too for callers of the simulator; the type lives with the trace metadata.
pub use crate::trace::SurveyTrial;
pub use attitude::{HandHeldParams, Pose};
pub use building::{Building, BuildingParams, Corridor};
pub use config::SynthConfig;
pub use field::{Dipole, FeatureScale, Field, FieldParams};
pub use field_level::FieldLevel;
pub use field_sources::{Cabinets, Conduits, Doors, Lockers, Rebar};
pub use field_stats::{CorridorStats, SeriesStats, along_corridors};
pub use hold::{Hold, HoldAngles, HoldStats};
pub use magpie_writer::write_magpie;
pub use presets::Preset;
pub use sensor::{InertialSensorParams, MagSensorParams, SensorModel, SensorParams};
pub use survey::SurveyParams;
pub use walk::{WalkParams, WalkTruth};

/// Version of the generator: bumped whenever the same config and seed give different data.
pub const GENERATOR_VERSION: u32 = 1;

/// Output sample rate, Hz.
pub const RATE_HZ: f64 = 50.0;

pub use random::SimRng;
pub(crate) use random::stream;

/// A generated data set.
#[derive(Debug, Clone)]
pub struct SynthData {
    /// The configuration used.
    pub config: SynthConfig,
    /// The seed used.
    pub seed: u64,
    /// The building.
    pub building: Building,
    /// The magnetic field of the building.
    pub field: Field,
    /// One trace per walk, in walk order.
    pub traces: Vec<Trace>,
}

impl SynthData {
    /// The magnetic field (static part).
    pub fn field(&self) -> &Field {
        &self.field
    }
}

/// Generates the data set of `cfg` with `seed` (deterministic: same inputs, same data).
pub fn generate(cfg: &SynthConfig, seed: u64) -> Result<SynthData> {
    cfg.validate()?;
    let building = Building::generate(&cfg.name, &cfg.building, &mut stream(seed, 1))?;
    let field = Field::new(&cfg.field, &building, &mut stream(seed, 2))?;
    let slots = match &cfg.survey {
        None => parallel_map(cfg.walks, 4, |i| {
            walk_trace(cfg, &building, &field, seed, i)
        }),
        Some(params) => {
            let survey = Survey::plan(params, &cfg.walk, &building, &mut stream(seed, 3))?;
            let devices: Vec<Device> = (0..params.devices)
                .map(|d| {
                    let rng = &mut stream(seed, 500 + d as u64);
                    Device::draw(&cfg.sensor, cfg.ideal_sensors, &cfg.walk, rng)
                })
                .collect();
            let world = World {
                cfg,
                building: &building,
                field: &field,
                seed,
            };
            parallel_map(survey.trials.len(), 4, |i| {
                survey_trace(&world, &survey, &devices, i)
            })
        }
    };
    let mut traces = Vec::with_capacity(slots.len());
    for (i, s) in slots.into_iter().enumerate() {
        match s {
            Some(r) => traces.push(r?),
            None => return Err(Error::data("", format!("walk {i} was not simulated"))),
        }
    }
    let minutes: f64 = traces.iter().map(|t| t.duration_s()).sum::<f64>() / 60.0;
    let walks = traces.len();
    tracing::info!(building = %cfg.name, seed, walks, minutes, "synthetic data generated");
    Ok(SynthData {
        config: cfg.clone(),
        seed,
        building,
        field,
        traces,
    })
}

/// `f(0), ..., f(n - 1)` in index order, computed on up to `max_threads` threads (thread `t`
/// takes `t`, `t + threads`, ...); `None` where a thread panicked (logged). Each result
/// depends only on its index, so the output does not depend on the thread count.
pub(crate) fn parallel_map<T: Send>(
    n: usize,
    max_threads: usize,
    f: impl Fn(usize) -> T + Sync,
) -> Vec<Option<T>> {
    let threads = std::thread::available_parallelism()
        .map(|t| t.get())
        .unwrap_or(1)
        .clamp(1, max_threads.max(1))
        .min(n);
    let mut slots: Vec<Option<T>> = (0..n).map(|_| None).collect();
    std::thread::scope(|scope| {
        let f = &f;
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                scope.spawn(move || {
                    (t..n)
                        .step_by(threads)
                        .map(|i| (i, f(i)))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        for h in handles {
            match h.join() {
                Ok(results) => {
                    for (i, r) in results {
                        slots[i] = Some(r);
                    }
                }
                Err(_) => tracing::error!("a simulator thread panicked"),
            }
        }
    });
    slots
}

/// The field of `session` (`None`: the static field) along `pos`: exact at every
/// `stride`-th sample, Catmull-Rom interpolated in between (exact everywhere for
/// `stride <= 1`).
pub(crate) fn field_along(
    field: &Field,
    pos: &[Vector3<f64>],
    session: Option<usize>,
    stride: usize,
) -> Vec<Vector3<f64>> {
    let at = |p: Vector3<f64>| match session {
        Some(s) => field.b_ut_session(p, s),
        None => field.b_ut(p),
    };
    let n = pos.len();
    if stride <= 1 || n < 2 * stride + 2 {
        return pos.iter().map(|p| at(*p)).collect();
    }
    let knots: Vec<Vector3<f64>> = (0..n).step_by(stride).map(|i| at(pos[i])).collect();
    let last = (knots.len() - 1) * stride;
    let knot = |j: isize| -> Vector3<f64> {
        let m = knots.len() as isize;
        if j < 0 {
            knots[0] * 2.0 - knots[1]
        } else if j >= m {
            knots[(m - 1) as usize] * 2.0 - knots[(m - 2) as usize]
        } else {
            knots[j as usize]
        }
    };
    let mut out = Vec::with_capacity(n);
    for (i, p) in pos.iter().enumerate() {
        if i > last {
            out.push(at(*p));
            continue;
        }
        let (j, r) = ((i / stride) as isize, i % stride);
        if r == 0 {
            out.push(knots[j as usize]);
            continue;
        }
        let u = r as f64 / stride as f64;
        let (p0, p1, p2, p3) = (knot(j - 1), knot(j), knot(j + 1), knot(j + 2));
        let (u2, u3) = (u * u, u * u * u);
        out.push(
            (p1 * 2.0
                + (p2 - p0) * u
                + (p0 * 2.0 - p1 * 5.0 + p2 * 4.0 - p3) * u2
                + (p1 * 3.0 - p0 - p2 * 3.0 + p3) * u3)
                * 0.5,
        );
    }
    out
}

/// What every walk of a data set shares.
struct World<'a> {
    cfg: &'a SynthConfig,
    building: &'a Building,
    field: &'a Field,
    seed: u64,
}

/// Who walked a trace, and in which live-load session (`None`: the static field).
struct Walker<'a> {
    trial: String,
    device: String,
    sensor: &'a SensorModel,
    session: Option<usize>,
}

/// Simulates walk `i` (a random route) and records it with the phone's sensors.
fn walk_trace(
    cfg: &SynthConfig,
    building: &Building,
    field: &Field,
    seed: u64,
    i: usize,
) -> Result<Trace> {
    let mut rng = stream(seed, 1000 + i as u64);
    let [d0, d1] = cfg.walk_duration_s;
    let duration = d0 + (d1 - d0) * rng.random::<f64>();
    let n_out = (duration * RATE_HZ).round() as usize;
    let truth = walk::simulate(building, &cfg.walk, n_out, &mut rng)?;
    let sensor = SensorModel::draw(&cfg.sensor, cfg.ideal_sensors, &mut rng);
    let sessions = field.sessions();
    let session = if sessions > 0 {
        i * sessions / cfg.walks.max(1)
    } else {
        0
    };
    let device = match cfg.ideal_sensors {
        true => "simulated ideal phone",
        false => "simulated phone",
    };
    let world = World {
        cfg,
        building,
        field,
        seed,
    };
    let walker = Walker {
        trial: i.to_string(),
        device: device.to_string(),
        sensor: &sensor,
        session: Some(session),
    };
    record(&world, &walker, &truth, &mut rng)
}

/// Simulates trial `i` of `survey` and records it with its device's sensors.
fn survey_trace(world: &World, survey: &Survey, devices: &[Device], i: usize) -> Result<Trace> {
    let mut rng = stream(world.seed, 1000 + i as u64);
    let planned = &survey.trials[i];
    let device = &devices[planned.device];
    let truth = walk::simulate_path(
        world.building,
        &world.cfg.walk,
        &survey.polyline(&planned.trial),
        Some(device.heading_offset_rad),
        &mut rng,
    )?;
    let ideal = if world.cfg.ideal_sensors {
        " ideal"
    } else {
        ""
    };
    let walker = Walker {
        trial: planned.trial.name(),
        device: format!("simulated{ideal} phone {}", planned.device),
        sensor: &device.sensor,
        session: planned.session,
    };
    record(world, &walker, &truth, &mut rng)
}

/// Records the walk `truth` with the walker's sensors (noise from `rng`) as a trace.
fn record(world: &World, walker: &Walker, truth: &WalkTruth, rng: &mut SimRng) -> Result<Trace> {
    let World {
        cfg,
        building,
        field,
        seed,
    } = *world;
    let n_out = truth.pos_m.len();
    let b_world = field_along(field, &truth.pos_m, walker.session, cfg.field_eval_stride);
    let mut mag = Vec::with_capacity(n_out);
    let mut acc = Vec::with_capacity(n_out);
    let mut gyro = Vec::with_capacity(n_out);
    let sensor = walker.sensor;
    for (k, (q, b_w)) in truth.world_from_device.iter().zip(&b_world).enumerate() {
        mag.push(sensor.magnetometer(q.inverse_transform_vector(b_w), rng));
        acc.push(sensor.accelerometer(truth.specific_force_ms2[k], rng));
        gyro.push(sensor.gyroscope(truth.body_rate_rads[k], rng));
    }
    let live = match walker.session {
        Some(s) if field.sessions() > 0 => {
            building.live_loads.get(s).is_some_and(|l| !l.is_empty())
        }
        _ => false,
    };
    let meta = TraceMeta {
        dataset: DatasetKind::Synth,
        building: cfg.name.clone(),
        trial: walker.trial.clone(),
        platform: "handheld".to_string(),
        device: Some(walker.device.clone()),
        live_loads: Some(live),
        source: format!("synth:{}:seed={seed}:v{GENERATOR_VERSION}", cfg.name),
        units: "mag=uT accel=m/s2 gyro=rad/s time=s".to_string(),
        ..Default::default()
    };
    let trace = Trace {
        meta,
        rate_hz: RATE_HZ,
        t_s: (0..n_out).map(|k| k as f64 / RATE_HZ).collect(),
        mag_ut: mag,
        acc_ms2: acc,
        gyro_rads: Some(gyro),
        pos_m: Some(truth.pos_m.iter().map(|p| [p.x, p.y]).collect()),
        z_m: Some(truth.pos_m.iter().map(|p| p.z).collect()),
        world_from_device: Some(truth.world_from_device.clone()),
    };
    trace.validate()?;
    Ok(trace)
}

#[cfg(test)]
mod tests;
