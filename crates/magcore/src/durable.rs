//! The one way the workspace writes a file: durable and atomic.
//!
//! [`write_atomic`] writes to a temporary file in the target's own directory, fsyncs it,
//! renames it over the target and fsyncs the directory, so after a crash or power cut a
//! reader finds either the old file or the complete new one, never a truncated file, and a
//! file that names another (meta.json naming its weights) is never durable before the
//! file it names. [`write_json`] is the one JSON writer (pretty, trailing newline).
//!
//! ```
//! let dir = tempfile::tempdir()?;
//! let path = dir.path().join("a").join("run.json");
//! magcore::durable::write_json(&path, &serde_json::json!({ "mae_m": 0.21 }))?;
//! let text = std::fs::read_to_string(&path)?;
//! assert!(text.ends_with("}\n"));
//! // No temporary file is left next to it.
//! assert_eq!(std::fs::read_dir(path.parent().unwrap())?.count(), 1);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
use std::io::Write as _;
use std::path::Path;

use crate::error::{Error, Result};

/// Writes `bytes` to `path` atomically and durably (creating the parent folders).
///
/// A temporary `.NAME.tmpPID` in the same folder is written and fsynced, renamed over
/// `path`, then the folder is fsynced so the rename itself survives a power cut. On error
/// the temporary file is removed and `path` keeps its previous content.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    let res = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = res {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::io(path, e));
    }
    sync_dir(dir).map_err(|e| Error::io(dir, e))
}

/// Serializes `value` as pretty JSON (with a trailing newline) into `path`, atomically.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    let mut bytes = serde_json::to_vec_pretty(value)
        .map_err(|e| Error::data(path, format!("cannot serialize JSON: {e}")))?;
    bytes.push(b'\n');
    write_atomic(path, &bytes)
}

/// Replaces the directory `dir` by the fully written directory `staged` (files written
/// with [`write_atomic`]): the current `dir` is first renamed to `old`, then `staged` to
/// `dir`, then `old` is removed, and the parent is fsynced. A crash leaves either `dir`
/// complete, or `old` complete and `dir` absent; readers that fall back to `old` never
/// see a mixture.
pub fn replace_dir(staged: &Path, dir: &Path, old: &Path) -> Result<()> {
    if dir.exists() {
        if old.exists() {
            std::fs::remove_dir_all(old).map_err(|e| Error::io(old, e))?;
        }
        std::fs::rename(dir, old).map_err(|e| Error::io(dir, e))?;
    }
    std::fs::rename(staged, dir).map_err(|e| Error::io(dir, e))?;
    if old.exists() {
        std::fs::remove_dir_all(old).map_err(|e| Error::io(old, e))?;
    }
    let parent = dir
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    sync_dir(parent).map_err(|e| Error::io(parent, e))
}

/// Fsyncs a directory so a rename inside it is durable (a no-op where directories cannot
/// be opened as files, as on Windows).
fn sync_dir(dir: &Path) -> std::io::Result<()> {
    #[cfg(unix)]
    {
        std::fs::File::open(dir)?.sync_all()
    }
    #[cfg(not(unix))]
    {
        let _ = dir;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replaces_content_and_leaves_no_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("w.bin");
        write_atomic(&p, b"first").unwrap();
        write_atomic(&p, b"second").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"second");
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("w.bin")]);
    }

    #[test]
    fn a_failed_write_keeps_the_old_file_and_cleans_up() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("target");
        // A directory in the way: the rename fails.
        std::fs::create_dir(&p).unwrap();
        std::fs::write(p.join("inner"), b"x").unwrap();
        let err = write_atomic(&p, b"new").unwrap_err();
        assert!(err.to_string().contains("target"), "{err}");
        assert!(p.is_dir());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn json_is_pretty_with_a_newline() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.json");
        write_json(&p, &serde_json::json!({"a": [1, 2]})).unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(text.contains("\n  \"a\""), "{text}");
        assert!(text.ends_with("}\n"));
    }
}
