//! Round trip: a saved run directory -> `magnet_model::onnx` (what `magcli export` calls)
//! -> tract-onnx, against burn's `Localizer::predict_windows` (default sparse conv).
use std::path::Path;

use burn::prelude::Device;
use magcore::features::FeatureSet;
use magcore::normalize::Normalizer;
use magcore::pipeline::Pipeline;
use magcore::window::WindowConfig;
use magnet_model::artifact::{self, ArtifactConfig};
use magnet_model::{Arch, ConvLayer, Localizer, ModelError, onnx};
use onnx_check::run_tract;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// Tolerance on positions (m).
const TOL_M: f64 = 1e-3;

/// Saves a seeded, untrained network of `arch` with a realistic normaliser into `dir`.
fn save_run(
    dir: &Path,
    arch: Arch,
    features: FeatureSet,
    layers: Option<&[ConvLayer]>,
    window: usize,
) -> Localizer {
    let c = features.channels();
    let network = arch.network(c, layers).unwrap();
    let net = network.init_seeded(&Device::flex(), 5);
    let (feat_mean, feat_std) = match features {
        FeatureSet::Inv => (vec![45.0, -30.0], vec![12.0, 20.0]),
        FeatureSet::Raw => (vec![20.0, -5.0, -40.0], vec![15.0, 14.0, 16.0]),
    };
    let cfg = ArtifactConfig {
        arch,
        in_channels: c,
        network,
        pipeline: Pipeline {
            features,
            ..Pipeline::default()
        },
        window: WindowConfig {
            len: window,
            stride: 10,
        },
        normalizer: Normalizer {
            feat_mean,
            feat_std,
            pos_mean: [20.0, 12.0],
            pos_std: [9.0, 6.0],
        },
    };
    artifact::save(dir, &cfg, &artifact::weights_bytes(&net).unwrap(), 5).unwrap();
    Localizer::load(dir).unwrap()
}

/// `n` raw windows `[n, C, W]` around the normaliser's means (±2 std).
fn windows(loc: &Localizer, n: usize, seed: u64) -> Vec<f32> {
    let nz = loc.normalizer();
    let (c, w) = (nz.feat_mean.len(), loc.window().len);
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let mut out = Vec::with_capacity(n * c * w);
    for _ in 0..n {
        for ch in 0..c {
            let mut v = 0.0f32;
            for _ in 0..w {
                // A random walk: smooth like a magnetic signal, not white noise.
                v = (v + rng.random_range(-0.3f32..0.3)).clamp(-2.0, 2.0);
                out.push(nz.feat_mean[ch] + v * nz.feat_std[ch]);
            }
        }
    }
    out
}

/// Max |tract − burn| over all positions (m), for `n` windows run `batch` at a time.
fn max_diff(model: &[u8], loc: &Localizer, batch: usize, n: usize) -> f64 {
    let (c, w) = (loc.config().in_channels, loc.window().len);
    let x = windows(loc, n, 7);
    let burn = loc.predict_windows(&x, n).unwrap();
    let mut worst = 0f64;
    for (i, chunk) in x.chunks(batch * c * w).enumerate() {
        let y = run_tract(model, [batch, c, w], chunk).unwrap();
        assert_eq!(y.len(), batch * 2);
        for (j, p) in y.chunks_exact(2).enumerate() {
            let b = burn[i * batch + j];
            assert!(b[0].is_finite() && b[1].is_finite());
            worst = worst
                .max((p[0] as f64 - b[0]).abs())
                .max((p[1] as f64 - b[1]).abs());
        }
    }
    worst
}

#[test]
fn magnet_s_matches_burn_for_inv_and_raw() {
    for features in [FeatureSet::Inv, FeatureSet::Raw] {
        let tmp = tempfile::tempdir().unwrap();
        let run = tmp.path().join("run");
        let loc = save_run(&run, Arch::S, features, None, 200);
        let file = tmp.path().join("out/model.onnx");
        let exported = onnx::export_run_dir(&run, &file, 1).unwrap();
        let c = features.channels();
        assert_eq!(exported.input_shape(), [1, c, 200]);
        assert_eq!(exported.output_shape(), [1, 2]);
        let bytes = std::fs::read(&file).unwrap();
        assert_eq!(bytes, exported.as_bytes());
        let d = max_diff(&bytes, &loc, 1, 6);
        eprintln!(
            "MagNetS {features} ({c} ch, W 200): max |tract - burn| = {d:.3e} m ({} bytes)",
            bytes.len()
        );
        assert!(d < TOL_M, "{features}: {d} m");
    }
}

#[test]
fn batched_custom_table_matches_burn() {
    // Even kernels (asymmetric 'same' padding) and dilations past the window.
    let layers = [
        ConvLayer {
            filters: 8,
            kernel: 4,
            dilation: 1,
        },
        ConvLayer {
            filters: 16,
            kernel: 5,
            dilation: 3,
        },
        ConvLayer {
            filters: 8,
            kernel: 6,
            dilation: 16,
        },
    ];
    for (arch, layers) in [(Arch::S, Some(&layers[..])), (Arch::Cnn, None)] {
        let tmp = tempfile::tempdir().unwrap();
        let loc = save_run(tmp.path(), arch, FeatureSet::Raw, layers, 32);
        let model = onnx::export(&loc, 4).unwrap();
        assert_eq!(model.input_shape(), [4, 3, 32]);
        let d = max_diff(model.as_bytes(), &loc, 4, 8);
        eprintln!("{arch} batch 4 (W 32): max |tract - burn| = {d:.3e} m");
        assert!(d < TOL_M, "{arch}: {d} m");
    }
}

#[test]
fn lstm_and_batch_zero_are_typed_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let loc = save_run(tmp.path(), Arch::Lstm, FeatureSet::Inv, None, 16);
    let e = onnx::export(&loc, 1).unwrap_err();
    assert!(matches!(e, ModelError::Config { .. }), "{e:?}");
    assert!(e.to_string().contains("not `lstm`"), "{e}");
    let tmp = tempfile::tempdir().unwrap();
    let loc = save_run(tmp.path(), Arch::Cnn, FeatureSet::Inv, None, 16);
    assert!(matches!(
        onnx::export(&loc, 0).unwrap_err(),
        ModelError::Config { .. }
    ));
    // A missing run directory is the loader's error, and no file is written.
    let out = tmp.path().join("x.onnx");
    assert!(onnx::export_run_dir(&tmp.path().join("nope"), &out, 1).is_err());
    assert!(!out.exists());
}

/// The real binary, when `MAGCLI` names a magcli built with `--features onnx`.
#[test]
fn magcli_export_writes_a_model_tract_runs() {
    let Some(bin) = std::env::var_os("MAGCLI") else {
        eprintln!("skipped: set MAGCLI=/path/to/magcli (built with --features onnx)");
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let loc = save_run(&run, Arch::S, FeatureSet::Inv, None, 200);
    let file = tmp.path().join("m.onnx");
    let out = std::process::Command::new(bin)
        .args(["export", "--model"])
        .arg(&run)
        .arg("--onnx")
        .arg(&file)
        .args(["--batch", "2"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("input [2, 2, 200]"), "{stdout}");
    let d = max_diff(&std::fs::read(&file).unwrap(), &loc, 2, 4);
    eprintln!("magcli export (batch 2): max |tract - burn| = {d:.3e} m");
    assert!(d < TOL_M, "{d} m");
}
