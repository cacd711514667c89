//! `tempdata eval`: evaluate a trained run's policy in the simulator.

use std::path::PathBuf;

use candle_core::Device;
use clap::Args;

use tempdata::envs::EnvFactory;
use tempdata::train::{self, RunDir};

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Run folder made by `tempdata train`.
    #[arg(long)]
    run: PathBuf,
    /// Episodes (run in parallel across cores).
    #[arg(long, default_value_t = 50)]
    episodes: usize,
    /// Evaluation seed (episode starts and goals).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    let run = RunDir(args.run.clone());
    let (cfg, agent, data, step) = train::load_run(&run, &Device::Cpu)?;
    let factory = EnvFactory::new(&cfg.env)?;
    let summary = train::evaluate_agent(agent.as_ref(), &factory, &data.reference, args.episodes, args.seed)?;
    let text = serde_json::to_string_pretty(&summary)?;
    train::write_atomic(&run.eval(), text.as_bytes())?;
    if args.json {
        println!("{text}");
    } else {
        println!(
            "{} ({} after {} updates): success rate {:.1}% ± {:.1} over {} episodes, mean final distance {:.2}",
            cfg.env,
            cfg.agent.name(),
            step,
            100.0 * summary.success_rate,
            100.0 * summary.stderr,
            summary.episodes,
            summary.mean_final_distance
        );
    }
    Ok(())
}
