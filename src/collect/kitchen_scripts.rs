//! Scripted demonstrations of the seven kitchen subtasks.
//!
//! Each script is a list of phases; a phase names a gripper target computed from the live scene
//! (handles move as doors open) and a condition that ends it. The arm follows the targets through
//! [`super::arm::action_toward`], so every demonstration is made of ordinary env actions.

use nalgebra::{Matrix3, Vector3};

use super::arm::{action_toward, rotation, Gains, GripTarget};
use std::sync::Arc;

use crate::envs::kitchen::{self, Element, Kitchen, KitchenStep, KitchenVariant, INIT_QPOS};
use crate::envs::EnvError;
use crate::sim::{Data, Model, ObjectKind};

const OPEN: f64 = 0.04;
/// A subtask's ready posture counts as reached when every arm joint is this close (rad).
const READY_TOL: f64 = 0.1;
/// The pre-grasp point only needs to put the hand roughly in front of the handle.
const APPROACH_TOL: f64 = 0.04;
/// Steps of backing off after letting go (clears the handle before the next move).
const RETREAT_STEPS: usize = 4;
/// A joint-driven subtask stops this far short of its D4RL goal (well inside the 0.3 threshold,
/// as a person stops once the door is clearly open).
const DONE_MARGIN: f64 = 0.15;
const CLOSED: f64 = 0.0;
/// Steps with the fingers closing on a handle, and opening to let go.
const GRASP_STEPS: usize = 4;
const RELEASE_STEPS: usize = 3;
/// Steps with the fingers opening around the set-down kettle's bar.
const KETTLE_RELEASE_STEPS: usize = 6;

/// When a phase is over.
#[derive(Debug, Clone, Copy)]
enum Until {
    /// The grip site is within this distance of the target.
    Reached(f64),
    /// As `Reached`, but running out of steps is not a failure: the next phase starts from
    /// wherever the hand got to (final reaches under action noise, where a few millimetres short
    /// still grasps).
    Settled(f64),
    /// A fixed number of steps (grasp, release).
    Steps(usize),
    /// qpos[index] has passed `value` in the direction of travel.
    Passed { index: usize, value: f64 },
    /// A joint-space move to a posture, until every arm joint is within `tol` (rad) of it.
    Posed { q: [f64; 7], tol: f64 },
}

type TargetFn = Box<dyn Fn(&Kitchen) -> GripTarget + Send + Sync>;

struct Phase {
    name: &'static str,
    target: TargetFn,
    until: Until,
    max_steps: usize,
}

fn phase(
    name: &'static str,
    until: Until,
    max_steps: usize,
    target: impl Fn(&Kitchen) -> GripTarget + Send + Sync + 'static,
) -> Phase {
    Phase {
        name,
        target: Box::new(target),
        until,
        max_steps,
    }
}

fn site(env: &Kitchen, name: &str) -> Vector3<f64> {
    let p =
        kitchen::site(env.data(), name).expect("invariant: kitchen.xml defines the subtask sites");
    Vector3::new(p[0], p[1], p[2])
}

/// The hand pointing straight ahead (+y), fingers opening along ±x: the reset orientation of the
/// grip site turned so its approach axis is exactly +y.
fn front_orientation(model: &Arc<Model>) -> Matrix3<f64> {
    let mut d = Data::new(model.clone()).expect("invariant: the kitchen model allocates");
    d.qpos_mut().copy_from_slice(&INIT_QPOS);
    d.forward();
    let id = model
        .id(ObjectKind::Site, "grip")
        .expect("invariant: kitchen.xml defines site grip");
    let r0 = Matrix3::from_row_slice(&d.site_xmat(id));
    let approach: Vector3<f64> = r0.column(2).into();
    let align = nalgebra::Rotation3::rotation_between(&approach, &Vector3::y())
        .expect("invariant: approach is not -y at reset");
    align.matrix() * r0
}

fn rz(angle: f64) -> Matrix3<f64> {
    rotation(Vector3::z(), angle)
}

/// Grasp a vertical door handle from the front and swing the door to `open` along the handle's
/// arc. After the grasp the closed hand turns by `wrap` about the vertical: the pads then hook
/// the handle rather than hold it by friction alone. With `follow` 1 the hand turns with the
/// door as it opens; with 0 it keeps facing the way it grasped (better where the arc ends near
/// the arm's reach, as the microwave's does). `base_yaw` is the door's yaw when shut; the hand
/// is led `lead` rad ahead of the door's angle along the arc (more is faster; the hinge door's
/// wide hooked grip loses the handle beyond 0.1).
#[allow(clippy::too_many_arguments)]
fn swing_door(
    front: Matrix3<f64>,
    handle: &'static str,
    hinge: [f64; 2],
    index: usize,
    base_yaw: f64,
    open: f64,
    wrap: f64,
    follow: f64,
    lead: f64,
) -> Vec<Phase> {
    let sign = open.signum();
    // Outward normal of the door face (toward the robot), at door angle q.
    let normal = move |q: f64| rz(base_yaw + q) * Vector3::new(0.0, -1.0, 0.0);
    // The handle's position when shut, relative to the hinge, from the live pose.
    let rel0 = move |env: &Kitchen| {
        let q = env.data().qpos()[index];
        let h = site(env, handle);
        rz(-q) * Vector3::new(h.x - hinge[0], h.y - hinge[1], 0.0) + Vector3::new(0.0, 0.0, h.z)
    };
    let at_angle = move |env: &Kitchen, q: f64| {
        let r = rel0(env);
        let xy = rz(q) * Vector3::new(r.x, r.y, 0.0);
        Vector3::new(hinge[0] + xy.x, hinge[1] + xy.y, r.z)
    };
    let facing = move |q: f64| rz(base_yaw + q) * front;
    vec![
        phase("approach", Until::Reached(APPROACH_TOL), 80, move |env| {
            let q = env.data().qpos()[index];
            GripTarget {
                pos: site(env, handle) + normal(q) * 0.12,
                rot: facing(q),
                finger: OPEN,
            }
        }),
        phase("reach", Until::Settled(0.01), 25, move |env| {
            let q = env.data().qpos()[index];
            GripTarget {
                pos: site(env, handle),
                rot: facing(q),
                finger: OPEN,
            }
        }),
        phase(
            "grasp",
            Until::Steps(GRASP_STEPS),
            GRASP_STEPS,
            move |env| {
                let q = env.data().qpos()[index];
                GripTarget {
                    pos: site(env, handle),
                    rot: facing(q),
                    finger: CLOSED,
                }
            },
        ),
        phase("wrap", Until::Steps(5), 5, move |env| {
            let q = env.data().qpos()[index];
            GripTarget {
                pos: site(env, handle),
                rot: rz(wrap) * facing(q),
                finger: CLOSED,
            }
        }),
        phase(
            "swing",
            Until::Passed {
                index,
                value: open - DONE_MARGIN * sign,
            },
            150,
            move |env| {
                let q = env.data().qpos()[index];
                let lead = if sign < 0.0 {
                    (q - lead).max(open)
                } else {
                    (q + lead).min(open)
                };
                GripTarget {
                    pos: at_angle(env, lead),
                    rot: rz(wrap) * facing(follow * lead),
                    finger: CLOSED,
                }
            },
        ),
        phase(
            "release",
            Until::Steps(RELEASE_STEPS),
            RELEASE_STEPS,
            move |env| {
                let q = env.data().qpos()[index];
                GripTarget {
                    pos: site(env, handle),
                    rot: facing(q),
                    finger: OPEN,
                }
            },
        ),
        phase(
            "retreat",
            Until::Steps(RETREAT_STEPS),
            RETREAT_STEPS,
            move |env| {
                let q = env.data().qpos()[index];
                GripTarget {
                    pos: site(env, handle) + normal(q) * 0.15,
                    rot: facing(q),
                    finger: OPEN,
                }
            },
        ),
    ]
}

/// Grasp a knob's pointer bar and turn the wrist about the knob's axis (−y) to `turn` (< 0).
/// `tilt` pitches the approach down (< 0) where a level approach would need the wrist past its
/// limit (the bottom knobs).
fn turn_knob(
    front: Matrix3<f64>,
    knob: &'static str,
    index: usize,
    turn: f64,
    tilt: f64,
) -> Vec<Phase> {
    let front = rotation(Vector3::x(), tilt) * front;
    let ahead = Vector3::new(0.0, -0.005, 0.0);
    let twist = move |q: f64| rotation(Vector3::y(), -q) * front;
    vec![
        phase("approach", Until::Reached(APPROACH_TOL), 80, move |env| {
            GripTarget {
                pos: site(env, knob) + Vector3::new(0.0, -0.12, 0.0),
                rot: front,
                finger: OPEN,
            }
        }),
        phase("reach", Until::Settled(0.012), 25, move |env| GripTarget {
            pos: site(env, knob) + ahead,
            rot: front,
            finger: OPEN,
        }),
        phase(
            "grasp",
            Until::Steps(GRASP_STEPS),
            GRASP_STEPS,
            move |env| GripTarget {
                pos: site(env, knob) + ahead,
                rot: front,
                finger: CLOSED,
            },
        ),
        phase(
            "turn",
            Until::Passed {
                index,
                value: KNOB_DONE,
            },
            80,
            move |env| {
                let q = env.data().qpos()[index];
                GripTarget {
                    pos: site(env, knob) + ahead,
                    rot: twist((q - 0.3).max(turn)),
                    finger: CLOSED,
                }
            },
        ),
        phase(
            "release",
            Until::Steps(RELEASE_STEPS),
            RELEASE_STEPS,
            move |env| {
                let q = env.data().qpos()[index];
                GripTarget {
                    pos: site(env, knob) + ahead,
                    rot: twist(q),
                    finger: OPEN,
                }
            },
        ),
        phase(
            "retreat",
            Until::Steps(RETREAT_STEPS),
            RETREAT_STEPS,
            move |env| GripTarget {
                pos: site(env, knob) + Vector3::new(0.0, -0.15, 0.0),
                rot: front,
                finger: OPEN,
            },
        ),
    ]
}

/// Where a knob turn stops: 0.15 short of the bottom burner's goal (−0.88) and 0.19 of the top
/// burner's (−0.92), inside the 0.3 threshold for both.
const KNOB_DONE: f64 = -0.73;

/// How far past the lever (−x, m) the hand aims while pushing it.
const LIGHT_PUSH: f64 = 0.10;

/// Push the light-switch lever toward −x with the closed fingers' side.
fn flip_light(front: Matrix3<f64>) -> Vec<Phase> {
    let side = Vector3::new(0.045, 0.0, 0.0);
    vec![
        phase("approach", Until::Reached(APPROACH_TOL), 80, move |env| {
            GripTarget {
                pos: site(env, "light_site") + side + Vector3::new(0.0, -0.12, 0.0),
                rot: front,
                finger: CLOSED,
            }
        }),
        phase("reach", Until::Settled(0.01), 12, move |env| GripTarget {
            pos: site(env, "light_site") + side,
            rot: front,
            finger: CLOSED,
        }),
        phase(
            "push",
            Until::Passed {
                index: 17,
                value: -0.69 + DONE_MARGIN,
            },
            80,
            move |env| GripTarget {
                pos: site(env, "light_site") + side - Vector3::new(LIGHT_PUSH, 0.0, 0.0),
                rot: front,
                finger: CLOSED,
            },
        ),
        phase(
            "retreat",
            Until::Steps(RETREAT_STEPS),
            RETREAT_STEPS,
            move |env| GripTarget {
                pos: site(env, "light_site") + Vector3::new(0.03, -0.15, 0.0),
                rot: front,
                finger: CLOSED,
            },
        ),
    ]
}

/// Grasp the slide door's handle and pull it along +x.
fn slide_cabinet(front: Matrix3<f64>) -> Vec<Phase> {
    let h = |env: &Kitchen| site(env, "slide_site");
    vec![
        phase("approach", Until::Reached(APPROACH_TOL), 80, move |env| {
            GripTarget {
                pos: h(env) + Vector3::new(0.0, -0.12, 0.0),
                rot: front,
                finger: OPEN,
            }
        }),
        phase("reach", Until::Settled(0.012), 25, move |env| GripTarget {
            pos: h(env),
            rot: front,
            finger: OPEN,
        }),
        phase(
            "grasp",
            Until::Steps(GRASP_STEPS),
            GRASP_STEPS,
            move |env| GripTarget {
                pos: h(env),
                rot: front,
                finger: CLOSED,
            },
        ),
        phase(
            "slide",
            Until::Passed {
                index: 19,
                value: 0.37 - DONE_MARGIN,
            },
            120,
            move |env| {
                let p = h(env);
                GripTarget {
                    pos: Vector3::new((p.x + 0.08).min(0.312), p.y, p.z),
                    rot: front,
                    finger: CLOSED,
                }
            },
        ),
        phase(
            "release",
            Until::Steps(RELEASE_STEPS),
            RELEASE_STEPS,
            move |env| GripTarget {
                pos: h(env),
                rot: front,
                finger: OPEN,
            },
        ),
        phase(
            "retreat",
            Until::Steps(RETREAT_STEPS),
            RETREAT_STEPS,
            move |env| GripTarget {
                pos: h(env) + Vector3::new(0.0, -0.15, 0.0),
                rot: front,
                finger: OPEN,
            },
        ),
    ]
}

/// Grasp the kettle's handle bar from the front (wrist rolled so the fingers close vertically),
/// lift it, carry it to the back-left burner, set it down and let go.
///
/// The wrist rolls by −90°: rolled the other way, joints 2 and 6 reach their limits over the far
/// burner and the hand stops 3-4 cm above it, so the kettle still hangs on the lower finger when
/// the fingers open and comes back with the retreating hand (it ended 0.296 from its goal in our
/// model, 0.347 in D4RL's). Rolled this way the hand reaches the burner, the kettle rests on it
/// before the fingers open, and the hand backs out level, without the lower pad lifting the bar.
fn move_kettle(front: Matrix3<f64>) -> Vec<Phase> {
    let rolled = rotation(Vector3::y(), -std::f64::consts::FRAC_PI_2) * front;
    let bar = |env: &Kitchen| site(env, "kettle_site");
    // D4RL's kettle goal (body at (−0.23, 0.75, 1.62)) puts the bar centre 0.259 above it.
    let goal_bar = Vector3::new(-0.23, 0.75, 1.62 + 0.259);
    let lift = Vector3::new(0.0, 0.0, 0.06);
    vec![
        phase("approach", Until::Reached(APPROACH_TOL), 80, move |env| {
            GripTarget {
                pos: bar(env) + Vector3::new(0.0, -0.15, 0.0),
                rot: rolled,
                finger: OPEN,
            }
        }),
        phase("reach", Until::Settled(0.008), 40, move |env| GripTarget {
            pos: bar(env),
            rot: rolled,
            finger: OPEN,
        }),
        phase("grasp", Until::Steps(10), 10, move |env| GripTarget {
            pos: bar(env),
            rot: rolled,
            finger: CLOSED,
        }),
        phase("lift", Until::Reached(0.015), 60, move |env| GripTarget {
            pos: bar(env).xy().push(goal_bar.z) + lift,
            rot: rolled,
            finger: CLOSED,
        }),
        phase("carry", Until::Reached(0.03), 150, move |_| GripTarget {
            pos: goal_bar + lift,
            rot: rolled,
            finger: CLOSED,
        }),
        phase("lower", Until::Settled(0.006), 20, move |_| GripTarget {
            pos: goal_bar,
            rot: rolled,
            finger: CLOSED,
        }),
        phase("settle", Until::Steps(3), 3, move |_| GripTarget {
            pos: goal_bar,
            rot: rolled,
            finger: CLOSED,
        }),
        phase(
            "release",
            Until::Steps(KETTLE_RELEASE_STEPS),
            KETTLE_RELEASE_STEPS,
            move |_| GripTarget {
                pos: goal_bar,
                rot: rolled,
                finger: OPEN,
            },
        ),
        phase("retreat", Until::Settled(0.02), 15, move |_| GripTarget {
            pos: goal_bar + Vector3::new(0.0, -0.12, 0.0),
            rot: rolled,
            finger: OPEN,
        }),
        // Back out of the kettle's way: the next subtask's joint-space move to its ready posture
        // would otherwise sweep the hand through the kettle.
        phase("clear", Until::Settled(0.03), 25, move |_| GripTarget {
            pos: goal_bar + Vector3::new(0.0, -0.3, 0.03),
            rot: rolled,
            finger: OPEN,
        }),
    ]
}

/// The subtask scripts and what they share: the hand's straight-ahead orientation, and each
/// subtask's ready posture (the arm's joints where its approach ends when run from the reset
/// pose, recorded once in the simulator).
pub struct Scripts {
    front: Matrix3<f64>,
    ready: Vec<(Element, [f64; 7])>,
}

impl Scripts {
    pub fn new(model: &Arc<Model>) -> Result<Scripts, EnvError> {
        let front = front_orientation(model);
        let mut ready = Vec::with_capacity(Element::ALL.len());
        for element in Element::ALL {
            let mut env = Kitchen::new(model.clone(), KitchenVariant::Mixed)?;
            env.reset(0);
            let approach = subtask(element, front)
                .into_iter()
                .next()
                .expect("invariant: every subtask starts with its approach");
            let gains = Gains::default();
            for _ in 0..approach.max_steps {
                let target = (approach.target)(&env);
                if matches!(approach.until, Until::Reached(tol) if (super::arm::grip_pose(&env).0 - target.pos).norm() < tol)
                {
                    break;
                }
                let action = action_toward(&mut env, &target, &gains);
                env.step(&action)?;
            }
            ready.push((element, std::array::from_fn(|i| env.data().qpos()[i])));
        }
        Ok(Scripts { front, ready })
    }

    fn ready_pose(&self, element: Element) -> [f64; 7] {
        self.ready
            .iter()
            .find(|(e, _)| *e == element)
            .expect("invariant: a ready pose per element")
            .1
    }

    /// The phases that perform `element` from wherever the arm is: a joint-space move to the
    /// subtask's ready posture first (so every script starts from the state it was tuned in, and
    /// no Cartesian path from an awkward pose can stall), then the subtask.
    fn phases(&self, element: Element) -> Vec<Phase> {
        let q = self.ready_pose(element);
        let front = self.front;
        let hold = move |env: &Kitchen| GripTarget {
            pos: super::arm::grip_pose(env).0,
            rot: front,
            finger: OPEN,
        };
        let mut phases = Vec::new();
        if element == Element::SlideCabinet {
            // The straight joint path to the slide door's handle sweeps the hand into the hinge
            // cabinet's right door: home first, then the Cartesian approach.
            phases.push(phase(
                "home",
                Until::Posed {
                    q: std::array::from_fn(|i| INIT_QPOS[i]),
                    tol: READY_TOL,
                },
                60,
                hold,
            ));
        } else {
            phases.push(phase("ready", Until::Posed { q, tol: READY_TOL }, 60, hold));
        }
        phases.extend(subtask(element, front));
        phases
    }
}

fn subtask(element: Element, front: Matrix3<f64>) -> Vec<Phase> {
    match element {
        Element::Microwave => swing_door(
            front,
            "microhandle_site",
            [-1.128, 0.455],
            22,
            0.3,
            -0.85,
            0.0,
            0.0,
            0.2,
        ),
        Element::HingeCabinet => swing_door(
            front,
            "hinge_site2",
            [-0.224, 0.710],
            21,
            0.0,
            1.5,
            -0.9,
            1.0,
            0.1,
        ),
        Element::BottomBurner => turn_knob(front, "knob2_site", 11, -0.95, -0.15),
        Element::TopBurner => turn_knob(front, "knob4_site", 15, -0.95, 0.0),
        Element::LightSwitch => flip_light(front),
        Element::SlideCabinet => slide_cabinet(front),
        Element::Kettle => move_kettle(front),
    }
}

/// How one scripted subtask went.
#[derive(Debug, Clone, PartialEq)]
pub struct ScriptOutcome {
    pub element: Element,
    /// The element is within D4RL's threshold of its goal when the script ends.
    pub done: bool,
    pub steps: usize,
    /// The phase that ran out of steps, if one did.
    pub stalled: Option<&'static str>,
}

/// Runs the script of `element` in `env`, calling `on_step` with every action and step result;
/// `perturb` may alter each action (collection noise). The script runs to its end even when the
/// env's task completes during it (the hand lets go and backs off), so a demonstration's data
/// holds states with every task element done; it may run past the 280-step evaluation limit.
pub fn run_script(
    env: &mut Kitchen,
    scripts: &Scripts,
    element: Element,
    perturb: &mut dyn FnMut(&mut [f32]),
    on_step: &mut dyn FnMut(&[f32], &KitchenStep, &Kitchen),
) -> Result<ScriptOutcome, EnvError> {
    let gains = Gains::default();
    let mut steps = 0;
    let mut stalled = None;
    'phases: for ph in scripts.phases(element) {
        let start = env.data().qpos().to_vec();
        for n in 0..ph.max_steps {
            let target = (ph.target)(env);
            let over = match ph.until {
                Until::Reached(tol) | Until::Settled(tol) => {
                    (super::arm::grip_pose(env).0 - target.pos).norm() < tol
                }
                Until::Steps(k) => n >= k,
                Until::Passed { index, value } => {
                    let q = env.data().qpos()[index];
                    if value < start[index] {
                        q <= value
                    } else {
                        q >= value
                    }
                }
                Until::Posed { q, tol } => {
                    (0..7).all(|i| (env.data().qpos()[i] - q[i]).abs() < tol)
                }
            };
            if over {
                continue 'phases;
            }
            let mut action = match ph.until {
                Until::Posed { q, .. } => super::arm::joint_action_toward(env, &q, OPEN, 0.15),
                _ => action_toward(env, &target, &gains),
            };
            perturb(&mut action);
            let step = env.step(&action)?;
            steps += 1;
            on_step(&action, &step, env);
        }
        // A posture or a final reach that runs out of steps still leaves the hand where the
        // next phase can work from; the other conditions are the subtask's progress.
        if !matches!(
            ph.until,
            Until::Steps(_) | Until::Settled(_) | Until::Posed { .. }
        ) {
            stalled = Some(ph.name);
            break;
        }
    }
    let done = element.is_complete(env.data().qpos());
    Ok(ScriptOutcome {
        element,
        done,
        steps,
        stalled,
    })
}
