//! The MagPIE rule: traces sorted by (live loads, trial number), every fifth to test and
//! every fifth but one to validation, per building.

use super::Split;
use crate::error::{Error, Result};
use crate::trace::Trace;

/// The trial number N of a MagPIE trace's `trial` field: the digits before the first `.`,
/// `-` or `_` (`"3"`, `"3.1"`, `"12_b"`), 0 when there are none.
///
/// ```
/// assert_eq!(magcore::split::magpie_trial_number("12_b"), 12);
/// assert_eq!(magcore::split::magpie_trial_number("x"), 0);
/// ```
pub fn magpie_trial_number(trial: &str) -> u32 {
    trial
        .split(['.', '-', '_'])
        .next()
        .and_then(|n| n.parse().ok())
        .unwrap_or(0)
}

/// The keys of [`Split::magpie_rule`] of the traces: (live-load flag, trial number).
pub fn magpie_keys(traces: &[Trace]) -> Vec<(Option<bool>, u32)> {
    traces
        .iter()
        .map(|t| (t.meta.live_loads, magpie_trial_number(&t.meta.trial)))
        .collect()
}

impl Split {
    /// The MagPIE rule (magpie-format.md §8) for the traces of ONE building, given each
    /// trace's (live-load flag, trial number N): sort by (live-load, N) (`None < false <
    /// true`, ties by index); at sorted position i, `i mod 5 == 4` → test, `== 3` →
    /// validation, else training.
    ///
    /// With fewer than 5 traces the rule would give no test trace, so a one-out variant is
    /// used: the last sorted trace is test (n ≥ 2), the one before it validation (n ≥ 3), the
    /// rest training. For the full leave-one-trial-out protocol use [`Split::leave_one_out`].
    pub fn magpie_rule(keys: &[(Option<bool>, u32)]) -> Split {
        let mut order: Vec<usize> = (0..keys.len()).collect();
        order.sort_by_key(|&i| (keys[i].0, keys[i].1, i));
        let n = order.len();
        let mut s = Split::default();
        for (pos, &i) in order.iter().enumerate() {
            let part = if n >= 5 {
                match pos % 5 {
                    4 => &mut s.test,
                    3 => &mut s.val,
                    _ => &mut s.train,
                }
            } else if n >= 2 && pos == n - 1 {
                &mut s.test
            } else if n >= 3 && pos == n - 2 {
                &mut s.val
            } else {
                &mut s.train
            };
            part.push(i);
        }
        s.sort();
        s
    }

    /// [`Split::magpie_rule`] applied per building (`buildings[i]` is trace i's building)
    /// and merged.
    pub fn magpie_rule_by_building(
        buildings: &[&str],
        keys: &[(Option<bool>, u32)],
    ) -> Result<Split> {
        if buildings.len() != keys.len() {
            return Err(Error::data(
                "",
                format!("{} buildings for {} traces", buildings.len(), keys.len()),
            ));
        }
        let mut groups: Vec<(&str, Vec<usize>)> = Vec::new();
        for (i, b) in buildings.iter().enumerate() {
            match groups.iter_mut().find(|(g, _)| g == b) {
                Some((_, v)) => v.push(i),
                None => groups.push((b, vec![i])),
            }
        }
        let mut out = Split::default();
        for (_, members) in groups {
            let sub: Vec<_> = members.iter().map(|&i| keys[i]).collect();
            let s = Split::magpie_rule(&sub);
            out.train.extend(s.train.iter().map(|&j| members[j]));
            out.val.extend(s.val.iter().map(|&j| members[j]));
            out.test.extend(s.test.iter().map(|&j| members[j]));
        }
        out.sort();
        Ok(out)
    }
}
