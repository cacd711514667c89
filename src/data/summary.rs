//! What `tempdata dataset info` reports: sizes, trajectory lengths, value ranges, and checks
//! against an environment (dimensions, action bounds, maze coverage, kitchen subtasks).

use serde::Serialize;

use super::d4rl::D4rlFile;
use super::dataset::Dataset;
use crate::envs::kitchen::{Element, KitchenVariant, NQ};
use crate::envs::{EnvFactory, EnvId, Maze};

/// A dataset's vital statistics.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Summary {
    pub rows: usize,
    pub transitions: usize,
    pub trajectories: usize,
    pub trajectory_length_min: usize,
    pub trajectory_length_mean: f64,
    pub trajectory_length_max: usize,
    pub obs_dim: usize,
    pub act_dim: usize,
    pub action_min: f32,
    pub action_max: f32,
    pub reward_sum: f64,
    pub reward_nonzero: usize,
    pub terminals: usize,
    pub timeouts: Option<usize>,
    pub has_goals: bool,
    pub has_sim_state: bool,
    /// `[height, width, 3]` of the rendered `pixels`, when the file has them.
    pub pixels: Option<[usize; 3]>,
    pub extra_keys: Vec<String>,
    pub skipped_keys: Vec<String>,
    /// Where tempdata collected the rows: environment, simulator model, its file and digest
    /// (`None` for files tempdata did not collect, such as D4RL's own).
    pub collected_in: Option<CollectedIn>,
    /// Where tempdata rendered the `pixels` images.
    pub rendered_in: Option<RenderedIn>,
    pub env: Option<EnvCheck>,
}

/// The scene a file's images were rendered in.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct RenderedIn {
    pub env: String,
    pub sim_model: String,
    pub sim_model_sha256: String,
}

/// A tempdata-collected file's provenance keys.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct CollectedIn {
    pub env: String,
    pub sim_model: String,
    pub sim_model_file: String,
    pub sim_model_sha256: String,
}

/// Checks of a dataset against one environment.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct EnvCheck {
    pub env: String,
    /// `None` when the widths match; the reason otherwise.
    pub mismatch: Option<String>,
    /// Action entries outside the environment's bounds (clipped when used).
    pub actions_out_of_bounds: usize,
    /// How the data covers the maze (maze environments only).
    #[serde(flatten)]
    pub coverage: Option<MazeCoverage>,
    /// Which subtasks the trajectories end with done (Kitchen only).
    pub kitchen: Option<KitchenCompletion>,
}

/// How many trajectories of a Kitchen file end with each element at its goal (D4RL's 0.3
/// threshold), read from the last row's 30 state values.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct KitchenCompletion {
    pub trajectories: usize,
    /// Per element, in D4RL's order: (name, trajectories ending with it done).
    pub ended_done: Vec<(String, usize)>,
    /// Trajectories ending with all four of the task's elements done.
    pub whole_task: usize,
}

/// How a dataset's observations and targets cover a maze's open cells.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct MazeCoverage {
    pub open_cells: usize,
    /// Open maze cells that some observation lies in.
    pub cells_visited: usize,
    /// Open maze cells that some `infos/goal` target lies in.
    pub cells_targeted: Option<usize>,
    /// Observations whose x-y is inside a wall or outside the maze (should be ~0).
    pub positions_in_walls: usize,
}

impl Summary {
    pub fn new(file: &D4rlFile, data: &Dataset) -> Summary {
        let lens: Vec<usize> = data.trajectories().iter().map(|r| r.len()).collect();
        let (amin, amax) = file
            .actions
            .data
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &a| {
                (lo.min(a), hi.max(a))
            });
        Summary {
            rows: file.len(),
            transitions: data.len(),
            trajectories: lens.len(),
            trajectory_length_min: lens.iter().copied().min().unwrap_or(0),
            trajectory_length_mean: if lens.is_empty() {
                0.0
            } else {
                lens.iter().sum::<usize>() as f64 / lens.len() as f64
            },
            trajectory_length_max: lens.iter().copied().max().unwrap_or(0),
            obs_dim: file.observations.cols,
            act_dim: file.actions.cols,
            action_min: amin,
            action_max: amax,
            reward_sum: file.rewards.iter().map(|&r| r as f64).sum(),
            reward_nonzero: file.rewards.iter().filter(|&&r| r != 0.0).count(),
            terminals: file.terminals.iter().filter(|&&t| t).count(),
            timeouts: file
                .timeouts
                .as_ref()
                .map(|t| t.iter().filter(|&&x| x).count()),
            has_goals: file.goals.is_some(),
            has_sim_state: file.qpos.is_some() && file.qvel.is_some(),
            pixels: file.pixels.as_ref().map(|p| [p.height, p.width, 3]),
            extra_keys: file.extra.iter().map(|x| x.key.clone()).collect(),
            skipped_keys: file.skipped_keys.clone(),
            collected_in: (|| {
                use crate::data::provenance as p;
                Some(CollectedIn {
                    env: file.text(p::ENV)?.into(),
                    sim_model: file.text(p::MODEL)?.into(),
                    sim_model_file: file.text(p::MODEL_FILE)?.into(),
                    sim_model_sha256: file.text(p::MODEL_SHA256)?.into(),
                })
            })(),
            rendered_in: (|| {
                use crate::data::provenance as p;
                Some(RenderedIn {
                    env: file.text(p::PIXELS_ENV)?.into(),
                    sim_model: file.text(p::PIXELS_MODEL)?.into(),
                    sim_model_sha256: file.text(p::PIXELS_MODEL_SHA256)?.into(),
                })
            })(),
            env: None,
        }
    }

    /// Adds the checks against an environment (`path` only labels the mismatch message).
    pub fn check_env(
        &mut self,
        file: &D4rlFile,
        path: &std::path::Path,
        factory: &EnvFactory,
        maze: Option<&Maze>,
    ) {
        let spec = factory.spec();
        // Only what differs: the caller's message names the file and the environment.
        let mismatch = file
            .check_env(path, spec)
            .and_then(|()| file.check_model(path, factory))
            .err()
            .map(|e| match e {
                crate::data::DataError::EnvMismatch { what, .. } => what,
                other => other.to_string(),
            });
        let coverage = maze
            .filter(|_| mismatch.is_none())
            .map(|m| maze_coverage(file, m));
        let kitchen = match factory.id() {
            EnvId::Kitchen(v) | EnvId::VisualKitchen(v) if mismatch.is_none() => {
                Some(kitchen_completion(file, v))
            }
            _ => None,
        };
        self.env = Some(EnvCheck {
            env: spec.name.clone(),
            actions_out_of_bounds: if mismatch.is_none() {
                file.actions_out_of_bounds(spec)
            } else {
                0
            },
            mismatch,
            coverage,
            kitchen,
        });
    }
}

fn kitchen_completion(file: &D4rlFile, variant: KitchenVariant) -> KitchenCompletion {
    let n = file.len();
    let ends: Vec<usize> = (0..n)
        .filter(|&i| {
            i + 1 == n || file.terminals[i] || file.timeouts.as_ref().is_some_and(|t| t[i])
        })
        .collect();
    let finals: Vec<Vec<f64>> = ends
        .iter()
        .map(|&i| {
            file.observations.row(i)[..NQ]
                .iter()
                .map(|&v| v as f64)
                .collect()
        })
        .collect();
    KitchenCompletion {
        trajectories: ends.len(),
        ended_done: Element::ALL
            .iter()
            .map(|e| {
                let done = finals.iter().filter(|q| e.is_complete(q)).count();
                (e.name().to_string(), done)
            })
            .collect(),
        whole_task: finals
            .iter()
            .filter(|q| variant.tasks().iter().all(|e| e.is_complete(q)))
            .count(),
    }
}

fn maze_coverage(file: &D4rlFile, maze: &Maze) -> MazeCoverage {
    let open = maze.grid.open_cells();
    let mut visited = vec![false; maze.grid.rows() * maze.grid.cols()];
    let mut in_walls = 0;
    for i in 0..file.len() {
        let o = file.observations.row(i);
        match maze.cell_at([o[0] as f64, o[1] as f64]) {
            Some((r, c)) if maze.grid.get(r as i64, c as i64).is_open() => {
                visited[r * maze.grid.cols() + c] = true
            }
            _ => in_walls += 1,
        }
    }
    let targeted = file.goals.as_ref().filter(|g| g.cols == 2).map(|g| {
        let mut hit = vec![false; visited.len()];
        for i in 0..g.rows {
            if let Some((r, c)) = maze.cell_at([g.row(i)[0] as f64, g.row(i)[1] as f64]) {
                hit[r * maze.grid.cols() + c] = true;
            }
        }
        open.iter()
            .filter(|&&(r, c)| hit[r * maze.grid.cols() + c])
            .count()
    });
    MazeCoverage {
        open_cells: open.len(),
        cells_visited: open
            .iter()
            .filter(|&&(r, c)| visited[r * maze.grid.cols() + c])
            .count(),
        cells_targeted: targeted,
        positions_in_walls: in_walls,
    }
}
