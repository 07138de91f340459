//! MagNetS / MagNetXL: inference latency at batch 1, throughput at batch 256 and one training
//! step at batch 64 (forward, L1 loss, backward, Adam), for the exact-taps kernel,
//! burn's Conv1d and the padding-aware convolution. Run: `cargo bench --bench inference` (RAYON_NUM_THREADS=2).
use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use magnet_model::conv::ConvImpl;
use magnet_model::{Arch, Network};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

fn input<const D: usize>(shape: [usize; D], device: &Device) -> Tensor<D> {
    let mut rng = Pcg64Mcg::seed_from_u64(7);
    let n: usize = shape.iter().product();
    let v: Vec<f32> = (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect();
    Tensor::from_data(TensorData::new(v, shape), device)
}

fn network(arch: Arch, imp: ConvImpl, device: &Device) -> Network {
    arch.network(2, None)
        .expect("preset is valid")
        .init_seeded(device, 0)
        .with_conv_impl(imp)
}

fn benches(c: &mut Criterion) {
    let imps = [
        ("dilated", ConvImpl::Dilated),
        ("sparse", ConvImpl::Sparse),
        ("burn", ConvImpl::Burn),
    ];
    for arch in [Arch::S, Arch::Xl] {
        let mut g = c.benchmark_group(format!("magnet_{}", arch.name()));
        g.sample_size(10)
            .measurement_time(std::time::Duration::from_secs(4));
        for (name, imp) in imps {
            let device = Device::flex();
            let net = network(arch, imp, &device);
            let x1 = input([1, 2, 200], &device);
            g.throughput(Throughput::Elements(1));
            g.bench_function(BenchmarkId::new("infer_b1", name), |b| {
                b.iter(|| net.forward(x1.clone()).into_data())
            });
            let x256 = input([256, 2, 200], &device);
            g.throughput(Throughput::Elements(256));
            g.bench_function(BenchmarkId::new("infer_b256", name), |b| {
                b.iter(|| net.forward(x256.clone()).into_data())
            });

            let ad = Device::flex().autodiff();
            let mut model = Some(network(arch, imp, &ad));
            let mut optim = AdamConfig::new().init();
            let x64 = input([64, 2, 200], &ad);
            let y64 = input([64, 2], &ad);
            g.throughput(Throughput::Elements(64));
            g.bench_function(BenchmarkId::new("train_b64", name), |b| {
                b.iter(|| {
                    let m = model.take().expect("model is put back after every step");
                    // L1 (MAE) on (x, y), as the PyTorch peer.
                    let loss = (m.forward(x64.clone()) - y64.clone()).abs().mean();
                    let grads = GradientsParams::from_grads(loss.backward(), &m);
                    model = Some(optim.step(1e-3, m, grads));
                })
            });
        }
        g.finish();
    }
}

criterion_group!(inference, benches);
criterion_main!(inference);
