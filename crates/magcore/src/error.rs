//! The one error type of magcore: every variant says where (file, line) and what was expected.
use std::path::PathBuf;

/// Errors of magcore. Reader errors carry the file and, where there is one, the line.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A line of a text file did not parse.
    #[error("{path}:{line}: expected {expected}, found {found:?}")]
    Parse {
        /// File being read.
        path: PathBuf,
        /// 1-based line number.
        line: u64,
        /// What the reader expected at this place.
        expected: String,
        /// The offending text (shortened).
        found: String,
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
    /// The data parsed but make no sense (units, too short, missing stream, ...).
    #[error("{}{message}", path_prefix(.path))]
    Data {
        /// File or directory the data came from (may be empty for in-memory data).
        path: PathBuf,
        /// What is wrong and how to fix it.
        message: String,
    },
    /// A configuration value is invalid.
    #[error("invalid setting `{key}`: {message}")]
    Config {
        /// The key (dotted path) of the setting.
        key: String,
        /// What is wrong and what is allowed.
        message: String,
    },
}

impl Error {
    /// Shortens a piece of input for an error message (at most 60 characters).
    pub(crate) fn snippet(s: &str) -> String {
        let mut out: String = s.chars().take(60).collect();
        if s.chars().count() > 60 {
            out.push('…');
        }
        out
    }

    /// Builds a [`Error::Parse`].
    pub fn parse(
        path: impl Into<PathBuf>,
        line: u64,
        expected: impl Into<String>,
        found: &str,
    ) -> Self {
        Error::Parse {
            path: path.into(),
            line,
            expected: expected.into(),
            found: Self::snippet(found),
        }
    }

    /// Builds a [`Error::Data`].
    pub fn data(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Error::Data {
            path: path.into(),
            message: message.into(),
        }
    }

    /// Builds a [`Error::Io`].
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }

    /// Builds a [`Error::Config`].
    pub fn config(key: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Config {
            key: key.into(),
            message: message.into(),
        }
    }
}

/// `"PATH: "`, or nothing for in-memory data (an empty path).
fn path_prefix(path: &std::path::Path) -> String {
    if path.as_os_str().is_empty() {
        String::new()
    } else {
        format!("{}: ", path.display())
    }
}

/// Result alias of magcore.
pub type Result<T, E = Error> = std::result::Result<T, E>;

#[cfg(test)]
mod tests {
    use super::Error;

    #[test]
    fn data_errors_name_their_file_and_only_then_a_colon() {
        assert_eq!(
            Error::data("a/b.txt", "too short").to_string(),
            "a/b.txt: too short"
        );
        assert_eq!(Error::data("", "no windows").to_string(), "no windows");
    }
}
