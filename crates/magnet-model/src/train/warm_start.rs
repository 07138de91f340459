//! Warm starts ([`TrainConfig::init_from`](super::TrainConfig::init_from)): a training that
//! begins from a finished run's weights and keeps its normalizer, instead of a seeded
//! initialization and a normalizer fitted on its own training traces.
use std::path::Path;

use magcore::normalize::Normalizer;
use magcore::pipeline::Pipeline;
use magcore::window::SequenceSet;

use super::config::ValidTrainConfig;
use crate::artifact;
use crate::error::{ModelError, Result};
use crate::network::NetworkConfig;

/// Where a training of `network` begins: the weights of `p.init_from` (burnpack bytes) and
/// its normalizer, or no weights (a seeded initialization) and a normalizer fitted on
/// `train_set`.
pub(super) fn starting_point(
    p: &ValidTrainConfig,
    network: &NetworkConfig,
    pipeline: &Pipeline,
    train_set: &SequenceSet,
) -> Result<(Option<Vec<u8>>, Normalizer)> {
    match &p.init_from {
        Some(dir) => {
            let (w, nz) = warm_start(dir, network, pipeline, p.window.len)?;
            Ok((Some(w), nz))
        }
        None => {
            let train_ids: Vec<usize> = (0..train_set.len()).collect();
            Ok((None, Normalizer::fit(train_set, &train_ids)?))
        }
    }
}

/// The finished run a warm start begins from: its weights and normalizer, checked against
/// the network and pipeline of this run.
fn warm_start(
    dir: &Path,
    network: &NetworkConfig,
    pipeline: &Pipeline,
    len: usize,
) -> Result<(Vec<u8>, Normalizer)> {
    let art = artifact::load(dir)?;
    let c = &art.config;
    let bad = |what: String| {
        ModelError::Input(format!(
            "init_from {}: {what}; a warm start needs the network and features of this run",
            dir.display()
        ))
    };
    if c.network != *network {
        return Err(bad(format!(
            "its network (`{}`, {} input channels) differs from this run's ({} input channels)",
            c.arch,
            c.network.in_channels(),
            network.in_channels()
        )));
    }
    if c.pipeline != *pipeline {
        return Err(bad(format!(
            "its pipeline is {:?}, this run's {pipeline:?}",
            c.pipeline
        )));
    }
    if c.window.len != len {
        return Err(bad(format!(
            "its windows are {} samples, this run's {len}",
            c.window.len
        )));
    }
    Ok((artifact::weights_bytes(&art.network)?, c.normalizer.clone()))
}
