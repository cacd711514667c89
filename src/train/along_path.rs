//! Success against path length: a trained policy evaluated at goals spaced along the maze's
//! shortest path, from the start cell to the benchmark goal. Where a policy reaches the first
//! corridor and not the goal, this says how far along the maze it gets.

use serde::{Deserialize, Serialize};

use super::{evaluate_agent_planned, TrainError};
use crate::agents::Agent;
use crate::envs::EnvFactory;
use crate::eval::plan::Planner;
use crate::eval::EvalOptions;

/// The evaluations along one maze's shortest path (a run's `path-eval.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PathEval {
    pub env: String,
    pub episodes: usize,
    pub seed: u64,
    /// The start cell and the benchmark goal's cell (row, column).
    pub start: [usize; 2],
    pub goal: [usize; 2],
    pub points: Vec<PathPoint>,
}

/// One goal along the path and how the policy did toward it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PathPoint {
    /// Steps along the shortest path from the start cell, in cells.
    pub cells_from_start: usize,
    pub cell: [usize; 2],
    /// The x-y every episode aimed at, the cell's centre; none at the last point, where each
    /// episode draws the benchmark's own goal.
    pub goal: Option<[f64; 2]>,
    pub success_rate: f64,
    pub stderr: f64,
    pub mean_final_distance: f64,
}

/// The most goals one call evaluates.
pub const MAX_GOALS: usize = 64;

/// Evaluates `agent` at `goals` goals spaced evenly along the shortest path from the maze's
/// start cell to the cell of its goal, `episodes` episodes of `seed` each. The last is the
/// benchmark goal itself, drawn as the benchmark draws it, so that point repeats the run's plain
/// evaluation. With `plan`, a skill policy is steered by test-time planning (`eval::plan`).
pub fn evaluate(
    agent: &dyn Agent,
    plan: Option<&Planner>,
    factory: &EnvFactory,
    reference: &[f32],
    goals: usize,
    episodes: usize,
    seed: u64,
) -> Result<PathEval, TrainError> {
    let name = factory.spec().name.clone();
    if !(1..=MAX_GOALS).contains(&goals) {
        return Err(TrainError::Config(format!(
            "success along the path: give 1 to {MAX_GOALS} goals, not {goals}"
        )));
    }
    let env = factory.make_maze().map_err(|_| {
        TrainError::Config(format!(
            "success along the path is for the mazes; {name} has no maze"
        ))
    })?;
    // On a maze with evaluation tasks (OGBench's), the path is task 1's, from its start.
    let task = (factory.task_count() > 0).then_some(1);
    let mut env = env;
    env.set_task(task)?;
    let maze = env.maze().clone();
    let start = maze.grid.reset_cell().ok_or_else(|| {
        TrainError::Config(format!(
            "success along the path needs a fixed start cell; {name} starts its episodes anywhere in the maze"
        ))
    })?;
    let unreachable =
        || TrainError::Config(format!("{name}: no path from the start cell to the goal"));
    let goal = maze.cell_at(env.goal_xy()).ok_or_else(unreachable)?;
    let cells = maze
        .grid
        .shortest_path(start, goal)
        .ok_or_else(unreachable)?;
    let last = cells.len() - 1;
    let mut picks: Vec<usize> = (1..=goals).map(|i| (i * last).div_ceil(goals)).collect();
    picks.dedup();
    let mut points = Vec::new();
    for at in picks {
        let cell = cells[at];
        let aim = (at != last).then(|| maze.cell_center(cell));
        let options = EvalOptions {
            goal: aim,
            task,
            ..EvalOptions::new(episodes, seed)
        };
        let (s, _) = evaluate_agent_planned(agent, plan, factory, reference, &options)?;
        points.push(PathPoint {
            cells_from_start: at,
            cell: [cell.0, cell.1],
            goal: aim,
            success_rate: s.success_rate,
            stderr: s.stderr,
            mean_final_distance: s.mean_final_distance,
        });
    }
    Ok(PathEval {
        env: name,
        episodes,
        seed,
        start: [start.0, start.1],
        goal: [goal.0, goal.1],
        points,
    })
}
