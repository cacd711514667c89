//! Training configuration: every knob with its meaning and the reference default, presets per
//! environment family, TOML files and `--set key=value` overrides. The resolved configuration
//! is written into the run folder, so a run can be resumed (or reproduced) from it alone.

use serde::{Deserialize, Serialize};

use crate::data::GoalMix;
use crate::nn::EncoderKind;

/// Which agent to train.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AgentKind {
    /// TempDATA: temporal-distance autoencoder, latent dynamics, skill policy on augmented data.
    Tempdata,
    /// Goal-conditioned IQL (HIQL's flat V-only variant) with an AWR actor.
    Gciql,
    /// Goal-conditioned behaviour cloning.
    Gcbc,
    /// HIQL: one goal-conditioned value, a goal representation, and a high-level policy that
    /// proposes subgoal representations to a low-level policy.
    Hiql,
    /// HILP: the temporal-distance representation and the skill policy trained together, with
    /// no decoder, dynamics or rollouts.
    Hilp,
    /// MOPO-style model-based GC-IQL: a Gaussian dynamics ensemble in state space, rollouts
    /// penalised by the ensemble's uncertainty, GC-IQL on data and rollouts.
    Mopo,
}

impl AgentKind {
    pub fn name(self) -> &'static str {
        crate::choice::Choice::name(self)
    }

    /// The agent sections of a configuration (`[gciql]`, `[hiql]`, ...) that this agent's
    /// training reads; the top-level keys are read by every agent. A section outside this list
    /// cannot change the agent's run (HILP builds its losses' settings from `[hilp]` alone;
    /// TempDATA's goal-conditioned learner and MOPO's policy are GC-IQL with `[gciql]`).
    pub fn sections(self) -> &'static [&'static str] {
        match self {
            AgentKind::Tempdata => &["tempdata", "gciql"],
            AgentKind::Gciql | AgentKind::Gcbc => &["gciql"],
            AgentKind::Hiql => &["hiql"],
            AgentKind::Hilp => &["hilp"],
            AgentKind::Mopo => &["mopo", "gciql"],
        }
    }
}

/// Every agent section of [`TrainConfig`].
pub const AGENT_SECTIONS: &[&str] = &["gciql", "hiql", "hilp", "mopo", "tempdata"];

crate::choice::impl_choice!(AgentKind {
    Tempdata => "tempdata", "TempDATA: temporal-distance autoencoder, latent dynamics, skill policy on augmented data";
    Gciql => "gciql", "goal-conditioned IQL (HIQL's flat V-only variant) with an AWR actor";
    Gcbc => "gcbc", "goal-conditioned behaviour cloning";
    Hiql => "hiql", "HIQL: goal-conditioned value, subgoal representations, high- and low-level AWR policies";
    Hilp => "hilp", "HILP: temporal-distance representation and skill policy trained together, no model";
    Mopo => "mopo", "MOPO-style: state-space dynamics ensemble, uncertainty-penalised rollouts, GC-IQL on both";
});

/// Everything a training run needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    pub agent: AgentKind,
    /// Environment for evaluation (and for checking the dataset).
    pub env: String,
    /// D4RL-format dataset file.
    pub dataset: String,
    /// Run seed: network init, batches, skills, rollouts and evaluation all derive from it.
    pub seed: u64,
    /// Updates of the policy phase (for the flat agents: all updates).
    pub steps: u64,
    pub batch_size: usize,
    /// Adam learning rate (reference 3e-4).
    pub lr: f64,
    /// Polyak rate of target networks (reference 0.005).
    pub tau: f64,
    /// Hidden widths of value, critic, phi and decoder networks (reference 512×3).
    pub value_hidden: Vec<usize>,
    /// Hidden widths of the actor and the dynamics model (reference 512×3; HIQL's actor 256×2).
    pub actor_hidden: Vec<usize>,
    /// Updates between evaluations (0: only at the end).
    pub eval_interval: u64,
    /// Episodes per evaluation (reference 50).
    pub eval_episodes: usize,
    /// Updates between checkpoints.
    pub checkpoint_interval: u64,
    /// Updates between metric rows.
    pub log_interval: u64,
    /// Pixel benchmarks: the encoder in front of every network (`conv`, the reference
    /// VisualEncoder; `impala_small`, HILP's). `none`: state observations.
    #[serde(with = "encoder_name")]
    pub encoder: Option<EncoderKind>,
    /// Pixel benchmarks: probability per batch of the random-crop augmentation (HILP 0.5).
    pub p_aug: f64,
    pub gciql: GcIqlConfig,
    pub hiql: HiqlConfig,
    pub hilp: HilpConfig,
    pub mopo: MopoConfig,
    pub tempdata: TempdataConfig,
}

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

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            agent: AgentKind::Tempdata,
            env: "pointmaze-umaze".into(),
            dataset: String::new(),
            seed: 0,
            steps: 1_000_000,
            batch_size: 512,
            lr: 3e-4,
            tau: 0.005,
            value_hidden: vec![512, 512, 512],
            actor_hidden: vec![512, 512, 512],
            eval_interval: 100_000,
            eval_episodes: 50,
            checkpoint_interval: 50_000,
            log_interval: 1_000,
            encoder: None,
            p_aug: 0.0,
            gciql: GcIqlConfig::default(),
            hiql: HiqlConfig::default(),
            hilp: HilpConfig::default(),
            mopo: MopoConfig::default(),
            tempdata: TempdataConfig::default(),
        }
    }
}

/// `encoder` as a TOML string, `none` for state observations (TOML has no null, and `--set`
/// can only set keys that the written configuration has).
mod encoder_name {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    use crate::nn::EncoderKind;

    pub fn serialize<S: Serializer>(v: &Option<EncoderKind>, s: S) -> Result<S::Ok, S::Error> {
        match v {
            Some(k) => k.serialize(s),
            None => s.serialize_str("none"),
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<EncoderKind>, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Named {
            Kind(EncoderKind),
            Other(String),
        }
        match Named::deserialize(d)? {
            Named::Kind(k) => Ok(Some(k)),
            Named::Other(s) if s == "none" => Ok(None),
            Named::Other(s) => Err(serde::de::Error::custom(format!(
                "unknown encoder {s:?}: expected none, conv or impala_small"
            ))),
        }
    }
}

/// A named starting point for a configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preset {
    /// The reference hyper-parameters of the paper / HIQL for the environment family.
    Paper,
    /// Small networks and few updates: minutes on a 2-core CPU.
    Quick,
    /// Mid-size networks and enough updates for AntMaze: one run in about an hour on one core
    /// of a 2-core CPU (two runs side by side in about the same time).
    Cpu,
}

impl Preset {
    pub fn name(self) -> &'static str {
        crate::choice::Choice::name(self)
    }

    /// The preset of a name (`paper`, `quick`, `cpu`), as sweep files spell it.
    pub fn parse(name: &str) -> Option<Preset> {
        <Preset as crate::choice::Choice>::from_name(name)
    }
}

crate::choice::impl_choice!(Preset {
    Paper => "paper", "the reference hyper-parameters of the paper / HIQL for the environment family";
    Quick => "quick", "small networks and few updates: minutes on a 2-core CPU";
    Cpu => "cpu", "mid-size networks and enough updates for AntMaze: about an hour on one core";
});

impl TrainConfig {
    /// The run's training phases in order, with the gradient updates of each: TempDATA's `repr`
    /// (φ), `model` and `policy`; MOPO's `model` and `policy`; one `policy` phase for the others.
    /// Sweeps, reports and benches count a run's updates with it, and the names are the ones
    /// the agents log (`metrics.csv`'s phase column).
    pub fn phases(&self) -> Vec<(&'static str, u64)> {
        match self.agent {
            AgentKind::Tempdata => vec![
                ("repr", self.tempdata.repr_steps),
                ("model", self.tempdata.model_steps),
                ("policy", self.steps),
            ],
            AgentKind::Mopo => vec![("model", self.mopo.model_steps), ("policy", self.steps)],
            _ => vec![("policy", self.steps)],
        }
    }

    /// Gradient updates of the run in all, every phase's counted.
    pub fn total_updates(&self) -> u64 {
        self.phases().iter().map(|(_, n)| n).sum()
    }

    /// Applies `key=value` overrides; keys are TOML paths (`tempdata.rollout_length=5`,
    /// `value_hidden=[128,128]`), values TOML literals (bare words are taken as strings).
    pub fn apply_overrides(&mut self, overrides: &[String]) -> Result<(), String> {
        *self = with_overrides(&*self, overrides)?;
        Ok(())
    }

    /// Puts a TOML table of settings in place (a `--config` file), section by section.
    pub fn apply_table(&mut self, table: &toml::Table) -> Result<(), String> {
        *self = with_table(&*self, table)?;
        Ok(())
    }

    /// A floor under the memory this agent's networks take to train on `obs`-column
    /// observations and `act`-column actions: each network's weights with their gradient and two
    /// Adam moments (4 copies), and for one batch at every hidden layer what the backward pass
    /// keeps and makes: the layer's output, its pre-activation and their gradient (3 floats a
    /// unit a row). Everything else (target passes, stacked rows, buffers) comes on top, so a
    /// configuration above the machine's memory certainly cannot run.
    pub fn memory_floor_bytes(&self, obs: usize, act: usize) -> u64 {
        let net = |input: usize, widths: &[usize], output: usize| -> (u64, u64) {
            let mut sizes = vec![input];
            sizes.extend_from_slice(widths);
            sizes.push(output);
            let params: u64 = sizes.windows(2).map(|w| (w[0] * w[1] + w[1]) as u64).sum();
            let units: u64 = widths.iter().map(|&w| w as u64).sum();
            (params, units)
        };
        let (v, a) = (&self.value_hidden, &self.actor_hidden);
        let value = net(2 * obs, v, 1);
        let actor = net(2 * obs, a, act);
        // (networks of the value widths, networks of the actor widths) each agent builds.
        let (values, actors) = match self.agent {
            AgentKind::Gcbc => (0, 1),
            AgentKind::Gciql | AgentKind::Mopo => (2, 1),
            AgentKind::Hiql => (3, 2),
            AgentKind::Hilp => (5, 1),
            AgentKind::Tempdata => (6, 2),
        };
        let batch = self.batch_size as u64;
        let bytes =
            |(params, units): (u64, u64), count: u64| count * (16 * params + 12 * batch * units);
        bytes(value, values) + bytes(actor, actors)
    }

    /// Checks values that would make training meaningless or crash.
    pub fn validate(&self) -> Result<(), String> {
        let t = &self.tempdata;
        let g = &self.gciql;
        let h = &self.hiql;
        let p = &self.hilp;
        let m = &self.mopo;
        let unit = |x: f64| (0.0..=1.0).contains(&x);
        let open_unit = |x: f64| x > 0.0 && x < 1.0;
        let discount = |x: f64| x > 0.0 && x <= 1.0;
        let non_negative = |x: f64| x >= 0.0 && x.is_finite();
        let widths = |w: &[usize]| {
            !w.is_empty()
                && w.len() <= MAX_LAYERS
                && w.iter().all(|&n| (1..=MAX_WIDTH).contains(&n))
        };
        let widths_rule = format!("1 to {MAX_LAYERS} layers of 1 to {MAX_WIDTH} units");
        // (holds, key, the rule, the value): every key with its range, checked before anything
        // is allocated.
        let checks: Vec<(bool, &str, String, String)> = vec![
            (
                (1..=MAX_BATCH).contains(&self.batch_size),
                "batch_size",
                format!("1 to {MAX_BATCH}"),
                self.batch_size.to_string(),
            ),
            (
                (1..=MAX_UPDATES).contains(&self.steps),
                "steps",
                format!("1 to {MAX_UPDATES}"),
                self.steps.to_string(),
            ),
            (
                self.lr > 0.0 && self.lr <= 1.0,
                "lr",
                "in (0, 1]".into(),
                self.lr.to_string(),
            ),
            (
                unit(self.tau),
                "tau",
                "in [0, 1]".into(),
                self.tau.to_string(),
            ),
            (
                widths(&self.value_hidden),
                "value_hidden",
                widths_rule.clone(),
                format!("{:?}", self.value_hidden),
            ),
            (
                widths(&self.actor_hidden),
                "actor_hidden",
                widths_rule.clone(),
                format!("{:?}", self.actor_hidden),
            ),
            (
                (1..=MAX_EPISODES).contains(&self.eval_episodes),
                "eval_episodes",
                format!("1 to {MAX_EPISODES}"),
                self.eval_episodes.to_string(),
            ),
            (
                self.checkpoint_interval > 0,
                "checkpoint_interval",
                "at least 1".into(),
                self.checkpoint_interval.to_string(),
            ),
            (
                self.log_interval > 0,
                "log_interval",
                "at least 1".into(),
                self.log_interval.to_string(),
            ),
            (
                unit(self.p_aug),
                "p_aug",
                "in [0, 1]".into(),
                self.p_aug.to_string(),
            ),
            (
                discount(g.discount),
                "gciql.discount",
                "in (0, 1]".into(),
                g.discount.to_string(),
            ),
            (
                open_unit(g.expectile),
                "gciql.expectile",
                "in (0, 1)".into(),
                g.expectile.to_string(),
            ),
            (
                non_negative(g.temperature),
                "gciql.temperature",
                "finite and at least 0".into(),
                g.temperature.to_string(),
            ),
            (
                unit(g.actor_p_randomgoal),
                "gciql.actor_p_randomgoal",
                "in [0, 1]".into(),
                g.actor_p_randomgoal.to_string(),
            ),
            (
                g.goal_dims <= 64,
                "gciql.goal_dims",
                "0 (the whole goal) or a column count up to 64".into(),
                g.goal_dims.to_string(),
            ),
            (
                discount(h.discount),
                "hiql.discount",
                "in (0, 1]".into(),
                h.discount.to_string(),
            ),
            (
                open_unit(h.expectile),
                "hiql.expectile",
                "in (0, 1)".into(),
                h.expectile.to_string(),
            ),
            (
                non_negative(h.low_temperature),
                "hiql.low_temperature",
                "finite and at least 0".into(),
                h.low_temperature.to_string(),
            ),
            (
                non_negative(h.high_temperature),
                "hiql.high_temperature",
                "finite and at least 0".into(),
                h.high_temperature.to_string(),
            ),
            (
                unit(h.high_p_randomgoal),
                "hiql.high_p_randomgoal",
                "in [0, 1]".into(),
                h.high_p_randomgoal.to_string(),
            ),
            (
                (1..=MAX_WAY_STEPS).contains(&h.way_steps),
                "hiql.way_steps",
                format!("1 to {MAX_WAY_STEPS}"),
                h.way_steps.to_string(),
            ),
            (
                (1..=MAX_SKILL_DIM).contains(&h.rep_dim),
                "hiql.rep_dim",
                format!("1 to {MAX_SKILL_DIM}"),
                h.rep_dim.to_string(),
            ),
            (
                h.goal_dims <= 64,
                "hiql.goal_dims",
                "0 (the whole goal) or a column count up to 64".into(),
                h.goal_dims.to_string(),
            ),
            (
                (1..=MAX_SKILL_DIM).contains(&p.skill_dim),
                "hilp.skill_dim",
                format!("1 to {MAX_SKILL_DIM}"),
                p.skill_dim.to_string(),
            ),
            (
                discount(p.discount) && discount(p.skill_discount),
                "hilp.discount/skill_discount",
                "in (0, 1]".into(),
                format!("{}/{}", p.discount, p.skill_discount),
            ),
            (
                open_unit(p.expectile) && open_unit(p.skill_expectile),
                "hilp.expectile/skill_expectile",
                "in (0, 1)".into(),
                format!("{}/{}", p.expectile, p.skill_expectile),
            ),
            (
                non_negative(p.skill_temperature),
                "hilp.skill_temperature",
                "finite and at least 0".into(),
                p.skill_temperature.to_string(),
            ),
            (
                m.model_steps <= MAX_UPDATES,
                "mopo.model_steps",
                format!("0 to {MAX_UPDATES}"),
                m.model_steps.to_string(),
            ),
            (
                (1..=MAX_ENSEMBLE).contains(&m.ensemble) && (1..=m.ensemble).contains(&m.elites),
                "mopo.ensemble/elites",
                format!("1 to {MAX_ENSEMBLE} members, 1 to that many elites"),
                format!("{}/{}", m.ensemble, m.elites),
            ),
            (
                widths(&m.model_hidden),
                "mopo.model_hidden",
                widths_rule,
                format!("{:?}", m.model_hidden),
            ),
            (
                m.model_lr > 0.0 && m.model_lr <= 1.0,
                "mopo.model_lr",
                "in (0, 1]".into(),
                m.model_lr.to_string(),
            ),
            (
                (1..=MAX_BATCH).contains(&m.model_batch_size),
                "mopo.model_batch_size",
                format!("1 to {MAX_BATCH}"),
                m.model_batch_size.to_string(),
            ),
            (
                (1..=MAX_BATCH).contains(&m.holdout),
                "mopo.holdout",
                format!("1 to {MAX_BATCH}"),
                m.holdout.to_string(),
            ),
            (
                non_negative(m.penalty),
                "mopo.penalty",
                "finite and at least 0".into(),
                m.penalty.to_string(),
            ),
            (
                (1..=MAX_ROLLOUT_LENGTH).contains(&m.rollout_length),
                "mopo.rollout_length",
                format!("1 to {MAX_ROLLOUT_LENGTH}"),
                m.rollout_length.to_string(),
            ),
            (
                (1..=MAX_UPDATES).contains(&m.rollout_every),
                "mopo.rollout_every",
                format!("1 to {MAX_UPDATES}"),
                m.rollout_every.to_string(),
            ),
            (
                (1..=MAX_ROLLOUT_ROWS).contains(&m.rollout_starts)
                    && (1..=MAX_ROLLOUT_ROWS).contains(&m.buffer_capacity),
                "mopo.rollout_starts/buffer_capacity",
                format!("1 to {MAX_ROLLOUT_ROWS}"),
                format!("{}/{}", m.rollout_starts, m.buffer_capacity),
            ),
            (
                unit(m.real_ratio),
                "mopo.real_ratio",
                "in [0, 1]".into(),
                m.real_ratio.to_string(),
            ),
            (
                t.repr_steps <= MAX_UPDATES && t.model_steps <= MAX_UPDATES,
                "tempdata.repr_steps/model_steps",
                format!("0 to {MAX_UPDATES}"),
                format!("{}/{}", t.repr_steps, t.model_steps),
            ),
            (
                (1..=MAX_SKILL_DIM).contains(&t.skill_dim),
                "tempdata.skill_dim",
                format!("1 to {MAX_SKILL_DIM}"),
                t.skill_dim.to_string(),
            ),
            (
                discount(t.discount),
                "tempdata.discount",
                "in (0, 1]".into(),
                t.discount.to_string(),
            ),
            (
                open_unit(t.expectile),
                "tempdata.expectile",
                "in (0, 1)".into(),
                t.expectile.to_string(),
            ),
            (
                non_negative(t.smoothing_coef),
                "tempdata.smoothing_coef",
                "finite and at least 0".into(),
                t.smoothing_coef.to_string(),
            ),
            (
                non_negative(t.smoothing_threshold),
                "tempdata.smoothing_threshold",
                "finite and at least 0".into(),
                t.smoothing_threshold.to_string(),
            ),
            (
                non_negative(t.recon_coef),
                "tempdata.recon_coef",
                "finite and at least 0".into(),
                t.recon_coef.to_string(),
            ),
            (
                open_unit(t.skill_expectile),
                "tempdata.skill_expectile",
                "in (0, 1)".into(),
                t.skill_expectile.to_string(),
            ),
            (
                non_negative(t.skill_temperature),
                "tempdata.skill_temperature",
                "finite and at least 0".into(),
                t.skill_temperature.to_string(),
            ),
            (
                discount(t.skill_discount),
                "tempdata.skill_discount",
                "in (0, 1]".into(),
                t.skill_discount.to_string(),
            ),
            (
                (1..=MAX_ROLLOUT_LENGTH).contains(&t.rollout_length),
                "tempdata.rollout_length",
                format!("1 to {MAX_ROLLOUT_LENGTH}"),
                t.rollout_length.to_string(),
            ),
            (
                unit(t.rollout_percent) && t.rollout_percent < 1.0,
                "tempdata.rollout_percent",
                "in [0, 1)".into(),
                t.rollout_percent.to_string(),
            ),
            (
                unit(t.rollout_start),
                "tempdata.rollout_start",
                "in [0, 1]".into(),
                t.rollout_start.to_string(),
            ),
            (
                t.rollout_every > 0.0 && t.rollout_every <= 1.0,
                "tempdata.rollout_every",
                "in (0, 1]".into(),
                t.rollout_every.to_string(),
            ),
            (
                non_negative(t.rollout_fraction) && t.rollout_fraction <= 10.0,
                "tempdata.rollout_fraction",
                "in [0, 10]".into(),
                t.rollout_fraction.to_string(),
            ),
            (
                non_negative(t.rollout_temperature),
                "tempdata.rollout_temperature",
                "finite and at least 0".into(),
                t.rollout_temperature.to_string(),
            ),
        ];
        if let Some((_, key, rule, value)) = checks.iter().find(|c| !c.0) {
            return Err(format!("{key} = {value}: must be {rule}"));
        }
        if g.goal_dims > 0 && self.encoder.is_some() {
            return Err(
                "gciql.goal_dims selects state columns; pixel goals are images (set it to 0)"
                    .into(),
            );
        }
        if let (AgentKind::Hiql | AgentKind::Hilp | AgentKind::Mopo, Some(kind)) =
            (self.agent, self.encoder)
        {
            // The reference's pixel HIQL has an encoder per role and trains ψ through the
            // policy; pixel HILP needs TempDATA's image batches; MOPO's model predicts states.
            // None is built here.
            return Err(format!(
                "encoder = \"{}\": {} supports state observations only (encoder = \"none\")",
                crate::choice::Choice::name(kind),
                self.agent.name()
            ));
        }
        if t.rollout_space != RolloutSpace::Temporal && self.encoder.is_some() {
            return Err(format!(
                "tempdata.rollout_space = \"{}\" is built for state observations only (encoder = \"none\")",
                if t.rollout_space == RolloutSpace::Naive { "naive" } else { "state" }
            ));
        }
        if t.policy == PolicyLearner::Gciql && self.encoder.is_some() {
            return Err(
                "tempdata.policy = \"gciql\" is built for state observations only (encoder = \"none\")"
                    .into(),
            );
        }
        if t.reference_goal_mix && t.goals != TempdataConfig::default().goals {
            return Err("tempdata.reference_goal_mix replaces tempdata.goals with the notebook's mix: set one of them, not both".into());
        }
        t.goals
            .validate()
            .map_err(|e| format!("tempdata.goals: {e}"))?;
        h.goals.validate().map_err(|e| format!("hiql.goals: {e}"))?;
        p.goals.validate().map_err(|e| format!("hilp.goals: {e}"))?;
        g.goals.validate().map_err(|e| format!("gciql.goals: {e}"))
    }
}

/// Upper bounds of the sizes a configuration may ask for: far above any published setting, low
/// enough that a typo fails here instead of in an allocation of terabytes.
const MAX_BATCH: usize = 65_536;
const MAX_WIDTH: usize = 8_192;
const MAX_LAYERS: usize = 16;
const MAX_UPDATES: u64 = 100_000_000;
const MAX_EPISODES: usize = 100_000;
const MAX_SKILL_DIM: usize = 4_096;
const MAX_ROLLOUT_LENGTH: usize = 100;
const MAX_WAY_STEPS: usize = 100_000;
const MAX_ENSEMBLE: usize = 64;
const MAX_ROLLOUT_ROWS: usize = 50_000_000;

/// Every leaf of a TOML value as (`a.b` path, value as TOML text), in table order.
pub fn toml_leaves(v: &toml::Value) -> Vec<(String, String)> {
    fn walk(prefix: &str, v: &toml::Value, out: &mut Vec<(String, String)>) {
        match v {
            toml::Value::Table(t) => t.iter().for_each(|(k, v)| {
                walk(
                    &if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    },
                    v,
                    out,
                )
            }),
            other => out.push((prefix.to_string(), other.to_string())),
        }
    }
    let mut out = Vec::new();
    walk("", v, &mut out);
    out
}

/// A copy of any serialisable configuration with `key=value` overrides applied (TOML paths and
/// literals, as `--set` takes them); unknown keys are refused by name.
pub fn with_overrides<T: Serialize + serde::de::DeserializeOwned>(
    cfg: &T,
    overrides: &[String],
) -> Result<T, String> {
    let mut table = toml::Table::new();
    for o in overrides {
        let (key, raw) = o
            .split_once('=')
            .ok_or_else(|| format!("override {o:?} is not key=value"))?;
        // The value is parsed as a TOML line: after a line break, `steps=50\nlr=5` would set
        // `lr` nowhere and be taken as `steps=50` without a word.
        if let Some(c) = o.chars().find(|c| c.is_control()) {
            return Err(format!(
                "override {:?} holds the control character {c:?}: give each key=value its own --set",
                key.trim()
            ));
        }
        let value: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
            Ok(mut t) => t.remove("v").expect("invariant: parsed key v"),
            Err(_) => toml::Value::String(raw.to_string()),
        };
        // `a.b.c=v` is the table { a = { b = { c = v } } }; a later override of a key wins.
        let parts: Vec<&str> = key.trim().split('.').collect();
        let mut slot = &mut table;
        for part in &parts[..parts.len() - 1] {
            let entry = slot
                .entry(part.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            slot = entry
                .as_table_mut()
                .ok_or_else(|| format!("override {key}: {part} is not a section"))?;
        }
        slot.insert(parts[parts.len() - 1].to_string(), value);
    }
    with_table(cfg, &table)
}

/// A copy of any serialisable configuration with the values of `table` (a `--config` file: any
/// subset of its keys, by section) put in place; unknown keys are refused by their full name.
pub fn with_table<T: Serialize + serde::de::DeserializeOwned>(
    cfg: &T,
    table: &toml::Table,
) -> Result<T, String> {
    fn merge(doc: &mut toml::Table, given: &toml::Table, prefix: &str) -> Result<(), String> {
        for (k, v) in given {
            let key = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            let Some(slot) = doc.get_mut(k) else {
                return Err(format!("unknown configuration key {key:?}"));
            };
            match (slot, v) {
                (toml::Value::Table(section), toml::Value::Table(sub)) => {
                    merge(section, sub, &key)?
                }
                (toml::Value::Table(_), _) => {
                    return Err(format!("{key} is a section: set its keys ({key}.NAME=...)"))
                }
                (_, toml::Value::Table(_)) => {
                    return Err(format!("override {key}: {k} is not a section"))
                }
                (slot, v) => *slot = v.clone(),
            }
        }
        Ok(())
    }
    let mut doc = toml::Table::try_from(cfg).map_err(|e| e.to_string())?;
    merge(&mut doc, table, "")?;
    toml::Value::Table(doc)
        .try_into()
        .map_err(|e: toml::de::Error| format!("invalid override: {e}"))
}

#[cfg(test)]
mod tests {
    /// Every counter of updates reads one list: TempDATA's three phases, MOPO's two, one for the
    /// rest, in training order.
    #[test]
    fn phases_list_every_update_in_training_order() {
        let mut t = TrainConfig::preset(Preset::Quick, AgentKind::Tempdata, "pointmaze-umaze");
        (t.tempdata.repr_steps, t.tempdata.model_steps, t.steps) = (30, 2, 112);
        assert_eq!(t.phases(), [("repr", 30), ("model", 2), ("policy", 112)]);
        assert_eq!(t.total_updates(), 144);
        let mut m = TrainConfig::preset(Preset::Quick, AgentKind::Mopo, "pointmaze-umaze");
        (m.mopo.model_steps, m.steps) = (5, 10);
        assert_eq!(m.phases(), [("model", 5), ("policy", 10)]);
        let mut g = TrainConfig::preset(Preset::Quick, AgentKind::Hiql, "pointmaze-umaze");
        g.steps = 7;
        assert_eq!(g.phases(), [("policy", 7)]);
        assert_eq!(g.total_updates(), 7);
    }

    /// `--config` tables and `--set` paths meet in one merge: sections merge key by key,
    /// unknown keys are named in full, a section is never overwritten by a value or the reverse,
    /// and a later `--set` of a key wins.
    #[test]
    fn tables_and_overrides_merge_by_section_and_name_what_they_refuse() {
        let base = TrainConfig::preset(Preset::Quick, AgentKind::Gciql, "pointmaze-umaze");
        let table: toml::Table = toml::from_str("steps = 9\n[gciql]\ngoal_dims = 2\n").unwrap();
        let c = with_table(&base, &table).unwrap();
        assert_eq!((c.steps, c.gciql.goal_dims), (9, 2));
        assert_eq!(
            c.gciql.expectile, base.gciql.expectile,
            "the rest of the section stays"
        );
        let bad: toml::Table = toml::from_str("[gciql]\ngoal_dimz = 2\n").unwrap();
        let e = with_table(&base, &bad).unwrap_err();
        assert!(e.contains("\"gciql.goal_dimz\""), "{e}");
        let e = with_table(&base, &toml::from_str("gciql = 3").unwrap()).unwrap_err();
        assert!(e.contains("gciql is a section"), "{e}");
        let e = with_overrides(&base, &["steps.x=1".into()]).unwrap_err();
        assert!(e.contains("steps is not a section"), "{e}");
        let c = with_overrides(
            &base,
            &[
                "gciql.goal_dims=2".into(),
                "steps=5".into(),
                "steps=7".into(),
            ],
        )
        .unwrap();
        assert_eq!((c.steps, c.gciql.goal_dims), (7, 2));
    }

    #[test]
    fn every_out_of_range_value_is_refused_by_key() {
        let base = TrainConfig::preset(Preset::Quick, AgentKind::Tempdata, "pointmaze-umaze");
        base.validate().unwrap();
        let cases = [
            ("value_hidden=[0]", "value_hidden"),
            ("actor_hidden=[0, 0]", "actor_hidden"),
            ("value_hidden=[100000, 100000]", "value_hidden"),
            ("batch_size=100000000", "batch_size"),
            ("tempdata.skill_dim=1000000", "tempdata.skill_dim"),
            ("tempdata.rollout_length=100000", "tempdata.rollout_length"),
            ("tempdata.discount=1.5", "tempdata.discount"),
            ("gciql.discount=0", "gciql.discount"),
            ("tempdata.smoothing_coef=-1", "tempdata.smoothing_coef"),
            ("tempdata.rollout_percent=1.5", "tempdata.rollout_percent"),
            ("tempdata.rollout_every=0", "tempdata.rollout_every"),
            ("checkpoint_interval=0", "checkpoint_interval"),
            ("log_interval=0", "log_interval"),
            ("gciql.actor_p_randomgoal=2", "gciql.actor_p_randomgoal"),
            (
                "tempdata.skill_temperature=-3",
                "tempdata.skill_temperature",
            ),
            ("lr=0", "lr"),
            ("tempdata.goals.p_randomgoal=0.9", "tempdata.goals"),
            ("hiql.way_steps=0", "hiql.way_steps"),
            ("hiql.rep_dim=0", "hiql.rep_dim"),
            ("hiql.expectile=1", "hiql.expectile"),
            ("hiql.high_p_randomgoal=2", "hiql.high_p_randomgoal"),
            ("hiql.low_temperature=-1", "hiql.low_temperature"),
            ("hiql.goals.p_currgoal=0.9", "hiql.goals"),
        ];
        for (set, key) in cases {
            let mut c = base.clone();
            c.apply_overrides(&[set.to_string()]).unwrap();
            let e = c.validate().expect_err(set);
            assert!(e.starts_with(key), "{set}: {e}");
        }
    }

    use super::*;

    #[test]
    fn overrides_reach_nested_keys_and_reject_unknown_ones() {
        let mut c = TrainConfig::preset(Preset::Quick, AgentKind::Tempdata, "pointmaze-umaze");
        c.apply_overrides(&[
            "tempdata.rollout_length=5".into(),
            "value_hidden=[64, 64]".into(),
            "env=antmaze-umaze".into(),
        ])
        .unwrap();
        assert_eq!(c.tempdata.rollout_length, 5);
        assert_eq!(c.value_hidden, vec![64, 64]);
        assert_eq!(c.env, "antmaze-umaze");
        assert!(c
            .apply_overrides(&["tempdata.rollout_lenght=5".into()])
            .unwrap_err()
            .contains("rollout_lenght"));
        assert!(c.apply_overrides(&["steps=many".into()]).is_err());
    }

    #[test]
    fn toml_round_trip() {
        let c = TrainConfig::preset(Preset::Paper, AgentKind::Gciql, "antmaze-large");
        let text = toml::to_string(&c).unwrap();
        let back: TrainConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, c);
        assert!(toml::from_str::<TrainConfig>("bogus = 1").is_err());
    }
}
