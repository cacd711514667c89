//! Command-line interface: one file per command. Arguments are parsed by clap here, checked and
//! resolved in each command, and every failure reaches `main` as an error with context.

mod bench;
mod bench_encoder;
mod bench_render;
mod collect;
mod dataset;
mod envs;
mod eval;
mod expert;
mod figures;
mod probe;
mod progress;
mod quickstart;
mod render;
mod report;
mod run_args;
mod sweep;
mod train;

use clap::{Parser, Subcommand};

use tempdata::data::DataError;
use tempdata::envs::EnvError;
use tempdata::sim::SimError;
use tempdata::train::TrainError;

/// tempdata: offline goal-conditioned RL on MuJoCo, in one binary.
///
/// Environments re-create the D4RL benchmarks (PointMaze/maze2d, AntMaze, Franka Kitchen, and
/// the Kitchen on pixels) in-process, datasets
/// are D4RL HDF5 files (the real ones or ones tempdata collects), and every command is
/// reproducible from its seed.
///
/// Exit codes: 0 success, 1 failure, 2 bad usage, 3 bad input file, 4 simulator failure.
#[derive(Debug, Parser)]
#[command(name = "tempdata", version, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// List the environments with their dimensions and episode lengths.
    Envs(envs::EnvsArgs),
    /// Generate a D4RL-format dataset by running the D4RL collection procedure.
    Collect(collect::CollectArgs),
    /// Inspect and check dataset files.
    #[command(subcommand)]
    Dataset(dataset::DatasetCommand),
    /// Train an agent (tempdata, gciql, gcbc) on a dataset into a run folder, or resume one.
    Train(train::TrainArgs),
    /// Evaluate a trained run in the simulator.
    Eval(eval::EvalArgs),
    /// Train and measure the low-level controllers that collect AntMaze data.
    #[command(subcommand)]
    Expert(expert::ExpertCommand),
    /// Replay a dataset trajectory (or random actions) as a video or still image.
    Render(render::RenderArgs),
    /// Figure of a run's learned distance to goals over the maze.
    Heatmap(figures::HeatmapArgs),
    /// Learning curves of runs (mean and band over seeds), PNG and SVG.
    Plot(figures::PlotArgs),
    /// Rank correlation of a run's learned distance with the maze's shortest paths (probe.json).
    Probe(probe::ProbeArgs),
    /// Run a sweep file: datasets, then every task × agent × seed run, locally or on Slurm; resumable.
    Sweep(sweep::SweepArgs),
    /// Tables and figures of run folders: mean ± 2σ, IQM with bootstrap CIs, probability of
    /// improvement, performance profiles, learning curves.
    Report(report::ReportArgs),
    /// Measure simulator and environment throughput.
    #[command(subcommand)]
    Bench(bench::BenchCommand),
    /// The default end-to-end job: collect a pointmaze-umaze dataset, train TempDATA (quick
    /// preset) on it and evaluate 50 episodes.
    Quickstart(quickstart::QuickstartArgs),
}

/// Runs one parsed command.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Envs(a) => envs::run(a),
        Command::Collect(a) => collect::run(a),
        Command::Dataset(c) => dataset::run(c),
        Command::Train(a) => train::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Expert(c) => expert::run(c),
        Command::Render(a) => render::run(a),
        Command::Heatmap(a) => figures::heatmap(a),
        Command::Plot(a) => figures::plot(a),
        Command::Probe(a) => probe::run(a),
        Command::Sweep(a) => sweep::run(a),
        Command::Report(a) => report::run(a),
        Command::Bench(c) => bench::run(c),
        Command::Quickstart(a) => quickstart::run(a),
    }
}

/// Maps an error to the documented exit status by the first typed error in its chain.
pub fn exit_code(err: &anyhow::Error) -> i32 {
    for cause in err.chain() {
        if cause.downcast_ref::<DataError>().is_some() {
            return tempdata::EXIT_BAD_INPUT;
        }
        if cause.downcast_ref::<SimError>().is_some() {
            return tempdata::EXIT_SIM;
        }
        if let Some(e) = cause.downcast_ref::<EnvError>() {
            return match e {
                EnvError::Sim(_) => tempdata::EXIT_SIM,
                EnvError::Unknown { .. } => tempdata::EXIT_USAGE,
                _ => tempdata::EXIT_FAILURE,
            };
        }
        if let Some(e) = cause.downcast_ref::<TrainError>() {
            return match e {
                TrainError::Data(_) | TrainError::Resume { .. } => tempdata::EXIT_BAD_INPUT,
                TrainError::Env(EnvError::Sim(_)) => tempdata::EXIT_SIM,
                TrainError::Env(EnvError::Unknown { .. }) | TrainError::Config(_) => tempdata::EXIT_USAGE,
                _ => tempdata::EXIT_FAILURE,
            };
        }
        if let Some(e) = cause.downcast_ref::<tempdata::expert::ExpertError>() {
            return match e {
                tempdata::expert::ExpertError::Env(EnvError::Sim(_)) => tempdata::EXIT_SIM,
                tempdata::expert::ExpertError::UnknownRobot(_) => tempdata::EXIT_USAGE,
                tempdata::expert::ExpertError::Run { .. } | tempdata::expert::ExpertError::Io { .. } => tempdata::EXIT_BAD_INPUT,
                _ => tempdata::EXIT_FAILURE,
            };
        }
        if cause.downcast_ref::<tempdata::sweep::PlanError>().is_some() {
            return tempdata::EXIT_USAGE;
        }
        if cause.downcast_ref::<UsageError>().is_some() {
            return tempdata::EXIT_USAGE;
        }
    }
    tempdata::EXIT_FAILURE
}

/// An argument value that parsed but makes no sense (exit code 2).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);
