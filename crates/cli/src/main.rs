//! `asfm`: the command line. It only parses arguments, reads and writes files through
//! asfm-io / asfm-pipeline, and prints; every algorithm lives in a library crate.
//!
//! Exit codes: 0 success, 1 failure (a one-paragraph message, no backtrace), 2 usage.

mod bench_commands;
mod commands;
mod factor_commands;
mod hopkins_commands;
mod io_commands;
mod progress;
mod sweep_commands;
mod table;

use clap::{Parser, Subcommand};
use std::io::IsTerminal;
use std::path::PathBuf;

/// Recover an articulated model (parts, shapes, kinematic tree, joints) from 2D feature tracks.
#[derive(Debug, Parser)]
#[command(name = "asfm", version, about, propagate_version = true)]
struct Cli {
    /// More log output (-v info, -vv debug); RUST_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    /// Only errors; no progress bars.
    #[arg(short, long, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the pipeline (default: the nominal satellite, NMC, θ = 0, seed 1, into runs/default).
    Run(commands::RunArgs),
    /// Rerun one stage alone on the cached inputs of a run folder.
    Stage(commands::StageArgs),
    /// Print the header and a summary of any artifact file.
    Inspect {
        /// The artifact file.
        file: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
        /// Fail unless the file holds this kind (observations, truth, rayspace, segmentation,
        /// rigid, merged, chain, model, evaluation, factor, screen).
        #[arg(long)]
        kind: Option<String>,
    },
    /// Make a run folder from tracks (and cameras, labels) in CSV, or a Hopkins-style .mat.
    Import(io_commands::ImportArgs),
    /// Write `DIR/report.html`: one self-contained page with the evaluation, the stages, the
    /// warnings, the kinematic tree, the joint angles, a 3D view of the model and every figure.
    Report {
        /// The run folder.
        #[arg(long)]
        run: PathBuf,
    },
    /// Write a run's results for other tools (csv, npy, ply, urdf, joints-csv, json, gltf).
    Export(io_commands::ExportArgs),
    /// Rank-r factorization of a measurement matrix with missing data (CSV or .npy).
    Factor(factor_commands::FactorArgs),
    /// The seed 000 hand experiment: hierarchical factorization and its Table 2.
    Hand(factor_commands::HandArgs),
    /// Run a parameter sweep (a preset or a sweep file), emit its jobs, or collect its summary.
    Sweep(sweep_commands::SweepArgs),
    /// Motion segmentation on Hopkins155-format sequences: the per-sequence table, the means
    /// by kind and number of motions, the time, the published figures.
    Hopkins(hopkins_commands::HopkinsArgs),
    /// Benchmark the pipeline: wall time, per-stage time, peak memory and sightings of a
    /// few scene sizes (child runs one at a time), a table, a CSV and a log-log figure with
    /// each stage's scaling exponent.
    BenchPipeline(bench_commands::BenchArgs),
    /// Run a command and print its wall time and peak resident memory as JSON (what
    /// bench-pipeline measures each run through).
    #[command(hide = true)]
    Measure(bench_commands::MeasureArgs),
    /// Print the configuration.
    Config {
        /// The full default configuration as commented TOML.
        #[arg(long)]
        default: bool,
        /// A configuration file to resolve and print.
        #[arg(long, conflicts_with = "default")]
        config: Option<PathBuf>,
        /// `stage.key=value` overrides.
        #[arg(long = "set", value_name = "STAGE.KEY=VALUE")]
        sets: Vec<String>,
    },
}

fn init_logging(verbose: u8, quiet: bool) {
    use tracing_subscriber::EnvFilter;
    let level = if quiet {
        "error"
    } else {
        match verbose {
            0 => "warn",
            1 => "info",
            _ => "debug",
        }
    };
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(level));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_target(false)
        .try_init();
}

fn main() -> std::process::ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            return std::process::ExitCode::from(if e.use_stderr() { 2 } else { 0 });
        }
    };
    init_logging(cli.verbose, cli.quiet);
    let result = match cli.command {
        Command::Run(args) => commands::run(args, cli.quiet),
        Command::Stage(args) => commands::stage(args, cli.quiet),
        Command::Inspect { file, json, kind } => commands::inspect(&file, json, kind.as_deref()),
        Command::Import(args) => io_commands::import(args),
        Command::Report { run } => commands::report(&run),
        Command::Export(args) => io_commands::export(args),
        Command::Factor(args) => factor_commands::factor(args),
        Command::Hand(args) => factor_commands::hand(args),
        Command::Sweep(args) => sweep_commands::sweep(args, cli.quiet),
        Command::Hopkins(args) => hopkins_commands::hopkins(args),
        Command::BenchPipeline(args) => bench_commands::bench_pipeline(args, cli.quiet),
        Command::Measure(args) => bench_commands::measure(args),
        Command::Config {
            default,
            config,
            sets,
        } => commands::config(default, config.as_deref(), &sets),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            let chain: Vec<String> = e.chain().map(|c| c.to_string()).collect();
            eprintln!("error: {}", chain.join(": "));
            std::process::ExitCode::from(1)
        }
    }
}
