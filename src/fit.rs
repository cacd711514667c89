//! Whether a dataset fits the run that would read it, decided in one place: the environment
//! (observation, action and goal widths, the simulator model its rows and images came from,
//! the images' size), the agent (the goal columns it selects) and the observation type (pixel
//! benchmarks need an encoder, state benchmarks refuse one). `data` is the file format alone;
//! `train` and the `dataset` and `render` commands ask here.

use std::path::Path;

use serde::Serialize;

use crate::agents::TrainConfig;
use crate::data::{provenance, D4rlFile, DataError, Dataset, ModelRecord, PIXELS_KEY};
use crate::envs::kitchen::{Element, KitchenVariant, NQ};
use crate::envs::{EnvFactory, EnvId, EnvSpec, Maze, ModelInfo, ModelSource};

impl<'a> From<&'a ModelInfo> for ModelRecord<'a> {
    fn from(m: &'a ModelInfo) -> ModelRecord<'a> {
        ModelRecord {
            source: &m.source,
            file: &m.file,
            sha256: &m.sha256,
        }
    }
}

/// Checks the file against an environment: observation and action widths, goal width.
/// Action values outside the bounds are not an error (they are clipped when used); see
/// [`actions_out_of_bounds`].
pub fn check_env(file: &D4rlFile, path: &Path, spec: &EnvSpec) -> Result<(), DataError> {
    let mismatch = |what: String| DataError::EnvMismatch {
        path: path.to_path_buf(),
        env: spec.name.clone(),
        what,
    };
    if file.observations.cols != spec.dataset_obs_dim {
        return Err(mismatch(format!(
            "observations have {} columns, the environment's datasets store {}",
            file.observations.cols, spec.dataset_obs_dim
        )));
    }
    if file.actions.cols != spec.act_dim {
        return Err(mismatch(format!(
            "actions have {} columns, the environment takes {}",
            file.actions.cols, spec.act_dim
        )));
    }
    if let Some(g) = &file.goals {
        if g.cols != 2 {
            return Err(mismatch(format!(
                "infos/goal has {} columns, expected 2 (goal x, y)",
                g.cols
            )));
        }
    }
    Ok(())
}

/// Checks the file against the environment a run trains and evaluates in: its widths
/// ([`check_env`]) and the simulator model its rows and images came from.
pub fn check_file(file: &D4rlFile, path: &Path, factory: &EnvFactory) -> Result<(), DataError> {
    check_env(file, path, factory.spec())?;
    check_model(file, path, factory)
}

/// Rows collected in one simulator model follow only its dynamics (the two Kitchen models
/// differ by about 1e-3 rad a step), so a file that records its model is refused for an
/// environment on the other one; on a pixel benchmark the same holds for where its images
/// were rendered. The ant is exempt: D4RL's `ant.xml` with the maze walls and ours step bit
/// for bit alike. Files without the record (D4RL's own) pass, and replaying states
/// (`tempdata render`) does not need the check.
fn check_model(file: &D4rlFile, path: &Path, factory: &EnvFactory) -> Result<(), DataError> {
    model_mismatch(file, path, factory).map_err(|what| DataError::EnvMismatch {
        path: path.to_path_buf(),
        env: factory.spec().name.clone(),
        what,
    })
}

fn model_mismatch(file: &D4rlFile, path: &Path, factory: &EnvFactory) -> Result<(), String> {
    let name = &factory.spec().name;
    let running = factory.source();
    let base = name.strip_suffix(running.suffix()).unwrap_or(name);
    let running_file = factory.model_info().source.as_str();
    // What the file records, if it differs from the running model: its name, and the source
    // that runs it when it is one an environment name can select (`@d4rl`).
    type Recorded<'f> = Option<(&'f str, Option<ModelSource>)>;
    let differs = |model_key: &str| -> Result<Recorded<'_>, String> {
        let Some(recorded) = file.text(model_key) else {
            return Ok(None);
        };
        let source = match recorded {
            "builtin" => Some(ModelSource::Builtin),
            "d4rl" => Some(ModelSource::D4rl),
            // OGBench's own robot files, which only the ogbench-* environments run.
            "ogbench" => None,
            other => {
                return Err(format!(
                    "{model_key} is {other:?}, a simulator model tempdata does not know (builtin, d4rl or ogbench)"
                ))
            }
        };
        Ok((recorded != running_file).then_some((recorded, source)))
    };
    if !matches!(factory.id(), EnvId::Ant(_)) {
        if let Some((recorded, source)) = differs(provenance::MODEL)? {
            let collected_in = file.text(provenance::ENV).unwrap_or("an environment");
            let instead = match source {
                Some(s) => format!("{base}{}", s.suffix()),
                None => collected_in.to_string(),
            };
            return Err(format!(
                "its rows were collected in {collected_in} on the {recorded} model ({}), and {name} runs the {running_file} model: train on {instead} instead (`--env`, or `env` in a sweep file), or collect the data again in {name}",
                provenance::MODEL,
            ));
        }
    }
    if factory.spec().pixels.is_some() && file.pixels.is_some() {
        if let Some((recorded, _)) = differs(provenance::PIXELS_MODEL)? {
            return Err(format!(
                "its images were rendered in {} on the {recorded} model ({}), and {name} sees renders of the {} model: render them again with `tempdata dataset render {} --env {name} --out NEW.hdf5`",
                file.text(provenance::PIXELS_ENV).unwrap_or("an environment"),
                provenance::PIXELS_MODEL,
                running.name(),
                path.display(),
            ));
        }
    }
    Ok(())
}

/// How many action entries lie outside the environment's bounds (beyond 1e-6).
pub fn actions_out_of_bounds(file: &D4rlFile, spec: &EnvSpec) -> usize {
    let cols = file.actions.cols.min(spec.act_dim);
    (0..file.actions.rows)
        .flat_map(|i| (0..cols).map(move |j| (i, j)))
        .filter(|&(i, j)| {
            let a = file.actions.row(i)[j];
            a < spec.action_low[j] - 1e-6 || a > spec.action_high[j] + 1e-6
        })
        .count()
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

/// `dataset info`'s checks of a file against an environment (`path` only labels the
/// mismatch message).
pub fn env_check(
    file: &D4rlFile,
    path: &std::path::Path,
    factory: &EnvFactory,
    maze: Option<&Maze>,
) -> EnvCheck {
    let spec = factory.spec();
    // Only what differs: the caller's message names the file and the environment.
    let mismatch = check_file(file, path, factory).err().map(|e| match e {
        DataError::EnvMismatch { what, .. } => what,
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
    EnvCheck {
        env: spec.name.clone(),
        actions_out_of_bounds: if mismatch.is_none() {
            actions_out_of_bounds(file, spec)
        } else {
            0
        },
        mismatch,
        coverage,
        kitchen,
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

/// A pixel benchmark's dataset holds its images, at the size the environment renders.
pub fn check_images(data: &Dataset, path: &Path, spec: &EnvSpec) -> Result<(), DataError> {
    let Some(side) = spec.pixels else {
        return Ok(());
    };
    match data
        .frames
        .as_ref()
        .map(|f| (f.pixels.height, f.pixels.width))
    {
        None => Err(DataError::EnvMismatch {
            path: path.to_path_buf(),
            env: spec.name.clone(),
            what: format!(
                "the file has no {PIXELS_KEY:?} images, and {} observes {side}x{side} renders: add them with `tempdata dataset render {} --env {} --out FILE`",
                spec.name,
                path.display(),
                spec.name
            ),
        }),
        Some((h, w)) if (h, w) != (side, side) => Err(DataError::Shape {
            path: path.to_path_buf(),
            key: PIXELS_KEY.into(),
            shape: vec![h, w, 3],
            expected: format!("{side}x{side}x3 images for {}", spec.name),
        }),
        Some(_) => Ok(()),
    }
}

/// A pixel benchmark needs an encoder, and a state benchmark refuses one.
pub fn check_observations(cfg: &TrainConfig, spec: &EnvSpec) -> Result<(), String> {
    match (spec.pixels, cfg.encoder) {
        (Some(_), None) => Err(format!(
            "{} observes pixels: set an encoder (encoder = \"impala_small\" or \"conv\")",
            cfg.env
        )),
        (None, Some(e)) => Err(format!(
            "encoder {e:?} is for pixel benchmarks; {} observes states (use encoder = \"none\")",
            cfg.env
        )),
        _ => Ok(()),
    }
}

/// The goal columns the agent selects lie inside the dataset's observations (`obs` columns).
pub fn check_goal_columns(cfg: &TrainConfig, obs: usize) -> Result<(), String> {
    let sections = cfg.agent.sections();
    for (section, key, dims) in [
        ("gciql", "gciql.goal_dims", cfg.gciql.goal_dims),
        ("hiql", "hiql.goal_dims", cfg.hiql.goal_dims),
    ] {
        if sections.contains(&section) && dims > obs {
            return Err(format!(
                "{key} = {dims}, but the dataset's observations have {obs} columns"
            ));
        }
    }
    Ok(())
}
