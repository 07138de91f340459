//! Baselines against MagNet: a plain CNN (no dilation) and an LSTM regressor.
//!
//! - **Plain CNN** ([`cnn_layers`]): MagNetS's 7 layers and filters (32 32 64 64 64 64 128),
//!   dilation 1 everywhere and kernel 7 everywhere (MagNet's growing kernels exist to cover
//!   the window with dilation; without it they would only add parameters). Receptive field
//!   43 samples (0.86 s at 50 Hz) instead of MagNet's > 2000: the global mean then averages
//!   local patterns, which is exactly what the comparison isolates.
//! - **LSTM** ([`LstmRegressor`]): one unidirectional LSTM over the window's samples
//!   (input = the feature channels of one sample), its last hidden state -> Dense 2.
use burn::nn::{Linear, LinearConfig, Lstm, LstmConfig};
use burn::prelude::*;

use crate::magnet::{ConvLayer, MAGNET_S_FILTERS};

/// Kernel size of every layer of the plain-CNN baseline.
pub const CNN_KERNEL: usize = 7;

/// Layer table of the plain-CNN baseline: MagNetS filters, kernel 7, dilation 1.
pub fn cnn_layers() -> Vec<ConvLayer> {
    MAGNET_S_FILTERS
        .iter()
        .map(|&filters| ConvLayer {
            filters,
            kernel: CNN_KERNEL,
            dilation: 1,
        })
        .collect()
}

/// Configuration of an [`LstmRegressor`].
#[derive(Config, Debug, PartialEq)]
pub struct LstmRegressorConfig {
    /// Input channels (features per sample).
    pub in_channels: usize,
    /// LSTM hidden size.
    #[config(default = 96)]
    pub hidden: usize,
}

impl LstmRegressorConfig {
    /// Checks that both sizes are positive.
    pub fn check(&self) -> crate::Result<()> {
        if self.in_channels == 0 {
            return Err(crate::ModelError::config(
                "in_channels",
                "must be at least 1",
            ));
        }
        if self.hidden == 0 {
            return Err(crate::ModelError::config(
                "lstm_hidden",
                "must be at least 1",
            ));
        }
        Ok(())
    }

    /// Builds the network.
    pub fn init(&self, device: &Device) -> LstmRegressor {
        LstmRegressor {
            lstm: LstmConfig::new(self.in_channels, self.hidden, true).init(device),
            out: LinearConfig::new(self.hidden, 2).init(device),
        }
    }
}

/// LSTM over time, last hidden state -> Dense 2.
#[derive(Module, Debug)]
pub struct LstmRegressor {
    /// The recurrent layer (batch first).
    pub lstm: Lstm,
    /// Output layer: normalized (x, y).
    pub out: Linear,
}

impl LstmRegressor {
    /// `[batch, channels, time]` -> `[batch, 2]` (normalized position at the last sample).
    pub fn forward(&self, x: Tensor<3>) -> Tensor<2> {
        self.out.forward(self.embed(x)) // [b, 2]
    }

    /// `[batch, channels, time]` -> `[batch, hidden]`: the final LSTM state.
    pub fn embed(&self, x: Tensor<3>) -> Tensor<2> {
        let x = x.swap_dims(1, 2); // [b, t, c]
        let (_, state) = self.lstm.forward(x, None); // state.hidden: [b, hidden]
        state.hidden
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::magnet::MagNetConfig;

    #[test]
    fn cnn_baseline_has_magnet_s_layout_without_dilation() {
        let l = cnn_layers();
        assert_eq!(l.len(), 7);
        assert!(l.iter().all(|l| l.dilation == 1 && l.kernel == CNN_KERNEL));
        assert_eq!(MagNetConfig::new(2, l).receptive_field(), 43);
    }

    #[test]
    fn lstm_maps_batch_channels_time_to_batch_two() {
        let dev = Device::flex();
        let net = LstmRegressorConfig::new(2).with_hidden(8).init(&dev);
        assert_eq!(
            net.forward(Tensor::<3>::zeros([3, 2, 20], &dev)).dims(),
            [3, 2]
        );
        // 4 gates x (input 2x8 + 8 bias + hidden 8x8 + 8 bias) + output 8x2 + 2
        assert_eq!(net.num_params(), 4 * (2 * 8 + 8 + 8 * 8 + 8) + 18);
    }
}
