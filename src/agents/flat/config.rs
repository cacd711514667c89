//! `[gciql]`: the GC-IQL and GCBC settings (also the goal-conditioned learner of MOPO and of
//! TempDATA's `policy = "gciql"`).

use serde::{Deserialize, Serialize};

use crate::agents::rules::{self, Rule};
use crate::data::GoalMix;

/// GC-IQL / GCBC knobs (HIQL `iql` / `gcbc`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GcIqlConfig {
    /// Discount γ of the goal-reaching value.
    pub discount: f64,
    /// Expectile of the value loss (HIQL: 0.9 antmaze-large, 0.7 kitchen).
    pub expectile: f64,
    /// AWR inverse temperature β (HIQL: 3 antmaze-large, 1 kitchen; GCBC ignores it).
    pub temperature: f64,
    /// Value-goal relabelling mix (HIQL: 0.2 / 0.5 / 0.3).
    pub goals: GoalMix,
    /// Probability that the actor's goal is a random state instead of a future one (HIQL 0.3).
    pub actor_p_randomgoal: f64,
    /// Goal columns the networks see: 0 for the whole goal observation (HIQL: the goal x-y in
    /// front of a reference observation), 2 for its x-y alone (OGBench's point mazes observe
    /// x-y only; a goal velocity means nothing).
    pub goal_dims: usize,
}

impl Default for GcIqlConfig {
    fn default() -> Self {
        GcIqlConfig {
            discount: 0.99,
            expectile: 0.9,
            temperature: 3.0,
            goals: GoalMix::HIQL,
            actor_p_randomgoal: 0.3,
            goal_dims: 0,
        }
    }
}

impl GcIqlConfig {
    /// Each key's range, in the order the error reports them.
    pub fn rules(&self) -> Vec<Rule> {
        vec![
            rules::positive_unit("gciql.discount", self.discount),
            rules::open_unit("gciql.expectile", self.expectile),
            rules::non_negative("gciql.temperature", self.temperature),
            rules::unit("gciql.actor_p_randomgoal", self.actor_p_randomgoal),
            rules::goal_dims("gciql.goal_dims", self.goal_dims),
        ]
    }

    /// The ranges, then the goal mix.
    pub fn validate(&self) -> Result<(), String> {
        rules::first_broken(self.rules())?;
        self.goals
            .validate()
            .map_err(|e| format!("gciql.goals: {e}"))
    }
}
