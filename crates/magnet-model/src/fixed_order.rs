//! The network's head with every sum in one fixed order ([`crate::Numerics::Reproducible`]):
//! the mean over time and the dense layers as burn operations on Flex (with and without
//! autodiff), computed here instead of by burn-flex's reductions and the `gemm` crate, whose
//! summation order follows the CPU's vector width.
//!
//! Each output's sum runs sequentially over its inputs (the products on the portable kernel
//! of [`crate::dilated::gemm`], which vectorizes only across independent outputs); the
//! backward passes are written the same way. The sizes are the head's (64 windows × 128
//! channels × 64 units): a few hundred thousand multiply-adds per batch, next to the
//! convolution's hundreds of millions.

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Backend, Dispatch, Flex, TensorMetadata, backend_extension};
use burn::nn::Linear;
use burn::prelude::*;

use crate::dilated::gemm::{GemmKernel, Mat, MatMut, Mnk, gemm_acc};
use crate::dilated::op::{contiguous, f32s, tensor};

/// Backends that run the fixed-order head operations.
#[backend_extension(Flex, Autodiff)]
pub trait FixedOrderBackend: Backend {
    /// Mean over the last axis, `[batch, channels, time]` -> `[batch, channels]`, each mean
    /// summed from the first sample to the last, then divided by the length.
    fn fixed_time_mean(x: FloatTensor<Self>) -> FloatTensor<Self>;

    /// `x · weight + bias`: `x` `[n, inputs]`, `weight` `[inputs, outputs]` (burn's
    /// `Linear` layout), `bias` `[outputs]` -> `[n, outputs]`; each output starts at its
    /// bias and adds the products in input order.
    fn fixed_linear(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
    ) -> FloatTensor<Self>;
}

/// [`FixedOrderBackend::fixed_time_mean`] on burn tensors (f32, Flex device).
///
/// ```
/// use burn::prelude::*;
/// let x = Tensor::<3>::from_data(TensorData::new(vec![1f32, 2., 3., 5.], [1, 2, 2]), &Device::flex());
/// let m = magnet_model::fixed_order::time_mean(x).into_data().try_to_vec::<f32>().unwrap();
/// assert_eq!(m, vec![1.5, 4.0]);
/// ```
pub fn time_mean(x: Tensor<3>) -> Tensor<2> {
    Tensor::from_dispatch(<Dispatch as FixedOrderBackend>::fixed_time_mean(
        x.into_dispatch(),
    ))
}

/// A burn `Linear` layer (with its bias) applied with [`FixedOrderBackend::fixed_linear`].
///
/// ```
/// use burn::nn::LinearConfig;
/// use burn::prelude::*;
/// let dev = Device::flex();
/// let layer = LinearConfig::new(3, 2).init(&dev);
/// let x = Tensor::<2>::ones([4, 3], &dev);
/// let (a, b) = (magnet_model::fixed_order::linear(&layer, x.clone()), layer.forward(x));
/// assert!(a.all_close(b, None, Some(1e-6)));
/// ```
///
/// # Panics
/// If the layer has no bias (MagNet's always do).
pub fn linear(layer: &Linear, x: Tensor<2>) -> Tensor<2> {
    let bias = layer
        .bias
        .as_ref()
        .expect("fixed_order::linear: MagNet's dense layers have a bias")
        .val();
    Tensor::from_dispatch(<Dispatch as FixedOrderBackend>::fixed_linear(
        x.into_dispatch(),
        layer.weight.val().into_dispatch(),
        bias.into_dispatch(),
    ))
}

fn dims<const D: usize>(t: &FlexTensor) -> [usize; D] {
    t.shape().dims()
}

/// Means over the last axis of `rows` rows of `len` samples, each summed in order.
fn mean_rows(x: &[f32], len: usize) -> Vec<f32> {
    x.chunks_exact(len)
        .map(|row| row.iter().fold(0.0f32, |acc, &v| acc + v) / len as f32)
        .collect()
}

/// `y[n × o] = bias + x[n × i] · w[i × o]`, in input order.
fn linear_forward(x: &[f32], w: &[f32], bias: &[f32], [n, i, o]: [usize; 3]) -> Vec<f32> {
    let mut y: Vec<f32> = (0..n).flat_map(|_| bias.iter().copied()).collect();
    gemm_acc(
        GemmKernel::Portable,
        Mnk::new(n, o, i),
        MatMut::new(&mut y, o, 1),
        Mat::new(x, i, 1),
        Mat::new(w, o, 1),
    );
    y
}

/// Gradients of [`linear_forward`] for the output gradient `dy [n × o]`: input `[n × i]`
/// (when wanted), weight `[i × o]`, bias `[o]`, each sum in a fixed order.
fn linear_backward(
    x: &[f32],
    w: &[f32],
    dy: &[f32],
    [n, i, o]: [usize; 3],
    want_dx: bool,
) -> (Option<Vec<f32>>, Vec<f32>, Vec<f32>) {
    let dx = want_dx.then(|| {
        let mut dx = vec![0.0f32; n * i];
        // dx = dy · wᵀ: wᵀ[p = out, j = in] = w[j·o + p]
        gemm_acc(
            GemmKernel::Portable,
            Mnk::new(n, i, o),
            MatMut::new(&mut dx, i, 1),
            Mat::new(dy, o, 1),
            Mat::new(w, 1, o),
        );
        dx
    });
    let mut dw = vec![0.0f32; i * o];
    // dw = xᵀ · dy: xᵀ[row = in, p = window] = x[p·i + row]
    gemm_acc(
        GemmKernel::Portable,
        Mnk::new(i, o, n),
        MatMut::new(&mut dw, o, 1),
        Mat::new(x, 1, i),
        Mat::new(dy, o, 1),
    );
    let mut db = vec![0.0f32; o];
    for row in dy.chunks_exact(o) {
        for (d, &g) in db.iter_mut().zip(row) {
            *d += g;
        }
    }
    (dx, dw, db)
}

fn flex_time_mean(x: &FlexTensor) -> FlexTensor {
    let [b, c, t] = dims::<3>(x);
    tensor(mean_rows(f32s(&contiguous(x)), t.max(1)), &[b, c])
}

fn flex_linear(x: &FlexTensor, w: &FlexTensor, bias: &FlexTensor) -> FlexTensor {
    let ([n, i], [_, o]) = (dims::<2>(x), dims::<2>(w));
    let (x, w, bias) = (contiguous(x), contiguous(w), contiguous(bias));
    let y = linear_forward(f32s(&x), f32s(&w), f32s(&bias), [n, i, o]);
    tensor(y, &[n, o])
}

impl FixedOrderBackend for Flex {
    fn fixed_time_mean(x: FloatTensor<Self>) -> FloatTensor<Self> {
        flex_time_mean(&x)
    }

    fn fixed_linear(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        flex_linear(&x, &weight, &bias)
    }
}

/// Backward of the time mean: every sample gets its mean's gradient / length.
#[derive(Debug)]
struct TimeMeanBackward;

impl Backward<Flex, 1> for TimeMeanBackward {
    type State = [usize; 3];

    fn backward(self, ops: Ops<[usize; 3], 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node_x] = ops.parents;
        let dy = contiguous(&grads.consume::<Flex>(&ops.node));
        let [b, c, t] = ops.state;
        if let Some(node) = node_x {
            let scale = 1.0 / t.max(1) as f32;
            let dx: Vec<f32> = f32s(&dy)
                .iter()
                .flat_map(|&g| std::iter::repeat_n(g * scale, t))
                .collect();
            grads.register::<Flex>(node.id, tensor(dx, &[b, c, t]));
        }
    }
}

/// Backward of the fixed-order linear layer.
#[derive(Debug)]
struct LinearBackward;

impl Backward<Flex, 3> for LinearBackward {
    type State = (FlexTensor, FlexTensor);

    fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node_x, node_w, node_b] = ops.parents;
        let dy = contiguous(&grads.consume::<Flex>(&ops.node));
        let (x, w) = ops.state;
        let ([n, i], [_, o]) = (dims::<2>(&x), dims::<2>(&w));
        let (dx, dw, db) =
            linear_backward(f32s(&x), f32s(&w), f32s(&dy), [n, i, o], node_x.is_some());
        if let (Some(node), Some(dx)) = (node_x, dx) {
            grads.register::<Flex>(node.id, tensor(dx, &[n, i]));
        }
        if let Some(node) = node_w {
            grads.register::<Flex>(node.id, tensor(dw, &[i, o]));
        }
        if let Some(node) = node_b {
            grads.register::<Flex>(node.id, tensor(db, &[o]));
        }
    }
}

impl<C: CheckpointStrategy> FixedOrderBackend for Autodiff<Flex, C> {
    fn fixed_time_mean(x: FloatTensor<Self>) -> FloatTensor<Self> {
        let prep = TimeMeanBackward
            .prepare::<C>([x.node()])
            .compute_bound()
            .stateful();
        let y = flex_time_mean(x.primitive());
        match prep {
            OpsKind::Tracked(prep) => prep.finish(dims::<3>(x.primitive()), y),
            OpsKind::UnTracked(prep) => prep.finish(y),
        }
    }

    fn fixed_linear(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        let prep = LinearBackward
            .prepare::<C>([x.node(), weight.node(), bias.node()])
            .compute_bound()
            .stateful();
        let (xp, wp) = (contiguous(x.primitive()), contiguous(weight.primitive()));
        let y = flex_linear(&xp, &wp, bias.primitive());
        match prep {
            OpsKind::Tracked(prep) => prep.finish((xp, wp), y),
            OpsKind::UnTracked(prep) => prep.finish(y),
        }
    }
}

#[cfg(test)]
mod tests {
    use burn::nn::LinearConfig;
    use burn::prelude::*;
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64Mcg;

    fn random(shape: [usize; 3], seed: u64, dev: &Device) -> Tensor<3> {
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        let v: Vec<f32> = (0..shape.iter().product::<usize>())
            .map(|_| rng.random_range(-1.0f32..1.0))
            .collect();
        Tensor::from_data(TensorData::new(v, shape), dev)
    }

    /// The fixed-order head equals burn's mean + Linear, values and all gradients, within
    /// float rounding.
    #[test]
    fn the_fixed_order_head_matches_burns_with_gradients() {
        let dev = Device::flex().autodiff();
        let layer = LinearConfig::new(6, 4).init(&dev);
        let x = random([5, 6, 9], 3, &dev).require_grad();
        let head = |fixed: bool| {
            let (m, y) = if fixed {
                let m = super::time_mean(x.clone());
                (m.clone(), super::linear(&layer, m))
            } else {
                let m = x.clone().mean_dim(2).reshape([5, 6]);
                (m.clone(), layer.forward(m))
            };
            let g = (y.clone() * y.clone()).sum().backward();
            let v2 = |t: Tensor<2>| t.into_data().try_to_vec::<f32>().unwrap();
            let gx = x.grad(&g).expect("input grad");
            let gw = layer.weight.grad(&g).expect("weight grad");
            let gb = layer.bias.as_ref().unwrap().grad(&g).expect("bias grad");
            (
                v2(m),
                v2(y),
                gx.into_data().try_to_vec::<f32>().unwrap(),
                v2(gw),
                gb.into_data().try_to_vec::<f32>().unwrap(),
            )
        };
        let (a, b) = (head(true), head(false));
        let close = |p: &[f32], q: &[f32], what: &str| {
            assert_eq!(p.len(), q.len(), "{what}");
            for (u, v) in p.iter().zip(q) {
                assert!(
                    (u - v).abs() <= 1e-5 * (1.0 + v.abs()),
                    "{what}: {u} vs {v}"
                );
            }
        };
        close(&a.0, &b.0, "mean");
        close(&a.1, &b.1, "output");
        close(&a.2, &b.2, "input gradient");
        close(&a.3, &b.3, "weight gradient");
        close(&a.4, &b.4, "bias gradient");
    }
}
