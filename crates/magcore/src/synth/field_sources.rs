//! The field sources beside the structure: door frames and steel doors, lockers, filing
//! cabinets, conduits above the corridor ceiling (dipoles placed along the corridors), and
//! the floor slab's reinforcing steel (short floor-sourced harmonic features, built in
//! [`super::field`]).
//!
//! Every source is off by default ([`FieldParams::default`](super::FieldParams) is the field
//! of generator version 1) and draws from its own RNG stream, derived from the field's stream
//! without consuming from it (`sub_stream`): turning a source on changes neither the
//! default draws nor any other source's.
//!
//! **Moments.** The physics notes (`docs/synthetic-data-physics.md` §3b) give "doors,
//! lockers, furniture: 10-100 A·m²" as an assumption, and the method for steel: an induced
//! moment m = χ_eff·V·H with the shape-limited χ_eff = 1/(N_d + 1/χ) in the Earth's
//! H_z = 39 A/m (down) and H_h = 16 A/m at Urbana (§1). The ranges below apply that method
//! to sizes and sheet gauges of common US hardware (assumptions: no measurement of these
//! objects was found) with a sheet-steel χ of 200-1000:
//!
//! | object | steel | m (down unless said) |
//! |---|---|---|
//! | hollow-metal door frame, one jamb | 1.5 mm (16 ga), girth 0.30 m, 2.1 m; aspect 21, N_d 0.006 | 3.3-5.1 A·m² |
//! | hollow-metal door leaf | two 1.0 mm skins, 0.9 x 2.1 m (3.8 dm³), N_d 0.001 | 24-69 A·m² (+ 9-22 in plane) |
//! | locker | 0.7 mm sheet, 0.3 x 0.45 x 1.8 m (1.6 dm³) | 11-39 A·m² each, 37-130 A·m² per metre of bank |
//! | 4-drawer filing cabinet | 40 kg (5.1 dm³) | 35-120 A·m² |
//! | 3/4" EMT conduit / steel cable tray | 0.53 / 4 kg per metre, along the run | 0.2-1.1 / 1.6-8 A·m² per metre |
//!
//! Each dipole adds a remanent moment N(0, σ²) per axis (the columns' assumption, §3b: stress
//! and fabrication leave remanence comparable to the induced part).
//!
//! **Placements** (assumptions, §3b gives none): objects stand at jittered intervals along
//! both walls of every corridor except the facade side of perimeter corridors, never inside a
//! corridor and at least [`WALL_DEPTH_M`] behind its wall, so a phone (at least 0.2 m from a
//! wall, `synth/walk.rs`) stays 0.3 m from every dipole (§3b). Doors: one per room, rooms
//! about half a 6.5-8 m column bay wide (§8-9); frames at every door; lockers in banks recessed
//! into the corridor wall; cabinets in the rooms; conduits above a suspended corridor
//! ceiling. Floor rebar: the short length scale measured 0.3 m above a floor (§2, \[S5\]:
//! 1/e of |B| at 0.45 m, i.e. ℓ ≈ 0.32 m, σ|B| 12.5 µT), decaying upwards as exp(-κ·Δz) (§3a).
use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use super::SimRng;
use super::building::{Building, Corridor, segment_distance};
use super::checks::{Checks, within};
use super::field::Dipole;
use super::random::{gauss3, uniform};
use crate::error::Result;
use crate::geometry::distance;

/// Smallest distance of a source's dipoles behind the corridor wall surface, metres.
pub const WALL_DEPTH_M: f64 = 0.15;

/// Which derived stream each source draws from (see [`sub_stream`]).
#[derive(Debug, Clone, Copy)]
pub(crate) enum Stream {
    /// Door positions.
    Doors = 1,
    /// Door frame moments.
    DoorFrames = 2,
    /// Steel door leaves (which doors, and their moments).
    DoorLeaves = 3,
    /// Lockers.
    Lockers = 4,
    /// Filing cabinets.
    Cabinets = 5,
    /// Conduits.
    Conduits = 6,
    /// Floor rebar features.
    Rebar = 7,
}

/// Stream `which` derived from `rng`'s current state without advancing `rng` (a copy draws
/// one `u64`, mixed with the stream number as `synth::stream` mixes its streams).
pub(crate) fn sub_stream(rng: &SimRng, which: Stream) -> SimRng {
    let base: u64 = rng.clone().random();
    let k = which as u64;
    SimRng::seed_from_u64(base ^ k.wrapping_mul(0x9E37_79B9_7F4A_7C15).rotate_left(29))
}

/// `[min, max]` checks of a moment range (A·m²) and a remanent σ, with the table's prefix.
fn check_moment(check: &Checks, key: &str, range: [f64; 2], max: f64) -> Result<()> {
    check.ordered(key, range, 0.0..=max, " A·m²")
}

/// "0 (none) or LOW-HIGH" for a spacing, metres.
fn check_spacing(check: &Checks, key: &str, v: f64, low: f64, high: f64) -> Result<()> {
    if v == 0.0 || (low..=high).contains(&v) {
        return Ok(());
    }
    check.bad(key, &format!("must be 0 (none) or {low}-{high} m"))
}

/// Office doors along the corridor walls: a hollow-metal frame at every door and, at a
/// fraction of them, a hollow-metal leaf (moments in the module docs).
///
/// ```
/// use magcore::synth::{Preset, SynthConfig, generate};
/// let base = Preset::SimCsl.config();
/// let text = "walks = 1\nwalk_duration_s = [5.0, 5.0]\n[field.doors]\nspacing_m = 4.0\n";
/// let cfg = SynthConfig::from_toml_over(&base, text, "doors.toml").unwrap();
/// let seed = Preset::SimCsl.default_seed();
/// let mut plain = base.clone();
/// (plain.walks, plain.walk_duration_s) = (1, [5.0, 5.0]);
/// let (with, without) = (generate(&cfg, seed).unwrap(), generate(&plain, seed).unwrap());
/// // The default dipoles come first, unchanged; each door adds two jambs of 4 dipoles,
/// // and 3 more when its leaf is steel (30 % of them).
/// let n = without.field.dipoles().len();
/// assert_eq!(&with.field.dipoles()[..n], without.field.dipoles());
/// let extra = with.field.dipoles().len() - n;
/// assert!(extra > 8 * 20, "{extra} dipoles");
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Doors {
    /// Mean distance between doors along a wall, metres (0 = no doors; jittered ±50 %).
    pub spacing_m: f64,
    /// Induced moment of one jamb (pointing down, uniform in the range), A·m²; `[0, 0]`
    /// leaves the frames out.
    pub frame_moment_am2: [f64; 2],
    /// Fraction of doors with a steel leaf (the rest wood, no moment).
    pub steel_leaf_fraction: f64,
    /// Induced moment of a steel leaf (pointing down), A·m².
    pub leaf_moment_am2: [f64; 2],
    /// Remanent moment of each dipole of a frame or leaf, σ per axis, A·m².
    pub remanent_am2: f64,
}

impl Default for Doors {
    fn default() -> Self {
        Doors {
            spacing_m: 0.0,
            frame_moment_am2: [3.3, 5.1],
            steel_leaf_fraction: 0.3,
            leaf_moment_am2: [24.0, 69.0],
            remanent_am2: 1.0,
        }
    }
}

impl Doors {
    /// Door width (distance between the jambs), metres.
    pub const WIDTH_M: f64 = 0.9;
    /// Door height, metres.
    pub const HEIGHT_M: f64 = 2.1;

    fn validate(&self) -> Result<()> {
        let check = Checks("field.doors.");
        let d = self;
        check_spacing(&check, "spacing_m", d.spacing_m, 1.5, 100.0)?;
        check_moment(&check, "frame_moment_am2", d.frame_moment_am2, 1e3)?;
        within!(check, d.steel_leaf_fraction, 0.0..=1.0, "")?;
        check_moment(&check, "leaf_moment_am2", d.leaf_moment_am2, 1e3)?;
        within!(check, d.remanent_am2, 0.0..=100.0, " A·m²")
    }
}

/// Banks of steel lockers recessed into the corridor walls.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Lockers {
    /// Mean distance between banks along a wall, metres (0 = no lockers).
    pub spacing_m: f64,
    /// Length of a bank along the wall, metres (uniform in the range).
    pub bank_length_m: [f64; 2],
    /// Induced moment per metre of bank (pointing down), A·m²/m.
    pub moment_per_m_am2: [f64; 2],
    /// Remanent moment of each dipole, σ per axis, A·m².
    pub remanent_am2: f64,
}

impl Default for Lockers {
    fn default() -> Self {
        Lockers {
            spacing_m: 0.0,
            bank_length_m: [2.0, 6.0],
            moment_per_m_am2: [37.0, 130.0],
            remanent_am2: 5.0,
        }
    }
}

impl Lockers {
    /// Height of a locker, metres.
    pub const HEIGHT_M: f64 = 1.8;
    /// Distance of a bank's dipoles behind the wall surface (half a 0.45 m deep locker plus
    /// its face in the wall plane), metres.
    pub const DEPTH_M: f64 = 0.25;

    fn validate(&self) -> Result<()> {
        let check = Checks("field.lockers.");
        let l = self;
        check_spacing(&check, "spacing_m", l.spacing_m, 3.0, 1000.0)?;
        check.ordered("bank_length_m", l.bank_length_m, 0.6..=30.0, " m")?;
        check.ordered("moment_per_m_am2", l.moment_per_m_am2, 0.0..=1e3, " A·m²/m")?;
        within!(check, l.remanent_am2, 0.0..=100.0, " A·m²")
    }
}

/// Steel filing cabinets in the rooms along the corridors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Cabinets {
    /// Mean distance between cabinets along a wall, metres (0 = no cabinets).
    pub spacing_m: f64,
    /// Distance of a cabinet's centre behind the corridor wall, metres.
    pub depth_m: f64,
    /// Induced moment of a cabinet (pointing down), A·m².
    pub moment_am2: [f64; 2],
    /// Remanent moment of each dipole, σ per axis, A·m².
    pub remanent_am2: f64,
}

impl Default for Cabinets {
    fn default() -> Self {
        Cabinets {
            spacing_m: 0.0,
            depth_m: 0.6,
            moment_am2: [35.0, 120.0],
            remanent_am2: 5.0,
        }
    }
}

impl Cabinets {
    /// Height of a cabinet, metres.
    pub const HEIGHT_M: f64 = 1.32;

    fn validate(&self) -> Result<()> {
        let check = Checks("field.cabinets.");
        let c = self;
        check_spacing(&check, "spacing_m", c.spacing_m, 1.0, 1000.0)?;
        within!(check, c.depth_m, WALL_DEPTH_M..=5.0, " m")?;
        check_moment(&check, "moment_am2", c.moment_am2, 1e3)?;
        within!(check, c.remanent_am2, 0.0..=100.0, " A·m²")
    }
}

/// Steel conduits (or cable trays) running along corridors above a suspended ceiling: a
/// chain of dipoles magnetised along the run by the horizontal Earth field.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Conduits {
    /// Fraction of the corridors carrying a run (0 = no conduits).
    pub fraction: f64,
    /// Height of the runs, metres.
    pub z_m: f64,
    /// Induced moment per metre of a run along the horizontal Earth field, A·m²/m (a run at
    /// an angle gets the cosine).
    pub moment_per_m_am2: [f64; 2],
    /// Remanent moment of each dipole, σ per axis, A·m².
    pub remanent_am2: f64,
    /// Spacing of the dipoles along a run, metres.
    pub segment_m: f64,
}

impl Default for Conduits {
    fn default() -> Self {
        Conduits {
            fraction: 0.0,
            z_m: 3.0,
            moment_per_m_am2: [0.2, 1.1],
            remanent_am2: 0.5,
            segment_m: 0.5,
        }
    }
}

impl Conduits {
    fn validate(&self) -> Result<()> {
        let check = Checks("field.conduits.");
        let c = self;
        within!(check, c.fraction, 0.0..=1.0, "")?;
        within!(check, c.z_m, 2.0..=10.0, " m")?;
        check.ordered(
            "moment_per_m_am2",
            c.moment_per_m_am2,
            0.0..=100.0,
            " A·m²/m",
        )?;
        within!(check, c.remanent_am2, 0.0..=100.0, " A·m²")?;
        within!(check, c.segment_m, 0.1..=5.0, " m")
    }
}

/// The reinforcing steel of the floor slab: floor-sourced harmonic features of a short
/// length scale (physics notes §2 and §3a), given by their σ|B| at a reference height.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Rebar {
    /// Number of features (0 = no rebar; >= 256 for a nearly Gaussian field).
    pub count: usize,
    /// Squared-exponential length scale ℓ, metres.
    pub length_m: f64,
    /// σ|B| at `z_ref_m`, µT (calibrated along the corridors when
    /// [`FieldParams::calibrate_sigma`](super::FieldParams::calibrate_sigma) is set).
    pub sigma_ut: f64,
    /// Height at which `sigma_ut` holds, metres; the features decay as exp(-κ·(z - z_ref))
    /// above it.
    pub z_ref_m: f64,
}

impl Default for Rebar {
    fn default() -> Self {
        Rebar {
            count: 0,
            length_m: 0.32,
            sigma_ut: 12.5,
            z_ref_m: 0.3,
        }
    }
}

impl Rebar {
    fn validate(&self) -> Result<()> {
        let check = Checks("field.rebar.");
        let r = self;
        within!(check, r.count, 0..=100_000, "")?;
        within!(check, r.length_m, 0.05..=5.0, " m")?;
        within!(check, r.sigma_ut, 0.0..=50.0, " µT")?;
        within!(check, r.z_ref_m, 0.0..=3.0, " m")
    }
}

/// The sources' settings together, as [`FieldParams`](super::FieldParams) holds them.
pub(crate) struct Sources<'a> {
    pub doors: &'a Doors,
    pub lockers: &'a Lockers,
    pub cabinets: &'a Cabinets,
    pub conduits: &'a Conduits,
    pub rebar: &'a Rebar,
}

impl Sources<'_> {
    /// Checks every source's ranges; errors name the key (`field.doors.spacing_m`, ...).
    pub(crate) fn validate(&self) -> Result<()> {
        self.doors.validate()?;
        self.lockers.validate()?;
        self.cabinets.validate()?;
        self.conduits.validate()?;
        self.rebar.validate()
    }

    /// The dipoles of the doors, frames, lockers, cabinets and conduits of `building`, each
    /// source from its own stream derived from `rng` (which is not advanced). `b0` is the
    /// Earth field (µT, ENU), whose horizontal part magnetises the conduits.
    pub(crate) fn dipoles(
        &self,
        building: &Building,
        b0: Vector3<f64>,
        rng: &SimRng,
    ) -> Vec<Dipole> {
        let mut out = Vec::new();
        self.door_dipoles(building, rng, &mut out);
        let l = self.lockers;
        if l.spacing_m > 0.0 {
            let rng = &mut sub_stream(rng, Stream::Lockers);
            for spot in wall_spots(building, l.spacing_m, Lockers::DEPTH_M, rng) {
                let len = uniform(rng, l.bank_length_m);
                let per_m = uniform(rng, l.moment_per_m_am2);
                // Columns of two dipoles every 0.6 m (two lockers) along the bank.
                let n = (len / 0.6).round().max(1.0) as usize;
                for i in 0..n {
                    let along = (i as f64 + 0.5) * len / n as f64 - 0.5 * len;
                    let xy = spot.along(along);
                    if building.wall_distance(xy) < Lockers::DEPTH_M - 1e-9 {
                        continue;
                    }
                    let m = per_m * len / n as f64;
                    stack(&mut out, xy, Lockers::HEIGHT_M, 2, m, l.remanent_am2, rng);
                }
            }
        }
        let c = self.cabinets;
        if c.spacing_m > 0.0 {
            let rng = &mut sub_stream(rng, Stream::Cabinets);
            for spot in wall_spots(building, c.spacing_m, c.depth_m, rng) {
                let m = uniform(rng, c.moment_am2);
                stack(
                    &mut out,
                    spot.xy,
                    Cabinets::HEIGHT_M,
                    2,
                    m,
                    c.remanent_am2,
                    rng,
                );
            }
        }
        let k = self.conduits;
        if k.fraction > 0.0 {
            let rng = &mut sub_stream(rng, Stream::Conduits);
            let h = Vector3::new(b0.x, b0.y, 0.0);
            let h_hat = h / h.norm().max(1e-9);
            for c in &building.corridors {
                if rng.random::<f64>() >= k.fraction {
                    continue;
                }
                let (a, b) = (building.nodes[c.a], building.nodes[c.b]);
                let len = distance(a, b);
                let t = Vector3::new(b[0] - a[0], b[1] - a[1], 0.0) / len.max(1e-9);
                let offset = uniform(rng, [-0.4, 0.4]) * c.width_m;
                let per_m = uniform(rng, k.moment_per_m_am2) * t.dot(&h_hat);
                let n = (len / k.segment_m).ceil().max(1.0) as usize;
                for i in 0..n {
                    let u = (i as f64 + 0.5) / n as f64;
                    let xy = beside(building, c, u, 1.0, offset);
                    let rem = gauss3(rng) * k.remanent_am2;
                    out.push(Dipole {
                        pos: Vector3::new(xy[0], xy[1], k.z_m),
                        moment: t * (per_m * len / n as f64) + rem,
                    });
                }
            }
        }
        out
    }

    /// A frame (two jambs of four dipoles) at every door and, at a fraction of them, a steel
    /// leaf (three dipoles) between its jambs.
    fn door_dipoles(&self, building: &Building, rng: &SimRng, out: &mut Vec<Dipole>) {
        let d = self.doors;
        if d.spacing_m <= 0.0 {
            return;
        }
        let spots = wall_spots(
            building,
            d.spacing_m,
            WALL_DEPTH_M,
            &mut sub_stream(rng, Stream::Doors),
        );
        // A door whose jambs would not both lie in a wall is left out.
        let spots: Vec<WallSpot> = spots
            .into_iter()
            .filter(|s| {
                [-0.5, 0.5].iter().all(|k| {
                    building.wall_distance(s.along(k * Doors::WIDTH_M)) >= WALL_DEPTH_M - 1e-9
                })
            })
            .collect();
        if d.frame_moment_am2[1] > 0.0 {
            let rng = &mut sub_stream(rng, Stream::DoorFrames);
            for s in &spots {
                for k in [-0.5, 0.5] {
                    let m = uniform(rng, d.frame_moment_am2);
                    let xy = s.along(k * Doors::WIDTH_M);
                    stack(out, xy, Doors::HEIGHT_M, 4, m, d.remanent_am2, rng);
                }
            }
        }
        if d.leaf_moment_am2[1] > 0.0 && d.steel_leaf_fraction > 0.0 {
            let rng = &mut sub_stream(rng, Stream::DoorLeaves);
            for s in &spots {
                let steel = rng.random::<f64>() < d.steel_leaf_fraction;
                let m = uniform(rng, d.leaf_moment_am2);
                if steel {
                    stack(out, s.xy, Doors::HEIGHT_M, 3, m, d.remanent_am2, rng);
                }
            }
        }
    }
}

/// A place behind a corridor wall, with the wall's direction.
#[derive(Debug, Clone, Copy)]
struct WallSpot {
    xy: [f64; 2],
    /// Unit vector along the wall.
    tangent: [f64; 2],
}

impl WallSpot {
    /// The point `s` metres along the wall from this spot.
    fn along(&self, s: f64) -> [f64; 2] {
        [
            self.xy[0] + s * self.tangent[0],
            self.xy[1] + s * self.tangent[1],
        ]
    }
}

/// The point beside corridor `c` at fraction `u` along it, `off` metres from its axis on
/// side `side` (+1 left of a->b, -1 right).
fn beside(building: &Building, c: &Corridor, u: f64, side: f64, off: f64) -> [f64; 2] {
    let (a, b) = (building.nodes[c.a], building.nodes[c.b]);
    let l = distance(a, b).max(1e-9);
    let (tx, ty) = ((b[0] - a[0]) / l, (b[1] - a[1]) / l);
    [
        a[0] + u * (b[0] - a[0]) - side * ty * off,
        a[1] + u * (b[1] - a[1]) + side * tx * off,
    ]
}

/// Spots `depth` metres behind both walls of every corridor, at intervals of `spacing`
/// metres jittered uniformly by ±50 % (the first a uniform fraction of an interval from the
/// corridor's start). Left out: the facade side of a perimeter corridor (where a point 2 m
/// behind the wall is outside the footprint), and any spot less than `depth` from every
/// corridor (at junctions).
fn wall_spots(building: &Building, spacing: f64, depth: f64, rng: &mut SimRng) -> Vec<WallSpot> {
    let [w, h] = building.footprint_m;
    let inside = |p: [f64; 2]| p[0] > 0.0 && p[0] < w && p[1] > 0.0 && p[1] < h;
    let mut spots = Vec::new();
    for c in &building.corridors {
        let (a, b) = (building.nodes[c.a], building.nodes[c.b]);
        let len = distance(a, b);
        if len <= 0.0 {
            continue;
        }
        let tangent = [(b[0] - a[0]) / len, (b[1] - a[1]) / len];
        for side in [1.0, -1.0] {
            if !inside(beside(building, c, 0.5, side, 0.5 * c.width_m + 2.0)) {
                continue;
            }
            let mut s = spacing * rng.random::<f64>();
            while s < len {
                let xy = beside(building, c, s / len, side, 0.5 * c.width_m + depth);
                let (_, u) = segment_distance(xy, a, b);
                if inside(xy)
                    && (0.0..=1.0).contains(&u)
                    && building.wall_distance(xy) >= depth - 1e-9
                {
                    spots.push(WallSpot { xy, tangent });
                }
                s += spacing * uniform(rng, [0.5, 1.5]);
            }
        }
    }
    spots
}

/// Pushes a vertical stack of `n` dipoles at `xy` spanning `0..height` metres, sharing the
/// induced moment `m` (A·m², pointing down) and each with a remanent moment of σ `rem`.
fn stack(
    out: &mut Vec<Dipole>,
    xy: [f64; 2],
    height: f64,
    n: usize,
    m: f64,
    rem: f64,
    rng: &mut SimRng,
) {
    for i in 0..n {
        let z = (i as f64 + 0.5) * height / n as f64;
        out.push(Dipole {
            pos: Vector3::new(xy[0], xy[1], z),
            moment: Vector3::new(0.0, 0.0, -m / n as f64) + gauss3(rng) * rem,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::FieldParams;
    use crate::testing::err_containing;

    fn all_on() -> FieldParams {
        let mut p = FieldParams::default();
        p.doors.spacing_m = 4.0;
        p.lockers.spacing_m = 30.0;
        p.cabinets.spacing_m = 5.0;
        p.conduits.fraction = 1.0;
        p
    }

    fn dipoles(p: &FieldParams, b: &Building, seed: u64) -> Vec<Dipole> {
        p.sources()
            .dipoles(b, Vector3::from(p.b0_enu_ut), &SimRng::seed_from_u64(seed))
    }

    #[test]
    fn sub_streams_leave_the_parent_stream_where_it_was_and_differ() {
        let rng = SimRng::seed_from_u64(9);
        let mut a = sub_stream(&rng, Stream::Doors);
        let mut b = sub_stream(&rng, Stream::Lockers);
        assert_ne!(a.random::<u64>(), b.random::<u64>());
        assert_eq!(rng, SimRng::seed_from_u64(9));
        let mut again = sub_stream(&rng, Stream::Doors);
        assert_eq!(
            again.random::<u64>(),
            sub_stream(&rng, Stream::Doors).random::<u64>()
        );
    }

    #[test]
    fn default_sources_add_no_dipoles() {
        let b = Building::for_tests(3);
        assert!(dipoles(&FieldParams::default(), &b, 1).is_empty());
    }

    #[test]
    fn source_dipoles_stay_behind_the_walls_and_inside_the_footprint() {
        let b = Building::for_tests(3);
        let d = dipoles(&all_on(), &b, 1);
        assert!(d.len() > 100, "{} dipoles", d.len());
        let [w, h] = b.footprint_m;
        for dp in &d {
            let xy = [dp.pos.x, dp.pos.y];
            let above_ceiling = dp.pos.z >= 2.0;
            assert!(
                above_ceiling || b.wall_distance(xy) >= WALL_DEPTH_M - 1e-9,
                "{dp:?} at wall distance {}",
                b.wall_distance(xy)
            );
            assert!(
                xy[0] > 0.0 && xy[0] < w && xy[1] > 0.0 && xy[1] < h,
                "{dp:?}"
            );
        }
    }

    #[test]
    fn turning_one_source_on_leaves_the_others_draws_alone() {
        let b = Building::for_tests(3);
        let mut only_cabinets = FieldParams::default();
        only_cabinets.cabinets.spacing_m = 5.0;
        let cabinets = dipoles(&only_cabinets, &b, 1);
        let mut with_doors = only_cabinets.clone();
        with_doors.doors.spacing_m = 4.0;
        let both = dipoles(&with_doors, &b, 1);
        // Doors come first: the cabinets are the same dipoles at the end.
        assert_eq!(&both[both.len() - cabinets.len()..], &cabinets[..]);
        assert!(both.len() > cabinets.len());
    }

    #[test]
    fn door_frames_and_leaves_have_their_cited_moments() {
        let b = Building::for_tests(3);
        let mut p = FieldParams::default();
        p.doors.spacing_m = 4.0;
        p.doors.remanent_am2 = 0.0;
        p.doors.steel_leaf_fraction = 1.0;
        let d = dipoles(&p, &b, 2);
        // Per door: 2 jambs x 4 dipoles, then (after all frames) 3 leaf dipoles.
        let doors = d.len() / 11;
        assert_eq!(d.len(), 11 * doors);
        for (i, dp) in d.iter().enumerate() {
            let (lo, hi, n) = if i < 8 * doors {
                (3.3, 5.1, 4.0)
            } else {
                (24.0, 69.0, 3.0)
            };
            let m = -dp.moment.z * n;
            assert!((lo - 1e-9..=hi + 1e-9).contains(&m), "dipole {i}: {m}");
            assert!(dp.moment.x == 0.0 && dp.moment.y == 0.0);
        }
    }

    #[test]
    fn conduits_are_magnetised_along_north_south_runs_only() {
        let b = Building::for_tests(3);
        let mut p = FieldParams::default();
        p.conduits.fraction = 1.0;
        p.conduits.remanent_am2 = 0.0;
        p.b0_enu_ut = [0.0, 20.0, -49.0];
        let d = dipoles(&p, &b, 4);
        assert!(!d.is_empty());
        for dp in &d {
            assert!(dp.moment.x.abs() < 1e-12 && dp.moment.z == 0.0, "{dp:?}");
            assert!(dp.pos.z == 3.0);
        }
        assert!(d.iter().any(|dp| dp.moment.y.abs() > 0.0));
    }

    #[test]
    fn invalid_source_settings_name_their_key() {
        let mut p = FieldParams::default();
        p.doors.spacing_m = 0.5;
        err_containing(
            p.validate(),
            &["field.doors.spacing_m", "0 (none) or 1.5-100 m"],
        );
        let mut p = FieldParams::default();
        p.lockers.bank_length_m = [5.0, 2.0];
        err_containing(p.validate(), &["field.lockers.bank_length_m"]);
        let mut p = FieldParams::default();
        p.cabinets.depth_m = 0.05;
        err_containing(p.validate(), &["field.cabinets.depth_m"]);
        let mut p = FieldParams::default();
        p.conduits.fraction = 1.5;
        err_containing(p.validate(), &["field.conduits.fraction", "must be 0-1"]);
        let mut p = FieldParams::default();
        p.rebar.length_m = f64::NAN;
        err_containing(p.validate(), &["field.rebar.length_m"]);
        let mut p = FieldParams::default();
        p.doors.steel_leaf_fraction = -0.1;
        err_containing(p.validate(), &["field.doors.steel_leaf_fraction"]);
    }
}
