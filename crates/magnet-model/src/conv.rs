//! PyTorch-style `padding='same'` dilated 1D convolution, in three interchangeable
//! implementations sharing the same parameters (weight `[out, in, k]`, bias `[out]`,
//! PyTorch's count), so a checkpoint loads into any of them.
//!
//! - [`ConvImpl::Dilated`] (default): the exact-taps kernel of [`crate::dilated`], one GEMM
//!   per tap over only the output positions whose input is inside the window, bias and
//!   ReLU ([`SameConv1d::forward_relu`]) fused, with its own autodiff backward.
//! - [`ConvImpl::Burn`]: burn's `conv1d` with explicit (left, right) padding; computes
//!   every tap, also those that only ever read zero padding.
//! - [`ConvImpl::Sparse`]: only taps whose offset o = j·d − left satisfies
//!   |o| < W can touch a real sample; the weight is sliced to that (contiguous) tap
//!   range and burn's `conv1d` runs with the padding reduced to (−o_first, o_last).
//!   With W = 200 this drops 14 of the 20 taps of MagNet's last layer and 4 of 16 of
//!   the sixth. The tap set depends on W, so it is computed from `x.dims()` per call.
//!
//! Two composed-op alternatives are kept as measurement knobs ([`SparseStrategy`]):
//! an im2col over the useful taps + one matmul (slower than `conv1d` on flex: the
//! shifted copies and the `cat` cost more memory traffic than the matmul saves), and a
//! per-tap matmul over only the valid input range, zero-padded into place and summed
//! (no multiply by padding at all, but k_eff pads + adds per layer; used as the
//! fallback when the useful offsets don't straddle 0). All are tested equal, with
//! gradients, to `Burn`.
//!
//! Padding follows PyTorch: total = d·(k−1), left = total / 2 (floor), right = the
//! rest; `y[t] = Σ_j w[j]·x[t + j·d − left]`, zero outside 0..W.

use burn::module::Param;
use burn::nn::Initializer;
use burn::prelude::*;
use burn::tensor::module::conv1d;
use burn::tensor::ops::{ConvOptions, PadMode};
use serde::{Deserialize, Serialize};

use crate::dilated::gemm::{GemmKernel, gemm_kernel};
use crate::numerics::Numerics;

/// Which implementation [`SameConv1d::forward`] uses; both give the same result.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ConvImpl {
    /// burn's `conv1d` over the padded input (computes every tap).
    Burn,
    /// Skips the taps that only read zero padding (|offset| ≥ W): burn's `conv1d`
    /// with the weight sliced to the useful taps and the padding reduced to match.
    Sparse,
    /// Exact useful taps and ranges, bias and ReLU fused, own backward
    /// ([`crate::dilated`]); falls back to `Sparse` for tensors other than f32.
    #[default]
    Dilated,
}

impl ConvImpl {
    /// Lower-case name ("dilated", "sparse", "burn"), as in configs.
    pub fn name(self) -> &'static str {
        match self {
            ConvImpl::Burn => "burn",
            ConvImpl::Sparse => "sparse",
            ConvImpl::Dilated => "dilated",
        }
    }
}

impl std::str::FromStr for ConvImpl {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "dilated" => Ok(ConvImpl::Dilated),
            "sparse" => Ok(ConvImpl::Sparse),
            "burn" => Ok(ConvImpl::Burn),
            other => Err(format!("`{other}` is not one of: dilated, sparse, burn")),
        }
    }
}

/// Configuration of a [`SameConv1d`].
#[derive(Config, Debug)]
pub struct SameConv1dConfig {
    /// Input channels.
    pub in_channels: usize,
    /// Output channels (filters).
    pub out_channels: usize,
    /// Kernel size k.
    pub kernel: usize,
    /// Dilation d.
    pub dilation: usize,
    /// Implementation used by `forward`.
    #[config(default = "ConvImpl::default()")]
    pub imp: ConvImpl,
}

impl SameConv1dConfig {
    /// Builds the layer with PyTorch's default initialization (weight and bias
    /// uniform in ±1/√(in·k)).
    pub fn init(&self, device: &Device) -> SameConv1d {
        let fan_in = self.in_channels * self.kernel;
        let fan_out = self.out_channels * self.kernel;
        let init = Initializer::KaimingUniform {
            gain: 1.0 / 3.0f64.sqrt(),
            fan_out_only: false,
        };
        let weight = init.init_with(
            [self.out_channels, self.in_channels, self.kernel],
            Some(fan_in),
            Some(fan_out),
            device,
        );
        let bias = init.init_with([self.out_channels], Some(fan_in), None, device);
        SameConv1d {
            weight,
            bias,
            kernel: self.kernel,
            dilation: self.dilation,
            imp: self.imp,
            numerics: Numerics::Fast,
        }
    }
}

/// Dilated 1D convolution with PyTorch `padding='same'` (output length = input length).
#[derive(Module, Debug)]
pub struct SameConv1d {
    /// Weight `[out_channels, in_channels, kernel]` (PyTorch's layout).
    pub weight: Param<Tensor<3>>,
    /// Bias `[out_channels]`.
    pub bias: Param<Tensor<1>>,
    /// Kernel size k.
    pub kernel: usize,
    /// Dilation d.
    pub dilation: usize,
    /// Implementation used by `forward` (not part of the record).
    #[module(skip)]
    pub imp: ConvImpl,
    /// Order of the sums of [`ConvImpl::Dilated`]: its products on the `gemm` crate
    /// (`Fast`) or on the portable fixed-order kernel (`Reproducible`; not part of the
    /// record).
    #[module(skip)]
    pub numerics: Numerics,
}

/// PyTorch 'same' padding (left, right) for kernel `k`, dilation `d`.
pub fn same_padding(kernel: usize, dilation: usize) -> (usize, usize) {
    let total = dilation * kernel.saturating_sub(1);
    let left = total / 2;
    (left, total - left)
}

/// The contiguous range of taps `j` whose offset `j·d − left` lies in (−W, W),
/// i.e. that read at least one real sample of a length-`w` input.
pub fn useful_taps(kernel: usize, dilation: usize, w: usize) -> core::ops::Range<usize> {
    let (left, _) = same_padding(kernel, dilation);
    let offset = |j: usize| j as i64 * dilation as i64 - left as i64;
    let w = w as i64;
    let first = (0..kernel).find(|&j| offset(j) > -w);
    match first {
        Some(first) => {
            let end = (first..kernel).find(|&j| offset(j) >= w).unwrap_or(kernel);
            first..end
        }
        None => 0..0,
    }
}

impl SameConv1d {
    /// Returns a copy of the layer using implementation `imp` (same parameters).
    pub fn with_imp(mut self, imp: ConvImpl) -> Self {
        self.imp = imp;
        self
    }

    /// Applies the convolution: `[batch, in, time]` -> `[batch, out, time]`.
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        match self.imp {
            ConvImpl::Burn => self.forward_burn(x),
            ConvImpl::Sparse => self.forward_sparse(x),
            ConvImpl::Dilated if self.dilated_runs(&x) => self.forward_dilated(x, false),
            ConvImpl::Dilated => self.forward_sparse(x),
        }
    }

    /// `relu(forward(x))`, with the ReLU fused into the convolution's output pass (and
    /// its mask into the backward) under [`ConvImpl::Dilated`].
    pub fn forward_relu(&self, x: Tensor<3>) -> Tensor<3> {
        match self.imp {
            ConvImpl::Dilated if self.dilated_runs(&x) => self.forward_dilated(x, true),
            _ => burn::tensor::activation::relu(self.forward(x)),
        }
    }

    fn dilated_runs(&self, x: &Tensor<3>) -> bool {
        crate::dilated::op::supports(x.dtype())
            && crate::dilated::op::supports(self.weight.val().dtype())
    }

    /// Returns a copy of the layer summing in the order of `numerics` (same parameters).
    pub fn with_numerics(mut self, numerics: Numerics) -> Self {
        self.numerics = numerics;
        self
    }

    fn forward_dilated(&self, x: Tensor<3>, relu: bool) -> Tensor<3> {
        let kernel = match self.numerics {
            Numerics::Fast => gemm_kernel(),
            Numerics::Reproducible => GemmKernel::Portable,
        };
        crate::dilated::op::dilated_conv1d(
            x,
            self.weight.val(),
            self.bias.val(),
            self.dilation,
            relu,
            kernel,
        )
    }

    fn forward_burn(&self, x: Tensor<3>) -> Tensor<3> {
        let (left, right) = same_padding(self.kernel, self.dilation);
        let options = ConvOptions::new_with_padding([1], [(left, right)], [self.dilation], 1);
        conv1d(x, self.weight.val(), Some(self.bias.val()), options)
    }

    fn forward_sparse(&self, x: Tensor<3>) -> Tensor<3> {
        self.forward_strategy(x, SparseStrategy::TapConv)
    }

    /// Sparse forward with an explicit strategy (for measurements).
    #[doc(hidden)]
    pub fn forward_strategy(&self, x: Tensor<3>, strategy: SparseStrategy) -> Tensor<3> {
        let [batch, _, w] = x.dims();
        let [cout, _, _] = self.weight.dims();
        let taps = useful_taps(self.kernel, self.dilation, w);
        let bias = self.bias.val().reshape([1, cout, 1]);
        if taps.is_empty() {
            // Only padding is read: the output is the bias. The zero term keeps the
            // weight and input in the graph so their (zero) gradients exist, as with
            // `ConvImpl::Burn` (the optimizer then treats both implementations alike).
            let zero = (self.weight.val().sum() + x.sum()).reshape([1, 1, 1]) * 0.0;
            return bias.expand([batch, cout, w]) + zero;
        }
        match strategy {
            SparseStrategy::Im2col => self.im2col(x, taps) + bias,
            SparseStrategy::OutShift => self.out_shift(x, taps) + bias,
            SparseStrategy::TapConv => {
                let (first, last) = (self.offset(taps.start), self.offset(taps.end - 1));
                if first <= 0 && last >= 0 {
                    self.tap_conv(x, taps)
                } else {
                    self.out_shift(x, taps) + bias
                }
            }
        }
    }

    /// burn's conv1d over the useful taps only: the weight restricted to `taps` and the
    /// padding reduced to (−first offset, last offset). Requires first ≤ 0 ≤ last.
    fn tap_conv(&self, x: Tensor<3>, taps: core::ops::Range<usize>) -> Tensor<3> {
        let [cout, cin, _] = self.weight.dims();
        let left = (-self.offset(taps.start)) as usize;
        let right = self.offset(taps.end - 1) as usize;
        let weight = self.weight.val().slice([0..cout, 0..cin, taps]);
        let options = ConvOptions::new_with_padding([1], [(left, right)], [self.dilation], 1);
        conv1d(x, weight, Some(self.bias.val()), options)
    }

    fn offset(&self, j: usize) -> i64 {
        let (left, _) = same_padding(self.kernel, self.dilation);
        j as i64 * self.dilation as i64 - left as i64
    }

    /// Shifted copies of the input per useful tap, stacked on channels, one matmul.
    fn im2col(&self, x: Tensor<3>, taps: core::ops::Range<usize>) -> Tensor<3> {
        let [_, cin, w] = x.dims();
        let [cout, _, _] = self.weight.dims();
        // [batch, k_eff·cin, w], tap-major (row = tap·cin + channel).
        let cols: Vec<Tensor<3>> = taps
            .clone()
            .map(|j| shift_time(x.clone(), self.offset(j), w))
            .collect();
        let cols = Tensor::cat(cols, 1);
        let k_eff = taps.len();
        // [cout, cin, k_eff] -> [cout, k_eff, cin] -> [1, cout, k_eff·cin]
        let wsel = self
            .weight
            .val()
            .slice([0..cout, 0..cin, taps])
            .swap_dims(1, 2)
            .reshape([1, cout, k_eff * cin]);
        wsel.matmul(cols)
    }

    /// Per tap, a matmul over only the input samples that reach the output, shifted
    /// into place by zero padding, and summed: no multiplication by padding.
    fn out_shift(&self, x: Tensor<3>, taps: core::ops::Range<usize>) -> Tensor<3> {
        let [b, cin, w] = x.dims();
        let [cout, _, _] = self.weight.dims();
        let weight = self.weight.val();
        let device = x.device();
        taps.map(|j| {
            let o = self.offset(j);
            let wj = weight
                .clone()
                .slice([0..cout, 0..cin, j..j + 1])
                .reshape([1, cout, cin]);
            if o >= 0 {
                let o = o as usize;
                wj.matmul(x.clone().slice([0..b, 0..cin, o..w]))
                    .pad([(0, o)], PadMode::Constant(0.0))
            } else {
                let o = (-o) as usize;
                wj.matmul(x.clone().slice([0..b, 0..cin, 0..w - o]))
                    .pad([(o, 0)], PadMode::Constant(0.0))
            }
        })
        .reduce(|acc, part| acc + part)
        .unwrap_or_else(|| Tensor::zeros([b, cout, w], &device))
    }
}

/// How the sparse convolution is computed (measurement knob).
#[doc(hidden)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SparseStrategy {
    /// im2col restricted to useful taps, one matmul.
    Im2col,
    /// per-tap matmul on the valid input range, shifted and summed.
    OutShift,
    /// burn's conv1d with the weight restricted to the useful taps.
    TapConv,
}

/// y[.., t] = x[.., t + o] for 0 ≤ t + o < w, else 0 (requires |o| < w).
fn shift_time(x: Tensor<3>, o: i64, w: usize) -> Tensor<3> {
    let [b, c, _] = x.dims();
    if o == 0 {
        x
    } else if o > 0 {
        let o = o as usize;
        x.slice([0..b, 0..c, o..w])
            .pad([(0, o)], PadMode::Constant(0.0))
    } else {
        let o = (-o) as usize;
        x.slice([0..b, 0..c, 0..w - o])
            .pad([(o, 0)], PadMode::Constant(0.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Tolerance;
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64Mcg;

    fn random_tensor<const D: usize>(shape: [usize; D], seed: u64, device: &Device) -> Tensor<D> {
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        let n: usize = shape.iter().product();
        let v: Vec<f32> = (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect();
        Tensor::from_data(TensorData::new(v, shape), device)
    }

    fn layer(
        cin: usize,
        cout: usize,
        k: usize,
        d: usize,
        seed: u64,
        device: &Device,
    ) -> SameConv1d {
        let weight = random_tensor([cout, cin, k], seed, device);
        let bias = random_tensor([cout], seed + 1, device);
        SameConv1d {
            weight: Param::from_tensor(weight),
            bias: Param::from_tensor(bias),
            kernel: k,
            dilation: d,
            imp: ConvImpl::Burn,
            numerics: Numerics::Fast,
        }
    }

    fn check_padding(k: usize, d: usize, expected: [f32; 10], imp: ConvImpl) {
        let device = Device::flex();
        let w: Vec<f32> = (0..k).map(|i| i as f32).collect();
        let conv = SameConv1d {
            weight: Param::from_tensor(Tensor::from_data(TensorData::new(w, [1, 1, k]), &device)),
            bias: Param::from_tensor(Tensor::zeros([1], &device)),
            kernel: k,
            dilation: d,
            imp,
            numerics: Numerics::Fast,
        };
        let x: Vec<f32> = (0..10).map(|i| i as f32).collect();
        let x = Tensor::<3>::from_data(TensorData::new(x, [1, 1, 10]), &device);
        let y = conv.forward(x);
        y.into_data().assert_approx_eq::<f32>(
            &TensorData::new(expected.to_vec(), [1, 1, 10]),
            Tolerance::default(),
        );
    }

    const K4D2: [f32; 10] = [11., 16., 22., 28., 34., 40., 46., 22., 25., 8.];
    const K4D1: [f32; 10] = [8., 14., 20., 26., 32., 38., 44., 50., 26., 9.];

    #[test]
    fn every_implementation_matches_pytorch_padding_check() {
        for imp in [ConvImpl::Burn, ConvImpl::Sparse, ConvImpl::Dilated] {
            check_padding(4, 2, K4D2, imp);
            check_padding(4, 1, K4D1, imp);
        }
    }

    #[test]
    fn useful_taps_of_last_magnet_layer_are_the_six_central_ones() {
        assert_eq!(useful_taps(20, 64, 200), 7..13);
        assert_eq!(useful_taps(16, 32, 200), 2..14);
        assert_eq!(useful_taps(5, 1, 200), 0..5);
    }

    #[test]
    fn config_serializes_imp_lowercase() {
        let cfg = SameConv1dConfig::new(2, 4, 5, 1).with_imp(ConvImpl::Sparse);
        let json = serde_json::to_string(&cfg).expect("serialize");
        assert!(json.contains("\"sparse\""), "{json}");
    }

    fn max_abs(t: &TensorData) -> f32 {
        t.as_slice::<f32>()
            .expect("f32")
            .iter()
            .fold(0.0f32, |m, v| m.max(v.abs()))
    }

    fn assert_close(a: Tensor<3>, b: Tensor<3>, what: &str) {
        assert_close_data(a.into_data(), b.into_data(), what);
    }

    fn assert_close_data(a: TensorData, b: TensorData, what: &str) {
        assert_eq!(a.shape(), b.shape(), "{what}: shapes");
        let scale = max_abs(&b).max(1.0);
        let av = a.as_slice::<f32>().expect("f32");
        let bv = b.as_slice::<f32>().expect("f32");
        let err = av
            .iter()
            .zip(bv)
            .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()));
        assert!(
            err <= 1e-5 * scale,
            "{what}: max abs diff {err} (scale {scale})"
        );
    }

    type Outs = (Tensor<3>, Tensor<3>, Tensor<3>, Tensor<1>);

    /// (output, input grad, weight grad, bias grad) of `f(conv, x)`.
    fn run(
        conv: &SameConv1d,
        x: &Tensor<3>,
        probe: &Tensor<3>,
        f: impl Fn(&SameConv1d, Tensor<3>) -> Tensor<3>,
    ) -> Outs {
        let x = x.clone().require_grad();
        let y = f(conv, x.clone());
        let loss = (y.clone() * probe.clone()).sum();
        let grads = loss.backward();
        let gx = x.grad(&grads).expect("input grad");
        let gw = conv.weight.grad(&grads).expect("weight grad");
        let gb = conv.bias.grad(&grads).expect("bias grad");
        (y, gx, gw, gb)
    }

    fn assert_outs_close(a: Outs, b: &Outs, what: &str) {
        assert_close(a.0, b.0.clone(), &format!("{what}: output"));
        assert_close(a.1, b.1.clone(), &format!("{what}: input grad"));
        assert_close(a.2, b.2.clone(), &format!("{what}: weight grad"));
        assert_close_data(
            a.3.into_data(),
            b.3.to_data(),
            &format!("{what}: bias grad"),
        );
    }

    const S_FILTERS: [usize; 7] = [32, 32, 64, 64, 64, 64, 128];
    const XL_FILTERS: [usize; 7] = [32, 32, 64, 64, 96, 128, 256];
    const KERNELS: [usize; 7] = [5, 7, 9, 11, 13, 16, 20];
    const DILATIONS: [usize; 7] = [1, 2, 4, 8, 16, 32, 64];

    fn shapes() -> Vec<(usize, usize, usize, usize)> {
        let mut v = Vec::new();
        for cin0 in [2, 3] {
            for filters in [S_FILTERS, XL_FILTERS] {
                let mut cin = cin0;
                for l in 0..7 {
                    let s = (cin, filters[l], KERNELS[l], DILATIONS[l]);
                    if !v.contains(&s) {
                        v.push(s);
                    }
                    cin = filters[l];
                }
            }
        }
        v
    }

    #[test]
    fn sparse_equals_burn_with_gradients_on_every_magnet_layer() {
        let device = Device::flex().autodiff();
        for (i, (cin, cout, k, d)) in shapes().into_iter().enumerate() {
            for w in [200, 50] {
                let seed = 1000 * i as u64 + w as u64;
                let conv = layer(cin, cout, k, d, seed, &device);
                let x = random_tensor([2, cin, w], seed + 7, &device);
                let probe = random_tensor([2, cout, w], seed + 9, &device);
                let what = format!("cin {cin} cout {cout} k {k} d {d} w {w}");
                let reference = run(&conv, &x, &probe, |c, x| c.forward(x));
                let sparse = conv.clone().with_imp(ConvImpl::Sparse);
                let got = run(&sparse, &x, &probe, |c, x| c.forward(x));
                assert_outs_close(got, &reference, &format!("{what} sparse"));
                for strategy in [
                    SparseStrategy::Im2col,
                    SparseStrategy::OutShift,
                    SparseStrategy::TapConv,
                ] {
                    let got = run(&conv, &x, &probe, |c, x| c.forward_strategy(x, strategy));
                    assert_outs_close(got, &reference, &format!("{what} {strategy:?}"));
                }
            }
        }
    }

    #[test]
    fn sparse_and_dilated_equal_burn_on_windows_shorter_than_the_taps() {
        let device = Device::flex().autodiff();
        // (cin, cout, k, d, w): no useful tap at all (output = bias); only negative
        // offsets (last < 0, the shifted-matmul path); one tap; odd total padding.
        let cases = [
            (64, 128, 20, 64, 16),
            (2, 3, 2, 7, 4),
            (3, 4, 3, 8, 5),
            (3, 4, 4, 1, 3),
        ];
        for (imp, seed0) in [(ConvImpl::Sparse, 77), (ConvImpl::Dilated, 177)] {
            for (i, (cin, cout, k, d, w)) in cases.into_iter().enumerate() {
                let seed = seed0 + 10 * i as u64;
                let conv = layer(cin, cout, k, d, seed, &device);
                let x = random_tensor([2, cin, w], seed + 7, &device);
                let probe = random_tensor([2, cout, w], seed + 9, &device);
                let what = format!("{imp:?} cin {cin} cout {cout} k {k} d {d} w {w}");
                let reference = run(&conv, &x, &probe, |c, x| c.forward(x));
                let other = conv.clone().with_imp(imp);
                let got = run(&other, &x, &probe, |c, x| c.forward(x));
                assert_outs_close(got, &reference, &what);
            }
        }
    }

    /// max |a − b| / max |b| over the tensor.
    fn rel_err(a: TensorData, b: TensorData, what: &str) -> f32 {
        assert_eq!(a.shape(), b.shape(), "{what}: shapes");
        let scale = max_abs(&b).max(f32::MIN_POSITIVE);
        let av = a.as_slice::<f32>().expect("f32");
        let bv = b.as_slice::<f32>().expect("f32");
        av.iter()
            .zip(bv)
            .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()))
            / scale
    }

    /// Output, input, weight and bias gradients of the exact-taps kernel (ReLU fused and
    /// not) against burn's `conv1d` (+ burn's ReLU), every MagNetS / MagNetXL layer shape
    /// (2 and 3 input channels), batch 1 and 64, W = 200: the largest relative error of
    /// each must stay within 1e-4. Prints the worst (`--nocapture`).
    #[test]
    fn dilated_gradients_match_burn_conv1d_on_every_magnet_layer_batch_1_and_64() {
        let device = Device::flex().autodiff();
        let mut worst = [0.0f32; 4];
        for (i, (cin, cout, k, d)) in shapes().into_iter().enumerate() {
            for batch in [1, 64] {
                for relu in [false, true] {
                    let seed = 5000 + 100 * i as u64 + batch as u64;
                    let conv = layer(cin, cout, k, d, seed, &device);
                    let x = random_tensor([batch, cin, 200], seed + 7, &device);
                    let probe = random_tensor([batch, cout, 200], seed + 9, &device);
                    let what = format!("cin {cin} cout {cout} k {k} d {d} b {batch} relu {relu}");
                    let dil = conv.clone().with_imp(ConvImpl::Dilated);
                    let got = run(&dil, &x, &probe, |c, x| {
                        if relu {
                            c.forward_relu(x)
                        } else {
                            c.forward(x)
                        }
                    });
                    // ReLU as y · mask with the mask of the kernel's own output (a constant),
                    // so that an output within rounding of 0 cannot flip the comparison.
                    let mask: Vec<f32> = got
                        .0
                        .to_data()
                        .as_slice::<f32>()
                        .expect("f32")
                        .iter()
                        .map(|&v| if !relu || v > 0.0 { 1.0 } else { 0.0 })
                        .collect();
                    let mask =
                        Tensor::<3>::from_data(TensorData::new(mask, [batch, cout, 200]), &device);
                    let reference = run(&conv, &x, &probe, |c, x| c.forward(x) * mask.clone());
                    let errs = [
                        rel_err(got.0.into_data(), reference.0.to_data(), &what),
                        rel_err(got.1.into_data(), reference.1.to_data(), &what),
                        rel_err(got.2.into_data(), reference.2.to_data(), &what),
                        rel_err(got.3.into_data(), reference.3.to_data(), &what),
                    ];
                    for (w, e) in worst.iter_mut().zip(errs) {
                        *w = w.max(e);
                    }
                    assert!(
                        errs.iter().all(|&e| e <= 1e-4),
                        "{what}: relative errors (y, dx, dw, db) {errs:?}"
                    );
                }
            }
        }
        println!("worst relative errors (y, dx, dw, db): {worst:?}");
    }

    #[test]
    fn parameter_count_matches_pytorch() {
        let device = Device::flex();
        let conv = SameConv1dConfig::new(2, 32, 5, 1).init(&device);
        assert_eq!(conv.num_params(), 32 * 2 * 5 + 32);
    }
}
