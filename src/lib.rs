//! magloc: magnetic indoor positioning.
//!
//! This facade re-exports [`magcore`] (math and data, no deep-learning dependency) and
//! [`magnet_model`] (the MagNet networks on burn). Services that only need features,
//! readers or metrics should depend on `magcore` alone.
pub use magcore;
pub use magnet_model;
