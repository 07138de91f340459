//! magcore: the math and data of magnetic indoor positioning, with no deep-learning dependency.
//!
//! It has two halves. The **window pipeline**: readers ([`io`]) turn recordings into
//! [`Trace`]s on a uniform clock; [`gravity`] estimates the up direction from the
//! accelerometer; [`features`] computes the raw `(Mx, My, Mz)` or the rotation-invariant
//! `(Mn, Mg)` input; [`rotation`] rotates data as the paper's experiments do; [`window`] cuts
//! traces into network windows, [`pipeline`] chains these steps, [`split`] divides traces
//! into training, validation and test; [`metrics`] scores positions. **Trajectory-level
//! positioning** ([`positioning`]): pedestrian dead reckoning, a magnetic map, the walkable
//! area and a particle filter that localizes whole traces from an unknown start. Beside
//! both, [`synth`] simulates buildings and hand-held walks, and [`sweep`] analyses the rows
//! of a rotation sweep (threshold angles, summary) from any sweep.csv. One implementation
//! each, used by every module: [`stats`] (quantiles, bootstrap intervals), [`geometry`] (distance, path length,
//! coverage), [`durable`] (atomic, fsynced writes).
//!
//! **The front door.** What a service linking magcore needs is re-exported here: a recording
//! is read into a [`DataSet`] of [`Trace`]s ([`io::read`] with [`ReadOptions`], any
//! [`Format`]; ground truth optional, [`Trace::truth`]), or built sample by sample from
//! [`ImuSample`]s at any rate through a [`StreamResampler`]; a [`Pipeline`] turns traces into
//! [`FeatureSet`] features and [`SequenceSet`] windows ([`WindowConfig`]) under a
//! [`RotationSpec`]; a [`Floor`] learned from surveyed traces localizes a recording with the
//! particle filter ([`Floor::track`], no network and no ground truth needed). Localizing with
//! the network (a recording or a stream) is the `magnet-model` crate's `Localizer` and
//! `StreamLocator`, whose crate documentation shows the three uses end to end.
//!
//! From text to network windows, with the rotation invariance the paper relies on:
//!
//! ```
//! use magcore::io::csv;
//! use magcore::{FeatureSet, Pipeline, ReadOptions, RotationSpec, WindowConfig};
//!
//! // Ten seconds of a phone walking east along y = 0 (t, magnetometer µT, accelerometer
//! // m/s², position m), as a plain CSV.
//! let mut text = String::from("t,mx,my,mz,ax,ay,az,x,y\n");
//! for i in 0..500 {
//!     let t = i as f64 / 50.0;
//!     let wobble = (t * 11.0).sin() * 0.3;
//!     text += &format!("{t},{},{},-45,{wobble},0.2,9.8,{},0\n", 20.0 + (t * 2.0).sin() * 5.0, 3.0 + wobble, t);
//! }
//! let ds = csv::parse_str(&text, "walk.csv".as_ref(), &ReadOptions::default())?;
//! let trace = &ds.traces[0];
//!
//! // Gravity once per trace, then the invariant features (|M|, M·ĝ).
//! let pipeline = Pipeline { features: FeatureSet::Inv, ..Pipeline::default() };
//! let prepared = pipeline.prepare(trace)?;
//! let plain = pipeline.features(&prepared, &RotationSpec::None, 0)?;
//! // The paper's random rotation (σ = 30° per axis, redrawn every second) changes nothing.
//! let rotated = pipeline.features(&prepared, &"random:30".parse()?, 7)?;
//! for (a, b) in plain.data.iter().zip(&rotated.data) {
//!     assert!((a - b).abs() < 1e-3);
//! }
//!
//! // 200-sample windows every 50 samples; the target is the position at the last sample.
//! let set = pipeline.sequences(&[prepared], &RotationSpec::None, 0)?;
//! let windows = set.windows(WindowConfig { len: 200, stride: 50 }, None);
//! assert_eq!(windows.len(), (500 - 200) / 50 + 1);
//! assert!((set.targets(&windows)[0][0] - 199.0 / 50.0).abs() < 1e-9);
//! # Ok::<(), magcore::Error>(())
//! ```
#![warn(missing_docs)]

pub mod augment;
pub mod cache;
pub mod durable;
pub mod error;
pub mod features;
pub mod geometry;
pub mod gravity;
pub mod io;
pub mod knn;
pub mod metrics;
pub mod names;
pub mod normalize;
pub mod pipeline;
pub mod positioning;
pub mod resample;
pub mod rotation;
pub mod split;
pub mod stats;
pub mod sweep;
pub mod synth;
#[cfg(test)]
mod testing;
pub mod trace;
pub mod window;

pub use error::{Error, Result};
pub use features::{FeatureMatrix, FeatureSet, ImuSample};
pub use io::{DataSet, Format, ReadOptions};
pub use pipeline::{Pipeline, Prepared};
pub use positioning::particle::{EvalConfig, FilterOutput, Floor};
pub use resample::{Continuity, StreamResampler};
pub use rotation::RotationSpec;
pub use trace::{DatasetKind, Trace, TraceMeta};
pub use window::{SequenceSet, WindowConfig, WindowRef};
