//! tempdata: offline model-based goal-conditioned RL (TempDATA) in Rust.
//!
//! Data flows left to right through the modules, and each may depend only on those before it:
//! [`sim`] (MuJoCo) → [`envs`] (goal-conditioned environments) → [`data`] (D4RL datasets) →
//! [`collect`] (dataset generators) → [`nn`] / [`agents`] / [`train`] / [`eval`] (learning) →
//! [`render`] (videos, pixel observations, figures) → [`sweep`] / [`report`] (seeds, budgets,
//! statistics) → `cli` (the `tempdata` commands, in the binary).

pub mod collect;
pub mod data;
pub mod agents;
pub mod envs;
pub mod eval;
pub mod expert;
pub mod leftovers;
pub mod nn;
pub mod render;
pub mod report;
pub mod rng;
pub mod sim;
pub mod sweep;
pub mod train;

/// mimalloc for every program built on this crate (the `tempdata` binary, the tests, the
/// benches). A pixel batch allocates blocks of 10–80 MB per layer and update (image rows, conv
/// patches, their gradients); glibc serves every block above 32 MB with a fresh `mmap`, so each
/// update faulted its pages in again and spent more time in the kernel than computing. mimalloc
/// reuses them: `tempdata bench train --pixels` ran 2–3× more updates/s (docs/performance.md).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Exit status for a run that failed for a reason other than those below.
pub const EXIT_FAILURE: i32 = 1;
/// Exit status for bad command-line usage (clap's own convention).
pub const EXIT_USAGE: i32 = 2;
/// Exit status for an input file (dataset, model, config) that is missing or malformed.
pub const EXIT_BAD_INPUT: i32 = 3;
/// Exit status for a simulator failure (MuJoCo error, unstable simulation).
pub const EXIT_SIM: i32 = 4;
