//! The exact-taps convolution as a burn operation: a backend extension on Flex (the
//! forward of [`super::forward`]) and on `Autodiff<Flex, _>`, whose backward is
//! [`super::backward`] (input, weight and bias gradients with the ReLU mask fused).
//!
//! The autodiff state keeps the input, the weight and the output primitives (Flex
//! tensors are reference counted: no copy); the output is what the ReLU mask needs, and it
//! is also the next layer's input, so it costs no extra memory.

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Backend, Dispatch, Flex, TensorMetadata, backend_extension};
use burn::prelude::*;
use burn::tensor::DType;

use super::gemm::GemmKernel;
use super::{ConvDims, backward, forward};

/// Backends that run the exact-taps convolution.
#[backend_extension(Flex, Autodiff)]
pub trait DilatedConvBackend: Backend {
    /// `relu?(conv(x, weight) + bias)`: `x` `[batch, cin, W]`, `weight` `[cout, cin, k]`,
    /// `bias` `[cout]` -> `[batch, cout, W]`, PyTorch 'same' padding, dilation `dilation`;
    /// the matrix products (forward and backward) on `kernel`.
    fn dilated_conv1d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        dilation: usize,
        relu: bool,
        kernel: GemmKernel,
    ) -> FloatTensor<Self>;
}

/// `relu?(conv(x, weight) + bias)` on burn tensors (f32, Flex device, with or without
/// autodiff); see [`DilatedConvBackend::dilated_conv1d`].
pub fn dilated_conv1d(
    x: Tensor<3>,
    weight: Tensor<3>,
    bias: Tensor<1>,
    dilation: usize,
    relu: bool,
    kernel: GemmKernel,
) -> Tensor<3> {
    Tensor::from_dispatch(<Dispatch as DilatedConvBackend>::dilated_conv1d(
        x.into_dispatch(),
        weight.into_dispatch(),
        bias.into_dispatch(),
        dilation,
        relu,
        kernel,
    ))
}

/// Whether [`dilated_conv1d`] can run on tensors of this dtype.
pub fn supports(dtype: DType) -> bool {
    dtype == DType::F32
}

fn dims_of(x: &FlexTensor, weight: &FlexTensor, dilation: usize) -> ConvDims {
    ConvDims::of_shapes(x.shape().dims(), weight.shape().dims(), dilation)
}

/// Contiguous f32 view of a Flex tensor (copies only a strided view).
fn contiguous(t: &FlexTensor) -> FlexTensor {
    if t.as_slice::<f32>().is_some() {
        t.clone()
    } else {
        t.to_contiguous()
    }
}

fn f32s(t: &FlexTensor) -> &[f32] {
    t.as_slice::<f32>()
        .expect("dilated_conv1d: SameConv1d routes only f32 tensors here (made contiguous)")
}

fn tensor(v: Vec<f32>, shape: &[usize]) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(v, shape.to_vec()))
}

fn flex_forward(
    x: &FlexTensor,
    weight: &FlexTensor,
    bias: &FlexTensor,
    dilation: usize,
    relu: bool,
    kernel: GemmKernel,
) -> FlexTensor {
    let dims = dims_of(x, weight, dilation);
    let (x, weight, bias) = (contiguous(x), contiguous(weight), contiguous(bias));
    let mut y = vec![0.0f32; dims.batch * dims.cout * dims.width];
    forward(
        kernel,
        dims,
        f32s(&x),
        f32s(&weight),
        f32s(&bias),
        relu,
        &mut y,
    );
    tensor(y, &[dims.batch, dims.cout, dims.width])
}

impl DilatedConvBackend for Flex {
    fn dilated_conv1d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        dilation: usize,
        relu: bool,
        kernel: GemmKernel,
    ) -> FloatTensor<Self> {
        flex_forward(&x, &weight, &bias, dilation, relu, kernel)
    }
}

/// Backward step of [`DilatedConvBackend::dilated_conv1d`] on `Autodiff<Flex, _>`.
#[derive(Debug)]
struct DilatedConvBackward;

/// What the backward needs: input, weight, output (for the ReLU mask), dilation, ReLU,
/// the kernel of the products.
#[derive(Clone, Debug)]
struct State {
    x: FlexTensor,
    weight: FlexTensor,
    y: FlexTensor,
    dilation: usize,
    relu: bool,
    kernel: GemmKernel,
}

impl Backward<Flex, 3> for DilatedConvBackward {
    type State = State;

    fn backward(self, ops: Ops<State, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node_x, node_weight, node_bias] = ops.parents;
        let dy = contiguous(&grads.consume::<Flex>(&ops.node));
        let s = ops.state;
        let dims = dims_of(&s.x, &s.weight, s.dilation);
        let g = backward(
            s.kernel,
            dims,
            f32s(&s.x),
            f32s(&s.weight),
            f32s(&s.y),
            f32s(&dy),
            s.relu,
            node_x.is_some(),
        );
        if let (Some(node), Some(dx)) = (node_x, g.x) {
            grads.register::<Flex>(node.id, tensor(dx, &[dims.batch, dims.cin, dims.width]));
        }
        if let Some(node) = node_weight {
            let shape = [dims.cout, dims.cin, dims.kernel];
            grads.register::<Flex>(node.id, tensor(g.weight, &shape));
        }
        if let Some(node) = node_bias {
            grads.register::<Flex>(node.id, tensor(g.bias, &[dims.cout]));
        }
    }
}

impl<C: CheckpointStrategy> DilatedConvBackend for Autodiff<Flex, C> {
    fn dilated_conv1d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        dilation: usize,
        relu: bool,
        kernel: GemmKernel,
    ) -> FloatTensor<Self> {
        let prep = DilatedConvBackward
            .prepare::<C>([x.node(), weight.node(), bias.node()])
            .compute_bound()
            .stateful();
        let xp = contiguous(x.primitive());
        let wp = contiguous(weight.primitive());
        let y = flex_forward(&xp, &wp, bias.primitive(), dilation, relu, kernel);
        match prep {
            OpsKind::Tracked(prep) => {
                let state = State {
                    x: xp,
                    weight: wp,
                    y: y.clone(),
                    dilation,
                    relu,
                    kernel,
                };
                prep.finish(state, y)
            }
            OpsKind::UnTracked(prep) => prep.finish(y),
        }
    }
}

#[cfg(test)]
mod tests {
    use burn::optim::{AdamConfig, GradientsParams};
    use burn::prelude::*;
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64Mcg;

    use crate::conv::ConvImpl;
    use crate::network::{Arch, Network};
    use crate::testutil::params_of;

    /// Parameters of MagNetS after three Adam steps (batch 16, W = 200) on `threads` threads.
    fn trained(threads: usize) -> Vec<f32> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let device = Device::flex().autodiff();
            let mut net = Some(
                Arch::S
                    .network(2, None)
                    .unwrap()
                    .init_seeded(&device, 5)
                    .with_conv_impl(ConvImpl::Dilated),
            );
            let mut rng = Pcg64Mcg::seed_from_u64(9);
            let mut data =
                |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect() };
            let x = Tensor::<3>::from_data(TensorData::new(data(16 * 400), [16, 2, 200]), &device);
            let y = Tensor::<2>::from_data(TensorData::new(data(32), [16, 2]), &device);
            let mut optim = AdamConfig::new().init();
            for _ in 0..3 {
                let m: Network = net.take().unwrap();
                let loss = (m.forward(x.clone()) - y.clone()).abs().mean();
                let grads = GradientsParams::from_grads(loss.backward(), &m);
                net = Some(optim.step(1e-3, m, grads));
            }
            params_of(&net.unwrap())
        })
    }

    #[test]
    fn training_with_the_dilated_kernel_is_bitwise_the_same_on_one_and_two_threads() {
        let one = trained(1);
        assert!(one == trained(2), "weights differ between 1 and 2 threads");
        assert!(one == trained(1), "weights differ between two runs");
    }
}
