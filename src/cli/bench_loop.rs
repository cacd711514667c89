//! `tempdata bench loop`: what a whole training run spends besides its updates — rollout
//! additions, evaluations and checkpoints — each timed once, and projected over the run the
//! preset describes, beside the updates themselves.

use std::sync::Arc;
use std::time::Instant;

use clap::Args;
use serde::Serialize;

use tempdata::agents::{self, config::Preset, AgentKind, TempData, TrainConfig};
use tempdata::envs::EnvFactory;

#[derive(Debug, Args)]
pub struct LoopBenchArgs {
    /// The environment evaluated (and whose observation and action sizes the data takes).
    #[arg(long, default_value = "antmaze-umaze")]
    env: String,
    #[arg(long, value_parser = super::choice::<AgentKind>(), default_value = "tempdata")]
    agent: AgentKind,
    #[arg(long, value_parser = super::choice::<Preset>(), default_value = "cpu")]
    preset: Preset,
    /// Rows of the synthetic dataset (a rollout addition rolls out a fraction of them; AntMaze
    /// files hold 1,000,000).
    #[arg(long, default_value_t = 1_000_000)]
    rows: usize,
    /// Timed updates per phase.
    #[arg(long, default_value_t = 100)]
    updates: u64,
    /// Print the results as JSON.
    #[arg(long)]
    json: bool,
}

/// One part of a run: its cost each time, how often the run pays it, and its share.
#[derive(Debug, Serialize)]
struct Part {
    part: String,
    seconds_each: f64,
    count: u64,
    seconds_total: f64,
    percent_of_run: f64,
}

pub fn run(args: LoopBenchArgs) -> anyhow::Result<()> {
    let factory = EnvFactory::new(&args.env)?;
    let spec = factory.spec();
    let cfg = TrainConfig::preset(args.preset, args.agent, &args.env);
    let trajectories = args.rows.div_ceil(500).max(1);
    let data = Arc::new(super::bench_workload::synthetic_dataset(
        spec.obs_dim,
        spec.act_dim,
        trajectories,
    ));
    let reference = data.observations.row(0).to_vec();

    // The updates: each phase's rate, over the steps the preset gives it.
    let mut parts = Vec::new();
    let rates = super::bench_workload::phase_rates(&cfg, data.clone(), args.updates, &|_| true)?;
    let phases = cfg.phases();
    for (phase, rate) in rates {
        let count = phases
            .iter()
            .find(|(name, _)| *name == phase)
            .map_or(0, |(_, n)| *n);
        parts.push(part(&format!("updates: {phase}"), 1.0 / rate, count));
    }
    let agent = agents::build(&cfg, data.clone(), &candle_core::Device::Cpu)?;
    let total = agent.total_steps();

    // A rollout addition, as the schedule makes it (TempDATA only).
    if args.agent == AgentKind::Tempdata {
        let mut td = TempData::new(
            &cfg.run_settings(),
            &cfg.tempdata,
            &cfg.gciql,
            data.clone(),
            &candle_core::Device::Cpu,
        )?;
        let schedule = td.rollout_steps();
        if let Some(&first) = schedule.first() {
            let t = Instant::now();
            let rows = td.add_rollouts(first)?;
            let each = t.elapsed().as_secs_f64();
            parts.push(part(
                &format!("rollout addition ({rows} rows)"),
                each,
                schedule.len() as u64,
            ));
        }
    }

    // An evaluation of the preset's episode count (an untrained policy: full-length episodes,
    // the most an evaluation can cost).
    // The evaluations every `eval_interval` before the end, and the final one.
    let evals = total
        .saturating_sub(1)
        .checked_div(cfg.eval_interval)
        .unwrap_or(0)
        + 1;
    let t = Instant::now();
    tempdata::train::evaluate_agent(
        agent.as_ref(),
        &factory,
        &reference,
        cfg.eval_episodes,
        cfg.seed,
    )?;
    parts.push(part(
        &format!("evaluation ({} episodes)", cfg.eval_episodes),
        t.elapsed().as_secs_f64(),
        evals,
    ));

    // A checkpoint (weights, optimiser state, buffers).
    let dir = tempfile::tempdir()?;
    let t = Instant::now();
    agent.save(dir.path())?;
    parts.push(part(
        "checkpoint",
        t.elapsed().as_secs_f64(),
        total.div_ceil(cfg.checkpoint_interval.max(1)),
    ));

    let run_s: f64 = parts.iter().map(|p| p.seconds_total).sum();
    for p in &mut parts {
        p.percent_of_run = 100.0 * p.seconds_total / run_s;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&parts)?);
        return Ok(());
    }
    println!(
        "{} on {}, preset {}, {} thread(s), {} dataset rows: {total} updates, {:.0} s in all",
        args.agent.name(),
        args.env,
        args.preset.name(),
        rayon::current_num_threads(),
        data.len(),
        run_s
    );
    println!(
        "{:<36} {:>10} {:>8} {:>11} {:>8}",
        "part", "each (s)", "count", "total (s)", "share"
    );
    for p in &parts {
        println!(
            "{:<36} {:>10.4} {:>8} {:>11.1} {:>7.1}%",
            p.part, p.seconds_each, p.count, p.seconds_total, p.percent_of_run
        );
    }
    Ok(())
}

fn part(name: &str, seconds_each: f64, count: u64) -> Part {
    Part {
        part: name.into(),
        seconds_each,
        count,
        seconds_total: seconds_each * count as f64,
        percent_of_run: 0.0,
    }
}
