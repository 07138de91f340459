//! Localizes a recording without ground truth, as a service would: load a run directory
//! written by `magcli train`, read a CSV recording (`t,mx,my,mz,ax,ay,az[,gx,gy,gz]`, no
//! `x,y`), print one position per second with its uncertainty where the run has one.
//!
//! ```text
//! cargo run --release -p magnet-model --example locate_recording -- runs/sim-csl-paths-inv-s-seed0 walk.csv
//! ```
//!
//! The same positions as `magcli predict --model RUN --data walk.csv --stride 50`.
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use magcore::io::{self, ReadOptions};
use magnet_model::Localizer;

fn main() -> ExitCode {
    let args: Vec<PathBuf> = std::env::args_os().skip(1).map(PathBuf::from).collect();
    let [run, recording] = args.as_slice() else {
        eprintln!("usage: locate_recording RUN_DIR RECORDING.csv");
        return ExitCode::from(2);
    };
    match locate(run, recording) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}

fn locate(run: &Path, recording: &Path) -> Result<(), Box<dyn std::error::Error>> {
    let loc = Localizer::load(run)?;
    let data = io::read(recording, &ReadOptions::default())?;
    // One position per second of the 50 Hz clock the reader resampled to.
    let stride = 50;
    println!("trace,t_s,x,y,sd_x,sd_y");
    for trace in &data.traces {
        let id = magcore::pipeline::trace_id(&trace.meta);
        if loc.uncertainty().is_some() {
            for fix in loc.locate_estimates(trace, stride)? {
                let [x, y] = fix.pos_m;
                let [[vx, _], [_, vy]] = fix.cov_m2.unwrap_or([[f64::NAN; 2]; 2]);
                println!(
                    "{id},{:.3},{x:.3},{y:.3},{:.3},{:.3}",
                    fix.t_s,
                    vx.sqrt(),
                    vy.sqrt()
                );
            }
        } else {
            for (t, [x, y]) in loc.locate(trace, stride)? {
                println!("{id},{t:.3},{x:.3},{y:.3},,");
            }
        }
    }
    Ok(())
}
