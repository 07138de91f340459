//! Streams a recording one sample at a time, as a phone delivering 100 Hz would: load a run
//! directory written by `magcli train`, read a recording (CSV, MagPIE or ILC; with or without
//! ground truth), replay it at `--rate` Hz (the reader's 50 Hz clock upsampled by linear
//! interpolation, or kept at 50), and print each fix as it falls due.
//!
//! ```text
//! cargo run --release -p magnet-model --example stream_100hz -- RUN_DIR walk.csv 100 > fixes-100.csv
//! cargo run --release -p magnet-model --example stream_100hz -- RUN_DIR walk.csv 50 > fixes-50.csv
//! ```
//!
//! The two runs give the same fixes up to the resampling (docs/results.md, "Streaming").
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use magcore::features::ImuSample;
use magcore::io::{self, ReadOptions};
use magnet_model::{Localizer, StreamLocator};

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (run, recording, rate) = match args.as_slice() {
        [run, rec] => (PathBuf::from(run), PathBuf::from(rec), 100.0),
        [run, rec, rate] => match rate.parse::<f64>() {
            Ok(r) if r >= 50.0 && r.is_finite() => (PathBuf::from(run), PathBuf::from(rec), r),
            _ => {
                eprintln!("RATE must be a number of at least 50 (Hz), not {rate:?}");
                return ExitCode::from(2);
            }
        },
        _ => {
            eprintln!("usage: stream_100hz RUN_DIR RECORDING [RATE_HZ, default 100]");
            return ExitCode::from(2);
        }
    };
    match replay(&run, &recording, rate) {
        Ok(n) => {
            eprintln!("{n} fixes");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}

/// Replays every trace of `recording` at `rate` Hz into a stream over the model; prints
/// `trace,t_s,x,y` per fix and returns how many.
fn replay(run: &Path, recording: &Path, rate: f64) -> Result<usize, Box<dyn std::error::Error>> {
    let loc = Localizer::load(run)?;
    let data = io::read(recording, &ReadOptions::default())?;
    println!("trace,t_s,x,y");
    let mut n = 0;
    for trace in &data.traces {
        let id = magcore::pipeline::trace_id(&trace.meta);
        // A fix every second of the model's 50 Hz clock.
        let mut stream = StreamLocator::new(&loc, 50)?;
        let (t0, t1) = (trace.t_s[0], trace.t_s[trace.len() - 1]);
        let steps = ((t1 - t0) * rate).floor() as usize;
        for k in 0..=steps {
            let t = t0 + k as f64 / rate;
            // The recording at `t`, linear between its 50 Hz samples.
            let x = (t - t0) * trace.rate_hz;
            let (i, f) = (x.floor() as usize, x - x.floor());
            let j = (i + 1).min(trace.len() - 1);
            let lerp = |a: &[f64], b: &[f64]| -> [f64; 3] {
                std::array::from_fn(|c| a[c] + (b[c] - a[c]) * f)
            };
            let sample = ImuSample {
                t_s: t,
                mag_ut: lerp(trace.mag_ut[i].as_slice(), trace.mag_ut[j].as_slice()),
                acc_ms2: lerp(trace.acc_ms2[i].as_slice(), trace.acc_ms2[j].as_slice()),
                gyro_rads: trace
                    .gyro_rads
                    .as_ref()
                    .map(|g| lerp(g[i].as_slice(), g[j].as_slice())),
            };
            for fix in stream.push(&sample)? {
                println!(
                    "{id},{:.3},{:.4},{:.4}",
                    fix.t_s, fix.pos_m[0], fix.pos_m[1]
                );
                n += 1;
            }
        }
    }
    Ok(n)
}
