//! `magcli train`: train a network, then report its test error beside the baselines.
use anyhow::Result;

use crate::cli::TrainArgs;
use crate::job::{TrainJob, TrainOverrides};
use crate::settings::ExperimentFile;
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
        given: ExperimentFile {
            features: a.features.clone(),
            model: a.model.clone(),
            epochs: a.epochs,
            patience: a.patience,
            min_epochs: a.min_epochs,
            schedule: a.schedule.clone(),
            val_rotation: a.val_rotation.clone(),
            train_rotation: a.train_rotation.clone(),
            redraw_rotation: a.redraw_rotation.then_some(true),
            augment: a.augment.clone(),
            seed: a.seed,
            batch_size: a.batch_size,
            lr: a.lr,
            stride: a.stride,
            decimate: a.decimate,
            ..ExperimentFile::default()
        },
    }
}
