//! The cost of one training step against the batch size, split into its phases (forward and
//! loss, backward, Adam step), and the cost of reading every parameter once (what the
//! averaged weights, `TrainConfig::ema`, do after every step). The figures behind the choice
//! of a batch size per thread count (docs/results.md §7.8):
//!
//! ```sh
//! RAYON_NUM_THREADS=1 cargo run --release -p magnet-model --example step_cost -- s 16,64
//! RAYON_NUM_THREADS=2 cargo run --release -p magnet-model --example step_cost -- s 16,64
//! ```
//!
//! Arguments: the network (`s` or `xl`, default `s`), the batch sizes (default `16,64`) and
//! the optimizer (`fused`, the trainer's `magnet_model::adam::FusedAdam`, default, or `burn`,
//! burn's `AdamConfig`: the same bits, thirteen passes over each parameter).
//! Each figure is the best of 35 steps after 5 warm-up steps (and, last, the whole step's
//! median over them: on a VM whose speed jumps the two can lie 20-30 % apart on two threads),
//! the batch sizes interleaved so that a machine whose speed drifts moves them alike. Inputs
//! are constant (the cost of a step does not depend on the values). Run it alone on the
//! machine.
use std::time::Instant;

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use magnet_model::adam::FusedAdam;
use magnet_model::bench::MagNetArch;
use magnet_model::conv::ConvImpl;

/// Reads every float parameter into host memory, as the average's update does.
struct Collect(Vec<Vec<f32>>);

impl ModuleVisitor for Collect {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let v = param.val().into_data().try_into_vec::<f32>();
        self.0.push(v.unwrap_or_default());
    }
}

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let model = args.first().map_or("s", String::as_str);
    let arch = MagNetArch::preset(model).ok_or(format!("unknown network {model:?} (s or xl)"))?;
    let batches = args
        .get(1)
        .map_or("16,64", String::as_str)
        .split(',')
        .map(|b| {
            b.trim()
                .parse::<usize>()
                .map_err(|e| format!("batch {b:?}: {e}"))
        })
        .collect::<Result<Vec<_>, _>>()?;

    let device = Device::flex().autodiff();
    device.seed(0);
    let mut slot = Some(arch.init(2, ConvImpl::Dilated, &device));
    let mut optim: ModuleOptimizer = match args.get(2).map_or("fused", String::as_str) {
        "fused" => FusedAdam::new(None).init(),
        "burn" => AdamConfig::new().init(),
        other => return Err(format!("unknown optimizer {other:?} (fused or burn)")),
    };
    let data: Vec<_> = batches
        .iter()
        .map(|&b| {
            let x = Tensor::<3>::ones([b, 2, 200], &device) * 0.3;
            (x, Tensor::<2>::ones([b, 2], &device))
        })
        .collect();
    // Per batch size: best seconds of (forward + loss, backward, Adam, whole step).
    let mut best = vec![[f64::MAX; 4]; batches.len()];
    // Per batch size: every timed step's seconds, for the median.
    let mut steps = vec![Vec::new(); batches.len()];
    for rep in 0..40 {
        for (((x, y), b), all) in data.iter().zip(best.iter_mut()).zip(steps.iter_mut()) {
            let Some(m) = slot.take() else { break };
            let t0 = Instant::now();
            let loss = (m.forward(x.clone()) - y.clone()).abs().mean();
            let _ = loss.clone().into_data();
            let t1 = Instant::now();
            let grads = GradientsParams::from_grads(loss.backward(), &m);
            let t2 = Instant::now();
            slot = Some(optim.step(1e-3, m, grads));
            let t3 = Instant::now();
            if rep >= 5 {
                all.push((t3 - t0).as_secs_f64());
                for (slot, t) in b.iter_mut().zip([t1 - t0, t2 - t1, t3 - t2, t3 - t0]) {
                    *slot = slot.min(t.as_secs_f64());
                }
            }
        }
    }
    let threads = rayon::current_num_threads();
    println!(
        "MagNet{}, {threads} thread(s): ms per step (ms per window)",
        model.to_uppercase()
    );
    for ((b, t), all) in batches.iter().zip(&best).zip(&mut steps) {
        let ms = |s: f64| s * 1e3;
        all.sort_by(f64::total_cmp);
        println!(
            "batch {b:>4}: forward {:7.2}, backward {:7.2}, Adam {:5.2}, step {:7.2} ({:.3} a window); median step {:7.2}",
            ms(t[0]),
            ms(t[1]),
            ms(t[2]),
            ms(t[3]),
            ms(t[3]) / *b as f64,
            ms(all[all.len() / 2])
        );
    }
    if let Some(m) = slot {
        let mut read = f64::MAX;
        for _ in 0..20 {
            let t = Instant::now();
            let mut c = Collect(Vec::new());
            m.visit(&mut c);
            std::hint::black_box(&c.0);
            read = read.min(t.elapsed().as_secs_f64());
        }
        println!("reading every parameter once: {:.3} ms", read * 1e3);
    }
    Ok(())
}
