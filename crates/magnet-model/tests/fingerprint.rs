//! The reproducible numerics mode across machines: three Adam steps of MagNetS in
//! `Numerics::Reproducible` write a weights file whose SHA-256 is recorded here, and every
//! x86-64 CPU must write the same bytes, whatever vector width its kernels choose at run
//! time. On each machine CI runs on, this checks the mode's promise against the bytes another
//! machine wrote; the fast mode's fingerprint is printed beside it (it may differ between
//! CPUs: its sums follow the instruction set chosen at run time, docs/results.md §4a).
//!
//! The recorded value was written on an AMD EPYC with AVX-512 (Zen 5) and checked on the
//! same binary under `qemu-x86_64 -cpu max` (AVX2 and FMA, no AVX-512) and `-cpu Nehalem`
//! (SSE4.2, no AVX) on 2026-12-25, docs/results.md §4c. To repeat the emulated runs:
//!
//! ```sh
//! cargo test --release -p magnet-model --test fingerprint --no-run   # prints the binary
//! qemu-x86_64 -cpu max target/release/deps/fingerprint-HASH --nocapture
//! ```
#![allow(clippy::unwrap_used)] // fixtures built here may panic; the code under test may not
mod common;

use common::three_adam_steps as trained;
use magnet_model::Numerics;
use magnet_model::artifact::sha256_hex;

/// SHA-256 of [`trained`]`(Numerics::Reproducible)`'s weights file, on every x86-64 CPU.
const REPRODUCIBLE: &str = "bca74c99aee788b496d051865c26cc85473b5f78d776e27eaf3907742fbe88ee";

/// The instruction sets that choose the kernels at run time, as this CPU reports them.
fn cpu() -> String {
    #[cfg(target_arch = "x86_64")]
    {
        let has = [
            ("avx512f", std::arch::is_x86_feature_detected!("avx512f")),
            ("avx2", std::arch::is_x86_feature_detected!("avx2")),
            ("fma", std::arch::is_x86_feature_detected!("fma")),
            ("sse4.2", std::arch::is_x86_feature_detected!("sse4.2")),
        ];
        let on: Vec<&str> = has.iter().filter(|(_, h)| *h).map(|(n, _)| *n).collect();
        on.join(" ")
    }
    #[cfg(not(target_arch = "x86_64"))]
    String::from("not x86-64")
}

#[test]
fn reproducible_weights_have_the_recorded_fingerprint_on_this_cpu() {
    let reproducible = sha256_hex(&trained(Numerics::Reproducible));
    let fast = sha256_hex(&trained(Numerics::Fast));
    eprintln!(
        "this CPU has [{}]: reproducible {reproducible}, fast {fast}",
        cpu()
    );
    #[cfg(target_arch = "x86_64")]
    assert_eq!(
        reproducible, REPRODUCIBLE,
        "the reproducible mode wrote other bytes on this CPU than on the machine that recorded \
         them"
    );
}
