//! Sweeps: a TOML file of tasks, agents, seeds and a shared update budget, expanded into run
//! folders ([`plan`]), each run trained, evaluated on the sweep's own evaluation seed and
//! described by a manifest ([`task`], [`manifest`]), locally or as a Slurm job array ([`slurm`]).
//! Finished runs are skipped and killed ones resume from their checkpoints, so a sweep can be
//! run again until it completes; with a records folder ([`records`]) even on a machine where
//! the run folders are gone.

pub mod datasets;
pub mod manifest;
pub mod plan;
pub mod records;
pub mod slurm;
pub mod task;

pub use plan::{expand, read, Plan, PlanError, PlannedDataset, PlannedRun, SweepFile};
pub use task::{execute, state, steps_done, RunState};
