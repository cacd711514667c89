//! tempdata: offline model-based goal-conditioned RL (TempDATA) in Rust.
//!
//! Data flows left to right through the modules, and each may depend only on those before it:
//! [`sim`] (MuJoCo) → [`envs`] (goal-conditioned environments, state or pixel observations) →
//! [`data`] (D4RL datasets) → [`collect`] (dataset generators) → [`nn`] → [`agents`] →
//! [`eval`] → [`train`] → [`expert`] (learning) → [`render`] (videos, figures, pixel datasets) →
//! [`sweep`] → [`report`] (seeds, budgets, statistics) → `cli` (the `tempdata` commands, in the
//! binary). Beneath them all: [`rng`] (named random streams), [`fsx`] (atomic writes, file
//! digests), [`lock`] (folder locks), [`run`]
//! (the run folder) and [`choice`] (the enums users pick by name); beside them [`assets`] (the
//! original D4RL model files, fetched or found).
//!
//! `unsafe` code is refused everywhere but in [`sim`] (the MuJoCo and OpenGL calls) and the SIMD
//! dispatch of `nn::simd` (which allows it for the feature-enabled builds it generates).
#![deny(unsafe_code)]

pub mod agents;
pub mod assets;
pub mod choice;
pub mod collect;
pub mod data;
pub mod envs;
pub mod eval;
pub mod expert;
pub mod fsx;
pub mod lock;
pub mod nn;
pub mod render;
pub mod report;
pub mod rng;
pub mod run;
#[allow(unsafe_code)]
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

/// What kind of failure an error is: each subsystem's error says so with a `kind()` method, and
/// the binary maps kinds to exit statuses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// An impossible option or value (exit 2).
    Usage,
    /// An input file that is missing, malformed or does not fit (exit 3).
    BadInput,
    /// The simulator failed (exit 4).
    Simulator,
    /// Writing output failed: disk full, permissions (exit 1).
    Io,
    /// Anything else, a bug included (exit 1).
    Internal,
}

impl ErrorKind {
    pub fn exit_code(self) -> i32 {
        match self {
            ErrorKind::Usage => EXIT_USAGE,
            ErrorKind::BadInput => EXIT_BAD_INPUT,
            ErrorKind::Simulator => EXIT_SIM,
            ErrorKind::Io | ErrorKind::Internal => EXIT_FAILURE,
        }
    }
}

/// Exit status for a run that failed for a reason other than those below.
pub const EXIT_FAILURE: i32 = 1;
/// Exit status for bad command-line usage (clap's own convention).
pub const EXIT_USAGE: i32 = 2;
/// Exit status for an input file (dataset, model, config) that is missing or malformed.
pub const EXIT_BAD_INPUT: i32 = 3;
/// Exit status for a simulator failure (MuJoCo error, unstable simulation).
pub const EXIT_SIM: i32 = 4;

/// An input file that is missing, malformed or not what it claims to be (exit 3), raised by the
/// parts of the library that have no error type of their own (report folders, run records).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

/// An option or value that cannot run (exit 2), raised inside the library.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadUsage(pub String);
