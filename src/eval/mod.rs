//! Policy evaluation in the real simulator: episodes run in lockstep, the policy is queried once
//! per step for every live episode (one batched forward pass), and the environments step in
//! parallel on all cores. Each episode has its own seed, so results do not depend on threads.

pub mod distances;
pub mod plan;
pub mod probe;

use rand::Rng as _;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::data::Matrix;
use crate::envs::{Env, EnvError, EnvFactory};
use crate::rng;
use crate::sim::SimState;

/// The outcome of an evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalSummary {
    pub env: String,
    pub episodes: usize,
    pub seed: u64,
    /// Fraction of episodes that came within the success radius of the goal at any step.
    pub success_rate: f64,
    /// Standard error of `success_rate`: sqrt(p(1 − p) / n).
    pub stderr: f64,
    /// Mean x-y distance to the goal at the last step.
    pub mean_final_distance: f64,
    /// Mean episode length in env steps.
    pub mean_length: f64,
    pub successes: Vec<bool>,
    pub final_distances: Vec<f64>,
    /// Kitchen: mean number of task elements completed per episode (0-4).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_subtasks: Option<f64>,
    /// Kitchen: task elements completed in each episode.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub subtasks: Option<Vec<usize>>,
    /// The goal x-y every episode used, when one was set instead of the environment's own draw.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal: Option<[f64; 2]>,
    /// The evaluation task every episode used (OGBench's mazes, `--task`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task: Option<usize>,
    /// OGBench's protocol on an environment with tasks: `episodes` episodes of each task, one
    /// summary per task here; the numbers above are then over all of them (the success rate is
    /// the mean of the tasks' rates, as OGBench reports it), and `episodes` counts them all.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub per_task: Vec<TaskResult>,
}

/// One task's result in an evaluation over several ([`EvalSummary::per_task`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskResult {
    pub task: usize,
    pub episodes: usize,
    pub success_rate: f64,
    pub stderr: f64,
    pub mean_final_distance: f64,
}

impl EvalSummary {
    /// One line for people: success rate, final distance and (kitchen) subtasks completed.
    pub fn headline(&self) -> String {
        let mut s = format!(
            "success rate {:.1}% ± {:.1} over {} episodes, mean final distance {:.2}",
            100.0 * self.success_rate,
            100.0 * self.stderr,
            self.episodes,
            self.mean_final_distance
        );
        if let Some(m) = self.mean_subtasks {
            s += &format!(", mean subtasks completed {m:.2} of 4");
        }
        if let Some(t) = self.task {
            s += &format!(" (task {t})");
        }
        if !self.per_task.is_empty() {
            let each: Vec<String> = self
                .per_task
                .iter()
                .map(|t| format!("{} {:.0}%", t.task, 100.0 * t.success_rate))
                .collect();
            s += &format!(" over {} tasks ({})", self.per_task.len(), each.join(", "));
        }
        s
    }
}

/// Errors of an evaluation: the environment, or the policy.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error("policy failed: {0}")]
    Policy(String),
    /// A request the evaluation cannot serve as asked.
    #[error("{0}")]
    Usage(String),
}

crate::error_kind!(EvalError);

impl EvalError {
    pub fn kind(&self) -> crate::ErrorKind {
        match self {
            EvalError::Env(e) => e.kind(),
            EvalError::Policy(_) => crate::ErrorKind::Internal,
            EvalError::Usage(_) => crate::ErrorKind::Usage,
        }
    }
}

/// A batched policy: observations and goals in, actions out (rows aligned).
pub type Policy<'a> = dyn FnMut(&Matrix, &Matrix) -> Result<Matrix, String> + 'a;

/// The seed of episode `i` of an evaluation with seed `seed`.
pub fn episode_seed(seed: u64, i: usize) -> u64 {
    rng::stream_seed(seed, "eval-episode", i as u64)
}

/// The simulator states of one evaluated episode (for videos): the reset state, then the state
/// after every step, with the success flag of each.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    pub episode: usize,
    pub states: Vec<SimState>,
    pub success: Vec<bool>,
}

/// Runs `episodes` episodes with `policy`. `reference` is the observation whose non-position
/// dimensions fill the goal observation (HIQL: the dataset's first observation). The policy sees
/// what the environment observes: on a pixel benchmark, renders of the state and of the goal.
pub fn evaluate(
    factory: &EnvFactory,
    policy: &mut Policy<'_>,
    reference: Option<&[f32]>,
    episodes: usize,
    seed: u64,
) -> Result<EvalSummary, EvalError> {
    let options = EvalOptions::new(episodes, seed);
    Ok(evaluate_recorded(factory, policy, reference, &options)?.0)
}

/// What one evaluation runs beyond the policy: its episodes and seed, how many of them to
/// record, and a goal or task in place of the environment's own draw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalOptions {
    pub episodes: usize,
    pub seed: u64,
    /// Record the simulator states of the first `record` episodes (for videos).
    pub record: usize,
    /// Aim every episode at this x-y (the mazes).
    pub goal: Option<[f64; 2]>,
    /// Run only this task of an environment that has tasks.
    pub task: Option<usize>,
}

impl EvalOptions {
    /// `episodes` episodes on `seed`, none recorded, on the environment's own goals.
    pub fn new(episodes: usize, seed: u64) -> EvalOptions {
        EvalOptions {
            episodes,
            seed,
            record: 0,
            goal: None,
            task: None,
        }
    }
}

/// The evaluation seed of task `task` when every task is evaluated.
pub fn task_seed(seed: u64, task: usize) -> u64 {
    rng::stream_seed(seed, "eval-task", task as u64)
}

/// [`evaluate`], also recording the states of the first `options.record` episodes (recording
/// changes nothing about the episodes themselves); with a goal, every episode aims at that x-y
/// instead of the environment's own goal draw (starts are unchanged); with a task, every
/// episode is that task of an environment that has tasks. An environment with tasks evaluated
/// without one and without a goal runs OGBench's protocol: `episodes` episodes of each task,
/// each task on its own seed ([`task_seed`]), reported per task and together
/// ([`EvalSummary::per_task`]).
pub fn evaluate_recorded(
    factory: &EnvFactory,
    policy: &mut Policy<'_>,
    reference: Option<&[f32]>,
    options: &EvalOptions,
) -> Result<(EvalSummary, Vec<Recording>), EvalError> {
    let tasks = factory.task_count();
    if options.task.is_some() || options.goal.is_some() || tasks == 0 {
        return evaluate_episodes(factory, policy, reference, options);
    }
    let mut each = Vec::with_capacity(tasks);
    let mut recordings = Vec::new();
    for t in 1..=tasks {
        let one_task = EvalOptions {
            seed: task_seed(options.seed, t),
            task: Some(t),
            ..*options
        };
        let (summary, recorded) = evaluate_episodes(factory, policy, reference, &one_task)?;
        let offset = (t - 1) * options.episodes;
        recordings.extend(recorded.into_iter().map(|mut r| {
            r.episode += offset;
            r
        }));
        each.push(summary);
    }
    Ok((combine_tasks(&each, options.seed), recordings))
}

/// One summary over per-task summaries of equal episode counts.
fn combine_tasks(each: &[EvalSummary], seed: u64) -> EvalSummary {
    let n_tasks = each.len().max(1) as f64;
    let successes: Vec<bool> = each.iter().flat_map(|s| s.successes.clone()).collect();
    let final_distances: Vec<f64> = each
        .iter()
        .flat_map(|s| s.final_distances.clone())
        .collect();
    let n = successes.len().max(1) as f64;
    let p = each.iter().map(|s| s.success_rate).sum::<f64>() / n_tasks;
    EvalSummary {
        env: each.first().map_or(String::new(), |s| s.env.clone()),
        episodes: successes.len(),
        seed,
        success_rate: p,
        stderr: (p * (1.0 - p) / n).sqrt(),
        mean_final_distance: final_distances.iter().sum::<f64>() / n,
        mean_length: each.iter().map(|s| s.mean_length).sum::<f64>() / n_tasks,
        successes,
        final_distances,
        mean_subtasks: None,
        subtasks: None,
        goal: None,
        task: None,
        per_task: each
            .iter()
            .map(|s| TaskResult {
                task: s.task.unwrap_or(0),
                episodes: s.episodes,
                success_rate: s.success_rate,
                stderr: s.stderr,
                mean_final_distance: s.mean_final_distance,
            })
            .collect(),
    }
}

/// The episodes of one evaluation: one goal distribution, or one task.
fn evaluate_episodes(
    factory: &EnvFactory,
    policy: &mut Policy<'_>,
    reference: Option<&[f32]>,
    options: &EvalOptions,
) -> Result<(EvalSummary, Vec<Recording>), EvalError> {
    let EvalOptions {
        episodes,
        seed,
        record,
        goal,
        task,
    } = *options;
    struct Episode {
        env: Box<dyn Env>,
        /// What the policy sees: the state observation, or its image on a pixel benchmark.
        obs: Vec<f32>,
        goal: Vec<f32>,
        success: bool,
        distance: f64,
        subtasks: Option<usize>,
        length: usize,
        live: bool,
        recording: Option<Recording>,
    }
    let mut eps: Vec<Episode> = (0..episodes)
        .map(|i| -> Result<Episode, EnvError> {
            let mut env = factory.make()?;
            env.set_task(task)?;
            let mut obs = env.reset(episode_seed(seed, i));
            if let Some(g) = goal {
                let name = env.spec().name.clone();
                env.as_maze_mut()
                    .ok_or(EnvError::NotAMaze { env: name })?
                    .set_goal_xy(g)?;
                // A render shows the goal marker where it now is.
                obs = env.observation();
            }
            let goal = env.goal_observation(reference);
            let distance = env.goal_distance();
            let recording = (i < record).then(|| Recording {
                episode: i,
                states: vec![env.sim_state()],
                success: vec![false],
            });
            Ok(Episode {
                env,
                obs,
                goal,
                success: false,
                distance,
                subtasks: None,
                length: 0,
                live: true,
                recording,
            })
        })
        .collect::<Result<_, _>>()?;
    let obs_dim = factory.spec().observation_len();
    loop {
        let live: Vec<usize> = (0..eps.len()).filter(|&i| eps[i].live).collect();
        if live.is_empty() {
            break;
        }
        let mut obs = Matrix::with_cols(obs_dim);
        let mut goals = Matrix::with_cols(obs_dim);
        for &i in &live {
            obs.push_row(&eps[i].obs);
            goals.push_row(&eps[i].goal);
        }
        let actions = policy(&obs, &goals).map_err(EvalError::Policy)?;
        if actions.rows != live.len() {
            return Err(EvalError::Policy(format!(
                "policy returned {} actions for {} observations",
                actions.rows,
                live.len()
            )));
        }
        let mut live_eps: Vec<(&mut Episode, &[f32])> = Vec::with_capacity(live.len());
        let mut k = 0;
        for (i, e) in eps.iter_mut().enumerate() {
            if e.live {
                debug_assert_eq!(live[k], i);
                live_eps.push((e, actions.row(k)));
                k += 1;
            }
        }
        live_eps
            .par_iter_mut()
            .try_for_each(|(e, a)| -> Result<(), EnvError> {
                let s = e.env.step(a)?;
                e.success |= s.success;
                e.distance = s.distance;
                e.subtasks = s.subtasks;
                e.length += 1;
                e.obs = s.obs;
                e.live = !(s.terminated || s.truncated);
                if let Some(r) = &mut e.recording {
                    r.states.push(e.env.sim_state());
                    r.success.push(s.success);
                }
                Ok(())
            })?;
    }
    let n = episodes.max(1) as f64;
    let recordings = eps.iter_mut().filter_map(|e| e.recording.take()).collect();
    let successes: Vec<bool> = eps.iter().map(|e| e.success).collect();
    let p = successes.iter().filter(|&&s| s).count() as f64 / n;
    let subtasks: Option<Vec<usize>> = eps.iter().map(|e| e.subtasks).collect();
    let summary = EvalSummary {
        env: factory.spec().name.clone(),
        episodes,
        seed,
        success_rate: p,
        stderr: (p * (1.0 - p) / n).sqrt(),
        mean_final_distance: eps.iter().map(|e| e.distance).sum::<f64>() / n,
        mean_length: eps.iter().map(|e| e.length as f64).sum::<f64>() / n,
        successes,
        final_distances: eps.iter().map(|e| e.distance).collect(),
        mean_subtasks: subtasks
            .as_ref()
            .map(|s| s.iter().sum::<usize>() as f64 / n),
        subtasks,
        goal,
        task,
        per_task: Vec::new(),
    };
    Ok((summary, recordings))
}

/// A policy of uniformly random actions in the environment's bounds (a floor for comparisons).
pub fn random_policy(
    factory: &EnvFactory,
    seed: u64,
) -> impl FnMut(&Matrix, &Matrix) -> Result<Matrix, String> {
    let spec = factory.spec().clone();
    let mut r = rng::stream(seed, "random-policy", 0);
    move |obs: &Matrix, _goals: &Matrix| {
        let data = (0..obs.rows * spec.act_dim)
            .map(|k| {
                r.random_range(
                    spec.action_low[k % spec.act_dim]..=spec.action_high[k % spec.act_dim],
                )
            })
            .collect();
        Ok(Matrix::new(obs.rows, spec.act_dim, data))
    }
}
