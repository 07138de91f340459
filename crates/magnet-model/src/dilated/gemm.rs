//! The one matrix primitive of the dilated convolution, `dst += a · b` on strided f32
//! slices, in two interchangeable implementations:
//!
//! - [`GemmKernel::Simd`] (default): where the CPU has AVX2 and FMA (detected at run time),
//!   our own register-tiled kernel ([`super::tile`]) for every product whose destination and
//!   right operand have contiguous rows (all of the dilated convolution's); else the `gemm`
//!   crate (the same version burn-flex links), which picks its micro-kernel at run time from
//!   the CPU: AVX-512 (compiled in by the `x86-v4` feature, which magnet-model turns on), AVX2
//!   + FMA, or scalar.
//! - [`GemmKernel::Portable`]: plain Rust loops, no SIMD selection at all. Forced with
//!   [`set_gemm_kernel`] or the environment variable `MAGLOC_PORTABLE_GEMM=1` (read once),
//!   and tested against the SIMD path.
//!
//! Also here: [`fma_peak_gflops`], this CPU's measured FP32 FMA throughput, the limit the
//! benchmark's GFLOP/s are compared with.
//!
//! This module, [`super::tile`], `transpose` and `passes` are the only ones of the crate with
//! `unsafe`; here: the call into `gemm` (whose API takes raw pointers; every bound is checked
//! on the slices before the call) and the calls of the FMA loops and of the portable kernel's
//! AVX2 build, compiled for a CPU feature (made only after detecting the feature).

use std::sync::atomic::{AtomicU8, Ordering};

/// Which implementation the convolution's matrix products (`gemm_acc`) use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GemmKernel {
    /// The `gemm` crate: SIMD micro-kernels chosen at run time (AVX-512 / AVX2+FMA / scalar).
    Simd,
    /// Plain Rust loops (the portable reference).
    Portable,
}

const UNSET: u8 = 0;
const SIMD: u8 = 1;
const PORTABLE: u8 = 2;
static KERNEL: AtomicU8 = AtomicU8::new(UNSET);

/// The implementation in use: set by [`set_gemm_kernel`], else `Portable` when the
/// environment variable `MAGLOC_PORTABLE_GEMM` is `1` (or `true`), else `Simd`.
pub fn gemm_kernel() -> GemmKernel {
    match KERNEL.load(Ordering::Relaxed) {
        SIMD => GemmKernel::Simd,
        PORTABLE => GemmKernel::Portable,
        _ => {
            let portable = std::env::var("MAGLOC_PORTABLE_GEMM")
                .is_ok_and(|v| v == "1" || v.eq_ignore_ascii_case("true"));
            let k = if portable {
                GemmKernel::Portable
            } else {
                GemmKernel::Simd
            };
            // A concurrent set_gemm_kernel wins over the environment.
            let _ = KERNEL.compare_exchange(
                UNSET,
                if portable { PORTABLE } else { SIMD },
                Ordering::Relaxed,
                Ordering::Relaxed,
            );
            k
        }
    }
}

/// Selects the implementation of the matrix products (`gemm_acc`) for the whole process.
pub fn set_gemm_kernel(kernel: GemmKernel) {
    let v = match kernel {
        GemmKernel::Simd => SIMD,
        GemmKernel::Portable => PORTABLE,
    };
    KERNEL.store(v, Ordering::Relaxed);
}

/// The SIMD level the `gemm` crate can use on this CPU: "avx512f" (only when built with
/// the `x86-v4` feature, as magnet-model is), "avx2+fma", or "scalar".
pub fn simd_level() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            return "avx512f";
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            return "avx2+fma";
        }
    }
    #[cfg(target_arch = "aarch64")]
    {
        return "neon";
    }
    #[allow(unreachable_code)]
    "scalar"
}

/// A strided read-only matrix: element (i, j) is `data[i·rs + j·cs]`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Mat<'a> {
    pub data: &'a [f32],
    pub rs: usize,
    pub cs: usize,
}

impl<'a> Mat<'a> {
    /// `data` with row stride `rs` and column stride `cs`.
    pub fn new(data: &'a [f32], rs: usize, cs: usize) -> Self {
        Mat { data, rs, cs }
    }
}

/// A strided destination matrix: element (i, j) is `data[i·rs + j·cs]`.
#[derive(Debug)]
pub(crate) struct MatMut<'a> {
    pub data: &'a mut [f32],
    pub rs: usize,
    pub cs: usize,
}

impl<'a> MatMut<'a> {
    /// `data` with row stride `rs` and column stride `cs`.
    pub fn new(data: &'a mut [f32], rs: usize, cs: usize) -> Self {
        MatMut { data, rs, cs }
    }
}

/// Index one past the last element an `rows × cols` matrix with strides (rs, cs) touches.
fn extent(rows: usize, cols: usize, rs: usize, cs: usize) -> usize {
    (rows - 1) * rs + (cols - 1) * cs + 1
}

/// Sizes of `dst[m × n] += a[m × k] · b[k × n]`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Mnk {
    pub m: usize,
    pub n: usize,
    pub k: usize,
}

impl Mnk {
    /// `m × n` destination, inner dimension `k`.
    pub fn new(m: usize, n: usize, k: usize) -> Self {
        Mnk { m, n, k }
    }
}

/// `dst[m × n] += a[m × k] · b[k × n]`.
///
/// # Panics
/// If a matrix reaches past the end of its slice (a bug of the caller: all shapes here
/// are computed from the convolution geometry).
pub(crate) fn gemm_acc(kernel: GemmKernel, size: Mnk, dst: MatMut<'_>, a: Mat<'_>, b: Mat<'_>) {
    let Mnk { m, n, k } = size;
    if m == 0 || n == 0 || k == 0 {
        return;
    }
    assert!(
        extent(m, n, dst.rs, dst.cs) <= dst.data.len(),
        "gemm_acc: dst"
    );
    assert!(extent(m, k, a.rs, a.cs) <= a.data.len(), "gemm_acc: a");
    assert!(extent(k, n, b.rs, b.cs) <= b.data.len(), "gemm_acc: b");
    match kernel {
        GemmKernel::Simd => simd(size, dst, a, b),
        GemmKernel::Portable => portable(size, dst, a, b),
    }
}

fn simd(size: Mnk, dst: MatMut<'_>, a: Mat<'_>, b: Mat<'_>) {
    if super::tile::applies(&dst, &b) {
        super::tile::gemm_acc(size, dst, a, b);
    } else {
        gemm_crate(size, dst, a, b);
    }
}

/// The `gemm` crate's product (its micro-kernel chosen at run time from the CPU).
#[allow(unsafe_code)]
fn gemm_crate(Mnk { m, n, k }: Mnk, dst: MatMut<'_>, a: Mat<'_>, b: Mat<'_>) {
    // SAFETY: `gemm_acc` checked that every element the three strided matrices address lies
    // inside its slice (extent ≤ len, strides and sizes non-negative and m, n, k ≥ 1), so all
    // reads and writes are in bounds; `dst` is a unique `&mut` borrow and `a`, `b` shared
    // borrows, so dst overlaps neither; strides fit in isize because the extents fit in a
    // slice length. The types are f32 (gemm's f32 path). Parallelism::None: single-threaded,
    // a fixed order of operations (deterministic).
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.data.as_mut_ptr(),
            dst.cs as isize,
            dst.rs as isize,
            true,
            a.data.as_ptr(),
            a.cs as isize,
            a.rs as isize,
            b.data.as_ptr(),
            b.cs as isize,
            b.rs as isize,
            1.0f32,
            1.0f32,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// Whether [`portable`] may run its AVX2 build (tests turn it off to check that both builds
/// give the same bits).
static PORTABLE_AVX2: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(true);

/// Lets the portable kernel use its AVX2 build where the CPU has AVX2 (`true`, the default)
/// or keeps it on the baseline x86-64 build (`false`). Both compute every sum in the same
/// order with the same operations, so they give the same bits; only the speed differs.
pub fn set_portable_avx2(allowed: bool) {
    PORTABLE_AVX2.store(allowed, Ordering::Relaxed);
}

/// Partial sums of a dot product in [`portable`]: a fixed number, whatever the CPU, so
/// the order of the additions is the same everywhere (one AVX2 register holds them all).
const DOT_LANES: usize = 8;

/// The portable kernel: plain Rust loops whose every sum has one order fixed here, never
/// the compiler's or the CPU's. Products are not fused into FMAs (Rust never contracts
/// `a * b + c`), and vectorization happens only across independent outputs (or the fixed
/// [`DOT_LANES`] partial sums), so the AVX2 build and the baseline build agree bit for bit.
fn portable(size: Mnk, dst: MatMut<'_>, a: Mat<'_>, b: Mat<'_>) {
    #[cfg(target_arch = "x86_64")]
    if PORTABLE_AVX2.load(Ordering::Relaxed) && std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (just detected), the only requirement of the call.
        #[allow(unsafe_code)]
        unsafe {
            portable_avx2(size, dst, a, b)
        };
        return;
    }
    portable_body(size, dst, a, b);
}

/// [`portable_body`] compiled for AVX2 (8-lane vectors across outputs).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn portable_avx2(size: Mnk, dst: MatMut<'_>, a: Mat<'_>, b: Mat<'_>) {
    portable_body(size, dst, a, b);
}

#[inline(always)]
fn portable_body(Mnk { m, n, k }: Mnk, dst: MatMut<'_>, a: Mat<'_>, b: Mat<'_>) {
    let MatMut {
        data: dst,
        rs: dst_rs,
        cs: dst_cs,
    } = dst;
    if a.cs == 1 && b.rs == 1 {
        // Both operands contiguous along k (the weight gradient): dot products, each in
        // DOT_LANES partial sums over k (lane l takes k ≡ l mod DOT_LANES), added in lane
        // order, then the tail in order.
        let full = k - k % DOT_LANES;
        for i in 0..m {
            let arow = &a.data[i * a.rs..i * a.rs + k];
            for j in 0..n {
                let bcol = &b.data[j * b.cs..j * b.cs + k];
                let mut part = [0.0f32; DOT_LANES];
                for (ua, vb) in arow[..full]
                    .chunks_exact(DOT_LANES)
                    .zip(bcol[..full].chunks_exact(DOT_LANES))
                {
                    for l in 0..DOT_LANES {
                        part[l] += ua[l] * vb[l];
                    }
                }
                let mut dot = part.iter().fold(0.0f32, |s, &v| s + v);
                for p in full..k {
                    dot += arow[p] * bcol[p];
                }
                dst[i * dst_rs + j * dst_cs] += dot;
            }
        }
        return;
    }
    // Every output starts at its dst value and adds a[i][p]·b[p][j] for p = 0, 1, ... in
    // turn (vectorized across j only).
    for i in 0..m {
        for p in 0..k {
            let aip = a.data[i * a.rs + p * a.cs];
            if b.cs == 1 && dst_cs == 1 {
                let brow = &b.data[p * b.rs..p * b.rs + n];
                let drow = &mut dst[i * dst_rs..i * dst_rs + n];
                for (d, &bv) in drow.iter_mut().zip(brow) {
                    *d += aip * bv;
                }
            } else {
                for j in 0..n {
                    dst[i * dst_rs + j * dst_cs] += aip * b.data[p * b.rs + j * b.cs];
                }
            }
        }
    }
}

/// Independent FMA chains per loop: enough to cover the FMA latency (4-5 cycles) on two
/// ports, few enough to stay in registers with the two constants (16 ymm, 32 zmm).
const CHAINS: usize = 12;

/// `iters` rounds of `acc = acc·m + a` on `CHAINS` vectors of `LANES` lanes each: 2 FLOP
/// per lane and round. Plain Rust; the target features below let LLVM emit one vector FMA
/// per chain and round.
#[inline(always)]
fn fma_rounds<const N: usize>(iters: u64, m: f32, a: f32) -> f32 {
    let mut acc = [0.0f32; N];
    for (i, v) in acc.iter_mut().enumerate() {
        *v = i as f32 * 1e-3;
    }
    for _ in 0..iters {
        for v in acc.iter_mut() {
            *v = v.mul_add(m, a);
        }
    }
    acc.iter().sum()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn fma_avx512(iters: u64, m: f32, a: f32) -> f32 {
    fma_rounds::<{ 2 * CHAINS * 16 }>(iters, m, a)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn fma_avx2(iters: u64, m: f32, a: f32) -> f32 {
    fma_rounds::<{ CHAINS * 8 }>(iters, m, a)
}

/// FLOPs of one `fma_loop(iters)` call on this CPU's widest FMA, and the call.
#[allow(unsafe_code)]
fn fma_loop(iters: u64) -> (u64, f32) {
    let (m, a) = (
        std::hint::black_box(0.999_999f32),
        std::hint::black_box(1e-6f32),
    );
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F (detected just above), the only feature
            // `fma_avx512` is compiled for.
            let r = unsafe { fma_avx512(iters, m, a) };
            return (iters * (2 * CHAINS * 16 * 2) as u64, r);
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the CPU has AVX2 and FMA (detected just above), the features
            // `fma_avx2` is compiled for.
            let r = unsafe { fma_avx2(iters, m, a) };
            return (iters * (CHAINS * 8 * 2) as u64, r);
        }
    }
    (
        iters * (CHAINS * 4 * 2) as u64,
        fma_rounds::<{ CHAINS * 4 }>(iters, m, a),
    )
}

/// This CPU's FP32 FMA throughput in GFLOP/s on `threads` threads running at once (an
/// FMA = 2 FLOP), with the widest FMA the CPU has (AVX-512, AVX2+FMA, else whatever the
/// portable loop compiles to), over about `seconds`. Every thread times many short calls
/// (~2 ms) and keeps its best rate, so that a call during which another process took the
/// core doesn't count; the threads' best rates are summed.
pub fn fma_peak_gflops(threads: usize, seconds: f64) -> f64 {
    const CALL_S: f64 = 0.002;
    let threads = threads.max(1);
    // Calibrate the rounds so one call takes ~2 ms on this thread.
    let mut iters = 1u64 << 12;
    loop {
        let t = std::time::Instant::now();
        std::hint::black_box(fma_loop(iters));
        let e = t.elapsed().as_secs_f64();
        if e > CALL_S || iters > 1 << 34 {
            iters = ((iters as f64) * CALL_S / e.max(1e-9)).max(1.0) as u64;
            break;
        }
        iters *= 2;
    }
    let calls = ((seconds / CALL_S).ceil() as usize).clamp(3, 5000);
    std::thread::scope(|s| {
        let hs: Vec<_> = (0..threads)
            .map(|_| {
                s.spawn(move || {
                    let mut best = 0.0f64;
                    for _ in 0..calls {
                        let t = std::time::Instant::now();
                        let (flops, r) = fma_loop(iters);
                        std::hint::black_box(r);
                        let secs = t.elapsed().as_secs_f64().max(1e-9);
                        best = best.max(flops as f64 / secs * 1e-9);
                    }
                    best
                })
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap_or(0.0)).sum()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::uniform;

    /// Runs both kernels on `dst += A·B` (7×5 by 5×11, `dst` rows strided by 12) with the
    /// given (row, column) strides and checks each element against the definition.
    fn check_both(a_strides: (usize, usize), b_strides: (usize, usize), what: &str) {
        let (m, n, k) = (7, 11, 5);
        let a = uniform(9 * 5 + 7, 1);
        let b = uniform(13 * 5, 2);
        let init = uniform(12 * 7, 3);
        let ((ars, acs), (brs, bcs)) = (a_strides, b_strides);
        let (am, bm) = (Mat::new(&a, ars, acs), Mat::new(&b, brs, bcs));
        let (mut d1, mut d2) = (init.clone(), init.clone());
        simd(Mnk::new(m, n, k), MatMut::new(&mut d1, 12, 1), am, bm);
        portable(Mnk::new(m, n, k), MatMut::new(&mut d2, 12, 1), am, bm);
        for i in 0..m {
            for j in 0..n {
                let dot: f32 = (0..k)
                    .map(|p| a[i * ars + p * acs] * b[p * brs + j * bcs])
                    .sum();
                let want = init[i * 12 + j] + dot;
                assert!(
                    (d1[i * 12 + j] - want).abs() < 1e-5,
                    "simd {what} ({i}, {j})"
                );
                assert!(
                    (d2[i * 12 + j] - want).abs() < 1e-5,
                    "portable {what} ({i}, {j})"
                );
            }
        }
    }

    /// The portable kernel sums in exactly the order of the definition
    /// (dst, then + a[i][p]·b[p][j] for p = 0, 1, ...): equal bits, on both of its builds,
    /// for sizes with full tiles and ragged edges.
    #[test]
    fn portable_sums_in_the_order_of_the_definition_bit_for_bit() {
        let (m, n, k) = (9, 37, 13);
        let (a, b, init) = (uniform(m * k, 4), uniform(k * 40, 5), uniform(m * 41, 6));
        let mut want = init.clone();
        for i in 0..m {
            for j in 0..n {
                let mut v = init[i * 41 + j];
                for p in 0..k {
                    v += a[i * k + p] * b[p * 40 + j];
                }
                want[i * 41 + j] = v;
            }
        }
        for avx2 in [true, false] {
            set_portable_avx2(avx2);
            let mut d = init.clone();
            let (am, bm) = (Mat::new(&a, k, 1), Mat::new(&b, 40, 1));
            portable(Mnk::new(m, n, k), MatMut::new(&mut d, 41, 1), am, bm);
            assert!(d == want, "avx2 build {avx2}");
        }
        set_portable_avx2(true);
    }

    #[test]
    fn simd_and_portable_agree_on_strided_matrices() {
        // a column-major-ish (rs, cs) = (1, 9), b row-major with rs 13: every stride kind
        // the convolution uses.
        check_both((1, 9), (13, 1), "strided");
        // The dot-product path (a and b contiguous along k): a row-major, b column-major.
        check_both((5, 1), (1, 5), "dot");
    }

    /// The two implementations behind `GemmKernel::Simd` (our tile kernel on AVX2 + FMA,
    /// the `gemm` crate elsewhere: the path a CPU without AVX2 takes) agree on a product of
    /// the convolution's kind, ragged in every dimension.
    #[test]
    fn tile_kernel_and_gemm_crate_agree() {
        let (m, n, k) = (37, 203, 70);
        let (a, b, init) = (uniform(m * k, 7), uniform(k * 210, 8), uniform(m * 211, 9));
        let (am, bm) = (Mat::new(&a, k, 1), Mat::new(&b, 210, 1));
        let mut d1 = init.clone();
        gemm_crate(Mnk::new(m, n, k), MatMut::new(&mut d1, 211, 1), am, bm);
        let mut d2 = init.clone();
        simd(Mnk::new(m, n, k), MatMut::new(&mut d2, 211, 1), am, bm);
        for (i, (u, v)) in d1.iter().zip(&d2).enumerate() {
            assert!((u - v).abs() < 1e-4, "element {i}: {u} vs {v}");
        }
    }

    #[test]
    #[should_panic(expected = "gemm_acc: b")]
    fn gemm_acc_rejects_a_matrix_past_its_slice() {
        let a = [0.0f32; 4];
        let b = [0.0f32; 3];
        let mut d = [0.0f32; 4];
        let size = Mnk::new(2, 2, 2);
        let (am, bm) = (Mat::new(&a, 2, 1), Mat::new(&b, 2, 1));
        gemm_acc(GemmKernel::Simd, size, MatMut::new(&mut d, 2, 1), am, bm);
    }

    #[test]
    fn fma_peak_is_positive() {
        assert!(fma_peak_gflops(1, 0.01) > 0.1);
    }

    #[test]
    fn simd_level_is_named() {
        assert!(["avx512f", "avx2+fma", "neon", "scalar"].contains(&simd_level()));
    }
}
