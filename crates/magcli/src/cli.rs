//! Command-line arguments (clap): every `Args` struct of magcli lives here, and this module
//! imports nothing of `commands`. Names and flags listed in the issues are a contract.
// The doc comments of the clap structs here are the terminal help texts (plain text with
// <PLACEHOLDERS> and SPEC:GRAMMAR), not rustdoc markdown: its HTML and link checks do not
// apply to them.
#![allow(rustdoc::invalid_html_tags, rustdoc::broken_intra_doc_links)]
use std::path::PathBuf;

use clap::{Args, CommandFactory, FromArgMatches, Parser, Subcommand};

use crate::settings::TrainSettings;

/// magcli: magnetic indoor positioning with MagNet (CNN regression on magnetometer windows).
#[derive(Debug, Parser)]
#[command(name = "magcli", version, about, long_about = None, propagate_version = true)]
pub struct Cli {
    /// More log output on stderr (-v info, -vv debug); RUST_LOG overrides.
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    pub verbose: u8,
    /// No progress bars and only errors on stderr.
    #[arg(short, long, global = true)]
    pub quiet: bool,
    /// The command to run.
    #[command(subcommand)]
    pub command: Command,
}

/// Commands for the later stages (trajectories, deployment), left out of `--help`'s first line.
pub const LATER_STAGE_COMMANDS: [&str; 2] = ["pf", "export"];

impl Cli {
    /// The parser, its first help line derived from the command list ([`headline`]).
    pub fn command_with_headline() -> clap::Command {
        let cmd = <Cli as CommandFactory>::command();
        let line = headline(&cmd);
        cmd.about(line)
    }

    /// Parses the process arguments (exits with clap's message and code on bad usage).
    pub fn parse_args() -> Cli {
        let matches = Self::command_with_headline().get_matches();
        Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit())
    }
}

/// "magloc command line: " and the visible commands in `--help`'s order, without
/// [`LATER_STAGE_COMMANDS`].
pub fn headline(cmd: &clap::Command) -> String {
    let names: Vec<&str> = cmd
        .get_subcommands()
        .filter(|c| !c.is_hide_set())
        .map(|c| c.get_name())
        .filter(|n| *n != "help" && !LATER_STAGE_COMMANDS.contains(n))
        .collect();
    format!("magloc command line: {}", names.join(", "))
}

/// The commands.
// Parsed once per process: the size of the largest variant (train's settings) costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Subcommand)]
pub enum Command {
    /// What a data set holds: traces, samples, minutes, metres walked, rate, units.
    ///
    /// Example: magcli info --data ../shared/data/ilc20 --json
    Info(InfoArgs),
    /// Generate a synthetic building and its walks or survey trials, written in the MagPIE layout.
    ///
    /// Example: magcli synth --preset sim-csl --out data/sim-csl
    Synth(SynthArgs),
    /// Read a data set once (resample, gravity, features, split) into a compact cache.
    ///
    /// Example: magcli prep --building sim-csl --out prep/sim-csl --features inv
    Prep(PrepArgs),
    /// Train a network and report the test error beside the mean-position guess.
    ///
    /// Example: magcli train --building sim-csl --features inv --model s --out runs/csl-inv
    Train(TrainArgs),
    /// Run the paper's rotation experiments over a grid of angles.
    ///
    /// Example: magcli sweep --building sim-csl --sigmas 0,5,10 --out sweeps/csl
    Sweep(SweepArgs),
    /// Evaluate a trained model on its test split or on other data, optionally rotated.
    ///
    /// --building NAME alone evaluates on that building's test split (by the run's split
    /// rule); --data PATH on every trace of PATH.
    ///
    /// Example: magcli eval --model runs/csl-inv --rotation random:5 --json
    Eval(EvalArgs),
    /// Predict positions for every window of a data set (or a stream on stdin).
    ///
    /// Example: magcli predict --model runs/csl-inv --data walk.csv --out positions.csv
    Predict(PredictArgs),
    /// Run one unit of a sweep plan (what a Slurm array task of `sweep --launcher slurm` runs).
    #[command(hide = true)]
    SweepUnit(SweepUnitArgs),
    /// Draw figures (PNG or SVG by the output's extension) from what other commands wrote.
    ///
    /// Example: magcli plot cdf --input runs/csl-inv/test_errors.csv --out cdf.png
    Plot(PlotArgs),
    /// Measure inference latency/throughput and training throughput of MagNet.
    ///
    /// Example: magcli bench --model s --threads 2 --json
    Bench(BenchArgs),
    /// Trajectory-level positioning: particle filter over PDR steps on the magnetic map,
    /// from an unknown start, on every test trace; metrics, positions and figures.
    ///
    /// Example: magcli pf --building sim-csl --out runs/pf-csl --json
    Pf(PfArgs),
    /// Export a trained network to ONNX: raw feature windows in, (x, y) metres out.
    ///
    /// The normalizer is part of the graph. Needs a magcli built with `--features onnx`.
    ///
    /// Example: magcli export --model runs/csl-inv --onnx csl-inv.onnx
    Export(ExportArgs),
}

/// Where the data come from: a built-in synthetic building, a MagPIE building in the
/// default MagPIE folder, or a path. Every command reading data flattens it.
#[derive(Debug, Clone, Args)]
pub struct DataArgs {
    /// Built-in synthetic building (sim-csl, sim-talbot, sim-loomis; surveyed on fixed paths:
    /// sim-csl-paths, sim-talbot-paths, sim-loomis-paths), or a MagPIE building (csl, talbot,
    /// loomis) of the copy in --data or else in --magpie-dir.
    #[arg(long, value_name = "NAME")]
    pub building: Option<String>,
    /// A data set on disk: a MagPIE folder, ILC 2.0 floor(s), a CSV trace, or a `magcli prep` cache.
    #[arg(long, value_name = "PATH")]
    pub data: Option<PathBuf>,
    /// Format of --data.
    #[arg(long, value_name = "auto|magpie|ilc|csv", default_value = "auto")]
    pub format: String,
    /// Folder where generated synthetic buildings are cached [default: data/cache].
    #[arg(
        long,
        value_name = "DIR",
        env = "MAGLOC_DATA_DIR",
        hide_env_values = true
    )]
    pub data_dir: Option<PathBuf>,
    /// Where --building csl|talbot|loomis without --data looks for a MagPIE copy, laid out
    /// as DIR/<building>/... (e.g. DIR/loomis/handheld/Output_mag1.txt) [default: data/magpie].
    #[arg(
        long,
        value_name = "DIR",
        env = "MAGLOC_MAGPIE_DIR",
        hide_env_values = true
    )]
    pub magpie_dir: Option<PathBuf>,
}

impl Default for DataArgs {
    /// No data named, format `auto`, default folders.
    fn default() -> Self {
        DataArgs {
            building: None,
            data: None,
            format: "auto".into(),
            data_dir: None,
            magpie_dir: None,
        }
    }
}

/// `magcli info`.
#[derive(Debug, Args)]
pub struct InfoArgs {
    #[command(flatten)]
    pub source: DataArgs,
    /// Machine-readable JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

/// `magcli synth`.
#[derive(Debug, Args)]
pub struct SynthArgs {
    /// Preset: sim-csl, sim-talbot, sim-loomis, sim-csl-paths, sim-talbot-paths or
    /// sim-loomis-paths.
    #[arg(long, value_name = "NAME")]
    pub preset: String,
    /// Output folder (MagPIE layout plus building.json, synth.toml and map.png).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Seed [default: the preset's own].
    #[arg(long, value_name = "N")]
    pub seed: Option<u64>,
    /// A TOML file overriding the preset's generator settings.
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// Field sources beside the structure (applied after --config): today (the preset's
    /// field), furnished, cluttered, knee-height or near-floor (docs/synthetic-buildings.md,
    /// "Field levels").
    #[arg(long, value_name = "LEVEL")]
    pub field_level: Option<String>,
}

/// `magcli prep`.
#[derive(Debug, Args)]
pub struct PrepArgs {
    #[command(flatten)]
    pub source: DataArgs,
    /// Output folder of the cache.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Feature sets to precompute, comma-separated.
    #[arg(long, value_name = "inv,raw", default_value = "inv,raw")]
    pub features: String,
    /// Split by trace: `auto` (MagPIE rule for MagPIE, by-path for the sim-*-paths buildings,
    /// else 70/15/15 by seed), `fraction:TRAIN:VAL` (e.g. fraction:0.7:0.15),
    /// `by-path[:TRAIN:VAL]` (each survey path and direction's trials cut 70/15/15) or a
    /// manifest JSON file.
    #[arg(long, value_name = "SPEC", default_value = "auto")]
    pub split: String,
    /// Seed of the split.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub seed: u64,
    /// Also write the windows, targets and split as NumPy files under OUT/npy/: for each part
    /// (train, val, test) `<part>_<features>_windows.npy` (float32 [windows, channels, 200],
    /// raw features) and `<part>_targets.npy` (float64 [windows, 2], x, y in m), at the
    /// windows `magcli train` trains on (4 s at a 0.4 s stride, default gravity); `index.json`
    /// names the trace of every window.
    #[arg(long)]
    pub npy: bool,
}

/// `magcli train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    #[command(flatten)]
    pub source: DataArgs,
    /// The training settings given as flags (the keys of an experiment file).
    #[command(flatten)]
    pub settings: TrainSettings,
    /// TOML experiment file; flags given here override it.
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// Run directory [default: runs/<building>-<features>-<model>-<seed>].
    #[arg(long, value_name = "RUN_DIR")]
    pub out: Option<PathBuf>,
    /// Continue a killed or interrupted run from its last checkpoint.
    #[arg(long, value_name = "RUN_DIR", conflicts_with_all = ["building", "data", "out"])]
    pub resume: Option<PathBuf>,
    /// Machine-readable JSON (the metrics) on stdout.
    #[arg(long)]
    pub json: bool,
}

/// `magcli eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Run directory written by `magcli train`.
    #[arg(long, value_name = "RUN_DIR")]
    pub model: PathBuf,
    // What to evaluate on [default: the run's own data and test split]: --building alone
    // takes that building's test split (the run's split rule), --data every trace of it.
    #[command(flatten)]
    pub source: DataArgs,
    /// Rotation of the test data: none, fixed:AXIS:DEG or random:SIGMA_DEG[:PERIOD_S].
    #[arg(long, value_name = "SPEC", default_value = "none")]
    pub rotation: String,
    /// Seed of random test rotations.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub seed: u64,
    /// The features you expect the model to take; a model trained on others is an error.
    #[arg(long, value_name = "inv|raw")]
    pub features: Option<String>,
    /// Fit the uncertainty head anew on the run's validation traces and write
    /// RUN_DIR/uncertainty.json before evaluating (for runs without one).
    #[arg(long, conflicts_with = "data")]
    pub fit_uncertainty: bool,
    /// Machine-readable JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

/// `magcli predict`.
#[derive(Debug, Args)]
pub struct PredictArgs {
    /// Run directory written by `magcli train`.
    #[arg(long, value_name = "RUN_DIR")]
    pub model: PathBuf,
    // The data to locate (every trace); not used with --stream.
    #[command(flatten)]
    pub source: DataArgs,
    /// Output CSV: trace, time, x, y, and the truth where known [default: stdout].
    #[arg(long, value_name = "positions.csv")]
    pub out: Option<PathBuf>,
    /// Samples between predictions [default: the model's window stride at test time, 50].
    #[arg(long, value_name = "N", default_value_t = 50)]
    pub stride: usize,
    /// Read CSV samples `t,mx,my,mz,ax,ay,az[,gx,gy,gz]` from stdin and write positions as
    /// soon as they are available.
    #[arg(long)]
    pub stream: bool,
}

/// `magcli sweep`.
#[derive(Debug, Args)]
pub struct SweepArgs {
    #[command(flatten)]
    pub source: DataArgs,
    /// Rotation angles σ in degrees.
    #[arg(
        long,
        value_name = "LIST",
        default_value = "0,1,2,3,4,5,6,7,8,9,10,12,15,20"
    )]
    pub sigmas: String,
    /// Scenarios: fix (train+test fixed), test (random, test only), test+train (random, both),
    /// axes (fixed 88° per axis, experiment 1).
    #[arg(long, value_name = "LIST", default_value = "fix,test,test+train,axes")]
    pub scenarios: String,
    /// Networks.
    #[arg(long, value_name = "LIST", default_value = "s")]
    pub models: String,
    /// Feature sets.
    #[arg(long, value_name = "LIST", default_value = "inv,raw")]
    pub features: String,
    /// Seeds per configuration.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub seeds: u64,
    /// Maximum epochs per training (early stopping as `magcli train`; validation under the
    /// training rotation) [default: the library's TrainConfig::DEFAULT_EPOCHS].
    #[arg(long, value_name = "N", help = format!(
        "Maximum epochs per training (early stopping as `magcli train`; validation under the \
         training rotation) [default: {}]", magnet_model::TrainConfig::DEFAULT_EPOCHS))]
    pub epochs: Option<usize>,
    /// TOML experiment file with training settings.
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// Trainings run at once, each on cores / N threads (0 = one per core). On 2 cores two
    /// 1-thread trainings get through 1.3x more windows per second than one on 2 threads;
    /// when no unit is left to start, the trainings still running continue (from their
    /// checkpoints) on the cores the finished ones left. The figures come out identical on
    /// 1 and 2 threads (a test checks it).
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub jobs: usize,
    /// Output folder: sweep.csv, threshold.json, axes.csv, plots; trained models cached inside.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Warm starts: every network trained under a rotation (`fix`, `test+train`) begins from
    /// the weights of the same seed's network trained without one (trained first), instead
    /// of a seeded initialization. Its units get other names than cold ones, so a folder can
    /// hold both; rows already in sweep.csv are kept whichever way they were trained.
    #[arg(long)]
    pub warm_start: bool,
    /// Where the units of work (one per network: train, then evaluate) run: `local` (this
    /// machine, --jobs at a time) or `slurm` (one job array through sbatch; DIR must be on a
    /// file system the compute nodes share).
    #[arg(long, value_name = "local|slurm", default_value = "local")]
    pub launcher: String,
    #[command(flatten)]
    pub slurm: SlurmArgs,
}

/// Cluster options of `magcli sweep --launcher slurm`; each overrides the `[slurm]` table of
/// the TOML file.
#[derive(Debug, Clone, Default, Args)]
pub struct SlurmArgs {
    /// Array tasks running at once (`sbatch --array=0-(N-1)%P`) [default: no limit].
    #[arg(long, value_name = "P")]
    pub max_parallel: Option<usize>,
    /// Submit and return; running the same command again merges what finished and submits
    /// only what is missing or failed.
    #[arg(long)]
    pub no_wait: bool,
    /// Slurm partition (`#SBATCH --partition`).
    #[arg(long, value_name = "NAME")]
    pub partition: Option<String>,
    /// Time limit per task (`#SBATCH --time`, e.g. 2:00:00).
    #[arg(long, value_name = "TIME")]
    pub time: Option<String>,
    /// Account charged (`#SBATCH --account`).
    #[arg(long, value_name = "NAME")]
    pub account: Option<String>,
    /// CPUs per task (`#SBATCH --cpus-per-task`; the unit uses that many threads) [default: 1].
    #[arg(long, value_name = "N")]
    pub cpus_per_task: Option<usize>,
    /// Memory per task (`#SBATCH --mem`, e.g. 4G).
    #[arg(long, value_name = "SIZE")]
    pub mem: Option<String>,
    /// Extra line for the sbatch script, repeatable (`--sbatch-line=--qos=long` becomes
    /// `#SBATCH --qos=long`).
    #[arg(long, value_name = "LINE")]
    pub sbatch_line: Vec<String>,
}

/// `magcli sweep-unit` (hidden): runs one unit of a sweep plan; what a Slurm array task runs.
#[derive(Debug, Args)]
pub struct SweepUnitArgs {
    /// The plan written by `magcli sweep --launcher slurm` (DIR/slurm/plan-K.json).
    #[arg(long, value_name = "FILE")]
    pub plan: PathBuf,
    /// Index of the unit in the plan (the array task id).
    #[arg(long, value_name = "I")]
    pub unit: usize,
}

/// `magcli plot`.
#[derive(Debug, Args)]
pub struct PlotArgs {
    /// What to draw: sweep (DIR/sweep.csv), cdf (errors CSV), trajectory (positions CSV), map
    /// (a synthetic building), threshold-map (a threshold against a setting of the data, one
    /// sweep per level, from a TOML map file; also prints its table).
    #[arg(value_name = "sweep|cdf|trajectory|map|threshold-map")]
    pub kind: String,
    /// Input file or folder.
    #[arg(long, value_name = "PATH")]
    pub input: Option<PathBuf>,
    /// Preset for `map`.
    #[arg(long, value_name = "NAME")]
    pub preset: Option<String>,
    /// Output file; .png or .svg.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
}

/// `magcli bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Network: s or xl.
    #[arg(long, value_name = "s|xl", default_value = "s")]
    pub model: String,
    /// Threads (sets RAYON_NUM_THREADS for burn's CPU backend).
    #[arg(long, value_name = "N", default_value_t = 2)]
    pub threads: usize,
    /// Seconds per measurement.
    #[arg(long, value_name = "S", default_value_t = 5.0)]
    pub seconds: f64,
    /// Warm-up seconds before each measurement.
    #[arg(long, value_name = "S", default_value_t = 1.0)]
    pub warmup: f64,
    /// Input channels (2 = inv, 3 = raw).
    #[arg(long, value_name = "N", default_value_t = 2)]
    pub channels: usize,
    /// Window length.
    #[arg(long, value_name = "N", default_value_t = 200)]
    pub window: usize,
    /// Convolution: dilated (exact taps, own backward; default), sparse (padding-aware
    /// burn Conv1d) or burn (burn's Conv1d).
    #[arg(long, value_name = "dilated|sparse|burn", default_value = "dilated")]
    pub conv: String,
    /// Order of the sums: fast (this CPU's fastest kernels) or reproducible (one fixed
    /// order on every machine; with the dilated convolution).
    #[arg(long, value_name = "fast|reproducible", default_value = "fast")]
    pub numerics: String,
    /// Print one JSON line (the peer-bench format).
    #[arg(long)]
    pub json: bool,
}

/// The particle filter of `magcli pf`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PfFilter {
    /// Invariant map (|M|, M·g), kernel smoothing.
    V1,
    /// Vector GP map (map variance + noise), rotated into the map frame.
    V2,
}

/// `magcli pf`.
#[derive(Debug, Args)]
pub struct PfArgs {
    #[command(flatten)]
    pub source: DataArgs,
    /// Split by trace: `fraction:TRAIN:VAL` (the rest is test; validation traces are not
    /// used), a manifest JSON file, or `auto` [default: fraction:0.7:0.0, or the split.json
    /// of `--model`].
    #[arg(long, value_name = "SPEC")]
    pub split: Option<String>,
    /// A trained run directory: its window predictions, with the uncertainty head's
    /// covariance, weight the particles beside the map (its test split is used).
    #[arg(long, value_name = "RUN_DIR")]
    pub model: Option<PathBuf>,
    /// A recording to localize instead of scoring test traces (a CSV or ILC file or folder;
    /// it needs no ground truth): the floor is learned from every trace of the data set (or
    /// the training part of `--split`), pf_positions.csv leaves the truth and error cells
    /// empty where the recording has none, and nothing is scored.
    #[arg(long, value_name = "FILE")]
    pub recording: Option<PathBuf>,
    /// Windows of `--model` end every N samples of the trace (whole blocks for a
    /// decimating model).
    #[arg(long, value_name = "N", default_value_t = 50)]
    pub cnn_stride: usize,
    /// Multiplies the uncertainty head's standard deviation (overlapping windows have
    /// correlated errors; > 1 trusts each one less).
    #[arg(long, value_name = "F", default_value_t = 2.0)]
    pub cnn_sigma_scale: f64,
    /// Ignore the magnetic map: particles are weighted by the walkable area and `--model`'s
    /// predictions only.
    #[arg(long, requires = "model")]
    pub no_map: bool,
    /// Seed of the split and of the filter (test trace k runs with seed N + k).
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub seed: u64,
    /// Particles per trace.
    #[arg(long, value_name = "N", default_value_t = 10_000)]
    pub particles: usize,
    /// Filter: `v1` weighs the invariants |M|, M·g against the kernel-smoothed map; `v2` the
    /// full magnetic vector against a curl-free Gaussian-process map with its variance
    /// (traces without an attitude fall back to the invariants). v1 stays the default: v2 is
    /// not better on two of the three real floors (docs/results.md §3c).
    #[arg(long, value_enum, default_value_t = PfFilter::V1)]
    pub filter: PfFilter,
    /// Output folder: pf_metrics.json, pf_positions.csv, run.json, figures
    /// [default: runs/pf-<data>-seed<N>].
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Machine-readable JSON (the metrics) on stdout.
    #[arg(long)]
    pub json: bool,
    /// Figures (true path, estimates, particle clouds on the floor) for the first K test
    /// traces: DIR/pf_trace<k>.png.
    #[arg(long, value_name = "K", default_value_t = 3)]
    pub trace_plots: usize,
}

/// `magcli export` (present in every build; without the `onnx` feature it exits with 2
/// and says how to rebuild).
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// Run directory written by `magcli train` (conv archs: s, xl, cnn).
    #[arg(long, value_name = "RUN_DIR")]
    pub model: PathBuf,
    /// The ONNX file to write: input [N, channels, window] raw features, output [N, 2] metres.
    #[arg(long, value_name = "FILE")]
    pub onnx: PathBuf,
    /// Batch size N baked into the graph (shapes are static).
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub batch: usize,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::job;

    /// The help line of `--flag` of subcommand `sub`.
    fn help_of(sub: &str, flag: &str) -> String {
        let cmd = Cli::command();
        let sub = cmd.find_subcommand(sub).expect("subcommand");
        let arg = sub
            .get_arguments()
            .find(|a| a.get_long() == Some(flag))
            .expect("flag");
        arg.get_help().map(|h| h.to_string()).unwrap_or_default()
    }

    #[test]
    fn help_defaults_are_the_defaults_the_job_resolves() {
        // What a job resolves to with no flag and no file ...
        let t = job::resolve_train(&TrainSettings::default()).unwrap();
        // ... is the library's default, and the help text prints it.
        let lib = magnet_model::TrainConfig::new(magnet_model::Arch::S);
        assert_eq!(t, lib, "a job with nothing given is the library's default");
        for (sub, flag, value) in [
            ("train", "epochs", t.epochs.to_string()),
            ("train", "patience", t.patience.to_string()),
            ("train", "min-epochs", t.min_epochs.to_string()),
            ("train", "schedule", t.schedule.to_string()),
            ("train", "val-rotation", t.val_rotation.to_string()),
            ("train", "stride", t.window.stride.to_string()),
            ("train", "batch-size", t.batch_size.to_string()),
            ("train", "lr", t.lr.to_string()),
            ("sweep", "epochs", t.epochs.to_string()),
        ] {
            let help = help_of(sub, flag);
            assert!(
                help.contains(&format!("[default: {value}")),
                "{sub} --{flag}: {help}"
            );
        }
    }
}
