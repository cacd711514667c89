//! Errors raised by the simulator wrapper.

use std::path::PathBuf;

/// Everything that can go wrong while loading or running a MuJoCo model.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// MuJoCo rejected the model; `message` is MuJoCo's own compiler text.
    #[error("MuJoCo could not load model {source_name}: {message}")]
    Load {
        source_name: String,
        message: String,
    },
    /// The model file could not be read from disk.
    #[error("cannot read model file {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// A named element (joint, body, ...) does not exist in the model.
    #[error("model has no {kind} named {name:?}")]
    UnknownName { kind: &'static str, name: String },
    /// A state vector's length does not match the model.
    #[error("state field {field} has length {got}, the model needs {expected}")]
    StateShape {
        field: &'static str,
        expected: usize,
        got: usize,
    },
    /// MuJoCo flagged the simulation as diverged (NaN/inf accelerations) and reset it.
    #[error("simulation became unstable at t = {time:.3} s ({what}); MuJoCo reset the state")]
    Unstable { time: f64, what: String },
    /// A value handed to the simulator is not finite.
    #[error("non-finite value in {field} at index {index}: {value}")]
    NonFinite {
        field: &'static str,
        index: usize,
        value: f64,
    },
    /// MuJoCo failed to allocate its data structures.
    #[error("MuJoCo could not allocate {what}")]
    Alloc { what: &'static str },
}

crate::error_kind!(SimError);

impl SimError {
    pub fn kind(&self) -> crate::ErrorKind {
        match self {
            SimError::Io { .. } | SimError::Load { .. } => crate::ErrorKind::BadInput,
            _ => crate::ErrorKind::Simulator,
        }
    }
}
