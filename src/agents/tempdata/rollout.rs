//! Model rollouts (`sample_rollout`, algorithm.md §5): from dataset states, follow the skill
//! actor for `rollout_length` steps in latent space with the dynamics mean, decoding each latent
//! back to a state. The latent chain is not re-encoded from decoded states.

use candle_core::{Tensor, D};
use rand::Rng as _;
use rand_distr::{Distribution, StandardNormal};

use super::{random_unit_rows, TempData};
use crate::agents::{to_matrix, to_tensor};
use crate::data::{Matrix, Transitions};
use crate::rng;

/// Rows processed per forward pass (bounds memory for large additions).
const CHUNK: usize = 4096;

/// About `n` new transitions (n / rollout_length start states × rollout_length steps).
pub fn generate(agent: &TempData, step: u64, n: usize) -> candle_core::Result<Transitions> {
    let cfg = &agent.cfg;
    let dev = &agent.device;
    let nets = &agent.nets;
    let starts = n.div_ceil(cfg.rollout_length).max(1);
    let mut r = rng::stream(agent.seed, "rollout", step);
    let mut out = Transitions::new(agent.data.obs_dim(), agent.data.act_dim());
    let mut done = 0;
    while done < starts {
        let rows = CHUNK.min(starts - done);
        let mut obs = Matrix::with_cols(agent.data.obs_dim());
        for _ in 0..rows {
            obs.push_row(agent.data.observations.row(r.random_range(0..agent.data.len())));
        }
        let z = random_unit_rows(&mut r, rows, cfg.skill_dim, dev)?;
        let mut s = to_tensor(&obs, dev)?;
        let mut latent = nets.phi[0].forward(&s)?;
        let std = nets.actor.log_std()?.exp()?;
        for _ in 0..cfg.rollout_length {
            let mean = nets.actor.mean(&Tensor::cat(&[&s, &z], D::Minus1)?)?;
            let (b, a_dim) = mean.dims2()?;
            let noise: Vec<f32> = (0..b * a_dim).map(|_| StandardNormal.sample(&mut r)).collect();
            let noise = (Tensor::from_vec(noise, (b, a_dim), dev)?.broadcast_mul(&std)? * cfg.rollout_temperature)?;
            let a = (mean + noise)?.clamp(-1.0, 1.0)?;
            latent = nets.dynamics.mean(&Tensor::cat(&[&latent, &a], D::Minus1)?)?;
            let s_next = nets.decoder.forward(&latent)?;
            let (so, ao, no) = (to_matrix(&s)?, to_matrix(&a)?, to_matrix(&s_next)?);
            for i in 0..rows {
                out.push(so.row(i), ao.row(i), no.row(i));
            }
            s = s_next;
        }
        done += rows;
    }
    Ok(out)
}
