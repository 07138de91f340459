//! 8 × 8 block transposes for the backward's layout changes: the transposed copy of a
//! matrix ([`transpose`]: the input `[cin][W]` into `[W][cin + 4]` for the weight gradient,
//! and the tap-major weight per tap) and the sums of a matrix's rows ([`add_row_sums`]: the
//! bias gradient), both with AVX where the CPU has it (detected at run time) and a portable
//! loop elsewhere that gives the same bits.
//!
//! Written by hand because the scalar loops are the slow part of the backward outside its
//! products (results.md §4c): the transposed copy scatters one store per element across as
//! many cache lines as the matrix has columns, and a row's sum, kept in input order so that
//! it depends only on its operands, is one chain of dependent additions. An 8 × 8 block
//! moves through registers in 24 shuffles; for the sums, eight rows are transposed into
//! eight vectors and added lane-wise, so every lane still adds its own row's elements in
//! order (the same bits as the scalar chain, eight chains at a time).

#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::*;

/// Block size (rows and columns) of the vector path.
const B: usize = 8;

/// `xt[t · stride + r] = x[r · cols + t]`: `x` `[rows][cols]` row-major into `xt`, `cols`
/// rows of `stride ≥ rows` floats (the padding is never written).
///
/// # Panics
/// If `x` holds fewer than `rows · cols` floats, `stride < rows`, or `xt` is too short.
pub(crate) fn transpose(x: &[f32], rows: usize, cols: usize, stride: usize, xt: &mut [f32]) {
    check(x, rows, cols, stride, xt);
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") {
        // SAFETY: the CPU has AVX (just detected), and `check` holds (see `transpose_avx`).
        #[allow(unsafe_code)]
        unsafe {
            transpose_avx(x, rows, cols, stride, xt)
        };
        return;
    }
    transpose_portable(x, rows, cols, stride, xt, 0, 0);
}

fn check(x: &[f32], rows: usize, cols: usize, stride: usize, xt: &[f32]) {
    assert!(
        x.len() >= rows * cols,
        "transpose: x holds {} floats",
        x.len()
    );
    assert!(stride >= rows, "transpose: stride {stride} < rows {rows}");
    assert!(
        cols == 0 || xt.len() >= (cols - 1) * stride + rows,
        "transpose: xt holds {} floats",
        xt.len()
    );
}

/// The scalar copy of every element with row `≥ r0` or column `≥ c0` (all of them when both
/// are 0): what the blocks of [`transpose_avx`] leave.
fn transpose_portable(
    x: &[f32],
    rows: usize,
    cols: usize,
    stride: usize,
    xt: &mut [f32],
    r0: usize,
    c0: usize,
) {
    for (r, row) in x.chunks_exact(cols).take(rows).enumerate() {
        let from = if r < r0 { c0 } else { 0 };
        for (t, &v) in row.iter().enumerate().skip(from) {
            xt[t * stride + r] = v;
        }
    }
}

/// `acc[r] += Σ_t x[r · cols + t]` for each of the `acc.len()` rows, every row summed in
/// order from `t = 0` (the bits of `row.iter().sum::<f32>()`).
///
/// # Panics
/// If `x` holds fewer than `acc.len() · cols` floats.
pub(crate) fn add_row_sums(x: &[f32], cols: usize, acc: &mut [f32]) {
    assert!(
        x.len() >= acc.len() * cols,
        "add_row_sums: x holds {} floats",
        x.len()
    );
    let mut done = 0;
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") {
        // SAFETY: the CPU has AVX (just detected), and x holds the rows (checked above).
        #[allow(unsafe_code)]
        unsafe {
            done = add_row_sums_avx(x, cols, acc);
        }
    }
    for (a, row) in acc.iter_mut().zip(x.chunks_exact(cols.max(1))).skip(done) {
        *a += row[..cols].iter().sum::<f32>();
    }
}

/// Rows `8 i .. 8 i + 8` of `x` (row stride `ld`) at columns `c .. c + 8`, transposed: vector
/// `j` holds column `c + j`, lane `r` row `8 i + r`.
///
/// # Safety
/// The CPU has AVX; the 8 × 8 block lies inside `x`'s allocation.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
#[allow(unsafe_code)]
unsafe fn block(x: *const f32, ld: usize) -> [__m256; B] {
    // SAFETY: the caller's block lies inside x.
    let r: [__m256; B] = std::array::from_fn(|i| unsafe { _mm256_loadu_ps(x.add(i * ld)) });
    // Pairs of rows interleaved: (r0 r1) lanes 0,1 | 4,5 and 2,3 | 6,7 of each 128-bit half.
    let lo: [__m256; 4] = std::array::from_fn(|i| _mm256_unpacklo_ps(r[2 * i], r[2 * i + 1]));
    let hi: [__m256; 4] = std::array::from_fn(|i| _mm256_unpackhi_ps(r[2 * i], r[2 * i + 1]));
    // Quads of rows: column 0 (| 4), 1 (| 5) from lo; 2 (| 6), 3 (| 7) from hi.
    let q = [
        _mm256_shuffle_ps::<0x44>(lo[0], lo[1]),
        _mm256_shuffle_ps::<0xEE>(lo[0], lo[1]),
        _mm256_shuffle_ps::<0x44>(hi[0], hi[1]),
        _mm256_shuffle_ps::<0xEE>(hi[0], hi[1]),
        _mm256_shuffle_ps::<0x44>(lo[2], lo[3]),
        _mm256_shuffle_ps::<0xEE>(lo[2], lo[3]),
        _mm256_shuffle_ps::<0x44>(hi[2], hi[3]),
        _mm256_shuffle_ps::<0xEE>(hi[2], hi[3]),
    ];
    // Rows 0-3 of a column from q[j], rows 4-7 from q[j + 4]; columns 4-7 in the high halves.
    [
        _mm256_permute2f128_ps::<0x20>(q[0], q[4]),
        _mm256_permute2f128_ps::<0x20>(q[1], q[5]),
        _mm256_permute2f128_ps::<0x20>(q[2], q[6]),
        _mm256_permute2f128_ps::<0x20>(q[3], q[7]),
        _mm256_permute2f128_ps::<0x31>(q[0], q[4]),
        _mm256_permute2f128_ps::<0x31>(q[1], q[5]),
        _mm256_permute2f128_ps::<0x31>(q[2], q[6]),
        _mm256_permute2f128_ps::<0x31>(q[3], q[7]),
    ]
}

/// [`transpose`] in 8 × 8 blocks, the ragged last rows and columns by the scalar copy.
///
/// # Safety
/// The CPU has AVX; the extents of [`check`] hold.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
#[allow(unsafe_code)]
unsafe fn transpose_avx(x: &[f32], rows: usize, cols: usize, stride: usize, xt: &mut [f32]) {
    let (r_full, c_full) = (rows / B * B, cols / B * B);
    for r in (0..r_full).step_by(B) {
        for c in (0..c_full).step_by(B) {
            // SAFETY: rows r..r + 8 ≤ rows and columns c..c + 8 ≤ cols of x; the stores go to
            // rows c..c + 8 < cols of xt at columns r..r + 8 ≤ rows ≤ stride (`check`).
            unsafe {
                let v = block(x.as_ptr().add(r * cols + c), cols);
                for (j, &vj) in v.iter().enumerate() {
                    _mm256_storeu_ps(xt.as_mut_ptr().add((c + j) * stride + r), vj);
                }
            }
        }
    }
    transpose_portable(x, rows, cols, stride, xt, r_full, c_full);
}

/// [`add_row_sums`] for the first rows in whole blocks of 8; returns how many rows it summed
/// (the rest are left to the scalar loop).
///
/// # Safety
/// The CPU has AVX; `x` holds `acc.len() · cols` floats.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
#[allow(unsafe_code)]
unsafe fn add_row_sums_avx(x: &[f32], cols: usize, acc: &mut [f32]) -> usize {
    let rows = acc.len() / B * B;
    let c_full = cols / B * B;
    for r in (0..rows).step_by(B) {
        // Lane i sums row r + i in order, from −0.0 as `Iterator::sum` does.
        let mut s = _mm256_set1_ps(-0.0);
        for c in (0..c_full).step_by(B) {
            // SAFETY: rows r..r + 8 and columns c..c + 8 lie inside x.
            let v = unsafe { block(x.as_ptr().add(r * cols + c), cols) };
            for vj in v {
                s = _mm256_add_ps(s, vj);
            }
        }
        let mut lanes = [0.0f32; B];
        // SAFETY: `lanes` holds 8 floats.
        unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), s) };
        for (i, (a, mut v)) in acc[r..r + B].iter_mut().zip(lanes).enumerate() {
            for &e in &x[(r + i) * cols + c_full..(r + i + 1) * cols] {
                v += e;
            }
            *a += v;
        }
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::uniform;

    #[test]
    fn both_paths_transpose_every_shape_and_leave_the_padding() {
        for (rows, cols) in [
            (1, 1),
            (2, 200),
            (8, 8),
            (9, 17),
            (32, 200),
            (64, 37),
            (13, 8),
        ] {
            let x = uniform(rows * cols, 1);
            let stride = rows + 4;
            let mut want = vec![f32::NAN; cols * stride];
            transpose_portable(&x, rows, cols, stride, &mut want, 0, 0);
            for t in 0..cols {
                for r in 0..rows {
                    assert_eq!(want[t * stride + r], x[r * cols + t]);
                }
                assert!(
                    want[t * stride + rows..(t + 1) * stride]
                        .iter()
                        .all(|v| v.is_nan())
                );
            }
            let mut got = vec![f32::NAN; cols * stride];
            transpose(&x, rows, cols, stride, &mut got);
            let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&got), bits(&want), "rows {rows} cols {cols}");
        }
    }

    #[test]
    fn row_sums_add_each_row_in_order_bit_for_bit() {
        for (rows, cols) in [(1, 5), (8, 200), (13, 200), (16, 21), (32, 7), (9, 0)] {
            let x = uniform(rows * cols, 2);
            let init = uniform(rows, 3);
            let mut want = init.clone();
            for (a, row) in want.iter_mut().zip(x.chunks_exact(cols.max(1))) {
                *a += row[..cols].iter().sum::<f32>();
            }
            let mut got = init.clone();
            add_row_sums(&x, cols, &mut got);
            assert_eq!(got, want, "rows {rows} cols {cols}");
        }
    }

    #[test]
    fn a_row_of_negative_zeros_sums_as_the_scalar_chain_does() {
        let x = vec![-0.0f32; 8 * 16];
        let mut got = vec![-0.0f32; 8];
        add_row_sums(&x, 16, &mut got);
        let want: Vec<u32> = (0..8)
            .map(|_| (-0.0f32 + x[..16].iter().sum::<f32>()).to_bits())
            .collect();
        assert_eq!(got.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), want);
    }
}
