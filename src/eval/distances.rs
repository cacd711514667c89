//! The learned distance over a maze: the agent's `distance` at every point of a quantised grid
//! to one goal, walls left out (the data of the paper's latent-distance figure, which
//! `render::heatmap` draws).

use super::EvalError;
use crate::agents::Agent;
use crate::data::Matrix;
use crate::envs::{Cell, MazeEnv};

/// Distances on a regular grid over one maze.
#[derive(Debug, Clone, PartialEq)]
pub struct DistanceGrid {
    pub goal: [f64; 2],
    /// Sample points per maze cell along each axis.
    pub per_cell: usize,
    /// x (columns) then y (rows) sample coordinates.
    pub xs: Vec<f64>,
    pub ys: Vec<f64>,
    /// `values[iy * xs.len() + ix]`; `None` inside walls.
    pub values: Vec<Option<f32>>,
}

impl DistanceGrid {
    /// The smallest and largest distance on open ground.
    pub fn range(&self) -> (f32, f32) {
        self.values
            .iter()
            .flatten()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            })
    }
}

/// Evaluates `agent.distance` at `per_cell`² points of every cell. Observations are `reference`
/// with x-y replaced (HILP/TempDATA's figure holds the other dimensions at the dataset's first
/// observation); the goal is the environment's goal observation at `goal`.
pub fn distance_grid(
    agent: &dyn Agent,
    env: &mut dyn MazeEnv,
    reference: &[f32],
    goal: [f64; 2],
    per_cell: usize,
) -> Result<DistanceGrid, EvalError> {
    if per_cell == 0 {
        return Err(EvalError::Usage("--per-cell must be at least 1".into()));
    }
    let maze = env.maze().clone();
    env.set_goal_xy(goal)?;
    let goal_obs = env.goal_observation(Some(reference));
    let (lo, hi) = maze.bounds();
    let step = maze.cell_size() / per_cell as f64;
    let axis = |a: f64, b: f64| -> Vec<f64> {
        (0..((b - a) / step).round() as usize)
            .map(|i| a + (i as f64 + 0.5) * step)
            .collect()
    };
    let (xs, ys) = (axis(lo[0], hi[0]), axis(lo[1], hi[1]));
    let mut obs = Matrix::with_cols(reference.len());
    let mut goals = Matrix::with_cols(reference.len());
    let mut open = Vec::with_capacity(xs.len() * ys.len());
    for &y in &ys {
        for &x in &xs {
            let is_open = maze
                .cell_at([x, y])
                .is_some_and(|(r, c)| maze.grid.get(r as i64, c as i64) != Cell::Wall);
            open.push(is_open);
            if is_open {
                let mut o = reference.to_vec();
                o[0] = x as f32;
                o[1] = y as f32;
                obs.push_row(&o);
                goals.push_row(&goal_obs);
            }
        }
    }
    let d = agent
        .distance(&obs, &goals)
        .map_err(|e| EvalError::Policy(e.to_string()))?
        .ok_or_else(|| {
            EvalError::Usage(
                "this agent learns no distance (GCBC has no value function); use a tempdata, gciql or hiql run".into(),
            )
        })?;
    let mut it = d.into_iter();
    let values = open
        .into_iter()
        .map(|o| if o { it.next() } else { None })
        .collect();
    Ok(DistanceGrid {
        goal,
        per_cell,
        xs,
        ys,
        values,
    })
}
