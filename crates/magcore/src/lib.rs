//! magcore: the math and data of magnetic indoor positioning, with no deep-learning dependency.
//!
//! Readers turn recordings into [`Trace`]s on a uniform clock; [`gravity`] estimates the up
//! direction from the accelerometer; [`features`] computes the raw `(Mx, My, Mz)` or the
//! rotation-invariant `(Mn, Mg)` input; [`rotation`] rotates data as the paper's experiments
//! do; [`window`] cuts traces into network windows; [`metrics`] scores positions.
#![warn(missing_docs)]

pub mod cache;
pub mod error;
pub mod features;
pub mod floorplan;
pub mod gravity;
pub mod io;
pub mod knn;
pub mod magmap;
pub mod metrics;
pub mod normalize;
pub mod particle;
pub mod pdr;
pub mod pipeline;
pub mod resample;
pub mod rotation;
pub mod split;
pub mod synth;
pub mod trace;
pub mod window;

pub use error::{Error, Result};
pub use features::{FeatureMatrix, FeatureSet};
pub use trace::{Trace, TraceMeta};
pub use window::{SequenceSet, WindowConfig, WindowRef};
