//! `tempdata render`: watch an environment: a stored trajectory of a dataset, or an episode of
//! random actions, as a video (MP4/GIF) or a still (PNG).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use clap::Args;

use tempdata::data::{D4rlFile, Dataset};
use tempdata::envs::{Env, EnvFactory};
use tempdata::eval::random_policy;
use tempdata::render::pixels::CameraChoice;
use tempdata::render::{self, write_png, EpisodeClip, VideoFormat, VideoOptions, View};
use tempdata::sim::SimState;

use super::UsageError;

/// How videos look; shared by `render` and `eval --video`.
#[derive(Debug, Clone, Args)]
pub struct VideoArgs {
    /// Frame size in pixels, WIDTHxHEIGHT.
    #[arg(long, default_value = "480x480", value_parser = parse_size)]
    pub size: (usize, usize),
    /// Video container: mp4 (H.264) or gif.
    #[arg(long, value_parser = super::choice::<VideoFormat>(), default_value = "mp4")]
    pub format: VideoFormat,
    /// Frames per second (default: real time, 1 / the env's control period).
    #[arg(long)]
    pub fps: Option<f64>,
    /// Camera: overview (whole maze from above), follow (behind the robot).
    #[arg(long, value_parser = super::choice::<View>(), default_value = "overview")]
    pub view: View,
}

impl VideoArgs {
    pub fn options(&self, factory: &EnvFactory) -> anyhow::Result<VideoOptions> {
        let fps = self.fps.unwrap_or_else(|| render::realtime_fps(factory));
        if !(fps.is_finite() && fps > 0.0) {
            return Err(UsageError(format!("--fps {fps}: must be a positive number")).into());
        }
        Ok(VideoOptions {
            size: self.size,
            format: self.format,
            fps,
            view: self.view,
        })
    }
}

/// Parses `WIDTHxHEIGHT` (or one number for a square).
pub fn parse_size(text: &str) -> Result<(usize, usize), String> {
    let bad = || format!("size {text:?}: expected WIDTHxHEIGHT, e.g. 480x480");
    let (w, h) = match text.split_once(['x', 'X']) {
        Some((w, h)) => (
            w.trim().parse().map_err(|_| bad())?,
            h.trim().parse().map_err(|_| bad())?,
        ),
        None => {
            let s = text.trim().parse().map_err(|_| bad())?;
            (s, s)
        }
    };
    if w == 0 || h == 0 || w > 4096 || h > 4096 {
        return Err(format!("size {text:?}: each side must be 1..=4096"));
    }
    Ok((w, h))
}

#[derive(Debug, Args)]
pub struct RenderArgs {
    /// Environment (registry name or D4RL id).
    #[arg(long)]
    env: String,
    /// Replay a trajectory of this D4RL dataset instead of random actions.
    #[arg(long)]
    dataset: Option<PathBuf>,
    /// Which trajectory of the dataset (0-based, split as training splits it).
    #[arg(long, default_value_t = 0)]
    trajectory: usize,
    /// Random-action episode: its seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// At most this many steps (default: the whole trajectory / one episode).
    #[arg(long)]
    steps: Option<usize>,
    /// Output: .mp4 / .gif (video) or .png (the first frame).
    #[arg(long)]
    out: PathBuf,
    /// Camera preset or free:x,y,z,distance,azimuth,elevation / fixed:NAME (overrides --view).
    #[arg(long)]
    camera: Option<String>,
    #[command(flatten)]
    video: VideoArgs,
}

pub fn run(args: RenderArgs) -> anyhow::Result<()> {
    let factory = EnvFactory::new(&args.env)?;
    let mut env = factory.make_state()?;
    let states = match &args.dataset {
        Some(path) => trajectory_states(&factory, env.as_mut(), path, args.trajectory, args.steps)?,
        None => random_states(&factory, env.as_mut(), args.seed, args.steps)?,
    };
    let ext = args
        .out
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let camera = match &args.camera {
        Some(c) => CameraChoice::parse(c)
            .map_err(UsageError)?
            .camera(env.as_ref()),
        None => render::camera_for(env.as_ref(), args.video.view),
    };
    let what = match &args.dataset {
        Some(p) => format!("trajectory {} of {}", args.trajectory, p.display()),
        None => format!("random actions, seed {}", args.seed),
    };
    match ext.as_deref() {
        Some("png") => {
            let frame =
                render::render_states(&factory, &states[..1], &camera, args.video.size, &|_| None)?
                    .remove(0);
            write_png(&args.out, &frame)?;
            println!(
                "wrote {} ({}x{}, first state of {what})",
                args.out.display(),
                frame.width,
                frame.height
            );
        }
        Some(e @ ("mp4" | "gif")) => {
            let mut opts = args.video.options(&factory)?;
            opts.format = if e == "gif" {
                VideoFormat::Gif
            } else {
                VideoFormat::Mp4
            };
            let overlay =
                |i: usize| (opts.size.1 >= render::MIN_OVERLAY_HEIGHT).then(|| format!("step {i}"));
            let frames = render::render_states(&factory, &states, &camera, opts.size, &overlay)?;
            render::write_video(&args.out, &frames, opts.fps, opts.format)?;
            println!(
                "wrote {} ({} frames, {}x{}, {:.0} fps; {what})",
                args.out.display(),
                frames.len(),
                opts.size.0,
                opts.size.1,
                opts.fps
            );
        }
        _ => {
            return Err(UsageError(format!(
                "--out {}: the name must end in .mp4, .gif or .png",
                args.out.display()
            ))
            .into())
        }
    }
    Ok(())
}

fn trajectory_states(
    factory: &EnvFactory,
    env: &mut dyn Env,
    path: &Path,
    index: usize,
    steps: Option<usize>,
) -> anyhow::Result<Vec<SimState>> {
    let file = D4rlFile::read(path)?;
    tempdata::fit::check_env(&file, path, factory.spec())?;
    let data = Dataset::from_d4rl(&file);
    let trajs = data.trajectories();
    let Some(range) = trajs.get(index).cloned() else {
        bail!(UsageError(format!(
            "--trajectory {index}: {} has {} trajectories (0..{})",
            path.display(),
            trajs.len(),
            trajs.len()
        )));
    };
    let end = steps.map_or(range.end, |s| range.end.min(range.start + s));
    let mut states = Vec::with_capacity(end - range.start + 1);
    for i in range.start..end {
        // The marker shows the row's collection target when the file stores one.
        if let (Some(g), Some(maze_env)) =
            (data.goals.as_ref().map(|g| g.row(i)), env.as_maze_mut())
        {
            let _ = maze_env.set_goal_xy([g[0] as f64, g[1] as f64]);
        }
        states.push(
            env.state_from_observation(data.observations.row(i))
                .with_context(|| format!("{} row {i}", path.display()))?,
        );
    }
    states.push(env.state_from_observation(data.next_observations.row(end - 1))?);
    Ok(states)
}

fn random_states(
    factory: &EnvFactory,
    env: &mut dyn Env,
    seed: u64,
    steps: Option<usize>,
) -> anyhow::Result<Vec<SimState>> {
    let mut policy = random_policy(factory, seed);
    let obs = env.reset(seed);
    let mut states = vec![env.sim_state()];
    let limit = steps.unwrap_or(factory.spec().max_episode_steps);
    let mut obs_m = tempdata::data::Matrix::new(1, obs.len(), obs);
    for _ in 0..limit {
        let a = policy(&obs_m, &obs_m).map_err(anyhow::Error::msg)?;
        let s = env.step(a.row(0))?;
        states.push(env.sim_state());
        obs_m = tempdata::data::Matrix::new(1, s.obs.len(), s.obs);
        if s.terminated || s.truncated {
            break;
        }
    }
    Ok(states)
}

/// Clips for `eval --video`: kept here so the eval command stays short.
pub fn clips_from_recordings(recordings: Vec<tempdata::eval::Recording>) -> Vec<EpisodeClip> {
    recordings
        .into_iter()
        .map(|r| EpisodeClip {
            index: r.episode,
            states: r.states,
            success: r.success,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::parse_size;

    #[test]
    fn sizes_parse() {
        assert_eq!(parse_size("64x48").unwrap(), (64, 48));
        assert_eq!(parse_size("128").unwrap(), (128, 128));
        assert!(parse_size("0x4").is_err());
        assert!(parse_size("axb").unwrap_err().contains("axb"));
    }
}
