//! Resolves `--building NAME | --data PATH` into traces: synthetic presets (generated once and
//! cached), MagPIE / ILC / CSV readers, or a `magcli prep` cache.
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use magcore::Trace;
use magcore::io::{self, Format, ReadOptions, ReadReport};
use magcore::synth::{self, Preset};
use sha2::{Digest, Sha256};

use crate::exit::usage;

/// MagPIE buildings selectable with `--building` when `--data` points to a MagPIE copy.
pub const MAGPIE_BUILDINGS: [&str; 3] = ["csl", "talbot", "loomis"];
/// File that marks a `magcli prep` cache folder.
pub const PREP_MARKER: &str = "prep.json";

/// Traces plus where they came from.
pub struct Loaded {
    /// The traces.
    pub traces: Vec<Trace>,
    /// A short label for run names: the building or the data folder's name.
    pub label: String,
    /// Dataset kind: synth, magpie, ilc20, csv.
    pub dataset: String,
    /// SHA-256 of the traces' cache serialisation: the data fingerprint of run records.
    pub fingerprint: String,
    /// What the reader warned about or repaired.
    pub report: ReadReport,
    /// A split manifest that came with the data (a prep cache).
    pub manifest: Option<PathBuf>,
}

/// The default folder of generated data: `$MAGLOC_DATA_DIR` or `data/cache`.
pub fn data_dir(flag: Option<&Path>) -> PathBuf {
    flag.map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("data/cache"))
}

/// Parses a `--format` value.
pub fn format(s: &str) -> Result<Format> {
    s.parse::<Format>()
        .map_err(|e| usage(format!("--format: {e}")))
}

/// Generates (or reads from the cache) a synthetic preset's traces, with their fingerprint
/// (the SHA-256 of the cache bytes, the same as [`fingerprint`] of the traces).
pub fn synth_traces(name: &str, seed: Option<u64>, dir: &Path) -> Result<(Vec<Trace>, String)> {
    let preset = Preset::from_name(name).map_err(|e| usage(format!("--building: {e}")))?;
    let seed = seed.unwrap_or_else(|| preset.default_seed());
    let file = dir.join(format!(
        "{name}-seed{seed}-gen{}.trc",
        synth::GENERATOR_VERSION
    ));
    if let Ok(bytes) = std::fs::read(&file) {
        match magcore::cache::from_bytes(&bytes, &file) {
            Ok(t) => return Ok((t, hex(&Sha256::digest(&bytes)))),
            Err(e) => {
                tracing::warn!(file = %file.display(), error = %e, "ignoring unreadable cache, regenerating")
            }
        }
    }
    let pb = crate::progress::spinner(&format!("generating {name}"));
    let data =
        synth::generate(&preset.config(), seed).with_context(|| format!("generating {name}"))?;
    pb.finish_and_clear();
    // Return what the cache holds (sensor streams in f32), so a first run and a later run
    // reading the cache see identical data (resume and sweeps compare it).
    let bytes = magcore::cache::to_bytes(&data.traces)?;
    if let Err(e) = magcore::durable::write_atomic(&file, &bytes) {
        tracing::warn!(file = %file.display(), error = %e, "could not cache the generated traces");
    }
    Ok((
        magcore::cache::from_bytes(&bytes, &file)?,
        hex(&Sha256::digest(&bytes)),
    ))
}

/// Loads the data named by the flags.
pub fn load(
    building: Option<&str>,
    data: Option<&Path>,
    fmt: &str,
    dir: Option<&Path>,
) -> Result<Loaded> {
    let fmt = format(fmt)?;
    match (building, data) {
        (Some(b), None) => {
            if MAGPIE_BUILDINGS.contains(&b) {
                return Err(usage(format!(
                    "--building {b} is a MagPIE building: also give --data PATH to your MagPIE copy \
                     (it cannot be downloaded here), or use a synthetic preset: sim-csl, sim-talbot, sim-loomis"
                )));
            }
            let (traces, fingerprint) = synth_traces(b, None, &data_dir(dir))?;
            Ok(Loaded {
                traces,
                label: b.to_string(),
                dataset: "synth".into(),
                fingerprint,
                report: ReadReport::default(),
                manifest: None,
            })
        }
        (b, Some(path)) => {
            if !path.exists() {
                return Err(usage(format!(
                    "--data {}: no such file or directory",
                    path.display()
                )));
            }
            if path.join(PREP_MARKER).exists() {
                let traces = magcore::cache::read_traces(&path.join("traces.trc"))?;
                let manifest = path.join("split.json");
                let label = label_of(path);
                let dataset = traces
                    .first()
                    .map(|t| t.meta.dataset.clone())
                    .unwrap_or_default();
                return finish(
                    traces,
                    label,
                    dataset,
                    ReadReport::default(),
                    manifest.exists().then_some(manifest),
                );
            }
            let pb = crate::progress::spinner(&format!("reading {}", path.display()));
            let opts = ReadOptions {
                format: fmt,
                ..ReadOptions::default()
            };
            let set =
                io::read(path, &opts).with_context(|| format!("reading {}", path.display()))?;
            pb.finish_and_clear();
            let mut traces = set.traces;
            let mut label = label_of(path);
            if let Some(b) = b {
                traces.retain(|t| t.meta.building.eq_ignore_ascii_case(b));
                if traces.is_empty() {
                    return Err(usage(format!(
                        "--building {b}: no trace of that building in {}",
                        path.display()
                    )));
                }
                label = b.to_string();
            }
            if traces.is_empty() {
                return Err(usage(format!("{}: no usable trace found", path.display())));
            }
            let dataset = traces
                .first()
                .map(|t| t.meta.dataset.clone())
                .unwrap_or_default();
            finish(traces, label, dataset, set.report, None)
        }
        (None, None) => Err(usage("give --building NAME or --data PATH")),
    }
}

fn label_of(path: &Path) -> String {
    let canon = path.canonicalize().unwrap_or_else(|_| path.to_path_buf());
    canon
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "data".into())
}

fn finish(
    traces: Vec<Trace>,
    label: String,
    dataset: String,
    report: ReadReport,
    manifest: Option<PathBuf>,
) -> Result<Loaded> {
    let fingerprint = fingerprint(&traces)?;
    Ok(Loaded {
        traces,
        label,
        dataset,
        fingerprint,
        report,
        manifest,
    })
}

/// SHA-256 (hex) of the traces' compact serialisation.
pub fn fingerprint(traces: &[Trace]) -> Result<String> {
    let bytes = magcore::cache::to_bytes(traces)?;
    Ok(hex(&Sha256::digest(&bytes)))
}

/// Lower-case hex of bytes.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}
