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

/// Writes `run.json` in `dir` (atomically). A folder run into again by the same command (a
/// resumed training, a sweep run in pieces) keeps the earlier invocations: `invocations`
/// lists every `{argv, started_unix_s}`, oldest first; `argv` and `started_unix_s` are this
/// one's.
pub fn write_record(
    dir: &Path,
    command: &str,
    settings: Value,
    seed: u64,
    data: Value,
) -> Result<()> {
    let argv: Vec<String> = std::env::args().collect();
    let started = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let path = dir.join("run.json");
    let mut invocations = earlier_invocations(&path, command);
    invocations.push(json!({"argv": argv, "started_unix_s": started}));
    let record = json!({
        "command": command,
        "argv": argv,
        "invocations": invocations,
        "settings": settings,
        "seed": seed,
        "versions": versions(),
        "data": data,
        "started_unix_s": started,
    });
    write_json(&path, &record)
}

/// The invocations an existing `run.json` of the same command records (one, from its `argv`,
/// for records written before `invocations` existed); none for another command, a missing
/// file or one that does not parse.
fn earlier_invocations(path: &Path, command: &str) -> Vec<Value> {
    let Some(old) = std::fs::read(path)
        .ok()
        .and_then(|b| serde_json::from_slice::<Value>(&b).ok())
        .filter(|v| v["command"] == command)
    else {
        return Vec::new();
    };
    match old["invocations"].as_array() {
        Some(list) => list.clone(),
        None => vec![json!({"argv": old["argv"], "started_unix_s": old["started_unix_s"]})],
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_folder_run_again_keeps_its_earlier_invocations() {
        let dir = tempfile::tempdir().unwrap();
        let read = || -> Value {
            serde_json::from_slice(&std::fs::read(dir.path().join("run.json")).unwrap()).unwrap()
        };
        write_record(dir.path(), "sweep", json!({}), 0, json!({})).unwrap();
        write_record(dir.path(), "sweep", json!({"sigmas": [0]}), 0, json!({})).unwrap();
        let r = read();
        let list = r["invocations"].as_array().unwrap();
        assert_eq!(list.len(), 2);
        assert_eq!(list[1]["argv"], r["argv"]);
        assert_eq!(r["settings"]["sigmas"][0], 0);
        // A record of another command starts the list again.
        write_record(dir.path(), "train", json!({}), 0, json!({})).unwrap();
        assert_eq!(read()["invocations"].as_array().unwrap().len(), 1);
        // A record from before `invocations` counts as one.
        let old = json!({"command": "sweep", "argv": ["magcli", "sweep"], "started_unix_s": 5});
        std::fs::write(dir.path().join("run.json"), old.to_string()).unwrap();
        write_record(dir.path(), "sweep", json!({}), 0, json!({})).unwrap();
        let list = read()["invocations"].as_array().unwrap().clone();
        assert_eq!(list.len(), 2);
        assert_eq!(
            list[0],
            json!({"argv": ["magcli", "sweep"], "started_unix_s": 5})
        );
    }
}
