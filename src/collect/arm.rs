//! Cartesian control of the kitchen arm through the env's own action space.
//!
//! A target pose for the `grip` site (position, orientation, finger opening) becomes a
//! joint-velocity command by damped least squares on MuJoCo's site Jacobian, with a null-space
//! pull toward the reset posture so the redundant seventh joint stays tame; the command is then
//! scaled into D4RL's [-1, 1] velocity action (2 rad/s per unit).

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

use crate::envs::kitchen::{
    Kitchen, ARM_RANGE, CONTROL_DT, INIT_QPOS, KP, ROBOT_DOF, VELOCITY_SCALE,
};
use crate::sim::ObjectKind;

/// Where the gripper should be.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripTarget {
    /// World position of the `grip` site (between the finger pads).
    pub pos: Vector3<f64>,
    /// World orientation of the hand (columns: the site axes; the third is the approach axis).
    pub rot: Matrix3<f64>,
    /// Opening of each finger, 0 (closed) to 0.04 (open).
    pub finger: f64,
}

/// Controller gains and limits.
#[derive(Debug, Clone, Copy)]
pub struct Gains {
    /// Position error to linear velocity (1/s), and the speed limit (m/s).
    pub position: f64,
    pub max_speed: f64,
    /// Orientation error to angular velocity (1/s), and its limit (rad/s).
    pub rotation: f64,
    pub max_turn: f64,
    /// Damping of the least-squares inverse.
    pub damping: f64,
    /// Pull of the redundant joint motion toward the reset posture (1/s).
    pub posture: f64,
}

impl Default for Gains {
    fn default() -> Self {
        Gains {
            position: 8.0,
            max_speed: 0.6,
            rotation: 6.0,
            max_turn: 2.0,
            damping: 0.05,
            posture: 0.0,
        }
    }
}

/// The current pose of the `grip` site.
pub fn grip_pose(env: &Kitchen) -> (Vector3<f64>, Matrix3<f64>) {
    let d = env.data();
    let site = grip_site(env);
    let p = d.site_xpos(site);
    let m = d.site_xmat(site);
    (Vector3::new(p[0], p[1], p[2]), Matrix3::from_row_slice(&m))
}

fn grip_site(env: &Kitchen) -> usize {
    env.data()
        .model()
        .id(ObjectKind::Site, "grip")
        .expect("invariant: kitchen.xml defines site grip")
}

/// Orientation error as a rotation vector (small-angle): ½ Σ cᵢ × dᵢ over the axes.
fn rotation_error(current: &Matrix3<f64>, desired: &Matrix3<f64>) -> Vector3<f64> {
    (0..3)
        .map(|c| current.column(c).cross(&desired.column(c)))
        .fold(Vector3::zeros(), |a, b| a + b)
        * 0.5
}

fn clamp_norm(v: Vector3<f64>, max: f64) -> Vector3<f64> {
    let n = v.norm();
    if n > max {
        v * (max / n)
    } else {
        v
    }
}

/// The env action that moves the gripper toward `target`.
pub fn action_toward(env: &mut Kitchen, target: &GripTarget, gains: &Gains) -> [f32; ROBOT_DOF] {
    let (pos, rot) = grip_pose(env);
    let v = clamp_norm((target.pos - pos) * gains.position, gains.max_speed);
    let w = clamp_norm(
        rotation_error(&rot, &target.rot) * gains.rotation,
        gains.max_turn,
    );
    let twist = SVector::<f64, 6>::new(v.x, v.y, v.z, w.x, w.y, w.z);

    let site = grip_site(env);
    let (jacp, jacr) = env.data_mut().site_jacobian(site);
    let nv = jacp.len() / 3;
    let full = SMatrix::<f64, 6, 7>::from_fn(|r, c| {
        if r < 3 {
            jacp[r * nv + c]
        } else {
            jacr[(r - 3) * nv + c]
        }
    });
    let q = env.data().qpos();
    let rest = SVector::<f64, 7>::from_fn(|i, _| (INIT_QPOS[i] - q[i]) * gains.posture);
    // Joints at a limit that the solution would push further are taken out and the rest re-solved.
    let mut locked = [false; 7];
    let mut dq = SVector::<f64, 7>::zeros();
    for _ in 0..4 {
        let mut jac = full;
        for (c, _) in locked.iter().enumerate().filter(|(_, &l)| l) {
            jac.column_mut(c).fill(0.0);
        }
        let jjt = jac * jac.transpose() + SMatrix::<f64, 6, 6>::identity() * gains.damping.powi(2);
        let solve = jjt
            .cholesky()
            .expect("invariant: J Jᵀ + λ²I is positive definite");
        dq = jac.transpose() * solve.solve(&twist);
        if gains.posture != 0.0 {
            // Null-space posture term: (I − J⁺J) k (q_rest − q).
            let mut free = SMatrix::<f64, 7, 7>::identity() - jac.transpose() * solve.solve(&jac);
            for (c, _) in locked.iter().enumerate().filter(|(_, &l)| l) {
                free.row_mut(c).fill(0.0);
            }
            dq += free * rest;
        }
        let mut changed = false;
        for i in 0..7 {
            let (lo, hi) = ARM_RANGE[i];
            let next = q[i] + dq[i] * CONTROL_DT;
            if !locked[i]
                && ((next < lo + 0.01 && dq[i] < 0.0) || (next > hi - 0.01 && dq[i] > 0.0))
            {
                locked[i] = true;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    for i in 0..7 {
        if locked[i] {
            dq[i] = 0.0;
        }
    }

    servo_action(env, |i| dq[i] * CONTROL_DT, target.finger)
}

/// Aims each arm servo at its joint's position plus `step(i)` one env step from now, raised by
/// the servo's sag under gravity (bias force / kp), and the fingers at `finger`; and expresses
/// those targets the way the env forms them: from the *observed* qpos plus 2·a·0.08.
fn servo_action(env: &Kitchen, step: impl Fn(usize) -> f64, finger: f64) -> [f32; ROBOT_DOF] {
    let (q, bias, observed) = (
        env.data().qpos(),
        env.data().qfrc_bias(),
        env.observed_qpos(),
    );
    std::array::from_fn(|i| {
        let wanted = if i < 7 {
            q[i] + step(i) + bias[i] / KP[i]
        } else {
            finger
        };
        ((wanted - observed[i]) / (VELOCITY_SCALE * CONTROL_DT)).clamp(-1.0, 1.0) as f32
    })
}

/// Rotation about a world axis (Rodrigues), for building target orientations.
pub fn rotation(axis: Vector3<f64>, angle: f64) -> Matrix3<f64> {
    *nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle).matrix()
}

/// The env action that moves the arm's joints toward `q_target` (at most `max_step` rad per env
/// step per joint, gravity sag compensated) and the fingers to `finger`.
pub fn joint_action_toward(
    env: &Kitchen,
    q_target: &[f64; 7],
    finger: f64,
    max_step: f64,
) -> [f32; ROBOT_DOF] {
    let q = env.data().qpos();
    servo_action(
        env,
        |i| (q_target[i] - q[i]).clamp(-max_step, max_step),
        finger,
    )
}
