//! Command-line interface: one file per command. Arguments are parsed by clap here, checked and
//! resolved in each command, and every failure reaches `main` as an error with context.

mod assets;
mod bench;
mod bench_encoder;
mod bench_loop;
mod bench_render;
mod bench_workload;
mod collect;
mod dataset;
mod doctor;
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
mod runs;
mod sweep;
mod train;

use clap::{Parser, Subcommand};

use tempdata::ErrorKind;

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
    /// Worker threads for what the command computes (simulation, training, rendering); default:
    /// all cores. For `sweep` the threads of each run, default 1 (two one-thread runs beat one
    /// two-thread run on small networks, `tempdata bench train`). Results do not depend on it.
    #[arg(long, global = true, value_name = "N")]
    threads: Option<usize>,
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
    /// Train an agent (tempdata, hiql, hilp, mopo, gciql, gcbc) on a dataset into a run folder, or resume one.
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
    /// Table of the run folders under a folder: agent, env, seed, step reached, finished, last
    /// success rate.
    Runs(runs::RunsArgs),
    /// The original D4RL model files: fetch them into the cache, or say where they are found.
    #[command(subcommand)]
    Assets(assets::AssetsCommand),
    /// Check this machine: MuJoCo, off-screen rendering, HDF5, CPU kernels, threads, disk, font.
    Doctor(doctor::DoctorArgs),
    /// Print a shell completion script (bash, zsh, fish, elvish, powershell) to stdout.
    Completions(CompletionsArgs),
    /// Write man pages (tempdata.1 and one per command) into a folder.
    Man(ManArgs),
    /// Measure simulator and environment throughput.
    #[command(subcommand)]
    Bench(bench::BenchCommand),
    /// The default end-to-end job: collect a pointmaze-umaze dataset, train TempDATA (quick
    /// preset) on it and evaluate 50 episodes.
    Quickstart(quickstart::QuickstartArgs),
}

#[derive(Debug, clap::Args)]
pub struct CompletionsArgs {
    /// The shell to complete for.
    shell: clap_complete::Shell,
}

#[derive(Debug, clap::Args)]
pub struct ManArgs {
    /// Folder for the pages (created if missing).
    #[arg(long, default_value = "man")]
    out: std::path::PathBuf,
}

/// Runs one parsed command.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    if let Some(n) = cli.threads.filter(|&n| n == 0 || n > MAX_THREADS) {
        return Err(UsageError(format!("--threads {n}: must be 1 to {MAX_THREADS}")).into());
    }
    if let Command::Sweep(mut a) = cli.command {
        // The sweep hands its runs the threads; the parent itself computes nothing.
        a.threads = cli.threads.unwrap_or(1);
        return sweep::run(a);
    }
    set_threads(cli.threads)?;
    on_workers(move || run_command(cli.command))
}

/// Runs `f` on one of rayon's worker threads rather than this one. The parallel loops inside
/// it then start on their own pool: with one thread they run inline, instead of handing each
/// loop to the sleeping worker and waiting for it (two context switches per loop, a few percent
/// of a small network's update).
pub fn on_workers<T: Send>(f: impl FnOnce() -> T + Send) -> T {
    rayon::scope(|_| f())
}

fn run_command(command: Command) -> anyhow::Result<()> {
    match command {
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
        Command::Sweep(_) => unreachable!("handled above"),
        Command::Report(a) => report::run(a),
        Command::Runs(a) => runs::run(a),
        Command::Doctor(a) => doctor::run(a),
        Command::Assets(c) => assets::run(c),
        Command::Completions(a) => {
            let mut script = Vec::new();
            clap_complete::generate(
                a.shell,
                &mut <Cli as clap::CommandFactory>::command(),
                "tempdata",
                &mut script,
            );
            write_stdout(&script)
        }
        Command::Man(a) => write_man_pages(&a.out),
        Command::Bench(c) => bench::run(c),
        Command::Quickstart(a) => quickstart::run(a),
    }
}

/// Writes `bytes` to stdout; a reader that went away is not an error (as with println!, main).
fn write_stdout(bytes: &[u8]) -> anyhow::Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(bytes).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
            Err(anyhow::Error::new(e).context("writing the output"))
        }
        _ => Ok(()),
    }
}

/// More worker threads than any machine tempdata runs on has cores.
const MAX_THREADS: usize = 1024;

/// Stack of each worker thread: a command runs on one ([`on_workers`]), so it gets the main
/// thread's usual 8 MiB rather than a spawned thread's 2 MiB.
const WORKER_STACK: usize = 8 << 20;

/// Refuses work whose memory would not fit: `bytes` against the memory available now
/// (/proc/meminfo), so a typo fails at once instead of in an allocation minutes later.
/// The command-line parser of a named library choice: its names as clap's possible values (help,
/// completions, "did you mean"), each with its one-line meaning.
pub fn choice<T: tempdata::choice::Choice>() -> impl clap::builder::TypedValueParser<Value = T> {
    use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser as _};
    PossibleValuesParser::new(
        T::ALL
            .iter()
            .map(|c| PossibleValue::new(c.name()).help(c.help())),
    )
    .map(|name| T::from_name(&name).expect("invariant: clap accepted one of the names"))
}

pub fn check_memory(what: &str, bytes: u64) -> Result<(), UsageError> {
    let available = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("MemAvailable:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<u64>().ok())
        })
        .map(|kb| kb * 1024);
    match available {
        Some(free) if bytes > free => Err(UsageError(format!(
            "{what} needs about {:.1} GiB of memory; {:.1} GiB are available",
            bytes as f64 / (1u64 << 30) as f64,
            free as f64 / (1u64 << 30) as f64
        ))),
        _ => Ok(()),
    }
}

/// Sets the worker threads of this process: rayon's pool (simulation, rendering) and candle's
/// matrix kernels, which read `RAYON_NUM_THREADS`; child processes inherit it. `None` keeps
/// rayon's default count (all cores, or `RAYON_NUM_THREADS`).
pub fn set_threads(n: Option<usize>) -> anyhow::Result<()> {
    let mut pool = rayon::ThreadPoolBuilder::new().stack_size(WORKER_STACK);
    if let Some(n) = n {
        // Still one thread here: nothing else reads the environment concurrently.
        std::env::set_var("RAYON_NUM_THREADS", n.to_string());
        pool = pool.num_threads(n);
    }
    pool.build_global()
        .map_err(|e| anyhow::anyhow!("configuring the worker threads: {e}"))
}

/// Writes `tempdata.1` and `tempdata-<command>.1` for every command, each through a temp file.
fn write_man_pages(out: &std::path::Path) -> anyhow::Result<()> {
    use anyhow::Context;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let root = <Cli as clap::CommandFactory>::command();
    let mut pages = vec![("tempdata".to_string(), root.clone())];
    for sub in root.get_subcommands() {
        pages.push((
            format!("tempdata-{}", sub.get_name()),
            sub.clone().name(format!("tempdata-{}", sub.get_name())),
        ));
    }
    for (name, cmd) in pages {
        let mut text = Vec::new();
        clap_mangen::Man::new(cmd)
            .render(&mut text)
            .with_context(|| format!("rendering the man page of {name}"))?;
        let path = out.join(format!("{name}.1"));
        tempdata::fsx::write_bytes(&path, &text)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    println!("man pages in {}", out.display());
    Ok(())
}

/// The kind of the first typed error in an error's chain (each subsystem's error knows its own;
/// `tempdata::kind_of` lists them), the command line's own usage errors included.
pub fn error_kind(err: &anyhow::Error) -> ErrorKind {
    err.chain()
        .find_map(|cause| {
            tempdata::kind_of(cause)
                .or_else(|| cause.downcast_ref::<UsageError>().map(|_| ErrorKind::Usage))
        })
        .unwrap_or(ErrorKind::Internal)
}

/// Maps an error to the documented exit status through its kind.
pub fn exit_code(err: &anyhow::Error) -> i32 {
    error_kind(err).exit_code()
}

/// An argument value that parsed but makes no sense (exit code 2).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);
