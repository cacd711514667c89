//! The training loop and its run folder.
//!
//! A run folder holds everything needed to continue or reproduce a run:
//!
//! ```text
//! runs/NAME/config.toml        the resolved configuration (every knob, every quirk switch)
//! runs/NAME/metrics.jsonl      one object per logged update / evaluation
//! runs/NAME/metrics.csv        the same values in long form: step,phase,name,value
//! runs/NAME/checkpoint/        weights, targets, optimiser moments, buffers, state.json
//! runs/NAME/eval.json          the last evaluation summary
//! ```
//!
//! Checkpoints are written to a temporary folder and swapped in by rename, so a run killed at
//! any moment resumes from its last complete checkpoint. Batches and noise depend only on the
//! seed and the step number, so a resumed run reproduces the uninterrupted one.

use std::fs;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use candle_core::Device;
use serde::{Deserialize, Serialize};

use crate::agents::{self, Agent, Metrics, TrainConfig};
use crate::data::{D4rlFile, DataError, Dataset, Matrix, ReadParts};
use crate::envs::{EnvError, EnvFactory};
use crate::eval::{self, EvalError, EvalSummary};
use crate::fsx;
pub use crate::run::retain_metrics_through;
use crate::run::MetricsLog;

/// Failures of a training or evaluation run.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error(transparent)]
    Data(#[from] DataError),
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error(transparent)]
    Eval(#[from] EvalError),
    #[error("tensor computation: {0}")]
    Nn(#[from] candle_core::Error),
    #[error("{path}: checkpoint: {why}")]
    Checkpoint { path: PathBuf, why: String },
    #[error("training diverged at update {step}: non-finite {metrics} (check the dataset's values and the learning rate)")]
    Diverged { step: u64, metrics: String },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Write(#[from] crate::fsx::WriteError),
    #[error("invalid configuration: {0}")]
    Config(String),
    #[error("distance probe failed: {0}")]
    Probe(String),
    #[error("{path}: {why}")]
    Resume { path: PathBuf, why: String },
}

impl TrainError {
    pub fn kind(&self) -> crate::ErrorKind {
        use crate::ErrorKind as K;
        match self {
            TrainError::Data(e) => e.kind(),
            TrainError::Env(e) => e.kind(),
            TrainError::Eval(e) => e.kind(),
            TrainError::Nn(_) | TrainError::Diverged { .. } => K::Internal,
            TrainError::Io { .. } | TrainError::Write(_) | TrainError::Checkpoint { .. } => K::Io,
            TrainError::Config(_) | TrainError::Probe(_) => K::Usage,
            TrainError::Resume { .. } => K::BadInput,
        }
    }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> TrainError + '_ {
    move |source| TrainError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// What `checkpoint/state.json` records.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct CheckpointState {
    /// Updates completed.
    step: u64,
    agent: String,
}

pub use crate::run::RunDir;

impl RunDir {
    /// Reads the resolved configuration of an existing run.
    pub fn read_config(&self) -> Result<TrainConfig, TrainError> {
        let path = self.config();
        let text = fs::read_to_string(&path).map_err(io(&path))?;
        toml::from_str(&text).map_err(|e| TrainError::Resume {
            path,
            why: format!("config.toml does not parse: {e}"),
        })
    }

    /// The completed-update count of the last checkpoint, if any.
    pub fn checkpoint_step(&self) -> Result<Option<u64>, TrainError> {
        let path = self.checkpoint_state();
        if !path.exists() {
            return Ok(None);
        }
        let text = fs::read_to_string(&path).map_err(io(&path))?;
        let s: CheckpointState = serde_json::from_str(&text).map_err(|e| TrainError::Resume {
            path,
            why: format!("the checkpoint state does not parse: {e}"),
        })?;
        Ok(Some(s.step))
    }
}

/// A loaded dataset with what evaluation needs from it.
pub struct LoadedData {
    pub dataset: Arc<Dataset>,
    /// The first observation: HIQL/TempDATA fill the goal observation's non-position dims from it.
    pub reference: Vec<f32>,
}

/// Reads and checks a dataset for an environment.
pub fn load_dataset(path: &Path, factory: &EnvFactory) -> Result<LoadedData, TrainError> {
    // Agents read the core keys, and the images on pixel benchmarks only.
    let parts = ReadParts {
        pixels: factory.spec().pixels.is_some(),
        extras: false,
    };
    let file = D4rlFile::read_parts(path, parts)?;
    file.check_env(path, factory.spec())?;
    file.check_model(path, factory)?;
    let mut dataset = Dataset::from_d4rl(&file);
    if factory.spec().filter_terminals {
        dataset = dataset.without_terminal_transitions();
    }
    dataset.truncate_observations(factory.spec().obs_dim);
    if let Some(side) = factory.spec().pixels {
        match dataset
            .frames
            .as_ref()
            .map(|f| (f.pixels.height, f.pixels.width))
        {
            None => {
                let what = format!(
                    "the file has no {:?} images, and {} observes {side}x{side} renders: add them with `tempdata dataset render {} --env {} --out FILE`",
                    crate::data::PIXELS_KEY,
                    factory.spec().name,
                    path.display(),
                    factory.spec().name
                );
                return Err(DataError::EnvMismatch {
                    path: path.to_path_buf(),
                    env: factory.spec().name.clone(),
                    what,
                }
                .into());
            }
            Some((h, w)) if (h, w) != (side, side) => {
                return Err(DataError::Shape {
                    path: path.to_path_buf(),
                    key: crate::data::PIXELS_KEY.into(),
                    shape: vec![h, w, 3],
                    expected: format!("{side}x{side}x3 images for {}", factory.spec().name),
                }
                .into())
            }
            Some(_) => {}
        }
    }
    // HIQL clips dataset actions to ±(1 − 1e−5) so log-probabilities stay finite at the bounds.
    for a in dataset.actions.data.iter_mut() {
        *a = a.clamp(-1.0 + 1e-5, 1.0 - 1e-5);
    }
    if dataset.is_empty() {
        return Err(DataError::Empty {
            path: path.to_path_buf(),
        }
        .into());
    }
    let reference = file.observations.row(0).to_vec();
    Ok(LoadedData {
        dataset: Arc::new(dataset),
        reference,
    })
}

/// Evaluates an agent's deterministic policy.
pub fn evaluate_agent(
    agent: &dyn Agent,
    factory: &EnvFactory,
    reference: &[f32],
    episodes: usize,
    seed: u64,
) -> Result<EvalSummary, TrainError> {
    Ok(evaluate_agent_recorded(agent, factory, reference, episodes, seed, 0, None)?.0)
}

/// [`evaluate_agent`], also recording the states of the first `record` episodes (for videos).
pub fn evaluate_agent_recorded(
    agent: &dyn Agent,
    factory: &EnvFactory,
    reference: &[f32],
    episodes: usize,
    seed: u64,
    record: usize,
    goal: Option<[f64; 2]>,
) -> Result<(EvalSummary, Vec<eval::Recording>), TrainError> {
    let mut policy = |o: &Matrix, g: &Matrix| agent.act(o, g).map_err(|e| e.to_string());
    Ok(eval::evaluate_recorded(
        factory,
        &mut policy,
        Some(reference),
        episodes,
        seed,
        record,
        goal,
    )?)
}

/// Progress report after each update.
pub struct Progress<'a> {
    pub step: u64,
    pub total: u64,
    pub phase: &'static str,
    pub metrics: &'a Metrics,
}

/// What a finished run produced.
pub struct TrainOutcome {
    pub agent: Box<dyn Agent>,
    pub eval: Option<EvalSummary>,
    pub steps: u64,
    pub wall_s: f64,
}

/// Options of one call to [`train`].
pub struct TrainOptions<'a> {
    pub device: Device,
    /// Continue from the run folder's checkpoint.
    pub resume: bool,
    /// Stop after this many completed updates (for tests of interruption); `None` runs to the end.
    pub stop_after: Option<u64>,
    /// Skip the final evaluation.
    pub skip_final_eval: bool,
    pub progress: &'a mut dyn FnMut(Progress<'_>),
}

/// Trains (or resumes) the run in `run`.
pub fn train(
    run: &RunDir,
    cfg: &TrainConfig,
    opts: TrainOptions<'_>,
) -> Result<TrainOutcome, TrainError> {
    cfg.validate().map_err(TrainError::Config)?;
    let factory = EnvFactory::new(&cfg.env)?;
    match (factory.spec().pixels, cfg.encoder) {
        (Some(_), None) => {
            return Err(TrainError::Config(format!(
                "{} observes pixels: set an encoder (encoder = \"impala_small\" or \"conv\")",
                cfg.env
            )))
        }
        (None, Some(e)) => {
            return Err(TrainError::Config(format!(
            "encoder {e:?} is for pixel benchmarks; {} observes states (use encoder = \"none\")",
            cfg.env
        )))
        }
        _ => {}
    }
    let data = load_dataset(Path::new(&cfg.dataset), &factory)?;
    let mut agent = agents::build(cfg, data.dataset.clone(), &opts.device)?;
    let total = agent.total_steps();

    let mut start = 0;
    if opts.resume {
        run.recover()?;
        if let Some(step) = run.checkpoint_step()? {
            agent
                .load(&run.checkpoint())
                .map_err(|e| TrainError::Resume {
                    path: run.checkpoint(),
                    why: format!("the checkpoint cannot be read: {e}"),
                })?;
            start = step;
        }
        run.truncate_metrics(start)?;
    } else {
        run.start_fresh(&toml::to_string(cfg).map_err(|e| TrainError::Config(e.to_string()))?)?;
    }
    let mut log = MetricsLog::open(run, true)?;
    let started = Instant::now();
    let end = opts.stop_after.map_or(total, |s| s.min(total));
    let mut last_eval = None;
    for step in start..end {
        let phase = agent.phase(step);
        let done = step + 1;
        let logged = done % cfg.log_interval.max(1) == 0 || done == total;
        let metrics = if logged {
            agent.train_step(step)?
        } else {
            agent.train_step_unlogged(step)?
        };
        if metrics.iter().any(|(_, v)| !v.is_finite()) {
            let bad: Vec<String> = metrics
                .iter()
                .filter(|(_, v)| !v.is_finite())
                .map(|(k, _)| k.clone())
                .collect();
            return Err(TrainError::Diverged {
                step: done,
                metrics: bad.join(", "),
            });
        }
        if logged {
            log.write(done, phase, &metrics, started.elapsed().as_secs_f64())?;
        }
        if cfg.eval_interval > 0 && done % cfg.eval_interval == 0 && done < total {
            let e = evaluate_agent(
                agent.as_ref(),
                &factory,
                &data.reference,
                cfg.eval_episodes,
                cfg.seed,
            )?;
            write_eval_row(&mut log, done, &e)?;
            last_eval = Some(e);
        }
        if done % cfg.checkpoint_interval.max(1) == 0 || done == end {
            save_checkpoint(run, agent.as_ref(), done, cfg)?;
        }
        (opts.progress)(Progress {
            step: done,
            total,
            phase,
            metrics: &metrics,
        });
    }
    let finished = end == total;
    // A resumed run that had finished and been evaluated has nothing left to do: evaluating
    // again would log its final evaluation twice.
    let evaluated_before = opts.resume && start == total && run.eval().exists();
    if finished && !opts.skip_final_eval && !evaluated_before {
        let e = evaluate_agent(
            agent.as_ref(),
            &factory,
            &data.reference,
            cfg.eval_episodes,
            cfg.seed,
        )?;
        write_eval_row(&mut log, total, &e)?;
        fsx::write_bytes(
            &run.eval(),
            serde_json::to_string_pretty(&e)
                .expect("invariant: summary serialises")
                .as_bytes(),
        )?;
        last_eval = Some(e);
    }
    Ok(TrainOutcome {
        agent,
        eval: last_eval,
        steps: end,
        wall_s: started.elapsed().as_secs_f64(),
    })
}

/// Loads the agent of a finished (or checkpointed) run for evaluation.
pub fn load_run(
    run: &RunDir,
    device: &Device,
) -> Result<(TrainConfig, Box<dyn Agent>, LoadedData, u64), TrainError> {
    if !run.config().exists() {
        return Err(TrainError::Resume {
            path: run.0.clone(),
            why: "not a run folder (no config.toml; `tempdata train --out` makes one)".into(),
        });
    }
    let step = run.checkpoint_step()?.ok_or_else(|| TrainError::Resume {
        path: run.checkpoint(),
        why: "the run has no checkpoint yet".into(),
    })?;
    let (cfg, mut agent, data) = load_run_untrained(run, device)?;
    agent
        .load(&run.checkpoint())
        .map_err(|e| TrainError::Resume {
            path: run.checkpoint(),
            why: format!("the checkpoint cannot be read: {e}"),
        })?;
    Ok((cfg, agent, data, step))
}

/// The agent of a run as its training started: the run's config and seed, no update yet. The
/// floor a trained run is compared against; needs no checkpoint.
pub fn load_run_untrained(
    run: &RunDir,
    device: &Device,
) -> Result<(TrainConfig, Box<dyn Agent>, LoadedData), TrainError> {
    let cfg = run.read_config()?;
    let factory = EnvFactory::new(&cfg.env)?;
    let data = load_dataset(Path::new(&cfg.dataset), &factory)?;
    let agent = agents::build(&cfg, data.dataset.clone(), device)?;
    Ok((cfg, agent, data))
}

fn save_checkpoint(
    run: &RunDir,
    agent: &dyn Agent,
    step: u64,
    cfg: &TrainConfig,
) -> Result<(), TrainError> {
    run.save_checkpoint(|tmp| {
        agent.save(tmp).map_err(|e| TrainError::Checkpoint {
            path: tmp.to_path_buf(),
            why: format!("writing: {e}"),
        })?;
        let state = CheckpointState {
            step,
            agent: cfg.agent.name().into(),
        };
        fs::write(
            tmp.join("state.json"),
            serde_json::to_string(&state).expect("invariant: state serialises"),
        )
        .map_err(io(tmp))?;
        Ok(())
    })
}

/// Logs an evaluation as a metrics row of its own (`phase = "eval"`).
fn write_eval_row(log: &mut MetricsLog, step: u64, e: &EvalSummary) -> Result<(), TrainError> {
    let mut m = vec![
        ("eval/success_rate".to_string(), e.success_rate),
        ("eval/stderr".to_string(), e.stderr),
        (
            "eval/mean_final_distance".to_string(),
            e.mean_final_distance,
        ),
    ];
    if let Some(s) = e.mean_subtasks {
        m.push(("eval/mean_subtasks".to_string(), s));
    }
    Ok(log.write(step, "eval", &m, 0.0)?)
}
