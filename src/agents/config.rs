//! Training configuration: every knob with its meaning and the reference default, presets per
//! environment family, TOML files and `--set key=value` overrides. The resolved configuration
//! is written into the run folder, so a run can be resumed (or reproduced) from it alone.

use serde::{Deserialize, Serialize};

use super::rules::{self, Rule, MAX_BATCH, MAX_EPISODES, MAX_UPDATES};
use crate::nn::EncoderKind;

// Each agent's section lives beside the agent, with its defaults and its rules.
pub use super::flat::config::GcIqlConfig;
pub use super::hilp::config::HilpConfig;
pub use super::hiql::config::HiqlConfig;
pub use super::mopo::config::MopoConfig;
pub use super::tempdata::config::{PolicyLearner, RolloutSpace, SmoothingForm, TempdataConfig};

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
    /// D4RL-format dataset file (a path: written into config.toml as text, so it must be UTF-8).
    pub dataset: std::path::PathBuf,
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

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            agent: AgentKind::Tempdata,
            env: "pointmaze-umaze".into(),
            dataset: std::path::PathBuf::new(),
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

/// The settings every agent reads beside its own section: the seed, the budget of its last
/// phase, the batch, the optimiser, the network widths and the pixel encoder. Agents are built
/// from these and their sections alone (`[gciql]`, `[tempdata]`, ...), never from a whole
/// [`TrainConfig`].
#[derive(Debug, Clone, PartialEq)]
pub struct RunSettings {
    pub seed: u64,
    /// Updates of the policy phase (for the flat agents: all updates).
    pub steps: u64,
    pub batch_size: usize,
    pub lr: f64,
    pub tau: f64,
    pub value_hidden: Vec<usize>,
    pub actor_hidden: Vec<usize>,
    pub encoder: Option<EncoderKind>,
    pub p_aug: f64,
}

impl TrainConfig {
    /// The top-level keys the agents read.
    pub fn run_settings(&self) -> RunSettings {
        RunSettings {
            seed: self.seed,
            steps: self.steps,
            batch_size: self.batch_size,
            lr: self.lr,
            tau: self.tau,
            value_hidden: self.value_hidden.clone(),
            actor_hidden: self.actor_hidden.clone(),
            encoder: self.encoder,
            p_aug: self.p_aug,
        }
    }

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
        rules::first_broken(self.rules())?;
        self.gciql.validate()?;
        self.hiql.validate()?;
        self.hilp.validate()?;
        self.mopo.validate()?;
        self.tempdata.validate()?;
        self.check_encoder()
    }

    /// The run-wide keys' ranges, in the order the error reports them.
    fn rules(&self) -> Vec<Rule> {
        vec![
            rules::between("batch_size", self.batch_size, 1, MAX_BATCH),
            rules::between("steps", self.steps, 1, MAX_UPDATES),
            rules::positive_unit("lr", self.lr),
            rules::unit("tau", self.tau),
            rules::widths("value_hidden", &self.value_hidden),
            rules::widths("actor_hidden", &self.actor_hidden),
            rules::between("eval_episodes", self.eval_episodes, 1, MAX_EPISODES),
            rules::rule(
                "checkpoint_interval",
                self.checkpoint_interval > 0,
                "at least 1",
                self.checkpoint_interval,
            ),
            rules::rule(
                "log_interval",
                self.log_interval > 0,
                "at least 1",
                self.log_interval,
            ),
            rules::unit("p_aug", self.p_aug),
        ]
    }

    /// What an encoder rules out: state-column goals, and the agents and variants built for
    /// state observations only.
    fn check_encoder(&self) -> Result<(), String> {
        let Some(kind) = self.encoder else {
            return Ok(());
        };
        let t = &self.tempdata;
        if self.gciql.goal_dims > 0 {
            return Err(
                "gciql.goal_dims selects state columns; pixel goals are images (set it to 0)"
                    .into(),
            );
        }
        if let AgentKind::Hiql | AgentKind::Hilp | AgentKind::Mopo = self.agent {
            // The reference's pixel HIQL has an encoder per role and trains ψ through the
            // policy; pixel HILP needs TempDATA's image batches; MOPO's model predicts states.
            // None is built here.
            return Err(format!(
                "encoder = \"{}\": {} supports state observations only (encoder = \"none\")",
                crate::choice::Choice::name(kind),
                self.agent.name()
            ));
        }
        if t.rollout_space != RolloutSpace::Temporal {
            return Err(format!(
                "tempdata.rollout_space = \"{}\" is built for state observations only (encoder = \"none\")",
                if t.rollout_space == RolloutSpace::Naive { "naive" } else { "state" }
            ));
        }
        if t.policy == PolicyLearner::Gciql {
            return Err(
                "tempdata.policy = \"gciql\" is built for state observations only (encoder = \"none\")"
                    .into(),
            );
        }
        Ok(())
    }
}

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
            ("hilp.skill_discount=0", "hilp.skill_discount"),
            ("hilp.goals.p_randomgoal=0.9", "hilp.goals"),
            ("mopo.rollout_starts=0", "mopo.rollout_starts"),
            ("mopo.buffer_capacity=0", "mopo.buffer_capacity"),
            ("tempdata.model_steps=1000000000", "tempdata.model_steps"),
        ];
        for (set, key) in cases {
            let mut c = base.clone();
            c.apply_overrides(&[set.to_string()]).unwrap();
            let e = c.validate().expect_err(set);
            assert!(e.starts_with(key), "{set}: {e}");
        }
    }

    use super::*;

    /// Every rule of every section names a key the TOML file has, once: a renamed field cannot
    /// leave its rule checking nothing under an old name.
    #[test]
    fn every_rule_names_one_key_of_the_file() {
        let c = TrainConfig::default();
        let leaves: Vec<String> = toml_leaves(&toml::Value::try_from(&c).unwrap())
            .into_iter()
            .map(|(k, _)| k)
            .collect();
        let all: Vec<Rule> = [
            c.rules(),
            c.gciql.rules(),
            c.hiql.rules(),
            c.hilp.rules(),
            c.mopo.rules(),
            c.tempdata.rules(),
        ]
        .concat();
        assert!(all.len() > 50, "{} rules", all.len());
        let mut seen = std::collections::BTreeSet::new();
        for r in &all {
            assert!(leaves.iter().any(|k| k == r.key), "{}: not a key", r.key);
            assert!(seen.insert(r.key), "{}: two rules", r.key);
            assert!(r.holds, "{}: the default breaks its own rule", r.key);
        }
    }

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
