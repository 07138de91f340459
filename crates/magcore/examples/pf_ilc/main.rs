//! Trajectory-level positioning on the ILC 2.0 floors and a synthetic building: PDR +
//! magnetic map + walkable grid + particle filter, against the mean-position guess.
//!
//! ```text
//! CARGO_TARGET_DIR=/work/tgt-pf cargo run --release -p magcore --example pf_ilc [ILC_ROOT] [PARTICLES]
//! ```
//! `ILC_ROOT` defaults to `../shared/data/ilc20` (from the workspace root) and `PARTICLES` to
//! 10000. Per floor: 70% of traces (split seed 0) build the map, the walkable grid (training
//! positions dilated by 3 m) and the PDR calibration (heading offset and step-length scale
//! against the waypoint directions); every test trace is then localized from an unknown start.
//! Diagnostics printed per floor: coverage, the map's residual at the true positions (also
//! without a per-trace bias), dead reckoning from the true start, the field's semivariance
//! within and across traces by ground-truth distance, and a ground-truth time-shift scan.
//!
//! Parameter studies (environment): `PF_QUICK=1` (ILC only, one variant, no diagnostics),
//! `PF_LP` (likelihood power, 0.5), `PF_BW` (map bandwidth m, 1), `PF_NOISE` (µT, 1),
//! `PF_RADIUS` (walkable dilation m, 3), `PF_PENALTY` (off-map weight factor, 0.01).
use std::path::{Path, PathBuf};
use std::time::Instant;

use magcore::gravity::GravityConfig;
use magcore::io::{ReadOptions, read};
use magcore::positioning::magmap::MagMapConfig;
use magcore::positioning::particle::{
    EvalConfig, FieldModel, Floor, KldConfig, ParticleConfig, TraceFeatures,
};
use magcore::positioning::pdr::PdrConfig;
use magcore::split::Split;
use magcore::synth::{Preset, generate};
use magcore::trace::Trace;

mod diagnostics;
use diagnostics::{
    dead_reckoning, dense_map_residuals, field_structure, map_residuals, time_shift_scan,
    vector_residuals,
};

type Prepared = TraceFeatures;

/// One floor: learns the floor from 70 % of the traces, prints the diagnostics, then the
/// filter's table for each variant.
fn evaluate(name: &str, traces: &[Trace], particles: usize) -> magcore::Result<()> {
    let t_start = Instant::now();
    let split = Split::by_fraction(traces.len(), 0.7, 0.0, 0)?;
    let prepared: Vec<Prepared> = TraceFeatures::compute_all(&GravityConfig::default(), traces)?;
    let base = base_config(particles);
    let t_map = Instant::now();
    let floor = Floor::build(&base, traces, &prepared, &split.train)?;
    print_floor(name, traces, &split, &floor, t_map.elapsed().as_secs_f64());
    map_residuals(traces, &prepared, &split, &floor);
    vector_residuals(traces, &prepared, &split, &floor, &base.pdr, false)?;
    if std::env::var("PF_ROTATION_STUDY").is_ok() {
        let per = EvalConfig {
            vector_rotation_per_particle: true,
            ..base.clone()
        };
        let floor_per = Floor::build(&per, traces, &prepared, &split.train)?;
        vector_residuals(traces, &prepared, &split, &floor_per, &per.pdr, true)?;
        let v = [("v2, rotation by each particle's offset", per)];
        filter_table(name, traces, &prepared, &split, &floor_per, &v)?;
    }
    dense_map_residuals(traces, &prepared, &split, &floor.map, &base.pdr)?;
    dead_reckoning(traces, &split, &floor, &base.pdr)?;
    let quick = std::env::var("PF_QUICK").is_ok();
    if !quick {
        field_structure(traces, &prepared, &base.pdr);
        time_shift_scan(traces, &prepared, &split)?;
    }
    filter_table(
        name,
        traces,
        &prepared,
        &split,
        &floor,
        &variants(&base, quick),
    )?;
    println!("({name}: {:.1} s)", t_start.elapsed().as_secs_f64());
    Ok(())
}

/// The evaluation settings of the first variant, with the parameter-study overrides.
fn base_config(particles: usize) -> EvalConfig {
    let noise = env_f64("PF_NOISE", 1.0);
    EvalConfig {
        particle: ParticleConfig {
            n_particles: particles,
            likelihood_power: env_f64("PF_LP", 0.5),
            offmap_penalty: env_f64("PF_PENALTY", 0.01),
            noise: vec![noise, noise],
            ..ParticleConfig::default()
        },
        pdr: PdrConfig::default(),
        map: MagMapConfig {
            bandwidth_m: env_f64("PF_BW", 1.0),
            ..MagMapConfig::default()
        },
        walkable_radius_m: env_f64("PF_RADIUS", 3.0),
        field: FieldModel::Vector,
        ..EvalConfig::default()
    }
}

/// Sizes of the split, the map and the walkable area, and the PDR calibration.
fn print_floor(name: &str, traces: &[Trace], split: &Split, floor: &Floor, map_s: f64) {
    let (map, cal) = (&floor.map, &floor.calibration);
    println!(
        "\n## {name}: {} traces ({} train / {} test), {:.0} train samples; map, grid and calibration built in {:.3} s ({}x{} map cells); walkable {:.0} m²",
        traces.len(),
        split.train.len(),
        split.test.len(),
        floor.train_pos.len(),
        map_s,
        map.nx,
        map.ny,
        floor.walkable.area_m2()
    );
    println!(
        "PDR calibration on training traces: heading offset {:.1}° (spread over traces {:.1}°), step-length scale {:.3}",
        cal.offset_rad.to_degrees(),
        cal.spread_rad.to_degrees(),
        cal.length_scale
    );
}

/// The filter variants of the table (only the first with `quick`).
fn variants(base: &EvalConfig, quick: bool) -> Vec<(&'static str, EvalConfig)> {
    let v1 = EvalConfig {
        field: FieldModel::Invariant,
        ..base.clone()
    };
    let with = |p: ParticleConfig| EvalConfig {
        particle: p,
        ..base.clone()
    };
    let mut variants = vec![
        ("v1 invariant map, learned offset", v1.clone()),
        ("v2 vector GP map", base.clone()),
        (
            "v2, noise x1.5",
            EvalConfig {
                vector_noise_scale: 1.5,
                ..base.clone()
            },
        ),
        (
            "v2 + Student-t (ν = 4)",
            with(ParticleConfig {
                student_nu: 4.0,
                ..base.particle.clone()
            }),
        ),
        (
            "v2 + KLD (2k-N)",
            with(ParticleConfig {
                kld: Some(KldConfig::default()),
                ..base.particle.clone()
            }),
        ),
        (
            "v2 + bias state (3 µT)",
            EvalConfig {
                vector_bias_sd_ut: 3.0,
                ..base.clone()
            },
        ),
        (
            "v2 tracking: true start ±2 m",
            EvalConfig {
                start_from_truth_sd_m: Some(2.0),
                ..base.clone()
            },
        ),
    ];
    if std::env::var("PF_V1_EXTRA").is_err() {
        return if quick {
            variants[..2].to_vec()
        } else {
            variants
        };
    }
    let base = &v1;
    variants.extend([
        (
            "v1 learned offset + bias",
            EvalConfig {
                particle: ParticleConfig {
                    bias_sd: vec![2.0, 2.0],
                    ..base.particle.clone()
                },
                ..base.clone()
            },
        ),
        (
            "v1 uniform offset",
            EvalConfig {
                learned_offset: false,
                ..base.clone()
            },
        ),
        (
            "v1 tracking: true start ±2 m",
            EvalConfig {
                start_from_truth_sd_m: Some(2.0),
                ..base.clone()
            },
        ),
    ]);
    variants
}

/// Localizes the test traces with each variant and prints one table row per variant, after
/// the mean-position guess.
fn filter_table(
    name: &str,
    traces: &[Trace],
    prepared: &[Prepared],
    split: &Split,
    floor: &Floor,
    variants: &[(&str, EvalConfig)],
) -> magcore::Result<()> {
    println!(
        "\n| {name} | online overall m | online after fix m | online covered m | smoothed overall m | smoothed covered m | converged | median TTFF s | offset err ° |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    let f = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.2}"));
    let f1 = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.1}"));
    for (k, (vname, cfg)) in variants.iter().enumerate() {
        let s = floor
            .localize(cfg, traces, prepared, &split.test, None, |_| {})?
            .summary;
        if k == 0 {
            println!(
                "| mean-position guess | {:.2} | | | | | | | |",
                s.mean_guess_mae_m
            );
        }
        println!(
            "| PF {vname} | {:.2} | {} | {} | {:.2} | {} | {}/{} | {} | {} |",
            s.pf_online_mae_m,
            f(s.pf_online_after_fix_mae_m),
            f(s.pf_online_covered_mae_m),
            s.pf_smoothed_mae_m,
            f(s.pf_smoothed_covered_mae_m),
            s.converged_traces,
            s.test_traces,
            f1(s.ttff_median_s),
            f1(s.offset_error_median_deg),
        );
    }
    Ok(())
}

/// A numeric setting from the environment (for parameter studies), else `default`.
fn env_f64(key: &str, default: f64) -> f64 {
    std::env::var(key)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let root = args.get(1).map_or_else(
        || {
            let here = Path::new(env!("CARGO_MANIFEST_DIR"));
            here.join("../../../shared/data/ilc20")
        },
        PathBuf::from,
    );
    let particles: usize = match args.get(2) {
        Some(s) => s.parse()?,
        None => 10_000,
    };
    println!(
        "particles {particles}; fix = error < 5 m for 5 s; covered = within 3 m of a training position"
    );
    if std::env::var("PF_QUICK").is_err() {
        for preset in Preset::ALL {
            let data = generate(&preset.config(), preset.default_seed())?;
            evaluate(preset.name(), &data.traces, particles)?;
        }
    }
    for floor in ["site1/B1", "site2/B1", "site2/F6"] {
        let dir = root.join(floor).join("path_data_files");
        let ds = read(&dir, &ReadOptions::default())?;
        evaluate(&format!("ilc {floor}"), &ds.traces, particles)?;
    }
    Ok(())
}
