//! The tiles at AVX2's width: 8 lanes a vector, 16 registers. The full tile (4 rows × 3
//! vectors) is written in assembly, because LLVM spills one of its 12 accumulators when it is
//! written with intrinsics (see [`VECS`]); the edge tiles (fewer rows, narrower blocks, a
//! masked last vector) use intrinsics.

use std::arch::x86_64::*;

use super::{Isa, Tile, VECS};

/// Lanes of an AVX2 f32 vector.
const LANES: usize = 8;
/// Rows of a full tile.
const ROWS: usize = 4;

/// The 8-lane tiles.
pub(super) struct Avx2;

#[allow(unsafe_code)]
impl Isa for Avx2 {
    const LANES: usize = LANES;
    // Tiles of 4 and of 6 rows.
    const GROUP_ROWS: usize = 12;
    type Mask = __m256i;

    unsafe fn mask(lanes: usize) -> __m256i {
        // SAFETY: the CPU has AVX2 (the caller).
        unsafe { mask_of(lanes) }
    }

    /// 4 for blocks of 3 vectors; 6 for narrower ones (12 accumulators at 2 vectors), except
    /// that 8 rows go as 4 + 4 and 7 as 4 + 3 (so no tile of 1 or 2 rows is left when a 4
    /// would do).
    fn block_rows(vecs: usize, left: usize) -> usize {
        match (vecs, left) {
            (VECS, l) => l.min(ROWS),
            (_, 7 | 8) => 4,
            (_, l) => l.min(6),
        }
    }

    unsafe fn tile(t: &Tile<__m256i>, rows: usize, vecs: usize, masked: bool) {
        // SAFETY: as the caller guarantees.
        unsafe {
            match rows {
                4 if vecs == VECS && !masked => t.full(),
                6 => t.rows::<6>(vecs, masked),
                5 => t.rows::<5>(vecs, masked),
                4 => t.rows::<4>(vecs, masked),
                3 => t.rows::<3>(vecs, masked),
                2 => t.rows::<2>(vecs, masked),
                _ => t.rows::<1>(vecs, masked),
            }
        }
    }
}

/// The mask of the first `lanes` lanes (1..=8) of a vector.
#[target_feature(enable = "avx2")]
fn mask_of(lanes: usize) -> __m256i {
    let idx = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    _mm256_cmpgt_epi32(_mm256_set1_epi32(lanes as i32), idx)
}

#[allow(unsafe_code)]
impl Tile<__m256i> {
    /// A tile of `R` rows and `vecs` vectors per row.
    #[target_feature(enable = "avx2,fma")]
    unsafe fn rows<const R: usize>(&self, vecs: usize, masked: bool) {
        unsafe {
            match (vecs, masked) {
                (3, false) => self.run::<R, 3, false>(),
                (3, true) => self.run::<R, 3, true>(),
                (2, false) => self.run::<R, 2, false>(),
                (2, true) => self.run::<R, 2, true>(),
                (_, false) => self.run::<R, 1, false>(),
                (_, true) => self.run::<R, 1, true>(),
            }
        }
    }

    /// The full tile, 4 rows × 24 columns, in assembly (see [`VECS`]): the same operations
    /// in the same order as `run::<4, 3, false>` (the tile of `c` loaded, one FMA per vector
    /// and `p`, `p` in order, the tile stored), with the accumulators pinned to ymm0-11, the
    /// row of `b` to ymm12-14 and the broadcast to ymm15.
    #[target_feature(enable = "avx2,fma")]
    unsafe fn full(&self) {
        const F: usize = std::mem::size_of::<f32>();
        let a = self.a;
        let (a1, a2, a3) = (
            a.wrapping_add(self.ars),
            a.wrapping_add(2 * self.ars),
            a.wrapping_add(3 * self.ars),
        );
        let c3 = self.c.wrapping_add(3 * self.ldc);
        unsafe {
            std::arch::asm!(
                "vmovups ymm0, [{c}]",
                "vmovups ymm1, [{c} + 32]",
                "vmovups ymm2, [{c} + 64]",
                "vmovups ymm3, [{c} + {ldc}]",
                "vmovups ymm4, [{c} + {ldc} + 32]",
                "vmovups ymm5, [{c} + {ldc} + 64]",
                "vmovups ymm6, [{c} + {ldc} * 2]",
                "vmovups ymm7, [{c} + {ldc} * 2 + 32]",
                "vmovups ymm8, [{c} + {ldc} * 2 + 64]",
                "vmovups ymm9, [{c3}]",
                "vmovups ymm10, [{c3} + 32]",
                "vmovups ymm11, [{c3} + 64]",
                "test {k}, {k}",
                "jz 3f",
                "2:",
                "vmovups ymm12, [{b}]",
                "vmovups ymm13, [{b} + 32]",
                "vmovups ymm14, [{b} + 64]",
                "vbroadcastss ymm15, [{a0} + {off}]",
                "vfmadd231ps ymm0, ymm15, ymm12",
                "vfmadd231ps ymm1, ymm15, ymm13",
                "vfmadd231ps ymm2, ymm15, ymm14",
                "vbroadcastss ymm15, [{a1} + {off}]",
                "vfmadd231ps ymm3, ymm15, ymm12",
                "vfmadd231ps ymm4, ymm15, ymm13",
                "vfmadd231ps ymm5, ymm15, ymm14",
                "vbroadcastss ymm15, [{a2} + {off}]",
                "vfmadd231ps ymm6, ymm15, ymm12",
                "vfmadd231ps ymm7, ymm15, ymm13",
                "vfmadd231ps ymm8, ymm15, ymm14",
                "vbroadcastss ymm15, [{a3} + {off}]",
                "vfmadd231ps ymm9, ymm15, ymm12",
                "vfmadd231ps ymm10, ymm15, ymm13",
                "vfmadd231ps ymm11, ymm15, ymm14",
                "add {off}, {acs}",
                "add {b}, {ldb}",
                "dec {k}",
                "jnz 2b",
                "3:",
                "vmovups [{c}], ymm0",
                "vmovups [{c} + 32], ymm1",
                "vmovups [{c} + 64], ymm2",
                "vmovups [{c} + {ldc}], ymm3",
                "vmovups [{c} + {ldc} + 32], ymm4",
                "vmovups [{c} + {ldc} + 64], ymm5",
                "vmovups [{c} + {ldc} * 2], ymm6",
                "vmovups [{c} + {ldc} * 2 + 32], ymm7",
                "vmovups [{c} + {ldc} * 2 + 64], ymm8",
                "vmovups [{c3}], ymm9",
                "vmovups [{c3} + 32], ymm10",
                "vmovups [{c3} + 64], ymm11",
                c = in(reg) self.c,
                c3 = in(reg) c3,
                ldc = in(reg) self.ldc * F,
                a0 = in(reg) a,
                a1 = in(reg) a1,
                a2 = in(reg) a2,
                a3 = in(reg) a3,
                acs = in(reg) self.acs * F,
                ldb = in(reg) self.ldb * F,
                k = inout(reg) self.k => _,
                off = inout(reg) 0usize => _,
                b = inout(reg) self.b => _,
                out("ymm0") _, out("ymm1") _, out("ymm2") _, out("ymm3") _,
                out("ymm4") _, out("ymm5") _, out("ymm6") _, out("ymm7") _,
                out("ymm8") _, out("ymm9") _, out("ymm10") _, out("ymm11") _,
                out("ymm12") _, out("ymm13") _, out("ymm14") _, out("ymm15") _,
                options(nostack),
            );
        }
    }

    /// Loads vector `v` of a row at `p` (masked when it is the row's short last one).
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    unsafe fn load<const V: usize, const MASKED: bool>(&self, p: *const f32, v: usize) -> __m256 {
        unsafe {
            if MASKED && v == V - 1 {
                _mm256_maskload_ps(p.add(v * LANES), self.mask)
            } else {
                _mm256_loadu_ps(p.add(v * LANES))
            }
        }
    }

    /// `c[R × cols] += a[R × k] · b[k × cols]`, the accumulators in registers: the tile of
    /// `c` is loaded, every `p` adds `a[r][p] · b[p][..]` with one FMA per vector, and the
    /// tile is stored back.
    #[target_feature(enable = "avx2,fma")]
    unsafe fn run<const R: usize, const V: usize, const MASKED: bool>(&self) {
        unsafe {
            let mut acc = [[_mm256_setzero_ps(); V]; R];
            for (r, row) in acc.iter_mut().enumerate() {
                let cr = self.c.add(r * self.ldc);
                for (v, x) in row.iter_mut().enumerate() {
                    *x = self.load::<V, MASKED>(cr, v);
                }
            }
            // One pointer per row of `a` and one offset for all: the row addresses do not
            // depend on each other (stepping one pointer from row to row puts R dependent
            // additions on every iteration, a longer chain than its FMAs).
            let rows: [*const f32; R] = std::array::from_fn(|r| self.a.wrapping_add(r * self.ars));
            let mut off = 0;
            let mut bp = self.b;
            for _ in 0..self.k {
                let mut bv = [_mm256_setzero_ps(); V];
                for (v, x) in bv.iter_mut().enumerate() {
                    *x = self.load::<V, MASKED>(bp, v);
                }
                for (row, &ar) in acc.iter_mut().zip(&rows) {
                    let ar = _mm256_broadcast_ss(&*ar.add(off));
                    for (x, &bx) in row.iter_mut().zip(&bv) {
                        *x = _mm256_fmadd_ps(ar, bx, *x);
                    }
                }
                off += self.acs;
                bp = bp.wrapping_add(self.ldb);
            }
            for (r, row) in acc.iter().enumerate() {
                let cr = self.c.add(r * self.ldc);
                for (v, &x) in row.iter().enumerate() {
                    if MASKED && v == V - 1 {
                        _mm256_maskstore_ps(cr.add(v * LANES), self.mask, x);
                    } else {
                        _mm256_storeu_ps(cr.add(v * LANES), x);
                    }
                }
            }
        }
    }
}
