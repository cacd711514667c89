//! Datasets: the D4RL HDF5 format on disk, and the in-memory transition dataset that training
//! samples from.

pub mod d4rl;
pub mod dataset;
mod error;
mod matrix;
pub mod summary;

pub use d4rl::{D4rlFile, ExtraArray, ExtraValues};
pub use dataset::Dataset;
pub use error::DataError;
pub use matrix::Matrix;
pub use summary::{EnvCheck, Summary};
