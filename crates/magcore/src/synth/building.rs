//! [`Building`]: a corridor graph inside a rectangular footprint, plus where the steel is.
//!
//! The footprint spans `[0, W] x [0, H]` metres (x east, y north). Corridors run along
//! `lines_x` north-south and `lines_y` east-west lines (jittered positions); the outer lines
//! form a perimeter loop inset by `margin_m` from the outer walls, and a fraction of the
//! interior corridor pieces is removed while every junction keeps at least two corridors
//! (so a walker never has to turn back) and the graph stays connected.
use rand::RngExt;
use serde::{Deserialize, Serialize};

use super::SimRng;
use super::checks::{Checks, within};
use super::random::uniform;
use crate::error::Result;
use crate::geometry::distance;

/// Parameters of the building generator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BuildingParams {
    /// Footprint width (east) and height (north), metres.
    pub footprint_m: [f64; 2],
    /// Inset of the perimeter corridor axis from the outer walls, metres.
    pub margin_m: f64,
    /// Number of north-south corridor lines (>= 2).
    pub lines_x: usize,
    /// Number of east-west corridor lines (>= 2).
    pub lines_y: usize,
    /// Uniform jitter of interior line positions, metres.
    pub line_jitter_m: f64,
    /// Mean corridor width, metres (each corridor is clipped to 1.8-3 m).
    pub corridor_width_m: f64,
    /// Uniform jitter of each corridor's width, metres.
    pub width_jitter_m: f64,
    /// Fraction of interior corridor pieces to remove (0-1).
    pub drop_fraction: f64,
    /// Spacing of the steel column grid, metres.
    pub column_grid_m: f64,
    /// Distance of a column behind the corridor wall, metres.
    pub column_wall_offset_m: f64,
    /// Number of elevator shafts.
    pub elevators: usize,
    /// Number of stair cases.
    pub stairs: usize,
    /// Cast-iron radiators along the outer walls.
    pub radiators: bool,
    /// Spacing of radiators, metres.
    pub radiator_spacing_m: f64,
    /// Live loads (carts, chairs) placed in the corridors per session (0 = none).
    pub live_loads: usize,
    /// Number of sessions between which the live loads move (>= 1).
    pub live_load_sessions: usize,
}

impl Default for BuildingParams {
    fn default() -> Self {
        BuildingParams {
            footprint_m: [40.0, 25.0],
            margin_m: 2.5,
            lines_x: 4,
            lines_y: 3,
            line_jitter_m: 1.5,
            corridor_width_m: 2.2,
            width_jitter_m: 0.3,
            drop_fraction: 0.2,
            column_grid_m: 7.5,
            column_wall_offset_m: 0.3,
            elevators: 1,
            stairs: 2,
            radiators: false,
            radiator_spacing_m: 3.5,
            live_loads: 0,
            live_load_sessions: 1,
        }
    }
}

impl BuildingParams {
    /// Checks the ranges; errors name the key (`building.<field>`).
    pub fn validate(&self) -> Result<()> {
        let check = Checks("building.");
        let [w, h] = self.footprint_m;
        if !(w.is_finite()
            && h.is_finite()
            && (10.0..=1000.0).contains(&w)
            && (10.0..=1000.0).contains(&h))
        {
            return check.bad("footprint_m", "both sides must be 10-1000 m");
        }
        if !(self.margin_m >= 1.5 && 2.0 * self.margin_m + 6.0 <= w.min(h)) {
            return check.bad(
                "margin_m",
                "must be >= 1.5 m and leave at least 6 m between opposite corridors",
            );
        }
        within!(check, self.lines_x, 2..=50, "")?;
        within!(check, self.lines_y, 2..=50, "")?;
        let min_gap = ((w - 2.0 * self.margin_m) / (self.lines_x - 1) as f64)
            .min((h - 2.0 * self.margin_m) / (self.lines_y - 1) as f64);
        if min_gap < 6.0 {
            return check.bad(
                "lines_x",
                "corridor lines would be closer than 6 m: use fewer lines or a larger footprint",
            );
        }
        if !(self.line_jitter_m >= 0.0 && self.line_jitter_m <= 0.2 * min_gap) {
            return check.bad(
                "line_jitter_m",
                "must be >= 0 and at most 20 % of the line spacing",
            );
        }
        within!(check, self.corridor_width_m, 1.8..=3.0, " m")?;
        within!(check, self.width_jitter_m, 0.0..=0.6, " m")?;
        within!(check, self.drop_fraction, 0.0..=1.0, "")?;
        if !(self.column_grid_m >= 3.0 && self.column_grid_m.is_finite()) {
            return check.bad("column_grid_m", "must be >= 3 m");
        }
        within!(check, self.column_wall_offset_m, 0.3..=2.0, " m")?;
        if self.elevators > 20 || self.stairs > 20 {
            return check.bad("elevators", "at most 20 elevators and 20 stairs");
        }
        if !(self.radiator_spacing_m >= 1.0 && self.radiator_spacing_m.is_finite()) {
            return check.bad("radiator_spacing_m", "must be >= 1 m");
        }
        if self.live_loads > 100 {
            return check.bad("live_loads", "at most 100");
        }
        within!(check, self.live_load_sessions, 1..=100, "")?;
        Ok(())
    }
}

/// One corridor: a straight piece between two nodes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Corridor {
    /// First node index.
    pub a: usize,
    /// Second node index.
    pub b: usize,
    /// Width, metres.
    pub width_m: f64,
}

/// A synthetic building: footprint, corridor graph and the positions of magnetic objects.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Building {
    /// Name (the preset name, e.g. `sim-csl`).
    pub name: String,
    /// Footprint width and height, metres (origin at the south-west corner).
    pub footprint_m: [f64; 2],
    /// Junction and corner positions (x, y), metres.
    pub nodes: Vec<[f64; 2]>,
    /// Corridors between nodes.
    pub corridors: Vec<Corridor>,
    /// Steel columns (x, y), in walls or rooms, never inside a corridor.
    pub columns: Vec<[f64; 2]>,
    /// Elevator shaft centres (x, y).
    pub elevators: Vec<[f64; 2]>,
    /// Stair steel centres (x, y).
    pub stairs: Vec<[f64; 2]>,
    /// Radiators (x, y) along the outer walls.
    pub radiators: Vec<[f64; 2]>,
    /// Live-load positions (x, y) per session; empty when there are none.
    pub live_loads: Vec<Vec<[f64; 2]>>,
}

/// Distance from `p` to the segment `a`-`b`, and the parameter of the closest point (0-1).
pub(crate) fn segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> (f64, f64) {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let l2 = dx * dx + dy * dy;
    let u = if l2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (cx, cy) = (a[0] + u * dx, a[1] + u * dy);
    ((p[0] - cx).hypot(p[1] - cy), u)
}

impl Building {
    /// Generates a building from `params` with `rng` (deterministic for a given RNG state).
    pub fn generate(name: &str, params: &BuildingParams, rng: &mut SimRng) -> Result<Building> {
        params.validate()?;
        let [w, h] = params.footprint_m;
        let m = params.margin_m;
        let lines = |n: usize, len: f64, rng: &mut SimRng| -> Vec<f64> {
            let gap = (len - 2.0 * m) / (n - 1) as f64;
            (0..n)
                .map(|i| {
                    let base = m + i as f64 * gap;
                    if i == 0 || i + 1 == n {
                        base
                    } else {
                        base + uniform(rng, [-1.0, 1.0]) * params.line_jitter_m
                    }
                })
                .collect()
        };
        let xs = lines(params.lines_x, w, rng);
        let ys = lines(params.lines_y, h, rng);
        let (nx, ny) = (xs.len(), ys.len());
        let nodes: Vec<[f64; 2]> = (0..ny)
            .flat_map(|iy| xs.iter().map(move |&x| (x, iy)))
            .map(|(x, iy)| [x, ys[iy]])
            .collect();
        let id = |ix: usize, iy: usize| iy * nx + ix;
        // (a, b, perimeter)
        let mut edges: Vec<(usize, usize, bool)> = Vec::new();
        for iy in 0..ny {
            for ix in 0..nx - 1 {
                edges.push((id(ix, iy), id(ix + 1, iy), iy == 0 || iy + 1 == ny));
            }
        }
        for ix in 0..nx {
            for iy in 0..ny - 1 {
                edges.push((id(ix, iy), id(ix, iy + 1), ix == 0 || ix + 1 == nx));
            }
        }
        // Drop interior pieces, keeping degree >= 2 and connectivity.
        let interior: Vec<usize> = (0..edges.len()).filter(|&e| !edges[e].2).collect();
        let n_drop = (params.drop_fraction * interior.len() as f64).round() as usize;
        let mut order = interior;
        for i in (1..order.len()).rev() {
            let j = rng.random_range(0..=i);
            order.swap(i, j);
        }
        let mut alive = vec![true; edges.len()];
        let mut dropped = 0;
        for &e in &order {
            if dropped >= n_drop {
                break;
            }
            alive[e] = false;
            let deg = |n: usize| {
                edges
                    .iter()
                    .zip(&alive)
                    .filter(|(ed, al)| **al && (ed.0 == n || ed.1 == n))
                    .count()
            };
            let (a, b, _) = edges[e];
            let ok_deg = |n: usize| {
                let d = deg(n);
                d == 0 || d >= 2
            };
            if ok_deg(a) && ok_deg(b) && connected(nodes.len(), &edges, &alive) {
                dropped += 1;
            } else {
                alive[e] = true;
            }
        }
        let mut corridors = Vec::new();
        for (e, &(a, b, _)) in edges.iter().enumerate() {
            if alive[e] {
                let width_m = (params.corridor_width_m
                    + uniform(rng, [-1.0, 1.0]) * params.width_jitter_m)
                    .clamp(1.8, 3.0);
                corridors.push(Corridor { a, b, width_m });
            }
        }
        let mut b = Building {
            name: name.to_string(),
            footprint_m: params.footprint_m,
            nodes,
            corridors,
            columns: Vec::new(),
            elevators: Vec::new(),
            stairs: Vec::new(),
            radiators: Vec::new(),
            live_loads: Vec::new(),
        };
        b.place_objects(params, rng);
        Ok(b)
    }

    /// Distance from `p` to the corridor space: negative inside a corridor (minus the depth),
    /// positive outside (distance to the nearest corridor wall).
    pub fn wall_distance(&self, p: [f64; 2]) -> f64 {
        self.corridors
            .iter()
            .map(|c| segment_distance(p, self.nodes[c.a], self.nodes[c.b]).0 - 0.5 * c.width_m)
            .fold(f64::INFINITY, f64::min)
    }

    /// True when `p` lies inside some corridor.
    pub fn contains(&self, p: [f64; 2]) -> bool {
        self.wall_distance(p) <= 0.0
    }

    /// Total corridor network length (axis length), metres.
    pub fn network_length_m(&self) -> f64 {
        self.corridors
            .iter()
            .map(|c| distance(self.nodes[c.a], self.nodes[c.b]))
            .sum()
    }

    /// Smallest corridor width, metres.
    pub fn min_width_m(&self) -> f64 {
        self.corridors
            .iter()
            .map(|c| c.width_m)
            .fold(f64::INFINITY, f64::min)
    }

    /// Neighbour node indices of node `n`.
    pub fn neighbours(&self, n: usize) -> Vec<usize> {
        self.corridors
            .iter()
            .filter_map(|c| {
                if c.a == n {
                    Some(c.b)
                } else if c.b == n {
                    Some(c.a)
                } else {
                    None
                }
            })
            .collect()
    }

    /// The building as JSON (footprint, corridors, magnetic objects), for `building.json`.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_else(|_| String::from("{}"))
    }

    /// A point beside corridor `c` at fraction `u` along it, `off` metres from its axis on
    /// side `side` (+1 left of a->b, -1 right).
    fn beside(&self, c: &Corridor, u: f64, side: f64, off: f64) -> [f64; 2] {
        let (a, b) = (self.nodes[c.a], self.nodes[c.b]);
        let l = distance(a, b).max(1e-9);
        let (tx, ty) = ((b[0] - a[0]) / l, (b[1] - a[1]) / l);
        [
            a[0] + u * (b[0] - a[0]) - side * ty * off,
            a[1] + u * (b[1] - a[1]) + side * tx * off,
        ]
    }

    fn place_objects(&mut self, params: &BuildingParams, rng: &mut SimRng) {
        let [w, h] = self.footprint_m;
        let off = params.column_wall_offset_m;
        // Columns on a regular grid, pushed out of corridors into the walls.
        let g = params.column_grid_m;
        let (gx0, gy0) = (uniform(rng, [0.0, g]), uniform(rng, [0.0, g]));
        let mut x = gx0;
        while x < w {
            let mut y = gy0;
            while y < h {
                let mut p = [x, y];
                let near = self.corridors.iter().find(|c| {
                    segment_distance(p, self.nodes[c.a], self.nodes[c.b]).0 < 0.5 * c.width_m + off
                });
                if let Some(c) = near {
                    let (a, b) = (self.nodes[c.a], self.nodes[c.b]);
                    let (_, u) = segment_distance(p, a, b);
                    let l = distance(a, b).max(1e-9);
                    let cross = ((b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])) / l;
                    let side = if cross >= 0.0 { 1.0 } else { -1.0 };
                    p = self.beside(c, u, side, 0.5 * c.width_m + off);
                }
                if self.wall_distance(p) >= off - 1e-9 {
                    self.columns.push(p);
                }
                y += g;
            }
            x += g;
        }
        let place = |rng: &mut SimRng, extra: f64, n: usize| -> Vec<[f64; 2]> {
            let mut out: Vec<[f64; 2]> = Vec::new();
            for _ in 0..n {
                for _try in 0..100 {
                    let c = &self.corridors[rng.random_range(0..self.corridors.len())];
                    let side = if rng.random::<bool>() { 1.0 } else { -1.0 };
                    let p =
                        self.beside(c, uniform(rng, [0.25, 0.75]), side, 0.5 * c.width_m + extra);
                    let inside = p[0] > 0.0 && p[0] < w && p[1] > 0.0 && p[1] < h;
                    let apart = out.iter().all(|q| distance(*q, p) > 4.0);
                    if inside && apart && self.wall_distance(p) >= extra - 1e-9 {
                        out.push(p);
                        break;
                    }
                }
            }
            out
        };
        let elevators = place(rng, 1.5, params.elevators);
        let stairs = place(rng, 1.2, params.stairs);
        self.elevators = elevators;
        self.stairs = stairs;
        if params.radiators {
            // Along the outer walls: the outer side of perimeter corridors.
            let m = params.margin_m;
            let mut rads = Vec::new();
            for c in &self.corridors {
                let (a, b) = (self.nodes[c.a], self.nodes[c.b]);
                let on = |v: f64, edge: f64| (v - edge).abs() < 1e-6;
                let outer = if on(a[1], m) && on(b[1], m) {
                    Some([0.0, -1.0])
                } else if on(a[1], h - m) && on(b[1], h - m) {
                    Some([0.0, 1.0])
                } else if on(a[0], m) && on(b[0], m) {
                    Some([-1.0, 0.0])
                } else if on(a[0], w - m) && on(b[0], w - m) {
                    Some([1.0, 0.0])
                } else {
                    None
                };
                let Some(n) = outer else { continue };
                let l = distance(a, b);
                let k = (l / params.radiator_spacing_m).floor() as usize;
                let o = 0.5 * c.width_m + 0.3;
                for i in 0..k {
                    let u = (i as f64 + 0.5) / k as f64;
                    let p = [
                        a[0] + u * (b[0] - a[0]) + n[0] * o,
                        a[1] + u * (b[1] - a[1]) + n[1] * o,
                    ];
                    if self.wall_distance(p) >= 0.3 - 1e-9 {
                        rads.push(p);
                    }
                }
            }
            self.radiators = rads;
        }
        if params.live_loads > 0 {
            self.live_loads = (0..params.live_load_sessions)
                .map(|_| {
                    (0..params.live_loads)
                        .map(|_| {
                            let c = &self.corridors[rng.random_range(0..self.corridors.len())];
                            let side = if rng.random::<bool>() { 1.0 } else { -1.0 };
                            self.beside(c, uniform(rng, [0.15, 0.85]), side, 0.5 * c.width_m - 0.15)
                        })
                        .collect()
                })
                .collect();
        }
    }
}

/// True when all nodes with a live edge are connected.
fn connected(n: usize, edges: &[(usize, usize, bool)], alive: &[bool]) -> bool {
    let mut adj = vec![Vec::new(); n];
    for (e, &(a, b, _)) in edges.iter().enumerate() {
        if alive[e] {
            adj[a].push(b);
            adj[b].push(a);
        }
    }
    let Some(start) = (0..n).find(|&i| !adj[i].is_empty()) else {
        return false;
    };
    let mut seen = vec![false; n];
    let mut stack = vec![start];
    seen[start] = true;
    while let Some(i) = stack.pop() {
        for &j in &adj[i] {
            if !seen[j] {
                seen[j] = true;
                stack.push(j);
            }
        }
    }
    (0..n).all(|i| adj[i].is_empty() || seen[i])
}

#[cfg(test)]
impl Building {
    /// The default building, named `t`, laid out with `seed` (for tests).
    pub(crate) fn for_tests(seed: u64) -> Building {
        use rand::SeedableRng;
        let mut rng = SimRng::seed_from_u64(seed);
        Building::generate("t", &BuildingParams::default(), &mut rng)
            .expect("the default building parameters are valid")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn csl() -> Building {
        Building::for_tests(7)
    }

    #[test]
    fn every_junction_has_two_corridors_and_graph_is_connected() {
        let b = csl();
        for n in 0..b.nodes.len() {
            let d = b.neighbours(n).len();
            assert!(d == 0 || d >= 2, "node {n} has degree {d}");
        }
        let edges: Vec<_> = b.corridors.iter().map(|c| (c.a, c.b, false)).collect();
        assert!(connected(b.nodes.len(), &edges, &vec![true; edges.len()]));
        assert!(b.corridors.iter().all(|c| (1.8..=3.0).contains(&c.width_m)));
    }

    #[test]
    fn columns_and_objects_stay_out_of_corridors() {
        let b = csl();
        assert!(!b.columns.is_empty());
        for p in b.columns.iter().chain(&b.elevators).chain(&b.stairs) {
            assert!(
                b.wall_distance(*p) >= 0.29,
                "object {p:?} too close to a corridor"
            );
        }
    }

    #[test]
    fn building_json_round_trips() {
        let b = csl();
        let back: Building = serde_json::from_str(&b.to_json()).unwrap();
        assert_eq!(
            (back.nodes.len(), back.corridors.len(), back.columns.len()),
            (b.nodes.len(), b.corridors.len(), b.columns.len())
        );
        let worst = back
            .nodes
            .iter()
            .zip(&b.nodes)
            .map(|(p, q)| distance(*p, *q))
            .fold(0.0, f64::max);
        assert!(worst < 1e-9 && back.name == b.name && back.corridors[0].a == b.corridors[0].a);
    }

    #[test]
    fn invalid_params_name_their_key() {
        let p = BuildingParams {
            corridor_width_m: 5.0,
            ..Default::default()
        };
        let e = p.validate().unwrap_err().to_string();
        assert!(e.contains("building.corridor_width_m"), "{e}");
    }
}
