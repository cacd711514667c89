//! Pixel datasets: every row of a state file rendered to a small RGB image (the visual-control
//! setting, 64x64x3 by default), through the same [`PixelView`] the pixel environments observe
//! with, and the camera choices the commands take.

use rayon::prelude::*;

use super::{camera_for, Camera, FigureError, View};
use crate::data::{D4rlFile, Pixels};
use crate::envs::{Env, EnvFactory, PixelView};

/// The side of the visual benchmarks' square observations.
pub const DEFAULT_PIXEL_SIDE: usize = 64;

/// A camera given on the command line: `overview`, `follow`, `fixed:NAME` or
/// `free:LOOKAT_X,LOOKAT_Y,LOOKAT_Z,DISTANCE,AZIMUTH,ELEVATION`.
#[derive(Debug, Clone, PartialEq)]
pub enum CameraChoice {
    Preset(View),
    Custom(Camera),
}

impl CameraChoice {
    pub fn parse(text: &str) -> Result<CameraChoice, String> {
        let t = text.trim();
        match t {
            "overview" => return Ok(CameraChoice::Preset(View::Overview)),
            "follow" => return Ok(CameraChoice::Preset(View::Follow)),
            _ => {}
        }
        if let Some(name) = t.strip_prefix("fixed:") {
            return Ok(CameraChoice::Custom(Camera::Fixed {
                name: name.to_string(),
            }));
        }
        if let Some(nums) = t.strip_prefix("free:") {
            let v: Vec<f64> = nums
                .split(',')
                .map(|x| {
                    x.trim()
                        .parse::<f64>()
                        .map_err(|_| format!("camera {text:?}: {x:?} is not a number"))
                })
                .collect::<Result<_, _>>()?;
            if v.len() != 6 {
                return Err(format!("camera {text:?}: free: takes 6 numbers (lookat x,y,z, distance, azimuth, elevation), got {}", v.len()));
            }
            return Ok(CameraChoice::Custom(Camera::Free {
                lookat: [v[0], v[1], v[2]],
                distance: v[3],
                azimuth: v[4],
                elevation: v[5],
            }));
        }
        Err(format!("camera {text:?}: expected overview, follow, fixed:NAME or free:x,y,z,distance,azimuth,elevation"))
    }

    /// The concrete camera for an environment.
    pub fn camera(&self, env: &dyn Env) -> Camera {
        match self {
            CameraChoice::Preset(v) => camera_for(env, *v),
            CameraChoice::Custom(c) => c.clone(),
        }
    }
}

/// Rows rendered per parallel job (each job makes its own renderer).
const ROWS_PER_JOB: usize = 2048;

/// Renders every observation of `file` (set as the simulator state, goal marker at the row's
/// `infos/goal` when present) to `side` x `side` frames. Output order is row order whatever the
/// thread count.
pub fn render_dataset(
    factory: &EnvFactory,
    file: &D4rlFile,
    camera: &CameraChoice,
    side: usize,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Pixels, FigureError> {
    let n = file.len();
    let chunks: Vec<(usize, usize)> = (0..n)
        .step_by(ROWS_PER_JOB)
        .map(|s| (s, (s + ROWS_PER_JOB).min(n)))
        .collect();
    let parts: Vec<Vec<u8>> = chunks
        .par_iter()
        .map(|&(start, end)| -> Result<Vec<u8>, FigureError> {
            let mut env = factory.make_state()?;
            let view = PixelView::new(factory.model().clone(), camera.camera(env.as_ref()), side);
            let mut out = Vec::with_capacity((end - start) * view.len());
            for row in start..end {
                if let (Some(g), Some(maze_env)) = (&file.goals, env.as_maze_mut()) {
                    let goal = g.row(row);
                    // A collection target may sit anywhere; a goal the env refuses just hides the marker.
                    let _ = maze_env.set_goal_xy([goal[0] as f64, goal[1] as f64]);
                }
                let state = env.state_from_observation(file.observations.row(row))?;
                out.extend_from_slice(&view.render_bytes(&state)?);
                if row % 256 == 0 {
                    progress(256);
                }
            }
            Ok(out)
        })
        .collect::<Result<_, FigureError>>()?;
    Ok(Pixels {
        rows: n,
        height: side,
        width: side,
        data: parts.concat(),
    })
}
