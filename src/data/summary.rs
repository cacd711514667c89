//! What `tempdata dataset info` reports about a file on its own: sizes, trajectory lengths,
//! value ranges and provenance (`fit::check_env` adds the checks against an environment).

use serde::Serialize;

use super::d4rl::D4rlFile;
use super::dataset::Dataset;

/// A dataset's vital statistics.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Summary {
    pub rows: usize,
    pub transitions: usize,
    pub trajectories: usize,
    pub trajectory_length_min: usize,
    pub trajectory_length_mean: f64,
    pub trajectory_length_max: usize,
    pub obs_dim: usize,
    pub act_dim: usize,
    pub action_min: f32,
    pub action_max: f32,
    pub reward_sum: f64,
    pub reward_nonzero: usize,
    pub terminals: usize,
    pub timeouts: Option<usize>,
    pub has_goals: bool,
    pub has_sim_state: bool,
    /// `[height, width, 3]` of the rendered `pixels`, when the file has them.
    pub pixels: Option<[usize; 3]>,
    pub extra_keys: Vec<String>,
    pub skipped_keys: Vec<String>,
    /// Where tempdata collected the rows: environment, simulator model, its file and digest
    /// (`None` for files tempdata did not collect, such as D4RL's own).
    pub collected_in: Option<CollectedIn>,
    /// Where tempdata rendered the `pixels` images.
    pub rendered_in: Option<RenderedIn>,
}

/// The scene a file's images were rendered in.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct RenderedIn {
    pub env: String,
    pub sim_model: String,
    pub sim_model_sha256: String,
}

/// A tempdata-collected file's provenance keys.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct CollectedIn {
    pub env: String,
    pub sim_model: String,
    pub sim_model_file: String,
    pub sim_model_sha256: String,
}

impl Summary {
    pub fn new(file: &D4rlFile, data: &Dataset) -> Summary {
        let lens: Vec<usize> = data.trajectories().iter().map(|r| r.len()).collect();
        let (amin, amax) = file
            .actions
            .data
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &a| {
                (lo.min(a), hi.max(a))
            });
        Summary {
            rows: file.len(),
            transitions: data.len(),
            trajectories: lens.len(),
            trajectory_length_min: lens.iter().copied().min().unwrap_or(0),
            trajectory_length_mean: if lens.is_empty() {
                0.0
            } else {
                lens.iter().sum::<usize>() as f64 / lens.len() as f64
            },
            trajectory_length_max: lens.iter().copied().max().unwrap_or(0),
            obs_dim: file.observations.cols,
            act_dim: file.actions.cols,
            action_min: amin,
            action_max: amax,
            reward_sum: file.rewards.iter().map(|&r| r as f64).sum(),
            reward_nonzero: file.rewards.iter().filter(|&&r| r != 0.0).count(),
            terminals: file.terminals.iter().filter(|&&t| t).count(),
            timeouts: file
                .timeouts
                .as_ref()
                .map(|t| t.iter().filter(|&&x| x).count()),
            has_goals: file.goals.is_some(),
            has_sim_state: file.qpos.is_some() && file.qvel.is_some(),
            pixels: file.pixels.as_ref().map(|p| [p.height, p.width, 3]),
            extra_keys: file.extra.iter().map(|x| x.key.clone()).collect(),
            skipped_keys: file.skipped_keys.clone(),
            collected_in: (|| {
                use crate::data::provenance as p;
                Some(CollectedIn {
                    env: file.text(p::ENV)?.into(),
                    sim_model: file.text(p::MODEL)?.into(),
                    sim_model_file: file.text(p::MODEL_FILE)?.into(),
                    sim_model_sha256: file.text(p::MODEL_SHA256)?.into(),
                })
            })(),
            rendered_in: (|| {
                use crate::data::provenance as p;
                Some(RenderedIn {
                    env: file.text(p::PIXELS_ENV)?.into(),
                    sim_model: file.text(p::PIXELS_MODEL)?.into(),
                    sim_model_sha256: file.text(p::PIXELS_MODEL_SHA256)?.into(),
                })
            })(),
        }
    }
}
