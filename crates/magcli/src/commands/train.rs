//! `magcli train`: train a network, then report its test error beside the baselines.
use anyhow::Result;

use crate::cli::TrainArgs;
use crate::job::{TrainJob, TrainOverrides};
use crate::training;

/// Runs `magcli train`.
pub fn run(a: &TrainArgs) -> Result<()> {
    let outcome = match &a.resume {
        Some(dir) => {
            let mut job = TrainJob::read(dir, "--resume")?;
            job.train.resume = true;
            training::run_job(&job, Some(dir), a.json)?
        }
        None => training::run_job(&TrainJob::resolve(&overrides(a))?, a.out.as_deref(), a.json)?,
    };
    if a.json {
        println!("{}", serde_json::to_string(&outcome)?);
    }
    Ok(())
}

/// The settings the flags give.
fn overrides(a: &TrainArgs) -> TrainOverrides {
    TrainOverrides {
        source: a.source.clone(),
        config: a.config.clone(),
        given: a.settings.clone(),
    }
}
