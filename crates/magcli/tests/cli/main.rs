//! magcli integration tests: one test binary (each burn-linked binary is large), one module
//! per area. Help texts are snapshots in `snapshots/`; rewrite them with
//! `UPDATE_SNAPSHOTS=1 cargo test --release --workspace --locked --test cli -- help`.
mod common;
mod errors;
mod help;
mod magpie;
mod pf;
mod slurm;
mod time_to_accuracy;
mod workflow;
