//! `tempdata bench render`: off-screen frames per second per environment and size, on one
//! thread and on all cores (one renderer per thread), and the video encoders' frames per second.

use std::time::Instant;

use clap::Args;
use rayon::prelude::*;
use serde::Serialize;

use tempdata::envs::EnvFactory;
use tempdata::render::{self, Frame, Renderer, VideoFormat, View};
use tempdata::sim::SimState;

#[derive(Debug, Args)]
pub struct RenderBenchArgs {
    /// Environments to measure.
    #[arg(long, num_args = 1.., default_values_t = ["pointmaze-umaze".to_string(), "antmaze-umaze".to_string()])]
    env: Vec<String>,
    /// Square frame sides to measure.
    #[arg(long, num_args = 1.., default_values_t = [64usize, 480])]
    sizes: Vec<usize>,
    /// Frames per measurement (per thread).
    #[arg(long, default_value_t = 200)]
    frames: usize,
    /// Print the results as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Serialize)]
struct RenderBench {
    env: String,
    what: String,
    size: usize,
    threads: usize,
    frames_per_s: f64,
}

/// States of a short random episode, so frames differ as in a real video.
fn episode_states(factory: &EnvFactory, n: usize) -> anyhow::Result<Vec<SimState>> {
    let mut env = factory.make_state()?;
    let mut policy = tempdata::eval::random_policy(factory, 0);
    let obs = env.reset(0);
    let m = tempdata::data::Matrix::new(1, obs.len(), obs);
    let mut states = Vec::with_capacity(n);
    for _ in 0..n {
        let a = policy(&m, &m).map_err(anyhow::Error::msg)?;
        if env.step(a.row(0))?.truncated {
            env.reset(1);
        }
        states.push(env.sim_state());
    }
    Ok(states)
}

fn render_rate(
    factory: &EnvFactory,
    states: &[SimState],
    side: usize,
) -> anyhow::Result<(f64, Vec<Frame>)> {
    let env = factory.make_state()?;
    let camera = render::camera_for(env.as_ref(), View::Overview);
    let mut r = Renderer::new(factory.model().clone(), side, side)?;
    r.render(&states[0], &camera, None)?; // warm-up: first-frame GL setup
    let t = Instant::now();
    let frames = states
        .iter()
        .map(|s| r.render(s, &camera, None))
        .collect::<Result<Vec<_>, _>>()?;
    Ok((states.len() as f64 / t.elapsed().as_secs_f64(), frames))
}

pub fn run(args: RenderBenchArgs) -> anyhow::Result<()> {
    let cores = rayon::current_num_threads();
    let mut out = Vec::new();
    for name in &args.env {
        let factory = EnvFactory::new(name)?;
        let states = episode_states(&factory, args.frames.max(2))?;
        for &side in &args.sizes {
            let (one, frames) = render_rate(&factory, &states, side)?;
            out.push(RenderBench {
                env: name.clone(),
                what: "render".into(),
                size: side,
                threads: 1,
                frames_per_s: one,
            });
            if cores > 1 {
                let t = Instant::now();
                (0..cores)
                    .into_par_iter()
                    .map(|_| render_rate(&factory, &states, side).map(|_| ()))
                    .collect::<anyhow::Result<()>>()?;
                let all = (cores * states.len()) as f64 / t.elapsed().as_secs_f64();
                out.push(RenderBench {
                    env: name.clone(),
                    what: "render".into(),
                    size: side,
                    threads: cores,
                    frames_per_s: all,
                });
            }
            let dir = tempfile::tempdir()?;
            for format in [VideoFormat::Mp4, VideoFormat::Gif] {
                let t = Instant::now();
                render::write_video(
                    &dir.path().join(format!("b.{}", format.extension())),
                    &frames,
                    30.0,
                    format,
                )?;
                out.push(RenderBench {
                    env: name.clone(),
                    what: format!("encode {}", format.extension()),
                    size: side,
                    threads: 1,
                    frames_per_s: frames.len() as f64 / t.elapsed().as_secs_f64(),
                });
            }
        }
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    println!(
        "{:<18} {:<12} {:>6} {:>7} {:>10}",
        "env", "what", "size", "threads", "frames/s"
    );
    for r in &out {
        println!(
            "{:<18} {:<12} {:>6} {:>7} {:>10.0}",
            r.env, r.what, r.size, r.threads, r.frames_per_s
        );
    }
    Ok(())
}
