//! A training with the dilated kernel gives the same bits on 1 and 2 threads.
#![allow(clippy::unwrap_used)] // fixtures built here may panic; the code under test may not
mod common;

use magnet_model::Numerics;

/// The weights after the common fixture's three Adam steps on `threads` threads.
fn trained(threads: usize) -> Vec<u8> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| common::three_adam_steps(Numerics::Fast))
}

#[test]
fn training_with_the_dilated_kernel_is_bitwise_the_same_on_one_and_two_threads() {
    let one = trained(1);
    assert!(one == trained(2), "weights differ between 1 and 2 threads");
    assert!(one == trained(1), "weights differ between two runs");
}
