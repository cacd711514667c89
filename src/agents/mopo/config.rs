//! `[mopo]`: MOPO's model, rollout and penalty settings (its policy learner reads `[gciql]`).

use serde::{Deserialize, Serialize};

use crate::agents::rules::{
    self, Rule, MAX_BATCH, MAX_ENSEMBLE, MAX_ROLLOUT_LENGTH, MAX_ROLLOUT_ROWS, MAX_UPDATES,
};

/// MOPO knobs (Yu et al., 2020, and its code's defaults, which are MBPO's for the model). The
/// policy learner is GC-IQL with the `[gciql]` values; `steps` counts its updates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MopoConfig {
    /// Updates of the dynamics ensemble before the policy phase (part of the update budget).
    pub model_steps: u64,
    /// Members of the dynamics ensemble (MOPO 7).
    pub ensemble: usize,
    /// Members that generate rollouts: the best by held-out error (MOPO 5).
    pub elites: usize,
    /// Hidden widths of each member (MBPO 200×4, swish).
    pub model_hidden: Vec<usize>,
    /// Adam learning rate of the ensemble (MBPO 1e-3).
    pub model_lr: f64,
    /// Batch of each member per model update (MBPO 256).
    pub model_batch_size: usize,
    /// Dataset rows held out of model training to rank the members (MBPO: 20%, at most 5,000).
    pub holdout: usize,
    /// λ of the penalised reward r − λ·max_i ‖σ_i(s, a)‖ (MOPO 1 on most D4RL tasks).
    pub penalty: f64,
    /// Steps per model rollout (MOPO h = 5 on most D4RL tasks).
    pub rollout_length: usize,
    /// Policy updates between rollout additions (MOPO `rollout_freq` 1000).
    pub rollout_every: u64,
    /// Start states per addition (MOPO `rollout_batch_size` 50,000).
    pub rollout_starts: usize,
    /// Rollout transitions kept, oldest dropped first (MOPO keeps 5 additions:
    /// 5 × 50,000 × h).
    pub buffer_capacity: usize,
    /// Fraction of each policy batch drawn from the dataset; the rest from rollouts (MOPO 0.05).
    pub real_ratio: f64,
}

impl Default for MopoConfig {
    fn default() -> Self {
        MopoConfig {
            model_steps: 50_000,
            ensemble: 7,
            elites: 5,
            model_hidden: vec![200, 200, 200, 200],
            model_lr: 1e-3,
            model_batch_size: 256,
            holdout: 5_000,
            penalty: 1.0,
            rollout_length: 5,
            rollout_every: 1_000,
            rollout_starts: 50_000,
            buffer_capacity: 1_250_000,
            real_ratio: 0.05,
        }
    }
}

impl MopoConfig {
    /// Each key's range, in the order the error reports them.
    pub fn rules(&self) -> Vec<Rule> {
        vec![
            rules::between("mopo.model_steps", self.model_steps, 0, MAX_UPDATES),
            rules::between("mopo.ensemble", self.ensemble, 1, MAX_ENSEMBLE),
            rules::between("mopo.elites", self.elites, 1, self.ensemble),
            rules::widths("mopo.model_hidden", &self.model_hidden),
            rules::positive_unit("mopo.model_lr", self.model_lr),
            rules::between("mopo.model_batch_size", self.model_batch_size, 1, MAX_BATCH),
            rules::between("mopo.holdout", self.holdout, 1, MAX_BATCH),
            rules::non_negative("mopo.penalty", self.penalty),
            rules::between(
                "mopo.rollout_length",
                self.rollout_length,
                1,
                MAX_ROLLOUT_LENGTH,
            ),
            rules::between("mopo.rollout_every", self.rollout_every, 1, MAX_UPDATES),
            rules::between(
                "mopo.rollout_starts",
                self.rollout_starts,
                1,
                MAX_ROLLOUT_ROWS,
            ),
            rules::between(
                "mopo.buffer_capacity",
                self.buffer_capacity,
                1,
                MAX_ROLLOUT_ROWS,
            ),
            rules::unit("mopo.real_ratio", self.real_ratio),
        ]
    }

    pub fn validate(&self) -> Result<(), String> {
        rules::first_broken(self.rules())
    }
}
