//! A magnetic map learned from training traces: per-channel mean and variance of map
//! features as a smooth function of (x, y).
//!
//! Construction is Nadaraya-Watson kernel smoothing with a Gaussian kernel, done as binning
//! plus a separable convolution: samples are binned onto a regular grid (count, sum, sum of
//! squares per channel), the three grids are blurred with the same truncated (3σ) Gaussian,
//! and each cell gets `mean = Σw·v / Σw` and `var = Σw·v² / Σw − mean²` (the spread of the
//! field within the kernel plus the measurement noise). Cells with little weight are shrunk
//! to a prior, the global mean and variance, with a pseudo-weight `prior_weight`:
//! `mean' = (W·mean + w0·μ0) / (W + w0)`, `var' = (W·var + w0·σ0²) / (W + w0)` plus the
//! squared distance of the two means weighted the same way, so that an unmeasured cell
//! predicts the global mean with the global variance. Queries interpolate bilinearly between
//! cell centres. Building is O(samples + cells · kernel); a query is a few multiplications.
//!
//! [`map_features`] gives the default channels, the rotation-invariant `Mn = |M|` and
//! `Mg = M·ĝ` (µT). The map itself takes any number of channels.
//!
//! ```
//! use magcore::positioning::magmap::{MagMap, MagMapConfig};
//! // A linear field sampled on a line: recovered where sampled, the prior far away.
//! let pos: Vec<[f64; 2]> = (0..200).map(|i| [i as f64 * 0.1, 5.0]).collect();
//! let val: Vec<Vec<f64>> = pos.iter().map(|p| vec![40.0 + p[0]]).collect();
//! let map = MagMap::build(&MagMapConfig::default(), &pos, &val, 1).unwrap();
//! let (m, _v) = map.predict(10.0, 5.0, 0);
//! assert!((m - 50.0).abs() < 0.5);
//! let (far, var_far) = map.predict(60.0, 60.0, 0);
//! assert!((far - map.prior_mean(0)).abs() < 1e-6 && var_far > 30.0);
//! ```
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::floorplan::{CellGrid, bounds};
use crate::error::{Error, Result};
use crate::trace::Trace;

/// Settings of [`MagMap::build`].
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct MagMapConfig {
    /// Cell size, m.
    pub cell_m: f64,
    /// Gaussian kernel standard deviation, m.
    pub bandwidth_m: f64,
    /// Pseudo-weight (in samples) of the prior in every cell.
    pub prior_weight: f64,
    /// Margin added around the samples' bounding box, m.
    pub margin_m: f64,
    /// Smallest variance a cell reports, per channel unit² (sensor noise floor).
    pub min_var: f64,
}

impl Default for MagMapConfig {
    fn default() -> Self {
        MagMapConfig {
            cell_m: 0.5,
            bandwidth_m: 1.0,
            prior_weight: 2.0,
            margin_m: 5.0,
            min_var: 0.25,
        }
    }
}

impl MagMapConfig {
    /// Checks the ranges; errors name the key (`magmap.<name>`).
    pub fn check(&self) -> Result<()> {
        let pos = |k: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(Error::config(
                    format!("magmap.{k}"),
                    format!("{v} must be positive"),
                ))
            }
        };
        pos("cell_m", self.cell_m)?;
        pos("bandwidth_m", self.bandwidth_m)?;
        pos("prior_weight", self.prior_weight)?;
        pos("min_var", self.min_var)?;
        if !(self.margin_m.is_finite() && self.margin_m >= 0.0) {
            return Err(Error::config("magmap.margin_m", "must be >= 0"));
        }
        Ok(())
    }
}

/// The map: `channels` smoothed fields on a regular grid.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct MagMap {
    /// x of the centre of cell column 0, m.
    pub x0: f64,
    /// y of the centre of cell row 0, m.
    pub y0: f64,
    /// Cell size, m.
    pub cell_m: f64,
    /// Columns.
    pub nx: usize,
    /// Rows.
    pub ny: usize,
    /// Channels.
    pub channels: usize,
    /// Posterior mean, `[channel][row * nx + col]`.
    pub mean: Vec<Vec<f32>>,
    /// Posterior variance, same layout.
    pub var: Vec<Vec<f32>>,
    /// Kernel weight (effective sample count) per cell.
    pub weight: Vec<f32>,
    /// Global mean per channel.
    pub prior_mean: Vec<f64>,
    /// Global variance per channel.
    pub prior_var: Vec<f64>,
}

/// Normalized Gaussian taps out to 3σ, in cells.
fn gaussian_taps(sigma_cells: f64) -> Vec<f64> {
    let r = (3.0 * sigma_cells).ceil() as i64;
    let taps: Vec<f64> = (-r..=r)
        .map(|i| (-0.5 * (i as f64 / sigma_cells).powi(2)).exp())
        .collect();
    taps
}

/// Separable blur of a row-major `nx × ny` grid (zero outside).
fn blur(grid: &[f64], nx: usize, ny: usize, taps: &[f64]) -> Vec<f64> {
    let r = (taps.len() / 2) as isize;
    let mut tmp = vec![0.0; grid.len()];
    for y in 0..ny {
        let row = &grid[y * nx..(y + 1) * nx];
        for (x, &v) in row.iter().enumerate() {
            if v == 0.0 {
                continue;
            }
            let lo = (x as isize - r).max(0) as usize;
            let hi = ((x as isize + r) as usize).min(nx - 1);
            for xx in lo..=hi {
                tmp[y * nx + xx] += v * taps[(xx as isize - x as isize + r) as usize];
            }
        }
    }
    let mut out = vec![0.0; grid.len()];
    for y in 0..ny {
        let lo = (y as isize - r).max(0) as usize;
        let hi = ((y as isize + r) as usize).min(ny - 1);
        let src = &tmp[y * nx..(y + 1) * nx];
        if src.iter().all(|&v| v == 0.0) {
            continue;
        }
        for yy in lo..=hi {
            let w = taps[(yy as isize - y as isize + r) as usize];
            let dst = &mut out[yy * nx..(yy + 1) * nx];
            for (d, s) in dst.iter_mut().zip(src) {
                *d += w * s;
            }
        }
    }
    out
}

impl MagMap {
    /// Builds the map from samples at `pos_m` with `values[i]` (length `channels`).
    ///
    /// Errors: bad config, no samples, mismatched lengths, or non-finite input.
    pub fn build(
        cfg: &MagMapConfig,
        pos_m: &[[f64; 2]],
        values: &[Vec<f64>],
        channels: usize,
    ) -> Result<MagMap> {
        cfg.check()?;
        if pos_m.is_empty() || channels == 0 {
            return Err(Error::data("", "magnetic map: no samples or no channels"));
        }
        if values.len() != pos_m.len() || values.iter().any(|v| v.len() != channels) {
            return Err(Error::data(
                "",
                format!(
                    "magnetic map: {} positions but {} value rows (each must have {channels} channels)",
                    pos_m.len(),
                    values.len()
                ),
            ));
        }
        let finite = pos_m.iter().all(|p| p[0].is_finite() && p[1].is_finite())
            && values.iter().all(|v| v.iter().all(|x| x.is_finite()));
        if !finite {
            return Err(Error::data(
                "",
                "magnetic map: non-finite position or value",
            ));
        }
        let grid = CellGrid::covering(bounds(pos_m), cfg.margin_m, cfg.cell_m).at_most(
            50_000_000,
            "magmap.cell_m",
            ": use larger cells",
        )?;
        let ([x0, y0], [nx, ny], c) = (grid.origin_m, grid.size, grid.cell_m);
        let cells = nx * ny;
        let mut cnt = vec![0.0; cells];
        let mut s1 = vec![vec![0.0; cells]; channels];
        let mut s2 = vec![vec![0.0; cells]; channels];
        let mut gsum = vec![0.0; channels];
        let mut gsq = vec![0.0; channels];
        for (p, v) in pos_m.iter().zip(values) {
            let ix = (((p[0] - x0) / c).round() as usize).min(nx - 1);
            let iy = (((p[1] - y0) / c).round() as usize).min(ny - 1);
            let k = iy * nx + ix;
            cnt[k] += 1.0;
            for ch in 0..channels {
                s1[ch][k] += v[ch];
                s2[ch][k] += v[ch] * v[ch];
                gsum[ch] += v[ch];
                gsq[ch] += v[ch] * v[ch];
            }
        }
        let n = pos_m.len() as f64;
        let prior_mean: Vec<f64> = gsum.iter().map(|s| s / n).collect();
        let prior_var: Vec<f64> = (0..channels)
            .map(|ch| (gsq[ch] / n - prior_mean[ch].powi(2)).max(cfg.min_var))
            .collect();
        let taps = gaussian_taps(cfg.bandwidth_m / c);
        let w = blur(&cnt, nx, ny, &taps);
        let w0 = cfg.prior_weight;
        let mut mean = Vec::with_capacity(channels);
        let mut var = Vec::with_capacity(channels);
        for ch in 0..channels {
            let b1 = blur(&s1[ch], nx, ny, &taps);
            let b2 = blur(&s2[ch], nx, ny, &taps);
            let (mu0, v0) = (prior_mean[ch], prior_var[ch]);
            let mut m_out = Vec::with_capacity(cells);
            let mut v_out = Vec::with_capacity(cells);
            for k in 0..cells {
                let wk = w[k];
                let (m, v) = if wk > 1e-9 {
                    let m = b1[k] / wk;
                    (m, (b2[k] / wk - m * m).max(0.0))
                } else {
                    (mu0, v0)
                };
                let tot = wk + w0;
                let mp = (wk * m + w0 * mu0) / tot;
                let vp = (wk * (v + (m - mp).powi(2)) + w0 * (v0 + (mu0 - mp).powi(2))) / tot;
                m_out.push(mp as f32);
                v_out.push(vp.max(cfg.min_var) as f32);
            }
            mean.push(m_out);
            var.push(v_out);
        }
        tracing::debug!(nx, ny, samples = pos_m.len(), "magnetic map built");
        let weight = w.iter().map(|&x| x as f32).collect();
        Ok(MagMap::on_grid(
            grid, mean, var, weight, prior_mean, prior_var,
        ))
    }

    /// The map on `grid` with one `mean` and `var` layer per channel (the other arguments
    /// as the fields of the same names).
    pub(crate) fn on_grid(
        grid: CellGrid,
        mean: Vec<Vec<f32>>,
        var: Vec<Vec<f32>>,
        weight: Vec<f32>,
        prior_mean: Vec<f64>,
        prior_var: Vec<f64>,
    ) -> MagMap {
        MagMap {
            x0: grid.origin_m[0],
            y0: grid.origin_m[1],
            cell_m: grid.cell_m,
            nx: grid.size[0],
            ny: grid.size[1],
            channels: mean.len(),
            mean,
            var,
            weight,
            prior_mean,
            prior_var,
        }
    }

    /// Builds the map from the [`map_features`] of `traces` with their `ups` (one up-vector
    /// list per trace).
    pub fn from_traces(
        cfg: &MagMapConfig,
        traces: &[&Trace],
        ups: &[Vec<Vector3<f64>>],
    ) -> Result<MagMap> {
        let mut pos = Vec::new();
        let mut vals = Vec::new();
        for (t, up) in traces.iter().zip(ups) {
            let f = map_features(t, up)?;
            pos.extend_from_slice(t.truth("the magnetic map")?);
            vals.extend(f.into_iter().map(|x| x.to_vec()));
        }
        MagMap::build(cfg, &pos, &vals, 2)
    }

    /// Global mean of `channel`.
    pub fn prior_mean(&self, channel: usize) -> f64 {
        self.prior_mean.get(channel).copied().unwrap_or(0.0)
    }

    /// Bilinear cell indices and weights at (x, y), clamped to the grid.
    #[inline]
    fn corners(&self, x: f64, y: f64) -> ([usize; 4], [f64; 4], bool) {
        let fx = (x - self.x0) / self.cell_m;
        let fy = (y - self.y0) / self.cell_m;
        let inside =
            fx >= 0.0 && fy >= 0.0 && fx <= (self.nx - 1) as f64 && fy <= (self.ny - 1) as f64;
        let fx = fx.clamp(0.0, (self.nx - 1) as f64);
        let fy = fy.clamp(0.0, (self.ny - 1) as f64);
        let ix = (fx as usize).min(self.nx.saturating_sub(2));
        let iy = (fy as usize).min(self.ny.saturating_sub(2));
        let (ux, uy) = (fx - ix as f64, fy - iy as f64);
        let ix1 = (ix + 1).min(self.nx - 1);
        let iy1 = (iy + 1).min(self.ny - 1);
        (
            [
                iy * self.nx + ix,
                iy * self.nx + ix1,
                iy1 * self.nx + ix,
                iy1 * self.nx + ix1,
            ],
            [
                (1.0 - ux) * (1.0 - uy),
                ux * (1.0 - uy),
                (1.0 - ux) * uy,
                ux * uy,
            ],
            inside,
        )
    }

    /// Predicted (mean, variance) of `channel` at (x, y); outside the grid, the prior.
    #[inline]
    pub fn predict(&self, x: f64, y: f64, channel: usize) -> (f64, f64) {
        let (Some(m), Some(v)) = (self.mean.get(channel), self.var.get(channel)) else {
            return (0.0, f64::INFINITY);
        };
        let (idx, w, inside) = self.corners(x, y);
        if !inside {
            return (self.prior_mean[channel], self.prior_var[channel]);
        }
        let mut pm = 0.0;
        let mut pv = 0.0;
        for k in 0..4 {
            pm += w[k] * f64::from(m[idx[k]]);
            pv += w[k] * f64::from(v[idx[k]]);
        }
        (pm, pv)
    }

    /// Kernel weight (effective number of samples) at (x, y); 0 outside the grid.
    pub fn weight_at(&self, x: f64, y: f64) -> f64 {
        let (idx, w, inside) = self.corners(x, y);
        if !inside {
            return 0.0;
        }
        (0..4).map(|k| w[k] * f64::from(self.weight[idx[k]])).sum()
    }
}

/// The default map channels of every sample: `[Mn, Mg]` = `[|M|, M·ĝ]` in µT, with `up`
/// the unit up-vectors of the trace ([`crate::gravity::estimate_up`]).
pub fn map_features(trace: &Trace, up: &[Vector3<f64>]) -> Result<Vec<[f64; 2]>> {
    if up.len() != trace.len() {
        return Err(Error::data(
            &trace.meta.source,
            format!("{} up-vectors for {} samples", up.len(), trace.len()),
        ));
    }
    Ok(trace
        .mag_ut
        .iter()
        .zip(up)
        .map(|(m, u)| crate::features::inv(m, u))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    fn field(x: f64, y: f64) -> f64 {
        45.0 + 5.0 * (x / 4.0).sin() * (y / 5.0).cos()
    }

    #[test]
    fn smoothing_recovers_a_smooth_field_from_noisy_samples() {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(7);
        let noise = Normal::new(0.0, 1.0).unwrap();
        let mut pos = Vec::new();
        let mut val = Vec::new();
        // Dense lawn-mower coverage of 40 x 30 m, 0.2 m apart along lines 1 m apart.
        for row in 0..=30 {
            for i in 0..200 {
                let (x, y) = (i as f64 * 0.2, row as f64);
                pos.push([x, y]);
                val.push(vec![field(x, y) + noise.sample(&mut rng)]);
            }
        }
        let map = MagMap::build(&MagMapConfig::default(), &pos, &val, 1).unwrap();
        let mut sq = 0.0;
        let mut n = 0.0;
        for i in 0..40 {
            for j in 0..30 {
                let (x, y) = (1.0 + i as f64 * 0.95, 1.0 + j as f64 * 0.93);
                let (m, v) = map.predict(x, y, 0);
                sq += (m - field(x, y)).powi(2);
                n += 1.0;
                // Noise (1) plus the field's spread within the kernel (gradient up to 1.6 µT/m).
                assert!(v > 0.2 && v < 4.5, "var {v} at {x},{y}");
            }
        }
        let rms = (sq / n).sqrt();
        assert!(rms < 0.5, "rms {rms}");
    }

    #[test]
    fn unmeasured_cells_predict_the_prior_with_its_variance() {
        let pos = vec![[0.0, 0.0], [0.5, 0.0], [30.0, 30.0]];
        let val = vec![vec![40.0], vec![42.0], vec![60.0]];
        let map = MagMap::build(&MagMapConfig::default(), &pos, &val, 1).unwrap();
        let (m, v) = map.predict(15.0, 15.0, 0);
        assert!((m - map.prior_mean(0)).abs() < 1e-3);
        assert!((v - map.prior_var[0]).abs() / map.prior_var[0] < 1e-3);
        assert!(map.weight_at(15.0, 15.0) < 1e-6);
        assert!(map.weight_at(0.25, 0.0) > 0.5);
    }

    #[test]
    fn builds_and_queries_fast() {
        let n = 300_000;
        let pos: Vec<[f64; 2]> = (0..n)
            .map(|i| {
                let s = i as f64 * 0.02;
                [(s % 200.0), ((s / 200.0).floor() * 3.0) % 150.0]
            })
            .collect();
        let val: Vec<Vec<f64>> = pos.iter().map(|p| vec![field(p[0], p[1]), 1.0]).collect();
        let t = std::time::Instant::now();
        let map = MagMap::build(&MagMapConfig::default(), &pos, &val, 2).unwrap();
        let build_s = t.elapsed().as_secs_f64();
        let t = std::time::Instant::now();
        let mut acc = 0.0;
        for i in 0..1_000_000 {
            let (m, _) = map.predict((i % 200) as f64 * 0.99, (i % 150) as f64, 0);
            acc += m;
        }
        let q_s = t.elapsed().as_secs_f64();
        assert!(acc.is_finite());
        assert!(build_s < 1.0, "build {build_s} s");
        assert!(q_s < 1.0, "1e6 queries {q_s} s");
    }

    #[test]
    fn mismatched_input_is_an_error() {
        let e = MagMap::build(
            &MagMapConfig::default(),
            &[[0.0, 0.0]],
            &[vec![1.0, 2.0]],
            1,
        );
        assert!(e.is_err());
    }
}
