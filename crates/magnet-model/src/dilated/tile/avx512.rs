//! The tiles at AVX-512's width: 16 lanes a vector, 32 registers, so a tile of 8 rows × 3
//! vectors (24 accumulators, three vectors of `b`'s row and a broadcast: 28 registers) or 12
//! rows × 2 vectors compiles from intrinsics without a spill, and the last vector of a row is
//! masked by a `__mmask16`. The operations per output are those of the AVX2 tiles (the tile
//! of `dst` loaded, one FMA per product in input order, stored), so the bits are the same.

use std::arch::x86_64::*;

use super::{Isa, Tile, VECS};

/// Lanes of an AVX-512 f32 vector.
const LANES: usize = 16;

/// The 16-lane tiles.
pub(super) struct Avx512;

#[allow(unsafe_code)]
impl Isa for Avx512 {
    const LANES: usize = LANES;
    // Tiles of 8 and of 12 rows.
    const GROUP_ROWS: usize = 24;
    type Mask = __mmask16;

    unsafe fn mask(lanes: usize) -> __mmask16 {
        debug_assert!((1..=LANES).contains(&lanes));
        ((1u32 << lanes) - 1) as __mmask16
    }

    /// At most 8 rows for blocks of 3 vectors, 12 for narrower ones, and the rows that remain
    /// beyond one tile split evenly (32 rows of 2 vectors go as 11 + 11 + 10, not 12 + 12 + 8,
    /// so no thin tile is left at the end).
    fn block_rows(vecs: usize, left: usize) -> usize {
        let most = if vecs == VECS { 8 } else { 12 };
        left.div_ceil(left.div_ceil(most).max(1))
    }

    unsafe fn tile(t: &Tile<__mmask16>, rows: usize, vecs: usize, masked: bool) {
        // SAFETY: as the caller guarantees.
        unsafe {
            match vecs {
                3 => t.rows3(rows, masked),
                2 => t.rows12::<2>(rows, masked),
                _ => t.rows12::<1>(rows, masked),
            }
        }
    }
}

#[allow(unsafe_code)]
impl Tile<__mmask16> {
    /// A tile of `rows` (1..=8) rows and 3 vectors.
    #[target_feature(enable = "avx512f")]
    unsafe fn rows3(&self, rows: usize, masked: bool) {
        unsafe {
            match (rows, masked) {
                (8, false) => self.run::<8, 3, false>(),
                (8, true) => self.run::<8, 3, true>(),
                (7, false) => self.run::<7, 3, false>(),
                (7, true) => self.run::<7, 3, true>(),
                (6, false) => self.run::<6, 3, false>(),
                (6, true) => self.run::<6, 3, true>(),
                (5, false) => self.run::<5, 3, false>(),
                (5, true) => self.run::<5, 3, true>(),
                (4, false) => self.run::<4, 3, false>(),
                (4, true) => self.run::<4, 3, true>(),
                (3, false) => self.run::<3, 3, false>(),
                (3, true) => self.run::<3, 3, true>(),
                (2, false) => self.run::<2, 3, false>(),
                (2, true) => self.run::<2, 3, true>(),
                (_, false) => self.run::<1, 3, false>(),
                (_, true) => self.run::<1, 3, true>(),
            }
        }
    }

    /// A tile of `rows` (1..=12) rows and `V` (1 or 2) vectors.
    #[target_feature(enable = "avx512f")]
    unsafe fn rows12<const V: usize>(&self, rows: usize, masked: bool) {
        unsafe {
            if masked {
                self.rows12_of::<V, true>(rows)
            } else {
                self.rows12_of::<V, false>(rows)
            }
        }
    }

    /// [`Self::rows12`] with the mask fixed.
    #[target_feature(enable = "avx512f")]
    unsafe fn rows12_of<const V: usize, const MASKED: bool>(&self, rows: usize) {
        unsafe {
            match rows {
                12 => self.run::<12, V, MASKED>(),
                11 => self.run::<11, V, MASKED>(),
                10 => self.run::<10, V, MASKED>(),
                9 => self.run::<9, V, MASKED>(),
                8 => self.run::<8, V, MASKED>(),
                7 => self.run::<7, V, MASKED>(),
                6 => self.run::<6, V, MASKED>(),
                5 => self.run::<5, V, MASKED>(),
                4 => self.run::<4, V, MASKED>(),
                3 => self.run::<3, V, MASKED>(),
                2 => self.run::<2, V, MASKED>(),
                _ => self.run::<1, V, MASKED>(),
            }
        }
    }

    /// Loads vector `v` of a row at `p` (masked when it is the row's short last one; the
    /// masked-off lanes are neither read nor faulted on).
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn load<const V: usize, const MASKED: bool>(&self, p: *const f32, v: usize) -> __m512 {
        unsafe {
            if MASKED && v == V - 1 {
                _mm512_maskz_loadu_ps(self.mask, p.add(v * LANES))
            } else {
                _mm512_loadu_ps(p.add(v * LANES))
            }
        }
    }

    /// `c[R × cols] += a[R × k] · b[k × cols]`, the accumulators in registers, as the AVX2
    /// tile's `run`.
    #[target_feature(enable = "avx512f")]
    unsafe fn run<const R: usize, const V: usize, const MASKED: bool>(&self) {
        unsafe {
            let mut acc = [[_mm512_setzero_ps(); V]; R];
            for (r, row) in acc.iter_mut().enumerate() {
                let cr = self.c.add(r * self.ldc);
                for (v, x) in row.iter_mut().enumerate() {
                    *x = self.load::<V, MASKED>(cr, v);
                }
            }
            // One pointer per row of `a` and one offset for all (see the AVX2 tile).
            let rows: [*const f32; R] = std::array::from_fn(|r| self.a.wrapping_add(r * self.ars));
            let mut off = 0;
            let mut bp = self.b;
            for _ in 0..self.k {
                let mut bv = [_mm512_setzero_ps(); V];
                for (v, x) in bv.iter_mut().enumerate() {
                    *x = self.load::<V, MASKED>(bp, v);
                }
                for (row, &ar) in acc.iter_mut().zip(&rows) {
                    let ar = _mm512_set1_ps(*ar.add(off));
                    for (x, &bx) in row.iter_mut().zip(&bv) {
                        *x = _mm512_fmadd_ps(ar, bx, *x);
                    }
                }
                off += self.acs;
                bp = bp.wrapping_add(self.ldb);
            }
            for (r, row) in acc.iter().enumerate() {
                let cr = self.c.add(r * self.ldc);
                for (v, &x) in row.iter().enumerate() {
                    if MASKED && v == V - 1 {
                        _mm512_mask_storeu_ps(cr.add(v * LANES), self.mask, x);
                    } else {
                        _mm512_storeu_ps(cr.add(v * LANES), x);
                    }
                }
            }
        }
    }
}
