//! Finding MagPIE trials: file names (`Output_<stream><N>.txt`, any case), the complete
//! four-file groups below a root, and a trial's building, platform and live loads from its
//! path (or [`TrialOverride`]s, and [`TrialLabel`]s for names and phones).
use std::collections::BTreeMap;
use std::path::{Component, Path, PathBuf};

use super::{StreamKind, TrialLabel, TrialOverride};
use crate::error::Result;
use crate::io::{ReadReport, walk_files};

/// Matches `output_(accel|gyro|mag|gt)(\d+).txt` case-insensitively; returns the stream and N.
///
/// ```
/// use magcore::io::magpie::{match_file_name, StreamKind};
/// assert_eq!(match_file_name("Output_mag12.txt"), Some((StreamKind::Mag, 12)));
/// assert_eq!(match_file_name("output_GT3.TXT"), Some((StreamKind::Gt, 3)));
/// assert_eq!(match_file_name("Output_mag.txt"), None);
/// ```
pub fn match_file_name(name: &str) -> Option<(StreamKind, u32)> {
    let lower = name.to_ascii_lowercase();
    let mid = lower.strip_prefix("output_")?.strip_suffix(".txt")?;
    let (kind, digits) = [
        StreamKind::Accel,
        StreamKind::Gyro,
        StreamKind::Mag,
        StreamKind::Gt,
    ]
    .into_iter()
    .find_map(|k| mid.strip_prefix(k.name()).map(|rest| (k, rest)))?;
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    Some((kind, digits.parse().ok()?))
}

/// The four files of one trial.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TrialFiles {
    /// Directory holding the files.
    pub dir: PathBuf,
    /// Trial number.
    pub n: u32,
    /// `Output_accel<N>.txt`.
    pub accel: PathBuf,
    /// `Output_gyro<N>.txt`.
    pub gyro: PathBuf,
    /// `Output_mag<N>.txt`.
    pub mag: PathBuf,
    /// `Output_gt<N>.txt`.
    pub gt: PathBuf,
}

/// Finds the complete trials below `root` (sorted by directory, then N); incomplete groups
/// are warned about and counted as `incomplete_trials`.
pub fn find_trials(root: &Path, report: &mut ReadReport) -> Result<Vec<TrialFiles>> {
    let mut groups: BTreeMap<(PathBuf, u32), BTreeMap<StreamKind, PathBuf>> = BTreeMap::new();
    for f in walk_files(root)? {
        let Some((kind, n)) = f
            .file_name()
            .and_then(|s| s.to_str())
            .and_then(match_file_name)
        else {
            continue;
        };
        let dir = f.parent().map(Path::to_path_buf).unwrap_or_default();
        let g = groups.entry((dir, n)).or_default();
        if let Some(prev) = g.get(&kind) {
            report.warn(format!(
                "{}: ignored, {} is the same stream",
                f.display(),
                prev.display()
            ));
            continue;
        }
        g.insert(kind, f);
    }
    let mut out = Vec::new();
    for ((dir, n), mut g) in groups {
        let mut take = |k| g.remove(&k);
        match (
            take(StreamKind::Accel),
            take(StreamKind::Gyro),
            take(StreamKind::Mag),
            take(StreamKind::Gt),
        ) {
            (Some(accel), Some(gyro), Some(mag), Some(gt)) => out.push(TrialFiles {
                dir,
                n,
                accel,
                gyro,
                mag,
                gt,
            }),
            (a, g2, m, t) => {
                let missing: Vec<&str> = [
                    (a.is_none(), "accel"),
                    (g2.is_none(), "gyro"),
                    (m.is_none(), "mag"),
                    (t.is_none(), "gt"),
                ]
                .into_iter()
                .filter_map(|(miss, name)| miss.then_some(name))
                .collect();
                report.warn(format!(
                    "{}: trial {n} lacks Output_{{{}}}{n}.txt, skipped",
                    dir.display(),
                    missing.join(",")
                ));
                report.repair("incomplete_trials", 1);
            }
        }
    }
    Ok(out)
}

/// Building, platform and live loads of a trial, and its name and phone when a
/// [`TrialLabel`] gives them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TrialInfo {
    /// `csl`, `talbot`, `loomis` or `unknown`.
    pub building: String,
    /// `handheld`, `robot` or `unknown`.
    pub platform: String,
    /// Live loads, when the path (or a label) says.
    pub live_loads: Option<bool>,
    /// The traces' trial name when labelled (else the trial number N).
    pub trial: Option<String>,
    /// The phone, when labelled.
    pub device: Option<String>,
}

/// Infers [`TrialInfo`] from the path of `dir` below `root`: the first component (below
/// the root, then the root's own from the end) containing `csl`/`talbot`/`loomis`, `hand`
/// versus `robot`/`wheel`, and `without`/`no_ll`/`noll` (false) before
/// `live`/`_ll`/`ll_`/`with` (true). An override whose `dir` is a suffix of `dir` wins.
pub fn infer_info(root: &Path, dir: &Path, overrides: &[TrialOverride]) -> TrialInfo {
    labelled_info(root, dir, None, overrides)
}

/// [`infer_info`] with the trial's [`TrialLabel`], if any, between the path and the
/// overrides: the label gives the name and phone, and its live-load flag beats the path's
/// guess; an override still beats both.
pub(super) fn labelled_info(
    root: &Path,
    dir: &Path,
    label: Option<&TrialLabel>,
    overrides: &[TrialOverride],
) -> TrialInfo {
    let names = |p: &Path| -> Vec<String> {
        p.components()
            .filter_map(|c| match c {
                Component::Normal(s) => Some(s.to_string_lossy().to_lowercase()),
                _ => None,
            })
            .collect()
    };
    let mut comps = dir.strip_prefix(root).map(names).unwrap_or_default();
    comps.extend(names(root).into_iter().rev());
    // A folder written by the simulator (`sim-csl`, ...) keeps its own name, so synthetic
    // buildings are never mistaken for MagPIE's (whose exclusions would then apply).
    let building = comps
        .iter()
        .find(|c| c.starts_with("sim-"))
        .cloned()
        .or_else(|| {
            comps.iter().find_map(|c| {
                ["csl", "talbot", "loomis"]
                    .into_iter()
                    .find(|b| c.contains(b))
                    .map(String::from)
            })
        })
        .unwrap_or_else(|| "unknown".to_string());
    let platform = comps
        .iter()
        .find_map(|c| {
            if c.contains("hand") {
                Some("handheld")
            } else if c.contains("robot") || c.contains("wheel") {
                Some("robot")
            } else {
                None
            }
        })
        .unwrap_or("unknown")
        .to_string();
    let live_loads = comps.iter().find_map(|c| {
        if ["without", "no_ll", "noll"].iter().any(|k| c.contains(k)) {
            Some(false)
        } else if ["live", "_ll", "ll_", "with"].iter().any(|k| c.contains(k)) {
            Some(true)
        } else {
            None
        }
    });
    let mut info = TrialInfo {
        building,
        platform,
        live_loads: label.and_then(|l| l.live_loads).or(live_loads),
        trial: label.map(|l| l.trial.clone()),
        device: label.and_then(|l| l.device.clone()),
    };
    if let Some(o) = overrides
        .iter()
        .find(|o| dir.ends_with(&o.dir) || root.join(&o.dir) == dir)
    {
        if let Some(b) = &o.building {
            info.building = b.to_lowercase();
        }
        if let Some(p) = &o.platform {
            info.platform = p.to_lowercase();
        }
        if o.live_loads.is_some() {
            info.live_loads = o.live_loads;
        }
    }
    info
}
