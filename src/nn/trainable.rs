//! A network set as one-optimiser agents keep it: the parameters, target copies of some of
//! them, and one Adam over all of them, saved and restored together.

use std::collections::HashMap;
use std::path::Path;

use candle_core::backprop::GradStore;
use candle_core::Tensor;

use super::{load_targets, polyak_update, Adam, AdamConfig, ParamStore};

/// Parameters, their target copies and their optimiser.
pub struct Trainable {
    pub store: ParamStore,
    /// Detached copies of the networks under the prefixes given at construction.
    pub target: HashMap<String, Tensor>,
    pub opt: Adam,
    optimizer_file: &'static str,
}

impl Trainable {
    /// One Adam at learning rate `lr` over every parameter of `store`, and targets that start as
    /// copies of the networks under `targets`.
    pub fn new<S: AsRef<str>>(
        store: ParamStore,
        targets: impl IntoIterator<Item = S>,
        lr: f64,
    ) -> candle_core::Result<Trainable> {
        let mut target = HashMap::new();
        for prefix in targets {
            target.extend(store.snapshot(prefix.as_ref())?);
        }
        let opt = Adam::new(
            store.params().to_vec(),
            AdamConfig {
                lr,
                ..Default::default()
            },
        )?;
        Ok(Trainable {
            store,
            target,
            opt,
            optimizer_file: "optimizer.safetensors",
        })
    }

    /// Saves the optimiser state under another name (the expert's checkpoints say `adam`).
    pub fn with_optimizer_file(mut self, name: &'static str) -> Trainable {
        self.optimizer_file = name;
        self
    }

    /// Moves the targets a fraction `tau` toward the current parameters.
    pub fn polyak(&mut self, tau: f64) -> candle_core::Result<()> {
        polyak_update(&mut self.target, &self.store, tau)
    }

    /// One Adam step on `grads`.
    pub fn step(&mut self, grads: &GradStore) -> candle_core::Result<()> {
        self.opt.step(grads)
    }

    /// Writes `params.safetensors`, `target.safetensors` and the optimiser's file into `dir`.
    pub fn save(&self, dir: &Path) -> candle_core::Result<()> {
        self.store.save(&dir.join("params.safetensors"))?;
        candle_core::safetensors::save(&self.target, dir.join("target.safetensors"))?;
        self.opt.save(&dir.join(self.optimizer_file))
    }

    /// Restores what [`Trainable::save`] wrote.
    pub fn load(&mut self, dir: &Path) -> candle_core::Result<()> {
        self.store.load(&dir.join("params.safetensors"))?;
        let device = self.store.device().clone();
        load_targets(&mut self.target, &dir.join("target.safetensors"), &device)?;
        self.opt.load(&dir.join(self.optimizer_file))
    }

    /// Parameters in all (targets and optimiser moments not counted).
    pub fn size(&self) -> usize {
        self.store.size()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::{Mlp, MlpConfig};
    use candle_core::Device;

    fn net(seed: u64) -> (Trainable, Mlp) {
        let mut store = ParamStore::new(Device::Cpu, seed);
        let mlp = Mlp::new(&mut store, "value", MlpConfig::layer_norm(3, &[4], 1)).unwrap();
        (Trainable::new(store, ["value"], 1e-2).unwrap(), mlp)
    }

    fn flat(t: &HashMap<String, Tensor>) -> Vec<f32> {
        let mut keys: Vec<_> = t.keys().collect();
        keys.sort();
        keys.iter()
            .flat_map(|k| t[*k].flatten_all().unwrap().to_vec1::<f32>().unwrap())
            .collect()
    }

    /// A step moves the parameters and a Polyak update moves the targets after them; what is
    /// saved is what another set, built differently, loads back.
    #[test]
    fn steps_move_parameters_and_targets_follow_and_reload() {
        let (mut t, mlp) = net(1);
        let x = Tensor::ones((2, 3), candle_core::DType::F32, &Device::Cpu).unwrap();
        let before = flat(&t.target);
        let loss = mlp.forward(&x).unwrap().sqr().unwrap().mean_all().unwrap();
        t.step(&loss.backward().unwrap()).unwrap();
        assert_eq!(flat(&t.target), before, "the step leaves the target alone");
        t.polyak(0.5).unwrap();
        let after = flat(&t.target);
        assert_ne!(after, before, "the Polyak update moves the target");

        let dir = tempfile::tempdir().unwrap();
        t.save(dir.path()).unwrap();
        let (mut other, _) = net(2);
        assert_ne!(flat(&other.target), after);
        other.load(dir.path()).unwrap();
        assert_eq!(flat(&other.target), after);
        assert_eq!(
            other.opt.state().unwrap().len(),
            t.opt.state().unwrap().len()
        );
        assert_eq!(other.size(), t.size());
        assert!(dir.path().join("optimizer.safetensors").is_file());
    }
}
