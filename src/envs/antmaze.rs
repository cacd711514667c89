//! `antmaze-{umaze,medium,large,ultra}`: the D4RL AntMaze ant (v2) and AntMaze-Ultra (v0).
//!
//! Observation 29 = qpos (15) ++ qvel (14), x-y included, no goal appended (D4RL `eval=True`).
//! Action 8 in [-1, 1], ctrl = 30·a. Maze cells are 4 m; the world origin is the reset cell.
//! Facts: D4RL `d4rl/locomotion/` (`ant.py`, `maze_env.py`, `assets/ant.xml`).

use std::fmt::Write as _;
use std::sync::Arc;

use rand::Rng as _;
use rand_distr::StandardNormal;

use super::layouts;
use super::maze::{Cell, Grid, Maze, MazeFrame};
use super::maze_task::{MazeRobot, MazeTask};
use super::original::{self, ModelInfo, ModelSource};
use super::{Env, EnvError, EnvSpec};
use crate::rng::{self, Rng};
use crate::sim::{Data, Model, SimError};

/// Our ant MJCF; walls are spliced in at the marker.
const ANT_XML: &str = include_str!("../../assets/ant.xml");
const WALL_MARKER: &str = "<!-- MAZE_WALLS -->";
/// D4RL `maze_size_scaling`.
pub const MAZE_SCALE: f64 = 4.0;
/// D4RL `maze_height` (walls are `MAZE_HEIGHT * MAZE_SCALE` = 2 m tall).
const MAZE_HEIGHT: f64 = 0.5;
/// Episode success / termination radius around the target, in metres.
pub const SUCCESS_RADIUS: f64 = 0.5;
/// Env step = 5 physics steps of 0.02 s.
pub const FRAME_SKIP: usize = 5;
/// `NormalizedBoxEnv` maps [-1, 1] onto the motors' [-30, 30].
pub const CTRL_SCALE: f64 = 30.0;

/// The four AntMaze layouts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AntMazeVariant {
    UMaze,
    Medium,
    Large,
    Ultra,
}

impl AntMazeVariant {
    pub const ALL: [AntMazeVariant; 4] = [
        AntMazeVariant::UMaze,
        AntMazeVariant::Medium,
        AntMazeVariant::Large,
        AntMazeVariant::Ultra,
    ];

    pub fn name(self) -> &'static str {
        match self {
            AntMazeVariant::UMaze => "antmaze-umaze",
            AntMazeVariant::Medium => "antmaze-medium",
            AntMazeVariant::Large => "antmaze-large",
            AntMazeVariant::Ultra => "antmaze-ultra",
        }
    }

    /// The data-generation map (several G cells for medium / large / ultra).
    pub fn generation_grid(self) -> Grid {
        layouts::grid(match self {
            AntMazeVariant::UMaze => layouts::ANT_UMAZE,
            AntMazeVariant::Medium => layouts::ANT_MEDIUM,
            AntMazeVariant::Large => layouts::ANT_LARGE,
            AntMazeVariant::Ultra => layouts::ANT_ULTRA,
        })
    }

    /// The evaluation map (`*_TEST`), with the single evaluation goal cell.
    pub fn test_grid(self) -> Grid {
        match self {
            AntMazeVariant::UMaze => layouts::grid(layouts::ANT_UMAZE),
            AntMazeVariant::Medium => layouts::with_single_goal(&self.generation_grid(), (6, 6)),
            AntMazeVariant::Large => layouts::with_single_goal(&self.generation_grid(), (7, 9)),
            AntMazeVariant::Ultra => layouts::grid(layouts::ANT_ULTRA_TEST),
        }
    }

    /// Ultra's maze_env (from TAP) shifts cell coordinates by −S/8 and draws its cell noise
    /// centred; the D4RL mazes use the cell corner.
    fn is_ultra(self) -> bool {
        self == AntMazeVariant::Ultra
    }

    pub fn maze(self) -> Maze {
        let grid = self.test_grid();
        let (r, c) = grid
            .reset_cell()
            .expect("invariant: every AntMaze layout has an R cell");
        Maze {
            grid,
            frame: MazeFrame::Ant {
                scale: MAZE_SCALE,
                torso: [c as f64 * MAZE_SCALE, r as f64 * MAZE_SCALE],
            },
        }
    }

    pub fn max_episode_steps(self) -> usize {
        match self {
            AntMazeVariant::UMaze => 700,
            AntMazeVariant::Medium | AntMazeVariant::Large => 1000,
            AntMazeVariant::Ultra => 2000,
        }
    }

    pub fn spec(self) -> EnvSpec {
        let d4rl = match self {
            AntMazeVariant::Ultra => "antmaze-ultra-diverse-v0".to_string(),
            _ => format!("{}-diverse-v2", self.name()),
        };
        EnvSpec {
            name: self.name().into(),
            d4rl_id: d4rl,
            obs_dim: 29,
            dataset_obs_dim: 29,
            filter_terminals: false,
            act_dim: 8,
            action_low: vec![-1.0; 8],
            action_high: vec![1.0; 8],
            max_episode_steps: self.max_episode_steps(),
            success_radius: SUCCESS_RADIUS,
            terminate_on_success: true,
            control_dt: 0.02 * FRAME_SKIP as f64,
            pixels: None,
        }
    }

    /// D4RL `_rowcol_to_xy`: the cell's corner-based coordinates, optionally with the collection
    /// noise (U[0, S/4) per axis for v2; U[−S/8, S/8) and a −S/8 shift for ultra).
    pub fn rowcol_to_xy(
        self,
        maze: &Maze,
        (r, c): (usize, usize),
        rng: Option<&mut Rng>,
    ) -> [f64; 2] {
        let base = maze.cell_center((r, c));
        let shift = if self.is_ultra() {
            -0.125 * MAZE_SCALE
        } else {
            0.0
        };
        let mut xy = [base[0] + shift, base[1] + shift];
        if let Some(rng) = rng {
            let (lo, hi) = if self.is_ultra() {
                (-0.125 * MAZE_SCALE, 0.125 * MAZE_SCALE)
            } else {
                (0.0, 0.25 * MAZE_SCALE)
            };
            xy[0] += rng.random_range(lo..hi);
            xy[1] += rng.random_range(lo..hi);
        }
        xy
    }

    /// The evaluation target of one episode, as D4RL's goal sampler draws it: the TEST map's G
    /// cell through `_rowcol_to_xy` with noise, plus U[0, S/8) per axis, clipped below at 0.
    pub fn sample_eval_target(self, maze: &Maze, rng: &mut Rng) -> [f64; 2] {
        let cell = maze.grid.goal_cells()[0];
        let xy = self.rowcol_to_xy(maze, cell, Some(rng));
        let extra = [
            rng.random_range(0.0..0.125 * MAZE_SCALE),
            rng.random_range(0.0..0.125 * MAZE_SCALE),
        ];
        [(xy[0] + extra[0]).max(0.0), (xy[1] + extra[1]).max(0.0)]
    }
}

/// The relative goal as D4RL's collector fed it to its policy: direction only, norm 10.
pub fn scaled_direction(rel: [f64; 2]) -> [f32; 2] {
    let n = (rel[0] * rel[0] + rel[1] * rel[1]).sqrt().max(1e-8);
    [(rel[0] / n * 10.0) as f32, (rel[1] / n * 10.0) as f32]
}

/// The controller input from an AntMaze-layout observation (qpos 15 + qvel 14) and a target.
pub fn controller_input(obs29: &[f32], target: [f64; 2]) -> Vec<f32> {
    let rel = [target[0] - obs29[0] as f64, target[1] - obs29[1] as f64];
    let mut x = obs29[2..29].to_vec();
    x.extend(scaled_direction(rel));
    x
}

/// The MJCF of the ant alone on an open floor (no walls): where the low-level walking
/// controller is trained and measured.
pub fn arena_mjcf() -> String {
    ANT_XML
        .replace(WALL_MARKER, "")
        .replace(r#"model="antmaze""#, r#"model="ant-arena""#)
}

/// The MJCF of an AntMaze environment: our ant plus one 4×4×2 m box per wall cell, placed as D4RL
/// `MazeEnv.__init__` places them.
pub fn mjcf(variant: AntMazeVariant) -> String {
    ANT_XML
        .replace(WALL_MARKER, &walls(variant, r#" material="wall""#))
        .replace(
            r#"model="antmaze""#,
            &format!(r#"model="{}""#, variant.name()),
        )
}

/// The maze's wall geoms, one 4×4×2 m box per wall cell (`material`: extra attributes).
fn walls(variant: AntMazeVariant, material: &str) -> String {
    let maze = variant.maze();
    let mut walls = String::new();
    let half = 0.5 * MAZE_SCALE;
    let z = MAZE_HEIGHT / 2.0 * MAZE_SCALE;
    for (i, j) in maze.grid.cells_where(|c| c == Cell::Wall) {
        let [x, y] = maze.cell_center((i, j));
        let _ = writeln!(
            walls,
            r#"    <geom name="block_{i}_{j}" type="box" pos="{x} {y} {z}" size="{half} {half} {z}" contype="1" conaffinity="1"{material} rgba="0.7 0.5 0.3 1"/>"#
        );
    }
    walls
}

/// The variant's model on `source`, with the file it came from.
pub fn compile_on(
    variant: AntMazeVariant,
    source: ModelSource,
) -> Result<(Arc<Model>, ModelInfo), EnvError> {
    match source {
        ModelSource::Builtin => {
            let xml = mjcf(variant);
            let info = ModelInfo::builtin("ant.xml", &xml);
            Ok((Arc::new(Model::from_xml_str(variant.name(), &xml)?), info))
        }
        ModelSource::D4rl => {
            let assets = original::assets()?;
            let key = format!("{}:{}", variant.name(), assets.package.display());
            original::cached(&key, || {
                let (xml, info) = original::ant_mjcf(&assets, variant.name(), &walls(variant, ""))?;
                Ok((Model::from_xml_str(&info.file, &xml)?, info))
            })
        }
    }
}

/// The D4RL ant: `AntEnv.reset_model`'s start, 30× motor scaling and five physics steps per
/// action.
pub struct AntRobot {
    variant: AntMazeVariant,
    /// Ultra (v0) draws its target once per environment and keeps it; v2 redraws on every reset.
    fixed_goal: Option<[f64; 2]>,
}

/// An AntMaze environment instance.
pub type AntMaze = MazeTask<AntRobot>;

impl MazeRobot for AntRobot {
    const RESET_STREAM: &'static str = "antmaze-reset";

    fn start(&mut self, data: &mut Data, maze: &Maze, rng: &mut Rng) -> Option<[f64; 2]> {
        // D4RL AntEnv.reset_model: qpos0 + U(−0.1, 0.1) on all 15 coordinates (the quaternion is
        // not renormalised, as in the source) and 0.1·N(0, 1) on all 14 velocities.
        for q in data.qpos_mut() {
            *q += rng.random_range(-0.1..0.1);
        }
        for v in data.qvel_mut() {
            *v = 0.1 * rng.sample::<f64, _>(StandardNormal);
        }
        Some(
            self.fixed_goal
                .unwrap_or_else(|| self.variant.sample_eval_target(maze, rng)),
        )
    }

    fn advance(&self, data: &mut Data, action: &[f64]) -> Result<(), SimError> {
        for (c, a) in data.ctrl_mut().iter_mut().zip(action) {
            *c = CTRL_SCALE * a;
        }
        for _ in 0..FRAME_SKIP {
            data.step()?;
        }
        Ok(())
    }

    fn marker(&self, goal: [f64; 2]) -> [f64; 3] {
        [goal[0], goal[1], 0.5]
    }
}

impl MazeTask<AntRobot> {
    /// Compiles the variant's model.
    pub fn compile(variant: AntMazeVariant) -> Result<Model, EnvError> {
        Ok(Model::from_xml_str(variant.name(), &mjcf(variant))?)
    }

    /// An instance on a model from [`AntMaze::compile`].
    pub fn new(variant: AntMazeVariant, model: Arc<Model>) -> Result<AntMaze, EnvError> {
        let maze = variant.maze();
        // D4RL ultra draws its target once in the constructor from numpy's global RNG; we draw it
        // from a fixed stream so every process (and every parallel worker) sees the same target.
        let fixed_goal = variant.is_ultra().then(|| {
            variant.sample_eval_target(&maze, &mut rng::stream(0, "antmaze-ultra-target", 0))
        });
        let goal = fixed_goal.unwrap_or_else(|| maze.cell_center(maze.grid.goal_cells()[0]));
        MazeTask::with_robot(
            AntRobot {
                variant,
                fixed_goal,
            },
            variant.spec(),
            maze,
            goal,
            model,
        )
    }

    pub fn variant(&self) -> AntMazeVariant {
        self.robot.variant
    }

    /// Starts an episode with the torso moved to `xy` (D4RL's multi-start collection reset).
    pub fn reset_at(&mut self, seed: u64, xy: [f64; 2]) -> Vec<f32> {
        self.reset(seed);
        self.data.qpos_mut()[..2].copy_from_slice(&xy);
        self.data.forward();
        self.observation()
    }
}
