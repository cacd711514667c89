//! `tempdata quickstart`: the README's main job on its built-in default. Collects a
//! pointmaze-umaze dataset with the D4RL procedure, trains TempDATA with the quick preset,
//! evaluates it over 50 episodes and prints the success rate.

use std::path::PathBuf;

use clap::Args;

use tempdata::agents::AgentKind;

use super::collect::{self, CollectArgs};
use super::dataset::{self, DatasetCommand, InfoArgs};
use super::train::{self, TrainArgs};

#[derive(Debug, Args)]
pub struct QuickstartArgs {
    /// Folder for the dataset and the run.
    #[arg(long, default_value = "runs/quickstart")]
    out: PathBuf,
    /// Rows to collect.
    #[arg(long, default_value_t = 200_000)]
    steps: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Agent to train.
    #[arg(long, value_parser = super::choice::<AgentKind>(), default_value = "tempdata")]
    agent: AgentKind,
}

pub fn run(args: QuickstartArgs) -> anyhow::Result<()> {
    let file = args.out.join("pointmaze-umaze.hdf5");
    eprintln!(
        "[1/3] collecting {} steps of pointmaze-umaze into {}",
        args.steps,
        file.display()
    );
    collect::run(CollectArgs::new(
        "pointmaze-umaze",
        args.steps,
        args.seed,
        file.clone(),
    ))?;
    eprintln!("[2/3] dataset summary");
    dataset::run(DatasetCommand::Info(InfoArgs::new(
        file.clone(),
        Some("pointmaze-umaze".into()),
    )))?;
    let run_dir = args.out.join(args.agent.name());
    eprintln!(
        "[3/3] training {} (quick preset) and evaluating 50 episodes",
        args.agent.name()
    );
    train::run(TrainArgs::new(
        "pointmaze-umaze",
        file,
        args.agent,
        args.seed,
        run_dir.clone(),
    ))?;
    let summary = std::fs::read_to_string(run_dir.join("eval.json"))?;
    let v: serde_json::Value = serde_json::from_str(&summary)?;
    println!(
        "pointmaze-umaze {}: success rate {:.1}% ± {:.1} over {} episodes (run folder {})",
        args.agent.name(),
        100.0 * v["success_rate"].as_f64().unwrap_or(0.0),
        100.0 * v["stderr"].as_f64().unwrap_or(0.0),
        v["episodes"],
        run_dir.display()
    );
    Ok(())
}
