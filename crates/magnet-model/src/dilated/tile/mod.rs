//! Our own register-tiled kernels for the convolution's products, used by
//! [`super::gemm::GemmKernel::Simd`] where the CPU has AVX2 and FMA (detected at run time) and
//! the destination's and the right operand's rows are contiguous, which is every product of
//! the dilated convolution. Where the CPU also has AVX-512F, the same tiles run on 16-lane
//! vectors (`avx512.rs`); the AVX2 tiles are in `avx2.rs`, the blocking both share is here.
//!
//! Written by hand because the shapes are the convolution's, not a general GEMM's: `dst[m × n]
//! += a[m × k] · b[k × n]` with `n` the time axis (about 200, rarely a multiple of the `gemm`
//! crate's tile) or the channels, `k` only 2-256, and `a` read at any strides. The `gemm` crate
//! packs both operands into panels on every call and runs edge kernels on every ragged tile
//! (a fifth of a training step, results.md §4c); here nothing is packed: a tile of 4 rows ×
//! 24 columns (12 accumulators, three 8-lane vectors per row) broadcasts `a[i][p]` straight
//! from its strided storage and loads the rows of `b` where they lie, and the last columns of a
//! row use masked loads and stores (never reading or writing past column `n − 1`).
//!
//! Every output adds its products in input order (`p = 0, 1, …`), one FMA each, starting from
//! its value in `dst`, so the result depends only on the operands, never on the threads or
//! on the vector width: the AVX2 and the AVX-512 tiles give the same bits.

use std::sync::atomic::{AtomicU8, Ordering};

use super::gemm::{Mat, MatMut, Mnk};

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;
#[cfg(target_arch = "x86_64")]
use avx2::Avx2;

/// Vectors per row of a tile (columns = `VECS · LANES`), at both widths. 4 × 3 accumulators,
/// the three vectors of `b`'s row and one broadcast fill AVX2's 16 registers exactly, and need
/// one broadcast per 3 FMAs: on an AMD EPYC (Zen 3) a loop of 12 FMAs with 3 loads and 4
/// broadcasts runs at the FMA peak, the classic 6 × 16 tile's 2 loads and 6 broadcasts at
/// 82 % of it (the broadcasts are the limit; results.md §4c). LLVM spills one accumulator of
/// a 4 × 3 tile written with intrinsics, so the full AVX2 tile is written in assembly
/// ([`Tile::full`]); the edge tiles use intrinsics.
#[cfg(target_arch = "x86_64")]
const VECS: usize = 3;

/// A process-wide on/off setting: set by a call, else read once from an environment
/// variable (`0` or `false` turns it off), else on.
struct Switch {
    state: AtomicU8,
    var: &'static str,
}

impl Switch {
    const UNSET: u8 = 0;
    const ON: u8 = 1;
    const OFF: u8 = 2;

    const fn new(var: &'static str) -> Self {
        Self {
            state: AtomicU8::new(Self::UNSET),
            var,
        }
    }

    fn set(&self, on: bool) {
        self.state
            .store(if on { Self::ON } else { Self::OFF }, Ordering::Relaxed);
    }

    fn get(&self) -> bool {
        match self.state.load(Ordering::Relaxed) {
            Self::ON => true,
            Self::OFF => false,
            _ => {
                let off = std::env::var(self.var)
                    .is_ok_and(|v| v == "0" || v.eq_ignore_ascii_case("false"));
                // A concurrent `set` wins over the environment.
                let _ = self.state.compare_exchange(
                    Self::UNSET,
                    if off { Self::OFF } else { Self::ON },
                    Ordering::Relaxed,
                    Ordering::Relaxed,
                );
                !off
            }
        }
    }
}

/// Whether [`applies`] may choose this kernel.
static ALLOWED: Switch = Switch::new("MAGLOC_TILE_KERNEL");
/// Whether the kernel may use its AVX-512 tiles where the CPU has them.
static WIDE: Switch = Switch::new("MAGLOC_TILE_AVX512");

/// Lets `GemmKernel::Simd` use this kernel where the CPU has AVX2 and FMA (`true`, the
/// default) or keeps it on the `gemm` crate (`false`), for the whole process; without a call,
/// the environment variable `MAGLOC_TILE_KERNEL=0` (or `false`, read once) keeps it off, so a
/// benchmark can compare the two.
pub fn set_tile_kernel(allowed: bool) {
    ALLOWED.set(allowed);
}

/// Lets the kernel use its AVX-512 tiles where the CPU has AVX-512F (`true`, the default) or
/// keeps it on its AVX2 tiles (`false`), for the whole process; without a call, the
/// environment variable `MAGLOC_TILE_AVX512=0` keeps the AVX2 tiles. The two give the same
/// bits; this is for measuring one against the other.
pub fn set_tile_avx512(allowed: bool) {
    WIDE.set(allowed);
}

/// Whether this kernel runs on this CPU: AVX2 and FMA, detected once and cached by std.
pub fn available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    false
}

/// Whether this CPU has the AVX-512 tiles' instructions (AVX-512F, with AVX2 and FMA).
pub fn avx512_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        available() && std::arch::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    false
}

/// Whether `GemmKernel::Simd` uses this kernel in this process (allowed and available).
pub fn active() -> bool {
    ALLOWED.get() && available()
}

/// The vector width the kernel runs at in this process: "avx512f" (AVX-512 available and
/// not switched off), else "avx2+fma"; `None` when the kernel is not [`active`].
pub fn isa() -> Option<&'static str> {
    match (active(), wide()) {
        (false, _) => None,
        (true, true) => Some("avx512f"),
        (true, false) => Some("avx2+fma"),
    }
}

/// Whether the products run on the AVX-512 tiles: the CPU has them and they are not switched
/// off.
fn wide() -> bool {
    avx512_available() && WIDE.get()
}

/// Whether [`gemm_acc`] takes this product: allowed, available, and rows of `dst` and `b`
/// contiguous (column stride 1).
pub(crate) fn applies(dst: &MatMut<'_>, b: &Mat<'_>) -> bool {
    dst.cs == 1 && b.cs == 1 && active()
}

/// `dst[m × n] += a[m × k] · b[k × n]` with this kernel, at the width [`isa`] names.
///
/// The caller (`gemm::gemm_acc`) has checked that every matrix lies inside its slice and
/// [`applies`] that the CPU has AVX2 and FMA and that `dst.cs == b.cs == 1`.
pub(crate) fn gemm_acc(size: Mnk, dst: MatMut<'_>, a: Mat<'_>, b: Mat<'_>) {
    debug_assert!(dst.cs == 1 && b.cs == 1 && available());
    #[cfg(target_arch = "x86_64")]
    {
        if wide() {
            product::<avx512::Avx512>(size, dst, a, b);
        } else {
            product::<Avx2>(size, dst, a, b);
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (size, dst, a, b);
}

/// `dst += a · b` on the tiles of `I`, whose instructions the CPU has (checked by the
/// caller).
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
fn product<I: Isa>(size: Mnk, dst: MatMut<'_>, a: Mat<'_>, b: Mat<'_>) {
    // SAFETY: the CPU has I's instructions (the caller); every element (i, j) of dst, (i, p)
    // of a and (p, j) of b for i < m, j < n, p < k lies inside its slice (`gemm_acc`'s extent
    // checks), and the kernel touches no other (the last vector of a row is masked to column
    // n − 1); dst is a unique borrow, so it overlaps neither operand.
    unsafe {
        run::<I>(
            size,
            (dst.data.as_mut_ptr(), dst.rs),
            (a.data.as_ptr(), a.rs, a.cs),
            (b.data.as_ptr(), b.rs),
        );
    }
}

/// One vector width's tiles, as the blocking of [`run`] uses them.
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
trait Isa {
    /// f32 lanes of a vector.
    const LANES: usize;
    /// Row groups are a multiple of this many rows, so that the tiles' row counts divide it.
    const GROUP_ROWS: usize;
    /// The mask of a row's last vector.
    type Mask: Copy;
    /// The mask of the first `lanes` lanes (1..=LANES) of a vector.
    ///
    /// # Safety
    /// The CPU has this width's instructions.
    unsafe fn mask(lanes: usize) -> Self::Mask;
    /// Rows of the next tile of a block of `vecs` vectors when `left` rows remain.
    fn block_rows(vecs: usize, left: usize) -> usize;
    /// Runs `t` as a tile of `rows` rows and `vecs` vectors per row, the last one masked
    /// when `masked`.
    ///
    /// # Safety
    /// The CPU has this width's instructions and `t` lies inside its matrices.
    unsafe fn tile(t: &Tile<Self::Mask>, rows: usize, vecs: usize, masked: bool);
}

/// Floats of `a` in one group of rows ([`run`]): about 16 KiB, half the L1 data cache of a
/// Zen 3.
#[cfg(target_arch = "x86_64")]
const GROUP_FLOATS: usize = 4096;

/// Tiles over `dst`: groups of rows whose part of `a` fits [`GROUP_FLOATS`] outside (so each
/// element of `a` comes from beyond L2 at most once per call: MagNetXL's last layer has 768
/// KiB of weights), blocks of up to 3 vectors of columns inside it (a block of `b`, k × 3
/// vectors, stays in L1 while the group's row blocks use it), row tiles innermost.
///
/// # Safety
/// The CPU has I's instructions; the matrices hold every element the product reads or
/// writes.
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
unsafe fn run<I: Isa>(
    Mnk { m, n, k }: Mnk,
    (c, ldc): (*mut f32, usize),
    (a, ars, acs): (*const f32, usize, usize),
    (b, ldb): (*const f32, usize),
) {
    let chunks = k.div_ceil(K_BLOCK);
    let kc = k.div_ceil(chunks.max(1)).max(1);
    for k0 in (0..k).step_by(kc) {
        // SAFETY: steps k0..k0 + kc ≤ k of a (columns) and b (rows), as the caller requires.
        unsafe {
            run_block::<I>(
                Mnk {
                    m,
                    n,
                    k: kc.min(k - k0),
                },
                (c, ldc),
                (a.add(k0 * acs), ars, acs),
                (b.add(k0 * ldb), ldb),
            );
        }
    }
}

/// Steps of the inner dimension per pass over `dst` in [`run`]: a block of `b`, `K_BLOCK`
/// rows × 3 vectors (2-3 cache lines a row at 8 lanes), stays in L1 while the row tiles of a
/// group use it. Each output still adds its products in order, `p = 0, 1, …`: a pass stores
/// the tile of `dst` that the next one loads.
#[cfg(target_arch = "x86_64")]
const K_BLOCK: usize = 64;

/// [`run`] for one block of the inner dimension.
///
/// # Safety
/// As [`run`].
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
unsafe fn run_block<I: Isa>(
    Mnk { m, n, k }: Mnk,
    (c, ldc): (*mut f32, usize),
    (a, ars, acs): (*const f32, usize, usize),
    (b, ldb): (*const f32, usize),
) {
    let group = (GROUP_FLOATS / k.max(1) / I::GROUP_ROWS).max(1) * I::GROUP_ROWS;
    for i0 in (0..m).step_by(group) {
        let i1 = (i0 + group).min(m);
        let mut j = 0;
        while j < n {
            let vecs = block_vectors((n - j).div_ceil(I::LANES));
            let cols = (n - j).min(vecs * I::LANES);
            let last = cols - (vecs - 1) * I::LANES;
            // SAFETY: the CPU has I's instructions (the caller).
            let mask = unsafe { I::mask(last) };
            let masked = last < I::LANES;
            let mut i = i0;
            while i < i1 {
                let rows = I::block_rows(vecs, i1 - i);
                // SAFETY (of every call below): rows i..i + rows ≤ m, columns j..j + cols ≤ n,
                // inside the matrices as the caller requires; the last vector is masked to
                // `last` lanes when it is short.
                let t = Tile {
                    k,
                    a: unsafe { a.add(i * ars) },
                    ars,
                    acs,
                    b: unsafe { b.add(j) },
                    ldb,
                    c: unsafe { c.add(i * ldc + j) },
                    ldc,
                    mask,
                };
                unsafe { I::tile(&t, rows, vecs, masked) };
                i += rows;
            }
            j += cols;
        }
    }
}

/// Vectors in the next column block when `left` vectors of the row remain: 3, except that 4
/// go as 2 + 2 and 2 or 1 as they are. A block of one vector needs a broadcast per FMA, one of
/// two a broadcast per two FMAs in a 6-row tile ([`Isa::block_rows`]), so 4 vectors go as
/// 2 + 2 rather than 3 + 1.
#[cfg(target_arch = "x86_64")]
fn block_vectors(left: usize) -> usize {
    match left {
        4 => 2,
        l => l.min(VECS),
    }
}

/// One tile's operands: `R` rows of `a` from `a` (strides `ars`, `acs`), `b`'s block from
/// `b` (row stride `ldb`), the destination block from `c` (row stride `ldc`), and the mask of
/// the last vector of a row.
#[cfg(target_arch = "x86_64")]
struct Tile<M> {
    k: usize,
    a: *const f32,
    ars: usize,
    acs: usize,
    b: *const f32,
    ldb: usize,
    c: *mut f32,
    ldc: usize,
    mask: M,
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;
    use crate::testutil::uniform;

    /// `dst[m × n] += a · b` with the strides given, against the definition computed with
    /// `f32::mul_add` in the kernel's order (dst, then p = 0, 1, …): equal bits, and every
    /// element of `dst` outside the m × n block (the padding of each row) untouched.
    fn check(m: usize, n: usize, k: usize, a_transposed: bool) {
        let (ldc, ldb) = (n + 5, n + 3);
        let (ars, acs) = if a_transposed { (1, m + 2) } else { (k + 1, 1) };
        let a = uniform(m * ars + k * acs + 1, 1);
        let b = uniform(k * ldb + 1, 2);
        let init = uniform(m * ldc, 3);
        let mut want = init.clone();
        for i in 0..m {
            for j in 0..n {
                let mut v = init[i * ldc + j];
                for p in 0..k {
                    v = a[i * ars + p * acs].mul_add(b[p * ldb + j], v);
                }
                want[i * ldc + j] = v;
            }
        }
        // Both widths where the CPU has them: the same bits as the definition, so as each other.
        type Product = fn(Mnk, MatMut<'_>, Mat<'_>, Mat<'_>);
        let mut widths: Vec<(&str, Product)> = vec![("avx2", product::<Avx2>)];
        if avx512_available() {
            widths.push(("avx512", product::<avx512::Avx512>));
        }
        for (name, product) in widths {
            let mut got = init.clone();
            product(
                Mnk::new(m, n, k),
                MatMut::new(&mut got, ldc, 1),
                Mat::new(&a, ars, acs),
                Mat::new(&b, ldb, 1),
            );
            assert!(
                got == want,
                "{name}: m {m} n {n} k {k} a_transposed {a_transposed}"
            );
        }
    }

    #[test]
    fn tiles_of_every_shape_equal_the_fused_definition_bit_for_bit() {
        if !available() {
            return;
        }
        // Rows: full tiles of 4 and 6 (8 and 12 at 16 lanes), the 4 + 4 and 4 + 3 rules, the
        // even splits, narrow remainders. Columns: blocks of 3, 2 and 1 vectors, 4 vectors as
        // 2 + 2, masked tails of 1-15 lanes.
        for m in [1, 2, 3, 4, 5, 6, 7, 8, 9, 12, 13, 25, 32] {
            for n in [1, 5, 8, 13, 16, 24, 31, 32, 33, 47, 56, 64, 65, 97, 200] {
                for k in [1, 2, 7, 33] {
                    check(m, n, k, false);
                }
            }
        }
        for (m, n, k) in [(32, 200, 64), (96, 168, 128), (36, 40, 256)] {
            check(m, n, k, false);
            check(m, n, k, true);
        }
    }

    #[test]
    fn row_groups_span_products_larger_than_a_group() {
        if !available() {
            return;
        }
        // m × k well past GROUP_FLOATS: several groups of rows, the last one partial.
        check(100, 30, 200, false);
        check(100, 30, 200, true);
    }

    #[test]
    fn column_blocks_and_row_tiles_follow_the_rules() {
        let blocks = |n: usize| {
            let mut v = Vec::new();
            let mut left = n;
            while left > 0 {
                let b = block_vectors(left);
                v.push(b);
                left -= b;
            }
            v
        };
        assert_eq!(blocks(4), vec![2, 2]);
        assert_eq!(blocks(7), vec![3, 2, 2]);
        assert_eq!(blocks(25), vec![3, 3, 3, 3, 3, 3, 3, 2, 2]);
        assert_eq!(blocks(1), vec![1]);
        assert_eq!(Avx2::block_rows(3, 32), 4);
        assert_eq!(Avx2::block_rows(2, 32), 6);
        assert_eq!(Avx2::block_rows(2, 8), 4);
        assert_eq!(Avx2::block_rows(1, 7), 4);
        assert_eq!(Avx2::block_rows(2, 5), 5);
        let rows = |vecs: usize, m: usize| {
            let mut v = Vec::new();
            let mut left = m;
            while left > 0 {
                let r = avx512::Avx512::block_rows(vecs, left);
                v.push(r);
                left -= r;
            }
            v
        };
        assert_eq!(rows(3, 32), vec![8, 8, 8, 8]);
        assert_eq!(rows(3, 10), vec![5, 5]);
        assert_eq!(rows(2, 32), vec![11, 11, 10]);
        assert_eq!(rows(1, 12), vec![12]);
        assert_eq!(rows(2, 3), vec![3]);
    }
}
