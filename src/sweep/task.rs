//! One run of a sweep, as the local pool and each Slurm array task execute it: train (or resume
//! from the checkpoint a killed attempt left), evaluate on the sweep's evaluation seed, write
//! `eval.json` and the manifest. Running it again on a finished run does nothing.

use std::path::{Path, PathBuf};
use std::time::Instant;

use candle_core::Device;
use serde::{Deserialize, Serialize};

use super::manifest::{self, CpuInfo, DatasetInfo, Manifest, SweepEntry};
use super::plan::{Plan, PlannedRun};
use crate::agents::TrainConfig;
use crate::eval::EvalSummary;
use crate::train::{self, RunDir, TrainError, TrainOptions};

/// Where a run stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunState {
    /// No folder yet.
    New,
    /// Started, not finished (killed, failed or still running): the next attempt resumes it.
    Started,
    /// Evaluated on the sweep's evaluation plan, with the settings the sweep file gives it.
    Finished,
    /// Finished, but the sweep file now gives it other settings: running it again is refused
    /// with the keys that changed, as for a started run, so a report never mixes the two.
    Changed,
}

/// What `.progress` in a running run's folder says (the pool and the Slurm watcher read it).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ProgressFile {
    pub step: u64,
    pub total: u64,
}

pub fn manifest_path(dir: &Path) -> PathBuf {
    dir.join("manifest.json")
}

pub fn progress_path(dir: &Path) -> PathBuf {
    dir.join(".progress")
}

/// Where `run` stands on disk.
pub fn state(plan: &Plan, run: &PlannedRun) -> RunState {
    match manifest::read(&manifest_path(&run.dir)) {
        Some(m) if m.finished && m.eval == plan.eval && RunDir(run.dir.clone()).eval().exists() => {
            if changes_against(plan, run, Some(&m)).is_empty() {
                RunState::Finished
            } else {
                RunState::Changed
            }
        }
        _ if run.dir.join("config.toml").exists() => RunState::Started,
        _ => RunState::New,
    }
}

/// Updates done so far by a run (from its progress file, else its checkpoint).
pub fn steps_done(run: &PlannedRun) -> u64 {
    let from_file = std::fs::read_to_string(progress_path(&run.dir))
        .ok()
        .and_then(|t| serde_json::from_str::<ProgressFile>(&t).ok())
        .map(|p| p.step);
    from_file
        .or_else(|| RunDir(run.dir.clone()).checkpoint_step().ok().flatten())
        .unwrap_or(0)
}

/// What the sweep file now gives a finished run otherwise: the settings of
/// [`changed_settings`], and `dataset.collect` when its manifest records other collection flags
/// for its dataset than the sweep's (manifests from before the flags were recorded say nothing,
/// and the dataset's own note guards those: `datasets::check_collected`).
pub fn changes(plan: &Plan, run: &PlannedRun) -> Vec<String> {
    changes_against(plan, run, manifest::read(&manifest_path(&run.dir)).as_ref())
}

/// [`changes`] against a manifest already read from the run's folder.
fn changes_against(plan: &Plan, run: &PlannedRun, recorded: Option<&Manifest>) -> Vec<String> {
    let mut keys = changed_settings(run);
    if let Some(then) = recorded.and_then(|m| m.dataset.collect.as_ref()) {
        if plan
            .dataset_of(run)
            .and_then(|d| d.collect_flags())
            .as_ref()
            != Some(then)
        {
            keys.push("dataset.collect".into());
        }
    }
    keys
}

/// The settings (`a.b` keys) of the run's `config.toml` that the sweep file now gives otherwise,
/// the dataset's path aside: it names the folder the run trained in, which may have moved (the
/// manifest's SHA-256 identifies the data). An unreadable configuration counts as changed.
pub fn changed_settings(run: &PlannedRun) -> Vec<String> {
    match RunDir(run.dir.clone()).read_config() {
        Ok(written) => {
            let mut planned = run.cfg.clone();
            planned.dataset = written.dataset.clone();
            differing_keys(&written, &planned)
        }
        Err(_) => vec!["config.toml".into()],
    }
}

/// The keys whose values differ between two configurations (`a.b` paths), leaving out the agent
/// sections that neither configuration's agent reads ([`crate::agents::AgentKind::sections`]): a GC-IQL run is
/// the same run whatever `[tempdata]` says, so a changed TempDATA default does not make it stale.
fn differing_keys(a: &TrainConfig, b: &TrainConfig) -> Vec<String> {
    use crate::agents::config::AGENT_SECTIONS;
    let leaves = |c: &TrainConfig| {
        crate::agents::config::toml_leaves(
            &toml::Value::try_from(c).expect("invariant: configs serialise"),
        )
    };
    let read = |key: &str| {
        let section = key.split('.').next().unwrap_or(key);
        !AGENT_SECTIONS.contains(&section)
            || a.agent.sections().contains(&section)
            || b.agent.sections().contains(&section)
    };
    let (la, lb) = (leaves(a), leaves(b));
    la.iter()
        .filter(|x| !lb.contains(x) && read(&x.0))
        .map(|(k, _)| k.clone())
        .collect()
}

/// Trains and evaluates one run of the plan; returns its evaluation (`None` if it had finished
/// before). `checkpoint_every` overrides how often it checkpoints ([`TrainOptions`]). Errors are
/// also recorded in the run's manifest.
pub fn execute(
    plan: &Plan,
    run: &PlannedRun,
    threads: usize,
    checkpoint_every: Option<u64>,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<Option<EvalSummary>, TrainError> {
    if state(plan, run) == RunState::Finished {
        return Ok(None);
    }
    let dir = RunDir(run.dir.clone());
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| TrainError::Io { path, source }
    };
    std::fs::create_dir_all(&run.dir).map_err(io(&run.dir))?;
    // One writer per run folder: a second sweep on the same `--out` stops at this run.
    let _lock = crate::lock::FolderLock::acquire(&run.dir)?;
    let resume = dir.config().exists();
    if resume {
        let written = dir.read_config()?;
        let changed = differing_keys(&written, &run.cfg);
        if !changed.is_empty() {
            return Err(TrainError::Resume {
                path: dir.config(),
                why: format!("the sweep file now gives this run other settings ({}); restore them, or move the run folder away to start it anew", changed.join(", ")),
            });
        }
    }
    let data_path = run.cfg.dataset.as_path();
    let (sha256, bytes) = manifest::file_digest(data_path).map_err(io(data_path))?;
    let previous = manifest::read(&manifest_path(&run.dir));
    let mut m = Manifest {
        tempdata_version: env!("CARGO_PKG_VERSION").into(),
        git_commit: manifest::GIT_COMMIT.into(),
        builds: manifest::builds_after(previous.as_ref(), manifest::GIT_COMMIT),
        mujoco_version: {
            let v = crate::sim::mujoco_version();
            format!("{}.{}.{}", v / 100, v / 10 % 10, v % 10)
        },
        host: manifest::host_name(),
        cpu: CpuInfo::detect(),
        threads,
        sweep: SweepEntry {
            name: plan.name.clone(),
            file: plan.file.display().to_string(),
            task: run.task.clone(),
            method: run.method.clone(),
            agent: run.agent.name().into(),
            variant: run.variant.clone(),
            seed: run.seed,
        },
        dataset: DatasetInfo {
            path: run.cfg.dataset.display().to_string(),
            bytes,
            sha256,
            collect: plan.dataset_of(run).and_then(|d| d.collect_flags()),
        },
        model: Some(
            crate::envs::EnvFactory::new(&run.cfg.env)?
                .model_info()
                .clone(),
        ),
        config: serde_json::to_value(&run.cfg).expect("invariant: configs serialise"),
        updates: run.updates,
        eval: plan.eval,
        attempts: previous.as_ref().map_or(0, |p| p.attempts) + 1,
        wall_s: previous.as_ref().map_or(0.0, |p| p.wall_s),
        cpu_s: previous.as_ref().map_or(0.0, |p| p.cpu_s),
        finished: false,
        error: None,
    };
    if let Some(p) = &previous {
        if p.dataset.sha256 != m.dataset.sha256 {
            return Err(TrainError::Resume {
                path: manifest_path(&run.dir),
                why: format!(
                    "the dataset {} changed since this run started (SHA-256 {} then, {} now)",
                    m.dataset.path, p.dataset.sha256, m.dataset.sha256
                ),
            });
        }
    }
    if let Some((then, now)) = previous
        .as_ref()
        .and_then(|p| p.model.as_ref())
        .zip(m.model.as_ref())
        .filter(|(then, now)| then.sha256 != now.sha256)
    {
        return Err(TrainError::Resume {
            path: manifest_path(&run.dir),
            why: format!(
                "the simulator model changed since this run started ({} SHA-256 {} then, {} SHA-256 {} now)",
                then.file, then.sha256, now.file, now.sha256
            ),
        });
    }
    write_manifest(&run.dir, &m)?;
    let (wall0, cpu0) = (Instant::now(), manifest::process_cpu_seconds());
    let (base_wall, base_cpu) = (m.wall_s, m.cpu_s);
    let result = train_and_evaluate(plan, run, resume, checkpoint_every, progress);
    m.wall_s = base_wall + wall0.elapsed().as_secs_f64();
    m.cpu_s = base_cpu + (manifest::process_cpu_seconds() - cpu0);
    match &result {
        Ok(_) => m.finished = true,
        Err(e) => m.error = Some(e.to_string()),
    }
    write_manifest(&run.dir, &m)?;
    let _ = std::fs::remove_file(progress_path(&run.dir));
    result.map(Some)
}

fn train_and_evaluate(
    plan: &Plan,
    run: &PlannedRun,
    resume: bool,
    checkpoint_every: Option<u64>,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<EvalSummary, TrainError> {
    let dir = RunDir(run.dir.clone());
    let mut last_write = Instant::now();
    let progress_file = progress_path(&run.dir);
    let mut on_progress = |p: train::Progress<'_>| {
        progress(p.step, p.total);
        if last_write.elapsed().as_millis() >= 1000 || p.step == p.total {
            let text = serde_json::to_string(&ProgressFile {
                step: p.step,
                total: p.total,
            })
            .expect("invariant: progress serialises");
            let _ = crate::fsx::write_bytes(&progress_file, text.as_bytes());
            last_write = Instant::now();
        }
    };
    // train's own final evaluation (on the run's seed, like those during training) ends the
    // learning curve; the result of the run is the evaluation on the sweep's held-out seed.
    train::train(
        &dir,
        &run.cfg,
        TrainOptions {
            device: Device::Cpu,
            resume,
            stop_after: None,
            checkpoint_every,
            skip_final_eval: false,
            progress: &mut on_progress,
        },
    )?;
    let (_, agent, data, _) = train::load_run(&dir, &Device::Cpu)?;
    let factory = crate::envs::EnvFactory::new(&run.cfg.env)?;
    let summary = train::evaluate_agent(
        agent.as_ref(),
        &factory,
        &data.reference,
        plan.eval.episodes,
        plan.eval.seed,
    )?;
    // The learned distance's rank agreement with the maze (mazes, agents with a distance).
    if let Ok(mut maze) = factory.make_maze() {
        let probe =
            crate::eval::probe::probe_distance(agent.as_ref(), maze.as_mut(), &data.reference, 2)
                .map_err(|e| TrainError::Probe(format!("{e:#}")))?;
        if let Some(p) = probe {
            crate::fsx::write_bytes(
                &run.dir.join("probe.json"),
                serde_json::to_string_pretty(&p)
                    .expect("invariant: probe serialises")
                    .as_bytes(),
            )?;
        }
    }
    if let Some(goals) = plan.eval.along_path {
        let path = train::along_path::evaluate(
            agent.as_ref(),
            None,
            &factory,
            &data.reference,
            goals,
            plan.eval.episodes,
            plan.eval.seed,
        )?;
        crate::fsx::write_bytes(
            &run.dir.join("path-eval.json"),
            serde_json::to_string_pretty(&path)
                .expect("invariant: the path evaluation serialises")
                .as_bytes(),
        )?;
    }
    let text = serde_json::to_string_pretty(&summary).expect("invariant: summary serialises");
    crate::fsx::write_bytes(&dir.eval(), text.as_bytes())?;
    Ok(summary)
}

fn write_manifest(dir: &Path, m: &Manifest) -> Result<(), TrainError> {
    Ok(crate::fsx::write_bytes(
        &manifest_path(dir),
        serde_json::to_string_pretty(m)
            .expect("invariant: manifest serialises")
            .as_bytes(),
    )?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agents::config::Preset;
    use crate::agents::AgentKind;

    /// A changed default of one agent's section leaves the other agents' runs current, and
    /// still marks the runs of the agents that read it.
    #[test]
    fn only_the_sections_an_agent_reads_can_make_its_run_stale() {
        for agent in [
            AgentKind::Gciql,
            AgentKind::Hiql,
            AgentKind::Tempdata,
            AgentKind::Mopo,
        ] {
            let written = TrainConfig::preset(Preset::Quick, agent, "pointmaze-umaze");
            let mut now = written.clone();
            now.tempdata.reference_goal_mix = true;
            now.hilp.expectile = 0.5;
            let changed = differing_keys(&written, &now);
            let want: Vec<String> = if agent == AgentKind::Tempdata {
                vec!["tempdata.reference_goal_mix".into()]
            } else {
                vec![]
            };
            assert_eq!(changed, want, "{agent:?}");
            now.gciql.expectile = 0.5;
            now.steps += 1;
            let changed = differing_keys(&written, &now);
            assert!(
                changed.contains(&"steps".to_string()),
                "{agent:?}: {changed:?}"
            );
            assert_eq!(
                changed.contains(&"gciql.expectile".to_string()),
                agent.sections().contains(&"gciql"),
                "{agent:?}: {changed:?}"
            );
        }
    }
}
