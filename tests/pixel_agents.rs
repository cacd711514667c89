//! The agents on pixel observations, on a small rendered dataset (600 pointmaze rows as 16×16
//! overview images): each TempDATA phase trains exactly its own networks, encoders included; the
//! rollouts are decoded images stored as bytes; saved and loaded agents act identically; runs
//! are deterministic.

/// The binary's allocator: the pixel updates here allocate blocks glibc would map afresh
/// each time (src/main.rs).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use candle_core::{Device, Tensor};
use tempdata::agents::{self, config::Preset, Agent, AgentKind, TempData, TrainConfig};
use tempdata::collect::{collect_maze2d, Maze2dConfig};
use tempdata::data::{Dataset, Matrix};
use tempdata::envs::{EnvFactory, PointMazeVariant};
use tempdata::nn::EncoderKind;
use tempdata::render::pixels::{render_dataset, CameraChoice};
use tempdata::render::View;

fn pixel_dataset() -> Arc<Dataset> {
    let (mut file, _) =
        collect_maze2d(&Maze2dConfig::new(PointMazeVariant::UMaze, 600, 4), &|_| {}).unwrap();
    let factory = EnvFactory::new("pointmaze-umaze").unwrap();
    file.pixels = Some(Arc::new(
        render_dataset(
            &factory,
            &file,
            &CameraChoice::Preset(View::Overview),
            16,
            &|_| {},
        )
        .unwrap(),
    ));
    Arc::new(Dataset::from_d4rl(&file))
}

fn tiny(agent: AgentKind) -> TrainConfig {
    let mut c = TrainConfig::preset(Preset::Quick, agent, "pointmaze-umaze");
    c.encoder = Some(EncoderKind::Conv);
    c.p_aug = 0.5;
    c.value_hidden = vec![16, 16];
    c.actor_hidden = vec![16, 16];
    c.batch_size = 6;
    c.steps = 10;
    c.tempdata.repr_steps = 4;
    c.tempdata.model_steps = 4;
    c.tempdata.skill_dim = 8;
    c.tempdata.rollout_fraction = 0.02;
    c
}

/// TempDATA on `cfg`'s run settings and sections.
fn tempdata_agent(cfg: &TrainConfig, data: &Arc<Dataset>) -> TempData {
    TempData::new(
        &cfg.run_settings(),
        &cfg.tempdata,
        &cfg.gciql,
        data.clone(),
        &Device::Cpu,
    )
    .unwrap()
}

/// Observation and goal images of a few dataset rows.
fn probe(agent: &dyn Agent, data: &Dataset) -> Matrix {
    let f = data.frames.as_ref().unwrap();
    agent
        .act(
            &f.gather(&[0, 100, 400], None),
            &f.gather(&[50, 500, 10], None),
        )
        .unwrap()
}

fn params(agent: &dyn Agent, dir: &Path) -> HashMap<String, Tensor> {
    std::fs::create_dir_all(dir).unwrap();
    agent.save(dir).unwrap();
    candle_core::safetensors::load(dir.join("params.safetensors"), &Device::Cpu).unwrap()
}

/// Names of the parameters that differ between two snapshots.
fn changed(a: &HashMap<String, Tensor>, b: &HashMap<String, Tensor>) -> Vec<String> {
    let mut out: Vec<String> = a
        .iter()
        .filter(|(k, v)| {
            let d = (*v - &b[*k])
                .unwrap()
                .abs()
                .unwrap()
                .max_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap();
            d > 0.0
        })
        .map(|(k, _)| k.clone())
        .collect();
    out.sort();
    out
}

#[test]
fn each_tempdata_phase_trains_its_own_networks_and_encoders() {
    let dir = tempfile::tempdir().unwrap();
    let data = pixel_dataset();
    let cfg = tiny(AgentKind::Tempdata);
    let mut agent = tempdata_agent(&cfg, &data);
    let before_any = params(&agent, &dir.path().join("p0"));
    assert!(
        before_any
            .keys()
            .any(|k| k.starts_with("phi0.encoder.conv0")),
        "phi has its own encoder"
    );
    assert!(
        before_any.contains_key("decoder.deconv3.kernel"),
        "the decoder draws images"
    );
    assert!(
        !before_any.keys().any(|k| k.starts_with("dynamics.encoder")),
        "the dynamics model works in latent space"
    );
    // Skill (8) and action (2) channels widen the first convolutions: 3·3·(3 + context) rows.
    assert_eq!(
        before_any["actor.encoder.conv0.kernel"].dims(),
        &[9 * (3 + 8), 32]
    );
    assert_eq!(
        before_any["critic0.encoder.conv0.kernel"].dims(),
        &[9 * (3 + 8 + 2), 32]
    );

    let mut snapshots = vec![before_any];
    for (steps, label) in [(0..4, "repr"), (4..8, "model"), (8..18, "policy")] {
        for step in steps {
            assert_eq!(agent.phase(step), label);
            let m = agent.train_step(step).unwrap();
            assert!(
                m.iter().all(|(_, v)| v.is_finite()),
                "{label} step {step}: {m:?}"
            );
        }
        snapshots.push(params(&agent, &dir.path().join(label)));
    }
    assert_eq!(agent.total_steps(), 18);
    let roots = |names: &[String]| -> Vec<String> {
        let mut r: Vec<String> = names
            .iter()
            .map(|n| n.split('.').next().unwrap().to_string())
            .collect();
        r.dedup();
        r
    };
    let repr = changed(&snapshots[0], &snapshots[1]);
    assert_eq!(roots(&repr), ["phi0", "phi1"], "{repr:?}");
    assert!(
        repr.iter().any(|n| n.starts_with("phi1.encoder.conv0")),
        "the encoders learn in the repr phase"
    );
    let model = changed(&snapshots[1], &snapshots[2]);
    assert_eq!(roots(&model), ["decoder", "dynamics"], "{model:?}");
    let policy = changed(&snapshots[2], &snapshots[3]);
    assert_eq!(
        roots(&policy),
        ["actor", "critic0", "critic1", "skill_value"],
        "{policy:?}"
    );
    for net in ["actor", "critic0", "critic1", "skill_value"] {
        assert!(
            policy
                .iter()
                .any(|n| n.starts_with(&format!("{net}.encoder.conv0"))),
            "{net}'s encoder is not trained"
        );
    }
}

#[test]
fn pixel_rollouts_are_decoded_images_and_survive_a_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let data = pixel_dataset();
    let cfg = tiny(AgentKind::Tempdata);
    let mut agent = tempdata_agent(&cfg, &data);
    for step in 0..agent.total_steps() {
        agent.train_step(step).unwrap();
    }
    // Rollouts at 30%, 40%, ..., 90% of the 10 policy steps: steps 3..=9, 12 transitions each
    // (0.02 · 599 rounded, in chains of 3 from 4 start images).
    let adds = agent.rollout_steps().len();
    assert_eq!(adds, 7);
    let per_add = ((0.02 * data.len() as f64).round() as usize).div_ceil(3) * 3;
    assert_eq!(agent.rollouts(), adds * per_add);
    assert!(agent.state_rollouts().is_none());
    let (frames, actions) = agent.image_rollouts().unwrap();
    assert_eq!((frames.pixels.height, frames.pixels.width), (16, 16));
    // Each chain stores its start image and one image per step.
    assert_eq!(frames.pixels.rows, adds * per_add / 3 * 4);
    assert_eq!(actions.rows, frames.obs_rows.len());
    assert!(actions.data.iter().all(|a| a.abs() <= 1.0));
    // A step's next image is the following step's observation (transitions are stored step by
    // step over the chains), and it is a decoded image, not a copy of the dataset image.
    let chains = per_add / 3;
    assert_eq!(frames.obs_rows[chains], frames.next_rows[0]);
    let (start, decoded) = (
        frames.pixels.image(frames.obs_rows[0] as usize),
        frames.pixels.image(frames.next_rows[0] as usize),
    );
    assert_ne!(start, decoded);

    let trained = probe(&agent, &data);
    assert!(trained.data.iter().all(|a| a.is_finite() && a.abs() <= 1.0));
    let ckpt = dir.path().join("ckpt");
    std::fs::create_dir_all(&ckpt).unwrap();
    agent.save(&ckpt).unwrap();
    let mut loaded = tempdata_agent(&cfg, &data);
    assert_ne!(
        probe(&loaded, &data),
        trained,
        "a fresh agent acts differently"
    );
    loaded.load(&ckpt).unwrap();
    assert_eq!(probe(&loaded, &data), trained);
    let (f2, a2) = loaded.image_rollouts().unwrap();
    assert_eq!(
        (&f2.pixels.data, &f2.obs_rows, &f2.next_rows, a2),
        (
            &frames.pixels.data,
            &frames.obs_rows,
            &frames.next_rows,
            actions
        )
    );
    // The same seed trains the same agent.
    let mut again = tempdata_agent(&cfg, &data);
    for step in 0..again.total_steps() {
        again.train_step(step).unwrap();
    }
    assert_eq!(probe(&again, &data), trained);
}

#[test]
fn flat_pixel_agents_save_and_load_identically() {
    let dir = tempfile::tempdir().unwrap();
    let data = pixel_dataset();
    for kind in [AgentKind::Gcbc, AgentKind::Gciql] {
        let cfg = tiny(kind);
        let mut agent = agents::build(&cfg, data.clone(), &Device::Cpu).unwrap();
        let fresh = probe(agent.as_ref(), &data);
        for step in 0..agent.total_steps() {
            agent.train_step(step).unwrap();
        }
        let trained = probe(agent.as_ref(), &data);
        assert_ne!(trained, fresh, "{}", kind.name());
        let ckpt = dir.path().join(kind.name());
        std::fs::create_dir_all(&ckpt).unwrap();
        agent.save(&ckpt).unwrap();
        let mut loaded = agents::build(&cfg, data.clone(), &Device::Cpu).unwrap();
        loaded.load(&ckpt).unwrap();
        assert_eq!(probe(loaded.as_ref(), &data), trained, "{}", kind.name());
    }
}
