//! `tempdata probe`: how well a run's learned distance ranks the maze (Spearman ρ against the
//! shortest-path distance), saved as the run's probe.json for `tempdata report`.

use std::path::PathBuf;

use anyhow::Context;
use candle_core::Device;
use clap::Args;

use tempdata::envs::EnvFactory;
use tempdata::eval::probe::probe_distance;
use tempdata::train::{self, RunDir};

use super::UsageError;

#[derive(Debug, Args)]
pub struct ProbeArgs {
    /// Run folder of a tempdata, gciql or hiql run on a maze.
    #[arg(long)]
    run: PathBuf,
    /// States per maze cell along each axis.
    #[arg(long, default_value_t = 2)]
    per_cell: usize,
    /// Print the result as JSON on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(args: ProbeArgs) -> anyhow::Result<()> {
    if args.per_cell == 0 || args.per_cell > 16 {
        return Err(UsageError(format!("--per-cell {}: expected 1 to 16", args.per_cell)).into());
    }
    let dir = RunDir(args.run.clone());
    let (cfg, agent, data, step) = train::load_run(&dir, &Device::Cpu)?;
    let mut env = EnvFactory::new(&cfg.env)?
        .make_maze()
        .context("the probe ranks maze distances")?;
    let p = probe_distance(agent.as_ref(), env.as_mut(), &data.reference, args.per_cell)?
        .ok_or_else(|| {
            UsageError(format!(
                "{} learns no distance (GCBC has no value function); probe a tempdata, gciql or hiql run",
                cfg.agent.name()
            ))
        })?;
    let text = serde_json::to_string_pretty(&p)?;
    tempdata::fsx::write_bytes(&dir.0.join("probe.json"), text.as_bytes())?;
    if args.json {
        println!("{text}");
    } else {
        println!(
            "{} ({} after {step} updates): learned distance vs shortest path, Spearman ρ {:.3} over all pairs, {:.3} per goal on average; {} of {} goals below 0.5 ({} states)",
            cfg.env,
            cfg.agent.name(),
            p.spearman,
            p.spearman_per_goal,
            p.goals_below_half,
            p.goals,
            p.states
        );
    }
    Ok(())
}
