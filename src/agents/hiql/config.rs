//! `[hiql]`: HIQL's settings.

use serde::{Deserialize, Serialize};

use crate::agents::rules::{self, Rule, MAX_SKILL_DIM, MAX_WAY_STEPS};
use crate::data::GoalMix;

/// HIQL knobs (HIQL `main.py` flags with `use_waypoints 1`, `use_rep 1`, `rep_type concat`).
/// Separate from `gciql`: the two agents' expectiles and temperatures differ on the same task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HiqlConfig {
    /// Discount γ of the goal-reaching value (HIQL 0.99).
    pub discount: f64,
    /// Expectile of the value loss (HIQL `pretrain_expectile` 0.7).
    pub expectile: f64,
    /// AWR inverse temperature of the low-level policy (HIQL `temperature` 1).
    pub low_temperature: f64,
    /// AWR inverse temperature of the high-level policy (HIQL `high_temperature` 1).
    pub high_temperature: f64,
    /// Value-goal relabelling mix (HIQL: 0.2 / 0.5 / 0.3, geometric).
    pub goals: GoalMix,
    /// Probability that the high-level goal is a random state (HIQL `high_p_randomgoal` 0.3).
    pub high_p_randomgoal: f64,
    /// Steps ahead of the subgoal (HIQL `way_steps`: 25; 50 on antmaze-ultra).
    pub way_steps: usize,
    /// Dimension of the goal representation ψ (HIQL `rep_dim` 10).
    pub rep_dim: usize,
    /// Let the low-level policy's loss train ψ (HIQL `policy_train_rep`: 0 on state tasks).
    pub policy_train_rep: bool,
    /// Goal columns ψ and the high-level policy see (0: the whole goal), as `gciql.goal_dims`.
    pub goal_dims: usize,
}

impl Default for HiqlConfig {
    fn default() -> Self {
        HiqlConfig {
            discount: 0.99,
            expectile: 0.7,
            low_temperature: 1.0,
            high_temperature: 1.0,
            goals: GoalMix::HIQL,
            high_p_randomgoal: 0.3,
            way_steps: 25,
            rep_dim: 10,
            policy_train_rep: false,
            goal_dims: 0,
        }
    }
}

impl HiqlConfig {
    /// Each key's range, in the order the error reports them.
    pub fn rules(&self) -> Vec<Rule> {
        vec![
            rules::positive_unit("hiql.discount", self.discount),
            rules::open_unit("hiql.expectile", self.expectile),
            rules::non_negative("hiql.low_temperature", self.low_temperature),
            rules::non_negative("hiql.high_temperature", self.high_temperature),
            rules::unit("hiql.high_p_randomgoal", self.high_p_randomgoal),
            rules::between("hiql.way_steps", self.way_steps, 1, MAX_WAY_STEPS),
            rules::between("hiql.rep_dim", self.rep_dim, 1, MAX_SKILL_DIM),
            rules::goal_dims("hiql.goal_dims", self.goal_dims),
        ]
    }

    /// The ranges, then the goal mix.
    pub fn validate(&self) -> Result<(), String> {
        rules::first_broken(self.rules())?;
        self.goals
            .validate()
            .map_err(|e| format!("hiql.goals: {e}"))
    }
}
