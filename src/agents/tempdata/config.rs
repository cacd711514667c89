//! `[tempdata]`: TempDATA's phases, losses, rollouts and the switches that reproduce the
//! released code.

use serde::{Deserialize, Serialize};

use crate::agents::rules::{self, Rule, MAX_ROLLOUT_LENGTH, MAX_SKILL_DIM, MAX_UPDATES};
use crate::data::GoalMix;

/// Where TempDATA's model rollouts live (the paper's ablation of the rollout space).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RolloutSpace {
    /// The temporal-distance latent: dynamics on phi(s), decoded back to states (TempDATA).
    Temporal,
    /// A naive latent: an encoder of phi's shape trained with the decoder on reconstruction
    /// alone, dynamics on its codes.
    Naive,
    /// Raw states: a Gaussian dynamics model (s, a) → s′ − s, no decoder.
    State,
}

/// TempDATA's policy learner on the augmented data (the paper's two policy variants, §4.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PolicyLearner {
    /// Skill RL: IQL + AWR on the intrinsic reward (phi(s′) − phi(s))·z (TempDATA's default).
    Skill,
    /// Goal-conditioned IQL (GC-IQL's networks and `[gciql]` values) on the goal-based reward
    /// ‖phi(s) − phi(g)‖ − ‖phi(s′) − phi(g)‖, the step's progress toward g in temporal distance.
    Gciql,
}

/// How the transition-level (smoothing) term measures consecutive latents.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SmoothingForm {
    /// mean over the batch of relu(‖phi(s′) − phi(s)‖ − d0)²: the paper's L₂ term, the squared
    /// hinge (the expectile loss at τ = 1) on each transition.
    Squared,
    /// mean over the batch of relu(‖phi(s′) − phi(s)‖ − d0): a plain hinge on each transition
    /// (tempdata's default before the squared form; kept so its records mean what they say).
    PerSample,
    /// relu(‖Phi(s′) − Phi(s)‖_F − d0), a plain hinge on one norm over the whole batch matrix:
    /// what the released code does.
    BatchFrobenius,
}

/// TempDATA knobs. Defaults follow the paper; each `reference_*` switch (and
/// `smoothing_form = "batch_frobenius"`) reproduces one place where the released code differs
/// (docs/configuration.md lists them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TempdataConfig {
    /// Phase 1 updates: temporal-distance representation phi.
    pub repr_steps: u64,
    /// Phase 2 updates: decoder h and latent dynamics zeta (phi frozen).
    pub model_steps: u64,
    /// Latent (skill) dimension (reference 32).
    pub skill_dim: usize,
    /// Discount γ of the temporal-distance value (0.99).
    pub discount: f64,
    /// Expectile τ of the phi value loss (0.95).
    pub expectile: f64,
    /// Weight η1 of the transition-level term (reference smoothing_coef 0.01).
    pub smoothing_coef: f64,
    /// Threshold d0 of the transition-level term (1).
    pub smoothing_threshold: f64,
    /// The transition-level term's form: `squared` (the paper), `per_sample` (plain hinge),
    /// `batch_frobenius` (the released code).
    pub smoothing_form: SmoothingForm,
    /// Weight η2 of the decoder reconstruction loss (1).
    pub recon_coef: f64,
    /// Reference quirk: train the decoder on s/255 even for state observations (and never scale
    /// rollouts back).
    pub reference_decoder_div255: bool,
    /// Expectile of the skill value (0.9).
    pub skill_expectile: f64,
    /// AWR inverse temperature of the skill actor (create_learner and HILP 10; the TempDATA
    /// notebook sets 1, which makes the weights ≈ 1 at these advantage scales: plain BC).
    pub skill_temperature: f64,
    /// Discount of the skill critic (0.99).
    pub skill_discount: f64,
    /// Reference quirk: one fixed batch of skills for every update (frozen by jit).
    pub reference_frozen_skills: bool,
    /// Reference quirk: one Adam over all networks; untouched networks keep drifting on their
    /// old first moments.
    pub reference_single_optimizer: bool,
    /// Model rollout length k (paper/notebook 3; create_learner 5).
    pub rollout_length: usize,
    /// Fraction of each policy batch drawn from the rollout buffer once it has data (0.2).
    pub rollout_percent: f64,
    /// Progress of the policy phase at which the first rollouts are added (0.3).
    pub rollout_start: f64,
    /// Progress between two rollout additions (0.1).
    pub rollout_every: f64,
    /// Transitions added per addition, as a fraction of the offline dataset (0.5).
    pub rollout_fraction: f64,
    /// Actor temperature when generating rollouts (1: sample π; 0: its mean).
    pub rollout_temperature: f64,
    /// Where the model and its rollouts live: `temporal` (TempDATA), `naive` or `state`
    /// (the paper's ablation; state observations only).
    pub rollout_space: RolloutSpace,
    /// The policy learner: `skill` (TempDATA) or `gciql` (goal-conditioned IQL on the
    /// temporal-distance reward; state observations only).
    pub policy: PolicyLearner,
    /// Goal relabelling mix of the phi value: the paper's appendix ("Procedures: Goal
    /// labeling"), 20% the state itself, 50% a future state, 30% a random state.
    pub goals: GoalMix,
    /// Reference quirk: relabel phi's goals with the released notebook's mix 0 / 0.625 / 0.375
    /// (HILP's) in place of `goals`.
    pub reference_goal_mix: bool,
}

impl TempdataConfig {
    /// Each key's range, in the order the error reports them.
    pub fn rules(&self) -> Vec<Rule> {
        vec![
            rules::between("tempdata.repr_steps", self.repr_steps, 0, MAX_UPDATES),
            rules::between("tempdata.model_steps", self.model_steps, 0, MAX_UPDATES),
            rules::between("tempdata.skill_dim", self.skill_dim, 1, MAX_SKILL_DIM),
            rules::positive_unit("tempdata.discount", self.discount),
            rules::open_unit("tempdata.expectile", self.expectile),
            rules::non_negative("tempdata.smoothing_coef", self.smoothing_coef),
            rules::non_negative("tempdata.smoothing_threshold", self.smoothing_threshold),
            rules::non_negative("tempdata.recon_coef", self.recon_coef),
            rules::open_unit("tempdata.skill_expectile", self.skill_expectile),
            rules::non_negative("tempdata.skill_temperature", self.skill_temperature),
            rules::positive_unit("tempdata.skill_discount", self.skill_discount),
            rules::between(
                "tempdata.rollout_length",
                self.rollout_length,
                1,
                MAX_ROLLOUT_LENGTH,
            ),
            rules::rule(
                "tempdata.rollout_percent",
                (0.0..1.0).contains(&self.rollout_percent),
                "in [0, 1)",
                self.rollout_percent,
            ),
            rules::unit("tempdata.rollout_start", self.rollout_start),
            rules::positive_unit("tempdata.rollout_every", self.rollout_every),
            rules::rule(
                "tempdata.rollout_fraction",
                (0.0..=10.0).contains(&self.rollout_fraction),
                "in [0, 10]",
                self.rollout_fraction,
            ),
            rules::non_negative("tempdata.rollout_temperature", self.rollout_temperature),
        ]
    }

    /// The ranges, then the goal mix and the switch that replaces it.
    pub fn validate(&self) -> Result<(), String> {
        rules::first_broken(self.rules())?;
        if self.reference_goal_mix && self.goals != GoalMix::PAPER {
            return Err("tempdata.reference_goal_mix replaces tempdata.goals with the notebook's mix: set one of them, not both".into());
        }
        self.goals
            .validate()
            .map_err(|e| format!("tempdata.goals: {e}"))
    }

    /// The relabelling mix phi trains on: `goals`, or the notebook's with `reference_goal_mix`.
    pub fn goal_mix(&self) -> GoalMix {
        if self.reference_goal_mix {
            GoalMix::TEMPDATA
        } else {
            self.goals
        }
    }
}

impl Default for TempdataConfig {
    fn default() -> Self {
        TempdataConfig {
            repr_steps: 1_000_000,
            model_steps: 200_000,
            skill_dim: 32,
            discount: 0.99,
            expectile: 0.95,
            smoothing_coef: 0.01,
            smoothing_threshold: 1.0,
            smoothing_form: SmoothingForm::Squared,
            recon_coef: 1.0,
            reference_decoder_div255: false,
            skill_expectile: 0.9,
            skill_temperature: 10.0,
            skill_discount: 0.99,
            reference_frozen_skills: false,
            reference_single_optimizer: false,
            rollout_length: 3,
            rollout_percent: 0.2,
            rollout_start: 0.3,
            rollout_every: 0.1,
            rollout_fraction: 0.5,
            rollout_temperature: 1.0,
            rollout_space: RolloutSpace::Temporal,
            policy: PolicyLearner::Skill,
            goals: GoalMix::PAPER,
            reference_goal_mix: false,
        }
    }
}
