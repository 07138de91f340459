//! Run records: every command that produces results writes `run.json` (resolved settings,
//! seed, versions, git commit, data fingerprint) and appends to `log.txt` in its folder.
use std::io::Write;
use std::path::Path;

use anyhow::{Context, Result};
use serde_json::{Value, json};

/// Git commit of the working directory, when git and a repository are there.
pub fn git_commit() -> Option<String> {
    let out = std::process::Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// The versions block of run records.
pub fn versions() -> Value {
    json!({
        "magcli": env!("CARGO_PKG_VERSION"),
        "burn": "0.22.1",
        "git_commit": git_commit(),
    })
}

/// Writes `run.json` in `dir` (atomically).
pub fn write_record(
    dir: &Path,
    command: &str,
    settings: Value,
    seed: u64,
    data: Value,
) -> Result<()> {
    let record = json!({
        "command": command,
        "argv": std::env::args().collect::<Vec<_>>(),
        "settings": settings,
        "seed": seed,
        "versions": versions(),
        "data": data,
        "started_unix_s": std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0),
    });
    write_json(&dir.join("run.json"), &record)
}

/// Writes pretty JSON atomically.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    magcore::durable::write_json(path, value).with_context(|| format!("writing {}", path.display()))
}

/// Appends a line to `dir/log.txt` (best effort: a log line never fails a run).
pub fn log(dir: &Path, line: &str) {
    if let Ok(mut f) = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(dir.join("log.txt"))
    {
        let _ = writeln!(f, "{line}");
    }
}
