//! Uniform-grid resampling of irregular sensor streams.
//!
//! Readers get several streams with their own timestamps (seconds, strictly increasing).
//! [`segments`] finds where all of them overlap and cuts that overlap at every gap longer
//! than `max_gap_s`; [`grid`] lays a uniform clock over one [`Segment`]; the `interp_*`
//! functions sample a stream on that clock (linear for vectors and positions, sign-aligned
//! nlerp for quaternions). Nothing is ever extrapolated: a grid built by [`grid`] from a
//! segment of [`segments`] lies inside every stream's time range.
//!
//! ```
//! use magcore::resample::{grid, interp_scalar, segments};
//! let t = [0.0, 0.1, 0.2, 0.9, 1.0];
//! let v = [0.0, 1.0, 2.0, 9.0, 10.0];
//! let segs = segments(&[&t], 0.2); // the 0.7 s step is a gap
//! assert_eq!(segs.len(), 2);
//! let g = grid(segs[0], 20.0); // 0.0, 0.05, ..., 0.2
//! assert_eq!(g.len(), 5);
//! let x = interp_scalar(&t, &v, &g);
//! assert!((x[1] - 0.5).abs() < 1e-12);
//! ```
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// Default longest step, in seconds, that interpolation may bridge.
pub const DEFAULT_MAX_GAP_S: f64 = 0.2;

/// A closed time interval `[start_s, end_s]` in seconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// First instant.
    pub start_s: f64,
    /// Last instant (`>= start_s`).
    pub end_s: f64,
}

impl Segment {
    /// Duration in seconds.
    pub fn duration_s(&self) -> f64 {
        self.end_s - self.start_s
    }

    /// The intersection with `[start_s, end_s]`, if not empty.
    pub fn clip(&self, start_s: f64, end_s: f64) -> Option<Segment> {
        let a = self.start_s.max(start_s);
        let b = self.end_s.min(end_s);
        (a <= b).then_some(Segment {
            start_s: a,
            end_s: b,
        })
    }
}

/// The overlap of all streams' time ranges, split at every step longer than `max_gap_s` in
/// any stream. Each `streams[i]` is a strictly increasing list of times in seconds.
///
/// Returns no segment when a stream is empty or the ranges do not overlap. A gap removes the
/// open interval between its two samples, so neighbouring segments end and start on samples.
/// Segments of zero duration are left out.
pub fn segments(streams: &[&[f64]], max_gap_s: f64) -> Vec<Segment> {
    let mut start = f64::NEG_INFINITY;
    let mut end = f64::INFINITY;
    for s in streams {
        match (s.first(), s.last()) {
            (Some(&a), Some(&b)) => {
                start = start.max(a);
                end = end.min(b);
            }
            _ => return Vec::new(),
        }
    }
    if streams.is_empty() || start.partial_cmp(&end) != Some(std::cmp::Ordering::Less) {
        return Vec::new();
    }
    let mut gaps: Vec<(f64, f64)> = Vec::new();
    for s in streams {
        for w in s.windows(2) {
            if w[1] - w[0] > max_gap_s && w[1] > start && w[0] < end {
                gaps.push((w[0], w[1]));
            }
        }
    }
    gaps.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut out = Vec::with_capacity(gaps.len() + 1);
    let mut cur = start;
    for (a, b) in gaps {
        if a > cur {
            out.push(Segment {
                start_s: cur,
                end_s: a.min(end),
            });
        }
        cur = cur.max(b);
    }
    if cur < end {
        out.push(Segment {
            start_s: cur,
            end_s: end,
        });
    }
    out
}

/// Uniform times `start_s + k / rate_hz` for all `k` with the time `<= end_s` (within 1e-9 s).
/// Returns an empty grid for a non-positive or non-finite rate.
pub fn grid(seg: Segment, rate_hz: f64) -> Vec<f64> {
    let d = seg.duration_s();
    if !(rate_hz.is_finite() && rate_hz > 0.0 && d.is_finite() && d >= 0.0) {
        return Vec::new();
    }
    let steps = (seg.duration_s() * rate_hz + 1e-9).floor();
    if !(steps.is_finite() && steps < 1e9) {
        return Vec::new();
    }
    let n = steps as usize + 1;
    (0..n)
        .map(|k| (seg.start_s + k as f64 / rate_hz).min(seg.end_s))
        .collect()
}

/// What a [`StreamResampler`] did with a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Continuity {
    /// The first sample: the clock starts at its time.
    Start,
    /// Within `max_gap_s` of the previous sample: the clock runs on.
    Continued,
    /// More than `max_gap_s` after the previous sample: nothing is interpolated across the
    /// gap (the offline readers split a recording there, [`segments`]); the clock starts
    /// over at this sample.
    Gap,
}

/// The uniform clock of [`grid`] and the linear interpolation of [`interp_vec3`], one
/// sample at a time, for samples that arrive at any rate or with jittered times: each pushed
/// sample yields the grid samples it completes. On a gap-free stretch it gives the same
/// numbers as the offline path (a test holds it to 1e-12).
///
/// ```
/// use magcore::resample::{Continuity, StreamResampler};
/// let mut r = StreamResampler::<1>::new(50.0, 0.2).unwrap();
/// let mut out = Vec::new();
/// assert_eq!(r.push(0.0, [0.0], &mut out).unwrap(), Continuity::Start);
/// r.push(0.01, [1.0], &mut out).unwrap(); // 100 Hz in: nothing due yet
/// r.push(0.02, [2.0], &mut out).unwrap();
/// assert_eq!(out, [(0.0, [0.0]), (0.02, [2.0])]);
/// assert!(r.push(0.015, [9.0], &mut out).unwrap_err().to_string().contains("backwards"));
/// assert_eq!(r.push(1.0, [3.0], &mut out).unwrap(), Continuity::Gap);
/// ```
#[derive(Debug, Clone)]
pub struct StreamResampler<const N: usize> {
    rate_hz: f64,
    max_gap_s: f64,
    /// Time of the clock's first tick.
    start_s: f64,
    /// Index of the next tick due.
    next_k: u64,
    /// The last sample pushed.
    prev: Option<(f64, [f64; N])>,
}

impl<const N: usize> StreamResampler<N> {
    /// A clock of `rate_hz` that bridges steps up to `max_gap_s` seconds.
    pub fn new(rate_hz: f64, max_gap_s: f64) -> crate::Result<Self> {
        if !(rate_hz.is_finite() && rate_hz > 0.0) {
            return Err(crate::Error::config(
                "rate_hz",
                format!("{rate_hz} is not a positive number"),
            ));
        }
        if !(max_gap_s.is_finite() && max_gap_s > 0.0) {
            return Err(crate::Error::config(
                "max_gap_s",
                format!("{max_gap_s} is not a positive number"),
            ));
        }
        Ok(StreamResampler {
            rate_hz,
            max_gap_s,
            start_s: 0.0,
            next_k: 0,
            prev: None,
        })
    }

    /// Feeds the sample `v` taken at `t_s` (seconds, increasing) and appends to `out` the
    /// ticks `(time, value)` it completes. A time that is not finite, repeats or goes
    /// backwards is an error, and the sample is not taken.
    pub fn push(
        &mut self,
        t_s: f64,
        v: [f64; N],
        out: &mut Vec<(f64, [f64; N])>,
    ) -> crate::Result<Continuity> {
        let bad = |m: String| crate::Error::data("stream", m);
        if !t_s.is_finite() || v.iter().any(|x| !x.is_finite()) {
            return Err(bad(format!("sample at {t_s} s is not finite")));
        }
        let Some((tp, vp)) = self.prev else {
            self.start(t_s, v, out);
            return Ok(Continuity::Start);
        };
        if t_s <= tp {
            let how = if t_s == tp {
                "repeats"
            } else {
                "went backwards"
            };
            return Err(bad(format!(
                "time {how}: a sample at {t_s} s after one at {tp} s (samples must come in \
                 increasing time)"
            )));
        }
        if t_s - tp > self.max_gap_s {
            self.start(t_s, v, out);
            return Ok(Continuity::Gap);
        }
        loop {
            let g = self.start_s + self.next_k as f64 / self.rate_hz;
            if g > t_s + 1e-9 {
                break;
            }
            let value = if g >= t_s {
                v
            } else {
                let f = ((g - tp) / (t_s - tp)).clamp(0.0, 1.0);
                std::array::from_fn(|c| vp[c] + (v[c] - vp[c]) * f)
            };
            out.push((g.min(t_s), value));
            self.next_k += 1;
        }
        self.prev = Some((t_s, v));
        Ok(Continuity::Continued)
    }

    /// Starts the clock at the sample `(t_s, v)`, its first tick.
    fn start(&mut self, t_s: f64, v: [f64; N], out: &mut Vec<(f64, [f64; N])>) {
        (self.start_s, self.next_k, self.prev) = (t_s, 1, Some((t_s, v)));
        out.push((t_s, v));
    }
}

/// Walks a sorted time list once for a sorted grid and yields, per grid time, the two
/// neighbouring sample indices and the fraction between them (clamped to the ends).
struct Brackets<'a> {
    t: &'a [f64],
    grid: std::slice::Iter<'a, f64>,
    i: usize,
}

impl Iterator for Brackets<'_> {
    type Item = (usize, usize, f64);

    fn next(&mut self) -> Option<Self::Item> {
        let g = *self.grid.next()?;
        let n = self.t.len();
        if n == 0 {
            return None;
        }
        while self.i + 1 < n && self.t[self.i + 1] <= g {
            self.i += 1;
        }
        let i = self.i;
        if i + 1 >= n || g <= self.t[i] {
            return Some((i, i, 0.0));
        }
        let dt = self.t[i + 1] - self.t[i];
        let f = if dt > 0.0 {
            ((g - self.t[i]) / dt).clamp(0.0, 1.0)
        } else {
            0.0
        };
        Some((i, i + 1, f))
    }
}

fn brackets<'a>(t: &'a [f64], grid: &'a [f64]) -> Brackets<'a> {
    Brackets {
        t,
        grid: grid.iter(),
        i: 0,
    }
}

/// Linear interpolation of a 3-vector stream `(t_s, v)` at the sorted times `grid`.
/// Times outside the stream's range take the end values; extra elements of the longer of
/// `t_s`, `v` are ignored. Returns an empty vector for an empty stream.
pub fn interp_vec3(t_s: &[f64], v: &[Vector3<f64>], grid: &[f64]) -> Vec<Vector3<f64>> {
    let n = t_s.len().min(v.len());
    brackets(&t_s[..n], grid)
        .map(|(i, j, f)| v[i] + (v[j] - v[i]) * f)
        .collect()
}

/// Linear interpolation of an (x, y) stream at the sorted times `grid` (see [`interp_vec3`]).
pub fn interp_xy(t_s: &[f64], v: &[[f64; 2]], grid: &[f64]) -> Vec<[f64; 2]> {
    let n = t_s.len().min(v.len());
    brackets(&t_s[..n], grid)
        .map(|(i, j, f)| {
            [
                v[i][0] + (v[j][0] - v[i][0]) * f,
                v[i][1] + (v[j][1] - v[i][1]) * f,
            ]
        })
        .collect()
}

/// Linear interpolation of a scalar stream at the sorted times `grid` (see [`interp_vec3`]).
pub fn interp_scalar(t_s: &[f64], v: &[f64], grid: &[f64]) -> Vec<f64> {
    let n = t_s.len().min(v.len());
    brackets(&t_s[..n], grid)
        .map(|(i, j, f)| v[i] + (v[j] - v[i]) * f)
        .collect()
}

/// Sign-aligned normalized linear interpolation (nlerp) of a rotation stream at the sorted
/// times `grid`: `q` and `-q` are the same rotation, so the second quaternion is flipped
/// when the two point into opposite half-spaces.
pub fn interp_quat(
    t_s: &[f64],
    q: &[UnitQuaternion<f64>],
    grid: &[f64],
) -> Vec<UnitQuaternion<f64>> {
    let n = t_s.len().min(q.len());
    brackets(&t_s[..n], grid)
        .map(|(i, j, f)| nlerp(&q[i], &q[j], f))
        .collect()
}

/// Sign-aligned nlerp between two rotations; `f = 0` gives `a`, `f = 1` gives `b`.
pub fn nlerp(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>, f: f64) -> UnitQuaternion<f64> {
    let qa: &Quaternion<f64> = a.as_ref();
    let mut qb: Quaternion<f64> = *b.as_ref();
    if qa.dot(&qb) < 0.0 {
        qb = -qb;
    }
    let mix = qa * (1.0 - f) + qb * f;
    if mix.norm() > 1e-12 {
        UnitQuaternion::from_quaternion(mix)
    } else {
        *a
    }
}

/// Median sampling rate `1 / median(Δt)` of a sorted time list in seconds, if it has two
/// samples and a positive median step.
pub fn median_rate_hz(t_s: &[f64]) -> Option<f64> {
    let dt = median_step(t_s)?;
    (dt > 0.0).then(|| 1.0 / dt)
}

/// Median of the steps of a time list, if it has two samples.
pub fn median_step(t: &[f64]) -> Option<f64> {
    if t.len() < 2 {
        return None;
    }
    let d: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    Some(crate::stats::median(&d)).filter(|m| !m.is_nan())
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn span(start_s: f64, end_s: f64) -> Segment {
        Segment { start_s, end_s }
    }

    #[test]
    fn segments_cover_the_overlap_only() {
        let a = [0.0, 0.1, 0.2, 0.3, 0.4];
        let b = [0.15, 0.25, 0.35, 0.45];
        assert_eq!(segments(&[&a, &b], 0.2), vec![span(0.15, 0.4)]);
    }

    #[test]
    fn segments_split_at_gaps_in_any_stream() {
        let a: Vec<f64> = (0..=100).map(|k| k as f64 * 0.02).collect();
        let b = [0.0, 0.5, 0.6, 2.0];
        assert_eq!(segments(&[&a, &b], 0.2), vec![span(0.5, 0.6)]);
    }

    #[test]
    fn segments_are_empty_without_overlap_or_data() {
        assert!(segments(&[&[0.0, 1.0], &[2.0, 3.0]], 0.2).is_empty());
        assert!(segments(&[&[0.0, 1.0], &[1.0, 3.0]], 0.2).is_empty());
        assert!(segments(&[&[0.0, 1.0], &[]], 0.2).is_empty());
        assert!(segments(&[], 0.2).is_empty());
    }

    #[test]
    fn grid_stays_inside_the_segment() {
        let g = grid(span(0.013, 1.0), 50.0);
        assert_eq!(g.len(), 50);
        assert!(g.iter().all(|&t| (0.013..=1.0).contains(&t)));
        assert_relative_eq!(g[1] - g[0], 0.02, epsilon = 1e-12);
        assert!(
            grid(
                Segment {
                    start_s: 0.0,
                    end_s: 1.0
                },
                0.0
            )
            .is_empty()
        );
    }

    #[test]
    fn interp_vec3_is_linear_between_samples() {
        let t = [0.0, 1.0, 3.0];
        let v = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 2.0, 3.0),
            Vector3::new(3.0, 2.0, 1.0),
        ];
        let out = interp_vec3(&t, &v, &[0.0, 0.5, 1.0, 2.0, 3.0]);
        assert_relative_eq!(out[1], Vector3::new(0.5, 1.0, 1.5));
        assert_relative_eq!(out[2], v[1]);
        assert_relative_eq!(out[3], Vector3::new(2.0, 2.0, 2.0));
        assert_relative_eq!(out[4], v[2]);
    }

    #[test]
    fn interp_xy_and_scalar_match_the_line() {
        let t = [0.0, 2.0];
        let p = interp_xy(&t, &[[0.0, 10.0], [4.0, 0.0]], &[0.5, 1.5]);
        assert_relative_eq!(p[0][0], 1.0);
        assert_relative_eq!(p[1][1], 2.5);
        let s = interp_scalar(&t, &[1.0, 3.0], &[1.0]);
        assert_relative_eq!(s[0], 2.0);
    }

    #[test]
    fn interp_quat_takes_the_short_way_despite_sign_flips() {
        let a = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.0);
        let b = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.4);
        let b_flipped = UnitQuaternion::new_unchecked(-b.into_inner());
        let out = interp_quat(&[0.0, 1.0], &[a, b_flipped], &[0.5]);
        assert_relative_eq!(
            out[0].angle_to(&UnitQuaternion::from_euler_angles(0.0, 0.0, 0.2)),
            0.0,
            epsilon = 1e-9
        );
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
        #[test]
        fn grids_never_leave_a_stream_or_enter_a_gap(
            steps_a in proptest::collection::vec(0.001f64..0.5, 2..200),
            steps_b in proptest::collection::vec(0.001f64..0.5, 2..200),
            start_b in -1.0f64..1.0,
            rate in 1.0f64..200.0,
        ) {
            let cum = |start: f64, steps: &[f64]| -> Vec<f64> {
                std::iter::once(start).chain(steps.iter().scan(start, |t, d| { *t += d; Some(*t) })).collect()
            };
            let a = cum(0.0, &steps_a);
            let b = cum(start_b, &steps_b);
            let v: Vec<f64> = (0..a.len()).map(|k| k as f64).collect();
            for seg in segments(&[&a, &b], 0.2) {
                let g = grid(seg, rate);
                for &t in &g {
                    for s in [&a, &b] {
                        proptest::prop_assert!(t >= s[0] && t <= s[s.len() - 1]);
                        // no grid time strictly inside a step longer than the gap limit
                        proptest::prop_assert!(!s.windows(2).any(|w| w[1] - w[0] > 0.2 && t > w[0] && t < w[1]));
                    }
                }
                // linear interpolation of the sample index is monotone and within range
                let x = interp_scalar(&a, &v, &g);
                proptest::prop_assert!(x.windows(2).all(|w| w[1] >= w[0] - 1e-9));
                proptest::prop_assert!(x.iter().all(|&y| (0.0..=(a.len() - 1) as f64).contains(&y)));
            }
        }
    }

    #[test]
    fn median_rate_of_a_jittered_50_hz_clock_is_50() {
        let t: Vec<f64> = (0..100)
            .map(|k| k as f64 * 0.02 + if k % 3 == 0 { 0.001 } else { 0.0 })
            .collect();
        assert_relative_eq!(median_rate_hz(&t).unwrap(), 50.0, epsilon = 1e-6);
        assert!(median_rate_hz(&[1.0]).is_none());
    }

    #[test]
    fn the_stream_resampler_gives_the_offline_grid_and_values() {
        // Jittered 100 Hz samples with one 0.5 s gap.
        let mut t = Vec::new();
        let mut x = 0.0;
        for k in 0..400 {
            x += 0.01 + 0.003 * ((k * 7919) % 13) as f64 / 13.0;
            if k == 250 {
                x += 0.5;
            }
            t.push(x);
        }
        let v: Vec<Vector3<f64>> = t
            .iter()
            .map(|&s| Vector3::new(s.sin(), (3.0 * s).cos(), s * s))
            .collect();
        let mut offline = Vec::new();
        for seg in segments(&[&t], 0.2) {
            let g = grid(seg, 50.0);
            let vals = interp_vec3(&t, &v, &g);
            offline.extend(g.into_iter().zip(vals));
        }
        let mut r = StreamResampler::<3>::new(50.0, 0.2).unwrap();
        let (mut out, mut gaps) = (Vec::new(), 0);
        for (s, x) in t.iter().zip(&v) {
            if r.push(*s, [x.x, x.y, x.z], &mut out).unwrap() == Continuity::Gap {
                gaps += 1;
            }
        }
        assert_eq!(gaps, 1);
        assert_eq!(out.len(), offline.len());
        for ((ts, a), (to, b)) in out.iter().zip(&offline) {
            assert!((ts - to).abs() < 1e-9, "{ts} {to}");
            for c in 0..3 {
                assert!((a[c] - b[c]).abs() < 1e-12, "{ts}: {a:?} {b:?}");
            }
        }
    }
}
