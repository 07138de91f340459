//! The numerics mode of a network: how its sums are ordered.
//!
//! [`Numerics::Fast`] (the default) runs the fastest kernels this CPU has, chosen at run time:
//! the `gemm` crate's micro-kernels for the convolution and the dense layers, burn-flex's
//! vector reductions for the mean over time. Some of those sum in an order that follows the
//! vector width (an AVX-512 machine adds 16 lanes where an AVX2 one adds 8), so a training
//! repeats to the digit on one machine but can end elsewhere on a machine with another
//! instruction set (docs/results.md §4a).
//!
//! [`Numerics::Reproducible`] computes every sum of the network in one fixed order written
//! here, whatever the CPU: the convolution's products on the portable kernel of
//! [`crate::dilated`] (vectorized only across independent outputs, never within a sum), the
//! mean over time and both dense layers in [`crate::fixed_order`]. Everything else a training
//! step does is element-wise (ReLU, the loss, Adam), where every lane computes the same IEEE
//! operation at any width. The same command and seed then give the same figures on any
//! x86-64 machine, at a cost in speed measured by `magcli bench --numerics reproducible`.
use serde::{Deserialize, Serialize};

use crate::error::ModelError;

/// How a network orders its sums; see the [module docs](self).
///
/// ```
/// use magnet_model::Numerics;
/// let n: Numerics = "reproducible".parse().unwrap();
/// assert_eq!((n, n.to_string()), (Numerics::Reproducible, "reproducible".to_string()));
/// assert_eq!(Numerics::default(), Numerics::Fast);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Numerics {
    /// The fastest kernels of this CPU (sums may follow its vector width).
    #[default]
    Fast,
    /// One fixed order of every sum, the same on every machine.
    Reproducible,
}

impl Numerics {
    /// Whether this is the default mode (configs leave it out).
    pub fn is_fast(&self) -> bool {
        *self == Numerics::Fast
    }
}

magcore::named_enum!(Numerics, key = "numerics", error = ModelError, {
    Fast => "fast",
    Reproducible => "reproducible",
});
