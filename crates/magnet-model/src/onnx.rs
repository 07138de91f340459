//! ONNX export of a trained conv network (cargo feature `onnx`, via burn-onnx).
//!
//! The exported graph contains the [`Normalizer`](magcore::normalize::Normalizer) as
//! constants: its input is `[batch, channels, window]` raw feature windows in physical
//! units, laid out as [`Localizer::predict_windows`] takes them, and its output is
//! `[batch, 2]`, the (x, y) position in metres. No sidecar file is needed.
//!
//! burn-onnx traces one forward pass, so shapes are static: the batch size is fixed at
//! export. The traced forward computes what [`ConvImpl::Burn`](crate::conv::ConvImpl)
//! does (burn's `conv1d` with PyTorch 'same' padding) and takes the mean over time as a
//! sum divided by the length (burn-onnx 0.22 does not lower `mean_dim`). LSTM networks are
//! not exported.
use std::path::Path;

use burn::module::Param;
use burn::prelude::*;
use burn::tensor::module::conv1d;
use burn::tensor::ops::ConvOptions;
use burn_onnx::export::OnnxExporter;

use crate::conv::same_padding;
use crate::error::{ModelError, Result};
use crate::localizer::Localizer;
use crate::magnet::MagNet;
use crate::network::Network;

/// A MagNet with the input and output normalization as parameters (ONNX initializers).
#[derive(Module, Debug)]
struct Exported {
    net: MagNet,
    /// Feature means `[1, C, 1]`.
    feat_mean: Param<Tensor<3>>,
    /// Feature standard deviations `[1, C, 1]`.
    feat_std: Param<Tensor<3>>,
    /// Position means `[1, 2]` (m).
    pos_mean: Param<Tensor<2>>,
    /// Position standard deviations `[1, 2]` (m).
    pos_std: Param<Tensor<2>>,
}

impl Exported {
    /// `[batch, channels, time]` raw features -> `[batch, 2]` metres.
    fn forward(&self, x: Tensor<3>) -> Tensor<2> {
        let net = &self.net;
        let mut h = (x - self.feat_mean.val()) / self.feat_std.val();
        for conv in &net.convs {
            let (left, right) = same_padding(conv.kernel, conv.dilation);
            let options = ConvOptions::new_with_padding([1], [(left, right)], [conv.dilation], 1);
            let y = conv1d(h, conv.weight.val(), Some(conv.bias.val()), options);
            h = net.relu.forward(y); // [b, filters, t]
        }
        let [b, c, t] = h.dims();
        let h = h.sum_dim(2).div_scalar(t as f32).reshape([b, c]); // mean over time
        let h = net.relu.forward(net.dense.forward(h));
        net.out.forward(h) * self.pos_std.val() + self.pos_mean.val()
    }
}

/// A serialized ONNX model of a [`Localizer`] and its tensor shapes.
#[derive(Debug, Clone)]
pub struct OnnxExport {
    bytes: Vec<u8>,
    input_shape: [usize; 3],
}

impl OnnxExport {
    /// The ONNX protobuf.
    pub fn as_bytes(&self) -> &[u8] {
        &self.bytes
    }

    /// Input shape `[batch, channels, window]` (f32, raw feature units).
    pub fn input_shape(&self) -> [usize; 3] {
        self.input_shape
    }

    /// Output shape `[batch, 2]` (f32, x and y in metres).
    pub fn output_shape(&self) -> [usize; 2] {
        [self.input_shape[0], 2]
    }

    /// Writes the model to `path` atomically (temporary file in the same folder, rename).
    pub fn write(&self, path: &Path) -> Result<()> {
        Ok(magcore::durable::write_atomic(path, &self.bytes)?)
    }
}

/// Exports `loc`'s network with its normalizer for a fixed `batch` size.
///
/// Errors: `batch` is 0, the network is an LSTM, or burn-onnx cannot lower the graph.
pub fn export(loc: &Localizer, batch: usize) -> Result<OnnxExport> {
    if batch == 0 {
        return Err(ModelError::config("batch", "must be at least 1"));
    }
    let Network::MagNet(net) = loc.network() else {
        return Err(ModelError::config(
            "arch",
            format!(
                "ONNX export supports the conv archs (s, xl, cnn), not `{}`",
                loc.config().arch
            ),
        ));
    };
    let nz = loc.normalizer();
    let (c, w) = (loc.config().in_channels, loc.window().len);
    if nz.feat_mean.len() != c || nz.feat_std.len() != c {
        return Err(ModelError::Input(format!(
            "normalizer has {} means and {} deviations for {c} channels",
            nz.feat_mean.len(),
            nz.feat_std.len()
        )));
    }
    let device = Device::flex();
    let param3 = |v: &[f32]| Param::from_data(TensorData::new(v.to_vec(), [1, c, 1]), &device);
    let param2 = |v: [f64; 2]| {
        Param::from_data(
            TensorData::new(vec![v[0] as f32, v[1] as f32], [1, 2]),
            &device,
        )
    };
    let model = Exported {
        net: net.clone(),
        feat_mean: param3(&nz.feat_mean),
        feat_std: param3(&nz.feat_std),
        pos_mean: param2(nz.pos_mean),
        pos_std: param2(nz.pos_std),
    };
    let sample = Tensor::<3>::zeros([batch, c, w], &device);
    let onnx = OnnxExporter::new()
        .export(&model, sample, Exported::forward)
        .map_err(|e| ModelError::Export(e.to_string()))?;
    Ok(OnnxExport {
        bytes: onnx.into_bytes(),
        input_shape: [batch, c, w],
    })
}

/// Loads the run directory `run_dir`, exports it for a fixed `batch` size and writes the
/// model to `out` atomically (what `magcli export` does).
pub fn export_run_dir(run_dir: &Path, out: &Path, batch: usize) -> Result<OnnxExport> {
    let loc = Localizer::load(run_dir)?;
    let onnx = export(&loc, batch)?;
    onnx.write(out)?;
    Ok(onnx)
}
