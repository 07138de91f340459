//! [`ModelError`]: the one error type of magnet-model; each variant names the file or setting.
use std::path::PathBuf;

/// Errors of training, artifact loading and inference.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// A training or network setting is invalid.
    #[error("invalid setting `{key}`: {message}")]
    Config {
        /// The key (dotted path) of the setting.
        key: String,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// A file could not be read or written.
    #[error("cannot access {path}: {source}")]
    Io {
        /// File or directory.
        path: PathBuf,
        /// Underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A run directory was written by a different artifact format.
    #[error("run dir {path} has format version {found}, this build reads {expected}")]
    FormatVersion {
        /// The run directory.
        path: PathBuf,
        /// Version found in its meta.json.
        found: u32,
        /// Version this build reads.
        expected: u32,
    },
    /// The weights file does not match the checksum recorded in meta.json.
    #[error(
        "{path}: weights checksum mismatch: file corrupted or truncated (expected sha256 {expected}, found {found})"
    )]
    Checksum {
        /// The weights file.
        path: PathBuf,
        /// Checksum recorded in meta.json.
        expected: String,
        /// Checksum of the file on disk.
        found: String,
    },
    /// A JSON file (config, meta, checkpoint state) does not parse.
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// burn could not read or apply a weights / optimizer record.
    #[error("{path}: cannot load burn record: {message}")]
    Record {
        /// The file.
        path: PathBuf,
        /// burn's message.
        message: String,
    },
    /// The model expects other input features than the caller provides.
    #[error(
        "feature mismatch: model was trained on `{model}` features ({model_channels} channels), input is `{input}` ({input_channels} channels)"
    )]
    FeatureMismatch {
        /// Features the model was trained on.
        model: String,
        /// Channels of the model input.
        model_channels: usize,
        /// Features of the input.
        input: String,
        /// Channels of the input.
        input_channels: usize,
    },
    /// Input data do not fit the model (shape, length, empty set).
    #[error("{0}")]
    Input(String),
    /// The network could not be exported to ONNX (feature `onnx`).
    #[error("ONNX export failed: {0}")]
    Export(String),
    /// An error from magcore (features, windows, normalization, pipeline).
    #[error(transparent)]
    Core(#[from] magcore::Error),
}

impl ModelError {
    /// Builds a [`ModelError::Config`].
    pub fn config(key: impl Into<String>, message: impl Into<String>) -> Self {
        ModelError::Config {
            key: key.into(),
            message: message.into(),
        }
    }

    /// Builds a [`ModelError::Io`].
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        ModelError::Io {
            path: path.into(),
            source,
        }
    }

    /// Builds a [`ModelError::Parse`].
    pub fn parse(path: impl Into<PathBuf>, message: impl std::fmt::Display) -> Self {
        ModelError::Parse {
            path: path.into(),
            message: message.to_string(),
        }
    }

    /// Builds a [`ModelError::Record`].
    pub fn record(path: impl Into<PathBuf>, message: impl std::fmt::Display) -> Self {
        ModelError::Record {
            path: path.into(),
            message: message.to_string(),
        }
    }
}

/// Result alias of magnet-model.
pub type Result<T, E = ModelError> = std::result::Result<T, E>;
