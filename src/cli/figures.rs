//! `tempdata heatmap` and `tempdata plot`: the figures of a run.

use std::path::PathBuf;

use anyhow::Context;
use candle_core::Device;
use clap::Args;

use tempdata::envs::EnvFactory;
use tempdata::eval::distances::distance_grid;
use tempdata::render::heatmap::{draw_heatmaps, parse_goals};
use tempdata::render::plot::{default_metrics, plot_runs, read_run};
use tempdata::train::{self, RunDir};

use super::UsageError;

#[derive(Debug, Args)]
pub struct HeatmapArgs {
    /// Run folder of a tempdata, gciql or hiql run.
    #[arg(long)]
    run: PathBuf,
    /// Goals as x,y;x,y;... (default: the evaluation goal and the reset cell).
    #[arg(long)]
    goals: Option<String>,
    /// Sample points per maze cell along each axis.
    #[arg(long, default_value_t = 8)]
    per_cell: usize,
    /// Output figure (.png or .svg); default RUN/heatmap.png.
    #[arg(long)]
    out: Option<PathBuf>,
}

pub fn heatmap(args: HeatmapArgs) -> anyhow::Result<()> {
    let run = RunDir(args.run.clone());
    let (cfg, agent, data, step) = train::load_run(&run, &Device::Cpu)?;
    let factory = EnvFactory::new(&cfg.env)?;
    let mut env = factory.make_maze().context("heatmaps draw the maze")?;
    let goals = match &args.goals {
        Some(g) => parse_goals(g).map_err(UsageError)?,
        None => {
            // The evaluation goal, and the open cell farthest from it along the maze.
            let maze = env.maze().clone();
            let goal = env.goal_xy();
            let mut g = vec![goal];
            if let Some(from) = maze.cell_at(goal) {
                let dist = maze.grid.bfs_distances(from);
                let far = maze
                    .grid
                    .open_cells()
                    .into_iter()
                    .max_by_key(|&(r, c)| dist[r * maze.grid.cols() + c].unwrap_or(0));
                g.extend(far.filter(|&c| c != from).map(|c| maze.cell_center(c)));
            }
            g
        }
    };
    let grids = goals
        .iter()
        .map(|&g| {
            distance_grid(
                agent.as_ref(),
                env.as_mut(),
                &data.reference,
                g,
                args.per_cell,
            )
            .with_context(|| format!("goal ({}, {})", g[0], g[1]))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let out = args.out.unwrap_or_else(|| run.0.join("heatmap.png"));
    let title = format!(
        "{} on {}, {step} updates: learned distance to goal (bright = near)",
        cfg.agent.name(),
        cfg.env
    );
    draw_heatmaps(&out, &grids, &title)?;
    println!(
        "wrote {} ({} panels, {} points each)",
        out.display(),
        grids.len(),
        grids[0].values.iter().flatten().count()
    );
    Ok(())
}

#[derive(Debug, Args)]
pub struct PlotArgs {
    /// Run folders; runs with the same agent and env are seeds of one curve.
    #[arg(long, num_args = 1.., required = true)]
    runs: Vec<PathBuf>,
    /// Metrics to plot (default: eval/success_rate and every loss).
    #[arg(long, num_args = 1..)]
    metrics: Vec<String>,
    /// Output stem: writes STEM.png and STEM.svg.
    #[arg(long, default_value = "curves")]
    out: PathBuf,
}

pub fn plot(args: PlotArgs) -> anyhow::Result<()> {
    let runs = args
        .runs
        .iter()
        .map(|r| read_run(r))
        .collect::<Result<Vec<_>, _>>()?;
    let metrics = if args.metrics.is_empty() {
        default_metrics(&runs)
    } else {
        args.metrics.clone()
    };
    for m in &metrics {
        if !runs.iter().any(|r| r.series.contains_key(m)) {
            return Err(UsageError(format!("--metrics {m}: no run logged it")).into());
        }
    }
    let paths = plot_runs(&runs, &metrics, &args.out).context("drawing the learning curves")?;
    println!(
        "wrote {} ({} metrics, {} runs)",
        paths
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
        metrics.len(),
        runs.len()
    );
    Ok(())
}
