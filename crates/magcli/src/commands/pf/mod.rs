//! `magcli pf`: trajectory-level positioning with the particle filter (PDR steps, magnetic
//! map, walkable grid, unknown start) on every test trace; metrics, positions and figures.
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use magcore::Trace;
use magcore::positioning::particle::{
    EvalConfig, EvalSummary, FieldModel, FilterOutput, Floor, Localization, ParticleConfig,
    WindowFix, evaluate_traces,
};
use magcore::split::Split;
use magnet_model::Localizer;
use serde_json::json;

use crate::cli::{PfArgs, PfFilter};
use crate::exit::usage;
use crate::pfplot::FloorImage;
use crate::{data, pfplot, rundir};

mod recording;

/// Runs `magcli pf`.
pub fn run(a: &PfArgs) -> Result<()> {
    let loaded = data::load(&a.source)?;
    let dir = a.out.clone().unwrap_or_else(|| {
        PathBuf::from("runs").join(format!("pf-{}-seed{}", loaded.label, a.seed))
    });
    let loc = match &a.model {
        Some(m) => Some(Localizer::load(m).with_context(|| format!("--model {}", m.display()))?),
        None => None,
    };
    let cfg = pf_config(a)?;
    if let Some(rec) = &a.recording {
        return recording::run(a, rec, loaded, loc.as_ref(), &cfg, &dir);
    }
    let ids = loaded.ids();
    let split = pf_split(a, &loaded, &ids)?;
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    rundir::write_record(
        &dir,
        "pf",
        serde_json::to_value(&cfg)?,
        a.seed,
        json!({"label": loaded.label, "dataset": loaded.dataset, "fingerprint": loaded.fingerprint, "traces": ids.len(),
               "train": split.train.len(), "test": split.test.len()}),
    )?;
    magcore::durable::write_atomic(&dir.join("split.json"), split.to_manifest(&ids).as_bytes())?;

    let started = Instant::now();
    let cnn = match &loc {
        Some(loc) => Some(window_fixes(loc, &loaded.traces, &split.test, a)?),
        None => None,
    };
    let pb = crate::progress::bar(split.test.len() as u64, "localizing");
    let (floor, ev) = evaluate_traces(
        &cfg,
        &loaded.traces,
        &split.train,
        &split.test,
        cnn.as_ref().map(|c| c.fixes.as_slice()),
        |l: &Localization| {
            pb.inc(1);
            tracing::info!(
                trace = %ids[l.trace],
                online_m = l.online.mean_m,
                smoothed_m = l.smoothed.mean_m,
                ttff_s = ?l.online.ttff_s,
                "trace localized"
            );
        },
    )?;
    pb.finish_and_clear();
    let seconds = started.elapsed().as_secs_f64();

    let tracks: Vec<Track> = ev
        .traces
        .iter()
        .map(|l| Track {
            trace: l.trace,
            output: &l.output,
            title: format!(
                "{}: online {:.1} m, smoothed {:.1} m, first fix {}",
                ids[l.trace],
                l.online.mean_m,
                l.smoothed.mean_m,
                l.online
                    .ttff_s
                    .map_or("never".into(), |s| format!("{s:.0} s"))
            ),
        })
        .collect();
    write_positions(&dir.join("pf_positions.csv"), &loaded.traces, &ids, &tracks)?;
    let figures = draw_traces(a, &dir, &loaded.traces, &split.test, &floor, &tracks)?;
    let sm = &ev.summary;
    let mut m = serde_json::to_value(sm)?;
    if let Some(obj) = m.as_object_mut() {
        let extra = Extra {
            split: &split,
            floor: &floor,
            seconds,
            cnn: cnn.as_ref(),
            figures,
            dir: &dir,
        };
        for (k, v) in extra_metrics(a, &extra) {
            obj.insert(k.into(), v);
        }
    }
    rundir::write_json(&dir.join("pf_metrics.json"), &m)?;
    let summary = summary_line(sm, cnn.as_ref(), seconds, &dir);
    rundir::log(&dir, &summary);
    if a.json {
        println!("{}", serde_json::to_string(&m)?);
    } else {
        println!("{summary}");
    }
    Ok(())
}

/// The split of `magcli pf`: `--split`, else the split.json of `--model`, else 70 % of the
/// traces for the map and the rest for test; both parts must have traces.
fn pf_split(a: &PfArgs, loaded: &data::Loaded, ids: &[String]) -> Result<Split> {
    let spec = match (&a.split, &a.model) {
        (Some(s), _) => s.clone(),
        (None, Some(m)) => m.join("split.json").display().to_string(),
        (None, None) => "fraction:0.7:0.0".to_string(),
    };
    let split = loaded.split(&spec.parse()?, ids, a.seed)?;
    split.check(ids.len())?;
    if split.train.is_empty() || split.test.is_empty() {
        return Err(usage(format!(
            "{}: the split has {} training and {} test traces; the filter needs both",
            loaded.label,
            split.train.len(),
            split.test.len()
        )));
    }
    Ok(split)
}

/// The filter's settings from the flags, checked.
fn pf_config(a: &PfArgs) -> Result<EvalConfig> {
    if !(a.cnn_sigma_scale.is_finite() && a.cnn_sigma_scale > 0.0) || a.cnn_stride == 0 {
        return Err(usage(
            "--cnn-sigma-scale must be a positive number and --cnn-stride at least 1",
        ));
    }
    let defaults = ParticleConfig::default();
    let cfg = EvalConfig {
        particle: ParticleConfig {
            n_particles: a.particles,
            seed: a.seed,
            likelihood_power: if a.no_map {
                0.0
            } else {
                defaults.likelihood_power
            },
            ..defaults
        },
        snapshot_traces: a.trace_plots,
        field: match a.filter {
            PfFilter::V1 => FieldModel::Invariant,
            PfFilter::V2 => FieldModel::Vector,
        },
        ..EvalConfig::default()
    };
    cfg.particle
        .check(2)
        .map_err(|e| usage(format!("--particles: {e}")))?;
    Ok(cfg)
}

/// One trace the filter ran on, as the positions file and the figures need it.
struct Track<'a> {
    /// Index of the trace.
    trace: usize,
    /// The filter's estimates.
    output: &'a FilterOutput,
    /// The figure's title.
    title: String,
}

/// Draws the first `--trace-plots` tracks (`DIR/pf_trace<k>.png`) on the floor plan when
/// there is one, with the true path where the trace has one; returns the files written.
fn draw_traces(
    a: &PfArgs,
    dir: &Path,
    traces: &[Trace],
    test: &[usize],
    floor: &Floor,
    tracks: &[Track],
) -> Result<Vec<String>> {
    let floor_wh = floor_size(traces, test);
    let plan = match floor_wh {
        Some(wh) if a.trace_plots > 0 => floor_image(traces, test, wh),
        _ => None,
    };
    let mut figures = Vec::new();
    for (k, tr) in tracks.iter().take(a.trace_plots).enumerate() {
        let truth = traces[tr.trace].pos_m.as_deref().unwrap_or(&[]);
        let path = dir.join(format!("pf_trace{k}.png"));
        let fig = pfplot::PfFigure {
            title: tr.title.clone(),
            floor_image: plan.as_ref(),
            extent_m: pfplot::extent(floor_wh, &floor.walkable, truth),
            walkable: &floor.walkable,
            truth,
            online: &tr.output.online_m,
            smoothed: &tr.output.smoothed_m,
            clouds: &tr.output.snapshots,
        };
        pfplot::draw(&path, &fig)?;
        figures.push(path.display().to_string());
    }
    Ok(figures)
}

/// What pf_metrics.json holds beside the filter's own summary.
struct Extra<'a> {
    split: &'a Split,
    floor: &'a Floor,
    seconds: f64,
    cnn: Option<&'a CnnFixes>,
    figures: Vec<String>,
    dir: &'a Path,
}

/// The keys pf_metrics.json adds to the filter's summary.
fn extra_metrics(a: &PfArgs, e: &Extra) -> Vec<(&'static str, serde_json::Value)> {
    let with_model = |v: serde_json::Value| json!(a.model.as_ref().map(|_| v));
    vec![
        ("particles", json!(a.particles)),
        ("seed", json!(a.seed)),
        ("train_traces", json!(e.split.train.len())),
        (
            "heading_offset_deg",
            json!(e.floor.calibration.offset_rad.to_degrees()),
        ),
        ("step_length_scale", json!(e.floor.calibration.length_scale)),
        ("walkable_m2", json!(e.floor.walkable.area_m2())),
        ("filter", json!(format!("{:?}", a.filter).to_lowercase())),
        ("gp_map", json!(e.floor.vector.as_ref().map(|g| &g.report))),
        ("seconds", json!(e.seconds)),
        ("map", json!(!a.no_map)),
        (
            "model",
            json!(a.model.as_ref().map(|m| m.display().to_string())),
        ),
        ("window_only_mae_m", json!(e.cnn.map(|c| c.window_mae_m))),
        ("window_only_windows", json!(e.cnn.map(|c| c.n))),
        ("cnn_stride", with_model(json!(a.cnn_stride))),
        ("cnn_sigma_scale", with_model(json!(a.cnn_sigma_scale))),
        ("figures", json!(e.figures)),
        ("out", json!(e.dir.display().to_string())),
    ]
}

/// The one line `magcli pf` prints.
fn summary_line(sm: &EvalSummary, cnn: Option<&CnnFixes>, seconds: f64, dir: &Path) -> String {
    let opt = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.2} m"));
    let summary = format!(
        "particle filter on {} test traces: online {:.2} m (after the first fix {}, covered {}), smoothed {:.2} m (covered {}) | \
         mean-position guess {:.2} m | first fix on {}/{} traces, median {} | {:.0} s -> {}",
        sm.test_traces,
        sm.pf_online_mae_m,
        opt(sm.pf_online_after_fix_mae_m),
        opt(sm.pf_online_covered_mae_m),
        sm.pf_smoothed_mae_m,
        opt(sm.pf_smoothed_covered_mae_m),
        sm.mean_guess_mae_m,
        sm.converged_traces,
        sm.test_traces,
        sm.ttff_median_s
            .map_or("-".to_string(), |t| format!("{t:.0} s")),
        seconds,
        dir.display()
    );
    match cnn {
        Some(c) => format!(
            "{summary} | window-only CNN {:.2} m on {} windows",
            c.window_mae_m, c.n
        ),
        None => summary,
    }
}

/// A model's window predictions on the test traces, as particle-filter measurements.
struct CnnFixes {
    /// Per test trace: (time, position, σ).
    fixes: Vec<Vec<WindowFix>>,
    /// Mean error of the window predictions themselves.
    window_mae_m: f64,
    /// Windows predicted.
    n: usize,
}

fn window_fixes(loc: &Localizer, traces: &[Trace], test: &[usize], a: &PfArgs) -> Result<CnnFixes> {
    let (mut sum, mut n) = (0.0, 0usize);
    let mut fixes = Vec::with_capacity(test.len());
    for &i in test {
        let t = &traces[i];
        let truth = t.truth("scoring the window fixes")?;
        let f = trace_window_fixes(loc, t, a)?;
        // The truth at each window's last sample (times come from `t.t_s`).
        let mut k = 0usize;
        for fix in &f {
            while k + 1 < t.t_s.len() && t.t_s[k] < fix.t_s {
                k += 1;
            }
            sum += magcore::geometry::distance(fix.pos_m, truth[k]);
            n += 1;
        }
        fixes.push(f);
    }
    if n == 0 {
        return Err(no_windows(loc));
    }
    Ok(CnnFixes {
        fixes,
        window_mae_m: sum / n as f64,
        n,
    })
}

/// The usage error of a `--model` whose window is longer than every trace.
fn no_windows(loc: &Localizer) -> anyhow::Error {
    usage(format!(
        "--model: no test trace is longer than the model's window of {} samples",
        loc.window().len
    ))
}

/// The model's window predictions on `t` as particle-filter measurements: a window every
/// `--cnn-stride` samples, its σ the uncertainty head's times `--cnn-sigma-scale`.
fn trace_window_fixes(loc: &Localizer, t: &Trace, a: &PfArgs) -> Result<Vec<WindowFix>> {
    let stride = (a.cnn_stride / loc.pipeline().decimate.max(1)).max(1);
    loc.locate_estimates(t, stride)?
        .into_iter()
        .map(|fix| {
            let e = fix
                .estimate()
                .context("the model gives no covariance for its fixes")?;
            Ok(WindowFix {
                t_s: fix.t_s,
                pos_m: e.pos,
                sigma_m: a.cnn_sigma_scale * e.sd_iso_m(),
            })
        })
        .collect()
}

/// Writes one row per sample of every track; the truth and error cells stay empty where
/// the trace has no ground truth.
fn write_positions(path: &Path, traces: &[Trace], ids: &[String], tracks: &[Track]) -> Result<()> {
    let mut s = String::from(
        "trace,t_s,x_true,y_true,x_online,y_online,x_smoothed,y_smoothed,error_online_m,error_smoothed_m\n",
    );
    for tr in tracks {
        let t = &traces[tr.trace];
        let truth = t.pos_m.as_deref();
        for (j, ((ts, o), m)) in t
            .t_s
            .iter()
            .zip(&tr.output.online_m)
            .zip(&tr.output.smoothed_m)
            .enumerate()
        {
            let (q, e) = match truth.and_then(|v| v.get(j)) {
                Some(q) => (
                    format!("{:.3},{:.3}", q[0], q[1]),
                    format!(
                        "{:.3},{:.3}",
                        magcore::geometry::distance(*o, *q),
                        magcore::geometry::distance(*m, *q)
                    ),
                ),
                None => (",".to_string(), ",".to_string()),
            };
            s.push_str(&format!(
                "{},{ts:.3},{q},{:.3},{:.3},{:.3},{:.3},{e}\n",
                ids[tr.trace], o[0], o[1], m[0], m[1]
            ));
        }
    }
    magcore::durable::write_atomic(path, s.as_bytes())
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// `[W, H]` from `floor_info.json` of the ILC floor folder holding every test trace
/// (`<floor>/path_data_files/<trace>.txt`); `None` for other data or mixed floors.
/// The ILC floor folder all `test` traces come from (`<floor>/path_data_files/<trace>`).
fn floor_dir(traces: &[Trace], test: &[usize]) -> Option<PathBuf> {
    let dir_of = |t: &Trace| {
        Path::new(&t.meta.source)
            .parent()?
            .parent()
            .map(Path::to_path_buf)
    };
    let first = dir_of(traces.get(*test.first()?)?)?;
    if test
        .iter()
        .any(|&i| traces.get(i).and_then(dir_of).as_ref() != Some(&first))
    {
        return None;
    }
    Some(first)
}

/// The floor plan image of an ILC floor, if there is one and it decodes.
fn floor_image(traces: &[Trace], test: &[usize], size_m: [f64; 2]) -> Option<FloorImage> {
    let path = floor_dir(traces, test)?.join("floor_image.png");
    if !path.exists() {
        return None;
    }
    FloorImage::load(&path, size_m)
        .map_err(|e| tracing::warn!("floor plan not drawn: {e}"))
        .ok()
}

fn floor_size(traces: &[Trace], test: &[usize]) -> Option<[f64; 2]> {
    let first = floor_dir(traces, test)?;
    let text = std::fs::read_to_string(first.join("floor_info.json")).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    let info = v.get("map_info")?;
    let (w, h) = (info.get("width")?.as_f64()?, info.get("height")?.as_f64()?);
    (w > 0.0 && h > 0.0).then_some([w, h])
}
