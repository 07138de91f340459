//! Exit codes: 0 success, 2 bad usage or bad input, 1 any other failure.

/// Marks an error as the user's to fix (bad flag value, bad file): exit code 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

/// Builds an [`anyhow::Error`] that maps to exit code 2.
pub fn usage(msg: impl Into<String>) -> anyhow::Error {
    anyhow::Error::new(UsageError(msg.into()))
}

/// Exit code for an error: 2 when any cause is bad input, else 1.
pub fn code_for(err: &anyhow::Error) -> u8 {
    for cause in err.chain() {
        if cause.is::<UsageError>() || cause.is::<magcore::Error>() {
            return 2;
        }
        // Model errors are about the run directory the user named (missing, foreign,
        // corrupted, trained on other features): theirs to fix.
        if cause.is::<magnet_model::ModelError>() {
            return 2;
        }
        if cause.is::<toml::de::Error>() || cause.is::<serde_json::Error>() {
            return 2;
        }
    }
    1
}
