//! The maze2d collector: it reaches its targets, follows its waypoints, and is reproducible.

use tempdata::collect::planner::WaypointController;
use tempdata::collect::{collect_maze2d, Maze2dConfig};
use tempdata::data::Dataset;
use tempdata::envs::{self, PointMazeVariant};
use tempdata::rng;

#[test]
fn controller_walks_every_waypoint_to_a_far_target() {
    // Noise-free: from the start corner of the large maze to the far goal corner.
    let mut env = envs::make_maze("pointmaze-large").unwrap();
    env.reset(0);
    let mut st = env.sim_state();
    st.qpos.copy_from_slice(&[1.0, 1.0]);
    st.qvel.copy_from_slice(&[0.0, 0.0]);
    env.set_sim_state(&st).unwrap();
    let target = [7.0, 9.0];
    let mut ctl = WaypointController::new(env.maze().grid.clone());
    let mut r = rng::stream(0, "test", 0);
    let mut reached = Vec::new();
    let mut solved_at = None;
    for t in 0..2000 {
        let o = env.observation();
        let (a, solved) = ctl.action(
            [o[0] as f64, o[1] as f64],
            [o[2] as f64, o[3] as f64],
            target,
            &mut r,
        );
        if solved {
            solved_at = Some(t);
            break;
        }
        if reached.last() != Some(&ctl.waypoint_index()) {
            reached.push(ctl.waypoint_index());
        }
        env.step(&[a[0] as f32, a[1] as f32]).unwrap();
    }
    let n = ctl.waypoints().len();
    // One waypoint per cell of the shortest path from (1,1) to (7,9).
    assert_eq!(
        n as u32,
        env.maze().grid.path_length((1, 1), (7, 9)).unwrap()
    );
    assert_eq!(
        reached,
        (0..n).collect::<Vec<_>>(),
        "waypoints are visited in order, none skipped"
    );
    let t = solved_at.expect("the controller must solve the task");
    assert!(t < 800, "took {t} steps (maze2d-large episodes are 800)");
    let p = env.position_xy();
    assert!(((p[0] - 7.0).powi(2) + (p[1] - 9.0).powi(2)).sqrt() < 0.1);
}

#[test]
fn noisy_collection_reaches_its_targets() {
    for (variant, min_solved) in [
        (PointMazeVariant::UMaze, 0.97),
        (PointMazeVariant::Medium, 0.95),
    ] {
        // D4RL's `--noisy` setting: the controller must still reach its targets.
        let cfg = Maze2dConfig {
            action_noise: 0.5,
            ..Maze2dConfig::new(variant, 30_000, 3)
        };
        let (file, stats) = collect_maze2d(&cfg, &|_| {}).unwrap();
        assert_eq!(file.len(), 30_000);
        let finished = stats.solved + stats.timed_out;
        let frac = stats.solved as f64 / finished as f64;
        assert!(
            frac >= min_solved,
            "{variant:?}: {} of {finished} segments solved",
            stats.solved
        );
        assert!(
            stats.segments > 50,
            "{variant:?}: only {} segments",
            stats.segments
        );
        // Each solved segment ends within 0.1 of its target (infos/goal of that row).
        let goals = file.goals.as_ref().unwrap();
        let mut checked = 0;
        for i in 0..file.len() - 1 {
            let (o, g) = (file.observations.row(i), goals.row(i));
            if file.terminals[i] && ((o[0] - g[0]).powi(2) + (o[1] - g[1]).powi(2)).sqrt() < 0.1 {
                checked += 1;
            }
        }
        assert_eq!(
            checked, stats.solved,
            "every solved segment ends on its target"
        );
        // Actions respect the bounds, the walls hold, every open cell is visited.
        assert!(file.actions.data.iter().all(|a| a.abs() <= 1.0));
        let env = envs::make_maze(match variant {
            PointMazeVariant::UMaze => "pointmaze-umaze",
            _ => "pointmaze-medium",
        })
        .unwrap();
        let maze = env.maze();
        let mut seen = std::collections::HashSet::new();
        for i in 0..file.len() {
            let o = file.observations.row(i);
            let cell = maze.cell_at([o[0] as f64, o[1] as f64]).unwrap();
            assert!(
                maze.grid.get(cell.0 as i64, cell.1 as i64).is_open(),
                "row {i} inside a wall"
            );
            seen.insert(cell);
        }
        assert_eq!(seen.len(), maze.grid.open_cells().len());
    }
}

#[test]
fn rewards_and_timeouts_follow_d4rl() {
    let cfg = Maze2dConfig {
        shard_steps: 4_000,
        ..Maze2dConfig::new(PointMazeVariant::UMaze, 10_000, 1)
    };
    let (file, _) = collect_maze2d(&cfg, &|_| {}).unwrap();
    // Sparse reward from the fixed G cell (1, 1) and obs[t].
    for i in 0..file.len() {
        let o = file.observations.row(i);
        let near = (((o[0] - 1.0).powi(2) + (o[1] - 1.0).powi(2)) as f64).sqrt() <= 0.5;
        assert_eq!(file.rewards[i], near as u8 as f32, "row {i}");
    }
    // Shard seams (rows 3999, 7999, 9999) are flagged so no transition crosses them.
    let t = file.timeouts.as_ref().unwrap();
    assert!(t[3999] && t[7999] && t[9999]);
    // Within a shard, rows chain: obs[i+1] is the state after action i (sim qpos agrees).
    let d = Dataset::from_d4rl(&file);
    assert!(d.trajectories().len() > 10);
    let qpos = file.qpos.as_ref().unwrap();
    for i in 0..file.len() {
        assert_eq!(
            &file.observations.row(i)[..2],
            qpos.row(i),
            "infos/qpos is the observed position"
        );
    }
}

#[test]
fn collection_is_reproducible_and_independent_of_threads() {
    let cfg = Maze2dConfig {
        shard_steps: 2_500,
        ..Maze2dConfig::new(PointMazeVariant::Medium, 10_000, 9)
    };
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let (a, _) = one.install(|| collect_maze2d(&cfg, &|_| {})).unwrap();
    let (b, _) = two.install(|| collect_maze2d(&cfg, &|_| {})).unwrap();
    assert_eq!(a, b, "1 and 2 threads must give the same file");
    let other = Maze2dConfig {
        seed: 10,
        ..cfg.clone()
    };
    let (c, _) = collect_maze2d(&other, &|_| {}).unwrap();
    assert_ne!(a.observations, c.observations);
}

/// AntMaze collection plumbing (the controller here is a fixed gait-free policy; reaching the
/// waypoints needs the trained controller and is measured by `tempdata collect` itself).
#[test]
fn antmaze_collection_has_d4rls_layout_and_is_thread_independent() {
    use tempdata::collect::{collect_antmaze, AntMazeConfig, AntMazeKind};
    use tempdata::data::Matrix;
    use tempdata::envs::AntMazeVariant;
    let mut cfg = AntMazeConfig::new(AntMazeVariant::Medium, AntMazeKind::Diverse, 3, 11);
    cfg.episode_steps = 40;
    // A controller that answers from its input, so the noise and planner visibly matter.
    let controller = |x: &Matrix| {
        Ok(Matrix::new(
            x.rows,
            8,
            (0..x.rows * 8)
                .map(|k| (x.row(k / 8)[27 + k % 2] / 10.0).clamp(-1.0, 1.0))
                .collect(),
        ))
    };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| collect_antmaze(&cfg, &controller, &|_| {}).unwrap())
    };
    let (file, stats) = run(1);
    assert_eq!(stats.episodes, 3);
    assert_eq!(
        file.len(),
        3 * 41,
        "episodes of episode_steps + 1 rows, as D4RL's"
    );
    let timeouts = file.timeouts.as_ref().unwrap();
    let ends: Vec<usize> = (0..file.len()).filter(|&i| timeouts[i]).collect();
    assert_eq!(ends, vec![40, 81, 122]);
    let (goals, qpos, qvel) = (
        file.goals.as_ref().unwrap(),
        file.qpos.as_ref().unwrap(),
        file.qvel.as_ref().unwrap(),
    );
    let maze = AntMazeVariant::Medium.maze();
    for e in 0..3 {
        let g = goals.row(e * 41);
        assert!(
            (e * 41..(e + 1) * 41).all(|i| goals.row(i) == g),
            "one target per episode"
        );
        assert!(
            maze.cell_at([g[0] as f64, g[1] as f64])
                .is_some_and(|(r, c)| maze.grid.get(r as i64, c as i64).is_open()),
            "target {g:?} in a free cell"
        );
    }
    for i in 0..file.len() {
        let o = file.observations.row(i);
        assert_eq!(qpos.row(i), &o[..15]);
        assert_eq!(qvel.row(i), &o[15..]);
        assert!(file.actions.row(i).iter().all(|a| (-1.0..=1.0).contains(a)));
        assert_eq!(file.terminals[i], file.rewards[i] > 0.0);
    }
    // Starts differ between episodes (multi-start) and the noise makes actions vary.
    assert_ne!(
        file.observations.row(0)[..2],
        file.observations.row(41)[..2]
    );
    let (two, _) = run(2);
    assert_eq!(two, file, "the file does not depend on the thread count");
}

/// With the committed ant controller (assets/ant_expert.*), the collector's episodes reach their
/// targets through the maze; a random controller, the same procedure and seeds, does not.
#[test]
fn committed_ant_controller_reaches_antmaze_targets_where_random_actions_do_not() {
    use tempdata::collect::{collect_antmaze, AntMazeConfig, AntMazeKind};
    use tempdata::data::Matrix;
    use tempdata::envs::AntMazeVariant;
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/ant_expert.safetensors");
    let sac = tempdata::expert::load_controller(&path).unwrap();
    let trained = |x: &Matrix| sac.act(x, None).map_err(|e| e.to_string());
    // Uniform random actions, drawn from a stream keyed by the state so runs repeat exactly.
    let random = |x: &Matrix| {
        let key = x
            .data
            .iter()
            .fold(0u64, |h, v| h.rotate_left(7) ^ v.to_bits() as u64);
        let mut r = tempdata::rng::stream(key, "random-controller", 0);
        Ok(Matrix::new(
            x.rows,
            8,
            (0..x.rows * 8)
                .map(|_| rand::Rng::random_range(&mut r, -1.0f32..1.0))
                .collect(),
        ))
    };
    let mut cfg = AntMazeConfig::new(AntMazeVariant::UMaze, AntMazeKind::Diverse, 8, 3);
    cfg.episode_steps = 500;
    let (_, with_expert) = collect_antmaze(&cfg, &trained, &|_| {}).unwrap();
    let (_, with_random) = collect_antmaze(&cfg, &random, &|_| {}).unwrap();
    assert!(
        with_expert.targets_reached >= 5,
        "the controller reached {} of 8 targets",
        with_expert.targets_reached
    );
    assert!(
        with_expert.targets_reached >= with_random.targets_reached + 3,
        "controller {} vs random {}",
        with_expert.targets_reached,
        with_random.targets_reached
    );
    assert!(with_expert.mean_final_distance < with_random.mean_final_distance);
    eprintln!(
        "targets reached: controller {}/8, random {}/8",
        with_expert.targets_reached, with_random.targets_reached
    );
}
