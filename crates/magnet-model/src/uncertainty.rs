//! A Gaussian uncertainty head: from the hidden activations a trained network's output
//! layer reads, a 2D position covariance (σx, σy, ρ), fitted by Gaussian negative
//! log-likelihood on held-out (validation) windows with the network frozen.
//!
//! Why held-out windows: MagNet overfits its training walks (training error a third of the
//! validation error on the simulated buildings), so a head fitted on training residuals
//! would be several times over-confident. Fitting on the validation split, with an L2
//! penalty, is a post-hoc calibration; the test split measures it ([`Calibration`]).
//!
//! Stored as `uncertainty.json` in the run directory, tied to the weights by their SHA-256.
//!
//! ```
//! use magnet_model::uncertainty::{Estimate, Calibration};
//! let e = Estimate { pos: [0.0, 0.0], sd_m: [1.0, 2.0], rho: 0.0 };
//! assert!((e.mahalanobis2([1.0, 2.0]) - 2.0).abs() < 1e-12);
//! let c = Calibration::measure(&[e], &[[0.5, 0.5]]);
//! assert_eq!(c.inside_68, 1.0);
//! ```
use std::path::Path;

use burn::module::Param;
use burn::nn::{Linear, LinearConfig};
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use serde::{Deserialize, Serialize};

use crate::artifact::{read_json, write_json};
use crate::error::{ModelError, Result};

/// File name of the head in a run directory.
pub const UNCERTAINTY_FILE: &str = "uncertainty.json";
/// Format of `uncertainty.json` this build reads and writes.
pub const HEAD_FORMAT_VERSION: u32 = 1;
/// Squared Mahalanobis radius of the 2D Gaussian's 68.27 % ellipse (χ²₂ quantile).
pub const CHI2_2_68: f64 = 2.295_748_928_898_636;
/// Squared Mahalanobis radius of the 95 % ellipse (χ²₂ quantile, = −2 ln 0.05).
pub const CHI2_2_95: f64 = 5.991_464_547_107_979;
/// |ρ| is kept below this so the covariance stays invertible.
const RHO_MAX: f64 = 0.95;

/// A position with its Gaussian uncertainty (metres).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    /// Predicted position.
    pub pos: [f64; 2],
    /// Standard deviations along x and y.
    pub sd_m: [f64; 2],
    /// Correlation of the x and y errors.
    pub rho: f64,
}

impl Estimate {
    /// Squared Mahalanobis distance of `truth` from the prediction.
    pub fn mahalanobis2(&self, truth: [f64; 2]) -> f64 {
        let ex = (truth[0] - self.pos[0]) / self.sd_m[0];
        let ey = (truth[1] - self.pos[1]) / self.sd_m[1];
        (ex * ex - 2.0 * self.rho * ex * ey + ey * ey) / (1.0 - self.rho * self.rho)
    }

    /// Negative log-likelihood of `truth` (nats, including ln 2π).
    pub fn nll(&self, truth: [f64; 2]) -> f64 {
        (2.0 * std::f64::consts::PI).ln()
            + self.sd_m[0].ln()
            + self.sd_m[1].ln()
            + 0.5 * (1.0 - self.rho * self.rho).ln()
            + 0.5 * self.mahalanobis2(truth)
    }

    /// The isotropic standard deviation with the same determinant: (σx σy √(1−ρ²))^½.
    pub fn sd_iso_m(&self) -> f64 {
        (self.sd_m[0] * self.sd_m[1] * (1.0 - self.rho * self.rho).sqrt()).sqrt()
    }
}

/// How well predicted ellipses cover the truth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Calibration {
    /// Windows scored.
    pub n: usize,
    /// Share of truths inside the predicted 68 % ellipse (calibrated: 0.68).
    pub inside_68: f64,
    /// Share inside the 95 % ellipse (calibrated: 0.95).
    pub inside_95: f64,
    /// Mean negative log-likelihood (nats; lower is better).
    pub mean_nll: f64,
    /// Median of the isotropic standard deviation [`Estimate::sd_iso_m`] (m).
    pub median_sd_m: f64,
}

impl Calibration {
    /// Scores `est` against `truth` (pairs beyond the shorter slice are ignored).
    pub fn measure(est: &[Estimate], truth: &[[f64; 2]]) -> Calibration {
        let n = est.len().min(truth.len());
        if n == 0 {
            return Calibration::default();
        }
        let d2: Vec<f64> = est
            .iter()
            .zip(truth)
            .map(|(e, t)| e.mahalanobis2(*t))
            .collect();
        let share = |r: f64| d2.iter().filter(|&&d| d <= r).count() as f64 / n as f64;
        let mut sd: Vec<f64> = est[..n].iter().map(Estimate::sd_iso_m).collect();
        sd.sort_by(f64::total_cmp);
        Calibration {
            n,
            inside_68: share(CHI2_2_68),
            inside_95: share(CHI2_2_95),
            mean_nll: est.iter().zip(truth).map(|(e, t)| e.nll(*t)).sum::<f64>() / n as f64,
            median_sd_m: magcore::stats::median(&sd),
        }
    }
}

/// Settings of [`UncertaintyHead::fit`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HeadFitConfig {
    /// Full-batch Adam steps.
    pub steps: usize,
    /// Adam learning rate.
    pub lr: f64,
    /// L2 penalty on the head's weights (standardized inputs).
    pub l2: f64,
}

impl Default for HeadFitConfig {
    fn default() -> Self {
        HeadFitConfig {
            steps: 400,
            lr: 0.02,
            l2: 0.01,
        }
    }
}

/// The L2 penalties [`UncertaintyHead::fit_grouped`] chooses from.
pub const L2_GRID: [f64; 5] = [0.01, 0.1, 1.0, 10.0, 100.0];

/// Linear map from the standardized hidden activations to (ln σx, ln σy, atanh-like ρ),
/// plus the constant covariance of the same residuals for comparison.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UncertaintyHead {
    /// [`HEAD_FORMAT_VERSION`].
    pub format_version: u32,
    /// SHA-256 of the weights file the head was fitted for.
    pub sha256_weights: String,
    /// Width of the hidden activations.
    pub hidden: usize,
    /// Per-activation mean used to standardize the input.
    pub feat_mean: Vec<f64>,
    /// Per-activation standard deviation (≥ 1e-6).
    pub feat_std: Vec<f64>,
    /// Weights, row-major `[3][hidden]` (outputs: ln σx, ln σy, ρ pre-activation).
    pub weight: Vec<f64>,
    /// Biases of the three outputs.
    pub bias: [f64; 3],
    /// Residual scale (m) the outputs are relative to.
    pub scale_m: f64,
    /// Windows the head was fitted on.
    pub fitted_windows: usize,
    /// The L2 penalty it was fitted with.
    pub l2: f64,
    /// Constant alternative: the residual covariance of the same windows as (σx, σy, ρ).
    pub constant: [f64; 3],
}

/// Per-column mean and standard deviation (floored at 1e-6) of `emb` (`[n, hidden]`).
fn column_stats(emb: &[f32], hidden: usize) -> (Vec<f64>, Vec<f64>) {
    let n = emb.len() / hidden;
    let nf = n as f64;
    let mut feat_mean = vec![0.0; hidden];
    let mut feat_std = vec![0.0; hidden];
    for row in emb.chunks_exact(hidden) {
        for (m, &v) in feat_mean.iter_mut().zip(row) {
            *m += f64::from(v) / nf;
        }
    }
    for row in emb.chunks_exact(hidden) {
        for ((s, &v), m) in feat_std.iter_mut().zip(row).zip(&feat_mean) {
            *s += (f64::from(v) - m).powi(2) / nf;
        }
    }
    feat_std.iter_mut().for_each(|s| *s = s.sqrt().max(1e-6));
    (feat_mean, feat_std)
}

/// Fits the linear head (weights `[3][hidden]` row-major, bias) by Adam on the Gaussian
/// negative log-likelihood of the residuals, starting from the constant covariance.
fn train_head(
    emb: &[f32],
    hidden: usize,
    residual_m: &[[f64; 2]],
    (feat_mean, feat_std): (&[f64], &[f64]),
    constant: [f64; 3],
    scale_m: f64,
    cfg: HeadFitConfig,
) -> Result<(Vec<f64>, [f64; 3])> {
    let n = residual_m.len();
    let device = Device::flex().autodiff();
    let xs: Vec<f32> = emb
        .chunks_exact(hidden)
        .flat_map(|row| {
            row.iter()
                .zip(feat_mean.iter().zip(feat_std))
                .map(|(&v, (m, s))| ((f64::from(v) - m) / s) as f32)
                .collect::<Vec<_>>()
        })
        .collect();
    let x = Tensor::<2>::from_data(TensorData::new(xs, [n, hidden]), &device);
    let col = |k: usize| -> Tensor<2> {
        let v: Vec<f32> = residual_m.iter().map(|r| (r[k] / scale_m) as f32).collect();
        Tensor::<2>::from_data(TensorData::new(v, [n, 1]), &device)
    };
    let (rx, ry) = (col(0), col(1));
    let mut head: Linear = LinearConfig::new(hidden, 3).init(&device);
    head.weight = Param::from_data(
        TensorData::new(vec![0f32; hidden * 3], [hidden, 3]),
        &device,
    );
    let b0 = [
        (constant[0] / scale_m).ln() as f32,
        (constant[1] / scale_m).ln() as f32,
        rho_inverse(constant[2]) as f32,
    ];
    head.bias = Some(Param::from_data(TensorData::new(b0.to_vec(), [3]), &device));
    let mut optim: ModuleOptimizer = crate::adam::FusedAdam::new(None).init();
    for _ in 0..cfg.steps {
        let o = head.forward(x.clone()); // [n, 3]
        let a = o.clone().slice([0..n, 0..1]);
        let b = o.clone().slice([0..n, 1..2]);
        let rho = o.slice([0..n, 2..3]).tanh().mul_scalar(RHO_MAX as f32);
        let ex = rx.clone() * a.clone().neg().exp();
        let ey = ry.clone() * b.clone().neg().exp();
        let one_m = rho.clone().powi_scalar(2).neg().add_scalar(1.0);
        let quad = (ex.clone().powi_scalar(2) + ey.clone().powi_scalar(2)
            - (rho * ex * ey).mul_scalar(2.0))
            / one_m.clone();
        let nll = a + b + one_m.log().mul_scalar(0.5) + quad.mul_scalar(0.5);
        let penalty = head
            .weight
            .val()
            .powi_scalar(2)
            .sum()
            .mul_scalar(cfg.l2 as f32);
        let loss = nll.mean() + penalty;
        let grads = GradientsParams::from_grads(loss.backward(), &head);
        head = optim.step(cfg.lr, head, grads);
    }
    let head = head.valid();
    let w = head
        .weight
        .val()
        .into_data()
        .try_into_vec::<f32>()
        .map_err(|e| ModelError::Input(format!("uncertainty head weights: {e:?}")))?;
    // burn's Linear stores [in, out]; keep [out][in] rows.
    let mut weight = vec![0.0; 3 * hidden];
    for i in 0..hidden {
        for k in 0..3 {
            weight[k * hidden + i] = f64::from(w[i * 3 + k]);
        }
    }
    let bias_v = match &head.bias {
        Some(b) => b
            .val()
            .into_data()
            .try_into_vec::<f32>()
            .map_err(|e| ModelError::Input(format!("uncertainty head bias: {e:?}")))?,
        None => vec![0.0; 3],
    };
    Ok((
        weight,
        [
            f64::from(bias_v[0]),
            f64::from(bias_v[1]),
            f64::from(bias_v[2]),
        ],
    ))
}

impl UncertaintyHead {
    /// Fits the head on hidden activations `emb` (`[n, hidden]` row-major) and the
    /// residuals `truth − prediction` (m) of the same windows. Deterministic.
    pub fn fit(
        emb: &[f32],
        hidden: usize,
        residual_m: &[[f64; 2]],
        cfg: HeadFitConfig,
        sha256_weights: &str,
    ) -> Result<UncertaintyHead> {
        let n = residual_m.len();
        if hidden == 0 || emb.len() != n * hidden {
            return Err(ModelError::Input(format!(
                "uncertainty head: {} activations for {n} windows of width {hidden}",
                emb.len()
            )));
        }
        if n < 10 {
            return Err(ModelError::Input(format!(
                "uncertainty head: {n} held-out windows; at least 10 are needed"
            )));
        }
        if residual_m.iter().flatten().any(|v| !v.is_finite()) || emb.iter().any(|v| !v.is_finite())
        {
            return Err(ModelError::Input(
                "uncertainty head: non-finite residual or activation".into(),
            ));
        }
        let (feat_mean, feat_std) = column_stats(emb, hidden);
        let constant = constant_cov(residual_m);
        let scale_m = (constant[0] * constant[1]).sqrt().max(1e-6);
        let (weight, bias) = train_head(
            emb,
            hidden,
            residual_m,
            (&feat_mean, &feat_std),
            constant,
            scale_m,
            cfg,
        )?;
        let out = UncertaintyHead {
            format_version: HEAD_FORMAT_VERSION,
            sha256_weights: sha256_weights.to_string(),
            hidden,
            feat_mean,
            feat_std,
            weight,
            bias,
            scale_m,
            fitted_windows: n,
            l2: cfg.l2,
            constant,
        };
        out.check(Path::new("<fitted>"))?;
        Ok(out)
    }

    /// Like [`UncertaintyHead::fit`], with the L2 penalty chosen from [`L2_GRID`] by
    /// grouped cross-validation: windows of the same group (trace) are held out together,
    /// in up to 4 folds, and the penalty with the lowest held-out NLL is refitted on all.
    /// With fewer than 2 groups, `cfg.l2` is used as given.
    pub fn fit_grouped(
        emb: &[f32],
        hidden: usize,
        residual_m: &[[f64; 2]],
        groups: &[usize],
        cfg: HeadFitConfig,
        sha256_weights: &str,
    ) -> Result<UncertaintyHead> {
        if groups.len() != residual_m.len() {
            return Err(ModelError::Input(format!(
                "uncertainty head: {} groups for {} windows",
                groups.len(),
                residual_m.len()
            )));
        }
        let mut ids: Vec<usize> = groups.to_vec();
        ids.sort_unstable();
        ids.dedup();
        let folds = ids.len().min(4);
        if folds < 2 || hidden == 0 || emb.len() != residual_m.len() * hidden {
            return UncertaintyHead::fit(emb, hidden, residual_m, cfg, sha256_weights);
        }
        let fold_of = |g: usize| ids.binary_search(&g).unwrap_or(0) % folds;
        let mut best = (f64::INFINITY, cfg.l2);
        for &l2 in &L2_GRID {
            let mut score = 0.0;
            for f in 0..folds {
                let (mut e_in, mut r_in, mut e_out, mut r_out) = (vec![], vec![], vec![], vec![]);
                for (i, (&g, r)) in groups.iter().zip(residual_m).enumerate() {
                    let row = &emb[i * hidden..(i + 1) * hidden];
                    if fold_of(g) == f {
                        e_out.extend_from_slice(row);
                        r_out.push(*r);
                    } else {
                        e_in.extend_from_slice(row);
                        r_in.push(*r);
                    }
                }
                let Ok(h) =
                    UncertaintyHead::fit(&e_in, hidden, &r_in, HeadFitConfig { l2, ..cfg }, "")
                else {
                    score = f64::INFINITY;
                    break;
                };
                score += e_out
                    .chunks_exact(hidden)
                    .zip(&r_out)
                    .map(|(e, r)| h.estimate([0.0, 0.0], e).nll(*r))
                    .sum::<f64>();
            }
            if score < best.0 {
                best = (score, l2);
            }
        }
        UncertaintyHead::fit(
            emb,
            hidden,
            residual_m,
            HeadFitConfig { l2: best.1, ..cfg },
            sha256_weights,
        )
    }

    /// The estimate for one window: `pos` from the network, `emb` its hidden activations.
    pub fn estimate(&self, pos: [f64; 2], emb: &[f32]) -> Estimate {
        let mut o = self.bias;
        for (i, &v) in emb.iter().enumerate().take(self.hidden) {
            let z = (f64::from(v) - self.feat_mean[i]) / self.feat_std[i];
            for (k, ok) in o.iter_mut().enumerate() {
                *ok += self.weight[k * self.hidden + i] * z;
            }
        }
        // Clamp the log-scales so a far-off activation cannot give 0 or ∞.
        let sd = |l: f64| self.scale_m * l.clamp(-12.0, 12.0).exp();
        Estimate {
            pos,
            sd_m: [sd(o[0]), sd(o[1])],
            rho: RHO_MAX * o[2].tanh(),
        }
    }

    /// The constant-covariance estimate (the same for every window).
    pub fn constant_estimate(&self, pos: [f64; 2]) -> Estimate {
        Estimate {
            pos,
            sd_m: [self.constant[0], self.constant[1]],
            rho: self.constant[2],
        }
    }

    fn check(&self, path: &Path) -> Result<()> {
        let bad = |m: String| Err(ModelError::parse(path, m));
        if self.format_version != HEAD_FORMAT_VERSION {
            return bad(format!(
                "format_version {} (this build reads {HEAD_FORMAT_VERSION})",
                self.format_version
            ));
        }
        let h = self.hidden;
        if h == 0 || self.feat_mean.len() != h || self.feat_std.len() != h {
            return bad(format!(
                "hidden {h} disagrees with feat_mean/feat_std lengths"
            ));
        }
        if self.weight.len() != 3 * h {
            return bad(format!(
                "weight has {} values, expected {}",
                self.weight.len(),
                3 * h
            ));
        }
        let finite = self
            .feat_mean
            .iter()
            .chain(&self.weight)
            .chain(&self.bias)
            .chain(&self.constant)
            .all(|v| v.is_finite());
        let positive = |x: f64| x > 0.0 && x.is_finite();
        if !finite || !positive(self.scale_m) {
            return bad("non-finite or non-positive values".into());
        }
        if !self.feat_std.iter().all(|s| positive(*s))
            || !positive(self.constant[0])
            || !positive(self.constant[1])
            || self.constant[2].abs() >= 1.0
        {
            return bad("standard deviations must be positive and |rho| < 1".into());
        }
        Ok(())
    }

    /// Writes `dir/uncertainty.json` atomically.
    pub fn save(&self, dir: &Path) -> Result<()> {
        write_json(&dir.join(UNCERTAINTY_FILE), self)
    }

    /// Reads `dir/uncertainty.json` if present; errors if it is malformed, was fitted for
    /// other weights (`sha256_weights`) or another hidden width.
    pub fn load(dir: &Path, sha256_weights: &str, hidden: usize) -> Result<Option<Self>> {
        let path = dir.join(UNCERTAINTY_FILE);
        if !path.exists() {
            return Ok(None);
        }
        let head: UncertaintyHead = read_json(&path)?;
        head.check(&path)?;
        if head.sha256_weights != sha256_weights {
            return Err(ModelError::parse(
                &path,
                "fitted for other weights (sha256_weights differs from meta.json): stale head; refit it with `magcli eval --fit-uncertainty`, or delete it",
            ));
        }
        if head.hidden != hidden {
            return Err(ModelError::parse(
                &path,
                format!("hidden width {} but the network has {hidden}", head.hidden),
            ));
        }
        Ok(Some(head))
    }
}

/// Inverse of `RHO_MAX · tanh(c)`.
fn rho_inverse(rho: f64) -> f64 {
    (rho / RHO_MAX).clamp(-0.999, 0.999).atanh()
}

/// Residual standard deviations (about zero, not the mean) and correlation, (σx, σy, ρ).
fn constant_cov(r: &[[f64; 2]]) -> [f64; 3] {
    let n = r.len().max(1) as f64;
    let sxx = r.iter().map(|v| v[0] * v[0]).sum::<f64>() / n;
    let syy = r.iter().map(|v| v[1] * v[1]).sum::<f64>() / n;
    let sxy = r.iter().map(|v| v[0] * v[1]).sum::<f64>() / n;
    let (sx, sy) = (sxx.sqrt().max(1e-6), syy.sqrt().max(1e-6));
    [sx, sy, (sxy / (sx * sy)).clamp(-RHO_MAX, RHO_MAX)]
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    /// Residuals whose scale depends on the first activation: the head must find it, be
    /// calibrated on fresh data from the same law, and beat the constant covariance.
    #[test]
    fn head_learns_heteroscedastic_noise_and_is_calibrated() {
        let hidden = 4;
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(7);
        let mut draw = |n: usize| {
            let mut emb = Vec::new();
            let mut res = Vec::new();
            for _ in 0..n {
                let z: f32 = rng.random_range(0.0..1.0);
                emb.extend([z, rng.random_range(0.0..1.0), 0.5, 0.0]);
                let sd = 0.5 + 4.0 * f64::from(z);
                let g = |rng: &mut rand_pcg::Pcg64Mcg| {
                    let u: f64 = rng.random_range(1e-12..1.0);
                    let v: f64 = rng.random_range(0.0..1.0);
                    (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
                };
                res.push([sd * g(&mut rng), 2.0 * sd * g(&mut rng)]);
            }
            (emb, res)
        };
        let (emb, res) = draw(800);
        let head = UncertaintyHead::fit(&emb, hidden, &res, HeadFitConfig::default(), "x").unwrap();
        let (emb2, res2) = draw(2000);
        let est: Vec<Estimate> = emb2
            .chunks_exact(hidden)
            .map(|e| head.estimate([0.0, 0.0], e))
            .collect();
        let truth: Vec<[f64; 2]> = res2.clone();
        let c = Calibration::measure(&est, &truth);
        assert!((c.inside_68 - 0.68).abs() < 0.05, "{c:?}");
        assert!((c.inside_95 - 0.95).abs() < 0.03, "{c:?}");
        let konst: Vec<Estimate> = est.iter().map(|e| head.constant_estimate(e.pos)).collect();
        let k = Calibration::measure(&konst, &truth);
        assert!(
            c.mean_nll < k.mean_nll - 0.1,
            "head {c:?} vs constant {k:?}"
        );
        // y errors are twice the x errors.
        let e = head.estimate([0.0, 0.0], &[0.5, 0.5, 0.5, 0.0]);
        assert!((e.sd_m[1] / e.sd_m[0] - 2.0).abs() < 0.3, "{e:?}");
    }

    #[test]
    fn saved_head_loads_and_stale_or_bad_heads_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let res: Vec<[f64; 2]> = (0..20)
            .map(|i| [i as f64 * 0.1, 1.0 - i as f64 * 0.05])
            .collect();
        let emb: Vec<f32> = (0..40).map(|i| (i % 7) as f32).collect();
        let head = UncertaintyHead::fit(
            &emb,
            2,
            &res,
            HeadFitConfig {
                steps: 20,
                ..Default::default()
            },
            "abc",
        )
        .unwrap();
        head.save(dir.path()).unwrap();
        let back = UncertaintyHead::load(dir.path(), "abc", 2)
            .unwrap()
            .unwrap();
        let (a, b) = (
            head.estimate([1.0, 2.0], &[3.0, 4.0]),
            back.estimate([1.0, 2.0], &[3.0, 4.0]),
        );
        assert!(
            (a.sd_m[0] - b.sd_m[0]).abs() < 1e-12 && (a.rho - b.rho).abs() < 1e-12,
            "{a:?} {b:?}"
        );
        let stale = UncertaintyHead::load(dir.path(), "def", 2)
            .unwrap_err()
            .to_string();
        assert!(stale.contains("stale"), "{stale}");
        assert!(UncertaintyHead::load(dir.path(), "abc", 3).is_err());
        let path = dir.path().join(UNCERTAINTY_FILE);
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::write(&path, text.replace("\"hidden\": 2", "\"hidden\": 5")).unwrap();
        let err = UncertaintyHead::load(dir.path(), "abc", 5)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("uncertainty.json") && err.contains("feat_mean"),
            "{err}"
        );
        assert_eq!(
            UncertaintyHead::load(tempfile::tempdir().unwrap().path(), "abc", 2).unwrap(),
            None
        );
        assert!(
            UncertaintyHead::fit(&emb[..10], 2, &res[..5], HeadFitConfig::default(), "a").is_err()
        );
    }
}
