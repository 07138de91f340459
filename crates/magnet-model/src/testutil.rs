//! Shared fixtures of the unit tests.
use burn::module::{Module, ModuleVisitor, Param};
use burn::prelude::*;
use magcore::features::FeatureMatrix;
use magcore::window::{SequenceSet, WindowConfig};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

use crate::artifact::{ArtifactConfig, save, weights_bytes};
use crate::localizer::Localizer;
use crate::magnet::ConvLayer;
use crate::network::{Arch, Network};
use crate::train::{Schedule, TrainConfig, ValRotation};
use magcore::features::FeatureSet;
use magcore::normalize::Normalizer;
use magcore::pipeline::Pipeline;
use magcore::trace::{Trace, TraceMeta};

/// `n` values uniform in [-0.5, 0.5), from `Pcg64Mcg` seeded with `seed` (exact, portable
/// test inputs: never flex's process-wide RNG).
pub fn uniform(n: usize, seed: u64) -> Vec<f32> {
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    (0..n).map(|_| rng.random_range(-0.5f32..0.5)).collect()
}

/// `n` traces of `len` samples, each standing still at a random (x, y) in [0, 20]² m, with
/// 2 feature channels encoding the position (x/10, y/10) plus noise.
pub fn toy_set(n: usize, len: usize, seed: u64) -> SequenceSet {
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let mut set = SequenceSet::default();
    for i in 0..n {
        let (x, y) = (rng.random_range(0.0..20.0), rng.random_range(0.0..20.0));
        let mut data = Vec::with_capacity(2 * len);
        for v in [x, y] {
            for _ in 0..len {
                data.push((v / 10.0 + rng.random_range(-0.1..0.1)) as f32);
            }
        }
        set.push(
            format!("toy/{i}"),
            FeatureMatrix {
                channels: 2,
                n_samples: len,
                data,
            },
            Some(vec![[x, y]; len]),
        )
        .expect("consistent toy trace");
    }
    set
}

/// Two conv layers of 8 filters, windows of 16 samples.
pub fn tiny_config() -> TrainConfig {
    let mut cfg = TrainConfig::new(Arch::S);
    cfg.layers = Some(vec![
        ConvLayer {
            filters: 8,
            kernel: 3,
            dilation: 1,
        },
        ConvLayer {
            filters: 8,
            kernel: 3,
            dilation: 2,
        },
    ]);
    cfg.window = WindowConfig { len: 16, stride: 4 };
    (cfg.epochs, cfg.min_epochs) = (2, 0);
    cfg.schedule = Schedule::Constant;
    cfg.val_rotation = ValRotation::None;
    cfg.batch_size = 16;
    cfg.lr = 5e-3;
    cfg.seed = 11;
    cfg
}

struct Collect(Vec<f32>);

impl ModuleVisitor for Collect {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        self.0.extend(
            param
                .val()
                .into_data()
                .try_into_vec::<f32>()
                .expect("f32 params"),
        );
    }
}

/// Every float parameter of `net`, in visiting order.
pub fn params_of(net: &Network) -> Vec<f32> {
    let mut c = Collect(Vec::new());
    net.visit(&mut c);
    c.0
}

/// A tiny saved-able model of `features` with a made-up normalizer.
pub fn model(features: FeatureSet) -> (ArtifactConfig, Network) {
    let c = features.channels();
    let cfg = tiny_config();
    let network = Arch::S.network(c, cfg.layers.as_deref()).unwrap();
    let net = network.init_seeded(&Device::flex(), 3);
    let normalizer = Normalizer {
        feat_mean: (0..c).map(|i| 10.0 * i as f32).collect(),
        feat_std: vec![20.0; c],
        pos_mean: [5.0, 6.0],
        pos_std: [2.0, 3.0],
    };
    let pipeline = Pipeline {
        features,
        ..Pipeline::default()
    };
    (
        ArtifactConfig {
            arch: Arch::S,
            in_channels: c,
            network,
            pipeline,
            window: cfg.window,
            normalizer,
        },
        net,
    )
}

/// [`model`] saved to a temporary run directory, and its localizer.
pub fn saved(features: FeatureSet) -> (tempfile::TempDir, Localizer) {
    let (cfg, net) = model(features);
    let dir = tempfile::tempdir().unwrap();
    save(dir.path(), &cfg, &weights_bytes(&net).unwrap(), 3).unwrap();
    (dir, Localizer::from_parts(cfg, net).unwrap())
}

/// A 50 Hz trace of `n` samples with a varying field.
pub fn trace(n: usize) -> Trace {
    Trace {
        meta: TraceMeta {
            building: "t".into(),
            trial: "1".into(),
            ..Default::default()
        },
        rate_hz: 50.0,
        t_s: (0..n).map(|i| i as f64 / 50.0).collect(),
        mag_ut: (0..n)
            .map(|i| [20.0, 5.0 * (i as f64 * 0.1).sin(), -45.0].into())
            .collect(),
        acc_ms2: vec![[0.0, 0.0, 9.81].into(); n],
        gyro_rads: None,
        pos_m: Some((0..n).map(|i| [i as f64 * 0.02, 1.0]).collect()),
        z_m: None,
        world_from_device: None,
    }
}
