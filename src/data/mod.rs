//! Datasets: the D4RL HDF5 format on disk, and the in-memory transition dataset that training
//! samples from.

pub mod d4rl;
pub mod dataset;
mod error;
pub mod frames;
pub mod hdf5_fd;
mod matrix;
pub mod npz;
pub mod sampler;
pub mod summary;

pub use d4rl::{
    provenance, D4rlFile, ExtraArray, ExtraValues, ModelRecord, Pixels, ReadParts, PIXELS_KEY,
};
pub use dataset::Dataset;
pub use error::DataError;
pub use frames::{crop_shifts, Frames, Shift, CROP_PAD};
pub use matrix::Matrix;
pub use sampler::{
    rollout_goal, sample_goal_batch, waypoint_indices, GoalBatch, GoalMix, Transitions,
};
pub use summary::Summary;
