//! The MagPIE survey protocol: a fixed set of survey paths per building, each walked in both
//! directions in several trials, by a few phones whose sensor errors stay the same over
//! their trials (MagPIE: "each path typically has two walking directions"; the paper's split
//! keeps trials of the same paths in training and test).
//!
//! [`SurveyParams`] (the `[survey]` table of a [`SynthConfig`](super::SynthConfig)) turns a
//! configuration from random routes into a survey; [`SurveyTrial`] names each trace's trial
//! `p<path>-<fwd|rev>-t<trial>`, which [`crate::split::Split::by_path`] groups by.
use serde::{Deserialize, Serialize};

use super::SimRng;
use super::attitude::DEG;
use super::building::Building;
use super::checks::{Checks, within};
use super::random::gauss;
use super::route::survey_paths;
use super::sensor::{SensorModel, SensorParams};
use super::walk::{STOP_M, WalkParams};
use crate::error::Result;
use crate::trace::SurveyTrial;

/// The survey of a building.
///
/// The paths are chosen once per building ([`Building`] and seed) and cover every corridor;
/// each path stops at the first node past a length drawn from `path_length_m`, or earlier at
/// a dead end. The trials per path and direction
/// follow from `minutes`: the smallest number (at least `min_trials`) whose expected walking
/// time, at [`WalkParams::speed_mean_ms`] plus the standing, start and stop, reaches it.
/// Trial `k` of the survey (in the order path, trial, direction) is walked with phone
/// `k mod devices`. With `live_load_share > 0`, the last `round(share × trials)` trials of
/// every path and direction are walked with live loads (session = trial mod the building's
/// live-load sessions), the others without.
///
/// ```
/// use magcore::synth::SurveyParams;
/// let s = SurveyParams::default();
/// assert_eq!((s.devices, s.live_load_share), (3, 0.0));
/// s.validate().unwrap();
/// assert!(SurveyParams { min_trials: 1, ..s }.validate().is_err());
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SurveyParams {
    /// Handheld walking time to aim at, minutes (sets the trials per path and direction).
    pub minutes: f64,
    /// Range of the drawn path lengths, metres.
    pub path_length_m: [f64; 2],
    /// Fewest trials per path and direction (at least 2: one to train on, one to test).
    pub min_trials: usize,
    /// Number of phones, each with its own sensor errors and heading offset.
    pub devices: usize,
    /// Share of the trials of each path and direction walked with live loads (0-1; needs
    /// `building.live_loads > 0`).
    pub live_load_share: f64,
}

impl Default for SurveyParams {
    fn default() -> Self {
        SurveyParams {
            minutes: 60.0,
            path_length_m: [40.0, 70.0],
            min_trials: 3,
            devices: 3,
            live_load_share: 0.0,
        }
    }
}

impl SurveyParams {
    /// Checks the ranges; errors name the key (`survey.<name>`).
    pub fn validate(&self) -> Result<()> {
        let check = Checks("survey.");
        within!(check, self.minutes, 1.0..=1440.0, " minutes")?;
        check.ordered("path_length_m", self.path_length_m, 5.0..=1000.0, " m")?;
        within!(check, self.min_trials, 2..=100, "")?;
        within!(check, self.devices, 1..=100, "")?;
        within!(check, self.live_load_share, 0.0..=1.0, "")?;
        Ok(())
    }
}

/// One phone of the survey: its sensor errors and heading offset, drawn once.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Device {
    pub sensor: SensorModel,
    /// Heading offset from the walking direction, radians.
    pub heading_offset_rad: f64,
}

impl Device {
    /// Draws a phone: the sensor errors as for a random walk, then the heading offset
    /// N(0, [`WalkParams::heading_offset_sd_deg`]).
    pub fn draw(sensor: &SensorParams, ideal: bool, walk: &WalkParams, rng: &mut SimRng) -> Device {
        let sensor = SensorModel::draw(sensor, ideal, rng);
        let heading_offset_rad = walk.heading_offset_sd_deg * DEG * gauss(rng);
        Device {
            sensor,
            heading_offset_rad,
        }
    }
}

/// One planned trial: what is walked, with which phone, in which live-load session.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct PlannedTrial {
    pub trial: SurveyTrial,
    pub device: usize,
    /// Live-load session, `None` for the static field.
    pub session: Option<usize>,
}

/// The survey of a building: its paths (polylines, metres) and its trials in order.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Survey {
    pub paths: Vec<Vec<[f64; 2]>>,
    pub trials: Vec<PlannedTrial>,
    pub trials_per_direction: usize,
}

impl Survey {
    /// Plans the survey of `building` (see [`SurveyParams`]).
    pub fn plan(
        params: &SurveyParams,
        walk: &WalkParams,
        building: &Building,
        rng: &mut SimRng,
    ) -> Result<Survey> {
        let nodes = survey_paths(building, params.path_length_m, rng)?;
        let paths: Vec<Vec<[f64; 2]>> = nodes
            .iter()
            .map(|p| p.iter().map(|&n| building.nodes[n]).collect())
            .collect();
        let overhead_s = walk.stand_s + walk.start_ramp_s + 2.0 * STOP_M / walk.speed_mean_ms;
        let round_s: f64 = paths
            .iter()
            .map(|p| 2.0 * (polyline_length_m(p) / walk.speed_mean_ms + overhead_s))
            .sum();
        let per_direction = ((params.minutes * 60.0 / round_s).ceil() as usize)
            .max(params.min_trials)
            .min(1000);
        let sessions = building.live_loads.len();
        let live_from = per_direction
            - ((params.live_load_share * per_direction as f64).round() as usize).min(per_direction);
        let mut trials = Vec::with_capacity(paths.len() * per_direction * 2);
        for path in 0..paths.len() {
            for trial in 0..per_direction {
                for reverse in [false, true] {
                    let session = (sessions > 0 && trial >= live_from).then(|| trial % sessions);
                    trials.push(PlannedTrial {
                        trial: SurveyTrial {
                            path,
                            reverse,
                            trial,
                        },
                        device: trials.len() % params.devices,
                        session,
                    });
                }
            }
        }
        Ok(Survey {
            paths,
            trials,
            trials_per_direction: per_direction,
        })
    }

    /// The polyline walked by `t`: its path, reversed for the reverse direction.
    pub fn polyline(&self, t: &SurveyTrial) -> Vec<[f64; 2]> {
        let mut p = self.paths[t.path].clone();
        if t.reverse {
            p.reverse();
        }
        p
    }
}

/// Length of a polyline, metres.
pub(super) fn polyline_length_m(p: &[[f64; 2]]) -> f64 {
    p.windows(2)
        .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn survey_trial_names_round_trip_and_reject_other_text() {
        for t in [
            SurveyTrial {
                path: 0,
                reverse: false,
                trial: 0,
            },
            SurveyTrial {
                path: 12,
                reverse: true,
                trial: 31,
            },
        ] {
            assert_eq!(SurveyTrial::parse(&t.name()), Some(t));
        }
        for bad in [
            "",
            "p1",
            "p01-up-t1",
            "p01-fwd-1",
            "p01-fwd-t1-x",
            "q01-fwd-t1",
        ] {
            assert_eq!(SurveyTrial::parse(bad), None, "{bad}");
        }
    }

    #[test]
    fn plan_walks_every_path_both_ways_at_least_min_trials_times_and_rotates_devices() {
        let b = Building::for_tests(1);
        let params = SurveyParams {
            minutes: 5.0,
            ..SurveyParams::default()
        };
        let s = Survey::plan(
            &params,
            &WalkParams::default(),
            &b,
            &mut SimRng::seed_from_u64(2),
        )
        .unwrap();
        assert!(s.trials_per_direction >= params.min_trials);
        assert_eq!(s.trials.len(), s.paths.len() * 2 * s.trials_per_direction);
        for path in 0..s.paths.len() {
            for reverse in [false, true] {
                let n = s
                    .trials
                    .iter()
                    .filter(|t| t.trial.path == path && t.trial.reverse == reverse)
                    .count();
                assert_eq!(n, s.trials_per_direction);
            }
        }
        let devices: std::collections::BTreeSet<usize> =
            s.trials.iter().map(|t| t.device).collect();
        assert_eq!(devices.len(), params.devices);
        assert!(
            s.trials.iter().all(|t| t.session.is_none()),
            "no live loads by default"
        );
    }
}
