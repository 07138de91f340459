//! magnet-model: the MagNet dilated 1D CNN (and CNN / LSTM baselines) on burn's pure-Rust
//! CPU backend, with training ([`train`]), run-directory artifacts ([`artifact`]) and
//! inference ([`Localizer`], [`StreamLocator`], both giving [`Fix`]es).
//!
//! Every network maps `[batch, channels, time]` feature windows to `[batch, 2]`, the
//! normalized (x, y) at the window's last sample; the [`magcore::normalize::Normalizer`]
//! stored with the weights turns it into metres.
//!
//! The three uses of a service, on a model loaded with [`Localizer::load`] (a run directory
//! of `magcli train`; the examples build a small untrained one in memory instead):
//!
//! ```
//! # use burn::prelude::Device;
//! # use magcore::{normalize::Normalizer, pipeline::Pipeline, WindowConfig};
//! # use magnet_model::{artifact::ArtifactConfig, Arch, ConvLayer};
//! # let layers = [ConvLayer { filters: 4, kernel: 3, dilation: 1 }];
//! # let network = Arch::S.network(2, Some(&layers)).unwrap();
//! # let normalizer = Normalizer { feat_mean: vec![0.0; 2], feat_std: vec![1.0; 2],
//! #     pos_mean: [0.0; 2], pos_std: [1.0; 2] };
//! # let cfg = ArtifactConfig { arch: Arch::S, in_channels: 2, network: network.clone(),
//! #     pipeline: Pipeline::default(), window: WindowConfig { len: 16, stride: 4 }, normalizer };
//! # let loc = Localizer::from_parts(cfg, network.init_seeded(&Device::flex(), 3)).unwrap();
//! use magcore::features::ImuSample;
//! use magcore::io::{csv, ReadOptions};
//! use magnet_model::{Localizer, StreamLocator};
//!
//! // 1. Read and featurize: a recording without ground truth (no x,y columns), 4 s at 50 Hz.
//! let mut text = String::from("t,mx,my,mz,ax,ay,az\n");
//! for k in 0..200 {
//!     let t = k as f64 / 50.0;
//!     text += &format!("{t},{},5,-45,0,0,9.81\n", 20.0 + t.sin());
//! }
//! let recording = csv::parse_str(&text, "walk.csv".as_ref(), &ReadOptions::default())?;
//! let trace = &recording.traces[0];
//! assert!(!trace.has_truth());
//! let features = loc.pipeline().prepare(trace)?; // gravity, then the model's features
//! assert_eq!(features.len(), 200);
//!
//! // 2. Localize the recording: a position every 50 samples once a window is full.
//! let positions = loc.locate(trace, 50)?;
//! assert_eq!(positions.len(), (200 - 16) / 50 + 1);
//!
//! // 3. Localize a stream: samples one at a time, here at 100 Hz.
//! let mut stream = StreamLocator::new(&loc, 50)?;
//! let mut fixes = 0;
//! for k in 0..400 {
//!     let t = k as f64 / 100.0;
//!     let s = ImuSample { t_s: t, mag_ut: [20.0 + t.sin(), 5.0, -45.0], acc_ms2: [0.0, 0.0, 9.81], gyro_rads: None };
//!     fixes += stream.push(&s)?.len();
//! }
//! assert_eq!(fixes, positions.len());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![warn(missing_docs)]

pub mod adam;
pub mod artifact;
pub mod baselines;
pub mod bench;
pub mod conv;
pub mod dilated;
pub mod error;
pub mod fixed_order;
pub mod localizer;
pub mod magnet;
pub mod network;
pub mod numerics;
#[cfg(feature = "onnx")]
pub mod onnx;
pub mod stream;
#[cfg(test)]
pub(crate) mod testutil;
pub mod train;
pub mod uncertainty;

pub use error::{ModelError, Result};
pub use localizer::{Fix, Localizer};
/// The data crate this one builds on, so that a service can depend on `magnet-model` alone
/// (`magnet_model::magcore::ImuSample`, say).
pub use magcore;
pub use magnet::{ConvLayer, MagNet, MagNetConfig};
pub use network::{Arch, Network, NetworkConfig};
pub use numerics::Numerics;
pub use stream::StreamLocator;
pub use train::{EpochReport, Loss, Schedule, TrainConfig, TrainOutcome, Training};
pub use uncertainty::Estimate;

/// The README's Rust blocks, compiled as doc-tests (`cargo test` fails when they drift from
/// the API).
#[cfg(doctest)]
#[doc = include_str!("../../../README.md")]
pub struct ReadmeDoctests;
