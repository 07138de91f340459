//! `magcli bench`: MagNet latency and throughput in the peer benchmark's JSON format
//! (../shared/tools/peer-bench/magnet_torch.py): `params`, `infer_b1_ms`,
//! `infer_b256_samples_per_s`, `train_b64_samples_per_s`.
use anyhow::{Context, Result};
use magnet_model::bench::{MagNetArch, bench_magnet};
use magnet_model::conv::ConvImpl;

use crate::cli::BenchArgs;
use crate::exit::usage;

/// Runs `magcli bench`.
pub fn run(a: &BenchArgs) -> Result<()> {
    // burn's CPU backend sizes its rayon pool from RAYON_NUM_THREADS when the pool starts;
    // setting the variable in-process needs `unsafe`, so re-run ourselves with it set.
    if std::env::var("RAYON_NUM_THREADS")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
        != Some(a.threads)
    {
        if a.threads == 0 {
            return Err(usage("--threads must be at least 1"));
        }
        let exe = std::env::current_exe().context("locating the magcli binary")?;
        let status = std::process::Command::new(exe)
            .args(std::env::args_os().skip(1))
            .env("RAYON_NUM_THREADS", a.threads.to_string())
            .env("OMP_NUM_THREADS", a.threads.to_string())
            .status()
            .context("re-running magcli bench with RAYON_NUM_THREADS set")?;
        if status.success() {
            return Ok(());
        }
        anyhow::bail!("magcli bench failed ({status})");
    }
    let arch = MagNetArch::preset(&a.model)
        .ok_or_else(|| usage(format!("--model `{}` is not one of: s, xl", a.model)))?;
    let imp: ConvImpl = a
        .conv
        .parse()
        .map_err(|e: String| usage(format!("--conv {e}")))?;
    if a.channels == 0
        || a.window == 0
        || a.seconds.is_nan()
        || a.seconds < 0.0
        || a.warmup.is_nan()
        || a.warmup < 0.0
    {
        return Err(usage(
            "--channels and --window must be positive, --seconds and --warmup >= 0",
        ));
    }
    let numerics: magnet_model::Numerics = a
        .numerics
        .parse()
        .map_err(|e| usage(format!("--numerics: {e}")))?;
    if numerics == magnet_model::Numerics::Reproducible && imp != ConvImpl::Dilated {
        return Err(usage(
            "--numerics reproducible runs with --conv dilated only",
        ));
    }
    let r = bench_magnet(
        &arch, a.channels, a.window, imp, numerics, a.seconds, a.warmup,
    );
    let mut v = serde_json::to_value(&r)?;
    if let Some(o) = v.as_object_mut() {
        o.insert("magloc_version".into(), env!("CARGO_PKG_VERSION").into());
        o.insert("burn_version".into(), "0.22.1".into());
    }
    if a.json {
        println!("{}", serde_json::to_string(&v)?);
    } else {
        println!(
            "MagNet{} ({} conv, {} threads, {} params): batch 1 {:.2} ms ({:.2} ms through burn tensors), batch 256 {:.0} windows/s, training batch 64 {:.0} windows/s",
            a.model.to_uppercase(),
            a.conv,
            r.threads,
            r.params,
            r.infer_b1_ms,
            r.infer_b1_tensor_ms,
            r.infer_b256_samples_per_s,
            r.train_b64_samples_per_s
        );
        println!(
            "useful work {:.1} MFLOP/window: batch 1 {:.1}, batch 256 {:.1}, training {:.1} GFLOP/s (3x forward) against a measured FP32 FMA peak of {:.1} GFLOP/s ({}, {} threads)",
            r.useful_mflop_per_window,
            r.infer_b1_useful_gflops,
            r.infer_b256_useful_gflops,
            r.train_b64_useful_gflops,
            r.fma_peak_gflops,
            r.simd,
            r.threads
        );
    }
    Ok(())
}
