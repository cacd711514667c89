//! The run-folder arguments shared by every training command (`train`, `expert train`).

use std::path::PathBuf;

use clap::Args;

#[derive(Debug, Args, Default)]
pub struct RunArgs {
    /// Settings on top of the defaults as TOML key=value: `--set steps=20000 --set tempdata.rollout_length=5`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
    /// Run folder (config, metrics, checkpoints, evaluation).
    #[arg(long, conflicts_with = "resume")]
    pub out: Option<PathBuf>,
    /// Continue the run in this folder from its last checkpoint.
    #[arg(long, value_name = "RUN")]
    pub resume: Option<PathBuf>,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}
