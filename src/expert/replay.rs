//! The replay buffer of online training: a ring of transitions, saved with checkpoints.

use std::collections::HashMap;
use std::path::Path;

use candle_core::{Device, Tensor};
use rand::Rng as _;

use super::sac::SacBatch;
use crate::data::Matrix;
use crate::rng::Rng;

pub struct Replay {
    capacity: usize,
    obs_dim: usize,
    act_dim: usize,
    obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    next_obs: Vec<f32>,
    dones: Vec<f32>,
    /// Next slot to write.
    pos: usize,
    len: usize,
}

impl Replay {
    pub fn new(capacity: usize, obs_dim: usize, act_dim: usize) -> Replay {
        let capacity = capacity.max(1);
        Replay {
            capacity,
            obs_dim,
            act_dim,
            obs: Vec::new(),
            actions: Vec::new(),
            rewards: Vec::new(),
            next_obs: Vec::new(),
            dones: Vec::new(),
            pos: 0,
            len: 0,
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn push(&mut self, obs: &[f32], action: &[f32], reward: f32, next_obs: &[f32], done: bool) {
        debug_assert_eq!(
            (obs.len(), action.len(), next_obs.len()),
            (self.obs_dim, self.act_dim, self.obs_dim)
        );
        if self.len < self.capacity {
            // Grow lazily: a 1M buffer is only allocated as it fills.
            self.obs.extend_from_slice(obs);
            self.actions.extend_from_slice(action);
            self.rewards.push(reward);
            self.next_obs.extend_from_slice(next_obs);
            self.dones.push(done as u8 as f32);
            self.len += 1;
        } else {
            let i = self.pos;
            self.obs[i * self.obs_dim..(i + 1) * self.obs_dim].copy_from_slice(obs);
            self.actions[i * self.act_dim..(i + 1) * self.act_dim].copy_from_slice(action);
            self.rewards[i] = reward;
            self.next_obs[i * self.obs_dim..(i + 1) * self.obs_dim].copy_from_slice(next_obs);
            self.dones[i] = done as u8 as f32;
        }
        self.pos = (self.pos + 1) % self.capacity;
    }

    /// `n` transitions drawn uniformly with replacement.
    pub fn sample(&self, n: usize, rng: &mut Rng) -> SacBatch {
        let mut b = SacBatch {
            obs: Matrix::with_cols(self.obs_dim),
            actions: Matrix::with_cols(self.act_dim),
            rewards: Vec::with_capacity(n),
            next_obs: Matrix::with_cols(self.obs_dim),
            dones: Vec::with_capacity(n),
        };
        for _ in 0..n {
            let i = rng.random_range(0..self.len);
            b.obs
                .push_row(&self.obs[i * self.obs_dim..(i + 1) * self.obs_dim]);
            b.actions
                .push_row(&self.actions[i * self.act_dim..(i + 1) * self.act_dim]);
            b.rewards.push(self.rewards[i]);
            b.next_obs
                .push_row(&self.next_obs[i * self.obs_dim..(i + 1) * self.obs_dim]);
            b.dones.push(self.dones[i]);
        }
        b
    }

    pub fn save(&self, path: &Path) -> candle_core::Result<()> {
        let d = Device::Cpu;
        let n = self.len;
        let mut map = HashMap::new();
        map.insert(
            "obs".to_string(),
            Tensor::from_slice(&self.obs, (n, self.obs_dim), &d)?,
        );
        map.insert(
            "actions".to_string(),
            Tensor::from_slice(&self.actions, (n, self.act_dim), &d)?,
        );
        map.insert(
            "rewards".to_string(),
            Tensor::from_slice(&self.rewards, n, &d)?,
        );
        map.insert(
            "next_obs".to_string(),
            Tensor::from_slice(&self.next_obs, (n, self.obs_dim), &d)?,
        );
        map.insert("dones".to_string(), Tensor::from_slice(&self.dones, n, &d)?);
        map.insert("pos".to_string(), Tensor::new(&[self.pos as u32], &d)?);
        candle_core::safetensors::save(&map, path)
    }

    pub fn load(&mut self, path: &Path) -> candle_core::Result<()> {
        let map = candle_core::safetensors::load(path, &Device::Cpu)?;
        let get = |k: &str| {
            map.get(k).ok_or_else(|| {
                candle_core::Error::Msg(format!("{}: replay buffer lacks {k}", path.display()))
            })
        };
        let flat =
            |k: &str| -> candle_core::Result<Vec<f32>> { get(k)?.flatten_all()?.to_vec1::<f32>() };
        self.obs = flat("obs")?;
        self.actions = flat("actions")?;
        self.rewards = flat("rewards")?;
        self.next_obs = flat("next_obs")?;
        self.dones = flat("dones")?;
        self.len = self.rewards.len();
        self.pos = get("pos")?.to_vec1::<u32>()?[0] as usize;
        if self.obs.len() != self.len * self.obs_dim
            || self.actions.len() != self.len * self.act_dim
            || self.len > self.capacity
        {
            return Err(candle_core::Error::Msg(format!(
                "{}: replay arrays do not fit {} rows of {}+{} values (capacity {})",
                path.display(),
                self.len,
                self.obs_dim,
                self.act_dim,
                self.capacity
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ring_overwrites_oldest_and_round_trips() {
        let mut r = Replay::new(3, 2, 1);
        for i in 0..5 {
            let v = i as f32;
            r.push(&[v, v], &[v], v, &[v + 1.0, v + 1.0], i == 4);
        }
        assert_eq!(r.len(), 3);
        // Slots hold transitions 3, 4, 2 (0 and 1 were overwritten).
        let mut rewards = r.rewards.clone();
        rewards.sort_by(f32::total_cmp);
        assert_eq!(rewards, vec![2.0, 3.0, 4.0]);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("r.safetensors");
        r.save(&p).unwrap();
        let mut back = Replay::new(3, 2, 1);
        back.load(&p).unwrap();
        assert_eq!(
            (back.obs.clone(), back.dones.clone(), back.pos, back.len),
            (r.obs.clone(), r.dones.clone(), r.pos, r.len)
        );
        let b = back.sample(4, &mut crate::rng::stream(0, "t", 0));
        assert_eq!(b.obs.rows, 4);
        assert!(b.rewards.iter().all(|&x| x >= 2.0));
    }
}
