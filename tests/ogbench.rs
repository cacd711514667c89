//! OGBench's locomotion mazes on OGBench's own robot files: the walls, floor and tasks of
//! `ogbench/locomaze/maze.py`, its reset, the point's action, the success radius and the
//! teleporters. The models come from the ogbench package (`tempdata assets fetch ogbench`, or
//! TEMPDATA_OGBENCH_ASSETS); without it these tests say they are skipped.

mod common;

use tempdata::assets::OgbenchAssets;
use tempdata::envs::ogbench::{cell_xy, OgbenchMaze, OgbenchRobot, OgbenchVariant};
use tempdata::envs::{Env, EnvFactory, EnvId, MazeEnv, OgbenchMazeEnv};

fn have_assets(test: &str) -> bool {
    if OgbenchAssets::locate(None).ok().flatten().is_some() {
        return true;
    }
    common::skipped(
        test,
        "no OGBench assets on this machine",
        "tempdata assets fetch ogbench",
    );
    false
}

fn variant(robot: OgbenchRobot, maze: OgbenchMaze) -> OgbenchVariant {
    OgbenchVariant { robot, maze }
}

fn env_on(v: OgbenchVariant, task: Option<usize>) -> OgbenchMazeEnv {
    let f = EnvFactory::on(EnvId::Ogbench(v), Default::default()).unwrap();
    let mut env = OgbenchMazeEnv::new(v, f.model().clone()).unwrap();
    env.set_task(task).unwrap();
    env
}

#[test]
fn ogbench_dataset_names_resolve_without_the_assets() {
    let id = EnvId::parse("antmaze-large-navigate-v0").unwrap();
    assert_eq!(id.name(), "ogbench-antmaze-large");
    assert_eq!(
        EnvId::parse("pointmaze-medium-navigate-v0").unwrap().name(),
        "ogbench-pointmaze-medium"
    );
    // D4RL's names keep meaning D4RL's mazes.
    assert_eq!(
        EnvId::parse("antmaze-large-diverse-v2").unwrap().name(),
        "antmaze-large"
    );
    assert_eq!(
        EnvId::parse("pointmaze-medium").unwrap().name(),
        "pointmaze-medium"
    );
}

/// `update_tree`'s walls (one 4×4×2 m box per wall cell at (4j − 4, 4i − 4, 1)) and floor,
/// and the robots' sizes, on every maze.
#[test]
fn the_models_carry_maze_py_walls_and_floor() {
    if !have_assets("the_models_carry_maze_py_walls_and_floor") {
        return;
    }
    for v in OgbenchVariant::ALL {
        let f = EnvFactory::on(EnvId::Ogbench(v), Default::default()).unwrap();
        let m = f.model();
        let sizes = match v.robot {
            OgbenchRobot::Point => (2, 2, 2),
            OgbenchRobot::Ant => (15, 14, 8),
        };
        assert_eq!((m.nq(), m.nv(), m.nu()), sizes, "{}", v.name());
        let grid = v.maze.grid();
        let walls = grid.cells_where(|c| !c.is_open());
        for &(i, j) in &walls {
            let (pos, size) = m.geom_pos_size(&format!("block_{i}_{j}")).unwrap();
            let [x, y] = cell_xy((i, j));
            assert_eq!(pos, [x, y, 1.0], "{} block_{i}_{j}", v.name());
            assert_eq!(size, [2.0, 2.0, 1.0], "{} block_{i}_{j}", v.name());
        }
        for &(i, j) in &grid.open_cells() {
            assert!(m.geom_pos_size(&format!("block_{i}_{j}")).is_err());
        }
        let (rows, cols) = (grid.rows() as f64, grid.cols() as f64);
        let (pos, size) = m.geom_pos_size("floor").unwrap();
        assert_eq!(pos, [2.0 * (cols - 3.0), 2.0 * (rows - 3.0), 0.0]);
        assert_eq!(&size[..2], &[2.0 * cols, 2.0 * rows]);
    }
    // maze.py's maps: their sizes and wall counts (the 1s of each `maze_map`).
    for (maze, rows, cols, walls) in [
        (OgbenchMaze::Medium, 8, 8, 38),
        (OgbenchMaze::Large, 9, 12, 62),
        (OgbenchMaze::Giant, 12, 16, 106),
        (OgbenchMaze::Teleport, 9, 12, 63),
    ] {
        let g = maze.grid();
        assert_eq!((g.rows(), g.cols()), (rows, cols), "{maze:?}");
        assert_eq!(g.cells_where(|c| !c.is_open()).len(), walls, "{maze:?}");
    }
}

/// `MazeEnv.reset`: start and goal within U(−1, 1) m of the task's cells, the goal observation
/// the robot's pose at the goal, the same seed the same episode.
#[test]
fn a_reset_draws_ogbenchs_start_goal_and_goal_observation() {
    if !have_assets("a_reset_draws_ogbenchs_start_goal_and_goal_observation") {
        return;
    }
    for robot in [OgbenchRobot::Point, OgbenchRobot::Ant] {
        for maze in OgbenchMaze::ALL {
            let v = variant(robot, maze);
            for task in 1..=5 {
                let mut env = env_on(v, Some(task));
                let (start, goal) = maze.tasks()[task - 1];
                for seed in 0..8 {
                    let obs = env.reset(seed);
                    assert_eq!(obs.len(), v.obs_dim());
                    let (s, g) = (cell_xy(start), cell_xy(goal));
                    for k in 0..2 {
                        assert!(
                            (obs[k] as f64 - s[k]).abs() <= 1.0,
                            "{} task {task}",
                            v.name()
                        );
                        assert!(
                            (env.goal_xy()[k] - g[k]).abs() <= 1.0,
                            "{} task {task}",
                            v.name()
                        );
                    }
                    let goal_obs = env.goal_observation(None);
                    assert_eq!(goal_obs.len(), v.obs_dim());
                    assert_eq!(goal_obs[0], env.goal_xy()[0] as f32);
                    assert_eq!(goal_obs[1], env.goal_xy()[1] as f32);
                    if robot == OgbenchRobot::Ant {
                        // The goal pose comes from its own reset and settling steps, not the start's.
                        assert!(goal_obs[2..15] != obs[2..15]);
                        assert!(
                            (0.2..1.2).contains(&goal_obs[2]),
                            "torso height {}",
                            goal_obs[2]
                        );
                    }
                    assert!(env.goal_distance() > 0.0);
                }
                assert_eq!(env.reset(3), env.reset(3));
            }
        }
    }
    // Without a task, each episode draws one of the five.
    let mut env = env_on(variant(OgbenchRobot::Point, OgbenchMaze::Medium), None);
    let mut seen = std::collections::BTreeSet::new();
    for seed in 0..60 {
        env.reset(seed);
        seen.insert(env.current_task());
    }
    assert_eq!(seen.into_iter().collect::<Vec<_>>(), [1, 2, 3, 4, 5]);
    let e = env.set_task(Some(6)).unwrap_err().to_string();
    assert!(e.contains("task 6"), "{e}");
}

/// `point.py`: the action moves qpos by 0.2·a and the velocity does not carry over; success
/// within 1 m for the point, 0.5 m for the ant, and the episode ends there.
#[test]
fn the_point_moves_a_fifth_of_its_action_and_succeeds_within_its_radius() {
    if !have_assets("the_point_moves_a_fifth_of_its_action_and_succeeds_within_its_radius") {
        return;
    }
    let mut env = env_on(variant(OgbenchRobot::Point, OgbenchMaze::Large), Some(1));
    let mut obs = env.reset(0);
    for a in [[1.0f32, 0.0], [0.0, 1.0], [-0.5, 0.25], [2.0, 0.0]] {
        let step = env.step(&a).unwrap();
        let clipped = a.map(|x| x.clamp(-1.0, 1.0));
        for k in 0..2 {
            let moved = step.obs[k] as f64 - obs[k] as f64;
            assert!(
                (moved - 0.2 * clipped[k] as f64).abs() < 1e-6,
                "{a:?}: moved {moved}"
            );
        }
        assert!(!step.success);
        obs = step.obs;
    }
    let here = [obs[0] as f64, obs[1] as f64];
    env.set_goal_xy([here[0] + 0.9, here[1]]).unwrap();
    let step = env.step(&[0.0, 0.0]).unwrap();
    assert!(step.success && step.terminated, "{step:?}");

    let mut ant = env_on(variant(OgbenchRobot::Ant, OgbenchMaze::Large), Some(1));
    let obs = ant.reset(0);
    ant.set_goal_xy([obs[0] as f64 + 0.9, obs[1] as f64])
        .unwrap();
    let step = ant.step(&[0.0; 8]).unwrap();
    assert!(!step.success, "0.9 m is outside the ant's 0.5 m");
    assert_eq!(ant.sim_state().ctrl.len(), 8);
}

/// `MazeEnv.step` on the teleport maze: within 1.5 m of an inbound teleporter the point lands on
/// an outbound one; the step's observation is the one before the jump, as OGBench returns it.
#[test]
fn teleporters_move_the_robot_after_the_step_is_observed() {
    if !have_assets("teleporters_move_the_robot_after_the_step_is_observed") {
        return;
    }
    let v = variant(OgbenchRobot::Point, OgbenchMaze::Teleport);
    let (inbound, outbound) = OgbenchMaze::Teleport.teleporters().unwrap();
    let mut env = env_on(v, Some(1));
    let mut landed = std::collections::BTreeSet::new();
    for seed in 0..30 {
        env.reset(seed);
        let [x, y] = cell_xy(inbound[0]);
        // Up the open column below the teleporter, 1.6 m away, one 0.2 m step towards it.
        let state = env
            .state_from_observation(&[x as f32, y as f32 - 1.6])
            .unwrap();
        env.set_sim_state(&state).unwrap();
        let step = env.step(&[0.0, 1.0]).unwrap();
        assert!(
            (step.obs[1] - (y as f32 - 1.4)).abs() < 1e-5,
            "{:?}",
            step.obs
        );
        let now = env.observation();
        let at = outbound
            .iter()
            .position(|&c| cell_xy(c) == [now[0] as f64, now[1] as f64])
            .unwrap_or_else(|| panic!("landed at {now:?}, not on an outbound teleporter"));
        landed.insert(at);
    }
    assert_eq!(
        landed.len(),
        outbound.len(),
        "every outbound teleporter is drawn"
    );
    // Far from a teleporter nothing moves.
    let mut env = env_on(v, Some(1));
    let obs = env.reset(0);
    let step = env.step(&[0.0, 0.0]).unwrap();
    assert_eq!(&env.observation()[..2], &step.obs[..2]);
    assert!((step.obs[0] - obs[0]).abs() < 1e-6);
}
