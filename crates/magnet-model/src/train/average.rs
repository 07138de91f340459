//! Averaged weights ([`TrainConfig::ema`](super::TrainConfig::ema)): an exponential moving
//! average of the network's parameters, moved after every optimizer step. When a run sets
//! it, the averaged network is the one validated every epoch, kept as the best weights and
//! written as the run's network; the optimizer keeps stepping the raw one.
//!
//! The average smooths the step-to-step noise of Adam at a high learning rate, which is what
//! a learning-rate decay otherwise has to remove (Polyak averaging). Early in a run the
//! decay is `min(decay, (1 + t) / (10 + t))` after `t` steps, so the average is not held
//! back by the initial weights.
//!
//! burn's optimizers have no parameter average (burn 0.22.1), hence this module: host-side
//! f32 vectors in the module's visiting order, the same order on every run.
use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::prelude::*;

use crate::network::Network;

/// The moving average of a network's float parameters.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Average {
    /// Weight of the old average per step, in (0, 1).
    decay: f64,
    /// Steps averaged so far.
    pub(super) steps: u64,
    /// One vector per float parameter, in visiting order.
    params: Vec<Vec<f32>>,
}

impl Average {
    /// The average of `net`'s current weights after `steps` steps (0 for a fresh run; a
    /// resumed run passes the checkpoint's averaged network and count).
    pub(super) fn new(decay: f64, steps: u64, net: &Network) -> Self {
        Average {
            decay,
            steps,
            params: values(net),
        }
    }

    /// Moves the average towards `net`'s weights after one optimizer step.
    pub(super) fn update(&mut self, net: &Network) {
        let t = self.steps as f64;
        let d = self.decay.min((1.0 + t) / (10.0 + t)) as f32;
        for (avg, now) in self.params.iter_mut().zip(values(net)) {
            for (a, p) in avg.iter_mut().zip(now) {
                *a = d * *a + (1.0 - d) * p;
            }
        }
        self.steps += 1;
    }

    /// `like` (a network of the same configuration) with the averaged weights; parameter
    /// ids are kept, so its weights file is as deterministic as `like`'s.
    pub(super) fn network(&self, like: Network) -> Network {
        like.map(&mut Replace {
            params: &self.params,
            next: 0,
        })
    }
}

/// Every float parameter of `net`, in visiting order.
fn values(net: &Network) -> Vec<Vec<f32>> {
    struct Collect(Vec<Vec<f32>>);
    impl ModuleVisitor for Collect {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let v = param.val().into_data().try_into_vec::<f32>();
            // The networks here are f32 throughout; anything else is a programming error.
            self.0.push(v.expect("f32 parameters"));
        }
    }
    let mut c = Collect(Vec::new());
    net.visit(&mut c);
    c.0
}

/// Puts `params` into a network's float parameters, in visiting order.
struct Replace<'a> {
    params: &'a [Vec<f32>],
    next: usize,
}

impl ModuleMapper for Replace<'_> {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let shape = param.lazy_shape();
        let device = param.lazy_device();
        let id = param.id;
        let mut p = Param::from_data(
            TensorData::new(self.params[self.next].clone(), shape),
            &device,
        );
        p.id = id;
        self.next += 1;
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::{params_of, tiny_config};

    fn net(seed: u64) -> Network {
        let t = tiny_config();
        let cfg = t
            .arch
            .network(2, t.layers.as_deref())
            .expect("a tiny network");
        cfg.init_seeded(&Device::flex(), seed)
    }

    #[test]
    fn the_average_follows_the_decay_and_keeps_the_shapes() {
        let (a, b) = (net(1), net(2));
        let mut avg = Average::new(0.5, 100, &a);
        avg.update(&b); // past the warm-up: d = 0.5
        let mid = params_of(&avg.network(a.clone()));
        let (pa, pb) = (params_of(&a), params_of(&b));
        assert_eq!(mid.len(), pa.len());
        for ((m, x), y) in mid.iter().zip(&pa).zip(&pb) {
            assert!((m - 0.5 * (x + y)).abs() < 1e-6, "{m} vs {x}, {y}");
        }
        // Early steps weigh the new weights more: the first update takes 90 % of them.
        let mut fresh = Average::new(0.999, 0, &a);
        fresh.update(&b);
        let first = params_of(&fresh.network(a.clone()));
        for ((m, x), y) in first.iter().zip(&pa).zip(&pb) {
            assert!((m - (0.1 * x + 0.9 * y)).abs() < 1e-6);
        }
        assert_eq!(fresh.steps, 1);
    }
}
