//! `magcli`: the command line of magloc. Parsing, settings and printing live here; all logic
//! lives in `magcore` and `magnet-model`.
use std::process::ExitCode;

mod cli;
mod commands;
mod data;
mod evaluate;
mod exit;
mod job;
mod pfplot;
mod plot;
mod progress;
mod rundir;
mod settings;
mod threshold_map;
mod training;

/// mimalloc rather than the system allocator. A training step allocates and frees buffers of
/// megabytes (activations, gradients, packed GEMM operands); glibc's malloc hands such blocks
/// back to the kernel on free and takes fresh zeroed pages, one fault per 4 kB, on the next
/// step: about a tenth of a MagNetS step went to page faults (perf, 2026-12-24; docs/results.md
/// §4c). mimalloc keeps the freed memory for reuse. It changes no arithmetic: the same data and
/// seed give the same bits with either allocator (checked when it was adopted).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> ExitCode {
    let cli = cli::Cli::parse_args();
    progress::init_logging(cli.verbose, cli.quiet);
    progress::set_quiet(cli.quiet);
    match commands::run(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::from(exit::code_for(&err))
        }
    }
}
