//! `magcli predict`: positions for every window of a data set, or for a live stream on stdin.
use std::io::{BufRead, Write};
use std::time::Instant;

use anyhow::{Context, Result};
use magnet_model::{Localizer, StreamLocator};

use crate::cli::PredictArgs;
use crate::exit::usage;

/// Runs `magcli predict`.
pub fn run(a: &PredictArgs) -> Result<()> {
    let loc = Localizer::load(&a.model)
        .with_context(|| format!("loading model {}", a.model.display()))?;
    if a.stride == 0 {
        return Err(usage("--stride must be at least 1"));
    }
    if a.stream {
        return stream(&loc, a);
    }
    if a.source.data.is_none() && a.source.building.is_none() {
        return Err(usage(
            "give --data PATH (or --building NAME) to locate, or --stream",
        ));
    }
    let loaded = crate::data::load(&a.source)?;
    let mut out = String::from("trace,t_s,x,y,x_true,y_true,error_m\n");
    let mut n = 0usize;
    for trace in &loaded.traces {
        let id = magcore::pipeline::trace_id(&trace.meta);
        let pos = loc.locate(trace, a.stride)?;
        for (t, p) in pos {
            // The truth at the window's last sample, on the trace's uniform clock.
            let i = ((t * trace.rate_hz).round() as usize).min(trace.len().saturating_sub(1));
            // A recording without ground truth leaves the truth and error cells empty.
            let truth = match trace.pos_m.as_deref().and_then(|v| v.get(i)) {
                Some(&tr) => {
                    let e = magcore::geometry::distance(p, tr);
                    format!("{:.3},{:.3},{e:.3}", tr[0], tr[1])
                }
                None => ",,".to_string(),
            };
            out.push_str(&format!("{id},{t:.3},{:.3},{:.3},{truth}\n", p[0], p[1]));
            n += 1;
        }
    }
    match &a.out {
        Some(p) => {
            magcore::durable::write_atomic(p, out.as_bytes())?;
            eprintln!("{n} positions -> {}", p.display());
        }
        None => print!("{out}"),
    }
    Ok(())
}

/// Streaming: stdin rows `t,mx,my,mz,ax,ay,az[,gx,gy,gz]` (a header line is skipped); a
/// position row `t_s,x,y` is written and flushed as soon as one is due.
fn stream(loc: &Localizer, a: &PredictArgs) -> Result<()> {
    let mut s = StreamLocator::new(loc, a.stride)?;
    let stdin = std::io::stdin();
    let mut w: Box<dyn Write> = match &a.out {
        Some(p) => Box::new(std::io::BufWriter::new(
            std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?,
        )),
        None => Box::new(std::io::stdout().lock()),
    };
    writeln!(w, "t_s,x,y")?;
    let (mut samples, mut busy) = (0u64, 0.0f64);
    for (i, line) in stdin.lock().lines().enumerate() {
        let line = line.context("reading stdin")?;
        let line = line.trim();
        if line.is_empty()
            || line.starts_with('#')
            || (i == 0 && line.starts_with(|c: char| c.is_ascii_alphabetic()))
        {
            continue;
        }
        let v: Vec<f64> = line
            .split([',', ' ', '\t', ';'])
            .filter(|f| !f.is_empty())
            .map(|f| f.parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| {
                usage(format!(
                    "stdin:{}: expected numbers t,mx,my,mz,ax,ay,az[,gx,gy,gz], found {line:?}",
                    i + 1
                ))
            })?;
        if v.len() != 7 && v.len() != 10 {
            return Err(usage(format!(
                "stdin:{}: expected 7 or 10 columns (t,mx,my,mz,ax,ay,az[,gx,gy,gz]), found {}",
                i + 1,
                v.len()
            )));
        }
        let gyro = (v.len() == 10).then(|| [v[7], v[8], v[9]]);
        let t0 = Instant::now();
        let r = s.push(&magcore::features::ImuSample {
            t_s: v[0],
            mag_ut: [v[1], v[2], v[3]],
            acc_ms2: [v[4], v[5], v[6]],
            gyro_rads: gyro,
        })?;
        busy += t0.elapsed().as_secs_f64();
        samples += 1;
        for f in r {
            writeln!(w, "{:.3},{:.3},{:.3}", f.t_s, f.pos_m[0], f.pos_m[1])?;
        }
        if !r.is_empty() {
            w.flush()?;
        }
    }
    if samples > 0 {
        eprintln!(
            "{samples} samples, {:.1} µs of compute per sample on average",
            busy / samples as f64 * 1e6
        );
    }
    Ok(())
}
