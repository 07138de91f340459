//! The grid of a sweep (σ, scenarios, models, inputs, seeds) and its plan: the measurements
//! whose rows are not in sweep.csv yet, each with the network it needs and its test rotation.
use anyhow::Result;
use magcore::features::FeatureSet;
use magcore::rotation::{Axis, RotationSpec};
use magcore::sweep::{BASELINES, Row, Scenario};
use magnet_model::Arch;
use serde::{Deserialize, Serialize};

use super::Network;
use crate::cli::SweepArgs;
use crate::exit::usage;
use crate::settings::{list, parse};

/// The grid of a sweep, from the flags.
pub(super) struct Grid {
    pub(super) sigmas: Vec<f64>,
    pub(super) scenarios: Vec<Scenario>,
    pub(super) models: Vec<Arch>,
    pub(super) features: Vec<FeatureSet>,
    pub(super) seeds: u64,
}

impl Grid {
    /// Parses and checks the grid flags.
    pub(super) fn parse(a: &SweepArgs) -> Result<Grid> {
        let sigmas: Vec<f64> = list(&a.sigmas)
            .iter()
            .map(|s| parse::<f64>("--sigmas", s))
            .collect::<Result<_>>()?;
        if sigmas.iter().any(|s| !(s.is_finite() && *s >= 0.0)) {
            return Err(usage("--sigmas: angles must be numbers >= 0"));
        }
        let scenarios: Vec<Scenario> = list(&a.scenarios)
            .iter()
            .map(|s| parse::<Scenario>("--scenarios", s))
            .collect::<Result<_>>()?;
        let models: Vec<Arch> = list(&a.models)
            .iter()
            .map(|m| parse::<Arch>("--models", m))
            .collect::<Result<_>>()?;
        let features: Vec<FeatureSet> = list(&a.features)
            .iter()
            .map(|f| parse::<FeatureSet>("--features", f))
            .collect::<Result<_>>()?;
        if a.seeds == 0 {
            return Err(usage("--seeds must be at least 1"));
        }
        Ok(Grid {
            sigmas,
            scenarios,
            models,
            features,
            seeds: a.seeds,
        })
    }

    pub(super) fn has_axes(&self) -> bool {
        self.scenarios.contains(&Scenario::Axes)
    }

    /// The unrotated networks of the `axes` scenario (experiment 1).
    pub(super) fn axes_networks(&self) -> Vec<Network> {
        let mut out = Vec::new();
        for seed in 0..self.seeds {
            for &arch in &self.models {
                for &features in &self.features {
                    out.push(Network {
                        features,
                        arch,
                        train_rotation: RotationSpec::None,
                        seed,
                    });
                }
            }
        }
        out
    }
}

/// What is still to measure for one (scenario, features, σ, network): its model row and,
/// beside the first network, the baseline rows.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(super) struct Measurement {
    pub(super) scenario: Scenario,
    pub(super) features: FeatureSet,
    pub(super) sigma: f64,
    pub(super) network: Network,
    pub(super) test_rotation: RotationSpec,
    pub(super) model_row: bool,
    pub(super) baseline_rows: bool,
}

/// The rotation a scenario applies to the test data at σ.
pub(super) fn test_rotation(scenario: Scenario, sigma: f64) -> RotationSpec {
    match scenario {
        Scenario::Fix => RotationSpec::Fixed {
            axis: Axis::All,
            deg: sigma,
        },
        _ => RotationSpec::Random {
            sigma_deg: sigma,
            period_s: 1.0,
        },
    }
}

/// The measurements of the grid whose rows are not in `rows` yet.
pub(super) fn plan(grid: &Grid, rows: &[Row]) -> Vec<Measurement> {
    let has = |key: &str| rows.iter().any(|r| r.key() == key);
    let mut todo = Vec::new();
    for seed in 0..grid.seeds {
        for (k, &arch) in grid.models.iter().enumerate() {
            for &f in &grid.features {
                for &scen in grid.scenarios.iter().filter(|s| **s != Scenario::Axes) {
                    for &sigma in &grid.sigmas {
                        let key = |m: &str| format!("{scen},{},{m},{sigma},{seed}", f.name());
                        let model_row = !has(&key(arch.name()));
                        let baseline_rows = k == 0 && BASELINES.iter().any(|b| !has(&key(b)));
                        if !model_row && !baseline_rows {
                            continue;
                        }
                        let test_rotation = test_rotation(scen, sigma);
                        // The invariant input needs one model; raw needs one per trained rotation.
                        let train_rotation = match (f, scen) {
                            (FeatureSet::Inv, _) | (_, Scenario::Test) => RotationSpec::None,
                            _ if sigma == 0.0 => RotationSpec::None,
                            _ => test_rotation,
                        };
                        todo.push(Measurement {
                            scenario: scen,
                            features: f,
                            sigma,
                            network: Network {
                                features: f,
                                arch,
                                train_rotation,
                                seed,
                            },
                            test_rotation,
                            model_row,
                            baseline_rows,
                        });
                    }
                }
            }
        }
    }
    todo
}

impl Measurement {
    /// The measurement's identity in unit results: `scenario,features,sigma,seed`.
    pub(super) fn key(&self) -> String {
        format!(
            "{},{},{},{}",
            self.scenario,
            self.features.name(),
            self.sigma,
            self.network.seed
        )
    }
}
