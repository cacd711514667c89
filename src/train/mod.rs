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
use crate::data::{D4rlFile, DataError, Dataset, ReadParts};
use crate::envs::{EnvError, EnvFactory};
use crate::eval::{self, EvalError, EvalSummary};
use crate::fsx;
pub mod along_path;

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
    #[error(transparent)]
    Lock(#[from] crate::lock::LockError),
}

crate::error_kind!(TrainError);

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
            TrainError::Lock(e) => e.kind(),
        }
    }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> TrainError + '_ {
    move |source| TrainError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// What `checkpoint/state.json` records: the counters, and what the checkpoint belongs to, so
/// a resume or an evaluation refuses a checkpoint that is not the run's.
/// Read here on resume, and by the sweep's records, which park and bring back checkpoints.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct CheckpointState {
    /// Updates completed.
    pub(crate) step: u64,
    pub(crate) agent: String,
    /// SHA-256 of the run's config.toml with its dataset line left out ([`config_digest`]);
    /// absent in checkpoints written before it was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) config_sha256: Option<String>,
    /// SHA-256 of the dataset file the run trained on; absent in older checkpoints.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) dataset_sha256: Option<String>,
}

/// SHA-256 of a run's config.toml as written, without its `dataset = ...` line: the path
/// names where the data was, which may move with the run folder (the data itself is checked by
/// its own digest). The file's bytes, not the parsed settings: a later build that adds a key
/// reads the same file as the same run.
fn config_digest(run: &RunDir) -> Result<String, TrainError> {
    let path = run.config();
    let text = fs::read_to_string(&path).map_err(io(&path))?;
    Ok(config_text_digest(&text))
}

/// [`config_digest`] of a config.toml's text.
pub(crate) fn config_text_digest(text: &str) -> String {
    let kept: String = text
        .lines()
        .filter(|l| !l.trim_start().starts_with("dataset ="))
        .map(|l| format!("{l}\n"))
        .collect();
    crate::fsx::sha256_bytes(kept.as_bytes())
}

/// What a checkpoint must match to be a run's: its agent, its total, its config.toml and its
/// dataset.
pub(crate) struct RunIdentity<'a> {
    pub(crate) agent: &'a str,
    pub(crate) total: u64,
    /// [`config_text_digest`] of the run's config.toml.
    pub(crate) config_sha256: String,
    /// The dataset and its SHA-256; `None` where the dataset is not there yet to be read (a
    /// parked record brought back before the sweep collects its data).
    pub(crate) dataset: Option<(&'a Path, String)>,
}

impl CheckpointState {
    /// Why this checkpoint is not the run's, if it is not: another agent wrote it, it is past
    /// the run's total, or it was written for another config.toml or dataset. A digest the
    /// checkpoint does not record (one written before digests were) is not compared.
    pub(crate) fn mismatch(&self, run: &RunIdentity<'_>) -> Option<String> {
        if self.agent != run.agent {
            return Some(format!(
                "the checkpoint was written by a {} agent, and the run trains {}",
                self.agent, run.agent
            ));
        }
        if self.step > run.total {
            return Some(format!(
                "the checkpoint says {} updates are done, past the run's {}",
                self.step, run.total
            ));
        }
        if self
            .config_sha256
            .as_ref()
            .is_some_and(|want| *want != run.config_sha256)
        {
            return Some(
                "config.toml has changed since the checkpoint was written (its SHA-256 differs)"
                    .into(),
            );
        }
        if let (Some(want), Some((path, sha))) = (&self.dataset_sha256, &run.dataset) {
            if want != sha {
                return Some(format!(
                    "the dataset {} is not the file the run trained on (SHA-256 {sha}, the checkpoint's {want})",
                    path.display()
                ));
            }
        }
        None
    }
}

impl RunDir {
    /// The checkpoint's completed-update count, after checking that the checkpoint belongs to
    /// this run (`None`: the run has no checkpoint yet). A checkpoint folder without a state, or
    /// one that is not the run's ([`CheckpointState::mismatch`]), is refused with what differs.
    fn checked_checkpoint_step(&self, run: &RunIdentity<'_>) -> Result<Option<u64>, TrainError> {
        let path = self.checkpoint_state();
        let refuse = |why: String| {
            TrainError::Resume {
            path: self.checkpoint(),
            why: format!("{why}; this checkpoint is not the run's: start the run anew (`tempdata train ... --out {} --force`) or move the folder away", self.0.display()),
        }
        };
        if !path.exists() {
            if self.checkpoint().exists() {
                return Err(refuse("the checkpoint folder holds no state.json".into()));
            }
            return Ok(None);
        }
        let state = self.read_checkpoint_state()?;
        match state.mismatch(run) {
            Some(why) => Err(refuse(why)),
            None => Ok(Some(state.step)),
        }
    }

    fn read_checkpoint_state(&self) -> Result<CheckpointState, TrainError> {
        let path = self.checkpoint_state();
        let text = fs::read_to_string(&path).map_err(|e| TrainError::Resume {
            path: path.clone(),
            why: format!("the checkpoint state cannot be read: {e}"),
        })?;
        serde_json::from_str(&text).map_err(|e| TrainError::Resume {
            path,
            why: format!("the checkpoint state does not parse: {e}"),
        })
    }
}

/// The SHA-256 of the dataset a configuration names.
fn dataset_digest(cfg: &TrainConfig) -> Result<String, TrainError> {
    let path = cfg.dataset.as_path();
    crate::fsx::sha256_file(path)
        .map(|(hex, _)| hex)
        .map_err(|source| {
            TrainError::Data(crate::data::DataError::Io {
                path: path.to_path_buf(),
                source,
            })
        })
}

pub use crate::run::RunDir;

impl RunDir {
    /// Reads the resolved configuration of an existing run.
    pub fn read_config(&self) -> Result<TrainConfig, TrainError> {
        let path = self.config();
        let refuse = |why: String| TrainError::Resume {
            path: path.clone(),
            why,
        };
        // Capped: a report reads the config.toml of run folders others give us.
        let bytes = fs::File::open(&path)
            .and_then(|file| fsx::read_capped(file, &path, fsx::SMALL_FILE_MAX))
            .map_err(|e| {
                refuse(match e.kind() {
                    std::io::ErrorKind::NotFound => format!(
                        "not a run folder (no config.toml; `tempdata train --out {}` makes one)",
                        self.0.display()
                    ),
                    _ => format!("config.toml cannot be read: {e}"),
                })
            })?;
        let text =
            String::from_utf8(bytes).map_err(|_| refuse("config.toml is not UTF-8 text".into()))?;
        toml::from_str(&text).map_err(|e| TrainError::Resume {
            path,
            why: format!("config.toml does not parse: {e}"),
        })
    }

    /// The completed-update count of the last checkpoint, if any.
    pub fn checkpoint_step(&self) -> Result<Option<u64>, TrainError> {
        if !self.checkpoint_state().exists() {
            return Ok(None);
        }
        Ok(Some(self.read_checkpoint_state()?.step))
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
    crate::fit::check_file(&file, path, factory)?;
    let mut dataset = Dataset::from_d4rl(&file);
    if factory.spec().filter_terminals {
        dataset = dataset.without_terminal_transitions();
    }
    dataset.truncate_observations(factory.spec().obs_dim);
    crate::fit::check_images(&dataset, path, factory.spec())?;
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
    let options = eval::EvalOptions::new(episodes, seed);
    Ok(evaluate_agent_recorded(agent, factory, reference, &options)?.0)
}

/// [`evaluate_agent`], also recording the states of the first `record` episodes (for videos),
/// with a goal x-y or a task in place of the environment's own ([`eval::evaluate_recorded`]).
pub fn evaluate_agent_recorded(
    agent: &dyn Agent,
    factory: &EnvFactory,
    reference: &[f32],
    options: &eval::EvalOptions,
) -> Result<(EvalSummary, Vec<eval::Recording>), TrainError> {
    evaluate_agent_planned(agent, None, factory, reference, options)
}

/// [`evaluate_agent_recorded`], the skill policy steered by test-time planning where `plan` is
/// given (`eval::plan`).
pub fn evaluate_agent_planned(
    agent: &dyn Agent,
    plan: Option<&eval::plan::Planner>,
    factory: &EnvFactory,
    reference: &[f32],
    options: &eval::EvalOptions,
) -> Result<(EvalSummary, Vec<eval::Recording>), TrainError> {
    let mut policy = eval::plan::agent_policy(agent, plan)?;
    Ok(eval::evaluate_recorded(
        factory,
        &mut *policy,
        Some(reference),
        options,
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
    /// Checkpoint every this many updates instead of the configuration's `checkpoint_interval`
    /// (how often work is saved does not change what is trained, so it is not a setting of the
    /// run: `sweep --checkpoint-every`).
    pub checkpoint_every: Option<u64>,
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
    crate::fit::check_observations(cfg, factory.spec()).map_err(TrainError::Config)?;
    let data = load_dataset(&cfg.dataset, &factory)?;
    check_fits(cfg, &data.dataset)?;
    let dataset_sha256 = dataset_digest(cfg)?;
    let mut agent = agents::build(cfg, data.dataset.clone(), &opts.device)?;
    let total = agent.total_steps();
    if !opts.resume {
        run.start_fresh(&toml::to_string(cfg).map_err(|e| TrainError::Config(e.to_string()))?)?;
    }
    let identity = RunIdentity {
        agent: cfg.agent.name(),
        total,
        config_sha256: config_digest(run)?,
        dataset: Some((&cfg.dataset, dataset_sha256)),
    };

    let mut start = 0;
    if opts.resume {
        run.recover()?;
        if let Some(step) = run.checked_checkpoint_step(&identity)? {
            agent
                .load(&run.checkpoint())
                .map_err(|e| TrainError::Resume {
                    path: run.checkpoint(),
                    why: format!("the checkpoint cannot be read: {e}"),
                })?;
            start = step;
        }
        run.truncate_metrics(start)?;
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
        let every = opts.checkpoint_every.unwrap_or(cfg.checkpoint_interval);
        if done % every.max(1) == 0 || done == end {
            save_checkpoint(run, agent.as_ref(), done, &identity)?;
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

/// Refuses a configuration that cannot run on this dataset or this machine before anything is
/// allocated: goal columns past the observation ([`crate::fit`]), or networks whose weights,
/// optimiser state and one batch's activations alone exceed the machine's memory.
fn check_fits(cfg: &TrainConfig, data: &Dataset) -> Result<(), TrainError> {
    crate::fit::check_goal_columns(cfg, data.obs_dim()).map_err(TrainError::Config)?;
    let obs = data.obs_dim();
    let need = cfg.memory_floor_bytes(obs, data.act_dim());
    if let Some(have) = memory_limit_bytes()? {
        if need > have {
            let gib = |b: u64| b as f64 / (1u64 << 30) as f64;
            return Err(TrainError::Config(format!(
                "the networks need at least {:.1} GiB (value_hidden {:?}, actor_hidden {:?}, batch_size {}), more than this machine's {:.1} GiB (MemTotal, the cgroup's memory.max or TEMPDATA_MEMORY_LIMIT): choose smaller widths or a smaller batch",
                gib(need),
                cfg.value_hidden,
                cfg.actor_hidden,
                cfg.batch_size,
                gib(have)
            )));
        }
    }
    Ok(())
}

/// The memory a run may use: the least of the machine's (`MemTotal`), this process's cgroup
/// limit (`memory.max`, as a Slurm job's `--mem` sets it) and `TEMPDATA_MEMORY_LIMIT` (bytes,
/// or with a K, M or G suffix); `None` where none can be read.
fn memory_limit_bytes() -> Result<Option<u64>, TrainError> {
    let meminfo = fs::read_to_string("/proc/meminfo").ok().and_then(|t| {
        let line = t.lines().find(|l| l.starts_with("MemTotal:"))?;
        Some(line.split_whitespace().nth(1)?.parse::<u64>().ok()? * 1024)
    });
    let cgroup = fs::read_to_string("/sys/fs/cgroup/memory.max")
        .ok()
        .and_then(|t| t.trim().parse::<u64>().ok());
    let given = match std::env::var("TEMPDATA_MEMORY_LIMIT") {
        Ok(v) => Some(parse_bytes(&v).ok_or_else(|| {
            TrainError::Config(format!(
                "TEMPDATA_MEMORY_LIMIT = {v:?}: give bytes, or a number with K, M or G"
            ))
        })?),
        Err(_) => None,
    };
    Ok([meminfo, cgroup, given].into_iter().flatten().min())
}

/// `12345`, `512M`, `16G` as bytes (binary units).
fn parse_bytes(s: &str) -> Option<u64> {
    let s = s.trim();
    let (digits, unit) = match s.char_indices().last()? {
        (i, c) if c.is_ascii_alphabetic() => (&s[..i], c.to_ascii_uppercase()),
        _ => (s, 'B'),
    };
    let shift = match unit {
        'B' => 0,
        'K' => 10,
        'M' => 20,
        'G' => 30,
        _ => return None,
    };
    digits.trim().parse::<u64>().ok()?.checked_mul(1 << shift)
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
    let (cfg, mut agent, data) = load_run_untrained(run, device)?;
    let dataset_sha256 = dataset_digest(&cfg)?;
    let identity = RunIdentity {
        agent: cfg.agent.name(),
        total: agent.total_steps(),
        config_sha256: config_digest(run)?,
        dataset: Some((&cfg.dataset, dataset_sha256)),
    };
    let step = run
        .checked_checkpoint_step(&identity)?
        .ok_or_else(|| TrainError::Resume {
            path: run.checkpoint(),
            why: "the run has no checkpoint yet".into(),
        })?;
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
    let data = load_dataset(&cfg.dataset, &factory)?;
    let agent = agents::build(&cfg, data.dataset.clone(), device)?;
    Ok((cfg, agent, data))
}

fn save_checkpoint(
    run: &RunDir,
    agent: &dyn Agent,
    step: u64,
    identity: &RunIdentity<'_>,
) -> Result<(), TrainError> {
    run.save_checkpoint(|tmp| {
        agent.save(tmp).map_err(|e| TrainError::Checkpoint {
            path: tmp.to_path_buf(),
            why: format!("writing: {e}"),
        })?;
        let state = CheckpointState {
            step,
            agent: identity.agent.into(),
            config_sha256: Some(identity.config_sha256.clone()),
            dataset_sha256: identity.dataset.as_ref().map(|(_, sha)| sha.clone()),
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
