//! The reproducible numerics mode, forced: its trained weights do not move when the vector
//! width of its kernels changes (the portable kernel's AVX2 build against its baseline SSE2
//! build) nor when the `gemm` crate's kernels are swapped out, while the default mode's do
//! follow the summation order of its kernel (the cause of the cross-machine difference,
//! docs/results.md §4a).
//!
//! The switches are process-wide, so the cases run in one test of their own binary.
#![allow(clippy::unwrap_used)] // fixtures built here may panic; the code under test may not
mod common;

use common::three_adam_steps as trained;
use magnet_model::Numerics;
use magnet_model::dilated::gemm::{GemmKernel, set_gemm_kernel, set_portable_avx2};

#[test]
fn reproducible_weights_do_not_follow_the_kernels_vector_width_and_fast_ones_do() {
    let reference = trained(Numerics::Reproducible);
    assert_eq!(
        reference,
        trained(Numerics::Reproducible),
        "two runs differ"
    );

    set_portable_avx2(false); // 4-lane SSE2 vectors instead of 8-lane AVX2 ones
    assert!(
        reference == trained(Numerics::Reproducible),
        "reproducible weights changed with the portable kernel's vector width"
    );
    set_portable_avx2(true);

    set_gemm_kernel(GemmKernel::Portable); // the gemm crate's micro-kernels out of the picture
    assert!(
        reference == trained(Numerics::Reproducible),
        "reproducible weights depend on the gemm crate's kernels"
    );
    let fast_portable = trained(Numerics::Fast);
    set_gemm_kernel(GemmKernel::Simd);
    let fast_simd = trained(Numerics::Fast);
    assert!(
        fast_simd != fast_portable,
        "the fast mode's weights should follow its convolution kernel's summation order"
    );
    assert!(
        fast_simd != reference,
        "the two modes sum in different orders"
    );
}
