//! The model-rollout buffer: every rollout as a short trajectory of a [`Dataset`], so that the
//! policy's goal relabelling (current, future-in-rollout and random goals) samples rollouts the
//! way it samples the data. Each transition's reward field holds its uncertainty u(s, a).
//! Additions are kept whole and the oldest is dropped first once the buffer is over capacity
//! (MOPO keeps its last few epochs of rollouts).

use std::path::Path;

use candle_core::{Device, Tensor};

use crate::data::{Dataset, Matrix};

pub struct ModelRollouts {
    obs_dim: usize,
    act_dim: usize,
    capacity: usize,
    /// Every transition kept, oldest addition first, each rollout's steps in order.
    data: Dataset,
    /// Transitions per addition, oldest first.
    additions: Vec<usize>,
    /// Mean uncertainty of the kept transitions (a metric of every update: kept, not summed).
    mean_uncertainty: f64,
}

/// One addition: rollouts of `length` steps each, laid out rollout by rollout.
pub struct Addition {
    pub observations: Matrix,
    pub actions: Matrix,
    pub next_observations: Matrix,
    /// u(s, a) per transition.
    pub uncertainty: Vec<f32>,
    pub length: usize,
}

fn empty(obs_dim: usize, act_dim: usize) -> Dataset {
    Dataset::assemble(
        Matrix::with_cols(obs_dim),
        Matrix::with_cols(obs_dim),
        Matrix::with_cols(act_dim),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        None,
    )
}

/// Rows `from..` of `m`.
fn tail(m: &Matrix, from: usize) -> Matrix {
    Matrix::new(m.rows - from, m.cols, m.data[from * m.cols..].to_vec())
}

impl ModelRollouts {
    pub fn new(obs_dim: usize, act_dim: usize, capacity: usize) -> ModelRollouts {
        ModelRollouts {
            obs_dim,
            act_dim,
            capacity,
            data: empty(obs_dim, act_dim),
            additions: Vec::new(),
            mean_uncertainty: 0.0,
        }
    }

    /// The rollouts as a dataset (rewards: the uncertainty of each transition).
    pub fn dataset(&self) -> &Dataset {
        &self.data
    }

    pub fn len(&self) -> usize {
        self.data.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Mean uncertainty of the kept transitions.
    pub fn mean_uncertainty(&self) -> f64 {
        self.mean_uncertainty
    }

    /// Replaces the contents and refreshes the cached mean.
    fn set(&mut self, data: Dataset, additions: Vec<usize>) {
        let r = &data.rewards;
        self.mean_uncertainty = r.iter().map(|&u| u as f64).sum::<f64>() / r.len().max(1) as f64;
        self.data = data;
        self.additions = additions;
    }

    /// Appends `add`, then drops the oldest additions while over capacity (never the newest).
    pub fn push(&mut self, add: Addition) {
        let n = add.observations.rows;
        let d = &self.data;
        let (mut obs, mut next, mut act) = (
            d.observations.clone(),
            d.next_observations.clone(),
            d.actions.clone(),
        );
        obs.extend(&add.observations);
        next.extend(&add.next_observations);
        act.extend(&add.actions);
        let mut rewards = d.rewards.clone();
        rewards.extend(&add.uncertainty);
        let mut dones = d.dones.clone();
        dones.extend((0..n).map(|i| (i + 1) % add.length == 0));
        let mut additions = std::mem::take(&mut self.additions);
        additions.push(n);
        let mut drop = 0;
        while additions.len() > 1 && obs.rows - drop > self.capacity {
            drop += additions.remove(0);
        }
        let data = Dataset::assemble(
            tail(&obs, drop),
            tail(&next, drop),
            tail(&act, drop),
            rewards[drop..].to_vec(),
            vec![false; obs.rows - drop],
            dones[drop..].to_vec(),
            None,
        );
        self.set(data, additions);
    }

    pub fn save(&self, path: &Path, device: &Device) -> candle_core::Result<()> {
        let d = &self.data;
        let m = |m: &Matrix| Tensor::from_slice(&m.data, (m.rows, m.cols), device);
        let v = |v: Vec<f32>| {
            let n = v.len();
            Tensor::from_vec(v, n, device)
        };
        let tensors = [
            ("observations", m(&d.observations)?),
            ("actions", m(&d.actions)?),
            ("next_observations", m(&d.next_observations)?),
            ("uncertainty", v(d.rewards.clone())?),
            (
                "dones",
                v(d.dones.iter().map(|&b| b as u8 as f32).collect())?,
            ),
            (
                "additions",
                v(self.additions.iter().map(|&n| n as f32).collect())?,
            ),
        ];
        candle_core::safetensors::save(&tensors.into_iter().collect(), path)
    }

    pub fn load(&mut self, path: &Path, device: &Device) -> candle_core::Result<()> {
        let t = candle_core::safetensors::load(path, device)?;
        let get = |k: &str| {
            t.get(k).ok_or_else(|| {
                candle_core::Error::Msg(format!("{}: no tensor `{k}`", path.display()))
            })
        };
        let matrix = |k: &str, cols: usize| -> candle_core::Result<Matrix> {
            let data = get(k)?.flatten_all()?.to_vec1::<f32>()?;
            if data.len() % cols.max(1) != 0 {
                return Err(candle_core::Error::Msg(format!(
                    "{}: `{k}` has {} values, not rows of {cols}",
                    path.display(),
                    data.len()
                )));
            }
            Ok(Matrix::new(data.len() / cols.max(1), cols, data))
        };
        let vector = |k: &str| get(k)?.to_vec1::<f32>();
        let obs = matrix("observations", self.obs_dim)?;
        let act = matrix("actions", self.act_dim)?;
        let next = matrix("next_observations", self.obs_dim)?;
        let (u, dones) = (vector("uncertainty")?, vector("dones")?);
        let additions: Vec<usize> = vector("additions")?.iter().map(|&n| n as usize).collect();
        let n = obs.rows;
        if [
            act.rows,
            next.rows,
            u.len(),
            dones.len(),
            additions.iter().sum(),
        ]
        .iter()
        .any(|&m| m != n)
        {
            return Err(candle_core::Error::Msg(format!(
                "{}: the rollout arrays disagree on their length",
                path.display()
            )));
        }
        let data = Dataset::assemble(
            obs,
            next,
            act,
            u,
            vec![false; n],
            dones.iter().map(|&d| d != 0.0).collect(),
            None,
        );
        self.set(data, additions);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn addition(rollouts: usize, length: usize, first: f32) -> Addition {
        let n = rollouts * length;
        let col = |off: f32| Matrix::new(n, 1, (0..n).map(|i| first + i as f32 + off).collect());
        Addition {
            observations: col(0.0),
            actions: col(0.5),
            next_observations: col(1.0),
            uncertainty: (0..n).map(|i| i as f32).collect(),
            length,
        }
    }

    #[test]
    fn rollouts_are_trajectories_and_the_oldest_addition_goes_first() {
        let mut b = ModelRollouts::new(1, 1, 10);
        b.push(addition(2, 3, 0.0));
        assert_eq!(b.dataset().trajectories(), [0..3, 3..6]);
        b.push(addition(2, 3, 100.0));
        // 12 rows > 10: the first addition is dropped whole.
        assert_eq!(b.len(), 6);
        assert_eq!(b.dataset().observations.row(0), [100.0]);
        assert_eq!(b.dataset().trajectory_end(4), 5);
        // One addition larger than the capacity is kept.
        b.push(addition(4, 3, 200.0));
        assert_eq!(b.len(), 12);
        assert_eq!(b.dataset().observations.row(0), [200.0]);
    }

    #[test]
    fn save_and_load_give_back_the_same_buffer() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.safetensors");
        let mut b = ModelRollouts::new(1, 1, 100);
        b.push(addition(2, 2, 0.0));
        b.push(addition(1, 2, 10.0));
        b.save(&path, &Device::Cpu).unwrap();
        let mut c = ModelRollouts::new(1, 1, 100);
        c.load(&path, &Device::Cpu).unwrap();
        assert_eq!(c.additions, b.additions);
        assert_eq!(c.dataset().observations, b.dataset().observations);
        assert_eq!(c.dataset().dones, b.dataset().dones);
        assert_eq!(c.dataset().rewards, b.dataset().rewards);
        assert_eq!(c.dataset().trajectories(), b.dataset().trajectories());
    }
}
