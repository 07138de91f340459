//! [`Field`]: the magnetic flux density of a synthetic building, curl- and divergence-free in
//! the walking space (B = -grad φ with a harmonic φ).
//!
//! B = B0 (Earth, site) + building offset + random harmonic features (floor- and
//! ceiling-sourced, two length scales) + magnetic dipoles (steel columns as vertical chains,
//! elevators, stairs, radiators) + optional live loads per session. See
//! `docs/synthetic-data-physics.md` §3 for the model and its numbers.
//!
//! The sources beside the structure (doors and their frames, lockers, filing cabinets,
//! conduits, floor rebar; [`super::field_sources`]) are off by default, each on its own RNG
//! stream: the default field is the one of generator version 1, bit for bit.
use nalgebra::Vector3;
use rand::RngExt;
use serde::{Deserialize, Serialize};

use super::SimRng;
use super::building::Building;
use super::checks::{Checks, within};
use super::field_sources::{
    Cabinets, Conduits, Doors, Lockers, Rebar, Sources, Stream, sub_stream,
};
pub use super::harmonic::FeatureScale;
use super::harmonic::{Feature, calibrate, inclination_factor, k_min, scale_features};
use super::random::{gauss, uniform};
use crate::error::Result;

/// True when `v` is its type's default (the sources left out of a written config when off).
fn is_default<T: Default + PartialEq>(v: &T) -> bool {
    *v == T::default()
}

/// Parameters of the field model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FieldParams {
    /// Earth field in world ENU, µT (default Urbana IL, mid-2017, WMM2015v2).
    pub b0_enu_ut: [f64; 3],
    /// Reference height of the features (hand height), metres.
    pub z_ref_m: f64,
    /// Coarse features.
    pub coarse: FeatureScale,
    /// Fine features.
    pub fine: FeatureScale,
    /// Fraction of features sourced above the ceiling (the rest below the floor).
    pub ceiling_fraction: f64,
    /// Rescale each feature scale so that its σ measured along this building's corridor
    /// axes at `z_ref_m` equals the target (removes the sampling scatter of small buildings).
    pub calibrate_sigma: bool,
    /// Per-seed jitter of the coarse σ, ± µT (uniform).
    pub sigma_jitter_ut: f64,
    /// Building-wide offset, σ per axis, µT.
    pub offset_sigma_ut: f64,
    /// Ceiling height, metres (columns span floor to ceiling).
    pub ceiling_m: f64,
    /// Median induced moment of a column (pointing down), A·m².
    pub column_moment_am2: f64,
    /// Log-normal σ of the column moment.
    pub column_moment_log_sigma: f64,
    /// Dipoles per column chain.
    pub column_segments: usize,
    /// Remanent moment per column segment, σ per axis, A·m².
    pub column_remanent_am2: f64,
    /// Elevator shaft moment range, A·m² (3 dipoles share it).
    pub elevator_moment_am2: [f64; 2],
    /// Stair steel moment range, A·m² (3 dipoles share it).
    pub stair_moment_am2: [f64; 2],
    /// Radiator moment range, A·m².
    pub radiator_moment_am2: [f64; 2],
    /// Live-load moment range, A·m².
    pub live_load_moment_am2: [f64; 2],
    /// Office doors: hollow-metal frames and some steel leaves along the corridor walls
    /// (off by default; each source below is left out of a written config while it is at
    /// its default, so the configs, and the cache names made from them, of generator
    /// version 1 stay as they were).
    #[serde(skip_serializing_if = "is_default")]
    pub doors: Doors,
    /// Banks of steel lockers recessed into the corridor walls (off by default).
    #[serde(skip_serializing_if = "is_default")]
    pub lockers: Lockers,
    /// Steel filing cabinets in the rooms (off by default).
    #[serde(skip_serializing_if = "is_default")]
    pub cabinets: Cabinets,
    /// Steel conduits above the corridor ceilings (off by default).
    #[serde(skip_serializing_if = "is_default")]
    pub conduits: Conduits,
    /// Reinforcing steel of the floor slab (off by default).
    #[serde(skip_serializing_if = "is_default")]
    pub rebar: Rebar,
}

impl Default for FieldParams {
    fn default() -> Self {
        FieldParams {
            b0_enu_ut: [-1.09, 19.96, -48.98],
            z_ref_m: 1.1,
            coarse: FeatureScale {
                length_m: 2.5,
                sigma_ut: 5.0,
                count: 256,
            },
            fine: FeatureScale {
                length_m: 0.8,
                sigma_ut: 2.5,
                count: 256,
            },
            ceiling_fraction: 0.3,
            calibrate_sigma: true,
            sigma_jitter_ut: 1.0,
            offset_sigma_ut: 3.0,
            ceiling_m: 3.6,
            column_moment_am2: 300.0,
            column_moment_log_sigma: 0.4,
            column_segments: 12,
            column_remanent_am2: 30.0,
            elevator_moment_am2: [1000.0, 3000.0],
            stair_moment_am2: [100.0, 300.0],
            radiator_moment_am2: [5.0, 50.0],
            live_load_moment_am2: [10.0, 100.0],
            doors: Doors::default(),
            lockers: Lockers::default(),
            cabinets: Cabinets::default(),
            conduits: Conduits::default(),
            rebar: Rebar::default(),
        }
    }
}

impl FieldParams {
    /// Checks the ranges; errors name the key (`field.<name>`).
    pub fn validate(&self) -> Result<()> {
        let check = Checks("field.");
        if !self.b0_enu_ut.iter().all(|v| v.is_finite())
            || Vector3::from(self.b0_enu_ut).norm() > 200.0
        {
            return check.bad("b0_enu_ut", "must be finite with |B0| <= 200 µT");
        }
        within!(check, self.z_ref_m, 0.3..=3.0, " m")?;
        for (k, s) in [("coarse", &self.coarse), ("fine", &self.fine)] {
            check.within(&format!("{k}.length_m"), s.length_m, 0.1..=50.0, " m")?;
            check.within(&format!("{k}.sigma_ut"), s.sigma_ut, 0.0..=50.0, " µT")?;
            if s.count > 100_000 {
                return check.bad(&format!("{k}.count"), "must be at most 100000");
            }
        }
        within!(check, self.ceiling_fraction, 0.0..=1.0, "")?;
        if !(0.0..=10.0).contains(&self.sigma_jitter_ut)
            || self.sigma_jitter_ut > self.coarse.sigma_ut
        {
            return check.bad(
                "sigma_jitter_ut",
                "must be 0-10 µT and at most coarse.sigma_ut",
            );
        }
        within!(check, self.offset_sigma_ut, 0.0..=50.0, " µT")?;
        if !(2.0..=10.0).contains(&self.ceiling_m) || self.ceiling_m <= self.z_ref_m + 0.5 {
            return check.bad("ceiling_m", "must be 2-10 m and above z_ref_m + 0.5");
        }
        if !(0.0..=1e5).contains(&self.column_moment_am2)
            || !(0.0..=2.0).contains(&self.column_moment_log_sigma)
        {
            return check.bad("column_moment_am2", "moment 0-1e5 A·m², log sigma 0-2");
        }
        within!(check, self.column_segments, 1..=100, "")?;
        if !(0.0..=1e4).contains(&self.column_remanent_am2) {
            return check.bad("column_remanent_am2", "must be 0-1e4 A·m²");
        }
        for (k, r) in [
            ("elevator_moment_am2", self.elevator_moment_am2),
            ("stair_moment_am2", self.stair_moment_am2),
            ("radiator_moment_am2", self.radiator_moment_am2),
            ("live_load_moment_am2", self.live_load_moment_am2),
        ] {
            if !(r[0] >= 0.0 && r[0] <= r[1] && r[1] <= 1e5) {
                return check.bad(k, "must be [min, max] with 0 <= min <= max <= 1e5 A·m²");
            }
        }
        self.sources().validate()
    }

    /// The settings of the sources beside the structure.
    pub(crate) fn sources(&self) -> Sources<'_> {
        Sources {
            doors: &self.doors,
            lockers: &self.lockers,
            cabinets: &self.cabinets,
            conduits: &self.conduits,
            rebar: &self.rebar,
        }
    }
}

/// A point dipole.
#[derive(Debug, Clone, PartialEq)]
pub struct Dipole {
    /// Position (ENU), metres.
    pub pos: Vector3<f64>,
    /// Moment, A·m².
    pub moment: Vector3<f64>,
}

impl Dipole {
    /// Flux density at `p`, µT (µ0/4π = 1e-7 T·m/A).
    #[inline]
    pub fn b_ut(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let r = p - self.pos;
        let r2 = r.norm_squared();
        let inv_r = 1.0 / r2.sqrt();
        let inv_r3 = inv_r * inv_r * inv_r;
        let mr = self.moment.dot(&r) / r2;
        (r * (3.0 * mr) - self.moment) * (0.1 * inv_r3)
    }
}

/// The magnetic field of a building (static part plus live loads per session).
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    b0: Vector3<f64>,
    offset: Vector3<f64>,
    z_ref: f64,
    features: Vec<Feature>,
    dipoles: Vec<Dipole>,
    live: Vec<Vec<Dipole>>,
}

/// The random harmonic features of both scales (coarse σ jittered per seed), each scale
/// calibrated along the corridors when [`FieldParams::calibrate_sigma`] is set.
fn harmonic_features(params: &FieldParams, building: &Building, rng: &mut SimRng) -> Vec<Feature> {
    let b0 = Vector3::from(params.b0_enu_ut);
    let b0n = b0.norm().max(1e-9);
    let f_i = inclination_factor(b0);
    let k_min = k_min(building);
    let jitter = (2.0 * rng.random::<f64>() - 1.0) * params.sigma_jitter_ut;
    let mut features = Vec::new();
    for (scale, sigma) in [
        (&params.coarse, params.coarse.sigma_ut + jitter),
        (&params.fine, params.fine.sigma_ut),
    ] {
        if scale.count == 0 {
            continue;
        }
        let mut made = scale_features(scale, sigma, params.ceiling_fraction, k_min, f_i, rng);
        if params.calibrate_sigma {
            calibrate(&mut made, sigma, building, b0 / b0n, params.z_ref_m);
        }
        features.append(&mut made);
    }
    features
}

/// The floor rebar's features ([`FieldParams::rebar`], all floor-sourced), from their own
/// stream derived from `base`: σ|B| = `rebar.sigma_ut` at `rebar.z_ref_m` (calibrated there
/// when [`FieldParams::calibrate_sigma`] is set), re-referenced to the field's `z_ref_m`.
fn rebar_features(params: &FieldParams, building: &Building, base: &SimRng) -> Vec<Feature> {
    let r = &params.rebar;
    if r.count == 0 {
        return Vec::new();
    }
    let b0 = Vector3::from(params.b0_enu_ut);
    let scale = FeatureScale {
        length_m: r.length_m,
        sigma_ut: r.sigma_ut,
        count: r.count,
    };
    let rng = &mut sub_stream(base, Stream::Rebar);
    let f_i = inclination_factor(b0);
    let mut features = scale_features(&scale, r.sigma_ut, 0.0, k_min(building), f_i, rng);
    if params.calibrate_sigma {
        let b0_hat = b0 / b0.norm().max(1e-9);
        calibrate(&mut features, r.sigma_ut, building, b0_hat, r.z_ref_m);
    }
    // E = exp(decay·(z - z_r)) = exp(decay·(z - z_ref))·exp(decay·(z_ref - z_r)).
    for f in &mut features {
        let k = (f.decay * (params.z_ref_m - r.z_ref_m)).exp();
        f.ax *= k;
        f.ay *= k;
        f.az *= k;
        f.a *= k;
    }
    features
}

/// Each steel column as a vertical chain of [`FieldParams::column_segments`] dipoles: a
/// log-normal induced moment pointing down, shared by the chain, plus a remanent moment per
/// segment.
fn column_dipoles(params: &FieldParams, building: &Building, rng: &mut SimRng) -> Vec<Dipole> {
    let mut dipoles = Vec::new();
    let ns = params.column_segments;
    let dz = params.ceiling_m / ns as f64;
    for c in &building.columns {
        let m_ind = params.column_moment_am2 * (params.column_moment_log_sigma * gauss(rng)).exp();
        for s in 0..ns {
            let z = (s as f64 + 0.5) * dz;
            let rem = Vector3::new(gauss(rng), gauss(rng), gauss(rng)) * params.column_remanent_am2;
            dipoles.push(Dipole {
                pos: Vector3::new(c[0], c[1], z),
                moment: Vector3::new(0.0, 0.0, -m_ind / ns as f64) + rem,
            });
        }
    }
    dipoles
}

/// `k` dipoles sharing a total moment drawn from `range` (A·m², pointing mostly down),
/// scattered by `spread` metres around `at`, at heights drawn from `z` (elevators, stairs,
/// radiators).
fn cluster(
    rng: &mut SimRng,
    at: &[f64; 2],
    range: [f64; 2],
    k: usize,
    spread: f64,
    z: [f64; 2],
) -> Vec<Dipole> {
    let total = uniform(rng, range);
    (0..k)
        .map(|_| {
            let dir = Vector3::new(0.5 * gauss(rng), 0.5 * gauss(rng), -1.0 + 0.5 * gauss(rng));
            let moment = dir.normalize() * (total / k as f64);
            let pos = Vector3::new(
                at[0] + spread * gauss(rng),
                at[1] + spread * gauss(rng),
                uniform(rng, z),
            );
            Dipole { pos, moment }
        })
        .collect()
}

/// One session's live loads: a dipole of random direction and a moment drawn from `range`
/// at 0.5 m above each load's position.
fn live_load_dipoles(session: &[[f64; 2]], range: [f64; 2], rng: &mut SimRng) -> Vec<Dipole> {
    session
        .iter()
        .map(|p| {
            let dir = Vector3::new(gauss(rng), gauss(rng), gauss(rng));
            let moment = dir / dir.norm().max(1e-9) * uniform(rng, range);
            Dipole {
                pos: Vector3::new(p[0], p[1], 0.5),
                moment,
            }
        })
        .collect()
}

impl Field {
    /// Builds the field of `building` from `params` with `rng` (draws in this order: the
    /// harmonic features, the building offset, the columns, elevators, stairs, radiators,
    /// then the live loads). The sources of [`super::field_sources`] (doors, lockers,
    /// cabinets, conduits, rebar) draw from streams derived from `rng`'s state on entry,
    /// without advancing it; their dipoles follow the radiators', their features the fine
    /// ones.
    pub fn new(params: &FieldParams, building: &Building, rng: &mut SimRng) -> Result<Field> {
        params.validate()?;
        let base = rng.clone();
        let b0 = Vector3::from(params.b0_enu_ut);
        let mut features = harmonic_features(params, building, rng);
        features.extend(rebar_features(params, building, &base));
        let offset = Vector3::new(gauss(rng), gauss(rng), gauss(rng)) * params.offset_sigma_ut;
        let mut dipoles = column_dipoles(params, building, rng);
        for e in &building.elevators {
            dipoles.extend(cluster(
                rng,
                e,
                params.elevator_moment_am2,
                3,
                0.3,
                [0.5, 3.0],
            ));
        }
        for s in &building.stairs {
            dipoles.extend(cluster(rng, s, params.stair_moment_am2, 3, 0.3, [0.2, 3.0]));
        }
        for r in &building.radiators {
            dipoles.extend(cluster(
                rng,
                r,
                params.radiator_moment_am2,
                1,
                0.0,
                [0.4, 0.4],
            ));
        }
        dipoles.extend(params.sources().dipoles(building, b0, &base));
        let live = building
            .live_loads
            .iter()
            .map(|session| live_load_dipoles(session, params.live_load_moment_am2, rng))
            .collect();
        Ok(Field {
            b0,
            offset,
            z_ref: params.z_ref_m,
            features,
            dipoles,
            live,
        })
    }

    /// Earth field of the site, world ENU, µT.
    pub fn earth_ut(&self) -> Vector3<f64> {
        self.b0
    }

    /// Reference height of the harmonic features (the hand height their σ is set at),
    /// metres ([`FieldParams::z_ref_m`]).
    pub fn z_ref_m(&self) -> f64 {
        self.z_ref
    }

    /// Number of harmonic features and of static dipoles.
    pub fn sizes(&self) -> (usize, usize) {
        (self.features.len(), self.dipoles.len())
    }

    /// Static dipoles (columns, elevators, stairs, radiators, then the doors, lockers,
    /// cabinets and conduits when they are on).
    pub fn dipoles(&self) -> &[Dipole] {
        &self.dipoles
    }

    /// Number of live-load sessions (0 when there are no live loads).
    pub fn sessions(&self) -> usize {
        self.live.len()
    }

    /// Static flux density at `p` (world ENU, metres), µT, without live loads.
    pub fn b_ut(&self, p: Vector3<f64>) -> Vector3<f64> {
        self.b0 + self.offset + self.features_ut(&p) + self.dipoles_ut(&p, &self.dipoles)
    }

    /// Flux density at `p` with the live loads of `session` (sessions wrap around; no live
    /// loads configured gives [`Field::b_ut`]).
    pub fn b_ut_session(&self, p: Vector3<f64>, session: usize) -> Vector3<f64> {
        let b = self.b_ut(p);
        if self.live.is_empty() {
            b
        } else {
            b + self.dipoles_ut(&p, &self.live[session % self.live.len()])
        }
    }

    /// Sum of the harmonic features at `p`, µT.
    pub(crate) fn features_ut(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let dz = p.z - self.z_ref;
        let (mut bx, mut by, mut bz) = (0.0, 0.0, 0.0);
        for f in &self.features {
            let e = (f.decay * dz).exp();
            let (s, c) = (f.kx * p.x + f.ky * p.y + f.phase).sin_cos();
            let es = e * s;
            bx += f.ax * es;
            by += f.ay * es;
            bz += f.az * e * c;
        }
        Vector3::new(bx, by, bz)
    }

    /// Scalar potential of the features (B_features = -grad φ), µT·m.
    #[cfg(test)]
    pub(crate) fn features_potential(&self, p: &Vector3<f64>) -> f64 {
        let dz = p.z - self.z_ref;
        self.features
            .iter()
            .map(|f| f.a * (f.decay * dz).exp() * (f.kx * p.x + f.ky * p.y + f.phase).cos())
            .sum()
    }

    /// Sum of the given dipoles at `p`, µT.
    pub(crate) fn dipoles_ut(&self, p: &Vector3<f64>, dipoles: &[Dipole]) -> Vector3<f64> {
        dipoles
            .iter()
            .fold(Vector3::zeros(), |acc, d| acc + d.b_ut(p))
    }

    /// Distance from `p` to the nearest dipole (static or live), metres.
    pub fn min_dipole_distance(&self, p: Vector3<f64>) -> f64 {
        self.dipoles
            .iter()
            .chain(self.live.iter().flatten())
            .map(|d| (d.pos - p).norm())
            .fold(f64::INFINITY, f64::min)
    }

    /// |B| (static field) on a grid at height `z`: `x = x0 + ix·res_m` for `ix < nx` (up to
    /// `x1`), same for y; returns `(nx, ny, values)` with `values[iy * nx + ix]` (rows are
    /// computed in parallel; an invalid grid gives `(0, 0, [])`).
    pub fn magnitude_grid(
        &self,
        x0: f64,
        x1: f64,
        y0: f64,
        y1: f64,
        res_m: f64,
        z: f64,
    ) -> (usize, usize, Vec<f64>) {
        if !(res_m > 0.0 && x1 >= x0 && y1 >= y0 && res_m.is_finite()) {
            return (0, 0, Vec::new());
        }
        let nx = ((x1 - x0) / res_m).floor() as usize + 1;
        let ny = ((y1 - y0) / res_m).floor() as usize + 1;
        let row = |iy: usize| -> Vec<f64> {
            (0..nx)
                .map(|ix| {
                    self.b_ut(Vector3::new(
                        x0 + ix as f64 * res_m,
                        y0 + iy as f64 * res_m,
                        z,
                    ))
                    .norm()
                })
                .collect()
        };
        // a row lost to a panicked thread leaves fewer values than the grid has
        let v: Vec<f64> = super::parallel_map(ny, 8, row)
            .into_iter()
            .flatten()
            .flatten()
            .collect();
        if v.len() != nx * ny {
            return (0, 0, Vec::new());
        }
        (nx, ny, v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::building::BuildingParams;
    use rand::SeedableRng;

    fn field() -> (Building, Field) {
        let mut rng = SimRng::seed_from_u64(11);
        let b = Building::generate("t", &BuildingParams::default(), &mut rng).unwrap();
        let f = Field::new(&FieldParams::default(), &b, &mut rng).unwrap();
        (b, f)
    }

    /// Jacobian J[i][j] = dB_i/dx_j by central differences.
    fn jacobian(
        g: impl Fn(Vector3<f64>) -> Vector3<f64>,
        p: Vector3<f64>,
        h: f64,
    ) -> [[f64; 3]; 3] {
        let mut j = [[0.0; 3]; 3];
        for k in 0..3 {
            let mut e = Vector3::zeros();
            e[k] = h;
            let d = (g(p + e) - g(p - e)) / (2.0 * h);
            for i in 0..3 {
                j[i][k] = d[i];
            }
        }
        j
    }

    fn div_curl(j: &[[f64; 3]; 3]) -> (f64, f64) {
        let div = j[0][0] + j[1][1] + j[2][2];
        let curl = Vector3::new(j[2][1] - j[1][2], j[0][2] - j[2][0], j[1][0] - j[0][1]);
        (div.abs(), curl.norm())
    }

    fn points() -> Vec<Vector3<f64>> {
        let mut rng = SimRng::seed_from_u64(3);
        (0..40)
            .map(|_| {
                Vector3::new(
                    40.0 * rng.random::<f64>(),
                    25.0 * rng.random::<f64>(),
                    0.8 + 0.6 * rng.random::<f64>(),
                )
            })
            .collect()
    }

    #[test]
    fn features_are_curl_and_divergence_free() {
        let (_, f) = field();
        for p in points() {
            let (div, curl) = div_curl(&jacobian(|q| f.features_ut(&q), p, 1e-3));
            assert!(
                div < 1e-4 && curl < 1e-4,
                "div {div} curl {curl} µT/m at {p:?}"
            );
        }
    }

    #[test]
    fn features_are_minus_gradient_of_potential() {
        let (_, f) = field();
        let h = 1e-3;
        for p in points() {
            let mut g = Vector3::zeros();
            for k in 0..3 {
                let mut e = Vector3::zeros();
                e[k] = h;
                g[k] =
                    (f.features_potential(&(p + e)) - f.features_potential(&(p - e))) / (2.0 * h);
            }
            let err = (f.features_ut(&p) + g).norm();
            assert!(err < 1e-4, "|B + grad φ| = {err} µT");
        }
    }

    #[test]
    fn dipoles_are_curl_and_divergence_free_away_from_sources() {
        let (_, f) = field();
        let mut tested = 0;
        for p in points() {
            let r = f.min_dipole_distance(p);
            if r < 0.3 {
                continue;
            }
            let jac = jacobian(|q| f.dipoles_ut(&q, f.dipoles()), p, 1e-3 * r);
            let scale = jac.iter().flatten().map(|v| v * v).sum::<f64>().sqrt();
            let (div, curl) = div_curl(&jac);
            assert!(
                div < 1e-5 * scale && curl < 1e-5 * scale,
                "div {div} curl {curl} |grad B| {scale}"
            );
            tested += 1;
        }
        assert!(tested > 20);
    }

    #[test]
    fn single_dipole_matches_textbook_values() {
        let d = Dipole {
            pos: Vector3::zeros(),
            moment: Vector3::new(0.0, 0.0, 100.0),
        };
        assert!((d.b_ut(&Vector3::new(0.0, 0.0, 1.0)).z - 20.0).abs() < 1e-12);
        assert!((d.b_ut(&Vector3::new(1.0, 0.0, 0.0)).z + 10.0).abs() < 1e-12);
    }

    #[test]
    fn feature_field_has_the_target_sigma_of_magnitude() {
        // Features only (no dipoles, no offset), along a long line at z_ref.
        let b = Building::for_tests(1);
        let params = FieldParams {
            sigma_jitter_ut: 0.0,
            calibrate_sigma: false,
            fine: FeatureScale {
                length_m: 0.8,
                sigma_ut: 0.0,
                count: 0,
            },
            ..Default::default()
        };
        let b = Building {
            columns: vec![],
            elevators: vec![],
            stairs: vec![],
            ..b
        };
        let f = Field::new(&params, &b, &mut SimRng::seed_from_u64(2)).unwrap();
        let f = Field {
            offset: Vector3::zeros(),
            ..f
        };
        let mags: Vec<f64> = (0..20_000)
            .map(|i| {
                f.b_ut(Vector3::new(i as f64 * 0.1, 0.37 * i as f64 * 0.1, 1.1))
                    .norm()
            })
            .collect();
        let mean = mags.iter().sum::<f64>() / mags.len() as f64;
        let sd = (mags.iter().map(|m| (m - mean).powi(2)).sum::<f64>() / mags.len() as f64).sqrt();
        assert!((3.8..6.2).contains(&sd), "σ|B| = {sd}");
    }

    #[test]
    fn calibrated_features_have_the_target_sigma_along_the_corridors() {
        let mut rng = SimRng::seed_from_u64(4);
        let b = Building::generate("t", &BuildingParams::default(), &mut rng).unwrap();
        let params = FieldParams {
            sigma_jitter_ut: 0.0,
            ..Default::default()
        };
        let f = Field::new(&params, &b, &mut rng).unwrap();
        let bhat = f.earth_ut().normalize();
        let (coarse, fine) = f.features.split_at(params.coarse.count);
        for (set, target) in [(coarse, 5.0), (fine, 2.5)] {
            let g = Field {
                features: set.to_vec(),
                ..f.clone()
            };
            let mut vals = Vec::new();
            for c in &b.corridors {
                let (p, q) = (b.nodes[c.a], b.nodes[c.b]);
                for i in 0..40 {
                    let u = (i as f64 + 0.5) / 40.0;
                    let x = Vector3::new(p[0] + u * (q[0] - p[0]), p[1] + u * (q[1] - p[1]), 1.1);
                    vals.push(bhat.dot(&g.features_ut(&x)));
                }
            }
            let m = vals.iter().sum::<f64>() / vals.len() as f64;
            let sd = (vals.iter().map(|v| (v - m).powi(2)).sum::<f64>() / vals.len() as f64).sqrt();
            assert!(
                (sd / target - 1.0).abs() < 0.05,
                "σ {sd} vs target {target}"
            );
        }
    }

    /// The static field of preset `p` (default seed, as `generate` builds it) at the
    /// midpoints of its first three corridors, 1.1 m up, and 0.4 m off the first one's axis.
    fn preset_field_at_points(p: crate::synth::Preset) -> Vec<[u64; 3]> {
        let cfg = p.config();
        let seed = p.default_seed();
        let b = Building::generate(&cfg.name, &cfg.building, &mut crate::synth::stream(seed, 1))
            .unwrap();
        let f = Field::new(&cfg.field, &b, &mut crate::synth::stream(seed, 2)).unwrap();
        let mid = |i: usize, off: f64| {
            let c = &b.corridors[i];
            let (a, q) = (b.nodes[c.a], b.nodes[c.b]);
            Vector3::new(0.5 * (a[0] + q[0]) + off, 0.5 * (a[1] + q[1]) + off, 1.1)
        };
        [mid(0, 0.0), mid(1, 0.0), mid(2, 0.0), mid(0, 0.4)]
            .iter()
            .map(|x| {
                let v = f.b_ut(*x);
                [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()]
            })
            .collect()
    }

    #[test]
    fn default_field_is_bit_identical_to_the_recorded_one() {
        // Recorded from the generator before the field levels and fixtures existed
        // (commit 26c0a15): a change of any bit means the default data changed.
        const CSL: [[u64; 3]; 4] = [
            [
                13845489170822729664,
                4626550365102128659,
                13855026418986117951,
            ],
            [
                4613083269770788668,
                4626787918007822509,
                13856525015452742040,
            ],
            [
                13828380059073528144,
                4627599475472049824,
                13856099236328713930,
            ],
            [
                13845990599448453463,
                4626830034293241197,
                13854828425059254626,
            ],
        ];
        const TALBOT: [[u64; 3]; 4] = [
            [
                4604381444338051558,
                4623144773127091912,
                13854077068013041241,
            ],
            [
                4609211934931269790,
                4624082317675777097,
                13855131008259156741,
            ],
            [
                13840056187214959949,
                4626742674366053426,
                13854161096964685888,
            ],
            [
                13835082423018227796,
                4622018993632254106,
                13854146861042863976,
            ],
        ];
        use crate::synth::Preset;
        assert_eq!(preset_field_at_points(Preset::SimCsl), CSL);
        assert_eq!(preset_field_at_points(Preset::SimTalbot), TALBOT);
    }

    /// Every source of the field sources module on, in the default test building.
    fn field_with_sources() -> (Building, Field, FieldParams) {
        let mut params = FieldParams::default();
        params.doors.spacing_m = 3.0;
        params.doors.steel_leaf_fraction = 1.0;
        params.lockers.spacing_m = 15.0;
        params.cabinets.spacing_m = 3.0;
        params.conduits.fraction = 1.0;
        params.rebar.count = 256;
        let mut rng = SimRng::seed_from_u64(11);
        let b = Building::generate("t", &BuildingParams::default(), &mut rng).unwrap();
        let f = Field::new(&params, &b, &mut rng).unwrap();
        (b, f, params)
    }

    #[test]
    fn sources_leave_the_default_draws_and_add_their_own_after_them() {
        let (_, plain) = field();
        let (_, with, params) = field_with_sources();
        assert_eq!(plain.offset, with.offset);
        assert_eq!(&with.features[..plain.features.len()], &plain.features[..]);
        assert_eq!(
            with.features.len(),
            plain.features.len() + params.rebar.count
        );
        assert_eq!(&with.dipoles[..plain.dipoles.len()], &plain.dipoles[..]);
        assert!(with.dipoles.len() > plain.dipoles.len() + 500);
    }

    #[test]
    fn fields_with_every_source_are_curl_and_divergence_free() {
        let (_, f, _) = field_with_sources();
        let mut tested = 0;
        for p in points() {
            // Features: h = 1e-4 m, as the rebar's third derivatives (ℓ 0.32 m) are large.
            let (div, curl) = div_curl(&jacobian(|q| f.features_ut(&q), p, 1e-4));
            assert!(
                div < 1e-4 && curl < 1e-4,
                "features: div {div} curl {curl} µT/m"
            );
            let r = f.min_dipole_distance(p);
            if r < 0.3 {
                continue;
            }
            let jac = jacobian(|q| f.dipoles_ut(&q, f.dipoles()), p, 1e-3 * r);
            let scale = jac.iter().flatten().map(|v| v * v).sum::<f64>().sqrt();
            let (div, curl) = div_curl(&jac);
            assert!(
                div < 1e-5 * scale && curl < 1e-5 * scale,
                "dipoles: div {div} curl {curl}"
            );
            tested += 1;
        }
        assert!(tested > 20);
    }

    #[test]
    fn rebar_has_its_sigma_at_its_reference_height_and_decays_above_it() {
        let b = Building::for_tests(4);
        let params = FieldParams {
            rebar: Rebar {
                count: 256,
                ..Rebar::default()
            },
            ..FieldParams::default()
        };
        let f = Field::new(&params, &b, &mut SimRng::seed_from_u64(5)).unwrap();
        let rebar = Field {
            features: f.features[f.features.len() - 256..].to_vec(),
            ..f.clone()
        };
        let bhat = f.earth_ut().normalize();
        let sd_at = |z: f64| {
            let mut vals = Vec::new();
            for c in &b.corridors {
                let (p, q) = (b.nodes[c.a], b.nodes[c.b]);
                for i in 0..200 {
                    let u = (i as f64 + 0.5) / 200.0;
                    let x = Vector3::new(p[0] + u * (q[0] - p[0]), p[1] + u * (q[1] - p[1]), z);
                    vals.push(bhat.dot(&rebar.features_ut(&x)));
                }
            }
            let m = vals.iter().sum::<f64>() / vals.len() as f64;
            (vals.iter().map(|v| (v - m).powi(2)).sum::<f64>() / vals.len() as f64).sqrt()
        };
        let (low, hand) = (sd_at(0.3), sd_at(1.1));
        assert!((low / 12.5 - 1.0).abs() < 0.05, "σ {low} µT at 0.3 m");
        // exp(-κ·0.8 m) with κ ~ 1/0.32 m: mostly gone at hand height (physics notes §2).
        assert!(hand < 0.3 * low && hand > 0.0, "σ {hand} µT at 1.1 m");
    }

    #[test]
    fn configs_without_source_tables_parse_and_the_default_writes_none() {
        let text = "[field]\nz_ref_m = 1.1\ncolumn_segments = 12\n";
        let cfg = crate::synth::SynthConfig::from_toml_str(text, "old.toml").unwrap();
        assert_eq!(cfg.field, FieldParams::default());
        let written = crate::synth::SynthConfig::default().to_toml();
        for key in ["doors", "lockers", "cabinets", "conduits", "rebar"] {
            assert!(!written.contains(key), "{key} in\n{written}");
        }
        let text = "[field.doors]\nspacing_m = 4.0\n[field.rebar]\ncount = 256\n";
        let cfg = crate::synth::SynthConfig::from_toml_str(text, "new.toml").unwrap();
        assert_eq!(cfg.field.doors.spacing_m, 4.0);
        assert_eq!(
            cfg.field.doors.leaf_moment_am2,
            Doors::default().leaf_moment_am2
        );
        assert_eq!(cfg.field.rebar.count, 256);
        let typo = crate::synth::SynthConfig::from_toml_str("[field.doors]\nspace = 4\n", "x");
        crate::testing::err_containing(typo, &["space", "line 2"]);
        let bad = crate::synth::SynthConfig::from_toml_str("[field.rebar]\nz_ref_m = 4.0\n", "x");
        crate::testing::err_containing(bad, &["field.rebar.z_ref_m", "must be 0-3 m"]);
    }

    #[test]
    fn magnitude_grid_has_the_documented_layout() {
        let (_, f) = field();
        let (nx, ny, v) = f.magnitude_grid(0.0, 2.0, 1.0, 2.0, 0.5, 1.1);
        assert_eq!((nx, ny, v.len()), (5, 3, 15));
        assert!((v[2 * nx + 1] - f.b_ut(Vector3::new(0.5, 2.0, 1.1)).norm()).abs() < 1e-12);
    }
}
