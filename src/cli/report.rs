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
    /// Also show each task's methods as a grid, for an ablation's factors: a method
    /// `agent/ROW-COL` (its variant's name split at the last `-`) goes to row ROW, column COL.
    #[arg(long)]
    grid: bool,
    /// Bootstrap resamples of each interval.
    #[arg(long, default_value_t = 5_000)]
    resamples: usize,
    /// Seed of the bootstrap resampling (a report is reproducible from it).
    #[arg(long, default_value_t = 0)]
    bootstrap_seed: u64,
    /// Also put the report into this Markdown file, between the lines
    /// `<!-- report:begin -->` and `<!-- report:end -->` (headings one level down, figure links
    /// relative to the file).
    #[arg(long, value_name = "FILE")]
    readme: Option<PathBuf>,
    /// Also write index.html: the tables and figures, and per run its config, manifest,
    /// evaluation, heatmaps and videos (`RUN/videos/*.mp4`), copied beside it. Opens from disk.
    #[arg(long)]
    html: bool,
    /// After writing, serve the report folder on http://127.0.0.1:PORT until interrupted
    /// (implies --html).
    #[arg(long, value_name = "PORT")]
    serve: Option<u16>,
}

/// The bootstrap resamples `--resamples` accepts.
const RESAMPLES: std::ops::RangeInclusive<usize> = 100..=1_000_000;

const BEGIN: &str = "<!-- report:begin -->";
const END: &str = "<!-- report:end -->";

/// `doc` with the text between its report markers replaced by `report`, its headings one level
/// down and its figure links prefixed by `figures` (the report folder as seen from `doc`).
fn embed(doc: &str, report: &str, figures: &str) -> Result<String, String> {
    let (Some(b), Some(e)) = (doc.find(BEGIN), doc.find(END)) else {
        return Err(format!(
            "the file has no {BEGIN} ... {END} lines to put the report between"
        ));
    };
    if e < b {
        return Err(format!("{END} comes before {BEGIN}"));
    }
    let body: String = report
        .lines()
        .map(|l| {
            let l = if l.starts_with('#') {
                format!("#{l}")
            } else {
                l.to_string()
            };
            // The last `](`: a caption's own brackets are escaped, the target is a plain path.
            match (l.strip_prefix("!["), l.rfind("](")) {
                (Some(_), Some(i)) if !l[i + 2..].starts_with('/') => {
                    format!("{}]({figures}/{}", &l[..i], &l[i + 2..])
                }
                _ => l,
            }
        })
        .map(|l| format!("{l}\n"))
        .collect();
    Ok(format!("{}{BEGIN}\n{body}{}", &doc[..b], &doc[e..]))
}

pub fn run(args: ReportArgs) -> anyhow::Result<()> {
    if !RESAMPLES.contains(&args.resamples) {
        return Err(UsageError(format!(
            "--resamples {}: must be in {}..={} (at least 100 for a 95% interval; the bound keeps \
             the bootstrap's memory and time finite)",
            args.resamples,
            RESAMPLES.start(),
            RESAMPLES.end()
        ))
        .into());
    }
    // Not the report's own folder: its copies of the runs would be counted again.
    let found = report::collect_runs(&args.runs, std::slice::from_ref(&args.out))?;
    if found.runs.is_empty() {
        return Err(UsageError(format!(
            "no evaluated run folders under {} ({} unfinished)",
            args.runs
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
            found.unfinished.len()
        ))
        .into());
    }
    let b = Bootstrap {
        resamples: args.resamples,
        confidence: 0.95,
        seed: args.bootstrap_seed,
    };
    let r = report::analyse(&found.runs, &args.order, b);
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let figs = figures::write_all(&r, &found, &args.out)?;
    for (name, text) in report::csv_tables(&r, &found) {
        tempdata::fsx::write_bytes(&args.out.join(name), text.as_bytes())?;
    }
    let md = report::markdown(&r, &found, &args.title, &figs, args.grid);
    tempdata::fsx::write_bytes(&args.out.join("report.md"), md.as_bytes())?;
    if let Some(readme) = &args.readme {
        let doc = std::fs::read_to_string(readme)
            .with_context(|| format!("reading {}", readme.display()))?;
        let base = readme
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(std::path::Path::new("."));
        let out_abs = std::path::absolute(&args.out)?;
        let base_abs = std::path::absolute(base)?;
        let figures = out_abs
            .strip_prefix(&base_abs)
            .map_or(out_abs.display().to_string(), |p| p.display().to_string());
        let new = embed(&doc, &md, &figures)
            .map_err(|e| UsageError(format!("--readme {}: {e}", readme.display())))?;
        tempdata::fsx::write_bytes(readme, new.as_bytes())?;
        eprintln!("put the report into {}", readme.display());
    }
    print!("{md}");
    eprintln!(
        "wrote {} (report.md, runs.csv, cells.csv, aggregate.csv, improvement.csv, {} figures)",
        args.out.display(),
        figs.len()
    );
    if args.html || args.serve.is_some() {
        let page = report::html::write_page(&args.out, &args.title, &md, &found)?;
        eprintln!("wrote {}", page.display());
    }
    if let Some(port) = args.serve {
        report::serve::serve(&args.out, port)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embed_replaces_only_the_marked_section() {
        let doc =
            "# Tool\n\n## Results\n<!-- report:begin -->\nold\n<!-- report:end -->\n\n## After\n";
        let report = "# Title\n\n## Per task\n| a |\n![Profile](profile.png)\n";
        let out = embed(doc, report, "docs/results").unwrap();
        assert_eq!(out, "# Tool\n\n## Results\n<!-- report:begin -->\n## Title\n\n### Per task\n| a |\n![Profile](docs/results/profile.png)\n<!-- report:end -->\n\n## After\n");
        assert!(embed("no markers", report, ".").is_err());
        // Idempotent: embedding again gives the same file.
        assert_eq!(embed(&out, report, "docs/results").unwrap(), out);
        // A caption's escaped brackets are not taken for the link's.
        let out = embed(doc, "![Curves, a\\](b](curves-a.png)\n", "f").unwrap();
        assert!(out.contains("![Curves, a\\](b](f/curves-a.png)\n"), "{out}");
    }
}
