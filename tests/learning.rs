//! CI regression tests on success rates (the product promises them): on pointmaze-umaze, with a
//! dataset collected inside the test, a quick training of each agent is evaluated over 50
//! episodes and compared with an untrained agent and a uniform-random policy, evaluated on the
//! same episodes; then AntMaze and Kitchen at small size. Thresholds come from measured runs (see
//! docs/contributing.md, "Regression thresholds"). Each test is one training on one thread: libtest runs two
//! tests side by side, which keeps the 2 cores busy, and a second rayon thread per test only
//! contends for them (measured: the kitchen's training took 142 s on two threads beside another
//! test, 76 s on one; the whole file 524 s with every test on two threads).

use std::path::Path;

use candle_core::Device;
use tempdata::agents::{self, config::Preset, AgentKind, TrainConfig};
use tempdata::collect::{collect_maze2d, Maze2dConfig};
use tempdata::envs::{EnvFactory, PointMazeVariant};
use tempdata::eval::{self, EvalOptions};
use tempdata::train::{self, RunDir, TrainOptions};

const EPISODES: usize = 50;
const EVAL_SEED: u64 = 1;

/// Minimum success rates after the quick preset, and margins over the untrained agent and the
/// random policy. Measured with these seeds (docs/contributing.md, "Regression thresholds"): TempDATA 0.88
/// (untrained 0.14), GC-IQL 0.66 (untrained 0.42), GCBC 0.70 (untrained 0.22), random 0.27. An
/// untrained flat actor drifts in one direction, which already solves the 3 of 7 start cells
/// that lie on a straight line to the goal, hence its high floor. The minima sit two to three
/// 50-episode standard errors below the measurements.
const TEMPDATA_MIN: f64 = 0.75;
const BASELINE_MIN: f64 = 0.45;
const TEMPDATA_MARGIN_OVER_UNTRAINED: f64 = 0.40;
const BASELINE_MARGIN_OVER_UNTRAINED: f64 = 0.15;
const MARGIN_OVER_RANDOM: f64 = 0.25;
/// HIQL measured 0.68 here (untrained 0.14); with the CLI at run seeds 0 and 1, 0.64 and 0.72.
const HIQL_MIN: f64 = 0.50;
const HIQL_MARGIN_OVER_UNTRAINED: f64 = 0.35;
/// HILP (20k joint updates at the quick preset's batch 128 on the point mazes) measured 1.00 here
/// (untrained 0.14); at batch 256, 0.98 here and 1.00 / 0.94 with the CLI at run seeds 0 and 1.
const HILP_MIN: f64 = 0.80;
const HILP_MARGIN_OVER_UNTRAINED: f64 = 0.50;

/// MOPO (2k model updates, then 20k GC-IQL updates on half data, half model rollouts) measured
/// 0.72 here (untrained 0.42: its actor is GC-IQL's); with the CLI at run seeds 0 and 1, 0.74 and
/// 0.62.
const MOPO_MIN: f64 = 0.55;
const MOPO_MARGIN_OVER_UNTRAINED: f64 = 0.15;

fn quick(agent: AgentKind, data: &Path) -> TrainConfig {
    let mut c = TrainConfig::preset(Preset::Quick, agent, "pointmaze-umaze");
    c.dataset = data.to_path_buf();
    c.eval_episodes = EPISODES;
    c
}

/// Runs `f` in a one-thread rayon pool (collection, training and evaluation alike). Results are
/// the same on any thread count: the kernels' determinism tests, and
/// `evaluation_is_identical_on_any_thread_count` in tests/envs.rs.
fn on_one_thread<T: Send>(f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(f)
}

/// Collects the 200k-step pointmaze-umaze dataset (under a second), trains `kind` with the quick
/// preset, and checks it against the same agent untrained and against a uniform-random policy.
fn pointmaze_quick_training_beats_untrained_and_random(kind: AgentKind, min: f64, margin: f64) {
    on_one_thread(|| {
        let clock = std::time::Instant::now();
        let dir = tempfile::tempdir().unwrap();
        let data = dir.path().join("pointmaze-umaze.hdf5");
        let (file, _) = collect_maze2d(
            &Maze2dConfig::new(PointMazeVariant::UMaze, 200_000, 0),
            &|_| {},
        )
        .unwrap();
        file.write(&data).unwrap();
        let factory = EnvFactory::new("pointmaze-umaze").unwrap();
        let loaded = train::load_dataset(&data, &factory).unwrap();

        let mut random = eval::random_policy(&factory, 0);
        let random_rate = eval::evaluate(
            &factory,
            &mut random,
            Some(&loaded.reference),
            EPISODES,
            EVAL_SEED,
        )
        .unwrap()
        .success_rate;
        let cfg = quick(kind, &data);
        let untrained = agents::build(&cfg, loaded.dataset.clone(), &Device::Cpu).unwrap();
        let before = train::evaluate_agent(
            untrained.as_ref(),
            &factory,
            &loaded.reference,
            EPISODES,
            EVAL_SEED,
        )
        .unwrap()
        .success_rate;
        let mut quiet = |_: train::Progress<'_>| {};
        let opts = TrainOptions {
            device: Device::Cpu,
            resume: false,
            stop_after: None,
            checkpoint_every: None,
            skip_final_eval: true,
            progress: &mut quiet,
        };
        let out = train::train(&RunDir(dir.path().join(kind.name())), &cfg, opts).unwrap();
        let after = train::evaluate_agent(
            out.agent.as_ref(),
            &factory,
            &loaded.reference,
            EPISODES,
            EVAL_SEED,
        )
        .unwrap()
        .success_rate;
        let name = kind.name();
        eprintln!("pointmaze-umaze {name}: untrained {before:.2}, trained {after:.2}, random {random_rate:.2} (training {:.0} s, test {:.0} s)", out.wall_s, clock.elapsed().as_secs_f64());
        assert!(
            after >= min,
            "{name} reached {after:.2} < {min} (untrained {before:.2}, random {random_rate:.2})"
        );
        assert!(
            after >= before + margin,
            "{name} trained {after:.2} is not far above untrained {before:.2}"
        );
        assert!(
            after >= random_rate + MARGIN_OVER_RANDOM,
            "{name} trained {after:.2} vs random {random_rate:.2}"
        );
    })
}

#[test]
fn pointmaze_tempdata_quick_training_beats_untrained_and_random_policies() {
    pointmaze_quick_training_beats_untrained_and_random(
        AgentKind::Tempdata,
        TEMPDATA_MIN,
        TEMPDATA_MARGIN_OVER_UNTRAINED,
    );
}

#[test]
fn pointmaze_hiql_quick_training_beats_untrained_and_random_policies() {
    pointmaze_quick_training_beats_untrained_and_random(
        AgentKind::Hiql,
        HIQL_MIN,
        HIQL_MARGIN_OVER_UNTRAINED,
    );
}

#[test]
fn pointmaze_hilp_quick_training_beats_untrained_and_random_policies() {
    pointmaze_quick_training_beats_untrained_and_random(
        AgentKind::Hilp,
        HILP_MIN,
        HILP_MARGIN_OVER_UNTRAINED,
    );
}

#[test]
fn pointmaze_mopo_quick_training_beats_untrained_and_random_policies() {
    pointmaze_quick_training_beats_untrained_and_random(
        AgentKind::Mopo,
        MOPO_MIN,
        MOPO_MARGIN_OVER_UNTRAINED,
    );
}

#[test]
fn pointmaze_gciql_quick_training_beats_untrained_and_random_policies() {
    pointmaze_quick_training_beats_untrained_and_random(
        AgentKind::Gciql,
        BASELINE_MIN,
        BASELINE_MARGIN_OVER_UNTRAINED,
    );
}

#[test]
fn pointmaze_gcbc_quick_training_beats_untrained_and_random_policies() {
    pointmaze_quick_training_beats_untrained_and_random(
        AgentKind::Gcbc,
        BASELINE_MIN,
        BASELINE_MARGIN_OVER_UNTRAINED,
    );
}

/// Issue 5's CI check at small size: 100 antmaze-umaze-diverse episodes collected in the test by
/// the committed ant controller, a quick GC-IQL training (20k updates), evaluated on 50
/// episodes toward the free cell next to the start, (4, 0), against the same agent untrained.
/// The benchmark's own far goal (the U's other end) is out of reach of a training this short:
/// measured 0% there, 73% (30 episodes) at (4, 0); see docs/antmaze.md.
#[test]
fn antmaze_umaze_quick_training_beats_an_untrained_policy() {
    on_one_thread(|| {
        use tempdata::collect::{collect_antmaze, AntMazeConfig, AntMazeKind};
        use tempdata::data::Matrix;
        use tempdata::envs::AntMazeVariant;
        const NEAR_GOAL: [f64; 2] = [4.0, 0.0];
        const MIN: f64 = 0.45;
        const MARGIN_OVER_UNTRAINED: f64 = 0.30;

        let clock = std::time::Instant::now();
        let dir = tempfile::tempdir().unwrap();
        let data = dir.path().join("antmaze-umaze-diverse.hdf5");
        let weights = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/ant_expert.safetensors");
        let sac = tempdata::expert::load_controller(&weights).unwrap();
        let controller = |x: &Matrix| sac.act(x, None).map_err(|e| e.to_string());
        let (file, stats) = collect_antmaze(
            &AntMazeConfig::new(AntMazeVariant::UMaze, AntMazeKind::Diverse, 100, 3),
            &controller,
            &|_| {},
        )
        .unwrap();
        assert!(
            stats.targets_reached >= 60,
            "the collector's episodes reached only {} of 100 targets",
            stats.targets_reached
        );
        file.write(&data).unwrap();
        eprintln!(
            "antmaze collected at {:.0} s",
            clock.elapsed().as_secs_f64()
        );

        let factory = EnvFactory::new("antmaze-umaze").unwrap();
        let loaded = train::load_dataset(&data, &factory).unwrap();
        let mut cfg = TrainConfig::preset(Preset::Quick, AgentKind::Gciql, "antmaze-umaze");
        cfg.dataset = data.to_path_buf();
        let rate = |agent: &dyn agents::Agent| {
            let options = EvalOptions {
                goal: Some(NEAR_GOAL),
                ..EvalOptions::new(EPISODES, EVAL_SEED)
            };
            let (s, _) =
                train::evaluate_agent_recorded(agent, &factory, &loaded.reference, &options)
                    .unwrap();
            (s.success_rate, s.mean_final_distance)
        };
        let untrained = agents::build(&cfg, loaded.dataset.clone(), &Device::Cpu).unwrap();
        let before = rate(untrained.as_ref());
        eprintln!(
            "antmaze untrained evaluated at {:.0} s",
            clock.elapsed().as_secs_f64()
        );
        let mut quiet = |_: train::Progress<'_>| {};
        let opts = TrainOptions {
            device: Device::Cpu,
            resume: false,
            stop_after: None,
            checkpoint_every: None,
            skip_final_eval: true,
            progress: &mut quiet,
        };
        let out = train::train(&RunDir(dir.path().join("gciql")), &cfg, opts).unwrap();
        let after = rate(out.agent.as_ref());
        eprintln!("antmaze-umaze gciql toward {NEAR_GOAL:?}: untrained {before:?}, trained {after:?} (training {:.0} s, at {:.0} s)", out.wall_s, clock.elapsed().as_secs_f64());
        assert!(after.0 >= MIN, "trained success {:.2} < {MIN}", after.0);
        assert!(
            after.0 >= before.0 + MARGIN_OVER_UNTRAINED,
            "trained {:.2} is not far above untrained {:.2}",
            after.0,
            before.0
        );
        assert!(
            after.1 < before.1,
            "trained final distance {:.2} vs untrained {:.2}",
            after.1,
            before.1
        );
    })
}

/// Issue 6's CI check at small size: 60 `kitchen-partial` demonstrations collected in the test,
/// GCBC at the cpu preset's size (256×2, batch 256) for 5k updates, against the same agent
/// untrained. Each episode is given one task element's goal (the reference robot pose, that
/// element at its goal, every other object where the reset leaves it), so that a short training
/// can show progress: the full four-element goal is out of reach at this size. Measured with
/// these seeds (docs/contributing.md, "Regression thresholds"): 7 subtasks, 6 of them toward the
/// light switch. It was `kitchen-mixed` before the kettle script changed; on the new mixed data
/// GCBC at this size completes 2 at each of three training seeds (the table there).
#[test]
fn kitchen_short_training_completes_subtasks_an_untrained_policy_does_not() {
    on_one_thread(|| {
        use tempdata::collect::{collect_kitchen, KitchenCollectConfig};
        use tempdata::data::Matrix;
        use tempdata::envs::kitchen::{Element, KitchenVariant, NQ};
        const DEMOS: usize = 60;
        const PER_GOAL: usize = 10;
        const UNTRAINED_PER_GOAL: usize = 5;
        const MIN_SUBTASKS: usize = 4;

        let clock = std::time::Instant::now();
        let dir = tempfile::tempdir().unwrap();
        let data = dir.path().join("kitchen-partial.hdf5");
        let (file, stats) = collect_kitchen(
            &KitchenCollectConfig::new(KitchenVariant::Partial, DEMOS, 0),
            &|_| {},
        )
        .unwrap();
        assert!(
            stats.subtasks_completed * 10 >= stats.subtasks_attempted * 8,
            "the scripts completed only {} of {} subtasks",
            stats.subtasks_completed,
            stats.subtasks_attempted
        );
        file.write(&data).unwrap();
        eprintln!(
            "kitchen collected at {:.0} s",
            clock.elapsed().as_secs_f64()
        );
        let factory = EnvFactory::new("kitchen-partial").unwrap();
        let loaded = train::load_dataset(&data, &factory).unwrap();
        let mut cfg = TrainConfig::preset(Preset::Cpu, AgentKind::Gcbc, "kitchen-partial");
        cfg.dataset = data.to_path_buf();
        cfg.steps = 5_000;

        // Subtasks completed over `episodes` episodes toward each single-element goal.
        let completed = |agent: &dyn agents::Agent, episodes: usize| -> Vec<usize> {
            KitchenVariant::Partial
                .tasks()
                .iter()
                .map(|&element: &Element| {
                    let goal = element.alone_goal(Some(&loaded.reference));
                    let mut policy = |o: &Matrix, _: &Matrix| {
                        let g = Matrix::new(
                            o.rows,
                            NQ,
                            (0..o.rows).flat_map(|_| goal.clone()).collect(),
                        );
                        agent.act(o, &g).map_err(|e| e.to_string())
                    };
                    let s = eval::evaluate(
                        &factory,
                        &mut policy,
                        Some(&loaded.reference),
                        episodes,
                        EVAL_SEED,
                    )
                    .unwrap();
                    s.subtasks.unwrap().iter().sum()
                })
                .collect()
        };
        let untrained = agents::build(&cfg, loaded.dataset.clone(), &Device::Cpu).unwrap();
        let before = completed(untrained.as_ref(), UNTRAINED_PER_GOAL);
        eprintln!(
            "kitchen untrained evaluated at {:.0} s",
            clock.elapsed().as_secs_f64()
        );
        let mut quiet = |_: train::Progress<'_>| {};
        let opts = TrainOptions {
            device: Device::Cpu,
            resume: false,
            stop_after: None,
            checkpoint_every: None,
            skip_final_eval: true,
            progress: &mut quiet,
        };
        let out = train::train(&RunDir(dir.path().join("gcbc")), &cfg, opts).unwrap();
        let after = completed(out.agent.as_ref(), PER_GOAL);
        eprintln!(
            "kitchen-partial gcbc, subtasks per single-element goal: untrained {before:?} ({UNTRAINED_PER_GOAL} episodes each), trained {after:?} ({PER_GOAL} each, training {:.0} s, at {:.0} s)",
            out.wall_s,
            clock.elapsed().as_secs_f64()
        );
        let (b, a): (usize, usize) = (before.iter().sum(), after.iter().sum());
        assert!(
            a >= MIN_SUBTASKS,
            "trained completed {a} subtasks over {} episodes: {after:?}",
            4 * PER_GOAL
        );
        // The untrained count scaled to the trained episode count.
        let b_scaled = b * PER_GOAL / UNTRAINED_PER_GOAL;
        assert!(
            a >= b_scaled + MIN_SUBTASKS / 2,
            "trained {a} subtasks is not above untrained {b} (×{})",
            PER_GOAL / UNTRAINED_PER_GOAL
        );
    })
}
