//! [`FieldLevel`]: named settings of the field sources, from today's default field to one
//! as rough at hand height as the field measured near a floor.
//!
//! The independent measurements the levels are placed against (physics notes §2, §10):
//!
//! | measurement | height | σ\|B\| | 1/e length of \|B\| along the track |
//! |---|---|---|---|
//! | two Hangzhou malls, 14 floors, hand-held \[S6\] | hand (1.0-1.3 m) | 5.4-8.2 µT | 3.6-5.4 m (±30 %) |
//! | Aalto lab, wheeled robot, Solin et al. \[S5\] | about 0.3 m | 12.5 µT | 0.45 m |
//! | today's default field (`today`), along the walks | 1.1 m | 4.8-6.4 µT | 3.2-3.3 m |
//!
//! The levels add the sources of [`super::field_sources`] (their moments and placements are
//! documented there), each level rougher than the one before; `docs/synthetic-buildings.md`
//! ("Field levels") has the measured table for the three buildings, made by
//! `cargo run --release -p magcore --example field_levels`.
use serde::{Deserialize, Serialize};

use super::config::SynthConfig;
use super::field::FieldParams;
use super::field_sources::{Cabinets, Conduits, Doors, Lockers, Rebar};
use crate::error::{Error, Result};

/// How rough the field of a synthetic building is: which sources beside the structure it
/// has (doors, frames, lockers, cabinets, conduits, floor rebar) and how strong they are.
///
/// | level | what it adds to `today` |
/// |---|---|
/// | `today` | nothing: the field of generator version 1 (the default) |
/// | `furnished` | a frame every 4 m of interior wall (30 % steel leaves), a cabinet every 6 m, a locker bank every 40 m, a conduit above half the corridors, floor rebar as measured near a floor (σ 12.5 µT at 0.3 m, ℓ 0.32 m), at the moments of the module docs of [`super::field_sources`] |
/// | `cluttered` | a steel door every 3 m, a cabinet every 3 m, a locker bank every 15 m, a cable tray above every corridor, the same rebar |
/// | `knee-height` | `cluttered`, with the rebar as a phone 0.6 m above the floor would see it |
/// | `near-floor` | `cluttered`, with a rebar term at hand height sized so that \|B\| has the σ (12.5 µT) and 1/e length (0.45 m) measured 0.3 m above a floor \[S5\] |
///
/// `knee-height` and `near-floor` are not buildings a hand-held phone walks through: they
/// put the roughness of a floor's near field at hand height, to test a model against it.
///
/// ```
/// use magcore::synth::{FieldLevel, Preset};
/// let mut cfg = Preset::SimCsl.config();
/// FieldLevel::Today.apply(&mut cfg);
/// assert_eq!(cfg, Preset::SimCsl.config());
/// let level: FieldLevel = "cluttered".parse().unwrap();
/// level.apply(&mut cfg);
/// assert!(cfg.field.doors.spacing_m > 0.0);
/// let e = "rough".parse::<FieldLevel>().unwrap_err().to_string();
/// assert!(e.contains("today, furnished, cluttered, knee-height, near-floor"), "{e}");
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FieldLevel {
    /// Today's default field (no sources beside the structure).
    #[default]
    Today,
    /// Doors, frames, cabinets, a few lockers, conduits and the floor rebar at the central
    /// moments of the physics.
    Furnished,
    /// Denser and heavier objects (steel doors, cabinets every 3 m, cable trays).
    Cluttered,
    /// `cluttered` with the rebar as seen 0.6 m above the floor.
    KneeHeight,
    /// `cluttered` with the near-floor roughness of \[S5\] at hand height.
    NearFloor,
}

crate::named_enum!(FieldLevel, key = "field_level", error = Error, {
    Today => "today",
    Furnished => "furnished",
    Cluttered => "cluttered",
    KneeHeight => "knee-height",
    NearFloor => "near-floor",
});

impl FieldLevel {
    /// All levels, smoothest first.
    pub const ALL: [FieldLevel; 5] = [
        FieldLevel::Today,
        FieldLevel::Furnished,
        FieldLevel::Cluttered,
        FieldLevel::KneeHeight,
        FieldLevel::NearFloor,
    ];

    /// Looks a level up by name (as `str::parse`); the error lists the allowed names.
    pub fn from_name(name: &str) -> Result<FieldLevel> {
        name.parse()
    }

    /// Sets the sources of `cfg.field` to this level's (`today` leaves `cfg` as it is; the
    /// other levels replace the five source tables and keep every other setting, except
    /// that `near-floor` evaluates the field exactly at every sample,
    /// [`SynthConfig::field_eval_stride`] = 1: its 0.23 m scale is up to 0.14 µT off when
    /// interpolated between 25 Hz knots, the milder levels below 0.01 µT). The levels that
    /// bring the rebar up to the hand use the walk's hand height `cfg.walk.z_hand_m`.
    pub fn apply(self, cfg: &mut SynthConfig) {
        let hand_m = cfg.walk.z_hand_m;
        self.apply_to_field(&mut cfg.field, hand_m);
        if self == FieldLevel::NearFloor {
            cfg.field_eval_stride = 1;
        }
    }

    /// [`FieldLevel::apply`] on the field settings alone, with the hand height `hand_m`
    /// (metres); leaves the evaluation stride to the caller.
    pub fn apply_to_field(self, field: &mut FieldParams, hand_m: f64) {
        if self == FieldLevel::Today {
            return;
        }
        let furnished = self == FieldLevel::Furnished;
        field.doors = Doors {
            spacing_m: if furnished { 4.0 } else { 3.0 },
            steel_leaf_fraction: if furnished { 0.3 } else { 1.0 },
            ..Doors::default()
        };
        field.cabinets = Cabinets {
            spacing_m: if furnished { 6.0 } else { 3.0 },
            ..Cabinets::default()
        };
        field.lockers = Lockers {
            spacing_m: if furnished { 40.0 } else { 15.0 },
            ..Lockers::default()
        };
        field.conduits = match furnished {
            true => Conduits {
                fraction: 0.5,
                ..Conduits::default()
            },
            // Steel cable trays (module docs: 1.6-8 A·m² per metre).
            false => Conduits {
                fraction: 1.0,
                moment_per_m_am2: [1.6, 8.0],
                remanent_am2: 2.0,
                ..Conduits::default()
            },
        };
        let measured = Rebar {
            count: 256,
            ..Rebar::default()
        };
        // The rebar's reference height is where `measured` holds (0.3 m above the floor):
        // `knee-height` puts the hand 0.6 m above the floor (0.3 m above that height),
        // `near-floor` at that height with the short scale and σ tuned to \[S5\]'s totals.
        field.rebar = match self {
            FieldLevel::KneeHeight => Rebar {
                z_ref_m: (hand_m - 0.3).clamp(0.0, 3.0),
                ..measured
            },
            FieldLevel::NearFloor => Rebar {
                length_m: NEAR_FLOOR_LENGTH_M,
                sigma_ut: NEAR_FLOOR_SIGMA_UT,
                z_ref_m: hand_m.clamp(0.0, 3.0),
                ..measured
            },
            _ => measured,
        };
    }
}

/// Length scale of the rebar term of `near-floor`, metres: shorter than \[S5\]'s ℓ = 0.32 m
/// because the longer scales of the rest of the field lengthen the 1/e length of the sum
/// (tuned with the `field_levels` example to 1/e at about 0.45 m).
const NEAR_FLOOR_LENGTH_M: f64 = 0.23;

/// σ|B| of the rebar term of `near-floor` at hand height, µT (tuned with the
/// `field_levels` example so that the total σ|B| is about 12.5 µT).
const NEAR_FLOOR_SIGMA_UT: f64 = 11.5;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::Preset;
    use crate::testing::err_containing;

    #[test]
    fn today_leaves_every_preset_config_unchanged() {
        for p in Preset::ALL {
            let mut cfg = p.config();
            FieldLevel::Today.apply(&mut cfg);
            assert_eq!(cfg, p.config(), "{p:?}");
            assert_eq!(FieldLevel::default(), FieldLevel::Today);
        }
        // Not even a config whose sources are on.
        let mut cfg = Preset::SimCsl.config();
        FieldLevel::Cluttered.apply(&mut cfg);
        let cluttered = cfg.clone();
        FieldLevel::Today.apply(&mut cfg);
        assert_eq!(cfg, cluttered);
    }

    #[test]
    fn level_names_round_trip_and_a_wrong_name_lists_the_allowed_ones() {
        for l in FieldLevel::ALL {
            assert_eq!(FieldLevel::from_name(l.name()).unwrap(), l);
            assert_eq!(l.to_string().parse::<FieldLevel>().unwrap(), l);
            let json = serde_json::to_string(&l).unwrap();
            assert_eq!(json, format!("\"{}\"", l.name()));
        }
        err_containing(
            FieldLevel::from_name("Near-Floor"),
            &[
                "field_level",
                "`Near-Floor` is not one of: today, furnished, cluttered, knee-height, near-floor",
            ],
        );
    }

    #[test]
    fn every_level_gives_a_valid_config_that_round_trips_through_toml() {
        for p in Preset::ALL {
            for l in FieldLevel::ALL {
                let mut cfg = p.config();
                l.apply(&mut cfg);
                cfg.validate().unwrap();
                let back = SynthConfig::from_toml_str(&cfg.to_toml(), "x").unwrap();
                assert_eq!(back, cfg, "{p:?} {l:?}");
                let same_walks = (&cfg.walk, &cfg.building, cfg.field.coarse.clone());
                let base = p.config();
                assert_eq!(same_walks, (&base.walk, &base.building, base.field.coarse));
            }
        }
    }

    /// The statistics along the corridors of `sim-csl` at `level`, at hand height.
    fn csl_at(level: FieldLevel) -> crate::synth::CorridorStats {
        let p = Preset::SimCsl;
        let mut cfg = p.config();
        level.apply(&mut cfg);
        let seed = p.default_seed();
        let stream = crate::synth::stream;
        let b = crate::synth::Building::generate(&cfg.name, &cfg.building, &mut stream(seed, 1))
            .unwrap();
        let f = crate::synth::Field::new(&cfg.field, &b, &mut stream(seed, 2)).unwrap();
        crate::synth::along_corridors(&b, &f, cfg.walk.z_hand_m).unwrap()
    }

    #[test]
    fn rougher_levels_have_a_larger_sigma_and_a_shorter_length_than_today() {
        let stats: Vec<_> = FieldLevel::ALL.iter().map(|&l| (l, csl_at(l))).collect();
        let today = &stats[0].1.magnitude_ut;
        let len = |s: &crate::synth::SeriesStats| s.corr_len_m.unwrap_or(f64::INFINITY);
        for pair in stats.windows(2) {
            let (a, b) = (&pair[0].1.magnitude_ut, &pair[1].1.magnitude_ut);
            assert!(
                b.sd > a.sd,
                "σ|B| {:?} {} <= {:?} {}",
                pair[1].0,
                b.sd,
                pair[0].0,
                a.sd
            );
        }
        for (l, st) in &stats[1..] {
            let m = &st.magnitude_ut;
            // `cluttered` is rougher in σ only: its dense rows of steel add slow variation.
            if *l != FieldLevel::Cluttered {
                assert!(
                    len(m) < len(today),
                    "{l:?}: 1/e {:?} vs {:?}",
                    m.corr_len_m,
                    today.corr_len_m
                );
            }
        }
        let near = &stats[4].1.magnitude_ut;
        assert!(
            (11.0..14.0).contains(&near.sd),
            "near-floor σ|B| {}",
            near.sd
        );
        assert!(
            (0.3..=0.6).contains(&len(near)),
            "near-floor 1/e {:?}",
            near.corr_len_m
        );
    }

    #[test]
    fn walks_keep_0_3_m_from_every_dipole_at_the_roughest_level() {
        for p in [Preset::SimCsl, Preset::SimCslPaths] {
            let mut cfg = p.config();
            FieldLevel::NearFloor.apply(&mut cfg);
            cfg.walks = 6;
            cfg.walk_duration_s = [30.0, 30.0];
            if let Some(s) = cfg.survey.as_mut() {
                s.minutes = 5.0;
            }
            let data = crate::synth::generate(&cfg, p.default_seed()).unwrap();
            let mut closest = f64::INFINITY;
            for tr in &data.traces {
                let z = tr.z_m.as_ref().unwrap();
                for (xy, z) in tr.pos_m.iter().flatten().zip(z) {
                    let q = nalgebra::Vector3::new(xy[0], xy[1], *z);
                    closest = closest.min(data.field.min_dipole_distance(q));
                }
            }
            assert!(
                closest >= 0.3,
                "{p:?}: a phone came {closest} m from a dipole"
            );
        }
    }

    #[test]
    fn milder_levels_interpolate_within_0_01_ut_and_near_floor_is_exact() {
        for level in [FieldLevel::Cluttered, FieldLevel::KneeHeight] {
            let mut cfg = Preset::SimCsl.config();
            level.apply(&mut cfg);
            assert_eq!(cfg.field_eval_stride, 2);
            cfg.walks = 2;
            cfg.walk_duration_s = [20.0, 20.0];
            cfg.ideal_sensors = true;
            let exact = SynthConfig {
                field_eval_stride: 1,
                ..cfg.clone()
            };
            let (a, b) = (
                crate::synth::generate(&cfg, 5).unwrap(),
                crate::synth::generate(&exact, 5).unwrap(),
            );
            let mut worst: f64 = 0.0;
            for (ta, tb) in a.traces.iter().zip(&b.traces) {
                for (ma, mb) in ta.mag_ut.iter().zip(&tb.mag_ut) {
                    worst = worst.max((ma - mb).amax());
                }
            }
            assert!(
                worst < 0.01,
                "{level:?}: stride 2 is {worst} µT off the exact field"
            );
        }
        let mut cfg = Preset::SimCsl.config();
        FieldLevel::NearFloor.apply(&mut cfg);
        assert_eq!(cfg.field_eval_stride, 1);
    }

    #[test]
    fn rebar_follows_the_hand_height_of_the_walk() {
        let mut cfg = Preset::SimTalbot.config();
        cfg.walk.z_hand_m = 1.3;
        FieldLevel::NearFloor.apply(&mut cfg);
        assert_eq!(cfg.field.rebar.z_ref_m, 1.3);
        FieldLevel::KneeHeight.apply(&mut cfg);
        assert!((cfg.field.rebar.z_ref_m - 1.0).abs() < 1e-12);
        FieldLevel::Furnished.apply(&mut cfg);
        assert_eq!(cfg.field.rebar.z_ref_m, Rebar::default().z_ref_m);
    }
}
