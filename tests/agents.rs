//! Properties every agent must have: saved and loaded agents act identically, a run resumed
//! from a checkpoint ends bit-identical to an uninterrupted one, and TempDATA's rollout schedule
//! and reference-quirk switches behave as configured.

use std::path::Path;
use std::sync::Arc;

use candle_core::Device;
use tempdata::agents::{self, config::Preset, AgentKind, TrainConfig};
use tempdata::collect::{collect_maze2d, Maze2dConfig};
use tempdata::data::Matrix;
use tempdata::envs::{EnvFactory, PointMazeVariant};
use tempdata::train::{self, RunDir, TrainOptions};

fn dataset(dir: &Path) -> String {
    let path = dir.join("pm.hdf5");
    let (file, _) = collect_maze2d(
        &Maze2dConfig::new(PointMazeVariant::UMaze, 6_000, 4),
        &|_| {},
    )
    .unwrap();
    file.write(&path).unwrap();
    path.display().to_string()
}

/// A tiny configuration: seconds per run.
fn tiny(agent: AgentKind, data: &str) -> TrainConfig {
    let mut c = TrainConfig::preset(Preset::Quick, agent, "pointmaze-umaze");
    c.dataset = data.into();
    c.value_hidden = vec![32, 32];
    c.actor_hidden = vec![32, 32];
    c.batch_size = 32;
    c.steps = 40;
    c.tempdata.repr_steps = 30;
    c.tempdata.model_steps = 20;
    c.tempdata.skill_dim = 8;
    c.hilp.skill_dim = 8;
    c.tempdata.rollout_fraction = 0.05;
    // MOPO: 20 model updates, then 50 rollouts of 5 steps at policy updates 0, 15 and 30 into a
    // buffer of 400 (each addition of 250 pushes the one before out).
    c.mopo.model_steps = 20;
    c.mopo.model_hidden = vec![32, 32];
    c.mopo.model_batch_size = 32;
    c.mopo.holdout = 100;
    c.mopo.rollout_starts = 50;
    c.mopo.rollout_every = 15;
    c.mopo.buffer_capacity = 400;
    c.checkpoint_interval = 25;
    c.log_interval = 5;
    c.eval_episodes = 4;
    c
}

fn run(
    dir: &Path,
    cfg: &TrainConfig,
    resume: bool,
    stop_after: Option<u64>,
) -> Box<dyn agents::Agent> {
    let mut quiet = |_: train::Progress<'_>| {};
    let opts = TrainOptions {
        device: Device::Cpu,
        resume,
        stop_after,
        checkpoint_every: None,
        skip_final_eval: true,
        progress: &mut quiet,
    };
    train::train(&RunDir(dir.to_path_buf()), cfg, opts)
        .unwrap()
        .agent
}

fn probe(agent: &dyn agents::Agent) -> Matrix {
    let obs = Matrix::new(
        3,
        4,
        vec![1.0, 2.0, 0.1, -0.1, 3.0, 3.0, 0.0, 0.0, 2.0, 1.0, -1.0, 0.5],
    );
    let goals = Matrix::new(
        3,
        4,
        vec![1.0, 1.0, 0.0, 0.0, 3.0, 1.0, 0.0, 0.0, 1.0, 3.0, 0.0, 0.0],
    );
    agent.act(&obs, &goals).unwrap()
}

#[test]
fn save_load_gives_identical_actions() {
    let dir = tempfile::tempdir().unwrap();
    let data = dataset(dir.path());
    for kind in [
        AgentKind::Tempdata,
        AgentKind::Hilp,
        AgentKind::Hiql,
        AgentKind::Mopo,
        AgentKind::Gciql,
        AgentKind::Gcbc,
    ] {
        let cfg = tiny(kind, &data);
        let out = dir.path().join(kind.name());
        let trained = run(&out, &cfg, false, None);
        let (_, loaded, _, step) = train::load_run(&RunDir(out.clone()), &Device::Cpu).unwrap();
        assert_eq!(step, trained.total_steps());
        assert_eq!(
            probe(trained.as_ref()),
            probe(loaded.as_ref()),
            "{}",
            kind.name()
        );
        assert!(probe(loaded.as_ref()).data.iter().all(|a| a.abs() <= 1.0));
        // A fresh agent acts differently: training changed the weights.
        let fresh = agents::build(&cfg, loaded_dataset(&data), &Device::Cpu).unwrap();
        assert_ne!(
            probe(fresh.as_ref()),
            probe(loaded.as_ref()),
            "{}",
            kind.name()
        );
    }
}

fn loaded_dataset(path: &str) -> Arc<tempdata::data::Dataset> {
    let f = EnvFactory::new("pointmaze-umaze").unwrap();
    train::load_dataset(Path::new(path), &f).unwrap().dataset
}

#[test]
fn resumed_runs_end_identical_to_uninterrupted_ones() {
    let dir = tempfile::tempdir().unwrap();
    let data = dataset(dir.path());
    for (kind, stops) in [
        (AgentKind::Tempdata, vec![12, 60]),
        (AgentKind::Gciql, vec![17]),
        (AgentKind::Hiql, vec![12, 30]),
        (AgentKind::Hilp, vec![12, 30]),
        // Stopped in the model phase, then between two rollout additions.
        (AgentKind::Mopo, vec![12, 41]),
    ] {
        let cfg = tiny(kind, &data);
        let whole = dir.path().join(format!("{}-whole", kind.name()));
        let reference = probe(run(&whole, &cfg, false, None).as_ref());
        let split = dir.path().join(format!("{}-split", kind.name()));
        // Killed after `stop` updates: the checkpoint holds the last multiple of 25 (or the stop).
        run(&split, &cfg, false, Some(stops[0]));
        for &s in &stops[1..] {
            run(&split, &cfg, true, Some(s));
        }
        let resumed = run(&split, &cfg, true, None);
        assert_eq!(probe(resumed.as_ref()), reference, "{}", kind.name());
        let bytes = |d: &Path| std::fs::read(d.join("checkpoint/params.safetensors")).unwrap();
        assert_eq!(
            bytes(&split),
            bytes(&whole),
            "{}: final weights differ",
            kind.name()
        );
        if kind == AgentKind::Mopo {
            for file in ["model_params", "optimizer_model", "rollouts"] {
                let read = |d: &Path| {
                    std::fs::read(d.join(format!("checkpoint/{file}.safetensors"))).unwrap()
                };
                assert_eq!(read(&split), read(&whole), "mopo: {file} differs");
            }
        }
        if kind != AgentKind::Tempdata {
            let target = |d: &Path| std::fs::read(d.join("checkpoint/target.safetensors")).unwrap();
            assert_eq!(
                target(&split),
                target(&whole),
                "{}: target copies differ",
                kind.name()
            );
        }
        // The metrics of the resumed run are those of the uninterrupted one (wall time aside).
        let strip = |d: &Path| -> Vec<String> {
            std::fs::read_to_string(d.join("metrics.csv"))
                .unwrap()
                .lines()
                .map(String::from)
                .collect()
        };
        assert_eq!(strip(&split), strip(&whole), "{}", kind.name());
    }
}

/// MOPO trains its ensemble first, then GC-IQL on data and model rollouts that start at dataset
/// states, carry a positive uncertainty, and stay within the buffer's capacity.
#[test]
fn mopo_trains_its_model_then_rolls_it_out_from_dataset_states() {
    let dir = tempfile::tempdir().unwrap();
    let data = dataset(dir.path());
    let cfg = tiny(AgentKind::Mopo, &data);
    let out = dir.path().join("mopo");
    let agent = run(&out, &cfg, false, None);
    assert_eq!(agent.total_steps(), 60);
    assert_eq!((agent.phase(19), agent.phase(20)), ("model", "policy"));
    let saved = candle_core::safetensors::load(
        out.join("checkpoint/model_params.safetensors"),
        &Device::Cpu,
    )
    .unwrap();
    assert!((0..7).all(|k| saved.keys().any(|n| n.starts_with(&format!("model{k}.")))));
    let r =
        candle_core::safetensors::load(out.join("checkpoint/rollouts.safetensors"), &Device::Cpu)
            .unwrap();
    let rows = |k: &str| r[k].to_vec2::<f32>().unwrap();
    let (obs, next) = (rows("observations"), rows("next_observations"));
    // Three additions of 250 into 400: only the newest is kept.
    assert_eq!(obs.len(), 250);
    let dataset = loaded_dataset(&data);
    let in_data = |row: &[f32]| (0..dataset.len()).any(|i| dataset.observations.row(i) == row);
    for k in 0..50 {
        assert!(in_data(&obs[5 * k]), "rollout {k} starts off the data");
        // Within a rollout, each step starts where the last one ended.
        for t in 1..5 {
            assert_eq!(obs[5 * k + t], next[5 * k + t - 1]);
        }
    }
    let u = r["uncertainty"].to_vec1::<f32>().unwrap();
    assert!(u.iter().all(|u| u.is_finite() && *u > 0.0), "{u:?}");
    let metrics = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    assert!(
        metrics.contains("policy,rollout/buffer_size,250"),
        "{metrics}"
    );
    assert!(metrics.contains("model,model/loss,"));
}

/// HILP is TempDATA's representation and skill policy without the model: no decoder or dynamics
/// parameters, no rollouts saved, and one phase; its distance is ‖phi(s) − phi(g)‖.
#[test]
fn hilp_trains_phi_and_the_skill_policy_together_without_a_model() {
    let dir = tempfile::tempdir().unwrap();
    let data = dataset(dir.path());
    let cfg = tiny(AgentKind::Hilp, &data);
    let out = dir.path().join("hilp");
    let agent = run(&out, &cfg, false, None);
    assert_eq!(agent.total_steps(), cfg.steps);
    assert_eq!(agent.phase(0), "policy");
    let saved =
        candle_core::safetensors::load(out.join("checkpoint/params.safetensors"), &Device::Cpu)
            .unwrap();
    assert!(
        saved.keys().any(|k| k.starts_with("phi0."))
            && saved.keys().any(|k| k.starts_with("critic1."))
    );
    assert!(!saved
        .keys()
        .any(|k| k.starts_with("decoder") || k.starts_with("dynamics")));
    assert!(!out.join("checkpoint/rollouts.safetensors").exists());
    // phi trained: the distances it gives are not those of the untrained networks.
    let obs = Matrix::new(2, 4, vec![1.0, 1.0, 0.0, 0.0, 3.0, 3.0, 0.0, 0.0]);
    let goals = Matrix::new(2, 4, vec![3.0, 1.0, 0.0, 0.0, 1.0, 3.0, 0.0, 0.0]);
    let trained = agent.distance(&obs, &goals).unwrap().unwrap();
    let fresh = agents::build(&cfg, loaded_dataset(&data), &Device::Cpu).unwrap();
    assert_ne!(trained, fresh.distance(&obs, &goals).unwrap().unwrap());
    assert!(trained.iter().all(|d| d.is_finite() && *d >= 0.0));
    // TempDATA keeps its model: the same networks plus the decoder and dynamics.
    let td = agents::build(
        &tiny(AgentKind::Tempdata, &data),
        loaded_dataset(&data),
        &Device::Cpu,
    )
    .unwrap();
    assert!(td.num_params() > agent.num_params());
}

#[test]
fn tempdata_adds_rollouts_on_schedule() {
    let dir = tempfile::tempdir().unwrap();
    let data = dataset(dir.path());
    let mut cfg = tiny(AgentKind::Tempdata, &data);
    cfg.steps = 100;
    let ds = loaded_dataset(&data);
    let mut agent = agents::TempData::new(
        &cfg.run_settings(),
        &cfg.tempdata,
        &cfg.gciql,
        ds.clone(),
        &Device::Cpu,
    )
    .unwrap();
    let start = cfg.tempdata.repr_steps + cfg.tempdata.model_steps;
    // 30%, 40%, ..., 90% of the policy phase.
    let expected: Vec<u64> = (3..10).map(|k| start + k * 10).collect();
    assert_eq!(agent.rollout_steps(), expected);
    let per_add = ((0.05 * ds.len() as f64).round() as usize).div_ceil(3) * 3;
    for step in 0..start + 100 {
        agents::Agent::train_step(&mut agent, step).unwrap();
        let adds = expected.iter().filter(|&&s| s <= step).count();
        assert_eq!(agent.rollouts(), adds * per_add, "after step {step}");
    }
    // Rollout states are decoded states: finite and of the observation width.
    let b = agent.state_rollouts().unwrap();
    assert_eq!(b.next_observations.cols, 4);
    assert!(b.next_observations.data.iter().all(|v| v.is_finite()));
    assert!(b.actions.data.iter().all(|a| a.abs() <= 1.0));
}

/// The ablation's rollout spaces: a naive autoencoder latent (its own encoder, trained on
/// reconstruction) and raw states (a state model, no decoder). Each trains and resumes exactly,
/// keeps phi for the policy, and rolls out from dataset states to other rollouts than TempDATA's.
#[test]
fn rollout_spaces_resume_exactly_and_roll_out_differently() {
    let dir = tempfile::tempdir().unwrap();
    let data = dataset(dir.path());
    let rollouts = |d: &Path| std::fs::read(d.join("checkpoint/rollouts.safetensors")).unwrap();
    let temporal = dir.path().join("temporal");
    run(&temporal, &tiny(AgentKind::Tempdata, &data), false, None);
    for (space, has, lacks) in [
        ("naive", "ae_encoder.", "model0."),
        ("state", "model0.", "decoder."),
    ] {
        let mut cfg = tiny(AgentKind::Tempdata, &data);
        cfg.apply_overrides(&[format!("tempdata.rollout_space=\"{space}\"")])
            .unwrap();
        let whole = dir.path().join(format!("{space}-whole"));
        let reference = probe(run(&whole, &cfg, false, None).as_ref());
        let split = dir.path().join(format!("{space}-split"));
        // Stopped in the model phase, then in the policy phase after two rollout additions.
        run(&split, &cfg, false, Some(40));
        run(&split, &cfg, true, Some(75));
        let resumed = run(&split, &cfg, true, None);
        assert_eq!(probe(resumed.as_ref()), reference, "{space}");
        for file in ["params", "optimizer_model", "rollouts"] {
            let read =
                |d: &Path| std::fs::read(d.join(format!("checkpoint/{file}.safetensors"))).unwrap();
            assert_eq!(read(&split), read(&whole), "{space}: {file} differs");
        }
        let saved = candle_core::safetensors::load(
            whole.join("checkpoint/params.safetensors"),
            &Device::Cpu,
        )
        .unwrap();
        assert!(saved.keys().any(|k| k.starts_with(has)), "{space}");
        assert!(!saved.keys().any(|k| k.starts_with(lacks)), "{space}");
        assert!(saved.keys().any(|k| k.starts_with("phi0.")), "{space}");
        assert_ne!(rollouts(&whole), rollouts(&temporal), "{space}");
        let r = candle_core::safetensors::load(
            whole.join("checkpoint/rollouts.safetensors"),
            &Device::Cpu,
        )
        .unwrap();
        let next = r["next_observations"]
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        assert!(
            !next.is_empty() && next.iter().all(|v| v.is_finite()),
            "{space}"
        );
    }
}

/// The paper's goal-conditioned policy variant: GC-IQL's value and actor trained on TempDATA's
/// augmented data with the temporal-distance reward. It resumes exactly (its own checkpoint
/// folder included), and acts by its own actor, not the skill policy.
#[test]
fn goal_conditioned_policy_learner_resumes_exactly_and_acts_by_its_actor() {
    let dir = tempfile::tempdir().unwrap();
    let data = dataset(dir.path());
    let mut cfg = tiny(AgentKind::Tempdata, &data);
    cfg.apply_overrides(&["tempdata.policy=\"gciql\"".into()])
        .unwrap();
    let whole = dir.path().join("whole");
    let agent = run(&whole, &cfg, false, None);
    let reference = probe(agent.as_ref());
    let split = dir.path().join("split");
    run(&split, &cfg, false, Some(40));
    run(&split, &cfg, true, Some(75));
    let resumed = run(&split, &cfg, true, None);
    assert_eq!(probe(resumed.as_ref()), reference);
    for file in [
        "params",
        "rollouts",
        "goal_policy/params",
        "goal_policy/target",
        "goal_policy/optimizer",
    ] {
        let read =
            |d: &Path| std::fs::read(d.join(format!("checkpoint/{file}.safetensors"))).unwrap();
        assert_eq!(read(&split), read(&whole), "{file} differs");
    }
    let skill = probe(
        run(
            &dir.path().join("skill"),
            &tiny(AgentKind::Tempdata, &data),
            false,
            None,
        )
        .as_ref(),
    );
    assert_ne!(reference, skill);
    let metrics = std::fs::read_to_string(whole.join("metrics.csv")).unwrap();
    assert!(metrics.contains(",policy,policy/reward_mean,"));
    assert!(metrics.contains(",policy,value/loss,"));
    // phi trained and kept: the distance is still the temporal one, ‖phi(s) − phi(g)‖ ≥ 0.
    let obs = Matrix::new(1, 4, vec![1.0, 1.0, 0.0, 0.0]);
    let goals = Matrix::new(1, 4, vec![3.0, 3.0, 0.0, 0.0]);
    let d = agent.distance(&obs, &goals).unwrap().unwrap();
    assert!(d[0].is_finite() && d[0] > 0.0);
}

#[test]
fn reference_quirk_switches_run_and_change_results() {
    let dir = tempfile::tempdir().unwrap();
    let data = dataset(dir.path());
    let base = tiny(AgentKind::Tempdata, &data);
    let reference = probe(run(&dir.path().join("base"), &base, false, None).as_ref());
    let quirks = [
        "tempdata.reference_single_optimizer=true",
        "tempdata.reference_frozen_skills=true",
        "tempdata.smoothing_form=\"batch_frobenius\"",
        "tempdata.reference_decoder_div255=true",
        "tempdata.rollout_length=5",
    ];
    for (i, q) in quirks.iter().enumerate() {
        let mut cfg = base.clone();
        cfg.apply_overrides(&[q.to_string()]).unwrap();
        let out = dir.path().join(format!("q{i}"));
        let acts = probe(run(&out, &cfg, false, None).as_ref());
        assert_ne!(acts, reference, "{q} must change the outcome");
        // The switch is recorded in the run folder.
        let text = std::fs::read_to_string(out.join("config.toml")).unwrap();
        let (key, value) = q.split_once('=').unwrap();
        let key = key.rsplit('.').next().unwrap();
        assert!(
            text.lines()
                .any(|l| l.starts_with(key) && l.contains(value.trim_matches('"'))),
            "{q} not in config.toml"
        );
    }
}

/// `gciql.goal_dims = 2` (`hiql.goal_dims` for HIQL): the flat agents and HIQL see the goal's x-y
/// alone, so goals that differ only in their velocity columns give the same actions and values;
/// the whole goal (0) does not.
#[test]
fn goal_dims_hides_the_goal_velocity_from_the_flat_agents() {
    let dir = tempfile::tempdir().unwrap();
    let data = dataset(dir.path());
    let obs = Matrix::new(2, 4, vec![1.0, 2.0, 0.1, -0.1, 3.0, 3.0, 0.0, 0.0]);
    let still = Matrix::new(2, 4, vec![1.0, 1.0, 0.0, 0.0, 3.0, 1.0, 0.0, 0.0]);
    let moving = Matrix::new(2, 4, vec![1.0, 1.0, 2.0, -3.0, 3.0, 1.0, -1.0, 4.0]);
    for kind in [AgentKind::Gciql, AgentKind::Gcbc, AgentKind::Hiql] {
        for dims in [0, 2] {
            let mut cfg = tiny(kind, &data);
            cfg.gciql.goal_dims = dims;
            cfg.hiql.goal_dims = dims;
            let agent = run(
                &dir.path().join(format!("{}-{dims}", kind.name())),
                &cfg,
                false,
                None,
            );
            let same = agent.act(&obs, &still).unwrap() == agent.act(&obs, &moving).unwrap();
            assert_eq!(same, dims == 2, "{} goal_dims {dims}", kind.name());
            if kind != AgentKind::Gcbc {
                let same_v =
                    agent.distance(&obs, &still).unwrap() == agent.distance(&obs, &moving).unwrap();
                assert_eq!(same_v, dims == 2, "value, goal_dims {dims}");
            }
        }
    }
    let mut cfg = tiny(AgentKind::Gcbc, &data);
    cfg.gciql.goal_dims = 5;
    let mut quiet = |_: train::Progress<'_>| {};
    let opts = TrainOptions {
        device: Device::Cpu,
        resume: false,
        stop_after: None,
        checkpoint_every: None,
        skip_final_eval: true,
        progress: &mut quiet,
    };
    let err = train::train(&RunDir(dir.path().join("bad")), &cfg, opts)
        .err()
        .expect("5 goal columns of 4")
        .to_string();
    assert!(
        err.contains("goal_dims = 5") && err.contains("4 columns"),
        "{err}"
    );
}

/// Test-time planning drives the skill policy of TempDATA and HILP: with no refinement it is
/// the plain policy (the waypoint is the goal), with refinements it aims elsewhere, and an
/// agent without a skill policy is refused by name.
#[test]
fn planning_steers_the_skill_policy_and_only_it() {
    use tempdata::eval::plan::{agent_policy, PlanSettings, Planner};
    let dir = tempfile::tempdir().unwrap();
    let data = dataset(dir.path());
    let obs = Matrix::new(2, 4, vec![1.0, 2.0, 0.1, -0.1, 3.0, 3.0, 0.0, 0.0]);
    let goals = Matrix::new(2, 4, vec![3.0, 1.0, 0.0, 0.0, 1.0, 3.0, 0.0, 0.0]);
    for kind in [AgentKind::Tempdata, AgentKind::Hilp] {
        let cfg = tiny(kind, &data);
        let agent = run(&dir.path().join(kind.name()), &cfg, false, None);
        let loaded = loaded_dataset(&data);
        let three = Planner::for_agent(agent.as_ref(), &loaded, PlanSettings::hilp(3), 7).unwrap();
        let mut planned = agent_policy(agent.as_ref(), Some(&three)).unwrap();
        let aimed = planned(&obs, &goals).unwrap();
        assert!(aimed.data.iter().all(|a| a.is_finite() && a.abs() <= 1.0));
        let plain = agent.act(&obs, &goals).unwrap();
        assert_ne!(aimed, plain, "{}: planning changed no action", kind.name());
        // The same candidates with no refinement: the goal itself is the waypoint.
        let skills = agent.skill_policy().unwrap();
        let mut candidates = Matrix::with_cols(cfg.hilp.skill_dim);
        candidates.push_row(skills.embed(&obs).unwrap().row(0));
        let none = Planner::new(
            PlanSettings {
                recursions: 0,
                ..PlanSettings::hilp(1)
            },
            candidates,
        );
        let direct = agent_policy(agent.as_ref(), Some(&none)).unwrap()(&obs, &goals).unwrap();
        for (a, b) in direct.data.iter().zip(&plain.data) {
            assert!(
                (a - b).abs() < 1e-5,
                "{}: {direct:?} against {plain:?}",
                kind.name()
            );
        }
        // The same seed draws the same candidates.
        let again = Planner::for_agent(agent.as_ref(), &loaded, PlanSettings::hilp(3), 7).unwrap();
        assert_eq!(
            agent_policy(agent.as_ref(), Some(&again)).unwrap()(&obs, &goals).unwrap(),
            aimed
        );
    }
    let cfg = tiny(AgentKind::Gciql, &data);
    let gciql = run(&dir.path().join("gciql"), &cfg, false, None);
    let refused = Planner::for_agent(
        gciql.as_ref(),
        &loaded_dataset(&data),
        PlanSettings::hilp(3),
        7,
    )
    .unwrap_err()
    .to_string();
    assert!(refused.contains("skill policy"), "{refused}");
}
