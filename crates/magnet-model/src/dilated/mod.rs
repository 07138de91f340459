//! Exact-taps dilated 1-D convolution with PyTorch `padding='same'`, on f32 slices in
//! `[batch, channels, time]` layout, forward and backward.
//!
//! A tap `j` has offset `o = j·d − left` (left = d·(k−1)/2, PyTorch's rule); it reads a
//! real sample only at the output positions `t` with `0 ≤ t + o < W`, one contiguous range.
//! Per sample and per such tap the forward is one GEMM over exactly that range,
//!
//! ```text
//! y[:, t0..t1] += W_j[out, in] · x[:, t0+o..t1+o]
//! ```
//!
//! after the output rows are filled with the bias, and the ReLU is applied in the same
//! pass over the output (no padded buffer, no multiply by zero padding, no separate bias or
//! ReLU pass). The backward uses the same ranges: with `g = dy ⊙ [y > 0]` (the ReLU mask
//! fused into one pass), `dx[:, t0+o..t1+o] += W_jᵀ · g[:, t0..t1]`,
//! `dW_j += g[:, t0..t1] · x[:, t0+o..t1+o]ᵀ`, `db = Σ_t g`.
//!
//! Threads (rayon's pool, the one burn-flex uses): the forward and the input gradient split
//! over samples (or, for one sample, over output rows), which write disjoint outputs; the
//! weight and bias gradients are summed per fixed chunk of samples (the chunking depends
//! only on the batch size, never on the thread count) and the chunk sums are added in chunk
//! order, so every result is bitwise the same on 1 or 2 threads.
//!
//! [`op`] registers this as a burn operation on the Flex backend with its own autodiff
//! backward; [`plan`] runs a whole MagNet on one window without allocating per call; [`gemm`]
//! is the one matrix primitive, on our own AVX2 kernel ([`tile`]) where the CPU has it.

pub mod gemm;
pub mod op;
mod passes;
pub mod plan;
mod scratch;
pub mod tile;
mod transpose;

use rayon::prelude::*;

use self::gemm::{GemmKernel, Mat, MatMut, Mnk, gemm_acc};
use self::transpose::transpose;
use crate::conv::same_padding;

/// One tap that reads real samples: output positions `out_start..out_start + len` read
/// input positions `in_start..in_start + len`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Tap {
    /// Tap index j in `0..kernel`.
    pub index: usize,
    /// First output position.
    pub out_start: usize,
    /// First input position (= out_start + offset).
    pub in_start: usize,
    /// Number of positions (W − |offset|).
    pub len: usize,
}

/// The taps of a 'same' convolution (kernel `k`, dilation `d`) that read at least one real
/// sample of a length-`width` input, with their exact ranges.
pub fn taps(kernel: usize, dilation: usize, width: usize) -> Vec<Tap> {
    let (left, _) = same_padding(kernel, dilation);
    (0..kernel)
        .filter_map(|j| {
            let o = (j * dilation) as i64 - left as i64;
            let len = width as i64 - o.abs();
            (len > 0).then(|| Tap {
                index: j,
                out_start: (-o).max(0) as usize,
                in_start: o.max(0) as usize,
                len: len as usize,
            })
        })
        .collect()
}

/// Shape of one convolution call.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvDims {
    /// Samples.
    pub batch: usize,
    /// Input channels.
    pub cin: usize,
    /// Output channels.
    pub cout: usize,
    /// Window length W (input = output length).
    pub width: usize,
    /// Kernel size k.
    pub kernel: usize,
    /// Dilation d.
    pub dilation: usize,
}

impl ConvDims {
    /// The shape of `conv1d(x, weight)` with `x` `[batch, cin, width]`, `weight`
    /// `[cout, cin, kernel]` (PyTorch's shapes) and `dilation`.
    ///
    /// ```
    /// use magnet_model::dilated::ConvDims;
    /// let d = ConvDims::of_shapes([64, 2, 200], [32, 2, 3], 4);
    /// assert_eq!((d.batch, d.cin, d.cout, d.width, d.kernel), (64, 2, 32, 200, 3));
    /// ```
    ///
    /// # Panics
    /// If `x` and `weight` disagree on the input channels.
    pub fn of_shapes(x: [usize; 3], weight: [usize; 3], dilation: usize) -> ConvDims {
        let ([batch, cin, width], [cout, wcin, kernel]) = (x, weight);
        assert_eq!(cin, wcin, "dilated_conv1d: input channels of x and weight");
        ConvDims {
            batch,
            cin,
            cout,
            width,
            kernel,
            dilation,
        }
    }

    /// Multiply-accumulates of the forward that touch real samples (all samples).
    pub fn useful_macs(&self) -> u64 {
        let per_sample: usize = taps(self.kernel, self.dilation, self.width)
            .iter()
            .map(|t| t.len)
            .sum();
        (self.batch * self.cin * self.cout * per_sample) as u64
    }

    fn x_len(&self) -> usize {
        self.batch * self.cin * self.width
    }

    fn y_len(&self) -> usize {
        self.batch * self.cout * self.width
    }

    fn w_len(&self) -> usize {
        self.cout * self.cin * self.kernel
    }
}

/// Rows of output below which a single sample is not split over threads.
const MIN_ROWS_TO_SPLIT: usize = 16;

/// Forward: `y = relu?(conv(x, w) + bias)`, `x` `[batch, cin, W]`, `w` `[cout, cin, k]`
/// (PyTorch layout), `bias` `[cout]`, `y` `[batch, cout, W]` (every element written), with
/// the GEMMs of `kernel` (usually [`gemm::gemm_kernel`]).
///
/// # Panics
/// If a slice length disagrees with `dims`.
pub fn forward(
    kernel: GemmKernel,
    dims: ConvDims,
    x: &[f32],
    w: &[f32],
    bias: &[f32],
    relu: bool,
    y: &mut [f32],
) {
    assert_eq!(x.len(), dims.x_len(), "dilated::forward: x");
    assert_eq!(w.len(), dims.w_len(), "dilated::forward: weight");
    assert_eq!(bias.len(), dims.cout, "dilated::forward: bias");
    assert_eq!(y.len(), dims.y_len(), "dilated::forward: y");
    if y.is_empty() {
        return;
    }
    let taps = taps(dims.kernel, dims.dilation, dims.width);
    let wt = tap_major(&dims, &taps, w);
    forward_taps(kernel, &dims, &taps, x, &wt, bias, relu, y);
}

/// The weight of the useful taps, tap-major: `[tap][cout][cin]` (each tap's matrix
/// contiguous and row-major, so the GEMM reads it without a strided gather).
pub(crate) fn tap_major(dims: &ConvDims, taps: &[Tap], w: &[f32]) -> Vec<f32> {
    let size = dims.cout * dims.cin;
    let mut wt = vec![0.0f32; taps.len() * size];
    // Reads w once in order (rows of k taps), writes one stream per tap.
    for (i, row) in w.chunks_exact(dims.kernel).take(size).enumerate() {
        for (t, tap) in taps.iter().enumerate() {
            wt[t * size + i] = row[tap.index];
        }
    }
    wt
}

/// The weight of the useful taps, tap-major and transposed: `[tap][cin][cout]` (each tap's
/// matrix of [`tap_major`] transposed).
fn tap_major_transposed(dims: &ConvDims, taps: &[Tap], w: &[f32]) -> Vec<f32> {
    let size = dims.cout * dims.cin;
    let wt = tap_major(dims, taps, w);
    let mut wtt = vec![0.0f32; wt.len()];
    for (src, dst) in wt.chunks_exact(size).zip(wtt.chunks_exact_mut(size)) {
        transpose(src, dims.cout, dims.cin, dims.cout, dst);
    }
    wtt
}

/// [`forward`] with the taps and the tap-major weight ([`tap_major`]) precomputed
/// (no allocation).
#[allow(clippy::too_many_arguments)]
pub(crate) fn forward_taps(
    kernel: GemmKernel,
    dims: &ConvDims,
    taps: &[Tap],
    x: &[f32],
    wt: &[f32],
    bias: &[f32],
    relu: bool,
    y: &mut [f32],
) {
    let (xs, ys) = (dims.cin * dims.width, dims.cout * dims.width);
    if dims.batch > 1 {
        y.par_chunks_mut(ys)
            .zip(x.par_chunks(xs))
            .for_each(|(yb, xb)| forward_rows(kernel, dims, taps, xb, wt, 0, bias, relu, yb));
    } else if dims.cout >= MIN_ROWS_TO_SPLIT && rayon::current_num_threads() > 1 {
        let half = dims.cout / 2;
        let (y0, y1) = y.split_at_mut(half * dims.width);
        let (b0, b1) = bias.split_at(half);
        rayon::join(
            || forward_rows(kernel, dims, taps, x, wt, 0, b0, relu, y0),
            || forward_rows(kernel, dims, taps, x, wt, half, b1, relu, y1),
        );
    } else {
        forward_rows(kernel, dims, taps, x, wt, 0, bias, relu, y);
    }
}

/// One sample, output rows `row0..row0 + bias.len()` (`bias` is that block of the bias):
/// `y` holds those rows of W; `wt` is the whole tap-major weight.
#[allow(clippy::too_many_arguments)]
pub(crate) fn forward_rows(
    kernel: GemmKernel,
    dims: &ConvDims,
    taps: &[Tap],
    x: &[f32],
    wt: &[f32],
    row0: usize,
    bias: &[f32],
    relu: bool,
    y: &mut [f32],
) {
    let width = dims.width;
    let rows = bias.len();
    for (row, &b) in y.chunks_exact_mut(width).zip(bias) {
        row.fill(b);
    }
    let tap_size = dims.cout * dims.cin;
    for (t, tap) in taps.iter().enumerate() {
        gemm_acc(
            kernel,
            Mnk::new(rows, tap.len, dims.cin),
            MatMut::new(&mut y[tap.out_start..], width, 1),
            Mat::new(
                &wt[t * tap_size + row0 * dims.cin..(t + 1) * tap_size],
                dims.cin,
                1,
            ),
            Mat::new(&x[tap.in_start..], width, 1),
        );
    }
    if relu {
        passes::relu_in_place(y);
    }
}

/// Gradients of one convolution call.
#[derive(Clone, Debug, PartialEq)]
pub struct ConvGrads {
    /// d loss / d x, `[batch, cin, W]` (when asked for).
    pub x: Option<Vec<f32>>,
    /// d loss / d weight, `[cout, cin, k]` (zero on taps that never read a sample).
    pub weight: Vec<f32>,
    /// d loss / d bias, `[cout]`.
    pub bias: Vec<f32>,
}

/// Samples per chunk of the weight-gradient sum: a function of the batch size only, so the
/// order of the float additions does not depend on the number of threads.
fn chunk_samples(batch: usize) -> usize {
    const CHUNKS: usize = 8;
    batch.div_ceil(CHUNKS).max(1)
}

/// Backward of [`forward`]: `y` is the forward's output (after the ReLU when `relu`), `dy`
/// the gradient of the loss with respect to it. Computes the input gradient only when
/// `need_x`. GEMMs of `kernel`, as in [`forward`].
///
/// # Panics
/// If a slice length disagrees with `dims`.
#[allow(clippy::too_many_arguments)]
pub fn backward(
    kernel: GemmKernel,
    dims: ConvDims,
    x: &[f32],
    w: &[f32],
    y: &[f32],
    dy: &[f32],
    relu: bool,
    need_x: bool,
) -> ConvGrads {
    assert_eq!(x.len(), dims.x_len(), "dilated::backward: x");
    assert_eq!(w.len(), dims.w_len(), "dilated::backward: weight");
    assert_eq!(y.len(), dims.y_len(), "dilated::backward: y");
    assert_eq!(dy.len(), dims.y_len(), "dilated::backward: dy");
    let taps = taps(dims.kernel, dims.dilation, dims.width);
    let (xs, ys) = (dims.cin * dims.width, dims.cout * dims.width);
    let tap_size = dims.cout * dims.cin;
    let chunk = chunk_samples(dims.batch);
    let mut dx = need_x.then(|| vec![0.0f32; dims.x_len()]);
    // Transposed per tap, [tap][cin][cout], so the input gradient's left operand W_tᵀ has
    // contiguous rows.
    let wtt = if need_x {
        tap_major_transposed(&dims, &taps, w)
    } else {
        Vec::new()
    };

    // Per chunk: (dW in tap-major layout [tap][cout][cin], db).
    let work = |c: usize, dx_chunk: Option<&mut [f32]>| -> (Vec<f32>, Vec<f32>) {
        let b0 = c * chunk;
        let b1 = (b0 + chunk).min(dims.batch);
        // Each tap's block of dwt is zeroed just before the chunk's first sample adds to it
        // (sample_grads), while it is in cache; g and xt are written whole before each use.
        let mut dwt = scratch::reused(taps.len() * tap_size);
        let mut db = vec![0.0f32; dims.cout];
        let mut g = scratch::reused(ys);
        let mut xt = scratch::reused(dims.width * xt_stride(dims.cin));
        let mut dx_chunk = dx_chunk;
        for b in b0..b1 {
            let xb = &x[b * xs..(b + 1) * xs];
            let yb = &y[b * ys..(b + 1) * ys];
            let dyb = &dy[b * ys..(b + 1) * ys];
            if relu {
                passes::relu_mask(&mut g, yb, dyb);
            } else {
                g.copy_from_slice(dyb);
            }
            transpose::add_row_sums(&g, dims.width, &mut db);
            let dxb = dx_chunk
                .as_deref_mut()
                .map(|dxc| (&wtt[..], &mut dxc[(b - b0) * xs..(b - b0 + 1) * xs]));
            transpose(xb, dims.cin, dims.width, xt_stride(dims.cin), &mut xt);
            let fresh = b == b0;
            sample_grads(kernel, &dims, &taps, (&g, &xt), (&mut dwt, fresh), dxb);
        }
        scratch::give(g);
        scratch::give(xt);
        (dwt, db)
    };

    let chunks = dims.batch.div_ceil(chunk);
    let partials: Vec<(Vec<f32>, Vec<f32>)> = match dx.as_deref_mut() {
        Some(dx) if dims.batch > 0 => dx
            .par_chunks_mut(chunk * xs)
            .enumerate()
            .map(|(c, dxc)| work(c, Some(dxc)))
            .collect(),
        _ => (0..chunks).into_par_iter().map(|c| work(c, None)).collect(),
    };

    let (weight, bias) = sum_partials(&dims, &taps, &partials);
    for (pw, _) in partials {
        scratch::give(pw);
    }
    ConvGrads {
        x: dx,
        weight,
        bias,
    }
}

/// Row stride of a transposed input `[W][cin]` in [`sample_grads`]: `cin` plus 4, so that a
/// power-of-two channel count does not put every row of a column block in the same few sets
/// of the L1 cache.
fn xt_stride(cin: usize) -> usize {
    cin + 4
}

/// One sample's gradients, tap by tap over each tap's exact range:
/// `dW_t += g[:, out] · x[:, in]ᵀ` (tap-major `dwt`; `xt` is the sample's input transposed,
/// `[W][cin]` with rows of [`xt_stride`], so the product's right operand has contiguous rows)
/// and, when `dx` is given as (the transposed tap-major weight `[tap][cin][cout]`, this
/// sample's input gradient),
/// `dx[:, in] += W_tᵀ · g[:, out]`. When `fresh` (the chunk's first sample), each tap's
/// block of `dwt` is set to zero first, whatever it held.
fn sample_grads(
    kernel: GemmKernel,
    dims: &ConvDims,
    taps: &[Tap],
    (g, xt): (&[f32], &[f32]),
    (dwt, fresh): (&mut [f32], bool),
    mut dx: Option<(&[f32], &mut [f32])>,
) {
    let tap_size = dims.cout * dims.cin;
    for (t, tap) in taps.iter().enumerate() {
        let tap_range = t * tap_size..(t + 1) * tap_size;
        let g_out = Mat::new(&g[tap.out_start..], dims.width, 1);
        if let Some((wtt, dxb)) = dx.as_mut() {
            let size = Mnk::new(dims.cin, tap.len, dims.cout);
            let dst = MatMut::new(&mut dxb[tap.in_start..], dims.width, 1);
            let wt_t = Mat::new(&wtt[tap_range.clone()], dims.cout, 1);
            gemm_acc(kernel, size, dst, wt_t, g_out);
        }
        let size = Mnk::new(dims.cout, dims.cin, tap.len);
        if fresh {
            dwt[tap_range.clone()].fill(0.0);
        }
        let dst = MatMut::new(&mut dwt[tap_range], dims.cin, 1);
        let stride = xt_stride(dims.cin);
        let x_in = Mat::new(&xt[tap.in_start * stride..], stride, 1);
        gemm_acc(kernel, size, dst, g_out, x_in);
    }
}

/// Fixed-order sum of the chunks' (tap-major dW, db), then [tap][cout][cin] -> [cout][cin][k]:
/// the same result on any number of threads.
fn sum_partials(
    dims: &ConvDims,
    taps: &[Tap],
    partials: &[(Vec<f32>, Vec<f32>)],
) -> (Vec<f32>, Vec<f32>) {
    /// Elements of the weight gradient summed per parallel task.
    const SPAN: usize = 1 << 14;
    let tap_size = dims.cout * dims.cin;
    // (No partials only for an empty batch: then the gradient is zero.)
    let mut dwt = if partials.is_empty() {
        scratch::zeroed(taps.len() * tap_size)
    } else {
        scratch::reused(taps.len() * tap_size)
    };
    let mut bias = vec![0.0f32; dims.cout];
    // Every element adds the chunks' partials in chunk order to zero, whichever thread sums
    // its span: `0.0 + p₀` written first (not p₀ itself: the sum turns a −0.0 into +0.0),
    // then `+ p₁`, `+ p₂`, ….
    dwt.par_chunks_mut(SPAN).enumerate().for_each(|(s, out)| {
        for (c, (pw, _)) in partials.iter().enumerate() {
            let part = &pw[s * SPAN..];
            if c == 0 {
                for (a, v) in out.iter_mut().zip(part) {
                    *a = 0.0 + v;
                }
            } else {
                for (a, v) in out.iter_mut().zip(part) {
                    *a += v;
                }
            }
        }
    });
    for (_, pb) in partials {
        for (a, v) in bias.iter_mut().zip(pb) {
            *a += v;
        }
    }
    let mut weight = vec![0.0f32; dims.w_len()];
    for (t, tap) in taps.iter().enumerate() {
        for (i, &v) in dwt[t * tap_size..(t + 1) * tap_size].iter().enumerate() {
            weight[i * dims.kernel + tap.index] = v;
        }
    }
    scratch::give(dwt);
    (weight, bias)
}

#[cfg(test)]
mod tests {
    use super::gemm::gemm_kernel;
    use super::*;
    use crate::testutil::uniform;

    /// Input, weight, bias and an output-shaped probe (or output gradient) of `dims`,
    /// drawn from `uniform` with seeds `seed..seed + 4`.
    fn problem(dims: ConvDims, seed: u64) -> (Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>) {
        (
            uniform(dims.x_len(), seed),
            uniform(dims.w_len(), seed + 1),
            uniform(dims.cout, seed + 2),
            uniform(dims.y_len(), seed + 3),
        )
    }

    /// Direct definition: y[b, o, t] = bias[o] + Σ_{i, j} w[o, i, j] · x[b, i, t + j·d − left].
    fn reference(dims: ConvDims, x: &[f32], w: &[f32], bias: &[f32], relu: bool) -> Vec<f32> {
        let (left, _) = same_padding(dims.kernel, dims.dilation);
        let wd = dims.width as i64;
        let mut y = vec![0.0f32; dims.y_len()];
        for b in 0..dims.batch {
            for o in 0..dims.cout {
                for t in 0..dims.width {
                    let mut acc = bias[o] as f64;
                    for i in 0..dims.cin {
                        for j in 0..dims.kernel {
                            let s = t as i64 + (j * dims.dilation) as i64 - left as i64;
                            if (0..wd).contains(&s) {
                                acc += w[(o * dims.cin + i) * dims.kernel + j] as f64
                                    * x[(b * dims.cin + i) * dims.width + s as usize] as f64;
                            }
                        }
                    }
                    let v = acc as f32;
                    y[(b * dims.cout + o) * dims.width + t] = if relu { v.max(0.0) } else { v };
                }
            }
        }
        y
    }

    #[test]
    fn taps_of_last_magnet_layer_are_the_six_central_ones() {
        let t = taps(20, 64, 200);
        assert_eq!(
            t.iter().map(|t| t.index).collect::<Vec<_>>(),
            (7..13).collect::<Vec<_>>()
        );
        // offset −160: outputs 160..200 read inputs 0..40.
        assert_eq!(
            t[0],
            Tap {
                index: 7,
                out_start: 160,
                in_start: 0,
                len: 40
            }
        );
        let useful: usize = taps(20, 64, 200).iter().map(|t| t.len).sum();
        assert_eq!(useful, 2 * (40 + 104 + 168));
    }

    #[test]
    fn forward_matches_the_definition_with_odd_padding_and_one_row() {
        for (batch, cin, cout, width, kernel, dilation) in [
            (3, 2, 5, 17, 4, 1),
            (1, 3, 1, 10, 4, 2),
            (1, 4, 20, 9, 3, 8),
            (2, 1, 2, 3, 5, 1),
        ] {
            let dims = ConvDims::of_shapes([batch, cin, width], [cout, cin, kernel], dilation);
            let x = uniform(dims.x_len(), 1);
            let w = uniform(dims.w_len(), 2);
            let bias = uniform(cout, 3);
            for relu in [false, true] {
                let mut y = vec![f32::NAN; dims.y_len()];
                forward(gemm_kernel(), dims, &x, &w, &bias, relu, &mut y);
                let want = reference(dims, &x, &w, &bias, relu);
                for (a, b) in y.iter().zip(&want) {
                    assert!((a - b).abs() < 1e-5, "{dims:?} relu {relu}: {a} vs {b}");
                }
            }
        }
    }

    #[test]
    fn portable_gemm_gives_the_same_convolution_and_gradients() {
        let dims = ConvDims::of_shapes([3, 8, 40], [16, 8, 9], 4);
        let (x, w, bias, dy) = problem(dims, 4);
        let run = |k| {
            let mut y = vec![0.0f32; dims.y_len()];
            forward(k, dims, &x, &w, &bias, true, &mut y);
            let g = backward(k, dims, &x, &w, &y, &dy, true, true);
            (y, g)
        };
        let (yp, gp) = run(GemmKernel::Portable);
        let (ys, gs) = run(GemmKernel::Simd);
        let close = |a: &[f32], b: &[f32], what: &str| {
            for (u, v) in a.iter().zip(b) {
                assert!((u - v).abs() < 1e-4, "{what}: {u} vs {v}");
            }
        };
        close(&yp, &ys, "y");
        close(gp.x.as_deref().unwrap(), gs.x.as_deref().unwrap(), "dx");
        close(&gp.weight, &gs.weight, "dw");
        close(&gp.bias, &gs.bias, "db");
    }

    #[test]
    fn backward_matches_finite_differences_of_the_definition() {
        let dims = ConvDims::of_shapes([2, 3, 12], [4, 3, 5], 2);
        let (x, w, bias, probe) = problem(dims, 8);
        // loss = Σ probe · y without ReLU (linear, so central differences are exact up to
        // rounding).
        let loss = |x: &[f32], w: &[f32], bias: &[f32]| -> f64 {
            reference(dims, x, w, bias, false)
                .iter()
                .zip(&probe)
                .map(|(a, b)| (a * b) as f64)
                .sum()
        };
        let mut y = vec![0.0f32; dims.y_len()];
        forward(gemm_kernel(), dims, &x, &w, &bias, false, &mut y);
        let g = backward(gemm_kernel(), dims, &x, &w, &y, &probe, false, true);
        let h = 1e-2f32;
        let fd = |f: &dyn Fn(f32) -> f64| ((f(h) - f(-h)) / (2.0 * h as f64)) as f32;
        // Central difference of the loss in one element of one parameter against the
        // analytic gradient there.
        let check =
            |what: &str, idx: &[usize], grad: &[f32], perturbed: &dyn Fn(usize, f32) -> f64| {
                for &i in idx {
                    let d = fd(&|e| perturbed(i, e));
                    assert!(
                        (d - grad[i]).abs() < 1e-3,
                        "{what}[{i}]: {d} vs {}",
                        grad[i]
                    );
                }
            };
        let with = |v: &[f32], i: usize, e: f32| {
            let mut v = v.to_vec();
            v[i] += e;
            v
        };
        check("dw", &[0, 7, 20, dims.w_len() - 1], &g.weight, &|i, e| {
            loss(&x, &with(&w, i, e), &bias)
        });
        let gx = g.x.as_deref().unwrap();
        check("dx", &[0, 5, 30, dims.x_len() - 1], gx, &|i, e| {
            loss(&with(&x, i, e), &w, &bias)
        });
        let all: Vec<usize> = (0..dims.cout).collect();
        check("db", &all, &g.bias, &|i, e| {
            loss(&x, &w, &with(&bias, i, e))
        });
    }

    #[test]
    fn reused_buffers_holding_nan_do_not_leak_into_the_gradients() {
        // The backward takes its partial sums, masked gradients and transposes from the
        // scratch pool without zeroing them; fill the pool with NaN and run it again.
        let dims = ConvDims::of_shapes([5, 16, 60], [24, 16, 7], 2);
        let (x, w, bias, dy) = problem(dims, 21);
        let run = || {
            let mut y = vec![0.0f32; dims.y_len()];
            forward(gemm_kernel(), dims, &x, &w, &bias, true, &mut y);
            backward(gemm_kernel(), dims, &x, &w, &y, &dy, true, true)
        };
        let clean = run();
        for len in [100, 1_000, 10_000, 100_000] {
            for _ in 0..4 {
                scratch::give(vec![f32::NAN; len]);
            }
        }
        let again = run();
        let bits = |g: &ConvGrads| -> Vec<u32> {
            let dx = g.x.as_deref().unwrap_or_default();
            [dx, &g.weight, &g.bias]
                .concat()
                .iter()
                .map(|v| v.to_bits())
                .collect()
        };
        assert!(again.weight.iter().all(|v| v.is_finite()));
        assert_eq!(bits(&clean), bits(&again));
    }

    #[test]
    fn gradients_are_bitwise_the_same_on_one_and_two_threads() {
        let dims = ConvDims::of_shapes([13, 16, 50], [32, 16, 7], 2);
        let (x, w, bias, dy) = problem(dims, 12);
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut y = vec![0.0f32; dims.y_len()];
                forward(gemm_kernel(), dims, &x, &w, &bias, true, &mut y);
                (
                    y.clone(),
                    backward(gemm_kernel(), dims, &x, &w, &y, &dy, true, true),
                )
            })
        };
        let one = run(1);
        let two = run(2);
        assert_eq!(one.0, two.0);
        assert_eq!(one.1, two.1);
    }
}
