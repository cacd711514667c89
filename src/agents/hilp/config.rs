//! `[hilp]`: HILP's settings.

use serde::{Deserialize, Serialize};

use crate::agents::rules::{self, Rule, MAX_SKILL_DIM};
use crate::agents::tempdata::config::TempdataConfig;
use crate::data::GoalMix;

/// HILP knobs (seohongpark/HILP `hilp_gcrl/main.py` defaults). The representation and the skill
/// policy train in one update on one batch, for `steps` updates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HilpConfig {
    /// Latent (skill) dimension (32).
    pub skill_dim: usize,
    /// Discount γ of the temporal-distance value (0.99).
    pub discount: f64,
    /// Expectile of the phi value loss (0.95; pixel Kitchen 0.7).
    pub expectile: f64,
    /// Expectile of the skill value (0.9; pixel Kitchen 0.7).
    pub skill_expectile: f64,
    /// AWR inverse temperature of the skill actor (10).
    pub skill_temperature: f64,
    /// Discount of the skill critic (0.99).
    pub skill_discount: f64,
    /// Goal relabelling mix of the phi value (0 / 0.625 / 0.375).
    pub goals: GoalMix,
}

impl Default for HilpConfig {
    fn default() -> Self {
        HilpConfig {
            skill_dim: 32,
            discount: 0.99,
            expectile: 0.95,
            skill_expectile: 0.9,
            skill_temperature: 10.0,
            skill_discount: 0.99,
            goals: GoalMix::TEMPDATA,
        }
    }
}

impl HilpConfig {
    /// Each key's range, in the order the error reports them.
    pub fn rules(&self) -> Vec<Rule> {
        vec![
            rules::between("hilp.skill_dim", self.skill_dim, 1, MAX_SKILL_DIM),
            rules::positive_unit("hilp.discount", self.discount),
            rules::positive_unit("hilp.skill_discount", self.skill_discount),
            rules::open_unit("hilp.expectile", self.expectile),
            rules::open_unit("hilp.skill_expectile", self.skill_expectile),
            rules::non_negative("hilp.skill_temperature", self.skill_temperature),
        ]
    }

    /// The ranges, then the goal mix.
    pub fn validate(&self) -> Result<(), String> {
        rules::first_broken(self.rules())?;
        self.goals
            .validate()
            .map_err(|e| format!("hilp.goals: {e}"))
    }

    /// The same values in the shape TempDATA's shared losses read: no transition-level term
    /// (HILP has none), no rollouts, fresh skills every update.
    pub fn as_tempdata(&self) -> TempdataConfig {
        TempdataConfig {
            repr_steps: 0,
            model_steps: 0,
            skill_dim: self.skill_dim,
            discount: self.discount,
            expectile: self.expectile,
            smoothing_coef: 0.0,
            skill_expectile: self.skill_expectile,
            skill_temperature: self.skill_temperature,
            skill_discount: self.skill_discount,
            rollout_fraction: 0.0,
            goals: self.goals,
            ..TempdataConfig::default()
        }
    }
}
