//! The reproducible numerics mode, forced: its trained weights do not move when the vector
//! width of its kernels changes (the portable kernel's AVX2 build against its baseline SSE2
//! build) nor when the `gemm` crate's kernels are swapped out, while the default mode's do
//! follow the summation order of its kernel (the cause of the cross-machine difference,
//! docs/results.md §4a).
//!
//! The switches are process-wide, so the cases run in one test of their own binary.
#![allow(clippy::unwrap_used)] // fixtures built here may panic; the code under test may not
use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use magnet_model::artifact::weights_bytes;
use magnet_model::dilated::gemm::{GemmKernel, set_gemm_kernel, set_portable_avx2};
use magnet_model::{Arch, Network, Numerics};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// The weights file of MagNetS after three Adam steps (batch 16, W = 200) summing in the
/// order of `numerics`.
fn trained(numerics: Numerics) -> Vec<u8> {
    let device = Device::flex().autodiff();
    let net = Arch::S.network(2, None).unwrap().init_seeded(&device, 5);
    let Network::MagNet(net) = net else {
        unreachable!("arch s is a MagNet")
    };
    let mut net = Some(Network::MagNet(net.with_numerics(numerics)));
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
    weights_bytes(&net.unwrap()).unwrap()
}

#[test]
fn reproducible_weights_do_not_follow_the_kernels_vector_width_and_fast_ones_do() {
    let reference = trained(Numerics::Reproducible);
    assert_eq!(
        reference,
        trained(Numerics::Reproducible),
        "two runs differ"
    );

    set_portable_avx2(false); // 4-lane SSE2 vectors instead of 8-lane AVX2 ones
    assert!(
        reference == trained(Numerics::Reproducible),
        "reproducible weights changed with the portable kernel's vector width"
    );
    set_portable_avx2(true);

    set_gemm_kernel(GemmKernel::Portable); // the gemm crate's micro-kernels out of the picture
    assert!(
        reference == trained(Numerics::Reproducible),
        "reproducible weights depend on the gemm crate's kernels"
    );
    let fast_portable = trained(Numerics::Fast);
    set_gemm_kernel(GemmKernel::Simd);
    let fast_simd = trained(Numerics::Fast);
    assert!(
        fast_simd != fast_portable,
        "the fast mode's weights should follow its convolution kernel's summation order"
    );
    assert!(
        fast_simd != reference,
        "the two modes sum in different orders"
    );
}
