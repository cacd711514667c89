//! `kitchen-{partial,mixed}` datasets from scripted demonstrations.
//!
//! D4RL's kitchen data are teleoperated demonstrations of four subtasks in a row. Ours are the
//! subtask scripts of [`super::kitchen_scripts`] chained, four subtasks each in one fixed order
//! ([`DEMO_ORDER`]), with Gaussian noise on every action, so the two datasets have D4RL's
//! structure (D4RL `scripts/generation/generate_kitchen_datasets.py`):
//! - `partial`: a share of the demonstrations performs exactly the four target subtasks; the
//!   rest perform other four-subtask sets;
//! - `mixed`: no demonstration performs all four target subtasks; every target subtask appears
//!   only inside other sequences.
//!
//! Layout as D4RL writes it: `observations` (N, 60) with obs[30:] overwritten by the task goal,
//! `actions` (N, 9), Markovian `rewards` (the number of task elements satisfied in each state),
//! `terminals` 1 on the last row of each demonstration; and `infos/qpos`, `infos/qvel`.

use rand::seq::IndexedRandom as _;
use rand::Rng as _;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;

use super::kitchen_scripts::{run_script, ScriptOutcome, Scripts};
use crate::data::{D4rlFile, Matrix};
use crate::envs::kitchen::{self, Element, Kitchen, KitchenVariant, NQ, NV};
use crate::envs::{EnvError, ModelSource};
use crate::rng;

/// What to collect.
#[derive(Debug, Clone, PartialEq)]
pub struct KitchenCollectConfig {
    pub variant: KitchenVariant,
    pub demos: usize,
    pub seed: u64,
    /// Standard deviation of the Gaussian noise added to every action (then clipped to [-1, 1]).
    pub action_noise: f64,
    /// Partial only: the share of demonstrations that perform exactly the four target subtasks.
    pub target_share: f64,
    /// The kitchen model the demonstrations are recorded in.
    pub model: ModelSource,
}

impl KitchenCollectConfig {
    pub fn new(variant: KitchenVariant, demos: usize, seed: u64) -> KitchenCollectConfig {
        KitchenCollectConfig {
            variant,
            demos,
            seed,
            action_noise: 0.03,
            target_share: 0.25,
            model: ModelSource::Builtin,
        }
    }
}

/// What a collection did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct KitchenCollectStats {
    pub demos: usize,
    pub rows: usize,
    /// Subtasks attempted and completed over all demonstrations.
    pub subtasks_attempted: usize,
    pub subtasks_completed: usize,
    /// Demonstrations that ended with all four task elements complete.
    pub full_task_demos: usize,
}

/// The order every demonstration does its subtasks in: the order D4RL's task names list them
/// (microwave, kettle, bottom burner, top burner, light, slide, hinge), which also keeps the
/// slide door ahead of the hinge door that would hang in front of its handle once open.
///
/// A fixed order makes the next subtask a function of the state and the goal (the first one
/// the goal wants that is not done yet). With freely shuffled orders the first move from the
/// reset pose is a seven-way choice that a goal cannot settle, and a unimodal policy trained
/// on it averages the seven reaches into none.
pub const DEMO_ORDER: [Element; 7] = [
    Element::Microwave,
    Element::Kettle,
    Element::BottomBurner,
    Element::TopBurner,
    Element::LightSwitch,
    Element::SlideCabinet,
    Element::HingeCabinet,
];

/// The four subtasks demonstration `index` performs, in [`DEMO_ORDER`].
pub fn demo_sequence(cfg: &KitchenCollectConfig, index: u64) -> Vec<Element> {
    let mut r = rng::stream(cfg.seed, "kitchen-sequence", index);
    let tasks = cfg.variant.tasks();
    loop {
        let chosen: Vec<Element> =
            if cfg.variant == KitchenVariant::Partial && r.random_bool(cfg.target_share) {
                tasks.to_vec()
            } else {
                Element::ALL.choose_multiple(&mut r, 4).copied().collect()
            };
        let seq: Vec<Element> = DEMO_ORDER
            .iter()
            .copied()
            .filter(|e| chosen.contains(e))
            .collect();
        let is_target_set = tasks.iter().all(|t| seq.contains(t));
        // Mixed never holds the whole target set; partial keeps it only in its target share.
        if cfg.variant == KitchenVariant::Partial || !is_target_set {
            return seq;
        }
    }
}

struct Demo {
    obs: Matrix,
    actions: Matrix,
    qpos: Matrix,
    qvel: Matrix,
    outcomes: Vec<ScriptOutcome>,
}

fn run_demo(
    cfg: &KitchenCollectConfig,
    model: &std::sync::Arc<crate::sim::Model>,
    scripts: &Scripts,
    index: u64,
) -> Result<Demo, EnvError> {
    let mut env = Kitchen::new(model.clone(), cfg.variant)?;
    env.reset(rng::stream_seed(cfg.seed, "kitchen-demo", index));
    let mut noise_rng = rng::stream(cfg.seed, "kitchen-action-noise", index);
    let noise =
        Normal::new(0.0, cfg.action_noise.max(0.0)).expect("invariant: finite non-negative std");
    let mut demo = Demo {
        obs: Matrix::with_cols(60),
        actions: Matrix::with_cols(9),
        qpos: Matrix::with_cols(NQ),
        qvel: Matrix::with_cols(NV),
        outcomes: vec![],
    };
    // Each row pairs a state with the action taken in it.
    let state = |env: &Kitchen| {
        let f = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
        (
            env.observation(),
            f(env.data().qpos()),
            f(env.data().qvel()),
        )
    };
    let mut before = state(&env);
    for element in demo_sequence(cfg, index) {
        let mut perturb = |a: &mut [f32]| {
            for v in a.iter_mut() {
                *v = (*v + noise.sample(&mut noise_rng) as f32).clamp(-1.0, 1.0);
            }
        };
        let mut record = |a: &[f32], _: &kitchen::KitchenStep, env: &Kitchen| {
            demo.obs.push_row(&before.0);
            demo.actions.push_row(a);
            demo.qpos.push_row(&before.1);
            demo.qvel.push_row(&before.2);
            before = state(env);
        };
        let outcome = run_script(&mut env, scripts, element, &mut perturb, &mut record)?;
        let done = outcome.done;
        demo.outcomes.push(outcome);
        if !done {
            break;
        }
    }
    Ok(demo)
}

/// Collects `cfg.demos` demonstrations in parallel (the file does not depend on the thread count).
pub fn collect_kitchen(
    cfg: &KitchenCollectConfig,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<(D4rlFile, KitchenCollectStats), EnvError> {
    let (model, model_info) = kitchen::compile_on(cfg.model)?;
    let scripts = Scripts::new(&model)?;
    let demos: Vec<Demo> = (0..cfg.demos as u64)
        .into_par_iter()
        .map(|i| {
            let d = run_demo(cfg, &model, &scripts, i);
            progress(1);
            d
        })
        .collect::<Result<_, _>>()?;
    let tasks = cfg.variant.tasks();
    let mut file = D4rlFile {
        observations: Matrix::with_cols(60),
        actions: Matrix::with_cols(9),
        qpos: Some(Matrix::with_cols(NQ)),
        qvel: Some(Matrix::with_cols(NV)),
        // Not in D4RL's kitchen files; written so that readers split demonstrations exactly.
        timeouts: Some(Vec::new()),
        ..Default::default()
    };
    let mut stats = KitchenCollectStats {
        demos: demos.len(),
        ..Default::default()
    };
    for d in &demos {
        stats.subtasks_attempted += d.outcomes.len();
        stats.subtasks_completed += d.outcomes.iter().filter(|o| o.done).count();
        // The env's observations already end in the task goal, as D4RL's overwritten obs[30:] do.
        for i in 0..d.obs.rows {
            let o = d.obs.row(i);
            let q: Vec<f64> = o[..NQ].iter().map(|&v| v as f64).collect();
            file.rewards
                .push(tasks.iter().filter(|e| e.is_complete(&q)).count() as f32);
            file.terminals.push(i + 1 == d.obs.rows);
            file.timeouts
                .as_mut()
                .expect("set above")
                .push(i + 1 == d.obs.rows);
            file.observations.push_row(o);
            file.actions.push_row(d.actions.row(i));
            file.qpos
                .as_mut()
                .expect("set above")
                .push_row(d.qpos.row(i));
            file.qvel
                .as_mut()
                .expect("set above")
                .push_row(d.qvel.row(i));
        }
        if let Some(last) = d.obs.rows.checked_sub(1) {
            let q: Vec<f64> = d.obs.row(last)[..NQ].iter().map(|&v| v as f64).collect();
            stats.full_task_demos += tasks.iter().all(|e| e.is_complete(&q)) as usize;
        }
    }
    stats.rows = file.observations.rows;
    let env = format!("{}{}", cfg.variant.name(), cfg.model.suffix());
    file.set_provenance(&env, &model_info);
    Ok((file, stats))
}
