//! Errors of dataset reading, writing and validation. Every variant names the file and, where it
//! applies, the HDF5 key, so a user can find the problem without a debugger.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum DataError {
    #[error("{path}: cannot read file: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: cannot write: {why}")]
    Write { path: PathBuf, why: String },
    #[error("{path}: not an HDF5 file (no HDF5 signature found)")]
    NotHdf5 { path: PathBuf },
    #[error("{path}: HDF5 error while {context}: {message}")]
    Hdf5 {
        path: PathBuf,
        context: String,
        message: String,
    },
    #[error("{path}: the HDF5 library crashed reading this file ({how}): its headers are damaged")]
    Crashed { path: PathBuf, how: String },
    #[error("{path}: missing required dataset {key:?} (a D4RL file has observations, actions, rewards, terminals)")]
    MissingKey { path: PathBuf, key: String },
    #[error("{path}: dataset {key:?} has type {found}, expected {expected}")]
    WrongDtype {
        path: PathBuf,
        key: String,
        found: String,
        expected: String,
    },
    #[error("{path}: dataset {key:?} has shape {shape:?}, expected {expected}")]
    Shape {
        path: PathBuf,
        key: String,
        shape: Vec<usize>,
        expected: String,
    },
    #[error("{path}: dataset {key:?} has {len} rows but observations has {expected}")]
    LengthMismatch {
        path: PathBuf,
        key: String,
        len: usize,
        expected: usize,
    },
    #[error("{path}: dataset {key:?} holds {value} at row {row}, column {col}")]
    NonFinite {
        path: PathBuf,
        key: String,
        row: usize,
        col: usize,
        value: f64,
    },
    #[error("{path}: missing array {key:?} (an OGBench .npz dataset has observations, actions, terminals)")]
    NpzMissing { path: PathBuf, key: String },
    #[error("{path}: {why}")]
    Npz { path: PathBuf, why: String },
    #[error("{path}: the file holds no transitions")]
    Empty { path: PathBuf },
    #[error("{path}: does not match environment {env}: {what}")]
    EnvMismatch {
        path: PathBuf,
        env: String,
        what: String,
    },
}

crate::error_kind!(DataError);

impl DataError {
    pub fn kind(&self) -> crate::ErrorKind {
        match self {
            DataError::Write { .. } => crate::ErrorKind::Io,
            _ => crate::ErrorKind::BadInput,
        }
    }

    pub(crate) fn hdf5(
        path: &std::path::Path,
        context: impl Into<String>,
        err: hdf5::Error,
    ) -> DataError {
        DataError::Hdf5 {
            path: path.to_path_buf(),
            context: context.into(),
            message: err.to_string(),
        }
    }
}
