//! The training fixture shared by the determinism tests.
use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use magnet_model::artifact::weights_bytes;
use magnet_model::{Arch, Network, Numerics};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// The weights file of MagNetS (seeded init 5, dilated convolution) after three Adam steps
/// (batch 16, W = 200, inputs and targets from seed 9), summing in the order of `numerics`.
pub fn three_adam_steps(numerics: Numerics) -> Vec<u8> {
    let device = Device::flex().autodiff();
    let Network::MagNet(net) = Arch::S.network(2, None).unwrap().init_seeded(&device, 5) else {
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
