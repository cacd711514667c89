//! `tempdata report`: the results of run folders as a reader can trust them. Per task and
//! method: mean ± 2 standard deviations over training seeds (the papers' tables) and the IQM with
//! a 95% stratified-bootstrap interval; across tasks: aggregate IQM, probability of improvement
//! of each method over each other, performance profiles and learning curves (Agarwal et al.
//! 2021). Written as Markdown, CSV and PNG/SVG figures, and optionally as a web page.

mod error;
pub mod figures;
pub mod html;
pub mod serve;
pub mod stats;

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

pub use error::ReportError;

use crate::eval::EvalSummary;
use crate::run::RunDir;
use crate::sweep::manifest::{self, Manifest};
use stats::{Bootstrap, Interval};

/// One evaluated run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunResult {
    pub path: PathBuf,
    pub task: String,
    pub method: String,
    pub env: String,
    pub seed: u64,
    /// Success rate × 100, or on the Kitchen mean subtasks completed / 4 × 100 (the papers' scale).
    pub score: f64,
    pub episodes: usize,
    pub eval_seed: u64,
    pub updates: u64,
    pub wall_s: Option<f64>,
    pub cpu_s: Option<f64>,
    /// The learned distance's Spearman ρ with the maze's shortest paths, per goal (probe.json).
    pub distance_rho: Option<f64>,
    /// Success at goals along the maze's shortest path (path-eval.json).
    pub along_path: Option<crate::train::along_path::PathEval>,
}

/// What [`collect_runs`] found.
#[derive(Debug, Default)]
pub struct Found {
    pub runs: Vec<RunResult>,
    /// Run folders without a finished evaluation, left out.
    pub unfinished: Vec<PathBuf>,
    pub manifests: Vec<Manifest>,
}

/// Run folders under `root` (it may itself be a run), at most `depth` levels down. Symbolic
/// links to folders are not followed (`DirEntry::file_type` does not follow them), so a link
/// cannot pull folders from outside `root` in; and neither a report's output folder below
/// `root` nor the copies of runs its web page made count, so a report written among its runs
/// can be written again.
pub fn run_folders(root: &Path, depth: usize, out: &mut Vec<PathBuf>) {
    walk(root, depth, true, out);
}

fn walk(dir: &Path, depth: usize, root: bool, out: &mut Vec<PathBuf>) {
    // symlink_metadata: a linked config.toml still marks a run, which `collect_runs` refuses.
    if fs::symlink_metadata(dir.join("config.toml")).is_ok() {
        if fs::symlink_metadata(dir.join(COPY_MARKER)).is_err() {
            out.push(dir.to_path_buf());
        }
        return;
    }
    // A report folder named as a root is searched: the reader asked for it.
    if depth == 0 || (!root && is_report_output(dir)) {
        return;
    }
    let Ok(entries) = fs::read_dir(dir) else {
        return;
    };
    let mut dirs: Vec<PathBuf> = entries
        .filter_map(|e| e.ok())
        .filter(|e| e.file_type().is_ok_and(|t| t.is_dir()))
        .map(|e| e.path())
        .collect();
    dirs.sort();
    for d in dirs {
        walk(&d, depth - 1, false, out);
    }
}

/// The file the web page puts into each run folder it copies (`html.rs`): a folder holding it
/// is a copy, never a run.
pub(crate) const COPY_MARKER: &str = ".tempdata-report-copy";

/// Files every `tempdata report` output folder holds (it writes them before anything else).
const REPORT_OUTPUT: [&str; 3] = ["report.md", "runs.csv", "cells.csv"];

/// Whether `dir` is a folder `tempdata report` wrote.
fn is_report_output(dir: &Path) -> bool {
    REPORT_OUTPUT
        .iter()
        .all(|f| fs::symlink_metadata(dir.join(f)).is_ok_and(|m| m.is_file()))
}

/// The records `collect_runs` reads from a run folder.
const RECORDS: [&str; 5] = [
    "config.toml",
    "manifest.json",
    "eval.json",
    "probe.json",
    "path-eval.json",
];

/// Reads every run folder under `roots`: its config, its evaluation and (sweep runs) its
/// manifest. Runs under a folder of `skip` (the report's own output) are left out, unless that
/// folder holds the root they were found under.
///
/// Errors: a root that is not a folder is [`crate::BadUsage`]; a run's record that is a
/// symbolic link or an `eval.json` that does not parse, and two runs of one task, method and
/// seed, are [`crate::BadInput`].
pub fn collect_runs(roots: &[PathBuf], skip: &[PathBuf]) -> Result<Found, ReportError> {
    let skip: Vec<PathBuf> = skip
        .iter()
        .filter_map(|s| fs::canonicalize(s).ok())
        .collect();
    let mut dirs = Vec::new();
    for r in roots {
        if !r.is_dir() {
            return Err(ReportError::Usage(format!(
                "{}: no such folder",
                r.display()
            )));
        }
        let mut here = Vec::new();
        run_folders(r, 6, &mut here);
        // A folder to skip that holds the root (a report above its runs) skips nothing.
        let root = fs::canonicalize(r).unwrap_or_else(|_| r.clone());
        let below: Vec<&PathBuf> = skip.iter().filter(|s| !root.starts_with(s)).collect();
        here.retain(|d| {
            fs::canonicalize(d).map_or(true, |d| !below.iter().any(|s| d.starts_with(s)))
        });
        dirs.extend(here);
    }
    dirs.sort();
    dirs.dedup();
    let mut found = Found::default();
    for dir in dirs {
        // A record linked from elsewhere would be read (and its files copied) as the run's; a
        // pipe or a device would be read without end.
        for f in RECORDS {
            let path = dir.join(f);
            if let Ok(m) = fs::symlink_metadata(&path) {
                if !m.is_file() {
                    return Err(ReportError::BadInput(format!(
                        "{} is {}: a run's records must be files in its folder",
                        path.display(),
                        crate::fsx::kind_name(m.file_type())
                    )));
                }
            }
        }
        let run = RunDir(dir.clone());
        let cfg = run.read_config().map_err(|source| ReportError::Run {
            path: dir.clone(),
            source: Box::new(source),
        })?;
        let manifest = manifest::read(&dir.join("manifest.json"));
        if manifest.as_ref().is_some_and(|m| !m.finished) || !run.eval().exists() {
            found.unfinished.push(dir);
            continue;
        }
        let text =
            crate::fsx::read_small_text(&run.eval()).map_err(ReportError::io(&run.eval()))?;
        let e: EvalSummary = serde_json::from_str(&text).map_err(|e| {
            ReportError::BadInput(format!(
                "{}: not an evaluation summary: {e}",
                run.eval().display()
            ))
        })?;
        let score = 100.0 * e.mean_subtasks.map_or(e.success_rate, |s| s / 4.0);
        let (task, method) = match &manifest {
            Some(m) => (m.sweep.task.clone(), m.sweep.method.clone()),
            None => (cfg.env.clone(), cfg.agent.name().to_string()),
        };
        let distance_rho = crate::fsx::read_small_text(&dir.join("probe.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<crate::eval::probe::DistanceProbe>(&t).ok())
            .map(|p| p.spearman_per_goal);
        let along_path = crate::fsx::read_small_text(&dir.join("path-eval.json"))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok());
        found.runs.push(RunResult {
            path: dir,
            task,
            method,
            env: cfg.env.clone(),
            seed: cfg.seed,
            score,
            episodes: e.episodes,
            eval_seed: e.seed,
            updates: cfg.total_updates(),
            wall_s: manifest.as_ref().map(|m| m.wall_s),
            cpu_s: manifest.as_ref().map(|m| m.cpu_s),
            distance_rho,
            along_path,
        });
        if let Some(m) = manifest {
            found.manifests.push(m);
        }
    }
    refuse_duplicates(&found.runs)?;
    Ok(found)
}

/// Two runs of one task, method and seed would count that seed twice in the statistics (and
/// share one folder of the page): refused, naming both folders.
fn refuse_duplicates(runs: &[RunResult]) -> Result<(), ReportError> {
    let mut seen: BTreeMap<(&str, &str, u64), &Path> = BTreeMap::new();
    for r in runs {
        if let Some(first) = seen.insert((&r.task, &r.method, r.seed), &r.path) {
            return Err(ReportError::BadInput(format!(
                "{} and {} are both task {}, method {}, seed {}: each seed may count once; \
                 move one of them out of the folders given",
                first.display(),
                r.path.display(),
                r.task,
                r.method,
                r.seed
            )));
        }
    }
    Ok(())
}

/// `s` as literal Markdown text: the punctuation that could open HTML, a link, an image, code,
/// emphasis, an entity or a table cell is backslash-escaped, and line breaks become spaces. For
/// every name a run folder (possibly a stranger's) puts into the report.
pub fn md_text(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '\\' | '`' | '*' | '[' | ']' | '<' | '>' | '|' | '&' | '!' => {
                out.push('\\');
                out.push(c);
            }
            '\n' | '\r' => out.push(' '),
            c => out.push(c),
        }
    }
    out
}

/// `s` as inline code (literal inside, whatever it holds), or as [`md_text`] when it holds what
/// could end the code span early: a backtick or a line break.
fn md_code(s: &str) -> String {
    if s.contains(['`', '\n', '\r']) {
        md_text(s)
    } else {
        format!("`{s}`")
    }
}

/// A relative path as a URL (a Markdown link's or an HTML attribute's): bytes other than
/// letters, digits and `-_./` percent-encoded, so a name in a file name cannot end the link,
/// start a query or fragment, or read as a scheme.
pub(crate) fn url_path(path: &Path) -> String {
    let mut out = String::new();
    for b in path.to_string_lossy().bytes() {
        if b.is_ascii_alphanumeric() || b"-_./".contains(&b) {
            out.push(b as char);
        } else {
            let _ = write!(out, "%{b:02X}");
        }
    }
    out
}

/// One task × method cell.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    pub task: String,
    pub method: String,
    pub seeds: Vec<u64>,
    pub scores: Vec<f64>,
    pub mean: f64,
    pub std: f64,
    pub iqm: Interval,
    pub updates: BTreeSet<u64>,
}

/// The statistics of a set of runs.
#[derive(Debug, Clone)]
pub struct Report {
    pub tasks: Vec<String>,
    pub methods: Vec<String>,
    pub cells: Vec<Cell>,
    /// Tasks every method has runs on: the aggregates use these.
    pub common_tasks: Vec<String>,
    /// Per method: IQM over the common tasks' runs, with its interval, and the plain mean.
    pub aggregate: Vec<(String, Interval, f64)>,
    /// (X, Y, P(X > Y) with interval).
    pub improvement: Vec<(String, String, Interval)>,
    /// Per method: (τ, fraction of runs above τ with interval).
    pub profiles: Vec<(String, Vec<(f64, Interval)>)>,
    /// Things a reader must know (unequal budgets, single seeds, evaluation on a training seed),
    /// as Markdown: the names in them escaped with [`md_text`].
    pub warnings: Vec<String>,
    pub bootstrap: Bootstrap,
}

impl Report {
    /// Score table of `method` over `tasks` (one row of run scores per task).
    pub fn table(&self, method: &str, tasks: &[String]) -> Vec<Vec<f64>> {
        tasks
            .iter()
            .map(|t| {
                self.cell(t, method)
                    .map_or_else(Vec::new, |c| c.scores.clone())
            })
            .collect()
    }

    pub fn cell(&self, task: &str, method: &str) -> Option<&Cell> {
        self.cells
            .iter()
            .find(|c| c.task == task && c.method == method)
    }
}

/// Computes the report of `runs`. Methods appear in `order` first (if given), then by name.
pub fn analyse(runs: &[RunResult], order: &[String], b: Bootstrap) -> Report {
    let mut tasks: Vec<String> = runs
        .iter()
        .map(|r| r.task.clone())
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    // Tasks in the order they first appear keeps a sweep's own order.
    tasks.sort_by_key(|t| runs.iter().position(|r| &r.task == t));
    let mut methods: Vec<String> = runs
        .iter()
        .map(|r| r.method.clone())
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    methods.sort_by_key(|m| {
        (
            order.iter().position(|o| o == m).unwrap_or(usize::MAX),
            m.clone(),
        )
    });
    let mut warnings = Vec::new();
    let mut cells = Vec::new();
    for (ti, t) in tasks.iter().enumerate() {
        for (mi, m) in methods.iter().enumerate() {
            let mut rs: Vec<&RunResult> = runs
                .iter()
                .filter(|r| &r.task == t && &r.method == m)
                .collect();
            if rs.is_empty() {
                continue;
            }
            rs.sort_by_key(|r| r.seed);
            let scores: Vec<f64> = rs.iter().map(|r| r.score).collect();
            let seeds: Vec<u64> = rs.iter().map(|r| r.seed).collect();
            if seeds.windows(2).any(|w| w[0] == w[1]) {
                warnings.push(format!(
                    "{} / {}: several runs share a training seed ({seeds:?})",
                    md_text(t),
                    md_text(m)
                ));
            }
            let cell_b = Bootstrap {
                seed: b.seed ^ ((ti as u64) << 32 | mi as u64),
                ..b
            };
            cells.push(Cell {
                task: t.clone(),
                method: m.clone(),
                mean: stats::mean(&scores),
                std: stats::std_dev(&scores),
                iqm: stats::iqm_interval(std::slice::from_ref(&scores), cell_b),
                updates: rs.iter().map(|r| r.updates).collect(),
                seeds,
                scores,
            });
        }
        let budgets: BTreeSet<u64> = cells
            .iter()
            .filter(|c| &c.task == t)
            .flat_map(|c| c.updates.iter().copied())
            .collect();
        if budgets.len() > 1 {
            warnings.push(format!(
                "{}: the methods were trained for different numbers of updates ({}); the comparison is not at an equal budget",
                md_text(t),
                budgets.iter().map(u64::to_string).collect::<Vec<_>>().join(", ")
            ));
        }
    }
    for c in &cells {
        if c.scores.len() < 3 {
            warnings.push(format!(
                "{} / {}: {} — fewer than 3 training seeds, not a comparison",
                md_text(&c.task),
                md_text(&c.method),
                if c.scores.len() == 1 {
                    "a single seed".to_string()
                } else {
                    format!("{} seeds", c.scores.len())
                }
            ));
        }
    }
    let on_training_seed: Vec<String> = runs
        .iter()
        .filter(|r| r.eval_seed == r.seed)
        .map(|r| r.path.display().to_string())
        .collect();
    if !on_training_seed.is_empty() {
        warnings.push(format!(
            "{} run(s) were evaluated on their own training seed (e.g. {}); evaluate on a held-out seed (`tempdata eval --seed`, or a sweep's eval.seed)",
            on_training_seed.len(),
            md_text(&on_training_seed[0])
        ));
    }
    let episodes: BTreeSet<usize> = runs.iter().map(|r| r.episodes).collect();
    if episodes.len() > 1 {
        warnings.push(format!(
            "evaluations differ in episode count ({episodes:?})"
        ));
    }

    let common_tasks: Vec<String> = tasks
        .iter()
        .filter(|t| {
            methods
                .iter()
                .all(|m| cells.iter().any(|c| &c.task == *t && &c.method == m))
        })
        .cloned()
        .collect();
    let mut report = Report {
        tasks,
        methods,
        cells,
        common_tasks,
        aggregate: Vec::new(),
        improvement: Vec::new(),
        profiles: Vec::new(),
        warnings,
        bootstrap: b,
    };
    let common = report.common_tasks.clone();
    if !common.is_empty() {
        let taus: Vec<f64> = (0..=50).map(|i| i as f64 * 2.0).collect();
        for (mi, m) in report.methods.clone().iter().enumerate() {
            let table = report.table(m, &common);
            let agg_b = Bootstrap {
                seed: b.seed.wrapping_add(1_000 + mi as u64),
                ..b
            };
            let all: Vec<f64> = table.iter().flatten().copied().collect();
            report.aggregate.push((
                m.clone(),
                stats::iqm_interval(&table, agg_b),
                stats::mean(&all),
            ));
            let profile_b = Bootstrap {
                resamples: b.resamples.min(1_000),
                ..agg_b
            };
            report.profiles.push((
                m.clone(),
                stats::performance_profile(&table, &taus, profile_b),
            ));
        }
        for (xi, x) in report.methods.iter().enumerate() {
            for (yi, y) in report.methods.iter().enumerate() {
                if xi == yi {
                    continue;
                }
                let pb = Bootstrap {
                    seed: b.seed.wrapping_add(10_000 + (xi * 64 + yi) as u64),
                    ..b
                };
                report.improvement.push((
                    x.clone(),
                    y.clone(),
                    stats::prob_improvement_interval(
                        &report.table(x, &common),
                        &report.table(y, &common),
                        pb,
                    ),
                ));
            }
        }
    }
    report
}

fn pm(mean: f64, std: f64) -> String {
    format!("{mean:.1} ± {:.1}", 2.0 * std)
}

fn ci(i: &Interval) -> String {
    format!("{:.1} [{:.1}, {:.1}]", i.point, i.low, i.high)
}

/// The report as Markdown: the tables, then the figures written beside it.
pub fn markdown(
    r: &Report,
    found: &Found,
    title: &str,
    figures: &[(String, PathBuf)],
    grid: bool,
) -> String {
    let mut s = String::new();
    // Every name below comes from the run folders (or the command line) and goes through
    // md_text: a name is text, never markup.
    let methods: Vec<String> = r.methods.iter().map(|m| md_text(m)).collect();
    let _ = writeln!(s, "# {}\n", md_text(title));
    let seeds: BTreeSet<usize> = r.cells.iter().map(|c| c.scores.len()).collect();
    let eval_seeds: BTreeSet<u64> = found.runs.iter().map(|x| x.eval_seed).collect();
    let episodes: BTreeSet<usize> = found.runs.iter().map(|x| x.episodes).collect();
    let _ = writeln!(
        s,
        "{} runs: {} tasks × {} methods, {} training seeds per cell; each run evaluated on {} episodes of evaluation seed {}. \
         Scores are success rates × 100 (Kitchen: mean subtasks completed / 4 × 100). Intervals: mean ± 2 standard deviations over seeds, \
         and the interquartile mean (IQM) with a 95% stratified-bootstrap percentile interval ({} resamples, seed {}).\n",
        found.runs.len(),
        r.tasks.len(),
        r.methods.len(),
        seeds.iter().map(usize::to_string).collect::<Vec<_>>().join("–"),
        episodes.iter().map(usize::to_string).collect::<Vec<_>>().join("/"),
        eval_seeds.iter().map(u64::to_string).collect::<Vec<_>>().join(", "),
        r.bootstrap.resamples,
        r.bootstrap.seed
    );
    if let Some(fewest) = seeds.iter().next().filter(|&&n| n <= 4) {
        // With n seeds a resample repeats the lowest seed n times with chance n^-n: 1/27 for 3
        // seeds, above the 2.5% tail, so the percentile interval ends exactly at the seeds'
        // extremes; 1/256 for 4, just inside them.
        let _ = writeln!(
            s,
            "With {fewest} seed{} in a cell, its 95% interval is the range of its seeds (exactly with 3 or fewer, \
             nearly with 4): it says where the seeds fell, not where the method's mean lies. \
             A cell that decides a claim needs 5 seeds.\n",
            if *fewest == 1 { "" } else { "s" }
        );
    }
    if !r.warnings.is_empty() {
        let _ = writeln!(s, "**Read with care:**\n");
        for w in &r.warnings {
            let _ = writeln!(s, "- {w}");
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(s, "## Per task: mean ± 2σ (IQM [95% CI])\n");
    let _ = writeln!(s, "| task | updates | {} |", methods.join(" | "));
    let _ = writeln!(s, "|---|---|{}", "---|".repeat(r.methods.len()));
    for t in &r.tasks {
        let updates: BTreeSet<u64> = r
            .cells
            .iter()
            .filter(|c| &c.task == t)
            .flat_map(|c| c.updates.iter().copied())
            .collect();
        let row: Vec<String> = r
            .methods
            .iter()
            .map(|m| match r.cell(t, m) {
                Some(c) => format!(
                    "{} ({}) n={}",
                    pm(c.mean, c.std),
                    ci(&c.iqm),
                    c.scores.len()
                ),
                None => "–".into(),
            })
            .collect();
        let _ = writeln!(
            s,
            "| {} | {} | {} |",
            md_text(t),
            updates
                .iter()
                .map(u64::to_string)
                .collect::<Vec<_>>()
                .join(", "),
            row.join(" | ")
        );
    }
    if grid {
        s.push_str(&grid_markdown(r));
    }
    let probed: Vec<&String> = r
        .methods
        .iter()
        .filter(|m| {
            found
                .runs
                .iter()
                .any(|x| &x.method == *m && x.distance_rho.is_some())
        })
        .collect();
    if !probed.is_empty() {
        let _ = writeln!(s, "\n## Learned distance vs the maze's shortest paths\n");
        let _ = writeln!(s, "Spearman ρ between the learned distance (TempDATA ‖φ(s) − φ(g)‖, GC-IQL −V) and the shortest-path distance, per goal cell and averaged over goals (`tempdata probe`); mean ± 2σ over seeds. 1 ranks every state as the maze does.\n");
        let _ = writeln!(
            s,
            "| task | {} |",
            probed
                .iter()
                .map(|m| md_text(m))
                .collect::<Vec<_>>()
                .join(" | ")
        );
        let _ = writeln!(s, "|---|{}", "---|".repeat(probed.len()));
        for t in &r.tasks {
            let row: Vec<String> = probed
                .iter()
                .map(|m| {
                    let rho: Vec<f64> = found
                        .runs
                        .iter()
                        .filter(|x| &x.task == t && &x.method == *m)
                        .filter_map(|x| x.distance_rho)
                        .collect();
                    if rho.is_empty() {
                        "–".into()
                    } else {
                        format!(
                            "{:.3} ± {:.3} n={}",
                            stats::mean(&rho),
                            2.0 * stats::std_dev(&rho),
                            rho.len()
                        )
                    }
                })
                .collect();
            if row.iter().any(|c| c != "–") {
                let _ = writeln!(s, "| {} | {} |", md_text(t), row.join(" | "));
            }
        }
    }
    s.push_str(&along_path_markdown(r, found));
    if !r.aggregate.is_empty() {
        let common: Vec<String> = r.common_tasks.iter().map(|t| md_text(t)).collect();
        let _ = writeln!(s, "\n## Across tasks ({})\n", common.join(", "));
        let _ = writeln!(s, "| method | IQM [95% CI] | mean | runs |");
        let _ = writeln!(s, "|---|---|---|---|");
        for (m, i, mean) in &r.aggregate {
            let n: usize = r.table(m, &r.common_tasks).iter().map(Vec::len).sum();
            let _ = writeln!(s, "| {} | {} | {mean:.1} | {n} |", md_text(m), ci(i));
        }
        let _ = writeln!(
            s,
            "\n## Probability of improvement P(row > column) [95% CI]\n"
        );
        let _ = writeln!(s, "| | {} |", methods.join(" | "));
        let _ = writeln!(s, "|---|{}", "---|".repeat(r.methods.len()));
        for x in &r.methods {
            let row: Vec<String> = r
                .methods
                .iter()
                .map(|y| {
                    r.improvement
                        .iter()
                        .find(|(a, b, _)| a == x && b == y)
                        .map_or("–".into(), |(_, _, i)| {
                            format!("{:.2} [{:.2}, {:.2}]", i.point, i.low, i.high)
                        })
                })
                .collect();
            let _ = writeln!(s, "| {} | {} |", md_text(x), row.join(" | "));
        }
    }
    if !figures.is_empty() {
        let _ = writeln!(s, "\n## Figures\n");
        for (caption, path) in figures {
            let _ = writeln!(s, "![{}]({})\n", md_text(caption), url_path(path));
        }
    }
    let cpu: f64 = found.runs.iter().filter_map(|x| x.cpu_s).sum();
    let wall: f64 = found.runs.iter().filter_map(|x| x.wall_s).sum();
    let _ = writeln!(s, "## Provenance\n");
    if cpu > 0.0 {
        let _ = writeln!(s, "- compute: {:.2} CPU-hours ({:.2} run-hours of wall time) over the runs with manifests", cpu / 3600.0, wall / 3600.0);
    }
    let commits: BTreeSet<String> = found
        .manifests
        .iter()
        .flat_map(|m| m.builds())
        .map(|b| md_text(b))
        .collect();
    let spanning: Vec<&Manifest> = found
        .manifests
        .iter()
        .filter(|m| m.builds().len() > 1)
        .collect();
    let cpus: BTreeSet<String> = found
        .manifests
        .iter()
        .map(|m| {
            format!(
                "{} ({} cores; {})",
                md_text(&m.cpu.model),
                m.cpu.cores,
                md_text(&m.cpu.features.join(", "))
            )
        })
        .collect();
    let sweeps: BTreeSet<String> = found
        .manifests
        .iter()
        .map(|m| format!("{} ({})", md_code(&m.sweep.name), md_text(&m.sweep.file)))
        .collect();
    for (what, set) in [
        ("sweeps", sweeps.into_iter().collect::<Vec<_>>()),
        ("commits", commits.into_iter().collect()),
        ("machines", cpus.into_iter().collect()),
    ] {
        if !set.is_empty() {
            let _ = writeln!(s, "- {what}: {}", set.join("; "));
        }
    }
    if let Some(m) = spanning.first() {
        let _ = writeln!(
            s,
            "- {} run(s) trained by more than one build, resumed on another binary (e.g. {} seed {}: {}); such a result is one build's only where the builds train alike",
            spanning.len(),
            md_text(&format!("{}/{}", m.sweep.task, m.sweep.method)),
            m.sweep.seed,
            md_text(&m.builds().join(", "))
        );
    }
    if !found.unfinished.is_empty() {
        let _ = writeln!(
            s,
            "- {} run folder(s) without a finished evaluation left out (e.g. {})",
            found.unfinished.len(),
            md_text(&found.unfinished[0].display().to_string())
        );
    }
    s
}

/// A method's variant split into its grid coordinates: `agent/ROW-COL` (or `ROW-COL`) at the
/// variant's last `-`; `None` for a name without one.
fn grid_coordinates(method: &str) -> Option<(&str, &str)> {
    let variant = method.rsplit_once('/').map_or(method, |(_, v)| v);
    variant
        .rsplit_once('-')
        .filter(|(row, col)| !row.is_empty() && !col.is_empty())
}

/// Per task, the methods as a grid (an ablation's factors): rows and columns are the two parts
/// of each variant name, `temporal-skill` → row `temporal`, column `skill`, in the methods'
/// order; mean ± 2σ and the number of seeds in each cell. A method whose name does not split,
/// or whose cell an earlier method already holds (two agents' `none-skill`), is listed below
/// the grid instead.
/// Per task whose runs were evaluated along the maze's shortest path: success (%) at each goal,
/// by its distance from the start in cells, mean and range over seeds.
fn along_path_markdown(r: &Report, found: &Found) -> String {
    let mut s = String::new();
    for t in &r.tasks {
        let runs: Vec<&RunResult> = found
            .runs
            .iter()
            .filter(|x| &x.task == t && x.along_path.is_some())
            .collect();
        if runs.is_empty() {
            continue;
        }
        if s.is_empty() {
            let _ = writeln!(s, "\n## Success along the shortest path\n");
            let _ = writeln!(s, "Success (%) at goals along the maze's shortest path from the start cell, the last one the benchmark goal (`tempdata eval --along-path`): mean over seeds (lowest–highest) n=seeds. Where a method fails the benchmark, this says how far along the maze it gets.");
        }
        let methods: Vec<&String> = r
            .methods
            .iter()
            .filter(|m| runs.iter().any(|x| &x.method == *m))
            .collect();
        // (cells from the start, cell) of every point any run has, in path order.
        let mut points: Vec<(usize, [usize; 2])> = runs
            .iter()
            .flat_map(|x| x.along_path.iter().flat_map(|p| &p.points))
            .map(|p| (p.cells_from_start, p.cell))
            .collect();
        points.sort();
        points.dedup();
        let goal = points.iter().map(|p| p.0).max();
        let _ = writeln!(s, "\n### {}\n", md_text(t));
        let _ = writeln!(
            s,
            "| cells from the start (cell) | {} |",
            methods
                .iter()
                .map(|m| md_text(m))
                .collect::<Vec<_>>()
                .join(" | ")
        );
        let _ = writeln!(s, "|---|{}", "---|".repeat(methods.len()));
        for &(at, cell) in &points {
            let row: Vec<String> = methods
                .iter()
                .map(|m| {
                    let rates: Vec<f64> = runs
                        .iter()
                        .filter(|x| &x.method == *m)
                        .filter_map(|x| x.along_path.as_ref())
                        .filter_map(|p| p.points.iter().find(|q| q.cells_from_start == at))
                        .map(|q| 100.0 * q.success_rate)
                        .collect();
                    if rates.is_empty() {
                        return "–".into();
                    }
                    let lo = rates.iter().copied().fold(f64::INFINITY, f64::min);
                    let hi = rates.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                    format!(
                        "{:.1} ({lo:.0}–{hi:.0}) n={}",
                        stats::mean(&rates),
                        rates.len()
                    )
                })
                .collect();
            let what = if Some(at) == goal { ", the goal" } else { "" };
            let _ = writeln!(
                s,
                "| {at} ({}, {}){what} | {} |",
                cell[0],
                cell[1],
                row.join(" | ")
            );
        }
    }
    s
}

fn grid_markdown(r: &Report) -> String {
    let mut s = String::new();
    let (mut rows, mut cols): (Vec<&str>, Vec<&str>) = (Vec::new(), Vec::new());
    let mut placed: BTreeMap<(&str, &str), &str> = BTreeMap::new();
    let mut outside: Vec<String> = Vec::new();
    for m in &r.methods {
        let Some((row, col)) = grid_coordinates(m) else {
            outside.push(md_text(m));
            continue;
        };
        if let Some(first) = placed.get(&(row, col)) {
            outside.push(md_text(&format!(
                "{m} (its cell {row}/{col} holds {first})"
            )));
            continue;
        }
        placed.insert((row, col), m);
        if !rows.contains(&row) {
            rows.push(row);
        }
        if !cols.contains(&col) {
            cols.push(col);
        }
    }
    let _ = writeln!(s, "\n## Per task as a grid: mean ± 2σ\n");
    if placed.is_empty() {
        let _ = writeln!(s, "No method's name splits as `ROW-COL`.");
        return s;
    }
    let _ = writeln!(
        s,
        "Rows and columns are the two parts of each method's name (`ROW-COL`)."
    );
    if !outside.is_empty() {
        let _ = writeln!(s, "Not in the grid: {}.", outside.join(", "));
    }
    for t in &r.tasks {
        let _ = writeln!(s, "\n### {}\n", md_text(t));
        let heads: Vec<String> = cols.iter().map(|c| md_text(c)).collect();
        let _ = writeln!(s, "| | {} |", heads.join(" | "));
        let _ = writeln!(s, "|---|{}", "---|".repeat(cols.len()));
        for row in &rows {
            let cells: Vec<String> = cols
                .iter()
                .map(|col| {
                    placed
                        .get(&(*row, *col))
                        .and_then(|m| r.cell(t, m))
                        .map_or("–".into(), |c| {
                            format!("{} n={}", pm(c.mean, c.std), c.scores.len())
                        })
                })
                .collect();
            let _ = writeln!(s, "| {} | {} |", md_text(row), cells.join(" | "));
        }
    }
    s
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// `runs.csv`, `cells.csv`, `aggregate.csv` and `improvement.csv` as (file name, text).
pub fn csv_tables(r: &Report, found: &Found) -> Vec<(&'static str, String)> {
    let mut runs = String::from(
        "task,method,env,seed,score,episodes,eval_seed,updates,wall_s,cpu_s,distance_rho,path\n",
    );
    for x in &found.runs {
        let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.1}"));
        let rho = x.distance_rho.map_or(String::new(), |v| format!("{v:.4}"));
        let _ = writeln!(
            runs,
            "{},{},{},{},{},{},{},{},{},{},{rho},{}",
            csv_field(&x.task),
            csv_field(&x.method),
            csv_field(&x.env),
            x.seed,
            x.score,
            x.episodes,
            x.eval_seed,
            x.updates,
            opt(x.wall_s),
            opt(x.cpu_s),
            csv_field(&x.path.display().to_string())
        );
    }
    let mut cells = String::from(
        "task,method,seeds,mean,std,mean_minus_2std,mean_plus_2std,iqm,iqm_low,iqm_high,updates\n",
    );
    for c in &r.cells {
        let _ = writeln!(
            cells,
            "{},{},{},{},{},{},{},{},{},{},{}",
            csv_field(&c.task),
            csv_field(&c.method),
            c.scores.len(),
            c.mean,
            c.std,
            c.mean - 2.0 * c.std,
            c.mean + 2.0 * c.std,
            c.iqm.point,
            c.iqm.low,
            c.iqm.high,
            c.updates
                .iter()
                .map(u64::to_string)
                .collect::<Vec<_>>()
                .join(" ")
        );
    }
    let mut agg = String::from("method,tasks,iqm,iqm_low,iqm_high,mean\n");
    for (m, i, mean) in &r.aggregate {
        let _ = writeln!(
            agg,
            "{},{},{},{},{},{}",
            csv_field(m),
            r.common_tasks.len(),
            i.point,
            i.low,
            i.high,
            mean
        );
    }
    let mut poi = String::from("x,y,p_x_over_y,low,high\n");
    for (x, y, i) in &r.improvement {
        let _ = writeln!(
            poi,
            "{},{},{},{},{}",
            csv_field(x),
            csv_field(y),
            i.point,
            i.low,
            i.high
        );
    }
    vec![
        ("runs.csv", runs),
        ("cells.csv", cells),
        ("aggregate.csv", agg),
        ("improvement.csv", poi),
    ]
}

/// Groups learning curves by task: task → run folders (for one figure per task).
pub fn runs_by_task(found: &Found) -> BTreeMap<String, Vec<&RunResult>> {
    let mut m: BTreeMap<String, Vec<&RunResult>> = BTreeMap::new();
    for r in &found.runs {
        m.entry(r.task.clone()).or_default().push(r);
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(task: &str, method: &str, seed: u64, score: f64, updates: u64) -> RunResult {
        RunResult {
            path: format!("/r/{task}/{method}/{seed}").into(),
            task: task.into(),
            method: method.into(),
            env: task.into(),
            seed,
            score,
            episodes: 50,
            eval_seed: 99,
            updates,
            wall_s: None,
            cpu_s: None,
            distance_rho: None,
            along_path: None,
        }
    }

    /// The table worked by hand: a has 20/40/60 on t1 (mean 40, σ 20) and 100/100/100 on t2;
    /// b has 0/0/30 and 50/50/50.
    #[test]
    fn a_small_table_by_hand() {
        let runs = vec![
            run("t1", "a", 0, 20.0, 10),
            run("t1", "a", 1, 40.0, 10),
            run("t1", "a", 2, 60.0, 10),
            run("t2", "a", 0, 100.0, 10),
            run("t2", "a", 1, 100.0, 10),
            run("t2", "a", 2, 100.0, 10),
            run("t1", "b", 0, 0.0, 10),
            run("t1", "b", 1, 0.0, 10),
            run("t1", "b", 2, 30.0, 10),
            run("t2", "b", 0, 50.0, 10),
            run("t2", "b", 1, 50.0, 10),
            run("t2", "b", 2, 50.0, 10),
        ];
        let r = analyse(
            &runs,
            &[],
            Bootstrap {
                resamples: 2_000,
                ..Default::default()
            },
        );
        assert_eq!(r.methods, ["a", "b"]);
        let c = r.cell("t1", "a").unwrap();
        assert_eq!((c.mean, c.std), (40.0, 20.0));
        assert_eq!(c.iqm.point, 40.0, "three values: nothing trimmed");
        // Pooled a: 20 40 60 100 100 100 → drop one each end → (40 + 60 + 100 + 100) / 4 = 75.
        assert_eq!(r.aggregate[0].1.point, 75.0);
        // Pooled b: 0 0 30 50 50 50 → (0 + 30 + 50 + 50) / 4 = 32.5.
        assert_eq!(r.aggregate[1].1.point, 32.5);
        // P(a > b): t1 pairs: 20 beats 0,0 and loses to 30; 40, 60 beat all → 8/9; t2: 1.
        let p = r
            .improvement
            .iter()
            .find(|(x, y, _)| x == "a" && y == "b")
            .unwrap()
            .2;
        assert!((p.point - (8.0 / 9.0 + 1.0) / 2.0).abs() < 1e-12, "{p:?}");
        assert!(r.warnings.is_empty(), "{:?}", r.warnings);
        let md = markdown(
            &r,
            &Found {
                runs: runs.clone(),
                ..Default::default()
            },
            "T",
            &[],
            false,
        );
        assert!(
            md.contains("| t1 | 10 | 40.0 ± 40.0 (40.0 [20.0, 60.0])"),
            "{md}"
        );
        assert_eq!(
            (c.iqm.low, c.iqm.high),
            (20.0, 60.0),
            "three seeds: the interval is their range"
        );
        assert!(
            md.contains("With 3 seeds in a cell, its 95% interval is the range"),
            "{md}"
        );
        assert!(!md.contains("as a grid"), "{md}");
        assert!(md.contains("| a | 75.0 ["), "{md}");
    }

    /// `--grid`: `agent/ROW-COL` methods become a rows × columns table per task, a missing
    /// combination shows as –, and a name outside the grid is listed, not dropped silently.
    #[test]
    fn a_grid_puts_each_variant_at_its_row_and_column() {
        let mut runs = Vec::new();
        for (m, score) in [
            ("x/temporal-skill", 10.0),
            ("x/state-skill", 20.0),
            ("x/temporal-gciql", 30.0),
            ("gcbc", 40.0),
        ] {
            for seed in 0..3 {
                runs.push(run("t", m, seed, score + seed as f64, 10));
            }
        }
        let r = analyse(
            &runs,
            &[],
            Bootstrap {
                resamples: 100,
                ..Default::default()
            },
        );
        let md = markdown(
            &r,
            &Found {
                runs,
                ..Default::default()
            },
            "T",
            &[],
            true,
        );
        // Methods sort by name: gcbc, x/state-skill, x/temporal-gciql, x/temporal-skill.
        assert!(md.contains("| | skill | gciql |"), "{md}");
        assert!(md.contains("| state | 21.0 ± 2.0 n=3 | – |"), "{md}");
        assert!(
            md.contains("| temporal | 11.0 ± 2.0 n=3 | 31.0 ± 2.0 n=3 |"),
            "{md}"
        );
        assert!(md.contains("Not in the grid: gcbc."), "{md}");

        // Two agents' variants of one name: the first holds the cell, the second is named.
        let runs = vec![run("t", "a/x-y", 0, 1.0, 10), run("t", "b/x-y", 0, 2.0, 10)];
        let b = Bootstrap {
            resamples: 100,
            ..Default::default()
        };
        let found = Found {
            runs: runs.clone(),
            ..Default::default()
        };
        let md = markdown(&analyse(&runs, &[], b), &found, "T", &[], true);
        assert!(md.contains("| x | 1.0 ± 0.0 n=1 |"), "{md}");
        assert!(
            md.contains("Not in the grid: b/x-y (its cell x/y holds a/x-y)."),
            "{md}"
        );
        // No name splits: a sentence, not an empty table.
        let runs = vec![run("t", "gcbc", 0, 1.0, 10)];
        let md = markdown(&analyse(&runs, &[], b), &found, "T", &[], true);
        assert!(md.contains("No method's name splits as `ROW-COL`."), "{md}");
        assert!(!md.contains("| | |"), "{md}");
    }

    /// A run folder's names are literal text in the Markdown, and figure paths plain URLs.
    #[test]
    fn names_are_markdown_text_and_paths_urls() {
        assert_eq!(
            md_text("<b>|[x](javascript:y)`*&!\nz"),
            "\\<b\\>\\|\\[x\\](javascript:y)\\`\\*\\&\\! z"
        );
        assert_eq!(md_text("gciql/temporal-skill_2"), "gciql/temporal-skill_2");
        assert_eq!(md_code("<a> | *b*"), "`<a> | *b*`");
        assert_eq!(md_code("a`<b>"), "a\\`\\<b\\>");
        assert_eq!(
            url_path(Path::new("curves-a b)<.png")),
            "curves-a%20b%29%3C.png"
        );
    }

    /// Runs evaluated along the path get a table per task: each goal's mean success and the
    /// seeds' range per method, the last row the goal; runs without it leave no table.
    #[test]
    fn success_along_the_path_is_tabled_per_goal() {
        use crate::train::along_path::{PathEval, PathPoint};
        let path = |rates: [f64; 2]| PathEval {
            env: "antmaze-umaze".into(),
            episodes: 10,
            seed: 9,
            start: [1, 1],
            goal: [3, 1],
            points: [(3, [2, 3]), (6, [3, 1])]
                .iter()
                .zip(rates)
                .map(|(&(at, cell), success_rate)| PathPoint {
                    cells_from_start: at,
                    cell,
                    goal: None,
                    success_rate,
                    stderr: 0.0,
                    mean_final_distance: 0.0,
                })
                .collect(),
        };
        let mut runs = Vec::new();
        for (seed, (a, b)) in [([1.0, 0.4], [0.5, 0.0]), ([0.8, 0.6], [0.7, 0.0])]
            .into_iter()
            .enumerate()
        {
            let mut x = run("ant", "hiql", seed as u64, 50.0, 10);
            x.along_path = Some(path(a));
            runs.push(x);
            let mut y = run("ant", "gciql", seed as u64, 0.0, 10);
            y.along_path = Some(path(b));
            runs.push(y);
        }
        runs.push(run("maze", "hiql", 0, 10.0, 10));
        let found = Found {
            runs: runs.clone(),
            ..Default::default()
        };
        let md = markdown(
            &analyse(&runs, &[], Bootstrap::default()),
            &found,
            "T",
            &[],
            false,
        );
        assert!(md.contains("## Success along the shortest path"), "{md}");
        assert!(
            md.contains("| cells from the start (cell) | gciql | hiql |"),
            "{md}"
        );
        assert!(
            md.contains("| 3 (2, 3) | 60.0 (50–70) n=2 | 90.0 (80–100) n=2 |"),
            "{md}"
        );
        assert!(
            md.contains("| 6 (3, 1), the goal | 0.0 (0–0) n=2 | 50.0 (40–60) n=2 |"),
            "{md}"
        );
        assert!(
            !md.contains("### maze"),
            "no path evaluation, no table: {md}"
        );
    }

    #[test]
    fn unequal_budgets_single_seeds_and_training_seed_evaluations_are_called_out() {
        let mut runs = vec![run("t", "a", 0, 10.0, 100), run("t", "b", 0, 20.0, 200)];
        runs[1].eval_seed = 0;
        let r = analyse(
            &runs,
            &["b".to_string()],
            Bootstrap {
                resamples: 100,
                ..Default::default()
            },
        );
        assert_eq!(r.methods, ["b", "a"], "the given order first");
        let all = r.warnings.join("\n");
        assert!(
            all.contains("different numbers of updates (100, 200)"),
            "{all}"
        );
        assert!(all.contains("a single seed"), "{all}");
        assert!(
            all.contains("evaluated on their own training seed"),
            "{all}"
        );
    }
}
