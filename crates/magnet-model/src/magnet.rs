//! MagNet: a stack of 'same'-padded dilated 1D convolutions + ReLU, a global mean over time,
//! Dense 64 + ReLU and Dense 2 regressing the normalized (x, y) at the window's last sample.
//!
//! The layer table is data ([`ConvLayer`] rows), so a user can define a variant in TOML;
//! [`MagNetConfig::s`] and [`MagNetConfig::xl`] are the paper's presets.
use burn::nn::{Linear, LinearConfig, Relu};
use burn::prelude::*;
use serde::{Deserialize, Serialize};

use crate::conv::{ConvImpl, SameConv1d, SameConv1dConfig};
use crate::numerics::Numerics;

/// One convolution layer of the table: `filters` outputs, kernel size, dilation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConvLayer {
    /// Output channels.
    pub filters: usize,
    /// Kernel size (taps).
    pub kernel: usize,
    /// Dilation (1 = contiguous taps).
    pub dilation: usize,
}

/// The paper's dilations, layer 1 to 7.
pub const MAGNET_DILATIONS: [usize; 7] = [1, 2, 4, 8, 16, 32, 64];
/// The paper's kernel sizes, layer 1 to 7.
pub const MAGNET_KERNELS: [usize; 7] = [5, 7, 9, 11, 13, 16, 20];
/// MagNetS filters.
pub const MAGNET_S_FILTERS: [usize; 7] = [32, 32, 64, 64, 64, 64, 128];
/// MagNetXL filters.
pub const MAGNET_XL_FILTERS: [usize; 7] = [32, 32, 64, 64, 96, 128, 256];

/// Builds a layer table from per-layer filters, kernels and dilations.
pub fn layer_table(filters: &[usize], kernels: &[usize], dilations: &[usize]) -> Vec<ConvLayer> {
    filters
        .iter()
        .zip(kernels)
        .zip(dilations)
        .map(|((&filters, &kernel), &dilation)| ConvLayer {
            filters,
            kernel,
            dilation,
        })
        .collect()
}

/// Configuration of a [`MagNet`]: input channels, the conv layer table, the dense width.
#[derive(Config, Debug)]
pub struct MagNetConfig {
    /// Input channels (2 for `inv` features, 3 for `raw`).
    pub in_channels: usize,
    /// Convolution layers, first to last.
    pub layers: Vec<ConvLayer>,
    /// Width of the hidden dense layer.
    #[config(default = 64)]
    pub hidden: usize,
    /// Convolution implementation (an execution choice; both give the same result).
    #[config(default = "ConvImpl::default()")]
    pub imp: ConvImpl,
    /// Order of the sums ([`Numerics`]): the CPU's fastest kernels, or one fixed order on
    /// every machine (the dilated convolution and the head of [`crate::fixed_order`]).
    #[config(default = "Numerics::Fast")]
    pub numerics: Numerics,
}

impl PartialEq for MagNetConfig {
    fn eq(&self, o: &Self) -> bool {
        self.in_channels == o.in_channels && self.layers == o.layers && self.hidden == o.hidden
    }
}

impl MagNetConfig {
    /// MagNetS: 362,434 parameters for 2 input channels.
    pub fn s(in_channels: usize) -> Self {
        MagNetConfig::new(
            in_channels,
            layer_table(&MAGNET_S_FILTERS, &MAGNET_KERNELS, &MAGNET_DILATIONS),
        )
    }

    /// MagNetXL: 1,020,066 parameters for 2 input channels.
    pub fn xl(in_channels: usize) -> Self {
        MagNetConfig::new(
            in_channels,
            layer_table(&MAGNET_XL_FILTERS, &MAGNET_KERNELS, &MAGNET_DILATIONS),
        )
    }

    /// Checks that the table is non-empty and every number is positive.
    pub fn check(&self) -> crate::Result<()> {
        use crate::ModelError;
        if self.in_channels == 0 {
            return Err(ModelError::config("in_channels", "must be at least 1"));
        }
        if self.layers.is_empty() {
            return Err(ModelError::config(
                "layers",
                "needs at least one convolution layer",
            ));
        }
        for (i, l) in self.layers.iter().enumerate() {
            for (name, v) in [
                ("filters", l.filters),
                ("kernel", l.kernel),
                ("dilation", l.dilation),
            ] {
                if v == 0 {
                    return Err(ModelError::config(
                        format!("layers[{i}].{name}"),
                        "must be at least 1",
                    ));
                }
            }
        }
        if self.hidden == 0 {
            return Err(ModelError::config("hidden", "must be at least 1"));
        }
        Ok(())
    }

    /// Samples of input one output sample depends on: `1 + Σ d·(k−1)`.
    pub fn receptive_field(&self) -> usize {
        1 + self
            .layers
            .iter()
            .map(|l| l.dilation * l.kernel.saturating_sub(1))
            .sum::<usize>()
    }

    /// Builds the network (burn's default initialization; see [`crate::network`] for the
    /// seeded one used in training).
    pub fn init(&self, device: &Device) -> MagNet {
        let mut cin = self.in_channels;
        let mut convs = Vec::with_capacity(self.layers.len());
        for l in &self.layers {
            convs.push(
                SameConv1dConfig::new(cin, l.filters, l.kernel, l.dilation)
                    .with_imp(self.imp)
                    .init(device),
            );
            cin = l.filters;
        }
        MagNet {
            convs,
            relu: Relu::new(),
            dense: LinearConfig::new(cin, self.hidden).init(device),
            out: LinearConfig::new(self.hidden, 2).init(device),
            numerics: Numerics::Fast,
        }
        .with_numerics(self.numerics)
    }
}

/// The MagNet network (and the plain-CNN baseline, which is MagNet with dilation 1).
#[derive(Module, Debug)]
pub struct MagNet {
    /// Convolution layers, each followed by ReLU.
    pub convs: Vec<SameConv1d>,
    /// Activation.
    pub relu: Relu,
    /// Hidden dense layer (ReLU after).
    pub dense: Linear,
    /// Output layer: normalized (x, y).
    pub out: Linear,
    /// Order of the sums (not part of the record).
    #[module(skip)]
    pub numerics: Numerics,
}

impl MagNet {
    /// `[batch, channels, time]` -> `[batch, 2]` (normalized position at the last sample).
    pub fn forward(&self, x: Tensor<3>) -> Tensor<2> {
        self.output(self.embed(x)) // [b, 2]
    }

    /// `[batch, hidden]` activations of [`MagNet::embed`] -> `[batch, 2]`: the output layer.
    pub fn output(&self, h: Tensor<2>) -> Tensor<2> {
        self.dense_layer(&self.out, h)
    }

    /// `[batch, channels, time]` -> `[batch, hidden]`: the activations of the hidden dense
    /// layer, which the output layer (and an uncertainty head) reads.
    pub fn embed(&self, x: Tensor<3>) -> Tensor<2> {
        let mut h = x; // [b, c_in, t]
        for conv in &self.convs {
            h = conv.forward_relu(h); // [b, filters, t], ReLU fused where the impl can
        }
        let h = match self.numerics {
            Numerics::Fast => {
                let [b, c, _] = h.dims();
                h.mean_dim(2).reshape([b, c])
            }
            Numerics::Reproducible => crate::fixed_order::time_mean(h),
        }; // [b, c_last]
        self.relu.forward(self.dense_layer(&self.dense, h)) // [b, hidden]
    }

    /// `layer(x)`, summed in the order of [`MagNet::numerics`].
    fn dense_layer(&self, layer: &Linear, x: Tensor<2>) -> Tensor<2> {
        match self.numerics {
            Numerics::Fast => layer.forward(x),
            Numerics::Reproducible => crate::fixed_order::linear(layer, x),
        }
    }

    /// The same network computing its convolutions with `imp`.
    pub fn with_conv_impl(mut self, imp: ConvImpl) -> Self {
        self.convs = self.convs.into_iter().map(|c| c.with_imp(imp)).collect();
        self
    }

    /// The same network summing in the order of `numerics` (its convolutions too).
    pub fn with_numerics(mut self, numerics: Numerics) -> Self {
        self.numerics = numerics;
        self.convs = self
            .convs
            .into_iter()
            .map(|c| c.with_numerics(numerics))
            .collect();
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn magnet_s_has_362434_parameters() {
        let net = MagNetConfig::s(2).init(&Device::flex());
        assert_eq!(net.num_params(), 362_434);
    }

    #[test]
    fn magnet_xl_has_1020066_parameters() {
        let net = MagNetConfig::xl(2).init(&Device::flex());
        assert_eq!(net.num_params(), 1_020_066);
    }

    #[test]
    fn forward_maps_batch_channels_time_to_batch_two() {
        let dev = Device::flex();
        let cfg = MagNetConfig::new(3, layer_table(&[8, 8], &[5, 3], &[1, 4]));
        let net = cfg.init(&dev);
        let x = Tensor::<3>::zeros([4, 3, 50], &dev);
        assert_eq!(net.forward(x).dims(), [4, 2]);
    }

    #[test]
    fn layer_table_rejects_unknown_fields() {
        let l: ConvLayer =
            serde_json::from_str(r#"{"filters": 8, "kernel": 3, "dilation": 2}"#).unwrap();
        assert_eq!(
            l,
            ConvLayer {
                filters: 8,
                kernel: 3,
                dilation: 2
            }
        );
        let bad: Result<ConvLayer, _> =
            serde_json::from_str(r#"{"filters": 8, "kernel": 3, "dilation": 2, "stride": 1}"#);
        assert!(bad.unwrap_err().to_string().contains("unknown field"));
    }

    /// PyTorch's `padding='same'` outputs for C = 1, no bias, weights arange(k), input
    /// arange(10), from `/work/shared/tools/peer-bench/magnet_torch.py --check-padding`
    /// (table "Padding check" in /work/shared/tools/peer-bench/README.md).
    #[test]
    fn layers_pad_like_pytorch_same() {
        use burn::module::Param;
        let dev = Device::flex();
        let cases: [(usize, usize, [f32; 10]); 2] = [
            (4, 2, [11., 16., 22., 28., 34., 40., 46., 22., 25., 8.]), // pad 3, 3
            (4, 1, [8., 14., 20., 26., 32., 38., 44., 50., 26., 9.]),  // pad 1, 2 (odd total)
        ];
        for imp in [ConvImpl::Burn, ConvImpl::Sparse, ConvImpl::Dilated] {
            for (k, d, want) in cases {
                let mut conv = SameConv1dConfig::new(1, 1, k, d).with_imp(imp).init(&dev);
                let w: Vec<f32> = (0..k).map(|i| i as f32).collect();
                conv.weight = Param::from_data(TensorData::new(w, [1, 1, k]), &dev);
                conv.bias = Param::from_data(TensorData::new(vec![0f32], [1]), &dev);
                let x = Tensor::<3>::from_data(
                    TensorData::new((0..10).map(|i| i as f32).collect::<Vec<_>>(), [1, 1, 10]),
                    &dev,
                );
                let y = conv.forward(x).into_data().try_to_vec::<f32>().unwrap();
                assert!(
                    y.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-4),
                    "{imp:?} k {k} d {d}: {y:?}"
                );
            }
        }
    }

    #[test]
    fn receptive_field_of_magnet_exceeds_window() {
        assert_eq!(
            MagNetConfig::s(2).receptive_field(),
            1 + 4 + 12 + 32 + 80 + 192 + 480 + 1216
        );
    }

    #[test]
    fn check_names_the_bad_layer() {
        let cfg = MagNetConfig::new(2, layer_table(&[8, 0], &[3, 3], &[1, 2]));
        assert!(
            cfg.check()
                .unwrap_err()
                .to_string()
                .contains("layers[1].filters")
        );
    }
}
