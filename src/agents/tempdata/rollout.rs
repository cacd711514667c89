//! Model rollouts (TempDATA `src/agents/TempDATA.py`, `sample_rollout`): from dataset states, follow the skill
//! actor for `rollout_length` steps in latent space with the dynamics mean, decoding each latent
//! back to a state. The latent chain is not re-encoded from decoded states. The ablation's other
//! spaces step the same way: a naive encoder's latent, or raw states with a state model's mean.
//!
//! On pixels the decoder draws image / 255, so each decoded image is multiplied by 255 once and
//! rounded to bytes. The reference multiplies by 255 on every step, the 0–255 start image
//! included (`sample_rollout`); that is a bug, not a choice, and is not reproduced.

use candle_core::{Tensor, D};
use rand::Rng as _;
use rand_distr::{Distribution, StandardNormal};

use super::buffer::RolloutBuffer;
use super::networks::RolloutModel;
use super::{random_unit_rows, TempData};
use crate::agents::{to_matrix, to_tensor};
use crate::data::{rollout_goal, Matrix};
use crate::rng;

/// Start states processed per forward pass (bounds memory for large additions).
const CHUNK: usize = 4096;
/// The same for images, whose activations are a few hundred times larger.
const IMAGE_CHUNK: usize = 256;

/// What a rollout's actor is conditioned on.
enum Condition<'a> {
    /// TempDATA's skill policy, with one random unit skill per rollout.
    Skill(Tensor),
    /// The goal-conditioned learner, with one goal per rollout.
    Goal(&'a crate::agents::FlatAgent, Tensor),
}

/// About `n` new transitions (n / rollout_length start states × rollout_length steps).
pub fn generate(agent: &TempData, step: u64, n: usize) -> candle_core::Result<RolloutBuffer> {
    let cfg = &agent.cfg;
    let dev = &agent.device;
    let nets = &agent.nets;
    let pixels = nets.pixels();
    let starts = n.div_ceil(cfg.rollout_length).max(1);
    let mut r = rng::stream(agent.seed, "rollout", step);
    let image = agent
        .data
        .frames
        .as_ref()
        .filter(|_| pixels)
        .map(|f| (f.pixels.height, f.pixels.width));
    let mut out = RolloutBuffer::new(agent.data.obs_dim(), agent.data.act_dim(), image);
    let chunk = if pixels { IMAGE_CHUNK } else { CHUNK };
    let model = nets.rollout_model()?;
    let mut done = 0;
    while done < starts {
        let rows = chunk.min(starts - done);
        let picks: Vec<usize> = (0..rows)
            .map(|_| r.random_range(0..agent.data.len()))
            .collect();
        let start = agent.observations(&picks, false, None);
        let mut image_rows = out.add_images(&start);
        // What the actor conditions on: a random skill, or a goal for the goal-conditioned learner.
        let condition = match &agent.goal_policy {
            None => Condition::Skill(random_unit_rows(&mut r, rows, cfg.skill_dim, dev)?),
            Some((policy, g)) => {
                let mut goals = Matrix::with_cols(agent.data.obs_dim());
                for &i in &picks {
                    let k = rollout_goal(&agent.data, i, g.actor_p_randomgoal, &mut r);
                    goals.push_row(agent.data.observations.row(k));
                }
                Condition::Goal(policy, to_tensor(&goals, dev)?)
            }
        };
        let mut s = to_tensor(&start, dev)?;
        let mut latent = match model {
            RolloutModel::Latent(m) => Some(m.encode(nets, &s)?),
            RolloutModel::State(_) => None,
        };
        let std = nets.actor.log_std()?.exp()?;
        for _ in 0..cfg.rollout_length {
            let a_dim = agent.data.act_dim();
            let noise: Vec<f32> = (0..rows * a_dim)
                .map(|_| StandardNormal.sample(&mut r))
                .collect();
            let eps = Tensor::from_vec(noise, (rows, a_dim), dev)?;
            let t = cfg.rollout_temperature;
            let a = match &condition {
                Condition::Skill(z) => {
                    let mean = nets.actor.mean_frozen(&nets.actor_input(&s, z)?)?;
                    (mean + (eps.broadcast_mul(&std)? * t)?)?.clamp(-1.0, 1.0)?
                }
                Condition::Goal(policy, g) => policy.sample_actions(&s, g, &(eps * t)?)?,
            };
            // Detached: nothing is learned through a rollout, and a chain of graphs grows with its
            // length.
            let decoded = match model {
                RolloutModel::Latent(m) => {
                    let l = latent
                        .as_ref()
                        .expect("invariant: a latent model's rollout keeps its latent");
                    let next = m.dynamics.mean_frozen(&Tensor::cat(&[l, &a], D::Minus1)?)?;
                    let decoded = m.decoder.forward_frozen(&next)?;
                    latent = Some(next);
                    decoded
                }
                // Raw states: the state model's mean step.
                RolloutModel::State(e) => e.predict(&s, &a)?.next_mean.remove(0),
            };
            let s_next = if pixels {
                (decoded * 255.0)?.clamp(0.0, 255.0)?.round()?
            } else {
                decoded
            };
            let (so, ao, no) = (to_matrix(&s)?, to_matrix(&a)?, to_matrix(&s_next)?);
            if pixels {
                let next_rows = out.add_images(&no);
                out.push_step(&so, &ao, &no, Some((&image_rows, &next_rows)));
                image_rows = next_rows;
            } else {
                out.push_step(&so, &ao, &no, None);
            }
            s = s_next;
        }
        done += rows;
    }
    Ok(out)
}
