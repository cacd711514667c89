//! Dataset generators that reproduce the D4RL and OGBench collection procedures, so no download
//! is needed.

pub mod antmaze;
pub mod arm;
pub mod kitchen;
pub mod kitchen_scripts;
pub mod maze2d;
pub mod ogbench;
pub mod planner;

pub use antmaze::{collect_antmaze, AntMazeConfig, AntMazeKind, AntMazeStats};
pub use kitchen::{collect_kitchen, KitchenCollectConfig, KitchenCollectStats};
pub use maze2d::{collect_maze2d, Maze2dConfig, Maze2dStats};
pub use ogbench::{collect_ogbench, OgbenchDataConfig, OgbenchDataKind, OgbenchDataStats};
