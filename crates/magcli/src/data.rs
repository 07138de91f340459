//! Resolves `--building NAME | --data PATH` ([`DataArgs`]) into traces: synthetic presets
//! (generated once and cached), a MagPIE building in the default MagPIE folder
//! ([`magpie_dir`]), MagPIE / ILC / CSV readers, or a `magcli prep` cache.
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use magcore::io::{self, Format, ReadOptions, ReadReport};
use magcore::split::{Split, SplitSpec};
use magcore::synth::{self, Preset};
use magcore::{DatasetKind, Trace};
use sha2::{Digest, Sha256};

use crate::cli::DataArgs;
use crate::exit::usage;

/// MagPIE buildings selectable with `--building` (in `--data` or the MagPIE folder).
pub const MAGPIE_BUILDINGS: [&str; 3] = ["csl", "talbot", "loomis"];
/// File that marks a `magcli prep` cache folder.
pub const PREP_MARKER: &str = "prep.json";

/// Traces plus where they came from.
pub struct Loaded {
    /// The traces.
    pub traces: Vec<Trace>,
    /// A short label for run names: the building or the data folder's name.
    pub label: String,
    /// The data set of the traces (`None` when there are none).
    pub dataset: Option<DatasetKind>,
    /// SHA-256 of the traces' cache serialization: the data fingerprint of run records.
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
    let config = preset.config();
    // The preset's settings are part of the name: a preset whose settings change (the survey
    // minutes, say) must not read the traces an older build cached under the same name.
    let settings = serde_json::to_vec(&config).context("serializing the preset's settings")?;
    let tag = hex(&Sha256::digest(&settings)[..4]);
    let file = dir.join(format!(
        "{name}-seed{seed}-gen{}-{tag}.trc",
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
    let data = synth::generate(&config, seed).with_context(|| format!("generating {name}"))?;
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

/// The default folder of MagPIE copies, relative to the current directory.
pub const MAGPIE_DIR: &str = "data/magpie";

/// The folder where `--building csl|talbot|loomis` without `--data` looks:
/// `--magpie-dir` / `$MAGLOC_MAGPIE_DIR`, else [`MAGPIE_DIR`].
pub fn magpie_dir(flag: Option<&Path>) -> PathBuf {
    flag.map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from(MAGPIE_DIR))
}

/// The MagPIE copy holding `building` (one of [`MAGPIE_BUILDINGS`]) in the MagPIE folder
/// ([`magpie_dir`]): the folder itself when it, or a folder right below it, has the
/// building in its name (as the MagPIE reader infers buildings). Otherwise a usage error
/// saying where to put the data and what else to do.
pub fn magpie_copy(building: &str, flag: Option<&Path>) -> Result<PathBuf> {
    let dir = magpie_dir(flag);
    let names = |p: &Path| p.file_name().map(|n| n.to_string_lossy().to_lowercase());
    let has = |p: &Path| names(p).is_some_and(|n| n.contains(building));
    let below = std::fs::read_dir(&dir).into_iter().flatten().flatten();
    if has(&dir) || below.map(|e| e.path()).any(|p| p.is_dir() && has(&p)) {
        return Ok(dir);
    }
    let shown = match dir.is_relative() {
        true => std::env::current_dir().map_or(dir.display().to_string(), |cwd| {
            format!("{} (= {})", dir.display(), cwd.join(&dir).display())
        }),
        false => dir.display().to_string(),
    };
    Err(usage(format!(
        "--building {building} is a MagPIE building and no copy of it is in {shown}. \
         Put the MagPIE data there as <dir>/<building>/..., e.g. {d}/{building}/handheld/Output_mag1.txt \
         beside Output_accel1.txt, Output_gyro1.txt and Output_gt1.txt (any folder below {d} whose \
         name contains `{building}`; the layout of ../shared/docs/magpie-format.md), or look \
         elsewhere with --magpie-dir DIR or MAGLOC_MAGPIE_DIR=DIR, or give --data PATH to your copy \
         (the data set cannot be downloaded here), or use a built-in synthetic building: sim-csl, \
         sim-talbot, sim-loomis (or surveyed on fixed paths: sim-csl-paths, sim-talbot-paths, \
         sim-loomis-paths)",
        d = dir.display()
    )))
}

/// Loads the data named by the flags: a synthetic preset, a MagPIE building of the default
/// MagPIE folder, or `--data` (a prep cache or a data set, optionally one building of it).
pub fn load(src: &DataArgs) -> Result<Loaded> {
    let fmt = format(&src.format)?;
    match (src.building.as_deref(), src.data.as_deref()) {
        (Some(b), None) if MAGPIE_BUILDINGS.contains(&b) => {
            let dir = magpie_copy(b, src.magpie_dir.as_deref())?;
            load_path("--data", &dir, Some(b), fmt)
        }
        (Some(b), None) => {
            let (traces, fingerprint) = synth_traces(b, None, &data_dir(src.data_dir.as_deref()))?;
            Ok(Loaded {
                traces,
                label: b.to_string(),
                dataset: Some(DatasetKind::Synth),
                fingerprint,
                report: ReadReport::default(),
                manifest: None,
            })
        }
        (b, Some(path)) => load_path("--data", path, b, fmt),
        (None, None) => Err(usage("give --building NAME or --data PATH")),
    }
}

/// Loads a prep cache or reads a data set, keeping only `building`'s traces when given;
/// `flag` names the option the path came from in the error of a missing path.
pub fn load_path(flag: &str, path: &Path, building: Option<&str>, fmt: Format) -> Result<Loaded> {
    if !path.exists() {
        return Err(usage(format!(
            "{flag} {}: no such file or directory",
            path.display()
        )));
    }
    if path.join(PREP_MARKER).exists() {
        let traces = magcore::cache::read_traces(&path.join("traces.trc"))?;
        let manifest = path.join("split.json");
        return finish(
            traces,
            label_of(path),
            ReadReport::default(),
            manifest.exists().then_some(manifest),
        );
    }
    let pb = crate::progress::spinner(&format!("reading {}", path.display()));
    let opts = ReadOptions {
        format: fmt,
        ..ReadOptions::default()
    };
    let set = io::read(path, &opts).with_context(|| format!("reading {}", path.display()))?;
    pb.finish_and_clear();
    let mut traces = set.traces;
    let mut label = label_of(path);
    if let Some(b) = building {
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
    finish(traces, label, set.report, None)
}

impl Loaded {
    /// The trace ids (as the pipeline names traces), in order.
    pub fn ids(&self) -> Vec<String> {
        self.traces
            .iter()
            .map(|t| magcore::pipeline::trace_id(&t.meta))
            .collect()
    }

    /// The split named by `spec` (see [`SplitSpec`]; `auto` uses a manifest that came with
    /// the data), `ids` the trace ids.
    pub fn split(&self, spec: &SplitSpec, ids: &[String], seed: u64) -> Result<Split> {
        Ok(Split::from_spec(
            spec,
            &self.traces,
            ids,
            self.manifest.as_deref(),
            seed,
        )?)
    }

    /// `split` for reports: the rule `spec` resolved to (what `auto` chose) and the trace
    /// ids of each part ([`Split::describe`]).
    pub fn describe_split(
        &self,
        spec: &SplitSpec,
        split: &Split,
        ids: &[String],
    ) -> Result<String> {
        let rule = Split::rule(spec, &self.traces, self.manifest.as_deref());
        Ok(split.describe(&rule, ids))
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
    report: ReadReport,
    manifest: Option<PathBuf>,
) -> Result<Loaded> {
    let fingerprint = fingerprint(&traces)?;
    let dataset = traces.first().map(|t| t.meta.dataset);
    Ok(Loaded {
        traces,
        label,
        dataset,
        fingerprint,
        report,
        manifest,
    })
}

/// SHA-256 (hex) of the traces' compact serialization.
pub fn fingerprint(traces: &[Trace]) -> Result<String> {
    let bytes = magcore::cache::to_bytes(traces)?;
    Ok(hex(&Sha256::digest(&bytes)))
}

/// Lower-case hex of bytes.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}
