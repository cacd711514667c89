//! `tempdata quickstart`: the README's main job on its built-in default. Collects a
//! pointmaze-umaze dataset with the D4RL procedure and prints its summary and environment check.

use std::path::PathBuf;

use clap::Args;

use super::collect::{self, CollectArgs};
use super::dataset::{self, DatasetCommand, InfoArgs};

#[derive(Debug, Args)]
pub struct QuickstartArgs {
    /// Folder for the run's files.
    #[arg(long, default_value = "runs/quickstart")]
    out: PathBuf,
    /// Rows to collect.
    #[arg(long, default_value_t = 200_000)]
    steps: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

pub fn run(args: QuickstartArgs) -> anyhow::Result<()> {
    let file = args.out.join("pointmaze-umaze.hdf5");
    eprintln!("[1/2] collecting {} steps of pointmaze-umaze into {}", args.steps, file.display());
    collect::run(CollectArgs::new("pointmaze-umaze", args.steps, args.seed, file.clone()))?;
    eprintln!("[2/2] dataset summary");
    dataset::run(DatasetCommand::Info(InfoArgs::new(file, Some("pointmaze-umaze".into()))))
}
