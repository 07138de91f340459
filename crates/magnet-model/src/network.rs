//! [`Network`]: the one module type training and inference use for every [`Arch`], and its
//! serialisable [`NetworkConfig`].
//!
//! Initialization is seeded by our own RNG ([`NetworkConfig::init_seeded`]), not burn's
//! process-wide one (shared by all threads), so the same seed gives the same weights even
//! while other code draws burn random numbers concurrently.
use burn::module::{ModuleMapper, Param, ParamId};
use burn::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Serialize};

use crate::baselines::{LstmRegressor, LstmRegressorConfig, cnn_layers};
use crate::conv::ConvImpl;
use crate::error::{ModelError, Result};
use crate::magnet::{ConvLayer, MagNet, MagNetConfig};
use crate::numerics::Numerics;

/// Network architecture chosen by the user.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Arch {
    /// MagNetS (362,434 parameters at 2 channels).
    S,
    /// MagNetXL (1,020,066 parameters at 2 channels).
    Xl,
    /// Plain CNN baseline: MagNetS filters, kernel 7, no dilation.
    Cnn,
    /// LSTM baseline.
    Lstm,
}

impl Arch {
    /// The network of this architecture for `in_channels` inputs; `layers` replaces the
    /// conv table of S/XL/CNN (an error for LSTM).
    pub fn network(
        self,
        in_channels: usize,
        layers: Option<&[ConvLayer]>,
    ) -> Result<NetworkConfig> {
        let cfg = match (self, layers) {
            (Arch::Lstm, Some(_)) => {
                return Err(ModelError::config(
                    "layers",
                    "a layer table applies to conv archs (s, xl, cnn), not lstm",
                ));
            }
            (Arch::Lstm, None) => NetworkConfig::Lstm(LstmRegressorConfig::new(in_channels)),
            (_, Some(l)) => NetworkConfig::MagNet(MagNetConfig::new(in_channels, l.to_vec())),
            (Arch::S, None) => NetworkConfig::MagNet(MagNetConfig::s(in_channels)),
            (Arch::Xl, None) => NetworkConfig::MagNet(MagNetConfig::xl(in_channels)),
            (Arch::Cnn, None) => {
                NetworkConfig::MagNet(MagNetConfig::new(in_channels, cnn_layers()))
            }
        };
        cfg.check()?;
        Ok(cfg)
    }
}

magcore::named_enum!(Arch, key = "arch", error = ModelError, {
    S => "s",
    Xl => "xl",
    Cnn => "cnn",
    Lstm => "lstm",
});

/// Everything needed to rebuild a [`Network`] (stored in an artifact's config.json).
///
/// Configs written before a MagNet field with a default existed still read: a missing
/// `numerics` (added 2026-12-23) is `fast`, the order every earlier network summed in.
///
/// ```
/// use magnet_model::{Numerics, network::NetworkConfig};
/// let old = r#"{"kind": "magnet", "in_channels": 2, "hidden": 64, "imp": "dilated",
///               "layers": [{"filters": 4, "kernel": 3, "dilation": 1}]}"#;
/// let NetworkConfig::MagNet(c) = serde_json::from_str(old).unwrap() else { panic!() };
/// assert_eq!(c.numerics, Numerics::Fast);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum NetworkConfig {
    /// MagNet-style conv stack (S, XL, CNN baseline, user tables).
    MagNet(MagNetConfig),
    /// LSTM regressor.
    Lstm(LstmRegressorConfig),
}

/// [`NetworkConfig`] as serde reads it, once the defaults of older files are filled in.
#[derive(Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
enum NetworkConfigFile {
    MagNet(MagNetConfig),
    Lstm(LstmRegressorConfig),
}

impl<'de> Deserialize<'de> for NetworkConfig {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        // burn's `Config` derive gives its fields no serde defaults, so they are filled here.
        let mut v = serde_json::Value::deserialize(d)?;
        if let Some(o) = v.as_object_mut()
            && o.get("kind").and_then(serde_json::Value::as_str) == Some("magnet")
        {
            o.entry("numerics").or_insert_with(|| "fast".into());
        }
        Ok(
            match serde_json::from_value(v).map_err(serde::de::Error::custom)? {
                NetworkConfigFile::MagNet(c) => NetworkConfig::MagNet(c),
                NetworkConfigFile::Lstm(c) => NetworkConfig::Lstm(c),
            },
        )
    }
}

impl NetworkConfig {
    /// Input channels.
    pub fn in_channels(&self) -> usize {
        match self {
            NetworkConfig::MagNet(c) => c.in_channels,
            NetworkConfig::Lstm(c) => c.in_channels,
        }
    }

    /// Width of the hidden activations the output layer reads ([`Network::forward_embed`]).
    pub fn hidden(&self) -> usize {
        match self {
            NetworkConfig::MagNet(c) => c.hidden,
            NetworkConfig::Lstm(c) => c.hidden,
        }
    }

    /// Validates sizes.
    pub fn check(&self) -> Result<()> {
        match self {
            NetworkConfig::MagNet(c) => c.check(),
            NetworkConfig::Lstm(c) => c.check(),
        }
    }

    /// Builds the network with burn's initialization (draws from burn's global RNG).
    pub fn init(&self, device: &Device) -> Network {
        match self {
            NetworkConfig::MagNet(c) => Network::MagNet(c.init(device)),
            NetworkConfig::Lstm(c) => Network::Lstm(c.init(device)),
        }
    }

    /// Builds the network with every parameter drawn from `Pcg64Mcg::seed_from_u64(seed)`:
    /// uniform in ±1/√fan_in (PyTorch's default for Conv1d, Linear and their biases).
    /// Parameter ids are their visiting order (0, 1, ...) instead of burn's random ones, so
    /// the weights files of two identical trainings are identical byte for byte (the ids are
    /// written in them, and the optimizer state is keyed by them).
    pub fn init_seeded(&self, device: &Device, seed: u64) -> Network {
        let net = self.init(device);
        let mut mapper = SeededInit {
            rng: Pcg64Mcg::seed_from_u64(seed),
            fan_in: 1,
            next_id: 0,
        };
        net.map(&mut mapper)
    }
}

/// Re-draws every float parameter; fan-in from the shape: conv weight `[out, in, k]` ->
/// in·k, linear weight `[in, out]` -> in, a bias uses the fan-in of the weight before it.
struct SeededInit {
    rng: Pcg64Mcg,
    fan_in: usize,
    /// The id the next parameter gets.
    next_id: u64,
}

impl ModuleMapper for SeededInit {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let shape = param.lazy_shape();
        let dims = shape.as_slice();
        match dims.len() {
            0 | 1 => {}
            2 => self.fan_in = dims[0],
            _ => self.fan_in = dims[1..].iter().product(),
        }
        let bound = 1.0 / (self.fan_in.max(1) as f32).sqrt();
        let n = shape.num_elements();
        let values: Vec<f32> = (0..n)
            .map(|_| self.rng.random_range(-bound..bound))
            .collect();
        let device = param.lazy_device();
        let mut p = Param::from_data(TensorData::new(values, shape), &device);
        p.id = ParamId::from(self.next_id);
        self.next_id += 1;
        p
    }
}

/// Every architecture behind one module type.
// The LSTM variant is ~2.4 KB of handles: moved once per optimizer step, negligible.
#[allow(clippy::large_enum_variant)]
#[derive(Module, Debug)]
pub enum Network {
    /// Conv stack.
    MagNet(MagNet),
    /// LSTM regressor.
    Lstm(LstmRegressor),
}

impl Network {
    /// `[batch, channels, time]` -> `[batch, 2]` (normalized position at the last sample).
    pub fn forward(&self, x: Tensor<3>) -> Tensor<2> {
        match self {
            Network::MagNet(n) => n.forward(x),
            Network::Lstm(n) => n.forward(x),
        }
    }

    /// `[batch, channels, time]` -> (`[batch, 2]` normalized positions, `[batch, hidden]`
    /// activations the output layer reads), from one pass.
    pub fn forward_embed(&self, x: Tensor<3>) -> (Tensor<2>, Tensor<2>) {
        let (h, out) = match self {
            Network::MagNet(n) => {
                let h = n.embed(x);
                (h.clone(), n.output(h))
            }
            Network::Lstm(n) => {
                let h = n.embed(x);
                (h.clone(), n.out.forward(h))
            }
        };
        (out, h)
    }

    /// The same network with convolutions computed by `imp` (no effect on LSTM).
    pub fn with_conv_impl(self, imp: ConvImpl) -> Self {
        match self {
            Network::MagNet(n) => Network::MagNet(n.with_conv_impl(imp)),
            other => other,
        }
    }

    /// The order of the sums of this network: [`Numerics::Fast`] for an LSTM (burn's own
    /// kernels only).
    pub fn numerics(&self) -> Numerics {
        match self {
            Network::MagNet(n) => n.numerics,
            Network::Lstm(_) => Numerics::Fast,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn weights(net: &Network) -> Vec<f32> {
        crate::testutil::params_of(net)
    }

    #[test]
    fn arch_parses_its_names() {
        for a in [Arch::S, Arch::Xl, Arch::Cnn, Arch::Lstm] {
            assert_eq!(a.name().parse::<Arch>().unwrap(), a);
            assert_eq!(
                serde_json::to_string(&a).unwrap(),
                format!("\"{}\"", a.name())
            );
        }
        assert!(
            "m".parse::<Arch>()
                .unwrap_err()
                .to_string()
                .contains("s, xl, cnn, lstm")
        );
    }

    #[test]
    fn seeded_init_is_reproducible_and_seed_dependent() {
        let dev = Device::flex();
        let cfg = Arch::Cnn.network(2, None).unwrap();
        let a = weights(&cfg.init_seeded(&dev, 7));
        assert_eq!(a, weights(&cfg.init_seeded(&dev, 7)));
        assert_ne!(a, weights(&cfg.init_seeded(&dev, 8)));
        // The weights file, parameter ids included, is the same byte for byte.
        let bytes = |seed| crate::artifact::weights_bytes(&cfg.init_seeded(&dev, seed)).unwrap();
        assert_eq!(bytes(7), bytes(7));
    }

    #[test]
    fn network_config_round_trips_through_json() {
        for arch in [Arch::S, Arch::Lstm] {
            let cfg = arch.network(3, None).unwrap();
            let json = serde_json::to_string(&cfg).unwrap();
            assert_eq!(serde_json::from_str::<NetworkConfig>(&json).unwrap(), cfg);
        }
    }

    #[test]
    fn every_arch_gives_batch_by_two() {
        let dev = Device::flex();
        for arch in [Arch::S, Arch::Cnn, Arch::Lstm] {
            let net = arch.network(2, None).unwrap().init_seeded(&dev, 1);
            assert_eq!(
                net.forward(Tensor::<3>::zeros([2, 2, 16], &dev)).dims(),
                [2, 2],
                "{arch}"
            );
        }
    }
}
