//! The dilated convolution's products per layer of MagNetS / MagNetXL, with our own AVX2 + FMA
//! tile kernel (`dilated::tile`) against the `gemm` crate, interleaved so that a machine whose
//! speed drifts moves both alike (docs/results.md §4c):
//!
//! ```sh
//! RAYON_NUM_THREADS=1 cargo run --release -p magnet-model --example conv_kernels -- xl 64
//! ```
//!
//! Arguments: the network (`s` or `xl`, default `s`) and the batch size (default 64). Per
//! layer: milliseconds of the forward and of the backward (input and weight gradients), best
//! of 15 calls after 3 warm-up calls, and the useful GFLOP/s of forward + backward. Run it
//! alone on the machine.
use std::time::Instant;

use magnet_model::bench::MagNetArch;
use magnet_model::dilated::gemm::GemmKernel;
use magnet_model::dilated::tile::{available, set_tile_kernel};
use magnet_model::dilated::{ConvDims, backward, forward};
use magnet_model::magnet::layer_table;

fn values(n: usize, seed: u64) -> Vec<f32> {
    (0..n)
        .map(|i| ((i as u64 * 2_654_435_761 + seed * 97) % 1000) as f32 / 500.0 - 1.0)
        .collect()
}

/// Best seconds of (forward, backward) of one layer with the kernel chosen now.
fn time_layer(dims: ConvDims, need_x: bool, best: &mut [f64; 2]) {
    let x = values(dims.batch * dims.cin * dims.width, 1);
    let w = values(dims.cout * dims.cin * dims.kernel, 2);
    let bias = values(dims.cout, 3);
    let dy = values(dims.batch * dims.cout * dims.width, 4);
    let mut y = vec![0.0f32; dy.len()];
    let t0 = Instant::now();
    forward(GemmKernel::Simd, dims, &x, &w, &bias, true, &mut y);
    let t1 = Instant::now();
    std::hint::black_box(backward(
        GemmKernel::Simd,
        dims,
        &x,
        &w,
        &y,
        &dy,
        true,
        need_x,
    ));
    let t2 = Instant::now();
    best[0] = best[0].min((t1 - t0).as_secs_f64());
    best[1] = best[1].min((t2 - t1).as_secs_f64());
}

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let model = args.first().map_or("s", String::as_str);
    let arch = MagNetArch::preset(model).ok_or(format!("unknown network {model:?} (s or xl)"))?;
    let batch: usize = match args.get(1) {
        Some(b) => b.parse().map_err(|e| format!("batch {b:?}: {e}"))?,
        None => 64,
    };
    if !available() {
        return Err("this CPU has no AVX2 + FMA: the tile kernel does not run here".into());
    }
    println!(
        "MagNet{}, batch {batch}, {} thread(s): ms forward / backward, tile kernel vs gemm crate",
        model.to_uppercase(),
        rayon::current_num_threads()
    );
    let mut cin = 2;
    let mut total = [[0.0f64; 2]; 2];
    let layers = layer_table(&arch.filters, &arch.kernels, &arch.dilations);
    for (i, layer) in layers.iter().enumerate() {
        let (f, k, d) = (layer.filters, layer.kernel, layer.dilation);
        let dims = ConvDims::of_shapes([batch, cin, 200], [f, cin, k], d);
        let mut best = [[f64::MAX; 2]; 2];
        for rep in 0..18 {
            for (which, b) in best.iter_mut().enumerate() {
                set_tile_kernel(which == 0);
                let mut scratch = [f64::MAX; 2];
                time_layer(dims, i > 0, if rep >= 3 { b } else { &mut scratch });
            }
        }
        set_tile_kernel(true);
        let flops = 6.0 * dims.useful_macs() as f64;
        let rate = |b: &[f64; 2]| flops / (b[0] + b[1]) * 1e-9;
        println!(
            "layer {i} ({cin:>3} -> {f:>3}, k {k:>2}, d {d:>2}): tile {:7.2} / {:7.2} ({:5.1} GFLOP/s), gemm {:7.2} / {:7.2} ({:5.1} GFLOP/s)",
            best[0][0] * 1e3,
            best[0][1] * 1e3,
            rate(&best[0]),
            best[1][0] * 1e3,
            best[1][1] * 1e3,
            rate(&best[1]),
        );
        for w in 0..2 {
            for p in 0..2 {
                total[w][p] += best[w][p];
            }
        }
        cin = f;
    }
    println!(
        "all layers: tile {:.2} / {:.2} ms, gemm {:.2} / {:.2} ms",
        total[0][0] * 1e3,
        total[0][1] * 1e3,
        total[1][0] * 1e3,
        total[1][1] * 1e3
    );
    Ok(())
}
