//! `tempdata sweep`: expand a sweep file, collect its datasets, and run every unfinished run on
//! a local pool of processes or as a Slurm job array. Each run is one process,
//! `tempdata sweep FILE --out DIR --task I`, the same locally and on Slurm.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Args;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};

use tempdata::sweep::slurm::{self, ArrayJob};
use tempdata::sweep::{self, Plan, PlannedRun, RunState};
use tempdata::ErrorKind;

use super::UsageError;

#[derive(Debug, Args)]
pub struct SweepArgs {
    /// Sweep file (TOML): tasks, agents, seeds, budget, evaluation (see suites/).
    file: PathBuf,
    /// Sweep folder: datasets/, one run folder per run, slurm/ (default: runs/<sweep name>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Runs at once on this machine (default: one per core).
    #[arg(long)]
    jobs: Option<usize>,
    /// Worker threads per run: the global `--threads`, which for a sweep defaults to 1 (on small
    /// networks two one-thread runs beat one two-thread run, `tempdata bench train`).
    #[arg(skip = 1usize)]
    pub threads: usize,
    /// Submit the runs as one Slurm job array (`sbatch`) instead, and follow it until it ends.
    /// The binary, the sweep file and --out must be on a path the compute nodes share.
    #[arg(long)]
    slurm: bool,
    /// With --slurm: more sbatch arguments, e.g. `--slurm-arg=--partition=gpu`.
    #[arg(long = "slurm-arg", value_name = "ARG", allow_hyphen_values = true)]
    slurm_args: Vec<String>,
    /// List the runs and their state (with --slurm: print the array script) and stop.
    #[arg(long)]
    dry_run: bool,
    /// Run only the run with this index (what the pool and each Slurm array task execute).
    #[arg(long, value_name = "INDEX")]
    task: Option<usize>,
    /// With --task: the plan fingerprint of the sweep that started this run (refused if the
    /// sweep file now expands differently).
    #[arg(long, requires = "task", hide = true)]
    plan: Option<String>,
    /// Run only the runs whose name (`task/agent/variant/seed-n`) contains one of these, e.g.
    /// `--only kitchen-mixed-d4rl/ seed-1`; the others wait for a later call.
    #[arg(long, value_name = "PATTERN", num_args = 1..)]
    only: Vec<String>,
    /// Records folder to keep in version control: each finished run's files without its
    /// checkpoint are copied there, and finished runs missing from --out are restored from it
    /// (so a sweep resumes on a machine where its run folders are gone).
    #[arg(long, value_name = "DIR")]
    records: Option<PathBuf>,
    /// Checkpoint each run every this many updates (default: its configuration's
    /// `checkpoint_interval`, 50,000). Not a setting of the runs: it changes what a stopped run
    /// loses, not what it trains.
    #[arg(long, value_name = "UPDATES", value_parser = clap::value_parser!(u64).range(1..))]
    checkpoint_every: Option<u64>,
    /// Park the sweep's unfinished runs instead of running anything: copy each one's last
    /// checkpoint with its small files into its record (needs --records), so that the sweep,
    /// started on another machine with the same records, resumes it there. Safe while the sweep
    /// runs. Commit the records afterwards; the run's finished record replaces the parked copy.
    #[arg(long, requires = "records", conflicts_with_all = ["dry_run", "task", "slurm", "jobs", "checkpoint_every"])]
    park: bool,
    /// With --park: leave checkpoints larger than this where they are (a TempDATA run's
    /// model-rollout buffer can be hundreds of MB).
    #[arg(long, value_name = "MB", default_value_t = 32.0, requires = "park")]
    park_max_mb: f64,
    /// No progress bars.
    #[arg(long, short)]
    quiet: bool,
}

pub fn run(args: SweepArgs) -> anyhow::Result<()> {
    let file = sweep::read(&args.file)?;
    let out = match &args.out {
        Some(out) => out.clone(),
        None => sweep::plan::default_out(&args.file, &file)?,
    };
    let plan = sweep::expand(&args.file, &file, &out)?;
    if let Some(records) = &args.records {
        sweep::records::check_apart(&plan.out, records)?;
    }
    if args.threads == 0 || args.jobs == Some(0) {
        return Err(UsageError("--threads and --jobs must be at least 1".into()).into());
    }
    if let (true, Some(records)) = (args.park, &args.records) {
        return park(&plan, records, args.park_max_mb, &args.only);
    }
    if let Some(index) = args.task {
        if let Some(expected) = &args.plan {
            let now = plan.fingerprint();
            if *expected != now {
                return Err(UsageError(format!(
                    "--task {index}: {} changed since this sweep started (plan {expected}, now {now}); let the running sweep finish or stop it before editing the file, then run the sweep again",
                    args.file.display()
                ))
                .into());
            }
        }
        return run_one(&plan, index, args.threads, args.checkpoint_every);
    }
    // One sweep at a time on a folder: a second one stops before it writes anything, instead
    // of racing the first one's datasets, records and manifests (each run folder is locked
    // again by its writer). A folder that does not exist yet is locked once the sweep file has
    // passed every check, so a refused sweep leaves no folder behind.
    let mut out_lock = None;
    if !args.dry_run && plan.out.exists() {
        out_lock = Some(tempdata::lock::FolderLock::acquire(&plan.out)?);
    }
    if let (Some(records), false) = (&args.records, args.dry_run) {
        let n = sweep::records::sync(&plan, records)
            .with_context(|| format!("synchronising the records in {}", records.display()))?;
        eprintln!(
            "sweep {}: records in {}: {} restored, {} saved{}{}",
            plan.name,
            records.display(),
            n.restored,
            n.saved,
            if n.unparked > 0 {
                format!(", {} parked run(s) brought back to resume", n.unparked)
            } else {
                String::new()
            },
            if n.stale > 0 {
                format!(
                    ", {} left alone (the sweep file now gives those runs other settings)",
                    n.stale
                )
            } else {
                String::new()
            }
        );
    }
    // Each run's state, read once from its folder (after the records are brought level).
    let states: Vec<RunState> = plan.runs.iter().map(|r| sweep::state(&plan, r)).collect();
    let runs_in = |wanted: fn(RunState) -> bool| {
        plan.runs
            .iter()
            .zip(&states)
            .filter(move |(_, &s)| wanted(s))
            .map(|(r, _)| r)
    };
    let changed: Vec<String> = runs_in(|s| s == RunState::Changed)
        .map(|r| {
            format!(
                "{} ({})",
                r.dir.display(),
                sweep::task::changes(&plan, r).join(", ")
            )
        })
        .collect();
    if !changed.is_empty() && !args.dry_run {
        return Err(UsageError(format!(
            "{} finished run(s) trained with other settings than {} now gives: {}; restore the file, or move those folders away to train them again",
            changed.len(),
            args.file.display(),
            changed.join("; ")
        ))
        .into());
    }
    let named = |r: &PlannedRun, p: &String| r.name().contains(p.as_str());
    if let Some(p) = args
        .only
        .iter()
        .find(|p| !plan.runs.iter().any(|r| named(r, p)))
    {
        return Err(UsageError(format!(
            "--only {p}: no run of the sweep is named so (names are task/agent/variant/seed-n; `--dry-run` lists them)"
        ))
        .into());
    }
    let selected = |r: &PlannedRun| args.only.is_empty() || args.only.iter().any(|p| named(r, p));
    let pending: Vec<&PlannedRun> = runs_in(|s| s != RunState::Finished)
        .filter(|r| selected(r))
        .collect();
    if args.dry_run && !args.slurm {
        for (r, &state) in plan.runs.iter().zip(&states) {
            let state = match state {
                RunState::New => "new".to_string(),
                RunState::Started => format!(
                    "started ({} of {} updates)",
                    sweep::steps_done(r),
                    r.updates
                ),
                RunState::Finished => "finished".to_string(),
                RunState::Changed => format!(
                    "finished with other settings than the file now gives ({}): move its folder away to run it again",
                    sweep::task::changes(&plan, r).join(", ")
                ),
            };
            println!(
                "{:>4}  {}  {} updates  {state}",
                r.index,
                r.name(),
                r.updates
            );
        }
        println!(
            "{} runs, {} to do; datasets: {}",
            plan.runs.len(),
            pending.len(),
            plan.datasets
                .iter()
                .map(|d| format!(
                    "{} ({})",
                    d.name,
                    if d.path.exists() {
                        "present"
                    } else {
                        "to collect"
                    }
                ))
                .collect::<Vec<_>>()
                .join(", ")
        );
        return Ok(());
    }
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if pending.is_empty() {
        let finished = runs_in(|s| s == RunState::Finished).count();
        if finished == plan.runs.len() {
            eprintln!(
                "sweep {}: all {} runs finished (in {})",
                plan.name,
                plan.runs.len(),
                plan.out.display()
            );
        } else {
            eprintln!(
                "sweep {}: every run --only names is finished; {finished} of {} finished in all (in {})",
                plan.name,
                plan.runs.len(),
                plan.out.display()
            );
        }
        return Ok(());
    }
    if !args.dry_run {
        // Before any run folder is made: a file that is no dataset fails here, not in each run.
        sweep::plan::check_dataset_files(&plan, &pending)?;
    }
    if args.slurm {
        return run_slurm(&plan, &pending, &args, jobs, out_lock);
    }
    let _lock = lock_out(&plan, out_lock)?;
    collect_datasets(&plan, &pending, jobs * args.threads)?;
    run_local(
        &plan,
        &pending,
        jobs,
        args.threads,
        args.checkpoint_every,
        args.quiet,
        args.records.as_deref(),
    )
}

/// `--park`: each unfinished run's checkpoint into its record, with a line per run.
fn park(plan: &Plan, records: &Path, max_mb: f64, only: &[String]) -> anyhow::Result<()> {
    if !(max_mb.is_finite() && max_mb >= 0.0) {
        return Err(UsageError(format!(
            "--park-max-mb {max_mb}: give a size in MB, 0 or more"
        ))
        .into());
    }
    if let Some(p) = only
        .iter()
        .find(|p| !plan.runs.iter().any(|r| r.name().contains(p.as_str())))
    {
        return Err(UsageError(format!(
            "--only {p}: no run of the sweep is named so (names are task/agent/variant/seed-n; `--dry-run` lists them)"
        ))
        .into());
    }
    let select =
        |r: &PlannedRun| only.is_empty() || only.iter().any(|p| r.name().contains(p.as_str()));
    let parked = sweep::records::park(plan, records, (max_mb * 1e6) as u64, &select)
        .with_context(|| format!("parking runs in {}", records.display()))?;
    let mut count = 0;
    for (name, what) in &parked {
        match what {
            sweep::records::Parked::Parked { step, total, bytes } => {
                count += 1;
                eprintln!(
                    "parked {name} at {step} of {total} updates ({:.1} MB)",
                    *bytes as f64 / 1e6
                );
            }
            sweep::records::Parked::Skipped(why) => eprintln!("not parked {name}: {why}"),
        }
    }
    eprintln!(
        "sweep {}: {count} unfinished run(s) parked in {}{}",
        plan.name,
        records.display(),
        if count > 0 {
            "; commit them, and the sweep resumes them wherever it is started with these records"
        } else {
            ""
        }
    );
    Ok(())
}

/// One run in this process (`--task I`).
fn run_one(
    plan: &Plan,
    index: usize,
    threads: usize,
    checkpoint_every: Option<u64>,
) -> anyhow::Result<()> {
    let run = plan.runs.get(index).ok_or_else(|| {
        UsageError(format!(
            "--task {index}: the sweep has runs 0 to {}",
            plan.runs.len() - 1
        ))
    })?;
    super::set_threads(Some(threads))?;
    eprintln!(
        "run {index}: {} ({} updates) in {}",
        run.name(),
        run.updates,
        run.dir.display()
    );
    match super::on_workers(|| {
        sweep::execute(plan, run, threads, checkpoint_every, &mut |_, _| {})
    })? {
        Some(e) => eprintln!("run {index}: {}", e.headline()),
        None => eprintln!("run {index}: already finished"),
    }
    Ok(())
}

/// Collects the datasets that runs still to do train on and that do not exist yet; an existing
/// file named by path must be there.
fn collect_datasets(plan: &Plan, pending: &[&PlannedRun], threads: usize) -> anyhow::Result<()> {
    let exe = std::env::current_exe().context("locating the tempdata binary")?;
    for d in &plan.datasets {
        let needed = pending.iter().any(|r| r.cfg.dataset == d.path);
        if !needed {
            continue;
        }
        if d.path.exists() {
            if sweep::datasets::check_collected(d)? == sweep::datasets::Reuse::Unchecked {
                eprintln!(
                    "dataset {}: no note of the flags it was collected with ({}), so the sweep \
                     cannot check them against the file's; using it as it is",
                    d.path.display(),
                    d.flags_path().display()
                );
            }
            continue;
        }
        let Some(flags) = &d.collect else {
            return Err(tempdata::data::DataError::Io {
                path: d.path.clone(),
                source: std::io::Error::new(
                    std::io::ErrorKind::NotFound,
                    "the sweep's dataset file does not exist",
                ),
            }
            .into());
        };
        eprintln!(
            "collecting dataset {} ({}) into {}",
            d.name,
            flags.join(" "),
            d.path.display()
        );
        let started = Instant::now();
        let status = Command::new(&exe)
            .arg("collect")
            .args(flags)
            .arg("--threads")
            .arg(threads.to_string())
            .arg("--out")
            .arg(&d.path)
            .status()
            .context("starting tempdata collect")?;
        if !status.success() {
            anyhow::bail!(
                "collecting dataset {} failed ({status}); fix the sweep's dataset.collect flags",
                d.name
            );
        }
        sweep::datasets::record_collected(d)?;
        eprintln!(
            "collected {} in {:.0} s",
            d.name,
            started.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// The progress display: a bar per running job and one for the sweep, on a terminal; plain
/// lines when a run starts or ends otherwise.
struct Display {
    multi: Option<MultiProgress>,
    total: ProgressBar,
}

impl Display {
    fn new(total_updates: u64, done: u64, quiet: bool) -> Display {
        if quiet || !std::io::stderr().is_terminal() {
            return Display {
                multi: None,
                total: ProgressBar::hidden(),
            };
        }
        let multi = MultiProgress::new();
        let total = multi.add(ProgressBar::new(total_updates));
        total.set_style(
            ProgressStyle::with_template(
                "{msg:>24} [{bar:40}] {percent:>3}% of updates (eta {eta})",
            )
            .expect("invariant: template")
            .progress_chars("=> "),
        );
        total.set_position(done);
        total.set_message("sweep");
        Display {
            multi: Some(multi),
            total,
        }
    }

    fn job(&self, run: &PlannedRun) -> ProgressBar {
        match &self.multi {
            Some(m) => {
                let bar = m.insert_before(&self.total, ProgressBar::new(run.updates));
                bar.set_style(
                    ProgressStyle::with_template("{msg:>24} [{bar:40}] {pos}/{len} ({per_sec})")
                        .expect("invariant: template")
                        .progress_chars("=> "),
                );
                bar.set_message(short(&run.name(), 24));
                bar
            }
            None => ProgressBar::hidden(),
        }
    }

    fn line(&self, text: String) {
        match &self.multi {
            Some(m) => {
                let _ = m.println(text);
            }
            None => eprintln!("{text}"),
        }
    }
}

fn short(s: &str, n: usize) -> String {
    let chars: Vec<char> = s.chars().collect();
    if chars.len() <= n {
        s.to_string()
    } else {
        format!(
            "…{}",
            chars[chars.len() - (n - 1)..].iter().collect::<String>()
        )
    }
}

/// The final line of a run: its held-out success rate, or where its log is.
fn outcome_line(plan: &Plan, run: &PlannedRun, log: &Path, secs: f64) -> (bool, String) {
    if sweep::state(plan, run) == RunState::Finished {
        let e: Option<tempdata::eval::EvalSummary> =
            std::fs::read_to_string(run.dir.join("eval.json"))
                .ok()
                .and_then(|t| serde_json::from_str(&t).ok());
        let what = e.map_or("evaluated".to_string(), |e| e.headline());
        (
            true,
            format!("done   {} in {secs:.0} s: {what}", run.name()),
        )
    } else {
        let error = tempdata::sweep::manifest::read(&run.dir.join("manifest.json"))
            .and_then(|m| m.error)
            .unwrap_or_else(|| "stopped".into());
        (
            false,
            format!(
                "FAILED {} after {secs:.0} s: {error} (log: {})",
                run.name(),
                log.display()
            ),
        )
    }
}

fn run_local(
    plan: &Plan,
    pending: &[&PlannedRun],
    jobs: usize,
    threads: usize,
    checkpoint_every: Option<u64>,
    quiet: bool,
    records: Option<&Path>,
) -> anyhow::Result<()> {
    let exe = std::env::current_exe().context("locating the tempdata binary")?;
    let total: u64 = plan.runs.iter().map(|r| r.updates).sum();
    let done_before: u64 = plan
        .runs
        .iter()
        .filter(|r| !pending.iter().any(|p| p.index == r.index))
        .map(|r| r.updates)
        .sum::<u64>()
        + pending.iter().map(|r| sweep::steps_done(r)).sum::<u64>();
    let display = Display::new(total, done_before, quiet);
    display.line(format!(
        "sweep {}: {} of {} runs to do, {jobs} at a time with {threads} thread(s) each, in {}",
        plan.name,
        pending.len(),
        plan.runs.len(),
        plan.out.display()
    ));
    struct Job<'a> {
        run: &'a PlannedRun,
        child: Child,
        bar: ProgressBar,
        started: Instant,
        log: PathBuf,
        base: u64,
    }
    let mut queue = pending.iter().copied();
    let mut running: Vec<Job<'_>> = Vec::new();
    let (mut ok, mut failed) = (0usize, Vec::new());
    let mut finished_updates =
        done_before - pending.iter().map(|r| sweep::steps_done(r)).sum::<u64>();
    loop {
        while running.len() < jobs {
            let Some(run) = queue.next() else { break };
            std::fs::create_dir_all(&run.dir)
                .with_context(|| format!("creating {}", run.dir.display()))?;
            let log = run.dir.join("sweep.log");
            let file = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(&log)
                .with_context(|| format!("opening {}", log.display()))?;
            let child = Command::new(&exe)
                .arg("sweep")
                .arg(&plan.file)
                .arg("--out")
                .arg(&plan.out)
                .arg("--task")
                .arg(run.index.to_string())
                .arg("--plan")
                .arg(plan.fingerprint())
                .arg("--threads")
                .arg(threads.to_string())
                .args(
                    checkpoint_every
                        .map(|n| vec!["--checkpoint-every".to_string(), n.to_string()])
                        .unwrap_or_default(),
                )
                .env("RAYON_NUM_THREADS", threads.to_string())
                .stdin(Stdio::null())
                .stdout(file.try_clone().context("duplicating the log handle")?)
                .stderr(file)
                .spawn()
                .context("starting a sweep run")?;
            let bar = display.job(run);
            let base = sweep::steps_done(run);
            bar.set_position(base);
            display.line(format!(
                "start  {} ({} updates{})",
                run.name(),
                run.updates,
                if base > 0 {
                    format!(", resuming at {base}")
                } else {
                    String::new()
                }
            ));
            running.push(Job {
                run,
                child,
                bar,
                started: Instant::now(),
                log,
                base,
            });
        }
        if running.is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_millis(500));
        let mut live_updates = 0;
        let mut i = 0;
        while i < running.len() {
            let job = &mut running[i];
            match job.child.try_wait().context("waiting for a sweep run")? {
                Some(status) => {
                    let job = running.remove(i);
                    job.bar.finish_and_clear();
                    let (success, line) =
                        outcome_line(plan, job.run, &job.log, job.started.elapsed().as_secs_f64());
                    display.line(line);
                    if success {
                        ok += 1;
                        finished_updates += job.run.updates;
                        save_record(plan, job.run, records)?;
                    } else {
                        failed.push((job.run.name(), exit_kind(status)));
                    }
                }
                None => {
                    let step = sweep::steps_done(job.run).max(job.base);
                    job.bar.set_position(step);
                    live_updates += step;
                    i += 1;
                }
            }
        }
        display.total.set_position(finished_updates + live_updates);
    }
    display.total.finish_and_clear();
    finish(plan, ok, &failed)
}

/// Copies a run that has just finished into the records folder, where there is one.
fn save_record(plan: &Plan, run: &PlannedRun, records: Option<&Path>) -> anyhow::Result<()> {
    match records {
        Some(dir) => sweep::records::save(plan, run, dir)
            .with_context(|| format!("saving the record of {} in {}", run.name(), dir.display())),
        None => Ok(()),
    }
}

/// The kind of failure a run process's exit status reports (`main`'s exit codes read back).
fn exit_kind(status: std::process::ExitStatus) -> ErrorKind {
    match status.code() {
        Some(tempdata::EXIT_USAGE) => ErrorKind::Usage,
        Some(tempdata::EXIT_BAD_INPUT) => ErrorKind::BadInput,
        Some(tempdata::EXIT_SIM) => ErrorKind::Simulator,
        _ => ErrorKind::Internal,
    }
}

/// Ends the sweep; with failed runs, as an error of the worst kind among them (the highest exit
/// status), so a sweep whose runs met bad input exits 3 as one such run does.
fn finish(plan: &Plan, ok: usize, failed: &[(String, ErrorKind)]) -> anyhow::Result<()> {
    let finished = plan
        .runs
        .iter()
        .filter(|r| sweep::state(plan, r) == RunState::Finished)
        .count();
    eprintln!("sweep {}: {ok} runs done now, {finished} of {} finished in all; report: tempdata report {} --out {}", plan.name, plan.runs.len(), plan.out.display(), plan.out.join("report").display());
    let Some(worst) = failed.iter().map(|f| f.1).max_by_key(|k| k.exit_code()) else {
        return Ok(());
    };
    let names: Vec<&str> = failed.iter().map(|f| f.0.as_str()).collect();
    let message = format!(
        "{} run(s) failed: {} (run the sweep again to resume them after fixing the cause)",
        failed.len(),
        names.join(", ")
    );
    Err(tempdata::Failure {
        kind: worst,
        message,
    }
    .into())
}

/// The sweep folder's lock: the one taken already, or taken now.
fn lock_out(
    plan: &Plan,
    taken: Option<tempdata::lock::FolderLock>,
) -> anyhow::Result<tempdata::lock::FolderLock> {
    Ok(match taken {
        Some(lock) => lock,
        None => tempdata::lock::FolderLock::acquire(&plan.out)?,
    })
}

fn run_slurm(
    plan: &Plan,
    pending: &[&PlannedRun],
    args: &SweepArgs,
    jobs: usize,
    out_lock: Option<tempdata::lock::FolderLock>,
) -> anyhow::Result<()> {
    let job = ArrayJob {
        name: plan.name.clone(),
        binary: std::env::current_exe().context("locating the tempdata binary")?,
        sweep_file: plan.file.clone(),
        out: plan.out.clone(),
        tasks: pending.iter().map(|r| r.index).collect(),
        threads: args.threads,
        checkpoint_every: args.checkpoint_every,
        max_parallel: args.jobs,
        plan: plan.fingerprint(),
    };
    // Made first, so a value the script cannot hold is refused before any dataset is collected.
    let script = job.script()?;
    if args.dry_run {
        print!("{script}");
        return Ok(());
    }
    let _lock = lock_out(plan, out_lock)?;
    collect_datasets(plan, pending, jobs * args.threads)?;
    let dir = plan.out.join("slurm");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let path = dir.join(format!("sweep-{stamp}.sbatch"));
    tempdata::fsx::write_bytes(&path, script.as_bytes())?;
    let id = slurm::submit(&path, &args.slurm_args)?;
    eprintln!(
        "sweep {}: submitted job array {id} ({} tasks: {}) from {}",
        plan.name,
        pending.len(),
        slurm::array_ranges(&job.tasks),
        path.display()
    );
    let total: u64 = pending.iter().map(|r| r.updates).sum();
    let display = Display::new(total, 0, args.quiet);
    let mut reported = vec![false; pending.len()];
    let (mut ok, mut failed) = (0usize, Vec::new());
    let started = Instant::now();
    loop {
        let live = slurm::live_tasks(&id)?;
        let mut done_updates = 0;
        for (i, r) in pending.iter().enumerate() {
            let finished = sweep::state(plan, r) == RunState::Finished;
            done_updates += if finished {
                r.updates
            } else {
                sweep::steps_done(r)
            };
            if finished && !reported[i] {
                reported[i] = true;
                ok += 1;
                save_record(plan, r, args.records.as_deref())?;
                display.line(outcome_line(plan, r, &dir, started.elapsed().as_secs_f64()).1);
            }
        }
        display.total.set_position(done_updates);
        if live == 0 {
            break;
        }
        std::thread::sleep(Duration::from_secs(1));
    }
    display.total.finish_and_clear();
    for (i, r) in pending.iter().enumerate() {
        if !reported[i] {
            display.line(
                outcome_line(
                    plan,
                    r,
                    &dir.join(format!("{id}_{}.log", r.index)),
                    started.elapsed().as_secs_f64(),
                )
                .1,
            );
            // Slurm's exit status of the task is not read back: the kind is unknown.
            failed.push((r.name(), ErrorKind::Internal));
        }
    }
    finish(plan, ok, &failed)
}
