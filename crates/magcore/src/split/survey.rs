//! The survey rule: trials of every path and direction in every part, no trial in two.
use std::collections::BTreeMap;

use super::Split;
use crate::error::{Error, Result};
use crate::trace::Trace;

impl Split {
    /// Splits survey trials (trial names of [`SurveyTrial`](crate::trace::SurveyTrial), e.g. `p03-rev-t2`) so that
    /// every path and direction has trials in training, validation and test, and no trial is
    /// in two parts: the trials of each (building, path, direction), sorted by trial number,
    /// are cut by [`Split::by_fraction`] with `train_frac`, `val_frac` and a seed drawn from
    /// `seed` and the group. A group of 2 trials gives one to training and one to test, of 1
    /// only training; from 3 on, every part gets at least one.
    ///
    /// Errors name the first trace whose trial is not a survey trial.
    ///
    /// ```
    /// use magcore::split::Split;
    /// use magcore::synth::{generate, Preset, SurveyParams};
    /// let mut cfg = Preset::SimCslPaths.config();
    /// cfg.survey = Some(SurveyParams { minutes: 1.0, path_length_m: [10.0, 12.0], ..SurveyParams::default() });
    /// let traces = generate(&cfg, 1).unwrap().traces;
    /// let ids: Vec<String> = traces.iter().map(|t| t.meta.trial.clone()).collect();
    /// let s = Split::by_path(&traces, &ids, 0.7, 0.15, 0).unwrap();
    /// s.check(traces.len()).unwrap();
    /// assert!(!s.test.is_empty() && !s.val.is_empty());
    /// ```
    pub fn by_path(
        traces: &[Trace],
        ids: &[String],
        train_frac: f64,
        val_frac: f64,
        seed: u64,
    ) -> Result<Split> {
        // (building, path, reversed) -> (trial number, trace index) of its trials.
        type PathKey<'a> = (&'a str, usize, bool);
        let mut groups: BTreeMap<PathKey, Vec<(usize, usize)>> = BTreeMap::new();
        for (i, t) in traces.iter().enumerate() {
            let Some(st) = t.meta.survey_trial() else {
                let id = ids.get(i).map_or(t.meta.trial.as_str(), String::as_str);
                return Err(Error::data(
                    "",
                    format!(
                        "the by-path split needs survey trials (named like p03-rev-t2, the \
                         sim-*-paths buildings); trace {id:?} is not one"
                    ),
                ));
            };
            let key = (t.meta.building.as_str(), st.path, st.reverse);
            groups.entry(key).or_default().push((st.trial, i));
        }
        let mut out = Split::default();
        for (g, members) in groups.values_mut().enumerate() {
            members.sort_unstable();
            let group_seed = seed ^ (g as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            let s = Split::by_fraction(members.len(), train_frac, val_frac, group_seed)?;
            out.train.extend(s.train.iter().map(|&j| members[j].1));
            out.val.extend(s.val.iter().map(|&j| members[j].1));
            out.test.extend(s.test.iter().map(|&j| members[j].1));
        }
        out.sort();
        Ok(out)
    }
}
