//! The threshold angles of a sweep: where the raw (3D) curve crosses above the invariant
//! (2D) one, per seed, the bracket that the rows' bootstrap intervals give it, and the
//! verdict against the paper's threshold.
use serde::{Deserialize, Serialize};

use super::curve::{crossing, curve, min_max};
use super::{Row, Scenario};
use crate::features::FeatureSet;

/// A building of the paper's MagPIE data set, whose `3D_test+train` threshold the paper gives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PaperBuilding {
    /// The Coordinated Science Laboratory: 6°.
    Csl,
    /// Talbot Laboratory: 5°.
    Talbot,
    /// Loomis Laboratory: 0° (2D better without any rotation).
    Loomis,
}

impl PaperBuilding {
    /// The paper's building that a data label stands for: `csl`, `talbot`, `loomis` (a MagPIE
    /// copy) or a simulated one of them (`sim-csl`, `sim-csl-paths`, `sim-talbot-paths-handheld`,
    /// ...); `None` for any other data.
    ///
    /// ```
    /// use magcore::sweep::PaperBuilding;
    /// assert_eq!(PaperBuilding::of("sim-talbot-paths"), Some(PaperBuilding::Talbot));
    /// assert_eq!(PaperBuilding::of("loomis"), Some(PaperBuilding::Loomis));
    /// assert_eq!(PaperBuilding::of("site1/F1"), None);
    /// ```
    pub fn of(label: &str) -> Option<PaperBuilding> {
        let name = label.strip_prefix("sim-").unwrap_or(label);
        let base = name.split('-').next().unwrap_or(name);
        match base {
            "csl" => Some(PaperBuilding::Csl),
            "talbot" => Some(PaperBuilding::Talbot),
            "loomis" => Some(PaperBuilding::Loomis),
            _ => None,
        }
    }

    /// The paper's threshold angle for `scenario` in degrees (MagNetXL, Table III): known for
    /// `3D_test+train` only.
    pub fn threshold_deg(self, scenario: Scenario) -> Option<f64> {
        (scenario == Scenario::TestTrain).then_some(match self {
            PaperBuilding::Csl => 6.0,
            PaperBuilding::Talbot => 5.0,
            PaperBuilding::Loomis => 0.0,
        })
    }
}

/// Our threshold against the paper's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    /// The paper's angle lies inside the bracket, and the bracket is resolved on the sides it
    /// needs (3D clearly better at or below the paper's angle unless that angle is the grid's
    /// first, 3D clearly worse at or above it).
    Reproduced,
    /// Every seed puts the threshold clearly on one side of the paper's angle: 3D clearly
    /// worse below it, or clearly better above it.
    Contradicted,
    /// Neither: the intervals overlap where it would be decided.
    Unresolved,
}

crate::named_enum!(Verdict, key = "verdict", error = crate::error::Error, {
    Reproduced => "reproduced",
    Contradicted => "contradicted",
    Unresolved => "unresolved",
});

/// The threshold angle of one (scenario, model): where its raw curve crosses above its inv
/// curve. Serialized as an entry of threshold.json (keys in alphabetical order there), and
/// read back from it by programs that use a sweep's results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Threshold {
    /// Rotation scenario.
    pub scenario: Scenario,
    /// Network or baseline.
    pub model: String,
    /// The crossing of the seed-mean curves in degrees; `None` when raw stays better over
    /// the whole grid.
    pub threshold_deg: Option<f64>,
    /// The raw curve's error at the crossing, metres.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub raw_mae_m: Option<f64>,
    /// The inv curve's error at the crossing, metres.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub inv_mae_m: Option<f64>,
    /// The seeds with rows of both inputs, sorted.
    pub seeds: Vec<u64>,
    /// The crossing of each seed's own curves (`None` where it never crosses).
    pub per_seed_deg: Vec<Option<f64>>,
    /// The seed interval of the threshold: the lowest and highest of `per_seed_deg` over the
    /// seeds that cross (`None` when none does). With `seeds_without_crossing > 0` its upper
    /// end is open: those seeds' thresholds lie beyond the grid.
    pub range_deg: Option<[f64; 2]>,
    /// Seeds whose raw curve stays better over the whole grid.
    pub seeds_without_crossing: usize,
    /// Each seed's bracket of the threshold from the 95 % intervals of its rows: the last
    /// angle where 3D is clearly better (its interval entirely below 2D's) before the first
    /// where it is clearly worse (entirely above), and that first angle; `None` where no
    /// angle of the grid is (below: the threshold may be anywhere down to the grid's start;
    /// above: beyond the grid).
    pub per_seed_bracket_deg: Vec<[Option<f64>; 2]>,
    /// The bracket over all seeds: the lowest lower end and the highest upper end (`None`
    /// when any seed's is).
    pub bracket_deg: [Option<f64>; 2],
    /// The paper's threshold for this scenario and building, where it gives one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub paper_deg: Option<f64>,
    /// Ours against the paper's ([`Verdict`]); `None` where the paper gives no threshold.
    pub verdict: Option<Verdict>,
    /// Why there is no threshold, when there is none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

/// The bracket of one seed's threshold (see [`Threshold::per_seed_bracket_deg`]) from its
/// raw and inv rows of one (scenario, model).
fn bracket(raw: &[&Row], inv: &[&Row]) -> [Option<f64>; 2] {
    let mut sigmas: Vec<f64> = raw.iter().map(|r| r.sigma).collect();
    sigmas.sort_by(f64::total_cmp);
    sigmas.dedup();
    let at = |rows: &[&Row], s: f64| -> Option<(f64, f64)> {
        let r = rows.iter().find(|r| r.sigma == s)?;
        Some((r.mae_lo_m?, r.mae_hi_m?))
    };
    let side = |s: f64| -> Option<std::cmp::Ordering> {
        let ((rlo, rhi), (ilo, ihi)) = (at(raw, s)?, at(inv, s)?);
        if rhi < ilo {
            Some(std::cmp::Ordering::Less)
        } else if rlo > ihi {
            Some(std::cmp::Ordering::Greater)
        } else {
            None
        }
    };
    let above = sigmas
        .iter()
        .copied()
        .find(|&s| side(s) == Some(std::cmp::Ordering::Greater));
    let below = sigmas
        .iter()
        .copied()
        .filter(|&s| above.is_none_or(|a| s < a))
        .rfind(|&s| side(s) == Some(std::cmp::Ordering::Less));
    [below, above]
}

impl Threshold {
    /// The verdict of the bracket `[below, above]` over all seeds against the paper's angle
    /// `paper_deg`, on a grid starting at `first_deg` ([`Verdict`]).
    ///
    /// ```
    /// use magcore::sweep::{Threshold, Verdict};
    /// assert_eq!(Threshold::judge([Some(4.0), Some(8.0)], 6.0, 0.0), Verdict::Reproduced);
    /// assert_eq!(Threshold::judge([None, Some(3.0)], 6.0, 0.0), Verdict::Contradicted);
    /// assert_eq!(Threshold::judge([None, Some(8.0)], 6.0, 0.0), Verdict::Unresolved);
    /// assert_eq!(Threshold::judge([None, Some(0.0)], 0.0, 0.0), Verdict::Reproduced);
    /// assert_eq!(Threshold::judge([None, Some(2.0)], 0.0, 0.0), Verdict::Unresolved);
    /// assert_eq!(Threshold::judge([Some(1.0), Some(2.0)], 0.0, 0.0), Verdict::Contradicted);
    /// ```
    pub fn judge(bracket: [Option<f64>; 2], paper_deg: f64, first_deg: f64) -> Verdict {
        let [below, above] = bracket;
        if above.is_some_and(|a| a < paper_deg) || below.is_some_and(|l| l > paper_deg) {
            return Verdict::Contradicted;
        }
        let lower_ok = below.is_some_and(|l| l <= paper_deg) || paper_deg <= first_deg;
        let upper_ok = above.is_some_and(|a| a >= paper_deg)
            && (paper_deg > first_deg || above == Some(first_deg));
        if lower_ok && upper_ok {
            Verdict::Reproduced
        } else {
            Verdict::Unresolved
        }
    }
}

/// Where the raw curve crosses above the inv curve, per (scenario, model) with both curves,
/// in sorted order: for the mean over seeds, and per seed, with the brackets of the rows'
/// intervals and, for a paper building, the verdict. The mean-position guess ignores the
/// features (its two curves are the same line) and gets none.
pub fn thresholds(rows: &[Row], paper: Option<PaperBuilding>) -> Vec<Threshold> {
    let mut keys: Vec<(Scenario, String)> =
        rows.iter().map(|r| (r.scenario, r.model.clone())).collect();
    keys.sort();
    keys.dedup();
    let mut out = Vec::new();
    for (scenario, model) in keys.into_iter().filter(|(_, m)| m != "guess") {
        let of_seed = |seed: u64, f: FeatureSet| -> Vec<&Row> {
            rows.iter()
                .filter(|r| {
                    r.seed == seed && r.scenario == scenario && r.model == model && r.features == f
                })
                .collect()
        };
        // The seeds with both curves (a seed whose raw network is still training has none).
        let mut seeds: Vec<u64> = rows
            .iter()
            .filter(|r| r.scenario == scenario && r.model == model)
            .map(|r| r.seed)
            .collect();
        seeds.sort();
        seeds.dedup();
        seeds.retain(|&s| {
            !of_seed(s, FeatureSet::Raw).is_empty() && !of_seed(s, FeatureSet::Inv).is_empty()
        });
        // The seed-mean curves over those seeds only.
        let paired: Vec<Row> = rows
            .iter()
            .filter(|r| seeds.contains(&r.seed))
            .cloned()
            .collect();
        let raw = curve(&paired, scenario, FeatureSet::Raw, &model);
        let inv = curve(&paired, scenario, FeatureSet::Inv, &model);
        if raw.is_empty() || inv.is_empty() {
            continue;
        }
        let per_seed_deg: Vec<Option<f64>> = seeds
            .iter()
            .map(|&seed| {
                let one: Vec<Row> = rows.iter().filter(|r| r.seed == seed).cloned().collect();
                let r = curve(&one, scenario, FeatureSet::Raw, &model);
                let i = curve(&one, scenario, FeatureSet::Inv, &model);
                crossing(&r, &i).map(|c| c.sigma_deg)
            })
            .collect();
        let per_seed_bracket_deg: Vec<[Option<f64>; 2]> = seeds
            .iter()
            .map(|&seed| {
                bracket(
                    &of_seed(seed, FeatureSet::Raw),
                    &of_seed(seed, FeatureSet::Inv),
                )
            })
            .collect();
        // The range over the seeds of one end of the brackets (`None` when a seed has none).
        let ends = |k: usize| -> Option<(f64, f64)> {
            let v: Option<Vec<f64>> = per_seed_bracket_deg.iter().map(|b| b[k]).collect();
            v.filter(|v| !v.is_empty()).map(|v| min_max(&v))
        };
        let bracket_deg = [ends(0).map(|e| e.0), ends(1).map(|e| e.1)];
        let paper_deg = paper.and_then(|p| p.threshold_deg(scenario));
        let first = raw[0].0;
        let c = crossing(&raw, &inv);
        let crossed: Vec<f64> = per_seed_deg.iter().flatten().copied().collect();
        let range_deg = (!crossed.is_empty()).then(|| {
            let (lo, hi) = min_max(&crossed);
            [lo, hi]
        });
        out.push(Threshold {
            range_deg,
            seeds_without_crossing: per_seed_deg.len() - crossed.len(),
            threshold_deg: c.map(|c| c.sigma_deg),
            raw_mae_m: c.map(|c| c.raw_mae_m),
            inv_mae_m: c.map(|c| c.inv_mae_m),
            note: c.is_none().then(|| {
                "raw (3D) input stays better than inv (2D) over the whole grid".to_string()
            }),
            verdict: paper_deg.map(|p| Threshold::judge(bracket_deg, p, first)),
            paper_deg,
            per_seed_bracket_deg,
            bracket_deg,
            scenario,
            model,
            seeds,
            per_seed_deg,
        });
    }
    out
}
