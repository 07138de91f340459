//! [`Preset`]: the three built-in buildings, ranked like MagPIE's CSL < Talbot < Loomis.
use serde::{Deserialize, Serialize};

use super::building::BuildingParams;
use super::config::SynthConfig;
use super::hold::Hold;
use super::survey::SurveyParams;
use crate::error::{Error, Result};

/// A built-in synthetic building with its walks.
///
/// | preset | footprint | lines | width | columns | elevators / stairs / radiators | walks x duration |
/// |---|---|---|---|---|---|---|
/// | `sim-csl` | 40 x 25 m | 4 x 3 | 2.2 m | 7.5 m | 1 / 2 / no | 24 x 60-90 s (30 min) |
/// | `sim-talbot` | 70 x 40 m | 5 x 3 | 2.5 m | 6.5 m | 2 / 3 / yes | 28 x 60-90 s (35 min) |
/// | `sim-loomis` | 110 x 60 m | 6 x 4 | 2.7 m | 8 m | 3 / 4 / yes | 30 x 75-105 s (45 min) |
///
/// The `-paths` presets survey the same buildings as MagPIE was surveyed (fixed paths, both
/// directions, 120 minutes) with one phone in a steady hold ([`Hold::Steady`], what the
/// paper says of MagPIE); the `-paths-handheld` variants hold three phones freely in the
/// hand ([`Hold::HandHeld`]).
///
/// ```
/// use magcore::synth::Preset;
/// let p = Preset::from_name("sim-talbot").unwrap();
/// assert_eq!(p.config().name, "sim-talbot");
/// assert!(Preset::from_name("talbot").unwrap_err().to_string().contains("sim-loomis"));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Preset {
    /// Small building (CSL-like).
    SimCsl,
    /// Medium building (Talbot-like).
    SimTalbot,
    /// Large building (Loomis-like).
    SimLoomis,
    /// `sim-csl` surveyed as MagPIE was: fixed paths, both directions, repeated trials, one
    /// phone in the steady hold MagPIE's paper describes ([`Preset::config`]).
    SimCslPaths,
    /// `sim-talbot` surveyed as MagPIE was.
    SimTalbotPaths,
    /// `sim-loomis` surveyed as MagPIE was.
    SimLoomisPaths,
    /// The hand-held variant of `sim-csl-paths`: three phones held freely in the hand
    /// (pitch and roll spread of 10-12° between trials, drifts and re-grips within them).
    SimCslPathsHandheld,
    /// The hand-held variant of `sim-talbot-paths`.
    SimTalbotPathsHandheld,
    /// The hand-held variant of `sim-loomis-paths`.
    SimLoomisPathsHandheld,
}

impl Preset {
    /// All presets: the random-route buildings smallest first, then their survey twins, then
    /// the surveys' hand-held variants.
    pub const ALL: [Preset; 9] = [
        Preset::SimCsl,
        Preset::SimTalbot,
        Preset::SimLoomis,
        Preset::SimCslPaths,
        Preset::SimTalbotPaths,
        Preset::SimLoomisPaths,
        Preset::SimCslPathsHandheld,
        Preset::SimTalbotPathsHandheld,
        Preset::SimLoomisPathsHandheld,
    ];

    /// Looks a preset up by name (as `str::parse`); the error lists the allowed names.
    pub fn from_name(name: &str) -> Result<Preset> {
        name.parse()
    }

    /// The preset's fixed default seed (a survey twin has its random-route twin's, so both
    /// have the same building and field).
    pub fn default_seed(self) -> u64 {
        match self.random_route_twin() {
            Preset::SimTalbot => 0x7A1B_2017,
            Preset::SimLoomis => 0x1003_2017,
            _ => 0x0C51_2017,
        }
    }

    /// The random-route building of the same layout and field (itself for those).
    ///
    /// ```
    /// use magcore::synth::Preset;
    /// assert_eq!(Preset::SimTalbotPaths.random_route_twin(), Preset::SimTalbot);
    /// assert_eq!(Preset::SimCsl.random_route_twin(), Preset::SimCsl);
    /// ```
    pub fn random_route_twin(self) -> Preset {
        match self {
            Preset::SimCslPaths | Preset::SimCslPathsHandheld => Preset::SimCsl,
            Preset::SimTalbotPaths | Preset::SimTalbotPathsHandheld => Preset::SimTalbot,
            Preset::SimLoomisPaths | Preset::SimLoomisPathsHandheld => Preset::SimLoomis,
            p => p,
        }
    }

    /// How the phone is held in a survey (`None` for random routes).
    ///
    /// ```
    /// use magcore::synth::{Hold, Preset};
    /// assert_eq!(Preset::SimCslPaths.hold(), Some(Hold::Steady));
    /// assert_eq!(Preset::SimCslPathsHandheld.hold(), Some(Hold::HandHeld));
    /// assert_eq!(Preset::SimCsl.hold(), None);
    /// ```
    pub fn hold(self) -> Option<Hold> {
        match self {
            Preset::SimCslPaths | Preset::SimTalbotPaths | Preset::SimLoomisPaths => {
                Some(Hold::Steady)
            }
            Preset::SimCslPathsHandheld
            | Preset::SimTalbotPathsHandheld
            | Preset::SimLoomisPathsHandheld => Some(Hold::HandHeld),
            _ => None,
        }
    }

    /// Handheld walking time of a survey, minutes: 2 h each, the upper end of MagPIE's scale
    /// (13 h over 3 buildings and 2 platforms is 2.2 h per building and platform;
    /// `docs/synthetic-buildings.md`, "Scale").
    const SURVEY_MINUTES: f64 = 120.0;

    /// The preset's configuration: `sim-csl` is [`SynthConfig::default`]; the larger two
    /// change the walks and the building's layout (the table above).
    pub fn config(self) -> SynthConfig {
        let mut cfg = match self.random_route_twin() {
            Preset::SimCsl => SynthConfig {
                name: self.name().to_string(),
                ..SynthConfig::default()
            },
            Preset::SimTalbot => self.larger(Layout {
                walks: 28,
                walk_duration_s: [60.0, 90.0],
                footprint_m: [70.0, 40.0],
                lines: [5, 3],
                corridor_width_m: 2.5,
                drop_fraction: 0.25,
                column_grid_m: 6.5,
                elevators: 2,
                stairs: 3,
            }),
            _ => self.larger(Layout {
                walks: 30,
                walk_duration_s: [75.0, 105.0],
                footprint_m: [110.0, 60.0],
                lines: [6, 4],
                corridor_width_m: 2.7,
                drop_fraction: 0.35,
                column_grid_m: 8.0,
                elevators: 3,
                stairs: 4,
            }),
        };
        if let Some(hold) = self.hold() {
            cfg.survey = Some(SurveyParams {
                minutes: Self::SURVEY_MINUTES,
                ..SurveyParams::default()
            });
            hold.apply(&mut cfg);
        }
        cfg
    }

    /// [`SynthConfig::default`] with this preset's name, `layout` and radiators.
    fn larger(self, layout: Layout) -> SynthConfig {
        SynthConfig {
            name: self.name().to_string(),
            walks: layout.walks,
            walk_duration_s: layout.walk_duration_s,
            building: BuildingParams {
                footprint_m: layout.footprint_m,
                lines_x: layout.lines[0],
                lines_y: layout.lines[1],
                corridor_width_m: layout.corridor_width_m,
                drop_fraction: layout.drop_fraction,
                column_grid_m: layout.column_grid_m,
                elevators: layout.elevators,
                stairs: layout.stairs,
                radiators: true,
                ..BuildingParams::default()
            },
            ..SynthConfig::default()
        }
    }
}

/// What a larger preset changes (the fields of [`SynthConfig`] and [`BuildingParams`] of
/// the same names).
struct Layout {
    walks: usize,
    walk_duration_s: [f64; 2],
    footprint_m: [f64; 2],
    /// `lines_x`, `lines_y`.
    lines: [usize; 2],
    corridor_width_m: f64,
    drop_fraction: f64,
    column_grid_m: f64,
    elevators: usize,
    stairs: usize,
}

crate::named_enum!(Preset, key = "preset", error = Error, {
    SimCsl => "sim-csl",
    SimTalbot => "sim-talbot",
    SimLoomis => "sim-loomis",
    SimCslPaths => "sim-csl-paths",
    SimTalbotPaths => "sim-talbot-paths",
    SimLoomisPaths => "sim-loomis-paths",
    SimCslPathsHandheld => "sim-csl-paths-handheld",
    SimTalbotPathsHandheld => "sim-talbot-paths-handheld",
    SimLoomisPathsHandheld => "sim-loomis-paths-handheld",
});

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn preset_names_round_trip_and_configs_validate() {
        for p in Preset::ALL {
            assert_eq!(Preset::from_name(p.name()).unwrap(), p);
            assert_eq!(p.to_string().parse::<Preset>().unwrap(), p);
            let c = p.config();
            assert_eq!(c.name, p.name());
            c.validate().unwrap();
        }
    }
}
