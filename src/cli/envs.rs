//! `tempdata envs`: the environment table.

use clap::Args;
use serde::Serialize;

use tempdata::assets::{D4rlAssets, OgbenchAssets};
use tempdata::envs::{EnvFactory, EnvId, ModelSource};

#[derive(Debug, Args)]
pub struct EnvsArgs {
    /// Print the table as JSON (one object per environment).
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct EnvRow {
    name: String,
    d4rl_id: String,
    obs_dim: usize,
    act_dim: usize,
    action_low: f32,
    action_high: f32,
    max_episode_steps: usize,
    success_radius: f64,
    maze_cells: String,
    /// Pixel benchmarks: the side of the square RGB observations (`obs_dim` is then the state the
    /// images are rendered from).
    pixels: Option<usize>,
    /// The simulator model: `builtin` (tempdata's) or `d4rl` (the original file).
    model: String,
    model_file: String,
}

pub fn run(args: EnvsArgs) -> anyhow::Result<()> {
    let mut rows = Vec::new();
    // The `@d4rl` variants are listed where the original files are found.
    let located = D4rlAssets::locate(None);
    let assets = located.as_ref().ok().and_then(|a| a.clone());
    // OGBench's mazes run on OGBench's own files, listed where they are found.
    let og_located = OgbenchAssets::locate(None);
    let og_assets = og_located.as_ref().ok().and_then(|a| a.clone());
    let mut variants: Vec<(EnvId, ModelSource)> = EnvId::all()
        .into_iter()
        .filter(|id| og_assets.is_some() || !matches!(id, EnvId::Ogbench(_)))
        .map(|id| (id, ModelSource::Builtin))
        .collect();
    if assets.is_some() {
        variants.extend(
            EnvId::all()
                .into_iter()
                .filter(|id| !matches!(id, EnvId::Point(_) | EnvId::Ogbench(_)))
                .map(|id| (id, ModelSource::D4rl)),
        );
    }
    // An original file that does not compile is reported below the table, not fatal to it.
    let mut failed: Option<String> = None;
    for (id, source) in variants {
        let f = match EnvFactory::on(id, source) {
            Ok(f) => f,
            Err(e) if source == ModelSource::D4rl => {
                failed.get_or_insert_with(|| format!("{}@d4rl: {e}", id.name()));
                continue;
            }
            Err(e) => return Err(e.into()),
        };
        let s = f.spec();
        let env = f.make_state()?;
        let maze = env.as_maze().map_or("-".to_string(), |m| {
            format!("{}x{}", m.maze().grid.rows(), m.maze().grid.cols())
        });
        rows.push(EnvRow {
            name: s.name.clone(),
            d4rl_id: s.d4rl_id.clone(),
            obs_dim: s.obs_dim,
            act_dim: s.act_dim,
            action_low: s.action_low[0],
            action_high: s.action_high[0],
            max_episode_steps: s.max_episode_steps,
            success_radius: s.success_radius,
            maze_cells: maze,
            pixels: s.pixels,
            model: f.model_info().source.clone(),
            model_file: f.model_info().file.clone(),
        });
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
        return Ok(());
    }
    println!(
        "{:<28} {:<26} {:>8} {:>4} {:>8} {:>6} {:>7} {:>6}",
        "name", "d4rl id", "obs", "act", "action", "steps", "success", "maze"
    );
    for r in rows {
        println!(
            "{:<28} {:<26} {:>8} {:>4} {:>8} {:>6} {:>7} {:>6}",
            r.name,
            r.d4rl_id,
            r.pixels
                .map_or(r.obs_dim.to_string(), |p| format!("{p}x{p}x3")),
            r.act_dim,
            format!("[{},{}]", r.action_low, r.action_high),
            r.max_episode_steps,
            format!("<={}", r.success_radius),
            r.maze_cells
        );
    }
    if let Some(why) = &failed {
        println!("\nsome original D4RL models do not compile: {why}");
    }
    match assets {
        Some(a) => println!(
            "\nnames ending in @d4rl run on the original D4RL models, from {}",
            a.package.display()
        ),
        None => println!(
            "\nthe original D4RL models (kitchen-*@d4rl, visual-kitchen-*@d4rl, antmaze-*@d4rl) are not here{}: `tempdata assets fetch d4rl`",
            located.err().map_or(String::new(), |e| format!(" ({e})"))
        ),
    }
    match og_assets {
        Some(a) => println!(
            "names starting with ogbench- run on OGBench's own models, from {}",
            a.package.display()
        ),
        None => println!(
            "OGBench's mazes (ogbench-pointmaze-*, ogbench-antmaze-*) need OGBench's models, not here{}: `tempdata assets fetch ogbench`",
            og_located.err().map_or(String::new(), |e| format!(" ({e})"))
        ),
    }
    Ok(())
}
