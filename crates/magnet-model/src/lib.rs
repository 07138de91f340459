//! magnet-model: the MagNet dilated 1D CNN (and CNN / LSTM baselines) on burn's pure-Rust
//! CPU backend, with training ([`train`]), run-directory artifacts ([`artifact`]) and
//! inference ([`Localizer`], [`StreamLocator`], both giving [`Fix`]es).
//!
//! Every network maps `[batch, channels, time]` feature windows to `[batch, 2]`, the
//! normalized (x, y) at the window's last sample; the [`magcore::normalize::Normalizer`]
//! stored with the weights turns it into metres.
#![warn(missing_docs)]

pub mod artifact;
pub mod baselines;
pub mod bench;
pub mod conv;
pub mod dilated;
pub mod error;
pub mod localizer;
pub mod magnet;
pub mod network;
#[cfg(feature = "onnx")]
pub mod onnx;
pub mod stream;
#[cfg(test)]
pub(crate) mod testutil;
pub mod train;
pub mod uncertainty;

pub use error::{ModelError, Result};
pub use localizer::{Fix, Localizer};
pub use magnet::{ConvLayer, MagNet, MagNetConfig};
pub use network::{Arch, Network, NetworkConfig};
pub use stream::StreamLocator;
pub use train::{EpochReport, Loss, Schedule, TrainConfig, TrainOutcome, Training};
pub use uncertainty::Estimate;

/// The README's Rust blocks, compiled as doc-tests (`cargo test` fails when they drift from
/// the API).
#[cfg(doctest)]
#[doc = include_str!("../../../README.md")]
pub struct ReadmeDoctests;
