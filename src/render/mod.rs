//! Pictures of environments and runs: camera presets, episode replays, videos, pixel
//! observations, latent-distance heatmaps and learning curves.
//!
//! The GL work itself is [`crate::sim::Renderer`] (OSMesa + MuJoCo's renderer, all `unsafe` in
//! `sim/`); this module decides what to look at and writes the files.

mod error;
pub mod heatmap;
pub mod pixels;
pub mod plot;
pub mod video;

use std::path::{Path, PathBuf};

use rayon::prelude::*;

use crate::envs::{Env, EnvFactory, Maze};
use crate::sim::SimState;
pub use crate::sim::{Camera, Frame, RenderError, Renderer};
pub use error::FigureError;
pub use video::{read_video, write_video, VideoFormat};

/// Which way a preset camera looks at a maze environment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum View {
    /// The whole maze from above (x to the right, y up, as in the heatmaps).
    Overview,
    /// Following the robot from behind and above.
    Follow,
}

crate::choice::impl_choice!(View {
    Overview => "overview", "the whole maze from above (x to the right, y up, as in the heatmaps)";
    Follow => "follow", "following the robot from behind and above";
});

/// The preset camera of `view` for an environment. The kitchen has no maze: its overview is
/// D4RL's own render pose, and `follow` is the visual benchmark's observation camera.
pub fn camera_for(env: &dyn Env, view: View) -> Camera {
    let Some(maze_env) = env.as_maze() else {
        return match view {
            View::Overview => KITCHEN_OVERVIEW,
            View::Follow => KITCHEN_PIXEL_CAMERA,
        };
    };
    match view {
        View::Overview => overview_camera(maze_env.maze()),
        View::Follow => {
            let body = if env.spec().name.starts_with("antmaze") {
                "torso"
            } else {
                "particle"
            };
            // Steep enough that the maze walls (one cell high for the ant) do not hide the robot.
            let distance = 2.5 * maze_env.maze().cell_size();
            Camera::Tracking {
                body: body.into(),
                distance,
                azimuth: 90.0,
                elevation: -70.0,
            }
        }
    }
}

/// D4RL's kitchen `render('rgb_array')` pose (HILP `dataset_render.py`).
pub const KITCHEN_OVERVIEW: Camera = Camera::Free {
    lookat: [-0.2, 0.5, 2.0],
    distance: 2.2,
    azimuth: 70.0,
    elevation: -35.0,
};
/// The pixel-kitchen observation camera (the environment's own, [`crate::envs::kitchen::PIXEL_CAMERA`]).
pub const KITCHEN_PIXEL_CAMERA: Camera = crate::envs::kitchen::PIXEL_CAMERA;

/// A top-down camera that fits the maze in a square frame.
pub fn overview_camera(maze: &Maze) -> Camera {
    let (lo, hi) = maze.bounds();
    let off = maze.world_offset();
    let centre = [
        (lo[0] + hi[0]) / 2.0 + off[0],
        (lo[1] + hi[1]) / 2.0 + off[1],
        0.0,
    ];
    let extent = (hi[0] - lo[0]).max(hi[1] - lo[1]);
    // MuJoCo's default vertical field of view is 45 degrees: half the extent over tan(22.5°), with
    // 4% margin. Elevation -90 exactly makes the view direction parallel to "up".
    let distance = 1.04 * (extent / 2.0) / (22.5f64).to_radians().tan();
    Camera::Free {
        lookat: centre,
        distance,
        azimuth: 90.0,
        elevation: -89.9,
    }
}

/// Renders a sequence of states (one frame each). `overlay(i)` gives the corner text of frame i.
pub fn render_states(
    factory: &EnvFactory,
    states: &[SimState],
    camera: &Camera,
    size: (usize, usize),
    overlay: &dyn Fn(usize) -> Option<String>,
) -> Result<Vec<Frame>, RenderError> {
    let mut r = Renderer::new(factory.model().clone(), size.0, size.1)?;
    states
        .iter()
        .enumerate()
        .map(|(i, s)| r.render(s, camera, overlay(i).as_deref()))
        .collect()
}

/// Corner text is readable from this frame height up; smaller frames (pixel observations) stay clean.
pub const MIN_OVERLAY_HEIGHT: usize = 160;

/// One episode to turn into a video.
#[derive(Debug, Clone)]
pub struct EpisodeClip {
    /// Index used in the file name.
    pub index: usize,
    pub states: Vec<SimState>,
    /// Success flag per state (the overlay shows when the goal was reached).
    pub success: Vec<bool>,
}

impl EpisodeClip {
    /// `episode-007-success.mp4` / `episode-007-fail.mp4`.
    pub fn file_name(&self, format: VideoFormat) -> String {
        let outcome = if self.success.iter().any(|&s| s) {
            "success"
        } else {
            "fail"
        };
        format!("episode-{:03}-{outcome}.{}", self.index, format.extension())
    }
}

/// Options shared by every video-writing command.
#[derive(Debug, Clone)]
pub struct VideoOptions {
    pub size: (usize, usize),
    pub format: VideoFormat,
    pub fps: f64,
    pub view: View,
}

/// Renders and writes one video per clip into `dir`, clips in parallel (one renderer each).
/// Returns the written paths in clip order.
pub fn write_clips(
    factory: &EnvFactory,
    clips: &[EpisodeClip],
    dir: &Path,
    opts: &VideoOptions,
) -> Result<Vec<PathBuf>, FigureError> {
    let env = factory.make_state()?;
    let camera = camera_for(env.as_ref(), opts.view);
    clips
        .par_iter()
        .map(|clip| -> Result<PathBuf, FigureError> {
            let overlay = |i: usize| -> Option<String> {
                (opts.size.1 >= MIN_OVERLAY_HEIGHT).then(|| {
                    let reached = clip.success[..=i.min(clip.success.len().saturating_sub(1))]
                        .iter()
                        .any(|&s| s);
                    format!(
                        "ep {}  step {}{}",
                        clip.index,
                        i,
                        if reached { "  SUCCESS" } else { "" }
                    )
                })
            };
            let frames = render_states(factory, &clip.states, &camera, opts.size, &overlay)?;
            let path = dir.join(clip.file_name(opts.format));
            write_video(&path, &frames, opts.fps, opts.format)?;
            Ok(path)
        })
        .collect()
}

/// Writes one frame as an 8-bit RGB PNG (temp file, then rename).
pub fn write_png(path: &Path, frame: &Frame) -> Result<(), FigureError> {
    let png_error = |e: png::EncodingError| FigureError::draw(path, e);
    let encode = |tmp: &Path| -> Result<(), FigureError> {
        let file = std::fs::File::create(tmp).map_err(FigureError::io(path))?;
        let mut enc = png::Encoder::new(
            std::io::BufWriter::new(file),
            frame.width as u32,
            frame.height as u32,
        );
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(png_error)?;
        w.write_image_data(&frame.rgb).map_err(png_error)?;
        w.finish().map_err(png_error)
    };
    crate::fsx::write_file(path, encode, FigureError::io(path))
}

/// Real-time playback rate of an environment (1 / control period), at least 1.
pub fn realtime_fps(factory: &EnvFactory) -> f64 {
    (1.0 / factory.spec().control_dt).max(1.0)
}
