//! Results of a rotation sweep (the paper's experiment 2): the rows of `sweep.csv`, the error
//! curves over the rotation angle σ, the threshold angles where the raw (3D) input falls
//! behind the rotation-invariant (2D) one, and the Markdown summary.
//!
//! A row is one test error of one (scenario, features, model, σ, seed). Scenarios are the
//! paper's: `fix`, `test`, `test+train` (and `axes`, whose figures live in their own file).
//! Besides the networks (`s`, `xl`, `cnn`, ...) the model column holds the [`BASELINES`]:
//! k-NN fingerprinting (`knn`) and the mean-position guess (`guess`).
//!
//! Any program can compute the threshold angles of a sweep folder:
//!
//! ```
//! use magcore::sweep::{self, Row, Scenario};
//! let dir = tempfile::tempdir()?;
//! let path = dir.path().join("sweep.csv");
//! let row = |features: &str, sigma: f64, mae_m: f64| Row {
//!     scenario: Scenario::Test, features: features.parse().unwrap(), model: "s".into(),
//!     sigma, seed: 0, mae_m, median_m: mae_m, p90_m: mae_m, n_windows: 100,
//!     mae_lo_m: None, mae_hi_m: None, epochs: Some(30),
//! };
//! // The raw input starts better (1 m against 2 m) and is worse at 10° (3 m).
//! let rows = vec![row("raw", 0.0, 1.0), row("raw", 10.0, 3.0), row("inv", 0.0, 2.0), row("inv", 10.0, 2.0)];
//! sweep::write_rows(&path, &rows)?;
//!
//! let rows = sweep::read_rows(&path)?;
//! let t = sweep::thresholds(&rows, None); // no paper building: no verdict
//! assert_eq!(t[0].threshold_deg, Some(5.0)); // crossing interpolated between 0° and 10°
//! assert!(sweep::summary_markdown(&rows, None).contains("`test`, `s`: 5.0°"));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
use std::path::Path;

use crate::error::{Error, Result};
use crate::features::FeatureSet;

mod curve;
mod summary;
mod threshold;

pub use curve::{Crossing, crossing, curve, curve_band};
pub use summary::summary_markdown;
pub use threshold::{PaperBuilding, Threshold, Verdict, thresholds};

/// Model names of the baseline rows of sweep.csv: k-NN fingerprinting and the
/// mean-position guess.
pub const BASELINES: [&str; 2] = ["knn", "guess"];

/// The header line of sweep.csv.
pub const HEADER: &str =
    "scenario,features,model,sigma,seed,mae_m,median_m,p90_m,n_windows,mae_lo,mae_hi,epochs";

/// The header of sweep.csv files written before the interval and epoch columns; they still
/// read (those columns empty).
pub const HEADER_V1: &str = "scenario,features,model,sigma,seed,mae_m,median_m,p90_m,n_windows";

/// A rotation scenario of the paper ("Options for random rotation"), as sweep.csv and
/// `magcli sweep --scenarios` name it.
///
/// ```
/// use magcore::sweep::Scenario;
/// assert_eq!("test+train".parse::<Scenario>().unwrap(), Scenario::TestTrain);
/// assert_eq!(Scenario::Test.to_string(), "test");
/// let e = "tset".parse::<Scenario>().unwrap_err().to_string();
/// assert!(e.contains("`tset` is not one of: fix, test, test+train, axes"), "{e}");
/// ```
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
pub enum Scenario {
    /// `3D_fix`: training and test data rotated by the fixed angle σ about all three axes.
    #[serde(rename = "fix")]
    Fix,
    /// `3D_test`: random rotations N(0, σ) per axis every second, test data only.
    #[serde(rename = "test")]
    Test,
    /// `3D_test+train`: the same random process on training (drawn once) and test data.
    #[serde(rename = "test+train")]
    TestTrain,
    /// Experiment 1: 88° about x, y, z and all three, test data only (its own file, axes.csv).
    #[serde(rename = "axes")]
    Axes,
}

crate::named_enum!(Scenario, key = "scenario", error = Error, {
    Fix => "fix",
    Test => "test",
    TestTrain => "test+train",
    Axes => "axes",
});

impl Scenario {
    /// The scenarios whose rows sweep.csv holds (all but [`Scenario::Axes`]), in table order.
    pub const CURVES: [Scenario; 3] = [Scenario::Fix, Scenario::Test, Scenario::TestTrain];
}

/// One row of sweep.csv: the test error of one (scenario, features, model, σ, seed).
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Rotation scenario: `fix`, `test` or `test+train`.
    pub scenario: Scenario,
    /// Input features: `inv` or `raw`.
    pub features: FeatureSet,
    /// Network (`s`, `xl`, `cnn`, ...) or baseline ([`BASELINES`]).
    pub model: String,
    /// Rotation angle σ in degrees.
    pub sigma: f64,
    /// Seed of the training and the test rotation.
    pub seed: u64,
    /// Mean Euclidean test error in metres.
    pub mae_m: f64,
    /// Median test error in metres.
    pub median_m: f64,
    /// 90th percentile of the test error in metres.
    pub p90_m: f64,
    /// Test windows scored.
    pub n_windows: usize,
    /// Lower end of the 95 % bootstrap interval of `mae_m` over test traces
    /// ([`crate::stats::bootstrap_mae`]); `None` where not measured (baselines, old files).
    pub mae_lo_m: Option<f64>,
    /// Upper end of that interval.
    pub mae_hi_m: Option<f64>,
    /// Epochs the network trained (early stopping may end it sooner); `None` for the
    /// baselines and in old files.
    pub epochs: Option<usize>,
}

impl Row {
    /// The identifying columns `scenario,features,model,sigma,seed`: a sweep measures each
    /// key once.
    pub fn key(&self) -> String {
        format!(
            "{},{},{},{},{}",
            self.scenario, self.features, self.model, self.sigma, self.seed
        )
    }

    /// The row as a line of sweep.csv (errors with 4 decimals, empty cells for `None`, no
    /// newline).
    pub fn to_csv(&self) -> String {
        self.csv_with(|v| format!("{v:.4}"))
    }

    /// The row as a line of sweep.csv with every digit: the shortest text that parses back
    /// to the same numbers (so rows kept between runs lose nothing).
    ///
    /// ```
    /// use magcore::sweep::Row;
    /// let line = "test,inv,s,5,0,1.23456789,1,2,10,,,7";
    /// let r = Row::parse(line).unwrap();
    /// assert_eq!(r.to_exact_csv(), line);
    /// assert_eq!(Row::parse(&r.to_exact_csv()), Ok(r));
    /// assert!(Row::parse("tset,inv,s,5,0,1,1,2,10,,,7").unwrap_err().contains("test+train"));
    /// ```
    pub fn to_exact_csv(&self) -> String {
        self.csv_with(|v| v.to_string())
    }

    /// The columns of [`HEADER`], each error written by `num`.
    fn csv_with(&self, num: impl Fn(f64) -> String) -> String {
        let opt = |v: Option<f64>| v.map_or(String::new(), &num);
        format!(
            "{},{},{},{},{},{},{},{}",
            self.key(),
            num(self.mae_m),
            num(self.median_m),
            num(self.p90_m),
            self.n_windows,
            opt(self.mae_lo_m),
            opt(self.mae_hi_m),
            self.epochs.map_or(String::new(), |e| e.to_string())
        )
    }

    /// Parses a line of sweep.csv: the twelve columns of [`HEADER`] or the nine of
    /// [`HEADER_V1`], a known scenario and input, numbers where numbers belong (the last
    /// three may be empty); otherwise what was expected.
    pub fn parse(line: &str) -> std::result::Result<Row, String> {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 9 && f.len() != 12 {
            return Err(format!(
                "the {} or {} columns of the header, not {}",
                12,
                9,
                f.len()
            ));
        }
        let number = "the columns of the header, with numbers from sigma on";
        fn opt<T: std::str::FromStr>(cell: Option<&&str>) -> Option<Option<T>> {
            match cell.map(|c| c.trim()) {
                None | Some("") => Some(None),
                Some(c) => c.parse().ok().map(Some),
            }
        }
        let num = || -> Option<Row> {
            Some(Row {
                mae_lo_m: opt(f.get(9))?,
                mae_hi_m: opt(f.get(10))?,
                epochs: opt(f.get(11))?,
                scenario: Scenario::Fix,
                features: FeatureSet::Inv,
                model: f[2].into(),
                sigma: f[3].parse().ok()?,
                seed: f[4].parse().ok()?,
                mae_m: f[5].parse().ok()?,
                median_m: f[6].parse().ok()?,
                p90_m: f[7].parse().ok()?,
                n_windows: f[8].parse().ok()?,
            })
        };
        let mut row = num().ok_or_else(|| number.to_string())?;
        let why = |what: &str, e: Error| match e {
            Error::Config { message, .. } => format!("{what} ({message})"),
            other => format!("{what} ({other})"),
        };
        row.scenario = f[0].parse().map_err(|e| why("a scenario", e))?;
        row.features = f[1].parse().map_err(|e| why("an input", e))?;
        Ok(row)
    }
}

/// Parses the text of a sweep.csv read from `path` (named in errors): the header
/// ([`HEADER`] or the older [`HEADER_V1`]), then one row per line (blank lines are skipped).
pub fn parse_rows(text: &str, path: &Path) -> Result<Vec<Row>> {
    let mut lines = text.lines();
    match lines.next() {
        Some(h) if h.trim_end() == HEADER || h.trim_end() == HEADER_V1 => {}
        other => return Err(Error::parse(path, 1, HEADER, other.unwrap_or(""))),
    }
    lines
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| Row::parse(l.trim_end()).map_err(|e| Error::parse(path, i as u64 + 2, &e, l)))
        .collect()
}

/// Reads the rows of a sweep.csv; errors name the file and the line.
pub fn read_rows(path: &Path) -> Result<Vec<Row>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    parse_rows(&text, path)
}

/// The text of a sweep.csv: [`HEADER`], then one line per row.
pub fn rows_csv(rows: &[Row]) -> String {
    let mut s = format!("{HEADER}\n");
    for r in rows {
        s.push_str(&r.to_csv());
        s.push('\n');
    }
    s
}

/// Writes the rows to `path` as sweep.csv, atomically ([`crate::durable::write_atomic`]).
pub fn write_rows(path: &Path, rows: &[Row]) -> Result<()> {
    crate::durable::write_atomic(path, rows_csv(rows).as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(scen: &str, f: &str, sigma: f64, mae: f64) -> Row {
        Row {
            scenario: scen.parse().unwrap(),
            features: f.parse().unwrap(),
            model: "s".into(),
            sigma,
            seed: 0,
            mae_m: mae,
            median_m: mae,
            p90_m: mae,
            n_windows: 1,
            mae_lo_m: None,
            mae_hi_m: None,
            epochs: None,
        }
    }

    fn crossing_rows() -> Vec<Row> {
        vec![
            row("test", "raw", 0.0, 1.0),
            row("test", "raw", 10.0, 3.0),
            row("test", "inv", 0.0, 2.0),
            row("test", "inv", 10.0, 2.0),
        ]
    }

    #[test]
    fn threshold_is_interpolated_crossing() {
        let t = thresholds(&crossing_rows(), None);
        let deg = t[0].threshold_deg.unwrap();
        assert!((deg - 5.0).abs() < 1e-9, "{deg}");
        assert_eq!(t[0].per_seed_deg, vec![Some(5.0)]);
    }

    #[test]
    fn threshold_json_keeps_its_keys_and_nulls() {
        let mut rows = crossing_rows();
        rows.extend([row("fix", "raw", 0.0, 1.0), row("fix", "inv", 0.0, 2.0)]);
        let v = serde_json::to_value(thresholds(&rows, None)).unwrap();
        assert_eq!(
            v.to_string(),
            r#"[{"bracket_deg":[null,null],"model":"s","note":"raw (3D) input stays better than inv (2D) over the whole grid","per_seed_bracket_deg":[[null,null]],"per_seed_deg":[null],"range_deg":null,"scenario":"fix","seeds":[0],"seeds_without_crossing":1,"threshold_deg":null,"verdict":null},{"bracket_deg":[null,null],"inv_mae_m":2.0,"model":"s","per_seed_bracket_deg":[[null,null]],"per_seed_deg":[5.0],"range_deg":[5.0,5.0],"raw_mae_m":2.0,"scenario":"test","seeds":[0],"seeds_without_crossing":0,"threshold_deg":5.0,"verdict":null}]"#
        );
    }

    #[test]
    fn the_guess_gets_no_threshold() {
        let mut rows = crossing_rows();
        for r in &mut rows {
            r.model = "guess".into();
        }
        assert!(thresholds(&rows, None).is_empty());
    }

    #[test]
    fn summary_gives_seed_ranges_and_thresholds() {
        let mut rows = crossing_rows();
        // Seed 1 crosses earlier: raw 1 -> 5 m against inv 2 m.
        for (f, sigma, mae) in [
            ("raw", 0.0, 1.0),
            ("raw", 10.0, 5.0),
            ("inv", 0.0, 2.0),
            ("inv", 10.0, 2.0),
        ] {
            let mut r = row("test", f, sigma, mae);
            r.seed = 1;
            rows.push(r);
        }
        // An angle measured with one seed only stays out of the seed-mean curve.
        let mut fine = row("test", "raw", 5.0, 9.0);
        fine.seed = 1;
        assert_eq!(
            curve(
                &[rows.clone(), vec![fine]].concat(),
                Scenario::Test,
                FeatureSet::Raw,
                "s"
            )
            .len(),
            2
        );
        let md = summary_markdown(&rows, None);
        assert!(
            md.contains("| test | raw | 1.00 (1.00-1.00) | 4.00 (3.00-5.00) |"),
            "{md}"
        );
        assert!(
            md.contains("| test | inv | 2.00 (2.00-2.00) | 2.00 (2.00-2.00) |"),
            "{md}"
        );
        assert!(md.contains("`test`, `s`: 3.3°"), "{md}");
        assert!(
            md.contains("seed range 2.5-5.0°; per seed: 5.0°, 2.5°"),
            "{md}"
        );
    }

    #[test]
    fn thresholds_per_seed_and_their_interval_from_a_hand_made_sweep_csv() {
        // Three seeds: raw crosses inv (flat 2 m) at 5°, 2.5° and never (raw 1 -> 1.5 m).
        let text = format!(
            "{HEADER}\n\
             test,raw,s,0,0,1,1,1,10,0.8,1.2,30\ntest,raw,s,10,0,3,3,3,10,2.5,3.5,30\n\
             test,inv,s,0,0,2,2,2,10,,,28\ntest,inv,s,10,0,2,2,2,10,,,28\n\
             test,raw,s,0,1,1,1,1,10,,,41\ntest,raw,s,10,1,5,5,5,10,,,41\n\
             test,inv,s,0,1,2,2,2,10,,,12\ntest,inv,s,10,1,2,2,2,10,,,12\n\
             test,raw,s,0,2,1,1,1,10,,,20\ntest,raw,s,10,2,1.5,1.5,1.5,10,,,20\n\
             test,inv,s,0,2,2,2,2,10,,,20\ntest,inv,s,10,2,2,2,2,10,,,20\n"
        );
        let rows = parse_rows(&text, Path::new("sweep.csv")).unwrap();
        let t = &thresholds(&rows, None)[0];
        assert_eq!(t.seeds, vec![0, 1, 2]);
        assert_eq!(t.per_seed_deg, vec![Some(5.0), Some(2.5), None]);
        assert_eq!(
            (t.range_deg, t.seeds_without_crossing),
            (Some([2.5, 5.0]), 1)
        );
        let md = summary_markdown(&rows, None);
        assert!(md.contains("(3 seed(s), 12-41 epochs)"), "{md}");
        assert!(
            md.contains("seed range 2.5° to beyond the grid (1 seed(s) never cross)"),
            "{md}"
        );
        let one: Vec<Row> = rows.iter().filter(|r| r.seed == 0).cloned().collect();
        assert!(
            summary_markdown(&one, None)
                .contains("| test | raw | 1.00 [0.80-1.20] | 3.00 [2.50-3.50] |")
        );
    }

    #[test]
    fn an_old_sweep_csv_without_intervals_and_epochs_still_reads() {
        let text = format!("{HEADER_V1}\nfix,raw,s,0,0,1.5,1.2,2.5,40\n");
        let rows = parse_rows(&text, Path::new("sweep.csv")).unwrap();
        assert_eq!(rows[0].n_windows, 40);
        assert_eq!(
            (rows[0].mae_lo_m, rows[0].mae_hi_m, rows[0].epochs),
            (None, None, None)
        );
        // Written back in the new layout, with empty cells.
        assert!(rows_csv(&rows).ends_with("fix,raw,s,0,0,1.5000,1.2000,2.5000,40,,,\n"));
        assert_eq!(
            parse_rows(&rows_csv(&rows), Path::new("s.csv")).unwrap(),
            rows
        );
    }

    #[test]
    fn rows_round_trip_through_csv() {
        let r = row("fix", "raw", 2.5, 1.25);
        let back = Row::parse(&r.to_csv()).unwrap();
        assert_eq!(back.key(), r.key());
        assert!((back.mae_m - 1.25).abs() < 1e-9);
        let rows = vec![r.clone(), row("test", "inv", 0.0, 3.0)];
        let back = parse_rows(&rows_csv(&rows), Path::new("sweep.csv")).unwrap();
        assert_eq!(rows_csv(&back), rows_csv(&rows));
    }

    /// A row with a 95 % interval of ±`half` around `mae`.
    fn with_interval(scen: &str, f: &str, sigma: f64, mae: f64, half: f64, seed: u64) -> Row {
        Row {
            seed,
            mae_lo_m: Some(mae - half),
            mae_hi_m: Some(mae + half),
            ..row(scen, f, sigma, mae)
        }
    }

    #[test]
    fn brackets_come_from_the_intervals_and_verdicts_from_the_paper() {
        // 2D flat at 2 m ± 0.2; 3D 1 m ± 0.2 at 0-4°, 1.9 ± 0.5 at 6° (overlap), 4 ± 0.2 at 8°.
        let mut rows = Vec::new();
        for seed in [0, 1] {
            for (sigma, mae, half) in [
                (0.0, 1.0, 0.2),
                (4.0, 1.0, 0.2),
                (6.0, 1.9, 0.5),
                (8.0, 4.0, 0.2),
            ] {
                rows.push(with_interval("test+train", "raw", sigma, mae, half, seed));
                rows.push(with_interval("test+train", "inv", sigma, 2.0, 0.2, seed));
            }
        }
        let csl = &thresholds(&rows, Some(PaperBuilding::Csl))[0];
        assert_eq!(csl.per_seed_bracket_deg, vec![[Some(4.0), Some(8.0)]; 2]);
        assert_eq!(csl.bracket_deg, [Some(4.0), Some(8.0)]);
        assert_eq!(
            (csl.paper_deg, csl.verdict),
            (Some(6.0), Some(Verdict::Reproduced))
        );
        let loomis = &thresholds(&rows, Some(PaperBuilding::Loomis))[0];
        assert_eq!(
            loomis.verdict,
            Some(Verdict::Contradicted),
            "3D clearly better at 4°"
        );
        // Seed 1's 3D never clearly better: the lower end opens and CSL is unresolved.
        for r in rows
            .iter_mut()
            .filter(|r| r.seed == 1 && r.features == FeatureSet::Raw)
        {
            r.mae_hi_m = Some(r.mae_hi_m.unwrap().max(2.5));
        }
        let csl = &thresholds(&rows, Some(PaperBuilding::Csl))[0];
        assert_eq!(csl.per_seed_bracket_deg[1], [None, Some(8.0)]);
        assert_eq!(
            (csl.bracket_deg, csl.verdict),
            ([None, Some(8.0)], Some(Verdict::Unresolved))
        );
        let md = summary_markdown(&rows, Some(PaperBuilding::Csl));
        assert!(
            md.contains(
                "bracket from the 95 % intervals the grid's start to 8.0°; paper 6°: **unresolved**"
            ),
            "{md}"
        );
        // No verdict where the paper gives no threshold (3D_test).
        for r in &mut rows {
            r.scenario = Scenario::Test;
        }
        assert_eq!(thresholds(&rows, Some(PaperBuilding::Csl))[0].verdict, None);
    }

    #[test]
    fn bad_sweep_csv_names_file_and_line() {
        let p = Path::new("dir/sweep.csv");
        let text = format!(
            "{HEADER}\n{}\nfix,raw,s,x,0,1,1,1,9,,,\n",
            row("fix", "raw", 0.0, 1.0).to_csv()
        );
        let err = parse_rows(&text, p).unwrap_err();
        assert!(matches!(err, Error::Parse { line: 3, .. }), "{err}");
        assert!(err.to_string().contains("dir/sweep.csv"), "{err}");
        let err = parse_rows(&format!("{HEADER}\ntset,raw,s,0,0,1,1,1,9,,,\n"), p).unwrap_err();
        assert!(
            err.to_string()
                .contains("a scenario (`tset` is not one of: fix, test, test+train, axes)"),
            "{err}"
        );
        let err = parse_rows("model,sigma\n", p).unwrap_err();
        assert!(matches!(err, Error::Parse { line: 1, .. }), "{err}");
        let err = read_rows(Path::new("/nonexistent/sweep.csv")).unwrap_err();
        assert!(matches!(err, Error::Io { .. }), "{err}");
    }
}
