//! Dataset generators that reproduce the D4RL collection procedures, so no download is needed.

pub mod maze2d;
pub mod planner;

pub use maze2d::{collect_maze2d, Maze2dConfig, Maze2dStats};
