//! `tempdata bench env`: environment step throughput beside MuJoCo's bare `mj_step`.
//!
//! Both loops apply the same pre-drawn random actions: the bare loop writes `ctrl` and calls
//! `mj_step` frame-skip times; the env loop calls `Env::step` (validation, clipping, physics,
//! observation, goal check). The overhead is the env loop's time per physics step over the bare
//! loop's, minus one.

use std::time::Instant;

use clap::{Args, Subcommand};
use rand::Rng as _;
use rayon::prelude::*;
use serde::Serialize;

use tempdata::agents::{config::Preset, AgentKind};
use tempdata::envs::EnvFactory;
use tempdata::rng;
use tempdata::sim::Data;

use super::bench_workload;

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Env steps per second for each environment, one core and all cores, beside bare mj_step.
    Env(EnvBenchArgs),
    /// Training updates per second of each agent and phase, at paper and quick sizes.
    Train(TrainBenchArgs),
    /// Off-screen rendering frames per second (64x64 and 480x480) and video encoding speed.
    Render(super::bench_render::RenderBenchArgs),
    /// Pixel encoder images per second, forward and forward+backward, against candle's conv2d.
    Encoder(super::bench_encoder::EncoderBenchArgs),
    /// A whole run's costs besides its updates (rollout additions, evaluations, checkpoints),
    /// each timed once and projected over the preset's run beside the updates.
    Loop(super::bench_loop::LoopBenchArgs),
}

#[derive(Debug, Args)]
pub struct TrainBenchArgs {
    /// Timed updates per measurement (after 2 warm-up updates).
    #[arg(long, default_value_t = 10)]
    updates: u64,
    /// Observation / action sizes of the synthetic dataset (AntMaze: 29 / 8).
    #[arg(long, default_value_t = 29)]
    obs_dim: usize,
    #[arg(long, default_value_t = 8)]
    act_dim: usize,
    /// Agents to measure.
    #[arg(long, value_parser = super::choice::<AgentKind>(), num_args = 1.., default_values = ["tempdata", "hiql", "gciql", "gcbc"])]
    agents: Vec<AgentKind>,
    /// Network sizes to measure.
    #[arg(long, value_parser = super::choice::<Preset>(), num_args = 1.., default_values = ["paper", "quick"])]
    sizes: Vec<Preset>,
    /// Phases to time (`repr`, `model`, `policy`; the one-phase agents' is `policy`); the others
    /// run their two warm-up updates only. Default: all.
    #[arg(long, num_args = 1..)]
    phases: Vec<String>,
    /// Measure on 64×64×3 images with the `visual-kitchen` settings (its encoder, random crops,
    /// batch 256), to size a pixel run; pair with a small `--updates`.
    #[arg(long)]
    pixels: bool,
    /// Print the results as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Serialize)]
struct TrainBench {
    agent: String,
    phase: String,
    size: String,
    hidden: String,
    /// The pixel encoder in front of the networks, if any (named as in config.toml).
    encoder: Option<tempdata::nn::EncoderKind>,
    batch: usize,
    updates_per_s: f64,
}

#[derive(Debug, Args)]
pub struct EnvBenchArgs {
    /// Environments to measure.
    #[arg(long, num_args = 1.., default_values_t = ["pointmaze-umaze".to_string(), "antmaze-umaze".to_string()])]
    env: Vec<String>,
    /// Seconds to run each measurement (each is repeated 3 times; the best is reported).
    #[arg(long, default_value_t = 1.0)]
    seconds: f64,
    /// Print the results as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Serialize)]
struct EnvBench {
    env: String,
    frame_skip: usize,
    threads: usize,
    /// Physics steps per second of the bare loop.
    bare_mj_steps_per_s: f64,
    /// Env steps per second.
    env_steps_per_s: f64,
    /// Physics steps per second inside the env loop.
    env_mj_steps_per_s: f64,
    /// Extra cost of an env step over its bare physics, in percent.
    overhead_percent: f64,
}

pub fn run(cmd: BenchCommand) -> anyhow::Result<()> {
    let args = match cmd {
        BenchCommand::Env(a) => a,
        BenchCommand::Train(a) => return bench_train(a),
        BenchCommand::Render(a) => return super::bench_render::run(a),
        BenchCommand::Encoder(a) => return super::bench_encoder::run(a),
        BenchCommand::Loop(a) => return super::bench_loop::run(a),
    };
    let cores = rayon::current_num_threads();
    let mut results = Vec::new();
    for name in &args.env {
        let factory = EnvFactory::new(name)?;
        for threads in if cores > 1 { vec![1, cores] } else { vec![1] } {
            results.push(measure(&factory, threads, args.seconds)?);
        }
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&results)?);
        return Ok(());
    }
    println!(
        "{:<18} {:>7} {:>5} {:>14} {:>12} {:>14} {:>9}",
        "env", "threads", "skip", "bare mj_step/s", "env step/s", "env mj_step/s", "overhead"
    );
    for r in &results {
        println!(
            "{:<18} {:>7} {:>5} {:>14.0} {:>12.0} {:>14.0} {:>8.1}%",
            r.env,
            r.threads,
            r.frame_skip,
            r.bare_mj_steps_per_s,
            r.env_steps_per_s,
            r.env_mj_steps_per_s,
            r.overhead_percent
        );
    }
    Ok(())
}

fn measure(factory: &EnvFactory, threads: usize, seconds: f64) -> anyhow::Result<EnvBench> {
    let spec = factory.spec().clone();
    let frame_skip = (spec.control_dt / factory.model().timestep()).round() as usize;
    let mut r = rng::stream(0, "bench", 0);
    let actions: Vec<Vec<f32>> = (0..1024)
        .map(|_| {
            (0..spec.act_dim)
                .map(|_| r.random_range(-1.0..1.0))
                .collect()
        })
        .collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    let mut best_bare = 0.0f64;
    let mut best_env = 0.0f64;
    for _ in 0..3 {
        let bare: Vec<f64> = pool.install(|| {
            (0..threads)
                .into_par_iter()
                .map(|_| bare_rate(factory, &actions, frame_skip, seconds))
                .collect::<anyhow::Result<_>>()
        })?;
        let env: Vec<f64> = pool.install(|| {
            (0..threads)
                .into_par_iter()
                .map(|_| env_rate(factory, &actions, seconds))
                .collect::<anyhow::Result<_>>()
        })?;
        best_bare = best_bare.max(bare.iter().sum());
        best_env = best_env.max(env.iter().sum());
    }
    let env_mj = best_env * frame_skip as f64;
    Ok(EnvBench {
        env: spec.name,
        frame_skip,
        threads,
        bare_mj_steps_per_s: best_bare,
        env_steps_per_s: best_env,
        env_mj_steps_per_s: env_mj,
        overhead_percent: 100.0 * (best_bare / env_mj - 1.0),
    })
}

/// Episodes in each measurement loop start from these env reset seeds, in turn.
const RESET_SEEDS: u64 = 16;
/// Env steps per measured episode (both loops replay the same episodes).
const EPISODE_STEPS: usize = 100;

/// Physics steps per second of `ctrl = a·ctrl_hi; mj_step × frame_skip`, replaying the env
/// loop's episodes: same start states, same actions, same episode length.
fn bare_rate(
    factory: &EnvFactory,
    actions: &[Vec<f32>],
    frame_skip: usize,
    seconds: f64,
) -> anyhow::Result<f64> {
    let mut env = factory.make_state()?;
    let starts: Vec<_> = (0..RESET_SEEDS)
        .map(|seed| {
            env.reset(seed);
            env.sim_state()
        })
        .collect();
    let model = factory.model().clone();
    let scale: Vec<f64> = model
        .ctrl_ranges()
        .iter()
        .map(|&(_, hi)| if hi.is_finite() { hi } else { 1.0 })
        .collect();
    let mut data = Data::new(model)?;
    let (mut steps, start) = (0usize, Instant::now());
    let mut episode = 0usize;
    while start.elapsed().as_secs_f64() < seconds {
        data.set_state(&starts[episode % starts.len()])?;
        for a in actions.iter().take(EPISODE_STEPS) {
            for ((c, &x), s) in data.ctrl_mut().iter_mut().zip(a).zip(&scale) {
                *c = x.clamp(-1.0, 1.0) as f64 * s;
            }
            for _ in 0..frame_skip {
                data.step_unchecked();
            }
        }
        steps += EPISODE_STEPS * frame_skip;
        episode += 1;
    }
    Ok(steps as f64 / start.elapsed().as_secs_f64())
}

/// Env steps per second of `Env::step` over the same episodes as [`bare_rate`].
fn env_rate(factory: &EnvFactory, actions: &[Vec<f32>], seconds: f64) -> anyhow::Result<f64> {
    let mut env = factory.make_state()?;
    let (mut steps, start) = (0usize, Instant::now());
    let mut episode = 0u64;
    while start.elapsed().as_secs_f64() < seconds {
        env.reset(episode % RESET_SEEDS);
        for a in actions.iter().take(EPISODE_STEPS) {
            let s = env.step(a)?;
            if s.terminated {
                break;
            }
            steps += 1;
        }
        episode += 1;
    }
    Ok(steps as f64 / start.elapsed().as_secs_f64())
}

fn bench_train(args: TrainBenchArgs) -> anyhow::Result<()> {
    use tempdata::agents::TrainConfig;
    let data = bench_workload::synthetic_dataset(args.obs_dim, args.act_dim, 20);
    let data = std::sync::Arc::new(if args.pixels {
        bench_workload::with_synthetic_pixels(data)
    } else {
        data
    });
    // The pixel presets are the visual kitchen's (encoder, crops, batch 256).
    let env = if args.pixels {
        "visual-kitchen-mixed"
    } else {
        "antmaze-umaze"
    };
    let mut results = Vec::new();
    let timed = |phase: &str| args.phases.is_empty() || args.phases.iter().any(|p| p == phase);
    for &preset in &args.sizes {
        let size = preset.name();
        for &kind in &args.agents {
            let cfg = TrainConfig::preset(preset, kind, env);
            for (phase, rate) in
                bench_workload::phase_rates(&cfg, data.clone(), args.updates, &timed)?
            {
                let hidden = if phase == "policy" && kind != AgentKind::Tempdata {
                    &cfg.actor_hidden
                } else {
                    &cfg.value_hidden
                };
                results.push(TrainBench {
                    agent: kind.name().into(),
                    phase: phase.into(),
                    size: size.into(),
                    hidden: format!("{:?}", hidden),
                    encoder: cfg.encoder,
                    batch: cfg.batch_size,
                    updates_per_s: rate,
                });
            }
        }
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&results)?);
        return Ok(());
    }
    println!(
        "{:<9} {:<7} {:<6} {:<16} {:<12} {:>6} {:>10}",
        "agent", "phase", "size", "hidden", "encoder", "batch", "updates/s"
    );
    for r in &results {
        let encoder = r.encoder.map_or_else(
            || "-".to_string(),
            |e| {
                serde_json::to_value(e)
                    .expect("invariant: a unit enum serialises")
                    .as_str()
                    .unwrap_or("?")
                    .to_string()
            },
        );
        println!(
            "{:<9} {:<7} {:<6} {:<16} {:<12} {:>6} {:>10.2}",
            r.agent, r.phase, r.size, r.hidden, encoder, r.batch, r.updates_per_s
        );
    }
    Ok(())
}
