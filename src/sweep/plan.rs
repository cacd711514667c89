//! The sweep file and its expansion into datasets and run folders.
//!
//! A sweep file (TOML) names tasks (an environment and its dataset), agents (a preset, overrides
//! and an optional grid of values), training seeds, an update budget and the evaluation. It
//! expands into one run per task × agent variant × seed, in a fixed order (seed-major, so a sweep
//! cut short has every cell's first seeds), each in `OUT/<task>/<agent>/<variant>/seed-<n>`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::agents::config::Preset;
use crate::agents::{AgentKind, TrainConfig};

/// A sweep file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    /// Name of the sweep (reports and Slurm job names carry it).
    pub name: String,
    /// Training seeds: every agent variant runs on every task once per seed.
    pub seeds: Vec<u64>,
    /// Gradient updates per run, the same for every agent: the flat agents train `budget`
    /// updates, TempDATA's policy phase gets what its representation and model phases leave.
    #[serde(default)]
    pub budget: Option<u64>,
    /// Overrides applied to every run (`key=value`, as `train --set`), before the agents' own.
    #[serde(default)]
    pub set: Vec<String>,
    pub eval: EvalPlan,
    #[serde(rename = "task")]
    pub tasks: Vec<TaskSpec>,
    #[serde(rename = "agent")]
    pub agents: Vec<AgentSpec>,
}

/// The final evaluation of every run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct EvalPlan {
    /// Episodes per run (the papers use 50).
    #[serde(default = "fifty")]
    pub episodes: usize,
    /// Seed of the evaluation episodes (starts and goals): one that no training run or test
    /// uses, the same for every run so agents meet the same episodes.
    pub seed: u64,
}

fn fifty() -> usize {
    50
}

/// One task: an environment and the dataset its agents train on.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    pub env: String,
    /// Folder and report name (default: the environment).
    #[serde(default)]
    pub name: Option<String>,
    pub dataset: DatasetSpec,
    /// This task's budget instead of the sweep's.
    #[serde(default)]
    pub budget: Option<u64>,
    /// Overrides for this task's runs (after the sweep's, before the agents').
    #[serde(default)]
    pub set: Vec<String>,
    /// Only these agent entries (by agent name or entry name); default all.
    #[serde(default)]
    pub agents: Option<Vec<String>>,
}

/// A dataset: an existing file, or one `tempdata collect` makes before the runs need it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetSpec {
    /// A D4RL-format file that already exists (relative to the sweep file).
    #[serde(default)]
    pub path: Option<PathBuf>,
    /// `tempdata collect` flags as a table (`steps = 1000000`, `action_noise = 0.5`; `env`
    /// defaults to the task's); the file goes to `OUT/datasets/<name>.hdf5`.
    #[serde(default)]
    pub collect: Option<toml::Table>,
    /// File name of a collected dataset (default: the task's name); tasks that name the same
    /// dataset must collect it the same way, and share it.
    #[serde(default)]
    pub name: Option<String>,
}

/// One agent entry: an agent, its preset and overrides, and optionally a grid of values.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentSpec {
    pub agent: AgentKind,
    /// Variant name (default: the preset's name).
    #[serde(default)]
    pub name: Option<String>,
    #[serde(default = "quick")]
    pub preset: String,
    #[serde(default)]
    pub set: Vec<String>,
    /// Configuration key → values: one variant per combination (`"tempdata.rollout_fraction" =
    /// [0.0, 0.5]`).
    #[serde(default)]
    pub grid: BTreeMap<String, Vec<toml::Value>>,
}

fn quick() -> String {
    "quick".into()
}

/// A dataset of the expanded sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedDataset {
    pub name: String,
    pub env: String,
    pub path: PathBuf,
    /// `tempdata collect` arguments (without `--out`), or `None` for an existing file.
    pub collect: Option<Vec<String>>,
}

/// One run of the expanded sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedRun {
    pub index: usize,
    pub task: String,
    pub agent: AgentKind,
    pub variant: String,
    /// The label reports group by: the agent's name, or `agent/variant` where an agent has several.
    pub method: String,
    pub seed: u64,
    pub dataset: String,
    pub dir: PathBuf,
    /// The resolved configuration the run trains with.
    pub cfg: TrainConfig,
    /// Gradient updates in all (every phase).
    pub updates: u64,
}

impl PlannedRun {
    /// `task/agent/variant/seed-n`, the run's name inside the sweep folder.
    pub fn name(&self) -> String {
        format!(
            "{}/{}/{}/seed-{}",
            self.task,
            self.agent.name(),
            self.variant,
            self.seed
        )
    }
}

/// A sweep file expanded against its output folder.
#[derive(Debug, Clone)]
pub struct Plan {
    pub name: String,
    /// The sweep file (absolute).
    pub file: PathBuf,
    /// The sweep folder (absolute).
    pub out: PathBuf,
    pub eval: EvalPlan,
    pub datasets: Vec<PlannedDataset>,
    pub runs: Vec<PlannedRun>,
}

impl Plan {
    /// A digest of the expanded runs (index, name, updates, resolved config). Run processes get
    /// the parent's, so a sweep file edited while its sweep runs cannot shift `--task I` onto
    /// another run: the child refuses instead.
    pub fn fingerprint(&self) -> String {
        use sha2::{Digest, Sha256};
        let mut h = Sha256::new();
        for r in &self.runs {
            let cfg = toml::to_string(&r.cfg).expect("invariant: configs serialise");
            h.update(format!("{} {} {}\n{cfg}\n", r.index, r.name(), r.updates).as_bytes());
        }
        h.finalize()
            .iter()
            .take(8)
            .map(|b| format!("{b:02x}"))
            .collect()
    }
}

/// A sweep file that cannot be expanded, with the reason.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {why}")]
pub struct PlanError {
    pub path: PathBuf,
    pub why: String,
}

/// Gradient updates of a configuration in all: TempDATA's three phases, MOPO's model and
/// policy phases, or the flat agents' steps.
pub fn total_updates(cfg: &TrainConfig) -> u64 {
    match cfg.agent {
        AgentKind::Tempdata => cfg.tempdata.repr_steps + cfg.tempdata.model_steps + cfg.steps,
        AgentKind::Mopo => cfg.mopo.model_steps + cfg.steps,
        _ => cfg.steps,
    }
}

/// Sets the policy phase so that the run's updates in all equal `budget`.
pub fn apply_budget(cfg: &mut TrainConfig, budget: u64) -> Result<(), String> {
    let fixed = total_updates(cfg) - cfg.steps;
    if budget <= fixed {
        let phases = match cfg.agent {
            AgentKind::Mopo => format!("mopo.model_steps {}", cfg.mopo.model_steps),
            _ => format!(
                "tempdata.repr_steps {} + tempdata.model_steps {}",
                cfg.tempdata.repr_steps, cfg.tempdata.model_steps
            ),
        };
        return Err(format!(
            "budget {budget} leaves no policy updates for {} after {phases}",
            cfg.agent.name()
        ));
    }
    cfg.steps = budget - fixed;
    Ok(())
}

/// Reads a sweep file.
pub fn read(path: &Path) -> Result<SweepFile, PlanError> {
    let err = |why: String| PlanError {
        path: path.to_path_buf(),
        why,
    };
    let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
    toml::from_str(&text).map_err(|e| err(format!("not a sweep file: {e}")))
}

/// Folder-safe form of a name: letters, digits and `._=-+` kept, anything else `_`.
fn folder_safe(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "._=-+".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// A TOML value as it appears in a variant name (`0.5`, `[64,64]`, `batch_frobenius`).
fn short_value(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string().replace(' ', ""),
    }
}

/// Every combination of a grid, in key order, as (variant suffix, overrides).
fn grid_points(grid: &BTreeMap<String, Vec<toml::Value>>) -> Vec<(String, Vec<String>)> {
    let mut points = vec![(String::new(), Vec::new())];
    for (key, values) in grid {
        let leaf = key.rsplit('.').next().unwrap_or(key);
        points = points
            .into_iter()
            .flat_map(|(name, sets)| {
                values.iter().map(move |v| {
                    let mut s = sets.clone();
                    s.push(format!("{key}={v}"));
                    (format!("{name}_{leaf}={}", short_value(v)), s)
                })
            })
            .collect();
    }
    points
}

/// `tempdata collect` flags from a TOML table: `key = v` → `--key v` (underscores as dashes),
/// `key = true` → `--key`, `key = false` left out.
fn collect_flags(table: &toml::Table) -> Result<Vec<String>, String> {
    let mut args = Vec::new();
    for (k, v) in table {
        let flag = format!("--{}", k.replace('_', "-"));
        match v {
            toml::Value::Boolean(true) => args.push(flag),
            toml::Value::Boolean(false) => {}
            toml::Value::String(s) => args.extend([flag, s.clone()]),
            toml::Value::Integer(_) | toml::Value::Float(_) => args.extend([flag, v.to_string()]),
            other => {
                return Err(format!(
                    "collect.{k} = {other}: expected a string, number or boolean"
                ))
            }
        }
    }
    Ok(args)
}

/// Expands a sweep file into its datasets and runs under `out`.
pub fn expand(file: &Path, sweep: &SweepFile, out: &Path) -> Result<Plan, PlanError> {
    let err = |why: String| PlanError {
        path: file.to_path_buf(),
        why,
    };
    let file_abs = std::path::absolute(file).map_err(|e| err(e.to_string()))?;
    let out = std::path::absolute(out).map_err(|e| err(format!("{}: {e}", out.display())))?;
    let base = file_abs.parent().unwrap_or(Path::new("/")).to_path_buf();
    if sweep.seeds.is_empty() || sweep.tasks.is_empty() || sweep.agents.is_empty() {
        return Err(err(
            "a sweep needs at least one seed, one [[task]] and one [[agent]]".into(),
        ));
    }
    if sweep.eval.episodes == 0 {
        return Err(err("eval.episodes must be positive".into()));
    }
    let mut seeds = sweep.seeds.clone();
    seeds.sort_unstable();
    seeds.dedup();
    if seeds.len() != sweep.seeds.len() {
        return Err(err(format!("seeds {:?} repeat a seed", sweep.seeds)));
    }

    // Datasets, shared by name.
    let mut datasets: Vec<PlannedDataset> = Vec::new();
    let mut task_dataset: Vec<String> = Vec::new();
    let mut task_names: Vec<String> = Vec::new();
    for t in &sweep.tasks {
        let task = folder_safe(t.name.as_deref().unwrap_or(&t.env));
        if task_names.contains(&task) {
            return Err(err(format!(
                "two tasks are named {task:?}: give one a `name`"
            )));
        }
        task_names.push(task.clone());
        let planned = match (&t.dataset.path, &t.dataset.collect) {
            (Some(p), None) => {
                let path = if p.is_absolute() { p.clone() } else { base.join(p) };
                let name = t.dataset.name.clone().unwrap_or_else(|| path.file_stem().map_or(task.clone(), |s| s.to_string_lossy().into_owned()));
                PlannedDataset { name: folder_safe(&name), env: t.env.clone(), path, collect: None }
            }
            (None, Some(table)) => {
                let mut table = table.clone();
                if table.contains_key("out") {
                    return Err(err(format!("task {task}: dataset.collect.out is set by the sweep (OUT/datasets/NAME.hdf5)")));
                }
                table.entry("env").or_insert_with(|| toml::Value::String(t.env.clone()));
                let name = folder_safe(t.dataset.name.as_deref().unwrap_or(&task));
                let mut args = collect_flags(&table).map_err(|e| err(format!("task {task}: dataset.{e}")))?;
                args.push("--quiet".into());
                PlannedDataset { name: name.clone(), env: t.env.clone(), path: out.join("datasets").join(format!("{name}.hdf5")), collect: Some(args) }
            }
            _ => return Err(err(format!("task {task}: dataset needs exactly one of `path` (an existing file) or `collect` (flags of tempdata collect)"))),
        };
        match datasets.iter().find(|d| d.name == planned.name) {
            Some(d) if d != &planned => {
                return Err(err(format!(
                    "dataset {:?} is named by two tasks with different settings",
                    planned.name
                )))
            }
            Some(_) => {}
            None => datasets.push(planned.clone()),
        }
        task_dataset.push(planned.name);
    }

    // Variants of each agent entry.
    struct Variant<'a> {
        spec: &'a AgentSpec,
        preset: Preset,
        name: String,
        sets: Vec<String>,
    }
    let mut variants: Vec<Variant<'_>> = Vec::new();
    for a in &sweep.agents {
        let preset = Preset::parse(&a.preset).ok_or_else(|| {
            err(format!(
                "agent {}: preset {:?} is not paper, quick or cpu",
                a.agent.name(),
                a.preset
            ))
        })?;
        for (suffix, sets) in grid_points(&a.grid) {
            let name = folder_safe(&format!(
                "{}{suffix}",
                a.name.as_deref().unwrap_or(preset.name())
            ));
            if variants
                .iter()
                .any(|v| v.spec.agent == a.agent && v.name == name)
            {
                return Err(err(format!(
                    "agent {}: two entries make variant {name:?}: give one a `name`",
                    a.agent.name()
                )));
            }
            variants.push(Variant {
                spec: a,
                preset,
                name,
                sets,
            });
        }
    }
    let several = |agent: AgentKind| variants.iter().filter(|v| v.spec.agent == agent).count() > 1;

    let mut runs = Vec::new();
    for &seed in &sweep.seeds {
        for (ti, t) in sweep.tasks.iter().enumerate() {
            let task = &task_names[ti];
            let dataset = datasets
                .iter()
                .find(|d| d.name == task_dataset[ti])
                .expect("invariant: every task's dataset was planned");
            for v in &variants {
                if let Some(only) = &t.agents {
                    if !only
                        .iter()
                        .any(|n| n == v.spec.agent.name() || Some(n) == v.spec.name.as_ref())
                    {
                        continue;
                    }
                }
                let mut cfg = TrainConfig::preset(v.preset, v.spec.agent, &t.env);
                let sets: Vec<String> = sweep
                    .set
                    .iter()
                    .chain(&t.set)
                    .chain(&v.spec.set)
                    .chain(&v.sets)
                    .cloned()
                    .collect();
                let context = |e: String| {
                    err(format!(
                        "task {task}, agent {} variant {}: {e}",
                        v.spec.agent.name(),
                        v.name
                    ))
                };
                cfg.apply_overrides(&sets).map_err(context)?;
                cfg.env = t.env.clone();
                cfg.agent = v.spec.agent;
                cfg.seed = seed;
                cfg.dataset = dataset.path.display().to_string();
                if let Some(b) = t.budget.or(sweep.budget) {
                    apply_budget(&mut cfg, b).map_err(context)?;
                }
                cfg.validate().map_err(context)?;
                let method = if several(v.spec.agent) {
                    format!("{}/{}", v.spec.agent.name(), v.name)
                } else {
                    v.spec.agent.name().to_string()
                };
                let dir = out
                    .join(task)
                    .join(v.spec.agent.name())
                    .join(&v.name)
                    .join(format!("seed-{seed}"));
                let updates = total_updates(&cfg);
                runs.push(PlannedRun {
                    index: runs.len(),
                    task: task.clone(),
                    agent: v.spec.agent,
                    variant: v.name.clone(),
                    method,
                    seed,
                    dataset: dataset.name.clone(),
                    dir,
                    cfg,
                    updates,
                });
            }
        }
    }
    if runs.is_empty() {
        return Err(err(
            "the sweep expands to no runs (every task's `agents` list excludes every agent)".into(),
        ));
    }
    Ok(Plan {
        name: sweep.name.clone(),
        file: file_abs,
        out,
        eval: sweep.eval,
        datasets,
        runs,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const SWEEP: &str = r#"
name = "t"
seeds = [3, 1]
budget = 30000
set = ["eval_interval=0"]
eval = { episodes = 20, seed = 777 }

[[task]]
env = "pointmaze-medium"
dataset = { collect = { steps = 1000, seed = 5, action_noise = 0.5 } }

[[task]]
env = "pointmaze-umaze"
name = "umaze-file"
dataset = { path = "data/umaze.hdf5" }
agents = ["gcbc"]

[[agent]]
agent = "tempdata"
set = ["tempdata.repr_steps=10000", "tempdata.model_steps=2000"]
grid = { "tempdata.rollout_fraction" = [0.0, 0.5] }

[[agent]]
agent = "gcbc"
"#;

    fn plan() -> Plan {
        let sweep: SweepFile = toml::from_str(SWEEP).unwrap();
        expand(Path::new("/s/sweep.toml"), &sweep, Path::new("/out")).unwrap()
    }

    #[test]
    fn expands_seed_major_with_stable_folders() {
        let p = plan();
        let names: Vec<String> = p.runs.iter().map(|r| r.name()).collect();
        assert_eq!(
            names,
            [
                "pointmaze-medium/tempdata/quick_rollout_fraction=0.0/seed-3",
                "pointmaze-medium/tempdata/quick_rollout_fraction=0.5/seed-3",
                "pointmaze-medium/gcbc/quick/seed-3",
                "umaze-file/gcbc/quick/seed-3",
                "pointmaze-medium/tempdata/quick_rollout_fraction=0.0/seed-1",
                "pointmaze-medium/tempdata/quick_rollout_fraction=0.5/seed-1",
                "pointmaze-medium/gcbc/quick/seed-1",
                "umaze-file/gcbc/quick/seed-1",
            ]
        );
        assert_eq!(
            p.runs[0].dir,
            Path::new("/out/pointmaze-medium/tempdata/quick_rollout_fraction=0.0/seed-3")
        );
        assert_eq!(p.runs[0].method, "tempdata/quick_rollout_fraction=0.0");
        assert_eq!(p.runs[2].method, "gcbc");
        assert_eq!(
            p.runs.iter().map(|r| r.index).collect::<Vec<_>>(),
            (0..8).collect::<Vec<_>>()
        );
    }

    #[test]
    fn every_agent_gets_the_same_budget() {
        let p = plan();
        assert!(
            p.runs.iter().all(|r| r.updates == 30_000),
            "{:?}",
            p.runs.iter().map(|r| r.updates).collect::<Vec<_>>()
        );
        let t = &p.runs[0].cfg;
        assert_eq!(
            (t.tempdata.repr_steps, t.tempdata.model_steps, t.steps),
            (10_000, 2_000, 18_000)
        );
        assert_eq!(p.runs[2].cfg.steps, 30_000);
        assert_eq!(p.runs[1].cfg.tempdata.rollout_fraction, 0.5);
        assert_eq!(p.runs[0].cfg.tempdata.rollout_fraction, 0.0);
        assert!(p.runs.iter().all(|r| r.cfg.eval_interval == 0));
    }

    /// MOPO's model phase counts against the budget as TempDATA's phases do.
    #[test]
    fn mopos_model_updates_count_in_the_budget() {
        let mut c = TrainConfig::preset(Preset::Quick, AgentKind::Mopo, "pointmaze-umaze");
        c.mopo.model_steps = 4_000;
        apply_budget(&mut c, 30_000).unwrap();
        assert_eq!((c.steps, total_updates(&c)), (26_000, 30_000));
        let e = apply_budget(&mut c, 4_000).unwrap_err();
        assert!(e.contains("after mopo.model_steps 4000"), "{e}");
    }

    #[test]
    fn datasets_are_collected_into_the_sweep_or_read_beside_the_file() {
        let p = plan();
        assert_eq!(p.datasets.len(), 2);
        let c = &p.datasets[0];
        assert_eq!(c.path, Path::new("/out/datasets/pointmaze-medium.hdf5"));
        let args = c.collect.clone().unwrap();
        assert_eq!(
            args,
            [
                "--action-noise",
                "0.5",
                "--env",
                "pointmaze-medium",
                "--seed",
                "5",
                "--steps",
                "1000",
                "--quiet"
            ]
        );
        assert_eq!(p.datasets[1].path, Path::new("/s/data/umaze.hdf5"));
        assert_eq!(p.datasets[1].collect, None);
        assert_eq!(p.runs[3].cfg.dataset, "/s/data/umaze.hdf5");
        assert_eq!(p.runs[0].cfg.seed, 3);
    }

    #[test]
    fn bad_sweeps_are_refused_with_the_reason() {
        let bad = |edit: &dyn Fn(&mut SweepFile)| {
            let mut s: SweepFile = toml::from_str(SWEEP).unwrap();
            edit(&mut s);
            expand(Path::new("/s/sweep.toml"), &s, Path::new("/out"))
                .unwrap_err()
                .why
        };
        assert!(bad(&|s| s.budget = Some(12_000)).contains("leaves no policy updates"));
        assert!(bad(&|s| s.seeds = vec![1, 1]).contains("repeat"));
        assert!(bad(&|s| s.agents[1].set = vec!["steps_typo=3".into()]).contains("steps_typo"));
        assert!(bad(&|s| s.agents[0].preset = "huge".into()).contains("huge"));
        assert!(bad(&|s| s.tasks[1].name = Some("pointmaze-medium".into())).contains("two tasks"));
        assert!(bad(&|s| s.tasks[0].dataset.path = Some("x.hdf5".into())).contains("exactly one"));
        let unknown =
            toml::from_str::<SweepFile>(&SWEEP.replace("budget = 30000", "budgte = 30000"))
                .unwrap_err()
                .to_string();
        assert!(unknown.contains("budgte"), "{unknown}");
    }
}
