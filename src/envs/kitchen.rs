//! `kitchen-{partial,mixed}`: D4RL's Franka Kitchen (v0) on our own primitive-only model.
//!
//! Model: `assets/kitchen.xml` (nq 30, nv 29, 9 position actuators, timestep 0.002, 40 substeps
//! per env step). Action in [-1, 1]^9 is a joint-velocity command (2·a rad/s) turned into a
//! position target from the last *observed* (noisy) robot qpos, as D4RL's `Robot_VelAct`.
//! Observation 60 = noisy robot qpos (9) ++ noisy object qpos (21) ++ the task's goal vector (30).
//! Facts: D4RL `d4rl/kitchen/` (`kitchen_multitask_v0.py`, the adept_envs Franka and kitchen XML).

use std::sync::Arc;

use rand::Rng as _;

use super::original::{self, ModelInfo, ModelSource};
use super::{EnvError, EnvSpec};
use crate::rng;
use crate::sim::{Camera, Data, Model, ObjectKind, SimError, SimState};

/// Our kitchen MJCF.
pub const KITCHEN_XML: &str = include_str!("../../assets/kitchen.xml");
/// Physics steps per env step (0.08 s).
pub const FRAME_SKIP: usize = 40;
/// D4RL's `max_episode_steps`.
pub const EPISODE_STEPS: usize = 280;
/// An element is complete when ‖observed element qpos − goal‖ < this.
pub const BONUS_THRESH: f64 = 0.3;
/// Robot degrees of freedom (7 arm hinges, 2 finger slides).
pub const ROBOT_DOF: usize = 9;
pub const NQ: usize = 30;
pub const NV: usize = 29;

/// D4RL's hard-coded reset pose (`init_qpos`); there is no reset noise.
pub const INIT_QPOS: [f64; NQ] = [
    1.48388023e-01,
    -1.76848573,
    1.84390296,
    -2.47685760,
    2.60252026e-01,
    7.12533105e-01,
    1.59515394,
    4.79267505e-02,
    3.71350919e-02,
    -2.66279850e-04,
    -5.18043486e-05,
    3.12877220e-05,
    -4.51199853e-05,
    -3.90842156e-06,
    -4.22629655e-05,
    6.28065475e-05,
    4.04984708e-05,
    4.62730939e-04,
    -2.26906415e-04,
    -4.65501369e-04,
    -6.44129196e-03,
    -1.77048263e-03,
    1.08009684e-03,
    -2.69397440e-01,
    3.50383255e-01,
    1.61944683,
    1.00618764,
    4.06395120e-03,
    -6.62095997e-03,
    -2.68278933e-04,
];

/// The kettle's free joint in our model.
const KETTLE_JOINT: &str = "kettle_root";

/// The joints in D4RL's qpos order (the kettle's free joint fills 23-29).
pub const QPOS_JOINTS: [(&str, usize); 24] = [
    ("panda0_joint1", 0),
    ("panda0_joint2", 1),
    ("panda0_joint3", 2),
    ("panda0_joint4", 3),
    ("panda0_joint5", 4),
    ("panda0_joint6", 5),
    ("panda0_joint7", 6),
    ("panda0_finger_joint1", 7),
    ("panda0_finger_joint2", 8),
    ("knob_Joint_1", 9),
    ("burner_Joint_1", 10),
    ("knob_Joint_2", 11),
    ("burner_Joint_2", 12),
    ("knob_Joint_3", 13),
    ("burner_Joint_3", 14),
    ("knob_Joint_4", 15),
    ("burner_Joint_4", 16),
    ("lightswitch_joint", 17),
    ("light_joint", 18),
    ("slidedoor_joint", 19),
    ("leftdoorhinge", 20),
    ("rightdoorhinge", 21),
    ("microjoint", 22),
    ("kettle_root", 23),
];

/// One of D4RL's seven task elements.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Element {
    BottomBurner,
    TopBurner,
    LightSwitch,
    SlideCabinet,
    HingeCabinet,
    Microwave,
    Kettle,
}

impl Element {
    pub const ALL: [Element; 7] = [
        Element::BottomBurner,
        Element::TopBurner,
        Element::LightSwitch,
        Element::SlideCabinet,
        Element::HingeCabinet,
        Element::Microwave,
        Element::Kettle,
    ];

    /// D4RL's name (`OBS_ELEMENT_INDICES` keys).
    pub fn name(self) -> &'static str {
        match self {
            Element::BottomBurner => "bottom burner",
            Element::TopBurner => "top burner",
            Element::LightSwitch => "light switch",
            Element::SlideCabinet => "slide cabinet",
            Element::HingeCabinet => "hinge cabinet",
            Element::Microwave => "microwave",
            Element::Kettle => "kettle",
        }
    }

    /// An element by its D4RL name, with `-` or `_` accepted for the space (`bottom-burner`).
    pub fn parse(name: &str) -> Option<Element> {
        let n = name.trim().to_ascii_lowercase().replace(['-', '_'], " ");
        Element::ALL.into_iter().find(|e| e.name() == n)
    }

    /// A goal observation that asks for this element alone: the robot at `reference[..9]` (or
    /// the reset pose), this element at its goal, and every other object where the reset leaves it.
    pub fn alone_goal(self, reference: Option<&[f32]>) -> Vec<f32> {
        let mut g: Vec<f32> = INIT_QPOS.iter().map(|&v| v as f32).collect();
        if let Some(r) = reference.filter(|r| r.len() >= ROBOT_DOF) {
            g[..ROBOT_DOF].copy_from_slice(&r[..ROBOT_DOF]);
        }
        for (&i, &v) in self.indices().iter().zip(self.goal()) {
            g[i] = v as f32;
        }
        g
    }

    /// Indices into the 30-dim [robot 9 ++ object 21] qpos vector.
    pub fn indices(self) -> &'static [usize] {
        match self {
            Element::BottomBurner => &[11, 12],
            Element::TopBurner => &[15, 16],
            Element::LightSwitch => &[17, 18],
            Element::SlideCabinet => &[19],
            Element::HingeCabinet => &[20, 21],
            Element::Microwave => &[22],
            Element::Kettle => &[23, 24, 25, 26, 27, 28, 29],
        }
    }

    /// D4RL's `OBS_ELEMENT_GOALS`.
    pub fn goal(self) -> &'static [f64] {
        match self {
            Element::BottomBurner => &[-0.88, -0.01],
            Element::TopBurner => &[-0.92, -0.01],
            Element::LightSwitch => &[-0.69, -0.05],
            Element::SlideCabinet => &[0.37],
            Element::HingeCabinet => &[0.0, 1.45],
            Element::Microwave => &[-0.75],
            Element::Kettle => &[-0.23, 0.75, 1.62, 0.99, 0.0, 0.0, -0.06],
        }
    }

    /// L2 distance of the element's part of a 30-dim qpos vector from its goal.
    pub fn distance(self, qpos: &[f64]) -> f64 {
        self.indices()
            .iter()
            .zip(self.goal())
            .map(|(&i, g)| (qpos[i] - g).powi(2))
            .sum::<f64>()
            .sqrt()
    }

    pub fn is_complete(self, qpos: &[f64]) -> bool {
        self.distance(qpos) < BONUS_THRESH
    }
}

/// Compiles our kitchen model and checks the qpos layout D4RL files assume.
pub fn compile() -> Result<Arc<Model>, SimError> {
    let model = Model::from_xml_str("kitchen.xml", KITCHEN_XML)?;
    check_layout(&model)?;
    Ok(Arc::new(model))
}

/// The kitchen on `source`: ours, or the original scene (compiled once per process), each
/// checked for D4RL's qpos layout and physics step.
pub fn compile_on(source: ModelSource) -> Result<(Arc<Model>, ModelInfo), EnvError> {
    match source {
        ModelSource::Builtin => Ok((compile()?, ModelInfo::builtin("kitchen.xml", KITCHEN_XML))),
        ModelSource::D4rl => {
            let assets = original::assets()?;
            let key = format!("kitchen:{}", assets.package.display());
            original::cached(&key, || {
                let (model, info) = original::compile_kitchen(&assets, KITCHEN_XML)?;
                check_layout(&model)?;
                Ok((model, info))
            })
        }
    }
}

/// nq 30, nv 29, 9 actuators, a 2 ms step, and every joint at the qpos index D4RL's files use.
fn check_layout(model: &Model) -> Result<(), SimError> {
    let wrong = |message: String| SimError::Load {
        source_name: model.source_name().to_string(),
        message,
    };
    if model.nq() != NQ || model.nv() != NV || model.nu() != ROBOT_DOF {
        return Err(wrong(format!(
            "nq {} nv {} nu {}, expected {NQ} {NV} {ROBOT_DOF}",
            model.nq(),
            model.nv(),
            model.nu()
        )));
    }
    if (model.timestep() * FRAME_SKIP as f64 - CONTROL_DT).abs() > 1e-12 {
        return Err(wrong(format!(
            "timestep {} s, expected {} s ({FRAME_SKIP} substeps of an {CONTROL_DT} s env step)",
            model.timestep(),
            CONTROL_DT / FRAME_SKIP as f64
        )));
    }
    for (name, index) in QPOS_JOINTS {
        // The original's kettle joint is an unnamed <freejoint/>: with the 23 named joints at
        // qpos 0-22 it can only own the last seven entries.
        if name == KETTLE_JOINT && model.joint(name).is_err() {
            continue;
        }
        let joint = model.joint(name)?;
        if joint.qpos_adr != index {
            return Err(wrong(format!(
                "joint {name} is at qpos[{}], D4RL's files have it at qpos[{index}]",
                joint.qpos_adr
            )));
        }
    }
    Ok(())
}

/// World position of a named site.
pub fn site(data: &Data, name: &str) -> Result<[f64; 3], SimError> {
    Ok(data.site_xpos(data.model().id(ObjectKind::Site, name)?))
}

/// Position-actuator gains, in actuator order (arm joints 1-7, fingers).
pub const KP: [f64; ROBOT_DOF] = [
    870.0, 870.0, 870.0, 870.0, 120.0, 120.0, 120.0, 500.0, 500.0,
];
/// Arm joint ranges (the Panda's, as in chain0.xml).
pub const ARM_RANGE: [(f64, f64); 7] = [
    (-2.8973, 2.8973),
    (-1.7628, 1.7628),
    (-2.8973, 2.8973),
    (-3.0718, -0.4),
    (-2.8973, 2.8973),
    (-1.6573, 2.1127),
    (-2.8973, 2.8973),
];
/// Velocity command scale: joint velocity = 2·a (`act_mid + a·act_amp`).
pub const VELOCITY_SCALE: f64 = 2.0;
/// Seconds per env step (40 × 0.002).
pub const CONTROL_DT: f64 = 0.08;
/// Position targets are clipped to these (D4RL `pos_bound`; note q5's is [0, 3.8]).
pub const POS_BOUND: [(f64, f64); ROBOT_DOF] = [
    (-2.9, 2.9),
    (-1.8, 1.8),
    (-2.9, 2.9),
    (-3.1, 0.0),
    (-2.9, 2.9),
    (0.0, 3.8),
    (-2.9, 2.9),
    (0.0, 0.04),
    (0.0, 0.04),
];
/// Half-widths of the uniform observation noise on each qpos entry (robot ±0.01, objects from
/// `franka_config.xml` × 0.1).
pub const OBS_NOISE: [f64; NQ] = [
    0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01, // robot
    0.0005, 0.0005, // knob/burner 1
    0.00005, 0.00005, 0.00005, 0.00005, 0.00005, 0.00005, // knob/burner 2-4
    0.0005, 0.0005, 0.0005, // light switch, light, slide door
    0.01, 0.01, 0.01, // hinge doors, microwave
    0.0005, 0.0005, 0.0005, // kettle x y z
    0.01, 0.01, 0.01,   // kettle qw qx qy
    0.0005, // kettle qz
];

/// The two D4RL kitchen datasets' tasks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KitchenVariant {
    /// `kitchen-partial-v0`: microwave, kettle, light switch, slide cabinet.
    Partial,
    /// `kitchen-mixed-v0`: microwave, kettle, bottom burner, light switch.
    Mixed,
}

/// Side of the pixel Kitchen's square images.
pub const VISUAL_SIDE: usize = 64;
/// The pixel benchmark's observation camera (HILP/TempDATA `dataset_render.py`).
pub const PIXEL_CAMERA: Camera = Camera::Free {
    lookat: [-0.3, 0.5, 2.0],
    distance: 1.86,
    azimuth: 90.0,
    elevation: -60.0,
};

/// The robot half of the state the pixel benchmark's goal image is rendered from: HILP's fixed
/// example dataset state (HILP `src/d4rl_utils.py`). Its object half is replaced by the task goal.
pub const VISUAL_GOAL_ROBOT: [f64; ROBOT_DOF] = [
    -2.340_378,
    -1.305_392_4,
    1.102_118,
    -1.861_301_9,
    0.150_870_37,
    1.768_780_9,
    1.252_577_9,
    0.029_698_312,
    0.030_899_283,
];

impl KitchenVariant {
    pub const ALL: [KitchenVariant; 2] = [KitchenVariant::Partial, KitchenVariant::Mixed];

    pub fn name(self) -> &'static str {
        match self {
            KitchenVariant::Partial => "kitchen-partial",
            KitchenVariant::Mixed => "kitchen-mixed",
        }
    }

    /// The pixel benchmark's name (HILP's `visual-kitchen-*`).
    pub fn visual_name(self) -> &'static str {
        match self {
            KitchenVariant::Partial => "visual-kitchen-partial",
            KitchenVariant::Mixed => "visual-kitchen-mixed",
        }
    }

    /// The pixel benchmark: the same task, episode and dataset layout, observed as 64×64×3
    /// renders (HILP `dataset_render.py`).
    pub fn visual_spec(self) -> EnvSpec {
        EnvSpec {
            name: self.visual_name().into(),
            pixels: Some(VISUAL_SIDE),
            ..self.spec()
        }
    }

    /// `kitchen-partial`, `kitchen-mixed`, or their D4RL ids (`kitchen-mixed-v0`).
    pub fn parse(name: &str) -> Option<KitchenVariant> {
        let lower = name.trim().to_ascii_lowercase();
        let base = lower.strip_suffix("-v0").unwrap_or(&lower);
        KitchenVariant::ALL.into_iter().find(|v| v.name() == base)
    }

    /// The four task elements, in D4RL's `TASK_ELEMENTS` order.
    pub fn tasks(self) -> [Element; 4] {
        match self {
            KitchenVariant::Partial => [
                Element::Microwave,
                Element::Kettle,
                Element::LightSwitch,
                Element::SlideCabinet,
            ],
            KitchenVariant::Mixed => [
                Element::Microwave,
                Element::Kettle,
                Element::BottomBurner,
                Element::LightSwitch,
            ],
        }
    }

    /// What agents see of the environment (the Env-trait view, [`super::KitchenEnv`]).
    pub fn spec(self) -> EnvSpec {
        EnvSpec {
            name: self.name().into(),
            d4rl_id: format!("{}-v0", self.name()),
            obs_dim: NQ,
            dataset_obs_dim: 2 * NQ,
            filter_terminals: true,
            act_dim: ROBOT_DOF,
            action_low: vec![-1.0; ROBOT_DOF],
            action_high: vec![1.0; ROBOT_DOF],
            max_episode_steps: EPISODE_STEPS,
            success_radius: BONUS_THRESH,
            terminate_on_success: true,
            control_dt: CONTROL_DT,
            pixels: None,
        }
    }

    /// L2 distance of a 30-dim qpos from the task goal over the four task elements' coordinates.
    pub fn task_distance(self, qpos: &[f64]) -> f64 {
        self.tasks()
            .iter()
            .map(|e| e.distance(qpos).powi(2))
            .sum::<f64>()
            .sqrt()
    }

    /// The 30-dim goal vector: zero except at the task elements' indices.
    pub fn goal_vector(self) -> [f64; NQ] {
        let mut g = [0.0; NQ];
        for e in self.tasks() {
            for (&i, &v) in e.indices().iter().zip(e.goal()) {
                g[i] = v;
            }
        }
        g
    }
}

/// What one kitchen step returns.
#[derive(Debug, Clone, PartialEq)]
pub struct KitchenStep {
    /// The 60-dim observation.
    pub obs: Vec<f32>,
    /// +1 for every pending task element completed by this step (each pays once).
    pub reward: f32,
    /// Task elements completed so far this episode (0-4).
    pub completed: usize,
    /// All four elements are done (D4RL's TERMINATE_ON_TASK_COMPLETE).
    pub terminated: bool,
    /// The episode reached 280 steps.
    pub truncated: bool,
}

/// One kitchen episode in progress.
pub struct Kitchen {
    variant: KitchenVariant,
    data: Data,
    rng: rng::Rng,
    /// The last observed (noisy) qpos: the next position target starts from it.
    observed: [f64; NQ],
    pending: Vec<Element>,
    steps: usize,
    started: bool,
}

impl Kitchen {
    pub fn new(model: Arc<Model>, variant: KitchenVariant) -> Result<Kitchen, SimError> {
        Ok(Kitchen {
            variant,
            data: Data::new(model)?,
            rng: rng::stream(0, "kitchen-noise", 0),
            observed: INIT_QPOS,
            pending: vec![],
            steps: 0,
            started: false,
        })
    }

    pub fn variant(&self) -> KitchenVariant {
        self.variant
    }

    /// Starts an episode at D4RL's fixed reset pose; `seed` drives the observation noise.
    pub fn reset(&mut self, seed: u64) -> Vec<f32> {
        self.data.reset();
        self.data.qpos_mut().copy_from_slice(&INIT_QPOS);
        self.data.qvel_mut().fill(0.0);
        self.data
            .ctrl_mut()
            .copy_from_slice(&INIT_QPOS[..ROBOT_DOF]);
        self.data.forward();
        self.rng = rng::stream(seed, "kitchen-noise", 0);
        self.pending = self.variant.tasks().to_vec();
        self.steps = 0;
        self.started = true;
        self.observe();
        self.observation()
    }

    /// Applies a velocity command and simulates one env step (40 physics steps).
    pub fn step(&mut self, action: &[f32]) -> Result<KitchenStep, EnvError> {
        if !self.started {
            return Err(EnvError::NotReset {
                env: self.variant.name().into(),
            });
        }
        if action.len() != ROBOT_DOF {
            return Err(EnvError::ActionShape {
                env: self.variant.name().into(),
                expected: ROBOT_DOF,
                got: action.len(),
            });
        }
        if let Some((index, &value)) = action.iter().enumerate().find(|(_, a)| !a.is_finite()) {
            return Err(EnvError::NonFiniteAction { index, value });
        }
        let ctrl = self.position_targets(action);
        self.data.ctrl_mut().copy_from_slice(&ctrl);
        for _ in 0..FRAME_SKIP {
            self.data.step()?;
        }
        self.steps += 1;
        self.observe();
        let before = self.pending.len();
        let observed = self.observed;
        self.pending.retain(|e| !e.is_complete(&observed));
        let terminated = self.pending.is_empty();
        Ok(KitchenStep {
            obs: self.observation(),
            reward: (before - self.pending.len()) as f32,
            completed: 4 - self.pending.len(),
            terminated,
            truncated: !terminated && self.steps >= EPISODE_STEPS,
        })
    }

    /// D4RL's `Robot_VelAct`: target = last observed robot qpos + 2·clip(a)·0.08, clipped to
    /// the position bounds.
    pub fn position_targets(&self, action: &[f32]) -> [f64; ROBOT_DOF] {
        std::array::from_fn(|i| {
            let v = VELOCITY_SCALE * (action[i].clamp(-1.0, 1.0) as f64);
            (self.observed[i] + v * CONTROL_DT).clamp(POS_BOUND[i].0, POS_BOUND[i].1)
        })
    }

    /// Draws the observation noise on the true qpos.
    fn observe(&mut self) {
        let q = self.data.qpos();
        for i in 0..NQ {
            self.observed[i] = q[i] + OBS_NOISE[i] * self.rng.random_range(-1.0..1.0);
        }
    }

    /// The current 60-dim observation: noisy qpos (30) ++ the goal vector (30).
    pub fn observation(&self) -> Vec<f32> {
        self.observed
            .iter()
            .chain(self.variant.goal_vector().iter())
            .map(|&v| v as f32)
            .collect()
    }

    /// Puts the simulator in `state`; the next position target starts from its (noise-free)
    /// qpos. The pending task elements and the step counter are left as they are.
    pub fn restore(&mut self, state: &SimState) -> Result<(), SimError> {
        self.data.set_state(state)?;
        self.observed.copy_from_slice(&self.data.qpos()[..NQ]);
        self.started = true;
        Ok(())
    }

    /// The last observed (noisy) qpos, from which the next position target is formed.
    pub fn observed_qpos(&self) -> &[f64; NQ] {
        &self.observed
    }

    /// Task elements still pending.
    pub fn pending(&self) -> &[Element] {
        &self.pending
    }

    pub fn elapsed_steps(&self) -> usize {
        self.steps
    }

    pub fn data(&self) -> &Data {
        &self.data
    }

    /// Direct access to the simulator (scripted controllers read Jacobians and site poses).
    pub fn data_mut(&mut self) -> &mut Data {
        &mut self.data
    }
}
