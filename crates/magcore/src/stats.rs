//! The one quantile rule of the workspace: linear interpolation between the two nearest
//! order statistics, numpy's default (`np.percentile(v, q)`, `method="linear"`), so the
//! median of an even count is the mean of the two middle values. Every median, percentile
//! and quantile in magloc (error metrics, reader rate checks, summaries, filter reports)
//! goes through [`percentile`] or [`median`].
//!
//! ```
//! use magcore::stats::{median, percentile};
//! assert_eq!(median(&[3.0, 1.0, 2.0, 10.0]), 2.5);
//! assert_eq!(percentile(&[1.0, 2.0, 3.0, 4.0], 90.0), 3.7);
//! assert!(median(&[]).is_nan());
//! ```

/// numpy's `_lerp`: `a + (b − a)·t`, computed from `b` when `t >= 0.5` (bit-identical to numpy).
fn lerp(a: f64, b: f64, t: f64) -> f64 {
    let d = b - a;
    if t >= 0.5 {
        b - d * (1.0 - t)
    } else {
        a + d * t
    }
}

/// The `q`-th percentile (`0 <= q <= 100`) with linear interpolation, as numpy's default
/// `np.percentile(values, q)`. NaN for an empty slice, a NaN value, or `q` out of range.
///
/// ```
/// use magcore::stats::percentile;
/// assert_eq!(percentile(&[1.0, 2.0, 3.0, 4.0], 25.0), 1.75);
/// ```
pub fn percentile(values: &[f64], q: f64) -> f64 {
    if values.is_empty() || !(0.0..=100.0).contains(&q) || values.iter().any(|v| v.is_nan()) {
        return f64::NAN;
    }
    let mut v = values.to_vec();
    v.sort_unstable_by(f64::total_cmp);
    percentile_sorted(&v, q)
}

/// [`percentile`] of already sorted, NaN-free, non-empty values.
pub(crate) fn percentile_sorted(v: &[f64], q: f64) -> f64 {
    let n = v.len();
    let h = (n - 1) as f64 * (q / 100.0);
    let lo = (h.floor() as usize).min(n - 1);
    let hi = (lo + 1).min(n - 1);
    lerp(v[lo], v[hi], h - lo as f64)
}

/// The median under the rule of [`percentile`] (NaN for an empty slice or a NaN value).
pub fn median(values: &[f64]) -> f64 {
    percentile(values, 50.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    // Reference values: numpy's documented examples and, for the rest, this pure-Python
    // transcription of numpy's default ('linear') percentile (numpy is not installed here):
    //
    //   def pct(a, q):
    //       a = sorted(a); n = len(a); h = (n - 1) * (q / 100)
    //       lo = min(int(h // 1), n - 1); hi = min(lo + 1, n - 1); t = h - lo
    //       d = a[hi] - a[lo]
    //       return a[hi] - d * (1 - t) if t >= 0.5 else a[lo] + d * t
    //
    // e.g. pct([10, 7, 4, 3, 2, 1], 50) == 3.5 (numpy docs), pct([1, 2, 3, 4], 25) == 1.75.
    #[test]
    fn percentile_matches_numpy_linear() {
        let cases: &[(&[f64], f64, f64)] = &[
            (&[10.0, 7.0, 4.0, 3.0, 2.0, 1.0], 50.0, 3.5),
            (&[1.0, 2.0, 3.0, 4.0], 25.0, 1.75),
            (&[1.0, 2.0, 3.0, 4.0], 0.0, 1.0),
            (&[1.0, 2.0, 3.0, 4.0], 100.0, 4.0),
            (&[15.0, 20.0, 35.0, 40.0, 50.0], 40.0, 29.0),
            (&[15.0, 20.0, 35.0, 40.0, 50.0], 90.0, 46.0),
            (
                &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0],
                90.0,
                9.1,
            ),
            (
                &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0],
                95.0,
                9.55,
            ),
            (&[3.0], 37.0, 3.0),
            (&[0.5, 0.25], 75.0, 0.4375),
        ];
        for &(v, q, want) in cases {
            let got = percentile(v, q);
            assert!(
                (got - want).abs() < 1e-12,
                "pct({v:?}, {q}) = {got}, numpy {want}"
            );
        }
        assert!(percentile(&[], 50.0).is_nan());
        assert!(percentile(&[1.0], 101.0).is_nan());
        assert!(percentile(&[1.0, f64::NAN], 50.0).is_nan());
    }

    #[test]
    fn median_of_an_even_count_is_the_mean_of_the_middle_two() {
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(median(&[5.0]), 5.0);
    }
}
