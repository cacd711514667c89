//! `tempdata eval`: evaluate a trained run's policy in the simulator, optionally with videos.

use std::path::PathBuf;

use candle_core::Device;
use clap::Args;

use tempdata::data::Matrix;
use tempdata::envs::kitchen::Element;
use tempdata::envs::{self, EnvFactory};
use tempdata::eval::plan::{PlanSettings, Planner};
use tempdata::eval::EvalOptions;
use tempdata::render;
use tempdata::train::{self, RunDir};

use super::render::{clips_from_recordings, VideoArgs};
use super::UsageError;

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
    /// Overwrite eval.json even when it holds an evaluation of more episodes than this one.
    #[arg(long)]
    replace: bool,
    /// Aim every episode at this x-y (e.g. `4,0`) instead of the environment's goal; the
    /// summary is then not written to the run's eval.json.
    #[arg(long, value_parser = parse_xy)]
    goal: Option<[f64; 2]>,
    /// OGBench's mazes: evaluate task N (1-5) only. Without it, an OGBench maze is evaluated as
    /// OGBench does: `--episodes` episodes of each of its five tasks, reported per task and
    /// together. A single task's summary is not written to eval.json.
    #[arg(long, value_name = "N")]
    task: Option<usize>,
    /// Kitchen: give every episode the goal of this one task element (microwave, kettle,
    /// bottom-burner, top-burner, light-switch, slide-cabinet, hinge-cabinet), with the robot at
    /// the dataset's first pose and every other object as the reset leaves it. Subtasks completed
    /// still count the task's four elements. The summary is then not written to eval.json.
    #[arg(long, value_parser = parse_element)]
    element: Option<Element>,
    /// Mazes: evaluate at K goals spaced along the maze's shortest path, from the start cell to
    /// the benchmark goal (the last one), and report success against path length. Saved as the
    /// run's path-eval.json (never as eval.json), except on a sweep's run, whose own held-out
    /// path evaluation only its sweep's goals, episodes and seed replace.
    #[arg(long, value_name = "K", conflicts_with_all = ["goal", "element", "video"])]
    along_path: Option<usize>,
    /// Steer the skill policy (TempDATA's, HILP's) by test-time planning as HILP-Plan does: N
    /// midpoint refinements toward the state, through dataset states (`--plan 3` is HILP's
    /// setting). An evaluation option, not the method: nothing is written to the run's
    /// eval.json or path-eval.json.
    #[arg(long, value_name = "N")]
    plan: Option<usize>,
    /// With --plan: dataset states drawn (with the evaluation seed) as candidate waypoints.
    #[arg(long, value_name = "N", default_value_t = 50_000, requires = "plan")]
    plan_states: usize,
    /// With --plan: candidates averaged into each waypoint.
    #[arg(long, value_name = "N", default_value_t = 50, requires = "plan")]
    plan_neighbours: usize,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    json: bool,
    /// Write one video per evaluated episode into this folder
    /// (`episode-007-success.mp4`; step and outcome are also drawn in the corner).
    #[arg(long)]
    video: Option<PathBuf>,
    /// Evaluate the run's agent as its training started (same config and seed, no update), not
    /// its checkpoint: the untrained floor to compare a run with. Not written to eval.json.
    #[arg(long)]
    untrained: bool,
    /// With --video: only the first N episodes.
    #[arg(long)]
    video_episodes: Option<usize>,
    #[command(flatten)]
    look: VideoArgs,
}

pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    if !(1..=100_000).contains(&args.episodes) {
        return Err(
            UsageError(format!("--episodes {}: must be 1 to 100000", args.episodes)).into(),
        );
    }
    let run = RunDir(args.run.clone());
    let (cfg, agent, data, step) = if args.untrained {
        let (cfg, agent, data) = train::load_run_untrained(&run, &Device::Cpu)?;
        (cfg, agent, data, 0)
    } else {
        train::load_run(&run, &Device::Cpu)?
    };
    let factory = EnvFactory::new(&cfg.env)?;
    let planner = match args.plan {
        None => None,
        Some(recursions) => {
            if agent.skill_policy().is_none() {
                return Err(UsageError(format!(
                    "--plan steers a skill policy (TempDATA with its skill policy, HILP); this run's {} agent has none",
                    cfg.agent.name()
                ))
                .into());
            }
            let settings = PlanSettings {
                recursions,
                states: args.plan_states,
                neighbours: args.plan_neighbours,
            };
            let planner = Planner::for_agent(agent.as_ref(), &data.dataset, settings, args.seed)?;
            Some(planner)
        }
    };
    let planned = match &planner {
        None => String::new(),
        Some(p) => {
            let s = p.settings();
            format!(
                ", planning {} recursions over {} states, {} neighbours",
                s.recursions, s.states, s.neighbours
            )
        }
    };
    if let Some(t) = args.task {
        envs::check_task(&factory.spec().name, t, factory.task_count())?;
        if args.element.is_some() {
            return Err(UsageError(
                "--task is for OGBench's mazes, --element for the kitchen".into(),
            )
            .into());
        }
    }
    if let Some(k) = args.along_path {
        let path = train::along_path::evaluate(
            agent.as_ref(),
            planner.as_ref(),
            &factory,
            &data.reference,
            k,
            args.episodes,
            args.seed,
        )?;
        let text = serde_json::to_string_pretty(&path)?;
        // A sweep run's path-eval.json is part of its held-out result, as eval.json is.
        let sweeps = tempdata::sweep::manifest::read(&run.0.join("manifest.json"))
            .map(|m| m.eval)
            .filter(|e| e.along_path.is_some());
        match sweeps {
            _ if args.untrained || planner.is_some() => {}
            Some(e)
                if (e.episodes, e.seed, e.along_path) != (args.episodes, args.seed, Some(k)) =>
            {
                eprintln!(
                    "not saved: path-eval.json keeps the sweep's held-out evaluation ({} goals, {} episodes, seed {})",
                    e.along_path.unwrap_or(0),
                    e.episodes,
                    e.seed
                )
            }
            _ => tempdata::fsx::write_bytes(&run.0.join("path-eval.json"), text.as_bytes())?,
        }
        if args.json {
            println!("{text}");
        } else {
            println!(
                "{} ({} after {step} updates{planned}), {} episodes of seed {} per goal, along the shortest path:",
                cfg.env,
                cfg.agent.name(),
                args.episodes,
                args.seed
            );
            println!(
                "{:>5}  {:>8}  {:>16}  {:>8}  {:>14}",
                "cells", "cell", "goal x,y", "success", "final distance"
            );
            for p in &path.points {
                println!(
                    "{:>5}  {:>8}  {:>16}  {:>7.1}%  {:>14.2}",
                    p.cells_from_start,
                    format!("({}, {})", p.cell[0], p.cell[1]),
                    p.goal.map_or("the benchmark's".to_string(), |g| format!(
                        "{:.2}, {:.2}",
                        g[0], g[1]
                    )),
                    100.0 * p.success_rate,
                    p.mean_final_distance
                );
            }
        }
        return Ok(());
    }
    let record = if args.video.is_some() {
        args.video_episodes
            .unwrap_or(args.episodes)
            .min(args.episodes)
    } else {
        0
    };
    let opts = args.look.options(&factory)?;
    let options = EvalOptions {
        record,
        goal: args.goal,
        task: args.task,
        ..EvalOptions::new(args.episodes, args.seed)
    };
    let (summary, recordings) = match args.element {
        None => train::evaluate_agent_planned(
            agent.as_ref(),
            planner.as_ref(),
            &factory,
            &data.reference,
            &options,
        )?,
        Some(element) => {
            if !factory.spec().name.contains("kitchen") {
                return Err(UsageError(format!(
                    "--element is for the kitchen; {} has no task elements",
                    factory.spec().name
                ))
                .into());
            }
            let state_goal = element.alone_goal(Some(&data.reference));
            // On the pixel benchmark the goal is that state rendered.
            let goal = factory.make()?.view_of(&state_goal)?;
            let mut act = tempdata::eval::plan::agent_policy(agent.as_ref(), planner.as_ref())?;
            let mut policy = |obs: &Matrix, _: &Matrix| {
                let goals = Matrix::new(obs.rows, goal.len(), goal.repeat(obs.rows));
                act(obs, &goals)
            };
            tempdata::eval::evaluate_recorded(
                &factory,
                &mut policy,
                Some(&data.reference),
                &EvalOptions {
                    record,
                    ..EvalOptions::new(args.episodes, args.seed)
                },
            )?
        }
    };
    let text = serde_json::to_string_pretty(&summary)?;
    let saved_as_held = args.goal.is_none()
        && args.element.is_none()
        && args.task.is_none()
        && !args.untrained
        && planner.is_none();
    if saved_as_held {
        // A sweep run's eval.json is its held-out result, which reports read: only the sweep's
        // own evaluation plan may replace it.
        let held = std::fs::read_to_string(run.eval())
            .ok()
            .and_then(|t| serde_json::from_str::<tempdata::eval::EvalSummary>(&t).ok());
        match (
            tempdata::sweep::manifest::read(&run.0.join("manifest.json")),
            held,
        ) {
            (Some(m), _) if (m.eval.episodes, m.eval.seed) != (args.episodes, args.seed) => {
                eprintln!("not saved: eval.json keeps the sweep's held-out evaluation ({} episodes, seed {})", m.eval.episodes, m.eval.seed)
            }
            // Episodes per task on a maze with tasks: the held file's 5 × 50 is a 50-episode run.
            (_, Some(h))
                if h.episodes / h.per_task.len().max(1) > args.episodes && !args.replace =>
            {
                eprintln!("not saved: eval.json keeps its {}-episode evaluation (--replace overwrites it)", h.episodes)
            }
            _ => tempdata::fsx::write_bytes(&run.eval(), text.as_bytes())?,
        }
    }
    let videos = match &args.video {
        Some(dir) => render::write_clips(&factory, &clips_from_recordings(recordings), dir, &opts)?,
        None => Vec::new(),
    };
    if args.json {
        println!("{text}");
    } else {
        let when = if args.untrained {
            "untrained".to_string()
        } else {
            format!("after {step} updates")
        };
        println!(
            "{} ({} {when}{planned}): {}",
            cfg.env,
            cfg.agent.name(),
            summary.headline()
        );
    }
    if let Some(dir) = &args.video {
        // On stderr so that --json output stays one JSON document.
        eprintln!("wrote {} videos to {}", videos.len(), dir.display());
    }
    Ok(())
}

fn parse_element(text: &str) -> Result<Element, String> {
    Element::parse(text).ok_or_else(|| {
        format!(
            "{text:?}: expected one of {}",
            Element::ALL.map(|e| e.name().replace(' ', "-")).join(", ")
        )
    })
}

/// `x,y` in world units.
fn parse_xy(text: &str) -> Result<[f64; 2], String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    match parts.as_slice() {
        [x, y] => match (x.parse::<f64>(), y.parse::<f64>()) {
            (Ok(x), Ok(y)) if x.is_finite() && y.is_finite() => Ok([x, y]),
            _ => Err(format!("{text:?}: expected two numbers x,y")),
        },
        _ => Err(format!("{text:?}: expected x,y")),
    }
}
