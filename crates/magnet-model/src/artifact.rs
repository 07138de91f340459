//! Run directories: `config.json` (network, pipeline, window, normalizer), `weights.bpk`
//! (burnpack) and `meta.json` (format version, weights checksum, seed, version).
//!
//! Writes are atomic per file (`*.tmp` then rename) and `meta.json` is written last as the
//! commit marker: a directory without it (or with a stale one) never loads silently, since
//! the checksum in `meta.json` must match `weights.bpk`.
use std::path::Path;

use burn::module::Module;
use burn::prelude::Device;
use burn::store::ModuleRecord;
use burn::tensor::Bytes;
use magcore::normalize::Normalizer;
use magcore::pipeline::Pipeline;
use magcore::window::WindowConfig;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::error::{ModelError, Result};
use crate::network::{Arch, Network, NetworkConfig};

/// Artifact format this build writes and reads.
pub const FORMAT_VERSION: u32 = 1;
/// File name of the configuration.
pub const CONFIG_FILE: &str = "config.json";
/// File name of the weights.
pub const WEIGHTS_FILE: &str = "weights.bpk";
/// File name of the metadata (commit marker).
pub const META_FILE: &str = "meta.json";

/// Everything needed to rebuild the network and the feature pipeline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArtifactConfig {
    /// Architecture the network was built from.
    pub arch: Arch,
    /// Input channels of the network.
    pub in_channels: usize,
    /// The network (layer table included).
    pub network: NetworkConfig,
    /// Feature pipeline (features, gravity estimator, rotation mode).
    pub pipeline: Pipeline,
    /// Window length and stride used in training.
    pub window: WindowConfig,
    /// Feature and position normalization fitted on the training traces.
    pub normalizer: Normalizer,
}

/// Contents of `meta.json`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Meta {
    /// Artifact format ([`FORMAT_VERSION`]).
    pub format_version: u32,
    /// Lower-case hex SHA-256 of `weights.bpk`.
    pub sha256_weights: String,
    /// Training seed.
    pub seed: u64,
    /// Version of magnet-model that wrote the run.
    pub magloc_version: String,
}

/// Lower-case hex SHA-256 of `bytes`.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Serializes `value` as pretty JSON into `path`, atomically and durably.
pub(crate) fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    Ok(magcore::durable::write_json(path, value)?)
}

/// Reads and parses a JSON file.
pub(crate) fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let bytes = std::fs::read(path).map_err(|e| ModelError::io(path, e))?;
    serde_json::from_slice(&bytes).map_err(|e| ModelError::parse(path, e))
}

/// The burnpack bytes of `net`'s parameters.
pub fn weights_bytes(net: &Network) -> Result<Vec<u8>> {
    let bytes = net
        .clone()
        .into_record()
        .into_bytes()
        .map_err(|e| ModelError::record("<memory>", e))?;
    Ok(bytes.to_vec())
}

/// Builds `cfg` on `device` and loads burnpack `bytes` into it (`what` names the source).
pub fn network_from_bytes(
    cfg: &NetworkConfig,
    bytes: &[u8],
    device: &Device,
    what: &Path,
) -> Result<Network> {
    // Cast to the network's own (f32) dtypes: with burn's default policy a record that
    // declares an integer dtype for a float parameter panics inside burn (found by the
    // `artifact` fuzz target) instead of returning an error.
    let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(bytes.to_vec()))
        .map_err(|e| ModelError::record(what, e))?
        .cast_to_module_dtype();
    cfg.init(device)
        .try_load_record(record)
        .map_err(|e| ModelError::record(what, e))
}

/// Removes `path`; a file that is not there is no error.
pub(crate) fn remove_if_present(path: &Path) -> Result<()> {
    match std::fs::remove_file(path) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(ModelError::io(path, e)),
    }
}

/// Writes a run directory: weights and config first, `meta.json` last.
pub fn save(dir: &Path, config: &ArtifactConfig, weights: &[u8], seed: u64) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| ModelError::io(dir, e))?;
    let meta_path = dir.join(META_FILE);
    remove_if_present(&meta_path)?;
    magcore::durable::write_atomic(&dir.join(WEIGHTS_FILE), weights)?;
    write_json(&dir.join(CONFIG_FILE), config)?;
    let meta = Meta {
        format_version: FORMAT_VERSION,
        sha256_weights: sha256_hex(weights),
        seed,
        magloc_version: env!("CARGO_PKG_VERSION").to_string(),
    };
    write_json(&meta_path, &meta)
}

/// A loaded run directory.
#[derive(Debug)]
pub struct Artifact {
    /// The configuration.
    pub config: ArtifactConfig,
    /// The metadata.
    pub meta: Meta,
    /// The network with its trained weights (plain CPU device, no autodiff).
    pub network: Network,
}

/// Loads a run directory, checking format version, weights checksum and config.
pub fn load(dir: &Path) -> Result<Artifact> {
    let meta_path = dir.join(META_FILE);
    if !meta_path.exists() {
        return Err(ModelError::parse(
            &meta_path,
            "missing: not a finished run directory (training interrupted before the model was written?)",
        ));
    }
    let raw: serde_json::Value = read_json(&meta_path)?;
    let found = raw
        .get("format_version")
        .and_then(serde_json::Value::as_u64);
    match found {
        Some(v) if v == u64::from(FORMAT_VERSION) => {}
        Some(v) => {
            return Err(ModelError::FormatVersion {
                path: dir.to_path_buf(),
                found: u32::try_from(v).unwrap_or(u32::MAX),
                expected: FORMAT_VERSION,
            });
        }
        None => return Err(ModelError::parse(&meta_path, "no integer `format_version`")),
    }
    let meta: Meta = serde_json::from_value(raw).map_err(|e| ModelError::parse(&meta_path, e))?;
    let weights_path = dir.join(WEIGHTS_FILE);
    let weights = std::fs::read(&weights_path).map_err(|e| ModelError::io(&weights_path, e))?;
    let sum = sha256_hex(&weights);
    if sum != meta.sha256_weights {
        return Err(ModelError::Checksum {
            path: weights_path,
            expected: meta.sha256_weights,
            found: sum,
        });
    }
    let config_path = dir.join(CONFIG_FILE);
    let config: ArtifactConfig = read_json(&config_path)?;
    config.network.check()?;
    if config.network.in_channels() != config.in_channels
        || config.pipeline.features.channels() != config.in_channels
        || config.normalizer.feat_mean.len() != config.in_channels
    {
        return Err(ModelError::parse(
            &config_path,
            format!(
                "inconsistent channels: in_channels {}, network {}, features `{}` ({}), normalizer {}",
                config.in_channels,
                config.network.in_channels(),
                config.pipeline.features,
                config.pipeline.features.channels(),
                config.normalizer.feat_mean.len()
            ),
        ));
    }
    let network = network_from_bytes(&config.network, &weights, &Device::flex(), &weights_path)?;
    Ok(Artifact {
        config,
        meta,
        network,
    })
}
