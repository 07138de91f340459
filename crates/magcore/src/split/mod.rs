//! Train / validation / test splits **by trace**, never by window (windows of one trace
//! overlap, so splitting them would leak test data into training).
//!
//! ```
//! use magcore::split::Split;
//! let s = Split::by_fraction(10, 0.7, 0.1, 42).unwrap();
//! assert_eq!((s.train.len(), s.val.len(), s.test.len()), (7, 1, 2));
//! let ids: Vec<String> = (0..10).map(|i| format!("t{i}")).collect();
//! let back = Split::from_manifest(&s.to_manifest(&ids), &ids, "split.json").unwrap();
//! assert_eq!(back, s);
//! ```
//!
//! A split is named by a [`SplitSpec`] (`--split` / `split = "..."`): `auto`,
//! `fraction:TRAIN:VAL`, `by-path[:TRAIN:VAL]` (trials of the same survey paths in every
//! part, [`Split::by_path`]) or the path of a manifest; [`Split::from_spec`] resolves it
//! against the traces:
//!
//! ```
//! use magcore::split::{Split, SplitSpec};
//! let spec: SplitSpec = "fraction:0.5:0.25".parse().unwrap();
//! assert_eq!(spec, SplitSpec::Fraction { train: 0.5, val: 0.25 });
//! let ids: Vec<String> = (0..8).map(|i| format!("t{i}")).collect();
//! let s = Split::from_spec(&spec, &[], &ids, None, 0).unwrap();
//! assert_eq!((s.train.len(), s.val.len(), s.test.len()), (4, 2, 2));
//! assert!("fraction:0.5".parse::<SplitSpec>().is_err());
//! ```
//!
//! Split by job: `spec` (the grammar), `fraction`, `magpie` and `survey` (the three rules),
//! `manifest` (the JSON file); resolving a spec and checking a split are here.
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::trace::{DatasetKind, Trace};

mod fraction;
mod magpie;
mod manifest;
mod spec;
mod survey;

pub use magpie::{magpie_keys, magpie_trial_number};
pub use spec::{DEFAULT_FRACTIONS, SplitSpec};

/// Trace indices of each part (sorted, disjoint).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Split {
    /// Training traces.
    pub train: Vec<usize>,
    /// Validation traces.
    pub val: Vec<usize>,
    /// Test traces.
    pub test: Vec<usize>,
}

/// The rule a [`SplitSpec`] resolves to for given traces.
enum Rule<'a> {
    Manifest(&'a Path),
    Magpie,
    ByPath(f64, f64),
    Fraction(f64, f64),
}

impl<'a> Rule<'a> {
    fn of(spec: &'a SplitSpec, traces: &[Trace], bundled: Option<&'a Path>) -> Rule<'a> {
        let (train, val) = DEFAULT_FRACTIONS;
        match spec {
            SplitSpec::Manifest(path) => Rule::Manifest(path),
            SplitSpec::Fraction { train, val } => Rule::Fraction(*train, *val),
            SplitSpec::ByPath { train, val } => Rule::ByPath(*train, *val),
            // Survey trials before the MagPIE rule: a `-paths` building read back from disk
            // is MagPIE data too, and must split as the same building generated in memory.
            SplitSpec::Auto => match bundled {
                Some(m) => Rule::Manifest(m),
                None if !traces.is_empty()
                    && traces.iter().all(|t| t.meta.survey_trial().is_some()) =>
                {
                    Rule::ByPath(train, val)
                }
                None if traces
                    .first()
                    .is_some_and(|t| t.meta.dataset == DatasetKind::Magpie) =>
                {
                    Rule::Magpie
                }
                None => Rule::Fraction(train, val),
            },
        }
    }
}

impl Split {
    /// Resolves `spec` for `traces` (`ids[i]` the id of trace i): a manifest (the spec's or,
    /// for `auto`, the `bundled` one that came with the data) read against `ids`, fractions
    /// by `seed`, for `auto` the by-path split on survey trials or the MagPIE rule
    /// ([`magpie_keys`]) on other MagPIE traces, else [`DEFAULT_FRACTIONS`] by `seed`.
    ///
    /// Errors name the manifest file (unreadable, unknown ids) or the bad fraction.
    pub fn from_spec(
        spec: &SplitSpec,
        traces: &[Trace],
        ids: &[String],
        bundled: Option<&Path>,
        seed: u64,
    ) -> Result<Split> {
        match Rule::of(spec, traces, bundled) {
            Rule::Manifest(m) => {
                let text = std::fs::read_to_string(m).map_err(|e| Error::io(m, e))?;
                Split::from_manifest(&text, ids, m)
            }
            Rule::Magpie => Ok(Split::magpie_rule(&magpie_keys(traces))),
            Rule::ByPath(train, val) => Split::by_path(traces, ids, train, val, seed),
            Rule::Fraction(train, val) => Split::by_fraction(ids.len(), train, val, seed),
        }
    }

    /// The rule [`Split::from_spec`] applies for `spec` (what `auto` resolves to), for
    /// reports: `manifest PATH`, `magpie-rule`, `by-path:TRAIN:VAL` or `fraction:TRAIN:VAL`.
    ///
    /// ```
    /// use magcore::split::{Split, SplitSpec};
    /// assert_eq!(Split::rule(&SplitSpec::Auto, &[], None), "fraction:0.7:0.15");
    /// ```
    pub fn rule(spec: &SplitSpec, traces: &[Trace], bundled: Option<&Path>) -> String {
        match Rule::of(spec, traces, bundled) {
            Rule::Manifest(m) => format!("manifest {}", m.display()),
            Rule::Magpie => "magpie-rule".to_string(),
            Rule::ByPath(train, val) => SplitSpec::ByPath { train, val }.to_string(),
            Rule::Fraction(train, val) => SplitSpec::Fraction { train, val }.to_string(),
        }
    }

    /// The split for reports: one line per part with its count and trace ids (`ids[i]` the
    /// id of trace i), under a first line naming `rule`.
    ///
    /// ```
    /// use magcore::split::Split;
    /// let s = Split { train: vec![0, 2], val: vec![], test: vec![1] };
    /// let ids = ["a", "b", "c"].map(String::from);
    /// assert_eq!(s.describe("fraction:0.7:0.15", &ids),
    ///     "split fraction:0.7:0.15\n  train (2): a c\n  val (0):\n  test (1): b");
    /// ```
    pub fn describe(&self, rule: &str, ids: &[String]) -> String {
        let mut out = format!("split {rule}");
        for (name, part) in [
            ("train", &self.train),
            ("val", &self.val),
            ("test", &self.test),
        ] {
            out.push_str(&format!("\n  {name} ({}):", part.len()));
            for &i in part {
                out.push(' ');
                out.push_str(ids.get(i).map_or("?", String::as_str));
            }
        }
        out
    }

    /// Leave-one-trace-out folds: fold k tests trace k and trains on the others (no validation).
    pub fn leave_one_out(n_traces: usize) -> Vec<Split> {
        (0..n_traces)
            .map(|k| Split {
                train: (0..n_traces).filter(|&i| i != k).collect(),
                val: Vec::new(),
                test: vec![k],
            })
            .collect()
    }

    pub(super) fn sort(&mut self) {
        self.train.sort_unstable();
        self.val.sort_unstable();
        self.test.sort_unstable();
    }

    /// Checks that the parts are disjoint and index fewer than `n_traces` traces.
    pub fn check(&self, n_traces: usize) -> Result<()> {
        let mut seen = vec![false; n_traces];
        for (name, part) in [
            ("train", &self.train),
            ("val", &self.val),
            ("test", &self.test),
        ] {
            for &i in part {
                match seen.get_mut(i) {
                    None => {
                        return Err(Error::data(
                            "",
                            format!("{name} names trace {i} of only {n_traces}"),
                        ));
                    }
                    Some(true) => {
                        return Err(Error::data(
                            "",
                            format!("trace {i} is in two parts (again in {name})"),
                        ));
                    }
                    Some(s) => *s = true,
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trace::SurveyTrial;
    use proptest::prelude::*;

    fn covers(s: &Split, n: usize) -> bool {
        let mut all: Vec<usize> = s
            .train
            .iter()
            .chain(&s.val)
            .chain(&s.test)
            .copied()
            .collect();
        all.sort_unstable();
        all == (0..n).collect::<Vec<_>>()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn fraction_split_covers_all_traces_without_overlap(n in 1..200usize, train in 0.05..0.95f64, val in 0.0..1.0f64, seed: u64) {
            let val = val * (1.0 - train) * 0.99;
            let s = Split::by_fraction(n, train, val, seed).unwrap();
            prop_assert!(s.check(n).is_ok());
            prop_assert!(covers(&s, n));
            if n >= 3 {
                prop_assert!(!s.train.is_empty() && !s.test.is_empty());
                prop_assert!(val == 0.0 || !s.val.is_empty());
            }
        }

        #[test]
        fn magpie_rule_covers_all_traces_without_overlap(keys in proptest::collection::vec((proptest::option::of(any::<bool>()), 0..30u32), 0..40)) {
            let s = Split::magpie_rule(&keys);
            prop_assert!(s.check(keys.len()).is_ok());
            prop_assert!(covers(&s, keys.len()));
            prop_assert_eq!(s.test.is_empty(), keys.len() < 2);
        }
    }

    #[test]
    fn fraction_split_is_deterministic_by_seed() {
        assert_eq!(
            Split::by_fraction(50, 0.6, 0.2, 1).unwrap(),
            Split::by_fraction(50, 0.6, 0.2, 1).unwrap()
        );
        assert_ne!(
            Split::by_fraction(50, 0.6, 0.2, 1).unwrap(),
            Split::by_fraction(50, 0.6, 0.2, 2).unwrap()
        );
    }

    #[test]
    fn three_traces_give_one_per_part() {
        let s = Split::by_fraction(3, 0.8, 0.1, 0).unwrap();
        assert_eq!((s.train.len(), s.val.len(), s.test.len()), (1, 1, 1));
    }

    #[test]
    fn bad_fractions_are_config_errors() {
        for (t, v) in [
            (0.0, 0.1),
            (1.2, 0.0),
            (0.8, 0.3),
            (0.5, -0.1),
            (f64::NAN, 0.1),
        ] {
            assert!(
                matches!(Split::by_fraction(10, t, v, 0), Err(Error::Config { .. })),
                "{t} {v}"
            );
        }
    }

    #[test]
    fn magpie_rule_sorts_by_live_load_then_trial_number() {
        // 10 traces given out of order: live-load false N=1..5, then true N=1..5.
        let keys: Vec<(Option<bool>, u32)> = (0..10)
            .map(|i| (Some(i % 2 == 0), 5 - (i / 2) as u32))
            .collect();
        let s = Split::magpie_rule(&keys);
        // Sorted positions 3 and 8 -> val, 4 and 9 -> test.
        // false traces are odd i with N = 5 - i/2: N=4 (pos 3) is i=3, N=5 (pos 4) is i=1.
        // true traces are even i: N=4 (pos 8) is i=2, N=5 (pos 9) is i=0.
        assert_eq!(s.val, vec![2, 3]);
        assert_eq!(s.test, vec![0, 1]);
        assert_eq!(s.train, vec![4, 5, 6, 7, 8, 9]);
    }

    #[test]
    fn small_buildings_hold_out_the_last_trials() {
        let s = Split::magpie_rule(&[(None, 3), (None, 1), (None, 2), (None, 4)]);
        assert_eq!(
            s,
            Split {
                train: vec![1, 2],
                val: vec![0],
                test: vec![3]
            }
        );
        let folds = Split::leave_one_out(4);
        assert_eq!(folds.len(), 4);
        assert!(
            folds
                .iter()
                .all(|f| f.check(4).is_ok() && covers(f, 4) && f.test.len() == 1)
        );
    }

    #[test]
    fn magpie_rule_applies_per_building() {
        let b = ["a", "b", "a", "a", "a", "a", "b"];
        let keys: Vec<_> = (0..7).map(|i| (Some(false), i as u32)).collect();
        let s = Split::magpie_rule_by_building(&b, &keys).unwrap();
        // a: traces 0,2,3,4,5 -> pos 3 = trace 4 val, pos 4 = trace 5 test; b: 1, 6 -> 6 test.
        assert_eq!(
            s,
            Split {
                train: vec![0, 1, 2, 3],
                val: vec![4],
                test: vec![5, 6]
            }
        );
    }

    #[test]
    fn manifest_with_unknown_ids_is_an_error_naming_them() {
        let ids: Vec<String> = ["a", "b", "c"].map(String::from).to_vec();
        let err = Split::from_manifest(
            r#"{"train":["a","zz"],"val":[],"test":["c"]}"#,
            &ids,
            "m.json",
        )
        .unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("zz") && msg.contains("m.json"), "{msg}");
        let err = Split::from_manifest(r#"{"train":["a"],"val":["a"],"test":[]}"#, &ids, "m.json")
            .unwrap_err();
        assert!(err.to_string().contains("two parts"), "{err}");
        let err = Split::from_manifest("{\"train\": [}", &ids, "m.json").unwrap_err();
        assert!(matches!(err, Error::Parse { line: 1, .. }), "{err}");
    }

    #[test]
    fn split_specs_parse_and_print_back() {
        for (text, spec) in [
            ("auto", SplitSpec::Auto),
            (
                "fraction:0.7:0.15",
                SplitSpec::Fraction {
                    train: 0.7,
                    val: 0.15,
                },
            ),
            (
                "runs/a/split.json",
                SplitSpec::Manifest("runs/a/split.json".into()),
            ),
        ] {
            assert_eq!(text.parse::<SplitSpec>().unwrap(), spec, "{text}");
            assert_eq!(spec.to_string(), text);
        }
    }

    #[test]
    fn bad_split_specs_are_config_errors_naming_the_spec() {
        for text in [
            "fraction:0.7",
            "fraction:0.7:0.1:0.1",
            "fraction:x:0.1",
            "fraction:0.7:",
        ] {
            let err = text.parse::<SplitSpec>().unwrap_err();
            assert!(matches!(err, Error::Config { .. }), "{text}: {err}");
            assert!(err.to_string().contains(text), "{err}");
        }
    }

    #[test]
    fn magpie_trial_numbers_come_before_the_first_separator() {
        for (trial, n) in [
            ("3", 3),
            ("3.1", 3),
            ("11-b", 11),
            ("7_x", 7),
            ("", 0),
            ("a1", 0),
        ] {
            assert_eq!(magpie_trial_number(trial), n, "{trial}");
        }
    }

    fn traces(dataset: &str, n: usize) -> Vec<Trace> {
        (0..n)
            .map(|i| Trace {
                meta: crate::trace::TraceMeta {
                    dataset: dataset.parse().unwrap(),
                    trial: i.to_string(),
                    live_loads: Some(false),
                    ..Default::default()
                },
                rate_hz: 50.0,
                t_s: Vec::new(),
                mag_ut: Vec::new(),
                acc_ms2: Vec::new(),
                gyro_rads: None,
                pos_m: Some(Vec::new()),
                z_m: None,
                world_from_device: None,
            })
            .collect()
    }

    #[test]
    fn auto_split_uses_the_bundled_manifest_then_the_magpie_rule_then_fractions() {
        let ids: Vec<String> = (0..10).map(|i| format!("t{i}")).collect();
        let magpie = traces("magpie", 10);
        let s = Split::from_spec(&SplitSpec::Auto, &magpie, &ids, None, 3).unwrap();
        assert_eq!(s, Split::magpie_rule(&magpie_keys(&magpie)));
        let synth = traces("synth", 10);
        let s = Split::from_spec(&SplitSpec::Auto, &synth, &ids, None, 3).unwrap();
        assert_eq!(s, Split::by_fraction(10, 0.7, 0.15, 3).unwrap());
        let dir = tempfile::tempdir().unwrap();
        let m = dir.path().join("split.json");
        let want = Split {
            train: vec![0, 1],
            val: vec![],
            test: vec![9],
        };
        std::fs::write(&m, want.to_manifest(&ids)).unwrap();
        let s = Split::from_spec(&SplitSpec::Auto, &magpie, &ids, Some(&m), 3).unwrap();
        assert_eq!(s, want);
        let s = Split::from_spec(&SplitSpec::Manifest(m), &synth, &ids, None, 3).unwrap();
        assert_eq!(s, want);
    }

    /// Survey-trial traces: `paths` paths x both directions x `trials` trials.
    fn survey_traces(paths: usize, trials: usize) -> Vec<Trace> {
        let mut out = traces("synth", paths * trials * 2);
        let names = (0..paths).flat_map(|path| {
            (0..trials).flat_map(move |trial| {
                [false, true].map(|reverse| SurveyTrial {
                    path,
                    reverse,
                    trial,
                })
            })
        });
        for (t, st) in out.iter_mut().zip(names) {
            t.meta.building = "b".into();
            t.meta.trial = st.name();
        }
        out
    }

    fn ids_of(traces: &[Trace]) -> Vec<String> {
        traces.iter().map(|t| t.meta.trial.clone()).collect()
    }

    #[test]
    fn by_path_split_keeps_each_trial_in_one_part_and_every_path_in_each_part() {
        let (paths, trials) = (4, 5);
        let tr = survey_traces(paths, trials);
        let ids = ids_of(&tr);
        let (train, val) = DEFAULT_FRACTIONS;
        let s = Split::by_path(&tr, &ids, train, val, 7).unwrap();
        s.check(tr.len()).unwrap();
        assert!(covers(&s, tr.len()));
        for part in [&s.train, &s.val, &s.test] {
            for path in 0..paths {
                for reverse in [false, true] {
                    let has = part.iter().any(|&i| {
                        SurveyTrial::parse(&tr[i].meta.trial)
                            .is_some_and(|t| t.path == path && t.reverse == reverse)
                    });
                    assert!(has, "path {path} reverse {reverse} missing from a part");
                }
            }
        }
        assert_eq!(Split::by_path(&tr, &ids, train, val, 7).unwrap(), s);
        let other = (8..40).map(|seed| Split::by_path(&tr, &ids, train, val, seed).unwrap());
        assert!(
            other.into_iter().any(|o| o != s),
            "the seed changes the split"
        );
    }

    #[test]
    fn by_path_with_two_trials_puts_one_in_train_and_one_in_test() {
        let tr = survey_traces(3, 2);
        let s = Split::by_path(&tr, &ids_of(&tr), 0.7, 0.15, 0).unwrap();
        assert_eq!((s.train.len(), s.val.len(), s.test.len()), (6, 0, 6));
    }

    #[test]
    fn by_path_rejects_traces_that_are_not_survey_trials_naming_them() {
        let tr = traces("synth", 4);
        let ids: Vec<String> = (0..4).map(|i| format!("sim-csl/{i}")).collect();
        let err = Split::by_path(&tr, &ids, 0.7, 0.15, 0)
            .unwrap_err()
            .to_string();
        assert!(err.contains("sim-csl/0") && err.contains("survey"), "{err}");
    }

    #[test]
    fn auto_split_chooses_by_path_for_survey_trials_and_says_so() {
        let tr = survey_traces(2, 4);
        let ids = ids_of(&tr);
        let auto = Split::from_spec(&SplitSpec::Auto, &tr, &ids, None, 5).unwrap();
        let (train, val) = DEFAULT_FRACTIONS;
        assert_eq!(auto, Split::by_path(&tr, &ids, train, val, 5).unwrap());
        let rule = Split::rule(&SplitSpec::Auto, &tr, None);
        assert_eq!(rule, SplitSpec::ByPath { train, val }.to_string());
        assert_eq!(
            Split::rule(&SplitSpec::Auto, &traces("magpie", 3), None),
            "magpie-rule"
        );
        // The same survey read back from MagPIE files splits by path too.
        let mut on_disk = tr.clone();
        on_disk
            .iter_mut()
            .for_each(|t| t.meta.dataset = DatasetKind::Magpie);
        let back = Split::from_spec(&SplitSpec::Auto, &on_disk, &ids, None, 5).unwrap();
        assert_eq!(back, auto);
        let spec: SplitSpec = "by-path:0.6:0.2".parse().unwrap();
        assert_eq!(
            spec,
            SplitSpec::ByPath {
                train: 0.6,
                val: 0.2
            }
        );
        assert_eq!(spec.to_string().parse::<SplitSpec>().unwrap(), spec);
        assert_eq!(
            "by-path".parse::<SplitSpec>().unwrap(),
            SplitSpec::ByPath { train, val }
        );
        assert!("by-path:0.6".parse::<SplitSpec>().is_err());
    }

    #[test]
    fn missing_manifest_is_an_error_naming_it() {
        let spec = SplitSpec::Manifest("/nonexistent/split.json".into());
        let err = Split::from_spec(&spec, &[], &["a".into()], None, 0).unwrap_err();
        assert!(err.to_string().contains("/nonexistent/split.json"), "{err}");
    }

    #[test]
    fn manifest_lists_ids_per_part() {
        let ids: Vec<String> = ["a", "b", "c"].map(String::from).to_vec();
        let s = Split {
            train: vec![0, 2],
            val: vec![],
            test: vec![1],
        };
        let v: serde_json::Value = serde_json::from_str(&s.to_manifest(&ids)).unwrap();
        assert_eq!(
            v,
            serde_json::json!({"train": ["a", "c"], "val": [], "test": ["b"]})
        );
    }
}
