//! A particle filter over a whole trace: no known start, PDR steps as motion, the magnetic
//! map as measurement, the walkable grid as constraint; causal (online) estimates and a
//! genealogy smoother; and trajectory metrics.
//!
//! **State** per particle: position (x, y) in the map frame, heading offset θ between the
//! PDR heading frame and the map frame, a step-length scale s and, optionally, a bias b per
//! map channel (magnetometer calibration differing between traces).
//! **Start**: positions uniform over the walkable area, θ from [`OffsetPrior`], s around
//! [`ParticleConfig::length_scale`].
//! **Motion** per PDR [`Step`](crate::positioning::pdr::Step): `p += s·L·(1 + ε_L)·(cos, sin)(h + θ + ε_h)`, then θ and s
//! random-walk a little.
//! **Measurement**: the map features averaged over the step's samples against the map at the
//! midpoint of the particle's move, Gaussian with the map's variance plus the sensor noise,
//! clipped at [`ParticleConfig::robust_z`] standard deviations (outliers cost a bounded
//! amount) and raised to [`ParticleConfig::likelihood_power`] (neighbouring steps see
//! correlated map errors). A move through a non-walkable cell multiplies the weight by
//! [`ParticleConfig::offmap_penalty`]. Optional window predictions `(t_s, [x, y], σ_m)` (a
//! CNN) add a clipped Gaussian term at the steps that follow them.
//! **Resampling**: systematic, when the effective sample size falls below
//! `ess_fraction · N`, re-seeding `reinit_fraction` of the particles uniformly (recovery from
//! a wrong early lock).
//! **Outputs**: per step the weighted mean (online, causal) and the smoothed mean (the final
//! weights carried back along each particle's ancestry: the genealogy smoother); per sample,
//! the online estimate held from the last step and the smoothed one interpolated between
//! steps. Deterministic by [`ParticleConfig::seed`].
//!
//! **Evaluation**: [`evaluate_traces`] learns a [`Floor`] (map, walkable grid, PDR
//! calibration) from training traces and localizes and scores every test trace.
//!
//! The code is split by job: `config` (settings and inputs), `filter` (particle state,
//! [`run`]), `likelihood` (the measurement model), `smoother` (the
//! genealogy smoother and the per-sample interpolation) and `evaluation` ([`Floor`],
//! [`trajectory_metrics`], [`EvalSummary`]); everything public is re-exported here.
mod config;
mod evaluation;
mod filter;
mod kld;
mod likelihood;
mod smoother;
mod trajectory;

use crate::error::Error;

/// An input error of the filter or the evaluation (no file to name: the inputs are values).
fn bad_input(message: String) -> Error {
    Error::data("", message)
}

pub use config::{FieldModel, OffsetPrior, ParticleConfig, WindowFix};
pub use evaluation::{
    EvalConfig, EvalSummary, Evaluation, Floor, Localization, TraceFeatures, evaluate_traces,
};
pub use filter::{FilterOutput, run};
pub use kld::KldConfig;
pub use trajectory::{TrajectoryMetrics, trajectory_metrics};
