//! Pixel observations as an environment concern: [`PixelEnv`] wraps a state environment and
//! returns renders from `reset`, `step` and `goal_observation`, as OGBench's `ob_type='pixels'`
//! environments do. [`EnvFactory::make`](super::EnvFactory::make) hands one out for every pixel
//! benchmark (`EnvSpec::pixels`), so evaluation, collection and rendering each have one path.
//!
//! Images are f32 rows of `side·side·3` values in 0..=255 (row-major RGB, top row first: the
//! dataset `pixels` layout). GL contexts are bound to threads, so each thread renders with a
//! renderer of its own, made on first use and kept; environments stay `Send` and can be stepped
//! in parallel.

use std::cell::RefCell;
use std::sync::Arc;

use super::{Env, EnvError, EnvSpec, MazeEnv, Step};
use crate::sim::{Camera, Model, RenderError, Renderer, SimState};

/// How simulator states become images: a model, a camera and a square side.
#[derive(Clone)]
pub struct PixelView {
    model: Arc<Model>,
    camera: Camera,
    side: usize,
}

thread_local! {
    /// This thread's renderer, with the model (by address) and side it was made for. The renderer
    /// holds the model, so the address cannot be reused while the entry lives.
    static THREAD_RENDERER: RefCell<Option<(usize, usize, Renderer)>> = const { RefCell::new(None) };
}

impl PixelView {
    pub fn new(model: Arc<Model>, camera: Camera, side: usize) -> PixelView {
        PixelView {
            model,
            camera,
            side,
        }
    }

    pub fn side(&self) -> usize {
        self.side
    }

    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// Values per image row.
    pub fn len(&self) -> usize {
        self.side * self.side * 3
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The image of a simulator state, as bytes.
    pub fn render_bytes(&self, state: &SimState) -> Result<Vec<u8>, RenderError> {
        let key = Arc::as_ptr(&self.model) as usize;
        THREAD_RENDERER.with(|cell| {
            let mut slot = cell.borrow_mut();
            if !matches!(&*slot, Some((k, s, _)) if *k == key && *s == self.side) {
                *slot = Some((
                    key,
                    self.side,
                    Renderer::new(self.model.clone(), self.side, self.side)?,
                ));
            }
            let (_, _, r) = slot.as_mut().expect("invariant: set above");
            Ok(r.render(state, &self.camera, None)?.rgb)
        })
    }

    /// The image of a simulator state, as the agents' f32 row.
    pub fn render(&self, state: &SimState) -> Result<Vec<f32>, EnvError> {
        let bytes = self.render_bytes(state).map_err(render_error)?;
        Ok(bytes.into_iter().map(f32::from).collect())
    }
}

fn render_error(e: RenderError) -> EnvError {
    match e {
        RenderError::Sim(s) => EnvError::Sim(s),
        other => EnvError::Render {
            why: other.to_string(),
        },
    }
}

/// A state environment seen through a camera: every observation, and the goal, is a render.
///
/// `state_from_observation` still takes a *state* row (what datasets store beside their images),
/// and the simulator state, the distance and the maze view are the wrapped environment's.
pub struct PixelEnv {
    inner: Box<dyn Env>,
    view: PixelView,
    /// A render that failed where the trait cannot return an error (`reset`, `observation`,
    /// `goal_observation`): those return a black image, and the next `step` reports it.
    failed: RefCell<Option<EnvError>>,
}

impl PixelEnv {
    /// Wraps `inner`; renders its reset state once on this thread, so a camera, side or GL
    /// context that cannot work is reported here.
    pub fn new(inner: Box<dyn Env>, view: PixelView) -> Result<PixelEnv, EnvError> {
        view.render(&inner.sim_state())?;
        Ok(PixelEnv {
            inner,
            view,
            failed: RefCell::new(None),
        })
    }

    /// The state environment underneath.
    pub fn state_env(&self) -> &dyn Env {
        self.inner.as_ref()
    }

    pub fn view(&self) -> &PixelView {
        &self.view
    }

    /// A render, or where it failed a black image with the failure kept for the next step.
    fn or_black(&self, image: Result<Vec<f32>, EnvError>) -> Vec<f32> {
        image.unwrap_or_else(|e| {
            self.failed.borrow_mut().get_or_insert(e);
            vec![0.0; self.view.len()]
        })
    }
}

impl Env for PixelEnv {
    fn spec(&self) -> &EnvSpec {
        self.inner.spec()
    }

    fn task_count(&self) -> usize {
        self.inner.task_count()
    }

    fn set_task(&mut self, task: Option<usize>) -> Result<(), EnvError> {
        self.inner.set_task(task)
    }

    fn reset(&mut self, seed: u64) -> Vec<f32> {
        self.inner.reset(seed);
        self.or_black(self.view.render(&self.inner.sim_state()))
    }

    fn step(&mut self, action: &[f32]) -> Result<Step, EnvError> {
        if let Some(e) = self.failed.borrow_mut().take() {
            return Err(e);
        }
        let mut step = self.inner.step(action)?;
        step.obs = self.view.render(&self.inner.sim_state())?;
        Ok(step)
    }

    fn observation(&self) -> Vec<f32> {
        self.or_black(self.view.render(&self.inner.sim_state()))
    }

    /// The wrapped environment's goal observation set as the state (zero velocities) and
    /// rendered with the same camera.
    fn goal_observation(&self, reference: Option<&[f32]>) -> Vec<f32> {
        self.or_black(self.view_of(&self.inner.goal_observation(reference)))
    }

    fn view_of(&self, state_obs: &[f32]) -> Result<Vec<f32>, EnvError> {
        self.view
            .render(&self.inner.state_from_observation(state_obs)?)
    }

    fn goal_distance(&self) -> f64 {
        self.inner.goal_distance()
    }

    fn elapsed_steps(&self) -> usize {
        self.inner.elapsed_steps()
    }

    fn sim_state(&self) -> SimState {
        self.inner.sim_state()
    }

    fn set_sim_state(&mut self, state: &SimState) -> Result<(), EnvError> {
        self.inner.set_sim_state(state)
    }

    fn state_from_observation(&self, obs: &[f32]) -> Result<SimState, EnvError> {
        self.inner.state_from_observation(obs)
    }

    fn as_maze(&self) -> Option<&dyn MazeEnv> {
        self.inner.as_maze()
    }

    fn as_maze_mut(&mut self) -> Option<&mut dyn MazeEnv> {
        self.inner.as_maze_mut()
    }
}
