//! Throughput / latency benchmark of the MagNet network, with the same measurement
//! definitions as the PyTorch peer bench (`shared/tools/peer-bench`): each figure is
//! the median of per-call wall times over `seconds`, after `warmup` seconds (and at
//! least 3 calls).
//!
//! - `infer_b1_ms`: median ms of one forward call, batch 1, no-autodiff model (`valid()`);
//!   with the dilated kernel, the call is [`crate::dilated::plan::MagNetPlan::forward`], the
//!   allocation-free one-window path the streaming locator uses (the same network and
//!   kernels); `infer_b1_tensor_ms` is always the burn-tensor forward.
//! - `infer_b256_samples_per_s`: 256 / median seconds of one forward call, batch 256.
//! - `train_b64_samples_per_s`: 64 / median seconds of one step = forward, L1 loss on
//!   (x, y), backward, Adam step (lr 1e-3), batch 64.
//!
//! Beside them: the useful work (`useful_mflop_per_window`: multiply-adds that read real
//! samples, as `magnet_torch.py --flops` counts them, × 2) turned into GFLOP/s for each
//! figure (training counted as 3 × the forward, the usual estimate), and this CPU's
//! measured FP32 FMA peak on the same threads (`fma_peak_gflops`), so the distance to the
//! limit is visible.
//!
//! The network is [`crate::magnet::MagNet`] (7 × SameConv1d + ReLU, mean over time,
//! Dense 64 + ReLU, Dense 2) with the layer table of a [`MagNetArch`].

use std::time::Instant;

use burn::optim::GradientsParams;
use burn::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use serde::Serialize;

use crate::conv::{ConvImpl, SameConv1d};
use crate::magnet::{MagNet, MagNetConfig, layer_table};
use crate::numerics::Numerics;

/// Layer shapes of a MagNet variant.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct MagNetArch {
    /// Short name ("s", "xl" or "custom").
    pub name: String,
    /// Filters per conv layer.
    pub filters: Vec<usize>,
    /// Kernel size per conv layer.
    pub kernels: Vec<usize>,
    /// Dilation per conv layer.
    pub dilations: Vec<usize>,
}

impl MagNetArch {
    /// The network for `channels` inputs, computing its convolutions with `imp`.
    pub fn init(&self, channels: usize, imp: ConvImpl, device: &Device) -> MagNet {
        let layers = layer_table(&self.filters, &self.kernels, &self.dilations);
        MagNetConfig::new(channels, layers)
            .with_imp(imp)
            .init(device)
    }

    /// The paper's presets: "s" (MagNetS) and "xl" (MagNetXL).
    pub fn preset(name: &str) -> Option<Self> {
        let filters = match name {
            "s" => vec![32, 32, 64, 64, 64, 64, 128],
            "xl" => vec![32, 32, 64, 64, 96, 128, 256],
            _ => return None,
        };
        Some(Self {
            name: name.to_string(),
            filters,
            kernels: vec![5, 7, 9, 11, 13, 16, 20],
            dilations: vec![1, 2, 4, 8, 16, 32, 64],
        })
    }
}

/// One benchmark result; serializes with the peer bench's JSON keys.
#[derive(Clone, Debug, Serialize)]
pub struct BenchReport {
    /// Implementation name, "burn-flex".
    #[serde(rename = "impl")]
    pub implementation: String,
    /// Conv implementation used.
    pub conv: ConvImpl,
    /// Order of the sums (`fast` or `reproducible`).
    pub numerics: Numerics,
    /// Model name ("s", "xl", ...).
    pub model: String,
    /// Input channels.
    pub channels: usize,
    /// Window length (samples).
    pub window: usize,
    /// Threads (RAYON_NUM_THREADS, else the available parallelism).
    pub threads: usize,
    /// Trainable parameters.
    pub params: usize,
    /// Median latency of one batch-1 forward call, ms (the one-window plan under the
    /// dilated kernel, see the module doc).
    pub infer_b1_ms: f64,
    /// Median latency of one batch-1 forward call through burn tensors, ms.
    pub infer_b1_tensor_ms: f64,
    /// Windows per second of batch-256 forward calls.
    pub infer_b256_samples_per_s: f64,
    /// Windows per second of batch-64 training steps.
    pub train_b64_samples_per_s: f64,
    /// Useful forward MFLOP per window (2 × multiply-adds reading real samples, dense
    /// layers included; bias, ReLU and mean not counted).
    pub useful_mflop_per_window: f64,
    /// Useful GFLOP/s of the batch-1 figure.
    pub infer_b1_useful_gflops: f64,
    /// Useful GFLOP/s of the batch-256 figure.
    pub infer_b256_useful_gflops: f64,
    /// Useful GFLOP/s of the training figure (3 × forward per window).
    pub train_b64_useful_gflops: f64,
    /// Measured FP32 FMA peak of this CPU on `threads` threads (GFLOP/s).
    pub fma_peak_gflops: f64,
    /// SIMD level the matrix kernels use ("avx512f tile" or "avx2+fma tile" for our own
    /// kernel of the dilated convolution at its width on this CPU, else the `gemm` crate's
    /// "avx512f", "avx2+fma", ...; "portable" when forced).
    pub simd: String,
}

/// Useful multiply-adds per window of a MagNet (see [`BenchReport::useful_mflop_per_window`]).
pub fn useful_macs_per_window(arch: &MagNetArch, channels: usize, window: usize) -> u64 {
    let mut cin = channels;
    let mut macs = 0u64;
    for ((&f, &k), &d) in arch.filters.iter().zip(&arch.kernels).zip(&arch.dilations) {
        let dims = crate::dilated::ConvDims::of_shapes([1, cin, window], [f, cin, k], d);
        macs += dims.useful_macs();
        cin = f;
    }
    let hidden = 64;
    macs + (cin * hidden + hidden * 2) as u64
}

/// Median of per-call wall times (seconds) of `f`, over `seconds` after `warmup`
/// seconds (at least 3 warm-up calls and 3 timed calls).
pub fn median_call_seconds(seconds: f64, warmup: f64, mut f: impl FnMut()) -> f64 {
    let start = Instant::now();
    let mut n = 0;
    while n < 3 || start.elapsed().as_secs_f64() < warmup {
        f();
        n += 1;
    }
    let start = Instant::now();
    let mut times = Vec::new();
    while times.len() < 3 || start.elapsed().as_secs_f64() < seconds {
        let t = Instant::now();
        f();
        times.push(t.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    times[times.len() / 2]
}

fn random_tensor<const D: usize>(
    shape: [usize; D],
    rng: &mut Pcg64Mcg,
    device: &Device,
) -> Tensor<D> {
    let n: usize = shape.iter().product();
    let v: Vec<f32> = (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect();
    Tensor::from_data(TensorData::new(v, shape), device)
}

fn threads() -> usize {
    std::env::var("RAYON_NUM_THREADS")
        .ok()
        .and_then(|s| s.parse().ok())
        .filter(|&n| n > 0)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// Benchmarks MagNet `arch` (see the module doc for the definitions).
pub fn bench_magnet(
    arch: &MagNetArch,
    channels: usize,
    window: usize,
    imp: ConvImpl,
    numerics: Numerics,
    seconds: f64,
    warmup: f64,
) -> BenchReport {
    let device = Device::flex().autodiff();
    device.seed(0);
    let mut rng = Pcg64Mcg::seed_from_u64(0);
    let mut model = arch.init(channels, imp, &device).with_numerics(numerics);
    let params = model.num_params();

    let infer = model.valid();
    let x1 = random_tensor([1, channels, window], &mut rng, &device).inner();
    let b1_tensor = median_call_seconds(seconds, warmup, || {
        let _ = infer.forward(x1.clone()).into_data();
    });
    let b1 = match crate::dilated::plan::MagNetPlan::new(&infer, window) {
        Ok(mut plan) if imp == ConvImpl::Dilated && numerics == Numerics::Fast => {
            let x: Vec<f32> = x1
                .clone()
                .into_data()
                .try_into_vec::<f32>()
                .unwrap_or_default();
            median_call_seconds(seconds, warmup, || {
                std::hint::black_box(plan.forward(&x));
            })
        }
        _ => b1_tensor,
    };
    let x256 = random_tensor([256, channels, window], &mut rng, &device).inner();
    let b256 = median_call_seconds(seconds, warmup, || {
        let _ = infer.forward(x256.clone()).into_data();
    });

    let x64 = random_tensor([64, channels, window], &mut rng, &device);
    let y64 = random_tensor([64, 2], &mut rng, &device);
    let mut optim = crate::adam::FusedAdam::new(None).init();
    let mut slot = Some(model);
    let step = median_call_seconds(seconds, warmup, || {
        if let Some(m) = slot.take() {
            let pred = m.forward(x64.clone());
            let loss = (pred - y64.clone()).abs().mean();
            let grads = GradientsParams::from_grads(loss.backward(), &m);
            slot = Some(optim.step(1e-3, m, grads));
        }
    });
    if let Some(m) = slot {
        model = m;
    }
    let _ = model;

    let mflop = 2.0 * useful_macs_per_window(arch, channels, window) as f64 * 1e-6;
    let infer_b256 = 256.0 / b256;
    let train = 64.0 / step;
    let simd = match crate::dilated::gemm::gemm_kernel() {
        _ if numerics == Numerics::Reproducible => "portable",
        crate::dilated::gemm::GemmKernel::Portable if imp == ConvImpl::Dilated => "portable",
        _ if imp == ConvImpl::Dilated && crate::dilated::tile::active() => {
            match crate::dilated::tile::isa() {
                Some("avx512f") => "avx512f tile",
                _ => "avx2+fma tile",
            }
        }
        _ => crate::dilated::gemm::simd_level(),
    };
    BenchReport {
        implementation: "burn-flex".to_string(),
        useful_mflop_per_window: mflop,
        infer_b1_useful_gflops: mflop / b1 * 1e-3,
        infer_b256_useful_gflops: mflop * infer_b256 * 1e-3,
        train_b64_useful_gflops: 3.0 * mflop * train * 1e-3,
        fma_peak_gflops: crate::dilated::gemm::fma_peak_gflops(threads(), 0.5),
        simd: simd.to_string(),
        conv: imp,
        numerics,
        model: arch.name.clone(),
        channels,
        window,
        threads: threads(),
        params,
        infer_b1_ms: b1 * 1e3,
        infer_b1_tensor_ms: b1_tensor * 1e3,
        infer_b256_samples_per_s: infer_b256,
        train_b64_samples_per_s: train,
    }
}

/// CPU time (seconds) used so far by all threads of this process (Linux
/// `/proc/self/task/*/schedstat`; 0 elsewhere). Less sensitive to other load than wall time.
pub fn process_cpu_seconds() -> f64 {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return 0.0;
    };
    let mut ns = 0u64;
    for t in tasks.flatten() {
        if let Ok(s) = std::fs::read_to_string(t.path().join("schedstat")) {
            ns += s
                .split_whitespace()
                .next()
                .and_then(|v| v.parse::<u64>().ok())
                .unwrap_or(0);
        }
    }
    ns as f64 * 1e-9
}

/// Mean process CPU seconds per call of `f` over about `seconds` of wall time (after
/// 2 warm-up calls).
#[doc(hidden)]
pub fn mean_call_cpu_seconds(seconds: f64, mut f: impl FnMut()) -> f64 {
    f();
    f();
    let start = Instant::now();
    let c0 = process_cpu_seconds();
    let mut n = 0;
    while n < 3 || start.elapsed().as_secs_f64() < seconds {
        f();
        n += 1;
    }
    (process_cpu_seconds() - c0) / n as f64
}

/// Per-layer CPU time (seconds per call): (forward without autodiff, forward + backward
/// with autodiff) of one conv layer at `batch`, for `f(conv, x)`.
#[doc(hidden)]
pub fn bench_layer(
    conv: &SameConv1d,
    batch: usize,
    window: usize,
    seconds: f64,
    f: impl Fn(&SameConv1d, Tensor<3>) -> Tensor<3>,
) -> (f64, f64) {
    let device = Device::flex().autodiff();
    let mut rng = Pcg64Mcg::seed_from_u64(1);
    let [_, cin, _] = conv.weight.dims();
    let x = random_tensor([batch, cin, window], &mut rng, &device);
    let valid = conv.valid();
    let xi = x.clone().inner();
    let fwd = mean_call_cpu_seconds(seconds, || {
        let _ = f(&valid, xi.clone()).into_data();
    });
    let x = x.require_grad();
    let train = mean_call_cpu_seconds(seconds, || {
        let y = f(conv, x.clone());
        let g = y.sum().backward();
        let _ = conv.weight.grad(&g);
    });
    (fwd, train)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The environment variable `name` parsed as a `T`, or `default` when unset or invalid.
    fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
        std::env::var(name)
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(default)
    }

    #[test]
    fn bench_network_has_pytorch_parameter_counts() {
        let device = Device::flex();
        let s = MagNetArch::preset("s").expect("preset");
        let xl = MagNetArch::preset("xl").expect("preset");
        assert_eq!(s.init(2, ConvImpl::Burn, &device).num_params(), 362_434);
        assert_eq!(
            xl.init(2, ConvImpl::Sparse, &device).num_params(),
            1_020_066
        );
    }

    #[test]
    fn useful_work_matches_the_peer_bench_flop_counts() {
        // `magnet_torch.py --flops` (peer-bench README): useful MAC per window, C = 2.
        let s = MagNetArch::preset("s").expect("preset");
        let xl = MagNetArch::preset("xl").expect("preset");
        assert_eq!(useful_macs_per_window(&s, 2, 200), 31_152_384);
        assert_eq!(useful_macs_per_window(&xl, 2, 200), 60_668_160);
    }

    #[test]
    fn bench_gives_positive_figures() {
        let s = MagNetArch::preset("s").expect("preset");
        let r = bench_magnet(&s, 2, 50, ConvImpl::Dilated, Numerics::Fast, 0.0, 0.0);
        assert!(r.infer_b1_ms > 0.0 && r.infer_b256_samples_per_s > 0.0);
        assert!(r.train_b64_samples_per_s > 0.0);
    }

    fn layer_table(arch: &MagNetArch, channels: usize, batch: usize) {
        use crate::conv::SparseStrategy;
        let device = Device::flex().autodiff();
        let from: usize = env_or("BENCH_FROM_LAYER", 0);
        let mut cin = channels;
        for (i, ((&f, &k), &d)) in arch
            .filters
            .iter()
            .zip(&arch.kernels)
            .zip(&arch.dilations)
            .enumerate()
        {
            if i < from {
                cin = f;
                continue;
            }
            let conv = crate::conv::SameConv1dConfig::new(cin, f, k, d)
                .with_imp(ConvImpl::Burn)
                .init(&device);
            let mut line = format!("{} cin {cin:3} cout {f:3} k {k:2} d {d:2}:", arch.name);
            let burn = bench_layer(&conv, batch, 200, 1.0, |c, x| c.forward(x));
            line += &format!(" burn {:7.2} {:7.2}", burn.0 * 1e3, burn.1 * 1e3);
            let dil = conv.clone().with_imp(ConvImpl::Dilated);
            let t = bench_layer(&dil, batch, 200, 1.0, |c, x| c.forward_relu(x));
            line += &format!(" | Dilated+relu {:7.2} {:7.2}", t.0 * 1e3, t.1 * 1e3);
            let t = bench_layer(&conv, batch, 200, 1.0, |c, x| {
                burn::tensor::activation::relu(c.forward_strategy(x, SparseStrategy::TapConv))
            });
            line += &format!(" | TapConv+relu {:7.2} {:7.2}", t.0 * 1e3, t.1 * 1e3);
            for s in [SparseStrategy::TapConv, SparseStrategy::OutShift] {
                let t = bench_layer(&conv, batch, 200, 1.0, |c, x| c.forward_strategy(x, s));
                line += &format!(" | {s:?} {:7.2} {:7.2}", t.0 * 1e3, t.1 * 1e3);
            }
            println!("{line}  (CPU ms fwd, fwd+bwd)");
            cin = f;
        }
    }

    #[test]
    #[ignore = "measurement, prints a table"]
    fn print_layer_timings() {
        let batch: usize = env_or("BENCH_BATCH", 64);
        for name in ["s", "xl"] {
            layer_table(&MagNetArch::preset(name).expect("preset"), 2, batch);
        }
    }

    #[test]
    #[ignore = "measurement, prints CPU time per call"]
    fn print_network_cpu_times() {
        let device = Device::flex().autodiff();
        let mut rng = Pcg64Mcg::seed_from_u64(0);
        for name in ["s", "xl"] {
            for imp in [ConvImpl::Burn, ConvImpl::Sparse, ConvImpl::Dilated] {
                let model = MagNetArch::preset(name)
                    .expect("preset")
                    .init(2, imp, &device);
                let infer = model.valid();
                let x = random_tensor([256, 2, 200], &mut rng, &device).inner();
                let fwd = mean_call_cpu_seconds(2.0, || {
                    let _ = infer.forward(x.clone()).into_data();
                });
                let x = random_tensor([64, 2, 200], &mut rng, &device);
                let y = random_tensor([64, 2], &mut rng, &device);
                let mut optim = crate::adam::FusedAdam::new(None).init();
                let mut slot = Some(model);
                let step = mean_call_cpu_seconds(2.0, || {
                    if let Some(m) = slot.take() {
                        let loss = (m.forward(x.clone()) - y.clone()).abs().mean();
                        let grads = GradientsParams::from_grads(loss.backward(), &m);
                        slot = Some(optim.step(1e-3, m, grads));
                    }
                });
                println!(
                    "{name} {imp:?}: infer b256 {:.0} windows per CPU-s, train b64 {:.1} windows per CPU-s",
                    256.0 / fwd,
                    64.0 / step
                );
            }
        }
    }

    #[test]
    #[ignore = "measurement, prints JSON lines"]
    fn print_network_benchmarks() {
        let secs: f64 = env_or("BENCH_SECONDS", 3.0);
        for name in ["s", "xl"] {
            for imp in [ConvImpl::Burn, ConvImpl::Sparse, ConvImpl::Dilated] {
                let r = bench_magnet(
                    &MagNetArch::preset(name).expect("preset"),
                    2,
                    200,
                    imp,
                    Numerics::Fast,
                    secs,
                    1.0,
                );
                println!("{}", serde_json::to_string(&r).expect("json"));
            }
        }
    }

    #[test]
    #[ignore = "measurement of flex primitives"]
    fn print_primitive_timings() {
        use burn::tensor::ops::PadMode;
        let dev = Device::flex();
        let mut rng = Pcg64Mcg::seed_from_u64(3);
        let (b, c, w, k, co) = (64, 64, 200, 11, 64);
        let a2 = random_tensor([b * w, c * k], &mut rng, &dev);
        let w2 = random_tensor([c * k, co], &mut rng, &dev);
        let flops = 2.0 * (b * w * c * k * co) as f64;
        // Prints the time of one call of `f` (a product of `flops` operations) after `label`.
        let matmul = |label: String, f: &mut dyn FnMut()| {
            let t = mean_call_cpu_seconds(1.0, f);
            println!(
                "{label}: {:.2} ms, {:.1} GFLOP/s",
                t * 1e3,
                flops / t * 1e-9
            );
        };
        matmul(
            format!("2d matmul [{},{}]@[{},{}]", b * w, c * k, c * k, co),
            &mut || {
                let _ = a2.clone().matmul(w2.clone()).into_data();
            },
        );
        let wt = random_tensor([1, co, c * k], &mut rng, &dev);
        let cols = random_tensor([b, c * k, w], &mut rng, &dev);
        matmul(
            format!("batched [1,{co},{}]@[{b},{},{w}]", c * k, c * k),
            &mut || {
                let _ = wt.clone().matmul(cols.clone()).into_data();
            },
        );
        let x = random_tensor([b, c, w], &mut rng, &dev);
        let t = mean_call_cpu_seconds(1.0, || {
            let _ = x
                .clone()
                .slice([0..b, 0..c, 8..w])
                .pad([(0, 8)], PadMode::Constant(0.0))
                .into_data();
        });
        println!("pad {:?}: {:.3} ms", [b, c, w], t * 1e3);
        let t = mean_call_cpu_seconds(1.0, || {
            let parts: Vec<Tensor<3>> = (0..k).map(|_| x.clone()).collect();
            let _ = Tensor::cat(parts, 1).into_data();
        });
        println!("cat {k} x {:?} on dim 1: {:.3} ms", [b, c, w], t * 1e3);
        let t = mean_call_cpu_seconds(1.0, || {
            let _ = (x.clone() + x.clone()).into_data();
        });
        println!("add {:?}: {:.3} ms", [b, c, w], t * 1e3);
        let t = mean_call_cpu_seconds(1.0, || {
            let _ = x.clone().into_data();
        });
        println!("into_data {:?}: {:.3} ms", [b, c, w], t * 1e3);
    }
}
