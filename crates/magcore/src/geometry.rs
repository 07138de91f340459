//! Plane geometry of positions `[x, y]` in metres: the one distance, the one path length,
//! and the one definition of "covered by training positions" ([`NearestIndex`]).
//!
//! ```
//! use magcore::geometry::{distance, path_length, NearestIndex};
//! assert_eq!(distance([0.0, 0.0], [3.0, 4.0]), 5.0);
//! assert_eq!(path_length(&[[0.0, 0.0], [3.0, 4.0], [3.0, 5.0]]), 6.0);
//! let train = NearestIndex::new(&[[0.0, 0.0], [10.0, 0.0]]);
//! assert_eq!(train.distance([7.0, 0.0]), 3.0);
//! assert!(train.covers([7.0, 0.0], 3.0) && !train.covers([5.0, 0.0], 3.0));
//! ```
use std::collections::HashMap;

/// Euclidean distance between two positions, m.
pub fn distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Length of the polyline through `points`, m (0 for fewer than two points).
pub fn path_length(points: &[[f64; 2]]) -> f64 {
    points.windows(2).map(|w| distance(w[0], w[1])).sum()
}

/// Exact nearest-neighbour distances to a fixed set of positions (a hash grid searched in
/// rings). A position is *covered* when its nearest training position is within a radius:
/// the coverage definition of the evaluation reports and the particle filter's metrics.
#[derive(Debug, Clone)]
pub struct NearestIndex {
    cell_m: f64,
    grid: HashMap<(i64, i64), Vec<[f64; 2]>>,
}

impl NearestIndex {
    /// Grid cell of the index, m (a performance knob only: answers are exact).
    const CELL_M: f64 = 3.0;

    /// Indexes `points` (non-finite points are ignored).
    pub fn new(points: &[[f64; 2]]) -> Self {
        let mut grid: HashMap<(i64, i64), Vec<[f64; 2]>> = HashMap::new();
        for &p in points
            .iter()
            .filter(|p| p[0].is_finite() && p[1].is_finite())
        {
            grid.entry(Self::key(p, Self::CELL_M)).or_default().push(p);
        }
        NearestIndex {
            cell_m: Self::CELL_M,
            grid,
        }
    }

    fn key(p: [f64; 2], cell: f64) -> (i64, i64) {
        ((p[0] / cell).floor() as i64, (p[1] / cell).floor() as i64)
    }

    /// Distance from `q` to the nearest indexed point (infinite for an empty index or a
    /// non-finite `q`).
    pub fn distance(&self, q: [f64; 2]) -> f64 {
        if self.grid.is_empty() || !q[0].is_finite() || !q[1].is_finite() {
            return f64::INFINITY;
        }
        let (cx, cy) = Self::key(q, self.cell_m);
        let mut best = f64::INFINITY;
        // Search rings outwards until a hit; a point in ring r is at least (r - 1) cells
        // away, so once `best` is within r cells no further ring can beat it.
        for r in 0i64.. {
            for dx in -r..=r {
                for dy in -r..=r {
                    if dx.abs() != r && dy.abs() != r {
                        continue;
                    }
                    if let Some(v) = self.grid.get(&(cx + dx, cy + dy)) {
                        for &p in v {
                            best = best.min(distance(p, q));
                        }
                    }
                }
            }
            if best <= r as f64 * self.cell_m {
                break;
            }
        }
        best
    }

    /// Whether `q` lies within `radius_m` of an indexed point.
    pub fn covers(&self, q: [f64; 2], radius_m: f64) -> bool {
        self.distance(q) <= radius_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn nearest_distance_is_exact_on_examples() {
        let idx = NearestIndex::new(&[[0.0, 0.0], [10.0, 0.0], [50.0, 50.0]]);
        let d: Vec<f64> = [[1.0, 0.0], [7.0, 0.0], [40.0, 50.0], [0.0, 0.0]]
            .iter()
            .map(|&q| idx.distance(q))
            .collect();
        assert_eq!(d, vec![1.0, 3.0, 10.0, 0.0]);
        assert_eq!(NearestIndex::new(&[]).distance([0.0, 0.0]), f64::INFINITY);
    }

    proptest! {
        #[test]
        fn nearest_distance_matches_brute_force(
            pts in proptest::collection::vec((-60.0..60.0f64, -60.0..60.0f64), 1..40),
            q in (-100.0..100.0f64, -100.0..100.0f64),
        ) {
            let pts: Vec<[f64; 2]> = pts.into_iter().map(|(x, y)| [x, y]).collect();
            let q = [q.0, q.1];
            let brute = pts.iter().map(|&p| distance(p, q)).fold(f64::INFINITY, f64::min);
            prop_assert_eq!(NearestIndex::new(&pts).distance(q), brute);
        }
    }
}
