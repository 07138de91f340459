//! The diagnostics `pf_ilc` prints per floor before the filter's table: the map's residuals
//! at the true positions, dead reckoning from the true start, the field's structure by
//! ground-truth distance and the ground-truth time-shift scan.
use magcore::positioning::magmap::{MagMap, MagMapConfig};
use magcore::positioning::particle::{Floor, TrajectoryMetrics, trajectory_metrics};
use magcore::positioning::pdr::{PdrConfig, Step, detect_steps, wrap_pi};
use magcore::positioning::vector::map_frame_field;
use magcore::split::Split;
use magcore::stats::median;
use magcore::trace::Trace;

use super::Prepared;

/// Sample-weighted mean error over traces (dead reckoning).
#[derive(Default)]
struct Pool {
    n: usize,
    sum: f64,
}

impl Pool {
    fn add(&mut self, m: &TrajectoryMetrics) {
        self.n += m.samples;
        self.sum += m.mean_m * m.samples as f64;
    }
    fn mean(&self) -> f64 {
        self.sum / self.n.max(1) as f64
    }
}

/// How well the map predicts the test features at the true positions, on all and on the
/// covered test samples.
pub(super) fn map_residuals(traces: &[Trace], prepared: &[Prepared], split: &Split, floor: &Floor) {
    let map = &floor.map;
    let (mut r2, mut r2_cov, mut n_all, mut n_cov) = ([0.0; 2], [0.0; 2], 0usize, 0usize);
    for &i in &split.test {
        let t = &traces[i];
        let Some(truth) = t.pos_m.as_deref() else {
            continue;
        };
        let covered = floor.covered(truth);
        for ((p, f), &covered) in t
            .pos_m
            .iter()
            .flatten()
            .zip(&prepared[i].feats)
            .zip(&covered)
        {
            for c in 0..2 {
                let (m, _) = map.predict(p[0], p[1], c);
                r2[c] += (f[c] - m).powi(2);
                if covered {
                    r2_cov[c] += (f[c] - m).powi(2);
                }
            }
            n_all += 1;
            n_cov += usize::from(covered);
        }
    }
    let sd = |c: usize| map.prior_var[c].sqrt();
    println!(
        "test samples {} of which covered (within 3 m of training) {:.1}%; map residual at true position: Mn rms {:.2} µT (covered {:.2}), Mg rms {:.2} µT (covered {:.2}); field sd Mn {:.2}, Mg {:.2} µT",
        n_all,
        100.0 * n_cov as f64 / n_all.max(1) as f64,
        (r2[0] / n_all.max(1) as f64).sqrt(),
        (r2_cov[0] / n_cov.max(1) as f64).sqrt(),
        (r2[1] / n_all.max(1) as f64).sqrt(),
        (r2_cov[1] / n_cov.max(1) as f64).sqrt(),
        sd(0),
        sd(1)
    );
}

/// The vector GP map on the held-out traces at their true positions: the fit, the residual
/// per component with each trace's own heading offset (from its ground truth) and with the
/// calibrated mean offset (what the filter knows before it moves), |B| against the invariant
/// map's Mn, the median per-trace bias, and the mean standardized squared residual
/// (r² / (map variance + σ_n²): 1 when the map's uncertainty is calibrated).
pub(super) fn vector_residuals(
    traces: &[Trace],
    prepared: &[Prepared],
    split: &Split,
    floor: &Floor,
    pdr_cfg: &PdrConfig,
    per_trace: bool,
) -> magcore::Result<()> {
    let Some(gp) = &floor.vector else {
        println!("vector map: none (a training trace has no attitude)");
        return Ok(());
    };
    let r = &gp.report;
    println!(
        "vector GP map: ℓ {:.2} m, field sd {:.2} µT, noise {:.2} µT, log ML/obs {:.3}; {} thinned samples, {} tiles x {} basis functions, {} ML evaluations",
        r.hyper.length_scale_m,
        r.hyper.field_sd_ut,
        r.hyper.noise_ut,
        r.log_ml_per_obs,
        r.samples,
        r.tiles,
        r.basis_per_tile,
        r.evaluations
    );
    let nv = r.hyper.noise_ut.powi(2);
    let (mut own, mut cal, mut nrm, mut z2, mut n) = ([0.0; 3], [0.0; 3], 0.0, 0.0, 0usize);
    let mut bias = [Vec::new(), Vec::new(), Vec::new()];
    let mut head_err = Vec::new();
    for &i in &split.test {
        let (t, Some(world)) = (&traces[i], &prepared[i].world) else {
            continue;
        };
        let steps = detect_steps(pdr_cfg, t)?;
        let Some((own_off, _, _, _)) = magcore::positioning::pdr::trace_offset(&steps, t) else {
            continue;
        };
        let cal_off = floor.calibration.offset_rad;
        head_err.push(wrap_pi(own_off - cal_off).to_degrees().abs());
        let (off, other) = if per_trace {
            (own_off, cal_off)
        } else {
            (cal_off, own_off)
        };
        let rows = map_frame_field(world, off);
        let rows_cal = map_frame_field(world, other);
        let mut tb = [0.0; 3];
        for (k, p) in t.pos_m.iter().flatten().enumerate() {
            let mut pred = [0.0; 3];
            for c in 0..3 {
                let (m, v) = gp.map.predict(p[0], p[1], c);
                pred[c] = m;
                let e = rows[k][c] - m;
                own[c] += e * e;
                tb[c] += e;
                cal[c] += (rows_cal[k][c] - m).powi(2);
                z2 += e * e / (v + nv);
            }
            let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
            nrm += (norm(&rows[k]) - norm(&pred)).powi(2);
            n += 1;
        }
        for c in 0..3 {
            bias[c].push((tb[c] / t.len().max(1) as f64).abs());
        }
    }
    let rms = |x: f64| (x / n.max(1) as f64).sqrt();
    println!(
        "vector map residual at the true position, rotated as the map ({}): Bx {:.2} / By {:.2} / Bz {:.2} µT rms; rotated the other way Bx {:.2} / By {:.2}; |B| {:.2} µT; median |per-trace bias| {:.2} / {:.2} / {:.2} µT; median |heading offset error| {:.1}°; mean r²/(var+σn²) {:.2}",
        if per_trace {
            "own offset per trace"
        } else {
            "one calibrated offset"
        },
        rms(own[0]),
        rms(own[1]),
        rms(own[2]),
        rms(cal[0]),
        rms(cal[1]),
        rms(nrm),
        median(&bias[0]),
        median(&bias[1]),
        median(&bias[2]),
        median(&head_err),
        z2 / (3 * n.max(1)) as f64
    );
    Ok(())
}

/// Residuals `[Mn, Mg]` of a test trace against the map at its true positions where the map
/// is dense (kernel weight > 10 samples, i.e. a training trace within ~1 m), with the PDR
/// heading of each such sample.
fn dense_residuals(
    t: &Trace,
    feats: &[Vec<f64>],
    map: &MagMap,
    pdr_cfg: &PdrConfig,
) -> magcore::Result<(Vec<[f64; 2]>, Vec<f64>)> {
    let hd = magcore::positioning::pdr::headings(pdr_cfg, t)?;
    Ok(t.pos_m
        .iter()
        .flatten()
        .zip(feats)
        .zip(&hd)
        .filter(|((p, _), _)| map.weight_at(p[0], p[1]) > 10.0)
        .map(|((p, f), h)| {
            (
                [
                    f[0] - map.predict(p[0], p[1], 0).0,
                    f[1] - map.predict(p[0], p[1], 1).0,
                ],
                *h,
            )
        })
        .unzip())
}

/// Sum of squared residuals of channel `c` once a heading-dependent bias (a residual hard
/// iron, `a + b cos h + c sin h`) is fitted by least squares; `None` when singular.
fn heading_bias_ss(res: &[[f64; 2]], hs: &[f64], c: usize) -> Option<f64> {
    let mut ata = nalgebra::Matrix3::<f64>::zeros();
    let mut atb = nalgebra::Vector3::<f64>::zeros();
    for (r, h) in res.iter().zip(hs) {
        let a = nalgebra::Vector3::new(1.0, h.cos(), h.sin());
        ata += a * a.transpose();
        atb += a * r[c];
    }
    let x = ata.try_inverse().map(|m| m * atb)?;
    Some(
        res.iter()
            .zip(hs)
            .map(|(r, h)| (r[c] - x[0] - x[1] * h.cos() - x[2] * h.sin()).powi(2))
            .sum::<f64>(),
    )
}

/// Where the map is dense: residual rms, the median per-trace mean residual (bias) and the
/// rms once that bias, or a heading-dependent one, is removed.
pub(super) fn dense_map_residuals(
    traces: &[Trace],
    prepared: &[Prepared],
    split: &Split,
    map: &MagMap,
    pdr_cfg: &PdrConfig,
) -> magcore::Result<()> {
    let (mut d2, mut d2_unb, mut d2_hdg, mut dn) = ([0.0; 2], [0.0; 2], [0.0; 2], 0usize);
    let mut biases: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
    for &i in &split.test {
        let (res, hs) = dense_residuals(&traces[i], &prepared[i].feats, map, pdr_cfg)?;
        if res.len() < 100 {
            continue;
        }
        for c in 0..2 {
            if let Some(ss) = heading_bias_ss(&res, &hs, c) {
                d2_hdg[c] += ss;
            }
            let b = res.iter().map(|r| r[c]).sum::<f64>() / res.len() as f64;
            biases[c].push(b.abs());
            d2[c] += res.iter().map(|r| r[c] * r[c]).sum::<f64>();
            d2_unb[c] += res.iter().map(|r| (r[c] - b).powi(2)).sum::<f64>();
        }
        dn += res.len();
    }
    let rms = |x: f64| (x / dn.max(1) as f64).sqrt();
    println!(
        "dense-map test samples {dn} ({} traces): residual Mn {:.2} / Mg {:.2} µT rms; median |per-trace bias| Mn {:.2} / Mg {:.2} µT; without the bias Mn {:.2} / Mg {:.2} µT",
        biases[0].len(),
        rms(d2[0]),
        rms(d2[1]),
        median(&biases[0]),
        median(&biases[1]),
        rms(d2_unb[0]),
        rms(d2_unb[1]),
    );
    println!(
        "  ... without a per-trace heading-dependent bias (a + b cos h + c sin h) Mn {:.2} / Mg {:.2} µT",
        rms(d2_hdg[0]),
        rms(d2_hdg[1])
    );
    Ok(())
}

/// Positions per sample from `start`, advanced at each step by its length times `scale` in
/// its heading plus `offset_rad`.
fn dead_reckon(
    t: &Trace,
    steps: &[Step],
    start: [f64; 2],
    offset_rad: f64,
    scale: f64,
) -> Vec<[f64; 2]> {
    let mut p = start;
    let mut k = 0;
    (0..t.len())
        .map(|j| {
            while k < steps.len() && steps[k].index <= j {
                let h = steps[k].heading_rad + offset_rad;
                p = [
                    p[0] + scale * steps[k].length_m * h.cos(),
                    p[1] + scale * steps[k].length_m * h.sin(),
                ];
                k += 1;
            }
            p
        })
        .collect()
}

/// Dead reckoning from the true start with the learned offset and scale, and with each
/// trace's own (oracle) offset and scale.
pub(super) fn dead_reckoning(
    traces: &[Trace],
    split: &Split,
    floor: &Floor,
    pdr_cfg: &PdrConfig,
) -> magcore::Result<()> {
    let cal = &floor.calibration;
    let mut dr = Pool::default();
    let mut dr_oracle = Pool::default();
    for &i in &split.test {
        let t = &traces[i];
        let steps = detect_steps(pdr_cfg, t)?;
        let oracle = magcore::positioning::pdr::trace_offset(&steps, t);
        for (pool, off, scale) in [
            (&mut dr, cal.offset_rad, cal.length_scale),
            (
                &mut dr_oracle,
                oracle.map_or(cal.offset_rad, |o| o.0),
                oracle.map_or(cal.length_scale, |o| o.2 / o.3.max(1e-9)),
            ),
        ] {
            let est = dead_reckon(t, &steps, t.truth("the diagnostics")?[0], off, scale);
            pool.add(&trajectory_metrics(
                &t.t_s,
                &est,
                t.truth("the diagnostics")?,
                None,
                5.0,
                5.0,
            )?);
        }
    }
    println!(
        "dead reckoning from the true start: learned offset/scale {:.2} m, per-trace oracle offset/scale {:.2} m",
        dr.mean(),
        dr_oracle.mean()
    );
    Ok(())
}

/// Semivariance `E[(Mn_a − Mn_b)²] / 2` of pairs of samples by ground-truth distance: within
/// one trace (lags up to 4 s, where relative positions are good) and across traces (same or
/// opposite walking direction). Prints one line per distance bin.
pub(super) fn field_structure(traces: &[Trace], prepared: &[Prepared], pdr_cfg: &PdrConfig) {
    const BINS: [f64; 6] = [0.25, 0.5, 1.0, 2.0, 4.0, 8.0];
    let bin = |d: f64| BINS.iter().position(|&b| d < b);
    let (mut within, mut same, mut opp) =
        ([(0.0, 0usize); 6], [(0.0, 0usize); 6], [(0.0, 0usize); 6]);
    // Subsample every 5th sample, with its heading from the step model.
    let mut pts: Vec<(usize, [f64; 2], f64, f64)> = Vec::new();
    let mut near_time = [(0.0, 0usize); 3]; // cross-trace pairs < 1 m: same hour, same day, other days
    for (ti, (t, p)) in traces.iter().zip(prepared).enumerate() {
        let Some(truth) = t.pos_m.as_deref() else {
            continue;
        };
        let h =
            magcore::positioning::pdr::headings(pdr_cfg, t).unwrap_or_else(|_| vec![0.0; t.len()]);
        for i in (0..t.len()).step_by(5) {
            pts.push((ti, truth[i], h[i], p.feats[i][0]));
            for j in (i + 5..t.len().min(i + 200)).step_by(5) {
                let d = magcore::geometry::distance(truth[i], truth[j]);
                if let Some(b) = bin(d) {
                    within[b].0 += 0.5 * (p.feats[i][0] - p.feats[j][0]).powi(2);
                    within[b].1 += 1;
                }
            }
        }
    }
    // Cross-trace pairs through a 8 m hash grid.
    let mut cells: std::collections::HashMap<(i64, i64), Vec<usize>> = Default::default();
    for (k, q) in pts.iter().enumerate() {
        cells
            .entry(((q.1[0] / 8.0).floor() as i64, (q.1[1] / 8.0).floor() as i64))
            .or_default()
            .push(k);
    }
    for (k, a) in pts.iter().enumerate() {
        let (cx, cy) = ((a.1[0] / 8.0).floor() as i64, (a.1[1] / 8.0).floor() as i64);
        for dx in -1..=1 {
            for dy in -1..=1 {
                let Some(list) = cells.get(&(cx + dx, cy + dy)) else {
                    continue;
                };
                for &m in list {
                    let b = &pts[m];
                    if m <= k || b.0 == a.0 {
                        continue;
                    }
                    let d = magcore::geometry::distance(a.1, b.1);
                    let Some(bi) = bin(d) else { continue };
                    let dh = wrap_pi(a.2 - b.2).abs();
                    if d < 1.0 {
                        let dt = match (traces[a.0].meta.t0_unix_s, traces[b.0].meta.t0_unix_s) {
                            (Some(x), Some(y)) => (x - y).abs(),
                            _ => f64::INFINITY,
                        };
                        let slot = if dt < 3600.0 {
                            0
                        } else if dt < 86400.0 {
                            1
                        } else {
                            2
                        };
                        near_time[slot].0 += 0.5 * (a.3 - b.3).powi(2);
                        near_time[slot].1 += 1;
                    }
                    let sv = 0.5 * (a.3 - b.3).powi(2);
                    if dh < std::f64::consts::FRAC_PI_4 {
                        same[bi].0 += sv;
                        same[bi].1 += 1;
                    } else if dh > 3.0 * std::f64::consts::FRAC_PI_4 {
                        opp[bi].0 += sv;
                        opp[bi].1 += 1;
                    }
                }
            }
        }
    }
    let f = |x: (f64, usize)| {
        if x.1 == 0 {
            "-".to_string()
        } else {
            format!("{:.1} (n={})", x.0 / x.1 as f64, x.1)
        }
    };
    println!(
        "Mn semivariance µT² of cross-trace pairs < 1 m apart, recorded within 1 h {}, within a day {}, days apart {}",
        f(near_time[0]),
        f(near_time[1]),
        f(near_time[2])
    );
    println!("Mn semivariance µT² by ground-truth distance (all traces):");
    let mut lo = 0.0;
    for (b, hi) in BINS.iter().enumerate() {
        println!(
            "  [{lo:.2}, {hi:.2}) m: within-trace {}, cross-trace same direction {}, opposite direction {}",
            f(within[b]),
            f(same[b]),
            f(opp[b])
        );
        lo = *hi;
    }
}

/// Map residual on the dense part of the test traces when every ground-truth track is
/// shifted in time by δ (positions taken δ later): a lag between the waypoints and the
/// sensor clock shows as a minimum away from 0.
pub(super) fn time_shift_scan(
    traces: &[Trace],
    prepared: &[Prepared],
    split: &Split,
) -> magcore::Result<()> {
    let mut line = String::from(
        "map residual (dense test samples) Mn/Mg µT rms vs ground-truth time shift δ:",
    );
    for delta in [-3.0, -2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0, 3.0] {
        let shifted = |t: &Trace| -> magcore::Result<Vec<[f64; 2]>> {
            let k = (delta * t.rate_hz) as isize;
            let n = t.len() as isize;
            let truth = t.truth("the diagnostics")?;
            Ok((0..n)
                .map(|i| truth[(i + k).clamp(0, n - 1) as usize])
                .collect())
        };
        let mut pos = Vec::new();
        let mut vals = Vec::new();
        for &i in &split.train {
            pos.extend(shifted(&traces[i])?);
            vals.extend(prepared[i].feats.iter().cloned());
        }
        let map = MagMap::build(&MagMapConfig::default(), &pos, &vals, 2)?;
        let (mut r, mut n) = ([0.0; 2], 0usize);
        for &i in &split.test {
            for (p, f) in shifted(&traces[i])?.iter().zip(&prepared[i].feats) {
                if map.weight_at(p[0], p[1]) > 10.0 {
                    for c in 0..2 {
                        r[c] += (f[c] - map.predict(p[0], p[1], c).0).powi(2);
                    }
                    n += 1;
                }
            }
        }
        let n = n.max(1) as f64;
        line += &format!(
            " δ={delta:+.1}s: {:.2}/{:.2};",
            (r[0] / n).sqrt(),
            (r[1] / n).sqrt()
        );
    }
    println!("{line}");
    Ok(())
}
