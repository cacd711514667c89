//! The sweep file and its expansion into datasets and run folders.
//!
//! A sweep file (TOML) names tasks (an environment and its dataset), agents (a preset, overrides
//! and an optional grid of values), training seeds, an update budget and the evaluation. It
//! expands into one run per task × agent variant × seed, in a fixed order (seed-major, so a sweep
//! cut short has every cell's first seeds), each in `OUT/<task>/<agent>/<variant>/seed-<n>`.

use std::collections::BTreeMap;
use std::path::{Component, Path, PathBuf};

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
    /// AntMaze: also evaluate each run at this many goals along the maze's shortest path, the
    /// benchmark goal last (`eval --along-path`), into its `path-eval.json`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub along_path: Option<usize>,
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
    /// The dataset a run trains on.
    pub fn dataset_of(&self, run: &PlannedRun) -> Option<&PlannedDataset> {
        self.datasets.iter().find(|d| d.name == run.dataset)
    }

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

crate::error_kind!(PlanError);

impl PlanError {
    pub fn kind(&self) -> crate::ErrorKind {
        crate::ErrorKind::Usage
    }
}

/// Sets the policy phase so that the run's updates in all equal `budget`.
pub fn apply_budget(cfg: &mut TrainConfig, budget: u64) -> Result<(), String> {
    let fixed = cfg.total_updates() - cfg.steps;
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

/// Reads a sweep file. A file that is missing, not text or not a sweep file is a bad input
/// (exit 3); what its values ask for is checked when it is expanded ([`PlanError`], exit 2).
pub fn read(path: &Path) -> Result<SweepFile, crate::BadInput> {
    let err = |why: String| crate::BadInput(format!("{}: {why}", path.display()));
    let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
    toml::from_str(&text).map_err(|e| err(format!("not a sweep file: {e}")))
}

/// Folder-safe form of a grid value in a variant name: letters, digits and `._=-+` kept,
/// anything else `_`.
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

/// Longest name a sweep file may give (the sweep, a task, an agent variant, a dataset).
const MAX_NAME: usize = 100;
/// Longest variant folder name, the grid's values included (file systems allow 255 bytes).
const MAX_VARIANT: usize = 200;

/// The one check of every name a sweep file gives: the sweep's (the default `--out`, the Slurm
/// job name), and those of tasks, agent variants and datasets (folder and file names under the
/// sweep folder). A sweep file may come from a stranger, so a name must not reach outside its
/// folder (`/`, `..`), hide it (a leading `.`) or carry a line break into a script. `at` names
/// the table (`[[task]] 2: `, empty for the top level).
/// Task names that would be folders of the sweep's own beside the tasks' (`OUT/datasets`,
/// `OUT/slurm`) or the report's (`tempdata report OUT --out OUT/report`).
const RESERVED_TASK_NAMES: &[&str] = &["datasets", "slurm", "report"];

fn check_name(file: &Path, at: &str, key: &str, value: &str) -> Result<(), PlanError> {
    let allowed = |c: char| c.is_ascii_alphanumeric() || "-_.".contains(c);
    let why = if value.is_empty() {
        "is empty".to_string()
    } else if value.len() > MAX_NAME {
        format!("is longer than {MAX_NAME} bytes")
    } else if let Some(c) = value.chars().find(|&c| !allowed(c)) {
        format!("holds {c:?}")
    } else if !value.starts_with(|c: char| c.is_ascii_alphanumeric()) {
        "does not start with a letter or digit".into()
    } else {
        return Ok(());
    };
    Err(PlanError {
        path: file.to_path_buf(),
        why: format!(
            "{at}{key} = {value:?} {why}: a name becomes a folder name, so it may hold only ASCII \
             letters, digits, '-', '_' and '.', and starts with a letter or digit"
        ),
    })
}

/// The sweep folder when no `--out` is given: `runs/<name>`, the name checked first so the
/// folder is one component below `runs`.
pub fn default_out(file: &Path, sweep: &SweepFile) -> Result<PathBuf, PlanError> {
    check_name(file, "", "name", &sweep.name)?;
    Ok(Path::new("runs").join(&sweep.name))
}

/// `path` made absolute with `.` and `..` resolved on its components alone: the folders need
/// not exist, and symbolic links are not followed.
pub fn lexical(path: &Path) -> PathBuf {
    let abs = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    let mut out = PathBuf::new();
    for c in abs.components() {
        match c {
            // `..` of the root is the root, as the kernel has it.
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            other => out.push(other),
        }
    }
    out
}

/// Whether `path` lies strictly inside `root`, compared on their [`lexical`] components (so
/// `/out/../etc` is not inside `/out`, and `/outer` is not either).
pub fn inside(root: &Path, path: &Path) -> bool {
    let (root, path) = (lexical(root), lexical(path));
    path != root && path.starts_with(&root)
}

/// Checks, before any run folder is made, that every existing dataset file (`dataset.path`)
/// that one of `runs` trains on is a regular file with the HDF5 signature: a sweep naming
/// `/etc/passwd` stops here, naming the task and the path, rather than in each run.
pub fn check_dataset_files(plan: &Plan, runs: &[&PlannedRun]) -> Result<(), crate::BadInput> {
    for d in plan.datasets.iter().filter(|d| d.collect.is_none()) {
        let Some(run) = runs.iter().find(|r| r.dataset == d.name) else {
            continue;
        };
        hdf5_file(&d.path).map_err(|why| {
            crate::BadInput(format!(
                "{}: task {}: dataset.path {}: {why}",
                plan.file.display(),
                run.task,
                d.path.display()
            ))
        })?;
    }
    Ok(())
}

/// Whether `path` is a regular file holding the HDF5 signature at offset 0, or at 512, 1024,
/// 2048, ... after a user block (as `data::d4rl` reads it). The type is checked before the
/// file is opened: opening a FIFO would wait for a writer.
fn hdf5_file(path: &Path) -> Result<(), String> {
    let meta = std::fs::metadata(path).map_err(|e| e.to_string())?;
    if !meta.is_file() {
        return Err("not a regular file".into());
    }
    crate::data::d4rl::check_signature(path).map_err(|e| match e {
        crate::data::DataError::NotHdf5 { .. } => {
            "not an HDF5 file (no HDF5 signature found)".into()
        }
        other => other.to_string(),
    })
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
    if let Some(k) = sweep.eval.along_path {
        let most = crate::train::along_path::MAX_GOALS;
        if !(1..=most).contains(&k) {
            return Err(err(format!(
                "eval.along_path = {k}: give 1 to {most} goals"
            )));
        }
        if let Some(t) = sweep.tasks.iter().find(|t| !t.env.starts_with("antmaze")) {
            return Err(err(format!(
                "eval.along_path is for AntMaze tasks, whose episodes start in one cell; task {} is {}",
                t.name.as_deref().unwrap_or(&t.env),
                t.env
            )));
        }
    }
    let mut seeds = sweep.seeds.clone();
    seeds.sort_unstable();
    seeds.dedup();
    if seeds.len() != sweep.seeds.len() {
        return Err(err(format!("seeds {:?} repeat a seed", sweep.seeds)));
    }

    check_name(file, "", "name", &sweep.name)?;

    // Datasets, shared by name.
    let mut datasets: Vec<PlannedDataset> = Vec::new();
    let mut task_dataset: Vec<String> = Vec::new();
    let mut task_names: Vec<String> = Vec::new();
    for (i, t) in sweep.tasks.iter().enumerate() {
        let at = format!("[[task]] {}: ", i + 1);
        let task = match &t.name {
            Some(name) => {
                check_name(file, &at, "name", name)?;
                name.clone()
            }
            None => {
                // `kitchen-mixed@d4rl` names its folder `kitchen-mixed-d4rl`.
                let name = t.env.replace('@', "-");
                check_name(file, &at, "env (the task's name without a `name`)", &name)?;
                name
            }
        };
        // The sweep folder's own entries, and the report command's suggested `--out`.
        if RESERVED_TASK_NAMES.contains(&task.to_ascii_lowercase().as_str()) {
            return Err(err(format!(
                "{at}name = {task:?} is the name of a folder the sweep itself keeps in --out ({}): choose another",
                RESERVED_TASK_NAMES.join(", ")
            )));
        }
        // Names differing only in case would share a folder on macOS and Windows.
        if let Some(j) = task_names
            .iter()
            .position(|n| n.eq_ignore_ascii_case(&task))
        {
            return Err(err(format!(
                "{at}two tasks are named {task:?}, this one and [[task]] {}: give one another `name`",
                j + 1
            )));
        }
        task_names.push(task.clone());
        if let Some(name) = &t.dataset.name {
            check_name(file, &at, "dataset.name", name)?;
        }
        let planned = match (&t.dataset.path, &t.dataset.collect) {
            (Some(p), None) => {
                let path = if p.is_absolute() { p.clone() } else { base.join(p) };
                // The file's stem only labels the dataset: no path is built from it.
                let name = t.dataset.name.clone().unwrap_or_else(|| {
                    path.file_stem()
                        .map_or(task.clone(), |s| folder_safe(&s.to_string_lossy()))
                });
                PlannedDataset { name, env: t.env.clone(), path, collect: None }
            }
            (None, Some(table)) => {
                let mut table = table.clone();
                if table.contains_key("out") {
                    return Err(err(format!("{at}dataset.collect.out is set by the sweep (OUT/datasets/NAME.hdf5)")));
                }
                table.entry("env").or_insert_with(|| toml::Value::String(t.env.clone()));
                let name = t.dataset.name.clone().unwrap_or_else(|| task.clone());
                let mut args = collect_flags(&table).map_err(|e| err(format!("{at}dataset.{e}")))?;
                args.push("--quiet".into());
                let root = out.join("datasets");
                let path = root.join(format!("{name}.hdf5"));
                if !inside(&root, &path) {
                    return Err(err(format!("{at}dataset {name:?} would be written outside {}", root.display())));
                }
                PlannedDataset { name, env: t.env.clone(), path, collect: Some(args) }
            }
            _ => return Err(err(format!("{at}dataset needs exactly one of `path` (an existing file) or `collect` (flags of tempdata collect)"))),
        };
        match datasets
            .iter()
            .find(|d| d.name.eq_ignore_ascii_case(&planned.name))
        {
            Some(d) if d != &planned => {
                return Err(err(format!(
                    "{at}dataset {:?} is also named by another task, with different settings",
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
        entry: usize,
        preset: Preset,
        name: String,
        sets: Vec<String>,
    }
    let mut variants: Vec<Variant<'_>> = Vec::new();
    for (i, a) in sweep.agents.iter().enumerate() {
        let at = format!("[[agent]] {}: ", i + 1);
        let preset = Preset::parse(&a.preset).ok_or_else(|| {
            err(format!(
                "{at}preset {:?} of {} is not paper, quick or cpu",
                a.preset,
                a.agent.name()
            ))
        })?;
        if let Some(name) = &a.name {
            check_name(file, &at, "name", name)?;
        }
        for (suffix, sets) in grid_points(&a.grid) {
            let name = format!(
                "{}{}",
                a.name.as_deref().unwrap_or(preset.name()),
                folder_safe(&suffix)
            );
            if name.len() > MAX_VARIANT {
                return Err(err(format!(
                    "{at}variant {name:?} is longer than {MAX_VARIANT} bytes: give the entry a shorter `name` or grid"
                )));
            }
            // Two variants of one agent with one name would train into one run folder.
            if let Some(v) = variants
                .iter()
                .find(|v| v.spec.agent == a.agent && v.name.eq_ignore_ascii_case(&name))
            {
                return Err(err(format!(
                    "{at}variant {name:?} of {} is also made by [[agent]] {}: give one a `name`",
                    a.agent.name(),
                    v.entry
                )));
            }
            variants.push(Variant {
                spec: a,
                entry: i + 1,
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
                if dataset.path.to_str().is_none() {
                    return Err(context(format!(
                        "the dataset path {} is not UTF-8, and config.toml records it as text",
                        dataset.path.display()
                    )));
                }
                cfg.dataset = dataset.path.clone();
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
                // The names were checked; this keeps any later way of building them honest.
                if !inside(&out, &dir) {
                    return Err(context(format!(
                        "run folder {} would lie outside the sweep folder",
                        dir.display()
                    )));
                }
                let updates = cfg.total_updates();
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

    /// `eval.along_path` takes 1 to 64 goals, on AntMaze tasks only (their episodes start in
    /// one cell); it leaves every other evaluation setting as it was.
    #[test]
    fn along_path_is_checked_before_any_run() {
        let expand_with = |eval: &str, env: &str| {
            let text = SWEEP
                .replace("eval = { episodes = 20, seed = 777 }", eval)
                .replace("env = \"pointmaze-medium\"", &format!("env = \"{env}\""))
                .replace("env = \"pointmaze-umaze\"", &format!("env = \"{env}\""));
            let sweep: SweepFile = toml::from_str(&text).unwrap();
            expand(Path::new("/s/sweep.toml"), &sweep, Path::new("/out"))
        };
        let e = expand_with("eval = { seed = 7, along_path = 4 }", "pointmaze-medium").unwrap_err();
        assert!(
            e.to_string().contains("for AntMaze tasks")
                && e.to_string().contains("pointmaze-medium"),
            "{e}"
        );
        let e = expand_with("eval = { seed = 7, along_path = 0 }", "antmaze-umaze").unwrap_err();
        assert!(e.to_string().contains("along_path = 0"), "{e}");
        let p = expand_with("eval = { seed = 7, along_path = 6 }", "antmaze-umaze").unwrap();
        assert_eq!(p.eval.along_path, Some(6));
        assert_eq!(p.eval.episodes, 50);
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
        assert_eq!((c.steps, c.total_updates()), (26_000, 30_000));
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
        assert_eq!(p.runs[3].cfg.dataset, Path::new("/s/data/umaze.hdf5"));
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

    /// A change to the test sweep.
    type Edit<'a> = &'a dyn Fn(&mut SweepFile);

    fn refused(edit: Edit<'_>) -> String {
        let mut s: SweepFile = toml::from_str(SWEEP).unwrap();
        edit(&mut s);
        expand(Path::new("/s/sweep.toml"), &s, Path::new("/out"))
            .unwrap_err()
            .to_string()
    }

    /// Names from a stranger's sweep file become folders: none may leave the sweep folder,
    /// hide, or carry a line break, and the error names the file, the table, the key and the value.
    #[test]
    fn names_that_could_leave_their_folder_are_refused() {
        let long = "a".repeat(MAX_NAME + 1);
        let hostile = [
            "",
            ".",
            "..",
            "/etc",
            "../up",
            "a/b",
            "a\\b",
            "exp1\ntouch pwned #",
            "two words",
            ".hidden",
            "-flag",
            "caf\u{e9}",
            long.as_str(),
        ];
        for bad in hostile {
            let b = bad.to_string();
            let cases: [(Edit<'_>, &str); 5] = [
                (&|s| s.name = b.clone(), "/s/sweep.toml: name = "),
                (
                    &|s| s.tasks[1].name = Some(b.clone()),
                    "[[task]] 2: name = ",
                ),
                (
                    &|s| s.tasks[0].env = b.clone(),
                    "[[task]] 1: env (the task's name",
                ),
                (
                    &|s| s.tasks[1].dataset.name = Some(b.clone()),
                    "[[task]] 2: dataset.name = ",
                ),
                (
                    &|s| s.agents[1].name = Some(b.clone()),
                    "[[agent]] 2: name = ",
                ),
            ];
            for (edit, at) in cases {
                let e = refused(edit);
                assert!(
                    e.starts_with("/s/sweep.toml: ") && e.contains(at),
                    "{bad:?}: {e}"
                );
                assert!(e.contains(&format!("{bad:?}")), "{bad:?}: {e}");
                assert!(
                    !e.contains('\n'),
                    "{bad:?}: the error carries a line break: {e}"
                );
            }
        }
    }

    /// Without `--out` the sweep folder is `runs/<name>`: one relative folder, or a refusal.
    #[test]
    fn the_default_out_is_one_folder_below_runs() {
        let file: SweepFile = toml::from_str(SWEEP).unwrap();
        let out = default_out(Path::new("s.toml"), &file).unwrap();
        assert_eq!(out, Path::new("runs/t"));
        for name in ["/abs", "../up", "a/../../b", "..", "x\n"] {
            let sweep = SweepFile {
                name: name.into(),
                ..file.clone()
            };
            let e = default_out(Path::new("s.toml"), &sweep)
                .unwrap_err()
                .to_string();
            assert!(e.starts_with("s.toml: name = "), "{name:?}: {e}");
        }
    }

    /// Entries that would train into one folder are refused, names differing only in case
    /// included (one folder on macOS and Windows).
    #[test]
    fn entries_that_would_share_a_run_folder_are_refused() {
        let twice = |s: &mut SweepFile| s.agents.push(s.agents[1].clone());
        let e = refused(&twice);
        assert!(
            e.contains("[[agent]] 3: variant \"quick\" of gcbc is also made by [[agent]] 2"),
            "{e}"
        );
        let e = refused(&|s| {
            s.agents.push(s.agents[1].clone());
            s.agents[1].name = Some("Fast".into());
            s.agents[2].name = Some("fast".into());
        });
        assert!(e.contains("[[agent]] 3: variant \"fast\""), "{e}");
        let e = refused(&|s| s.tasks[1].name = Some("PointMaze-Medium".into()));
        assert!(e.contains("[[task]] 2: two tasks are named"), "{e}");
        // A grid value that cleans to another's folder name.
        let e = refused(&|s| {
            s.agents[0].grid =
                BTreeMap::from([("tempdata.encoder".into(), vec!["a/b".into(), "a_b".into()])])
        });
        assert!(e.contains("is also made by [[agent]] 1"), "{e}");
    }

    #[test]
    fn inside_compares_lexical_components() {
        assert!(inside(Path::new("/out"), Path::new("/out/a/b")));
        assert!(inside(Path::new("/out"), Path::new("/out/./a/../b")));
        assert!(!inside(Path::new("/out"), Path::new("/out")));
        assert!(!inside(Path::new("/out"), Path::new("/out/a/..")));
        assert!(!inside(Path::new("/out"), Path::new("/out/../etc")));
        assert!(!inside(Path::new("/out"), Path::new("/outer/a")));
        assert!(!inside(Path::new("/out"), Path::new("/out/../../../out-x")));
        assert!(inside(Path::new("runs"), Path::new("runs/x")));
        assert!(!inside(Path::new("runs"), Path::new("/etc")));
        assert_eq!(lexical(Path::new("/../a/./b/..")), Path::new("/a"));
    }

    /// A `dataset.path` is checked before any run folder is made: present, a regular file, HDF5.
    #[test]
    fn dataset_files_that_are_not_hdf5_are_refused_by_task_and_path() {
        let dir = tempfile::tempdir().unwrap();
        let good = dir.path().join("umaze.hdf5");
        let mut bytes = vec![0u8; 512];
        bytes.extend_from_slice(b"\x89HDF\r\n\x1a\n");
        std::fs::write(&good, &bytes).unwrap();
        let toml = SWEEP.replace("data/umaze.hdf5", "PATH");
        let check = |path: &Path| {
            let sweep: SweepFile =
                toml::from_str(&toml.replace("PATH", path.to_str().unwrap())).unwrap();
            let p = expand(Path::new("/s/sweep.toml"), &sweep, Path::new("/out")).unwrap();
            let runs: Vec<&PlannedRun> = p.runs.iter().collect();
            check_dataset_files(&p, &runs).map_err(|e| e.0)
        };
        check(&good).unwrap();
        let missing = dir.path().join("missing.hdf5");
        for (path, why) in [
            (Path::new("/etc/passwd"), "not an HDF5 file"),
            (dir.path(), "not a regular file"),
            (missing.as_path(), "No such file"),
        ] {
            let e = check(path).unwrap_err();
            let want = format!("task umaze-file: dataset.path {}: {why}", path.display());
            assert!(e.starts_with("/s/sweep.toml: ") && e.contains(&want), "{e}");
        }
    }

    /// `--set` parses its value as a TOML line: a line break must not drop what follows it.
    #[test]
    fn overrides_holding_line_breaks_are_refused_by_key() {
        let mut c = TrainConfig::preset(Preset::Quick, AgentKind::Gcbc, "pointmaze-umaze");
        let e = c.apply_overrides(&["steps=50\nlr=5".into()]).unwrap_err();
        assert!(
            e.starts_with("override \"steps\" holds the control character '\\n'"),
            "{e}"
        );
        let e = c.apply_overrides(&["lr=0.1\r".into()]).unwrap_err();
        assert!(e.contains("\"lr\""), "{e}");
        let e = refused(&|s| s.set.push("steps=50\nlr=5".into()));
        assert!(e.contains("override \"steps\""), "{e}");
    }
}
