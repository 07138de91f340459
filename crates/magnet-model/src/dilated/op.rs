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
pub(crate) fn contiguous(t: &FlexTensor) -> FlexTensor {
    if t.as_slice::<f32>().is_some() {
        t.clone()
    } else {
        t.to_contiguous()
    }
}

/// The values of a tensor made [`contiguous`].
pub(crate) fn f32s(t: &FlexTensor) -> &[f32] {
    t.as_slice::<f32>()
        .expect("the crate's Flex operations take f32 tensors only (made contiguous)")
}

/// A Flex tensor of `shape` holding `v`.
pub(crate) fn tensor(v: Vec<f32>, shape: &[usize]) -> FlexTensor {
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
