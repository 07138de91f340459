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
