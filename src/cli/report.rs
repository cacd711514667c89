//! `tempdata report`: tables and figures of run folders (a sweep's, or any `train` runs), with
//! seeds, budgets and intervals.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use tempdata::report::{self, figures, stats::Bootstrap};

use super::UsageError;

#[derive(Debug, Args)]
pub struct ReportArgs {
    /// Run folders, or folders holding them (a sweep's --out): searched six levels deep.
    #[arg(required = true)]
    runs: Vec<PathBuf>,
    /// Folder for report.md, the CSV tables and the figures.
    #[arg(long)]
    out: PathBuf,
    /// Title of the report.
    #[arg(long, default_value = "Results")]
    title: String,
    /// Methods in this order first (e.g. `--order tempdata,gciql,gcbc`).
    #[arg(long, value_delimiter = ',')]
    order: Vec<String>,
    /// Bootstrap resamples of each interval.
    #[arg(long, default_value_t = 5_000)]
    resamples: usize,
    /// Seed of the bootstrap resampling (a report is reproducible from it).
    #[arg(long, default_value_t = 0)]
    bootstrap_seed: u64,
}

pub fn run(args: ReportArgs) -> anyhow::Result<()> {
    if args.resamples < 100 {
        return Err(UsageError(format!("--resamples {}: at least 100 are needed for a 95% interval", args.resamples)).into());
    }
    let found = report::collect_runs(&args.runs)?;
    if found.runs.is_empty() {
        return Err(UsageError(format!("no evaluated run folders under {} ({} unfinished)", args.runs.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", "), found.unfinished.len())).into());
    }
    let b = Bootstrap { resamples: args.resamples, confidence: 0.95, seed: args.bootstrap_seed };
    let r = report::analyse(&found.runs, &args.order, b);
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let figs = figures::write_all(&r, &found, &args.out)?;
    for (name, text) in report::csv_tables(&r, &found) {
        tempdata::train::write_atomic(&args.out.join(name), text.as_bytes())?;
    }
    let md = report::markdown(&r, &found, &args.title, &figs);
    tempdata::train::write_atomic(&args.out.join("report.md"), md.as_bytes())?;
    print!("{md}");
    eprintln!("wrote {} (report.md, runs.csv, cells.csv, aggregate.csv, improvement.csv, {} figures)", args.out.display(), figs.len());
    Ok(())
}
