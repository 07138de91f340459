//! Adam in one pass over each parameter: burn's [`burn::optim::Adam`], the same arithmetic
//! in the same order, fused.
//!
//! Written by hand because burn's Adam is thirteen whole-tensor operations per parameter
//! (moments, bias corrections, the update, each its own pass over memory), which costs 1.2 ms
//! of a 24 ms MagNetS step at batch 16 and 4.4 ms of a MagNetXL step on two threads
//! (`step_cost`, results.md §4c); here every element reads the parameter, its gradient and
//! its two moments once and writes three of them back. Each element computes exactly burn's
//! sequence of IEEE operations (`m·β₁ + g·(1 − β₁)`, `v·β₂ + (g·g)·(1 − β₂)`, `(m·c) / (√v +
//! ε·√(1 − β₂ᵗ))`, `p − u·lr`, no fused multiply-adds), so the weights are bitwise burn's
//! (a test steps both side by side), on any number of threads. The state is burn's
//! [`AdamState`], so an optimizer record (a checkpoint's `optim.bpk`) written by either loads
//! in the other.

use burn::optim::{AdamState, AdaptiveMomentumState, LearningRate, ModuleOptimizer, Optimizer};
use burn::prelude::*;
use rayon::prelude::*;

/// burn's defaults of `AdamConfig` (β₁, β₂, ε), which the trainer uses.
const BETA_1: f32 = 0.9;
const BETA_2: f32 = 0.999;
const EPSILON: f32 = 1e-5;

/// Elements per parallel task: a parameter smaller than this is updated on one thread.
const SPAN: usize = 1 << 14;

/// Adam with burn's default β₁ = 0.9, β₂ = 0.999, ε = 1e-5, no AMSGrad, and an optional L2
/// penalty added to the gradient (burn's `WeightDecayConfig`).
///
/// ```
/// use burn::optim::ModuleOptimizer;
/// let optim: ModuleOptimizer = magnet_model::adam::FusedAdam::new(None).init();
/// # let _ = optim;
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct FusedAdam {
    /// L2 penalty: the gradient becomes `p·penalty + g` (none when `None`).
    pub weight_decay: Option<f32>,
}

impl FusedAdam {
    /// Adam with the L2 penalty `weight_decay` (none when `None`).
    pub fn new(weight_decay: Option<f32>) -> Self {
        Self { weight_decay }
    }

    /// The optimizer of a whole module, as burn's `AdamConfig::init` gives.
    pub fn init(self) -> ModuleOptimizer {
        ModuleOptimizer::from(self)
    }
}

/// The scalars of step `time` (1, 2, …), computed as burn computes them.
#[derive(Clone, Copy, Debug)]
struct StepScalars {
    /// `1 − β₁` and `1 − β₂`.
    f1: f32,
    f2: f32,
    /// `√(1 − β₂ᵗ) / (1 − β₁ᵗ)`.
    combined: f32,
    /// `ε·√(1 − β₂ᵗ)`.
    eps: f32,
    lr: f32,
    penalty: Option<f32>,
    /// Whether the moments exist (false on the first step).
    has_moments: bool,
}

impl StepScalars {
    fn new(time: usize, lr: LearningRate, penalty: Option<f32>, has_moments: bool) -> Self {
        let t = time as i32;
        let bc2_sqrt = (1.0 - BETA_2.powi(t)).sqrt();
        Self {
            f1: 1.0 - BETA_1,
            f2: 1.0 - BETA_2,
            combined: bc2_sqrt / (1.0 - BETA_1.powi(t)),
            eps: EPSILON * bc2_sqrt,
            // burn multiplies an f32 tensor by the f64 rate converted to f32
            lr: lr as f32,
            penalty,
            has_moments,
        }
    }

    /// One element: the parameter, its gradient and its moments, updated in place.
    #[inline]
    fn update(&self, p: &mut f32, g: f32, m: &mut f32, v: &mut f32) {
        let g = match self.penalty {
            Some(k) => *p * k + g,
            None => g,
        };
        let (gm, gv) = (g * self.f1, (g * g) * self.f2);
        if self.has_moments {
            *m = *m * BETA_1 + gm;
            *v = *v * BETA_2 + gv;
        } else {
            *m = gm;
            *v = gv;
        }
        let u = (*m * self.combined) / (v.sqrt() + self.eps);
        *p -= u * self.lr;
    }
}

/// The values of `t` (moved out without a copy when it is the only owner).
fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .try_into_vec::<f32>()
        .expect("Adam runs on f32 parameters")
}

impl Optimizer for FusedAdam {
    type State<const D: usize> = AdamState<D>;

    fn step<const D: usize>(
        &self,
        lr: LearningRate,
        tensor: Tensor<D>,
        grad: Tensor<D>,
        state: Option<Self::State<D>>,
    ) -> (Tensor<D>, Option<Self::State<D>>) {
        let device = tensor.device();
        let shape = tensor.shape();
        let mut p = values(tensor);
        let g = values(grad);
        let (time, mut m, mut v, has) = match state {
            Some(s) => {
                let mm = s.momentum;
                (mm.time + 1, values(mm.moment_1), values(mm.moment_2), true)
            }
            None => (1, vec![0.0; p.len()], vec![0.0; p.len()], false),
        };
        let k = StepScalars::new(time, lr, self.weight_decay, has);
        p.par_chunks_mut(SPAN)
            .zip(g.par_chunks(SPAN))
            .zip(m.par_chunks_mut(SPAN).zip(v.par_chunks_mut(SPAN)))
            .for_each(|((p, g), (m, v))| {
                for (((p, &g), m), v) in p.iter_mut().zip(g).zip(m).zip(v) {
                    k.update(p, g, m, v);
                }
            });
        let tensor_of =
            |x: Vec<f32>| Tensor::<D>::from_data(TensorData::new(x, shape.clone()), &device);
        let momentum = AdaptiveMomentumState::new(time, tensor_of(m), tensor_of(v));
        (tensor_of(p), Some(AdamState::new(momentum)))
    }

    fn to_device<const D: usize>(state: Self::State<D>, device: &Device) -> Self::State<D> {
        AdamState::new(state.momentum.to_device(device))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::uniform;
    use burn::module::{Module, Param};
    use burn::optim::decay::WeightDecayConfig;
    use burn::optim::{AdamConfig, GradientsParams};

    #[derive(Module, Debug)]
    struct Two {
        big: Param<Tensor<2>>,
        small: Param<Tensor<1>>,
    }

    fn bits<const D: usize>(t: &Param<Tensor<D>>) -> Vec<u32> {
        t.val()
            .into_data()
            .try_into_vec::<f32>()
            .unwrap()
            .iter()
            .map(|x| x.to_bits())
            .collect()
    }

    /// Steps burn's Adam and this one side by side on the same gradients (a loss whose
    /// gradient spans zeros, tiny and large values) and compares every weight's bits.
    fn same_as_burn(weight_decay: Option<f32>) {
        let device = Device::flex().autodiff();
        // Larger than SPAN, so that the parallel split runs, and not a multiple of it.
        let shape = [3, SPAN + 26];
        let big = uniform(shape[0] * shape[1], 1);
        let small = uniform(5, 2);
        let make = || Two {
            big: Param::from_tensor(Tensor::from_data(
                TensorData::new(big.clone(), shape),
                &device,
            )),
            small: Param::from_tensor(Tensor::from_data(
                TensorData::new(small.clone(), [5]),
                &device,
            )),
        };
        let mut burn_adam = AdamConfig::new();
        if let Some(w) = weight_decay {
            burn_adam = burn_adam.with_weight_decay(Some(WeightDecayConfig::new(w)));
        }
        let mut ours = FusedAdam::new(weight_decay).init();
        let mut theirs = burn_adam.init();
        let (mut a, mut b) = (make(), make());
        for step in 0..6 {
            let lr = 1e-2 / (step + 1) as f64;
            let grads = |m: &Two| {
                let probe = Tensor::<2>::from_data(
                    TensorData::new(uniform(shape[0] * shape[1], 10 + step), shape),
                    &device,
                );
                let loss =
                    (m.big.val() * probe).powi_scalar(2).sum() * 3.0 + m.small.val().abs().sum();
                GradientsParams::from_grads(loss.backward(), m)
            };
            let (ga, gb) = (grads(&a), grads(&b));
            a = ours.step(lr, a, ga);
            b = theirs.step(lr, b, gb);
            assert_eq!(
                bits(&a.big),
                bits(&b.big),
                "step {step}: the large parameter"
            );
            assert_eq!(
                bits(&a.small),
                bits(&b.small),
                "step {step}: the small parameter"
            );
        }
        // The moments are burn's too: our record loads into burn's Adam and the next step
        // still agrees.
        let record = ours.into_bytes().unwrap();
        let mut resumed = AdamConfig::new();
        if let Some(w) = weight_decay {
            resumed = resumed.with_weight_decay(Some(WeightDecayConfig::new(w)));
        }
        let mut resumed = resumed.init().from_bytes(record).unwrap();
        let ga = {
            let loss = a.big.val().powi_scalar(2).sum() + a.small.val().sum();
            GradientsParams::from_grads(loss.backward(), &a)
        };
        let gb = {
            let loss = b.big.val().powi_scalar(2).sum() + b.small.val().sum();
            GradientsParams::from_grads(loss.backward(), &b)
        };
        let a = resumed.step(1e-3, a, ga);
        let b = theirs.step(1e-3, b, gb);
        assert_eq!(bits(&a.big), bits(&b.big), "after the record's round trip");
    }

    #[test]
    fn steps_are_bitwise_burns_adam() {
        same_as_burn(None);
    }

    #[test]
    fn steps_with_weight_decay_are_bitwise_burns_adam() {
        same_as_burn(Some(1e-3));
    }
}
