//! Pixel observations: an environment wrapper that renders a small RGB frame of every state (the
//! visual-control setting, 64x64x3 by default), and rendering of whole datasets to pixels.

use rayon::prelude::*;

use super::{camera_for, Camera, Frame, Renderer, View};
use crate::data::{D4rlFile, Pixels};
use crate::envs::{Env, EnvError, EnvFactory, Step};
use crate::sim::RenderError;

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
            return Ok(CameraChoice::Custom(Camera::Fixed { name: name.to_string() }));
        }
        if let Some(nums) = t.strip_prefix("free:") {
            let v: Vec<f64> = nums.split(',').map(|x| x.trim().parse::<f64>().map_err(|_| format!("camera {text:?}: {x:?} is not a number"))).collect::<Result<_, _>>()?;
            if v.len() != 6 {
                return Err(format!("camera {text:?}: free: takes 6 numbers (lookat x,y,z, distance, azimuth, elevation), got {}", v.len()));
            }
            return Ok(CameraChoice::Custom(Camera::Free { lookat: [v[0], v[1], v[2]], distance: v[3], azimuth: v[4], elevation: v[5] }));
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

/// An environment that also returns a rendered frame of every state.
///
/// Not `Send` (it holds a GL context): make one per thread.
pub struct PixelEnv {
    env: Box<dyn Env>,
    renderer: Renderer,
    camera: Camera,
}

impl PixelEnv {
    pub fn new(factory: &EnvFactory, camera: &CameraChoice, side: usize) -> Result<PixelEnv, RenderError> {
        let env = factory.make().map_err(|e| match e {
            EnvError::Sim(s) => RenderError::Sim(s),
            other => unreachable!("EnvFactory::make only fails in the simulator: {other}"),
        })?;
        let camera = camera.camera(env.as_ref());
        let renderer = Renderer::new(factory.model().clone(), side, side)?;
        Ok(PixelEnv { env, renderer, camera })
    }

    /// The wrapped state environment.
    pub fn env(&self) -> &dyn Env {
        self.env.as_ref()
    }

    /// Starts an episode: the state observation and its frame.
    pub fn reset(&mut self, seed: u64) -> Result<(Vec<f32>, Frame), RenderError> {
        let obs = self.env.reset(seed);
        Ok((obs, self.pixels()?))
    }

    /// One step: the state step and the frame after it.
    pub fn step(&mut self, action: &[f32]) -> Result<(Step, Frame), EnvError> {
        let step = self.env.step(action)?;
        let frame = self.pixels().map_err(|e| match e {
            RenderError::Sim(s) => EnvError::Sim(s),
            other => panic!("invariant: the renderer was checked at construction ({other})"),
        })?;
        Ok((step, frame))
    }

    /// A frame of the current state.
    pub fn pixels(&mut self) -> Result<Frame, RenderError> {
        let state = self.env.sim_state();
        self.renderer.render(&state, &self.camera, None)
    }

    /// The goal as an image: the robot placed at the goal (the state goal observation, built as
    /// [`Env::goal_observation`] does), rendered with the same camera.
    pub fn goal_pixels(&mut self, reference: Option<&[f32]>) -> Result<Frame, RenderError> {
        let goal_obs = self.env.goal_observation(reference);
        let state = self.env.state_from_observation(&goal_obs).map_err(|e| match e {
            EnvError::Sim(s) => RenderError::Sim(s),
            other => panic!("invariant: a goal observation has the env's own shape ({other})"),
        })?;
        self.renderer.render(&state, &self.camera, None)
    }
}

/// How a pixel benchmark turns states into the agents' observations: the env's benchmark camera
/// (`follow`) at `side`×`side`, as f32 rows of `side·side·3` values in 0..=255 (row-major RGB, the
/// dataset `pixels` layout). Each thread renders with its own renderer, made on first use and
/// kept, so the view can be used from parallel env steps.
#[derive(Clone)]
pub struct PixelView {
    model: std::sync::Arc<crate::sim::Model>,
    camera: Camera,
    side: usize,
}

thread_local! {
    /// This thread's renderer, with the model and side it was made for.
    static THREAD_RENDERER: std::cell::RefCell<Option<(usize, usize, Renderer)>> = const { std::cell::RefCell::new(None) };
}

impl PixelView {
    /// The view of a pixel benchmark (`spec.pixels`), or `None` for state environments.
    pub fn of(factory: &EnvFactory) -> Result<Option<PixelView>, EnvError> {
        let Some(side) = factory.spec().pixels else { return Ok(None) };
        let env = factory.make()?;
        Ok(Some(PixelView { model: factory.model().clone(), camera: camera_for(env.as_ref(), View::Follow), side }))
    }

    /// Values per observation row.
    pub fn len(&self) -> usize {
        self.side * self.side * 3
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The image of a simulator state.
    pub fn render(&self, state: &crate::sim::SimState) -> Result<Vec<f32>, EnvError> {
        self.render_state(state).map_err(|e| match e {
            RenderError::Sim(s) => EnvError::Sim(s),
            other => EnvError::Render { why: other.to_string() },
        })
    }

    fn render_state(&self, state: &crate::sim::SimState) -> Result<Vec<f32>, RenderError> {
        let key = std::sync::Arc::as_ptr(&self.model) as usize;
        THREAD_RENDERER.with(|cell| {
            let mut slot = cell.borrow_mut();
            if !matches!(&*slot, Some((k, s, _)) if *k == key && *s == self.side) {
                *slot = Some((key, self.side, Renderer::new(self.model.clone(), self.side, self.side)?));
            }
            let (_, _, r) = slot.as_mut().expect("invariant: set above");
            Ok(r.render(state, &self.camera, None)?.rgb.iter().map(|&v| v as f32).collect())
        })
    }

    /// The image of the env's current state.
    pub fn observe(&self, env: &dyn Env) -> Result<Vec<f32>, EnvError> {
        self.render(&env.sim_state())
    }

    /// The goal image: the env's goal observation set as the state (zero velocities) and rendered.
    pub fn goal(&self, env: &dyn Env, reference: Option<&[f32]>) -> Result<Vec<f32>, EnvError> {
        let state = env.state_from_observation(&env.goal_observation(reference))?;
        self.render(&state)
    }
}

/// Rows rendered per parallel job (each job makes its own renderer).
const ROWS_PER_JOB: usize = 2048;

/// Renders every observation of `file` (set as the simulator state, goal marker at the row's
/// `infos/goal` when present) to `side` x `side` frames. Output order is row order whatever the
/// thread count.
pub fn render_dataset(factory: &EnvFactory, file: &D4rlFile, camera: &CameraChoice, side: usize, progress: &(dyn Fn(u64) + Sync)) -> anyhow::Result<Pixels> {
    let n = file.len();
    let chunks: Vec<(usize, usize)> = (0..n).step_by(ROWS_PER_JOB).map(|s| (s, (s + ROWS_PER_JOB).min(n))).collect();
    let parts: Vec<Vec<u8>> = chunks
        .par_iter()
        .map(|&(start, end)| -> anyhow::Result<Vec<u8>> {
            let mut env = factory.make()?;
            let cam = camera.camera(env.as_ref());
            let mut r = Renderer::new(factory.model().clone(), side, side)?;
            let mut out = Vec::with_capacity((end - start) * side * side * 3);
            for row in start..end {
                if let (Some(g), Some(maze_env)) = (&file.goals, env.as_maze_mut()) {
                    let goal = g.row(row);
                    // A collection target may sit anywhere; a goal the env refuses just hides the marker.
                    let _ = maze_env.set_goal_xy([goal[0] as f64, goal[1] as f64]);
                }
                let state = env.state_from_observation(file.observations.row(row))?;
                out.extend_from_slice(&r.render(&state, &cam, None)?.rgb);
                if row % 256 == 0 {
                    progress(256);
                }
            }
            Ok(out)
        })
        .collect::<anyhow::Result<_>>()?;
    Ok(Pixels { rows: n, height: side, width: side, data: parts.concat() })
}
