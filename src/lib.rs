//! tempdata: offline model-based goal-conditioned RL (TempDATA) in Rust.
//!
//! Data flows left to right through the modules, and each may depend only on those before it:
//! [`sim`] (MuJoCo) → [`envs`] (goal-conditioned environments, state or pixel observations) →
//! [`data`] (D4RL datasets) → [`collect`] (dataset generators) → [`nn`] → [`agents`] →
//! [`fit`] (whether a dataset fits an environment, an agent and an encoder) → [`eval`] → [`train`] → [`expert`] (learning) → [`render`] (videos, figures, pixel datasets) →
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
pub mod fit;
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

impl BadInput {
    pub fn kind(&self) -> ErrorKind {
        ErrorKind::BadInput
    }
}

impl BadUsage {
    pub fn kind(&self) -> ErrorKind {
        ErrorKind::Usage
    }
}

/// A failure that carries its kind from elsewhere: a sweep's failed runs end the sweep with the
/// worst kind among them, read back from the runs' exit statuses.
#[derive(Debug, thiserror::Error)]
#[error("{message}")]
pub struct Failure {
    pub kind: ErrorKind,
    pub message: String,
}

impl Failure {
    pub fn kind(&self) -> ErrorKind {
        self.kind
    }
}

/// Each typed error of the library registers how to find its kind here, beside its own
/// definition ([`error_kind!`]): the binary's exit status comes from the type, with no central
/// list for a new error type to be missing from.
#[doc(hidden)]
// linkme gathers the registrations in one link section: the only unsafety is the attribute.
#[allow(unsafe_code)]
#[linkme::distributed_slice]
pub static ERROR_KINDS: [fn(&(dyn std::error::Error + 'static)) -> Option<ErrorKind>];

/// Registers a typed error's `kind()` method with [`kind_of`]: `error_kind!(TrainError);` next
/// to the type's `impl`.
macro_rules! error_kind {
    ($t:ty) => {
        #[allow(unsafe_code)]
        const _: () = {
            #[linkme::distributed_slice($crate::ERROR_KINDS)]
            static KIND: fn(&(dyn std::error::Error + 'static)) -> Option<$crate::ErrorKind> =
                |e| e.downcast_ref::<$t>().map(<$t>::kind);
        };
    };
}
pub(crate) use error_kind;

error_kind!(BadInput);
error_kind!(BadUsage);
error_kind!(Failure);

/// The kind of one error, where it is one of the library's typed errors (each registers its
/// kind with [`error_kind!`]) or an I/O error; `None` for any other. A caller walks an error's
/// chain and takes the first kind it finds.
pub fn kind_of(e: &(dyn std::error::Error + 'static)) -> Option<ErrorKind> {
    ERROR_KINDS
        .iter()
        .find_map(|kind| kind(e))
        .or_else(|| e.downcast_ref::<std::io::Error>().map(|_| ErrorKind::Io))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn first_kind(e: &anyhow::Error) -> Option<ErrorKind> {
        e.chain().find_map(kind_of)
    }

    /// Each typed error is found wherever it sits in a chain of context, and a failure read back
    /// from a run keeps its kind: a sweep whose run hit the simulator exits 4, not 1.
    #[test]
    fn every_typed_error_names_its_kind_through_context() {
        let cases: Vec<(anyhow::Error, ErrorKind)> = vec![
            (
                anyhow::Error::from(Failure {
                    kind: ErrorKind::Simulator,
                    message: "2 run(s) failed".into(),
                }),
                ErrorKind::Simulator,
            ),
            (
                anyhow::Error::from(sweep::slurm::SlurmError {
                    command: "sbatch".into(),
                    why: "not found".into(),
                }),
                ErrorKind::Internal,
            ),
            (
                anyhow::Error::from(sweep::PlanError {
                    path: "s.toml".into(),
                    why: "no tasks".into(),
                }),
                ErrorKind::Usage,
            ),
            (
                anyhow::Error::from(BadInput("bad".into())),
                ErrorKind::BadInput,
            ),
            (
                anyhow::Error::from(std::io::Error::other("disk full")),
                ErrorKind::Io,
            ),
            (
                anyhow::Error::from(report::ReportError::BadInput("a link".into())),
                ErrorKind::BadInput,
            ),
            (
                anyhow::Error::from(report::ReportError::Figure(render::FigureError::Usage(
                    "nothing to plot".into(),
                ))),
                ErrorKind::Usage,
            ),
            (
                anyhow::Error::from(eval::EvalError::Usage("per_cell".into())),
                ErrorKind::Usage,
            ),
        ];
        for (e, kind) in cases {
            let wrapped = e.context("while doing a thing").context("in a sweep");
            assert_eq!(first_kind(&wrapped), Some(kind), "{wrapped:#}");
        }
        assert_eq!(ErrorKind::Simulator.exit_code(), EXIT_SIM);
        assert_eq!(first_kind(&anyhow::anyhow!("untyped")), None);
    }

    /// Every error type with a `kind()` registers it: the source of each file that defines one
    /// names it in `error_kind!`, so no typed error can fall through to "internal" (exit 1).
    #[test]
    fn every_error_type_with_a_kind_registers_it() {
        let src = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
        let mut files = vec![src.clone()];
        let mut checked = 0;
        while let Some(path) = files.pop() {
            if path.is_dir() {
                files.extend(std::fs::read_dir(&path).unwrap().map(|e| e.unwrap().path()));
                continue;
            }
            if path.extension().is_none_or(|e| e != "rs") {
                continue;
            }
            let text = std::fs::read_to_string(&path).unwrap();
            let lines: Vec<&str> = text.lines().collect();
            for (i, line) in lines.iter().enumerate() {
                let line = line.trim();
                let is_kind = ["pub fn kind(&self) -> ", "pub(crate) fn kind(&self) -> "]
                    .iter()
                    .any(|p| line.starts_with(p));
                if !(is_kind && line.ends_with("ErrorKind {")) {
                    continue;
                }
                // The type of the nearest `impl` above (`impl Name {`, `impl<T> Name<T> {`).
                let owner = lines[..i]
                    .iter()
                    .rev()
                    .map(|l| l.trim())
                    .find(|l| l.starts_with("impl ") || l.starts_with("impl<"))
                    .map(|l| {
                        let rest = if l.starts_with("impl<") {
                            l.split_once("> ").map_or(l, |(_, r)| r)
                        } else {
                            &l["impl ".len()..]
                        };
                        rest.split([' ', '<', '{'])
                            .next()
                            .unwrap_or(rest)
                            .to_string()
                    })
                    .unwrap_or_else(|| {
                        panic!("{}:{}: kind() outside an impl", path.display(), i + 1)
                    });
                // A registration is a line of its own, not a mention in a comment.
                let registered = lines.iter().any(|l| {
                    let l = l.trim();
                    l == format!("crate::error_kind!({owner});")
                        || l == format!("error_kind!({owner});")
                });
                assert!(
                    registered,
                    "{}: {owner} has a kind() but no `error_kind!({owner});` line",
                    path.display()
                );
                checked += 1;
            }
        }
        assert!(checked >= 18, "found {checked} error types");
        assert_eq!(
            ERROR_KINDS.len(),
            checked,
            "one registration per error type"
        );
    }
}
