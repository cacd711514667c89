//! `pointmaze-{umaze,medium,large}`: the D4RL maze2d point mass (`maze2d-*-v1`).
//!
//! A 0.1 m sphere on two slide joints, driven by two force motors (gear 100); observation
//! (x, y, vx, vy) in qpos coordinates, action in [-1, 1]^2. Facts: D4RL `d4rl/pointmaze/maze_model.py`.

use std::fmt::Write as _;
use std::sync::Arc;

use rand::Rng as _;
use rand_distr::StandardNormal;

use super::layouts;
use super::maze::{Cell, Maze, MazeFrame};
use super::maze_task::{MazeRobot, MazeTask};
use super::{EnvError, EnvSpec};
use crate::rng::Rng;
use crate::sim::{Data, Model, SimError};

/// The three maze2d layouts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PointMazeVariant {
    UMaze,
    Medium,
    Large,
}

/// D4RL clips the particle's velocity to ±5 before every step.
const MAX_SPEED: f64 = 5.0;
/// Sparse reward / success radius of maze2d.
const SUCCESS_RADIUS: f64 = 0.5;

impl PointMazeVariant {
    pub const ALL: [PointMazeVariant; 3] = [
        PointMazeVariant::UMaze,
        PointMazeVariant::Medium,
        PointMazeVariant::Large,
    ];

    pub fn name(self) -> &'static str {
        match self {
            PointMazeVariant::UMaze => "pointmaze-umaze",
            PointMazeVariant::Medium => "pointmaze-medium",
            PointMazeVariant::Large => "pointmaze-large",
        }
    }

    fn layout(self) -> &'static str {
        match self {
            PointMazeVariant::UMaze => layouts::POINT_UMAZE,
            PointMazeVariant::Medium => layouts::POINT_MEDIUM,
            PointMazeVariant::Large => layouts::POINT_LARGE,
        }
    }

    /// The maze with its coordinate frame.
    pub fn maze(self) -> Maze {
        Maze {
            grid: layouts::grid(self.layout()),
            frame: MazeFrame::Point,
        }
    }

    /// The D4RL time limit (`maze2d-*-v1`).
    pub fn max_episode_steps(self) -> usize {
        match self {
            PointMazeVariant::UMaze => 300,
            PointMazeVariant::Medium => 600,
            PointMazeVariant::Large => 800,
        }
    }

    pub fn spec(self) -> EnvSpec {
        let d4rl = self.name().replace("pointmaze-", "maze2d-") + "-v1";
        EnvSpec {
            name: self.name().into(),
            d4rl_id: d4rl,
            obs_dim: 4,
            dataset_obs_dim: 4,
            filter_terminals: false,
            act_dim: 2,
            action_low: vec![-1.0; 2],
            action_high: vec![1.0; 2],
            max_episode_steps: self.max_episode_steps(),
            success_radius: SUCCESS_RADIUS,
            terminate_on_success: false,
            control_dt: 0.01,
            pixels: None,
        }
    }
}

/// The MJCF of a maze2d environment, generated from its grid.
pub fn mjcf(variant: PointMazeVariant) -> String {
    let maze = variant.maze();
    let mut walls = String::new();
    for (w, h) in maze.grid.cells_where(|c| c == Cell::Wall) {
        // D4RL places the wall of cell (w, h) at (w + 1, h + 1) and the particle body at (1.2, 1.2).
        let _ = writeln!(
            walls,
            r#"    <geom name="wall_{w}_{h}" type="box" pos="{} {} 0" size="0.5 0.5 0.2" material="wall"/>"#,
            w + 1,
            h + 1
        );
    }
    format!(
        r#"<mujoco model="{name}">
  <compiler angle="radian" coordinate="local" inertiafromgeom="true"/>
  <option timestep="0.01" gravity="0 0 0" iterations="20" integrator="Euler"/>
  <visual><global offwidth="1024" offheight="1024"/><quality shadowsize="0" offsamples="0"/></visual>
  <default>
    <joint damping="1" limited="false"/>
    <geom friction=".5 .1 .1" density="1000" margin="0.002" condim="1" contype="2" conaffinity="1"/>
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".2 .3 .4" rgb2=".1 .15 .2" width="100" height="100"/>
    <material name="floor" texture="grid" texrepeat="20 20"/>
    <material name="wall" rgba=".7 .5 .3 1"/>
  </asset>
  <worldbody>
    <light pos="0 0 10" dir="0 0 -1" directional="true"/>
    <geom name="ground" type="plane" size="40 40 2" pos="0 0 -0.1" contype="1" conaffinity="0" material="floor"/>
{walls}    <body name="particle" pos="1.2 1.2 0">
      <geom name="particle_geom" type="sphere" size="0.1" contype="1" rgba="0.9 0.2 0.2 1"/>
      <joint name="ball_x" type="slide" pos="0 0 0" axis="1 0 0"/>
      <joint name="ball_y" type="slide" pos="0 0 0" axis="0 1 0"/>
    </body>
    <body name="goal_marker" mocap="true" pos="1.2 1.2 0">
      <site name="goal" type="sphere" size="0.1" rgba="0.2 0.9 0.2 0.7"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="force_x" joint="ball_x" ctrllimited="true" ctrlrange="-1 1" gear="100"/>
    <motor name="force_y" joint="ball_y" ctrllimited="true" ctrlrange="-1 1" gear="100"/>
  </actuator>
</mujoco>
"#,
        name = variant.name()
    )
}

/// The maze2d point mass: D4RL's `reset_model` start, its velocity clip and one Euler step per
/// action.
pub struct PointRobot {
    variant: PointMazeVariant,
}

/// A maze2d environment instance.
pub type PointMaze = MazeTask<PointRobot>;

impl MazeRobot for PointRobot {
    const RESET_STREAM: &'static str = "pointmaze-reset";

    fn start(&mut self, data: &mut Data, maze: &Maze, rng: &mut Rng) -> Option<[f64; 2]> {
        // D4RL reset_model: a uniform EMPTY/GOAL cell, ±0.1 position noise, 0.1·N(0,1) velocity.
        let cells = open_locations(maze);
        let cell = cells[rng.random_range(0..cells.len())];
        let xy = [
            cell[0] + rng.random_range(-0.1..0.1),
            cell[1] + rng.random_range(-0.1..0.1),
        ];
        let vel = [
            0.1 * rng.sample::<f64, _>(StandardNormal),
            0.1 * rng.sample::<f64, _>(StandardNormal),
        ];
        data.qpos_mut().copy_from_slice(&xy);
        data.qvel_mut().copy_from_slice(&vel);
        None
    }

    fn advance(&self, data: &mut Data, action: &[f64]) -> Result<(), SimError> {
        for v in data.qvel_mut() {
            *v = v.clamp(-MAX_SPEED, MAX_SPEED);
        }
        data.ctrl_mut().copy_from_slice(action);
        data.step()
    }

    fn marker(&self, goal: [f64; 2]) -> [f64; 3] {
        // World position = qpos + the particle body's (1.2, 1.2) offset.
        [goal[0] + 1.2, goal[1] + 1.2, 0.0]
    }
}

/// Every cell D4RL may reset to or pick as a random target (EMPTY ∪ GOAL), in qpos coordinates.
fn open_locations(maze: &Maze) -> Vec<[f64; 2]> {
    maze.grid
        .open_cells()
        .into_iter()
        .map(|(w, h)| [w as f64, h as f64])
        .collect()
}

impl MazeTask<PointRobot> {
    /// Compiles the variant's model.
    pub fn compile(variant: PointMazeVariant) -> Result<Model, EnvError> {
        Ok(Model::from_xml_str(variant.name(), &mjcf(variant))?)
    }

    /// An instance on a model from [`PointMaze::compile`], the goal at the layout's G cell.
    pub fn new(variant: PointMazeVariant, model: Arc<Model>) -> Result<PointMaze, EnvError> {
        let maze = variant.maze();
        let goal_cell = maze.grid.goal_cells()[0];
        MazeTask::with_robot(
            PointRobot { variant },
            variant.spec(),
            maze,
            [goal_cell.0 as f64, goal_cell.1 as f64],
            model,
        )
    }

    pub fn variant(&self) -> PointMazeVariant {
        self.robot.variant
    }

    /// Every cell D4RL may reset to or pick as a random target (EMPTY ∪ GOAL), in qpos coordinates.
    pub fn reset_locations(&self) -> Vec<[f64; 2]> {
        open_locations(&self.maze)
    }

    /// Puts the particle at `xy` with velocity `vel` and starts a new episode there (the goal is
    /// kept). Used by the collector, which never resets between targets.
    pub fn reset_to(&mut self, xy: [f64; 2], vel: [f64; 2]) {
        self.begin_episode(|data, _, _, _| {
            data.qpos_mut().copy_from_slice(&xy);
            data.qvel_mut().copy_from_slice(&vel);
            None
        });
    }
}
