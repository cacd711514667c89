//! `tempdata train`: train an agent into a run folder, or resume one.

use std::path::PathBuf;

use candle_core::Device;
use clap::Args;

use tempdata::agents::config::Preset;
use tempdata::agents::{AgentKind, TrainConfig};
use tempdata::train::{self, RunDir, TrainOptions};

use super::progress;
use super::run_args::RunArgs;
use super::UsageError;

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Environment (`tempdata envs`); D4RL ids work too.
    #[arg(long, required_unless_present_any = ["resume", "list_presets"])]
    env: Option<String>,
    /// D4RL-format dataset (`tempdata collect` makes one).
    #[arg(long, required_unless_present_any = ["resume", "list_presets"])]
    dataset: Option<PathBuf>,
    /// Agent to train.
    #[arg(long, value_parser = super::choice::<AgentKind>(), default_value = "tempdata")]
    agent: AgentKind,
    /// Starting hyper-parameters: `paper` (the reference values), `quick` (minutes on 2 cores) or
    /// `cpu` (256x2 networks, 60k updates per phase: about an hour per AntMaze run on one core).
    #[arg(long, value_parser = super::choice::<Preset>(), default_value = "quick")]
    preset: Preset,
    /// TOML file with settings on top of the preset (any subset of the keys in config.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    #[arg(long)]
    seed: Option<u64>,
    /// Start anew in an --out folder that already holds a run, deleting its checkpoint and metrics.
    #[arg(long, conflicts_with = "resume")]
    force: bool,
    /// Print every preset file (configs/: per domain, per agent and domain, and the quick/cpu
    /// sizes), each value with its source, and exit.
    #[arg(long, conflicts_with = "resume")]
    list_presets: bool,
    #[command(flatten)]
    run: RunArgs,
}

impl TrainArgs {
    /// Arguments of a default training run (for `quickstart`).
    pub fn new(
        env: &str,
        dataset: PathBuf,
        agent: AgentKind,
        seed: u64,
        out: PathBuf,
    ) -> TrainArgs {
        TrainArgs {
            env: Some(env.into()),
            dataset: Some(dataset),
            agent,
            preset: Preset::Quick,
            config: None,
            seed: Some(seed),
            force: true,
            list_presets: false,
            run: RunArgs {
                out: Some(out),
                ..RunArgs::default()
            },
        }
    }
}

/// Builds the configuration: preset, then the TOML file, then `--set`.
fn resolve(args: &TrainArgs) -> anyhow::Result<TrainConfig> {
    let env = args
        .env
        .clone()
        .expect("invariant: clap requires --env without --resume");
    let mut cfg = TrainConfig::preset(args.preset, args.agent, &env);
    if let Some(path) = &args.config {
        // A configuration file is an input file: missing, not text or not TOML is exit 3.
        let text = std::fs::read_to_string(path)
            .map_err(|e| tempdata::BadInput(format!("--config {}: {e}", path.display())))?;
        let table: toml::Table = toml::from_str(&text)
            .map_err(|e| tempdata::BadInput(format!("--config {}: {e}", path.display())))?;
        cfg.apply_table(&table)
            .map_err(|e| UsageError(format!("{}: {e}", path.display())))?;
    }
    if let Some(o) = args.run.overrides.iter().find(|o| {
        ["env", "dataset", "agent", "seed"].contains(&o.split('=').next().unwrap_or("").trim())
    }) {
        let key = o.split('=').next().unwrap_or("").trim();
        return Err(UsageError(format!("--set {o}: {key} is set by --{key}")).into());
    }
    cfg.apply_overrides(&args.run.overrides)
        .map_err(UsageError)?;
    cfg.env = env;
    cfg.agent = args.agent;
    let dataset = args
        .dataset
        .clone()
        .expect("invariant: clap requires --dataset without --resume");
    cfg.dataset = std::fs::canonicalize(&dataset).unwrap_or(dataset);
    if cfg.dataset.to_str().is_none() {
        return Err(UsageError(format!(
            "--dataset {}: the path is not UTF-8, and config.toml records it as text: rename the file or a folder on its path",
            cfg.dataset.display()
        ))
        .into());
    }
    if let Some(seed) = args.seed {
        cfg.seed = seed;
    }
    cfg.validate().map_err(UsageError)?;
    Ok(cfg)
}

pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    if args.list_presets {
        print!("{}", tempdata::agents::presets::listing());
        return Ok(());
    }
    let (run, cfg, resume) = match &args.run.resume {
        Some(dir) => {
            // A resumed run trains with its own config.toml; settings given now would be ignored.
            let given: Vec<&str> = [
                ("--env", args.env.is_some()),
                ("--dataset", args.dataset.is_some()),
                ("--config", args.config.is_some()),
                ("--seed", args.seed.is_some()),
                ("--set", !args.run.overrides.is_empty()),
            ]
            .into_iter()
            .filter(|(_, g)| *g)
            .map(|(n, _)| n)
            .collect();
            if !given.is_empty() {
                return Err(
                    UsageError(format!("--resume continues {} with its own config.toml; {} cannot apply (start a new run with --out, or edit nothing)", dir.display(), given.join(", "))).into()
                );
            }
            let run = RunDir(dir.clone());
            (run.clone(), run.read_config()?, true)
        }
        None => {
            let out = args
                .run
                .out
                .clone()
                .ok_or_else(|| UsageError("--out RUN_FOLDER is required".into()))?;
            let run = RunDir(out);
            if run.config().exists() && !args.force {
                return Err(UsageError(format!("{} already holds a run: continue it with --resume {0}, or start it anew (deleting its checkpoint and metrics) with --force", run.0.display())).into());
            }
            (run, resolve(&args)?, false)
        }
    };
    // One writer per run folder: a second `train` of the same folder stops here.
    let _lock = tempdata::lock::FolderLock::acquire(run.root())?;
    let bar = progress::bar(0, "train", args.run.quiet);
    let mut last_report = std::time::Instant::now();
    let mut on_progress = |p: train::Progress<'_>| {
        if bar.length() != Some(p.total) {
            bar.set_length(p.total);
        }
        bar.set_position(p.step);
        if last_report.elapsed().as_millis() > 250 {
            let shown: Vec<String> = p
                .metrics
                .iter()
                .filter(|(k, _)| k.ends_with("loss") || k.ends_with("mse") || k.ends_with("nll"))
                .take(3)
                .map(|(k, v)| format!("{k} {v:.3}"))
                .collect();
            bar.set_message(format!("{} {}", p.phase, shown.join(" ")));
            last_report = std::time::Instant::now();
        }
    };
    eprintln!(
        "training {} on {} ({}) into {}",
        cfg.agent.name(),
        cfg.env,
        cfg.dataset.display(),
        run.0.display()
    );
    let outcome = train::train(
        &run,
        &cfg,
        TrainOptions {
            device: Device::Cpu,
            resume,
            stop_after: None,
            checkpoint_every: None,
            skip_final_eval: false,
            progress: &mut on_progress,
        },
    )?;
    bar.finish_and_clear();
    match &outcome.eval {
        Some(e) => eprintln!(
            "{} updates in {:.0} s; {}",
            outcome.steps,
            outcome.wall_s,
            e.headline()
        ),
        None if resume => eprintln!(
            "nothing to do: the run had finished its {} updates and been evaluated ({})",
            outcome.steps,
            run.eval().display()
        ),
        None => {}
    }
    Ok(())
}
