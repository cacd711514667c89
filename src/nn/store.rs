//! Named parameters: creation with the reference initialisers, save/load, Polyak averaging.

use std::collections::HashMap;
use std::path::Path;

use candle_core::{DType, Device, Tensor, Var};
use rand::Rng as _;

use crate::rng::{self, Rng};

/// An ordered collection of named trainable tensors.
pub struct ParamStore {
    device: Device,
    params: Vec<(String, Var)>,
    rng: Rng,
}

impl ParamStore {
    /// An empty store whose initial values come from the named stream `init` of `seed`.
    pub fn new(device: Device, seed: u64) -> ParamStore {
        ParamStore {
            device,
            params: Vec::new(),
            rng: rng::stream(seed, "init", 0),
        }
    }

    pub fn device(&self) -> &Device {
        &self.device
    }

    /// All parameters, in creation order.
    pub fn params(&self) -> &[(String, Var)] {
        &self.params
    }

    /// The parameters whose name starts with `prefix.` (or equals `prefix`).
    pub fn params_under(&self, prefix: &str) -> Vec<(String, Var)> {
        self.params
            .iter()
            .filter(|(n, _)| n == prefix || n.starts_with(&format!("{prefix}.")))
            .cloned()
            .collect()
    }

    /// Number of scalar parameters.
    pub fn size(&self) -> usize {
        self.params.iter().map(|(_, v)| v.elem_count()).sum()
    }

    fn add(
        &mut self,
        name: &str,
        values: Vec<f32>,
        shape: &[usize],
    ) -> Result<Var, candle_core::Error> {
        assert!(
            !self.params.iter().any(|(n, _)| n == name),
            "invariant: parameter {name} is created once"
        );
        let var = Var::from_tensor(&Tensor::from_vec(values, shape, &self.device)?)?;
        self.params.push((name.to_string(), var.clone()));
        Ok(var)
    }

    /// A weight matrix (in, out) with variance-scaling init: uniform(±sqrt(3·scale/fan_avg)), the
    /// flax `variance_scaling(scale, "fan_avg", "uniform")` (scale 1 = Xavier-uniform).
    pub fn weight(
        &mut self,
        name: &str,
        fan_in: usize,
        fan_out: usize,
        scale: f64,
    ) -> Result<Var, candle_core::Error> {
        let limit = (3.0 * scale / ((fan_in + fan_out) as f64 / 2.0)).sqrt();
        let values = (0..fan_in * fan_out)
            .map(|_| self.rng.random_range(-limit..limit) as f32)
            .collect();
        self.add(name, values, &[fan_in, fan_out])
    }

    /// A weight matrix (in, out) with flax's default `lecun_normal` variance, 1/fan_in, drawn
    /// uniform (±sqrt(3/fan_in)): the init of the reference's convolutions and encoder Dense.
    pub fn fan_in_weight(
        &mut self,
        name: &str,
        fan_in: usize,
        fan_out: usize,
    ) -> Result<Var, candle_core::Error> {
        self.fan_in_matrix(name, fan_in, (fan_in, fan_out))
    }

    /// A `(rows, cols)` matrix with variance 1/fan_in, for kernels whose fan-in is not their row
    /// count (a transposed convolution's kernel is (C_in, k·k·C_out) with fan-in k·k·C_in).
    pub fn fan_in_matrix(
        &mut self,
        name: &str,
        fan_in: usize,
        (rows, cols): (usize, usize),
    ) -> Result<Var, candle_core::Error> {
        let limit = (3.0 / fan_in as f64).sqrt();
        let values = (0..rows * cols)
            .map(|_| self.rng.random_range(-limit..limit) as f32)
            .collect();
        self.add(name, values, &[rows, cols])
    }

    /// A vector filled with `value` (biases 0, LayerNorm scales 1, log-stds 0).
    pub fn constant(
        &mut self,
        name: &str,
        len: usize,
        value: f32,
    ) -> Result<Var, candle_core::Error> {
        self.add(name, vec![value; len], &[len])
    }

    /// Copies every parameter's current value into a new store of detached tensors, keyed by
    /// name (the target networks of the agents).
    pub fn snapshot(&self, prefix: &str) -> Result<HashMap<String, Tensor>, candle_core::Error> {
        self.params_under(prefix)
            .into_iter()
            .map(|(n, v)| Ok((n, v.as_tensor().copy()?.detach())))
            .collect()
    }

    /// The current values of the parameters under `prefix`, detached (no copy): for forward
    /// passes that must not record a graph, e.g. advantages used as constant weights.
    pub fn detached(&self, prefix: &str) -> HashMap<String, Tensor> {
        self.params_under(prefix)
            .into_iter()
            .map(|(n, v)| (n, v.as_detached_tensor()))
            .collect()
    }

    /// Saves every parameter to a safetensors file.
    pub fn save(&self, path: &Path) -> Result<(), candle_core::Error> {
        let map: HashMap<String, Tensor> = self
            .params
            .iter()
            .map(|(n, v)| (n.clone(), v.as_tensor().clone()))
            .collect();
        candle_core::safetensors::save(&map, path)
    }

    /// Loads values saved by [`ParamStore::save`] into the existing parameters; every parameter
    /// must be present with the same shape.
    pub fn load(&self, path: &Path) -> Result<(), candle_core::Error> {
        let map = candle_core::safetensors::load(path, &self.device)?;
        self.load_map(&map, &path.display().to_string())
    }

    /// Loads values from a name → tensor map.
    pub fn load_map(
        &self,
        map: &HashMap<String, Tensor>,
        source: &str,
    ) -> Result<(), candle_core::Error> {
        self.load_map_under(map, source, "")
    }

    /// Loads only the parameters under `prefix` (e.g. a deployed actor) from a safetensors file.
    pub fn load_under(&self, path: &Path, prefix: &str) -> Result<(), candle_core::Error> {
        let map = candle_core::safetensors::load(path, &self.device)?;
        self.load_map_under(&map, &path.display().to_string(), prefix)
    }

    /// Loads only the parameters under `prefix` from safetensors bytes (`source` names them in
    /// errors).
    pub fn load_bytes_under(
        &self,
        bytes: &[u8],
        source: &str,
        prefix: &str,
    ) -> Result<(), candle_core::Error> {
        let map = candle_core::safetensors::load_buffer(bytes, &self.device)?;
        self.load_map_under(&map, source, prefix)
    }

    fn load_map_under(
        &self,
        map: &HashMap<String, Tensor>,
        source: &str,
        prefix: &str,
    ) -> Result<(), candle_core::Error> {
        for (name, var) in self.params.iter().filter(|(n, _)| n.starts_with(prefix)) {
            let t = map.get(name).ok_or_else(|| {
                candle_core::Error::Msg(format!("{source}: missing parameter {name}"))
            })?;
            if t.dims() != var.dims() {
                return Err(candle_core::Error::Msg(format!(
                    "{source}: parameter {name} has shape {:?}, the network needs {:?}",
                    t.dims(),
                    var.dims()
                )));
            }
            let t = t.to_dtype(DType::F32)?;
            // A damaged or hostile file: NaN or inf weights would only show up as a diverged
            // update or a meaningless evaluation later.
            if let Some(bad) = t
                .flatten_all()?
                .to_vec1::<f32>()?
                .into_iter()
                .find(|v| !v.is_finite())
            {
                return Err(candle_core::Error::Msg(format!(
                    "{source}: parameter {name} holds {bad}"
                )));
            }
            var.set(&t)?;
        }
        Ok(())
    }
}

/// Overwrites every tensor of a target copy with the one saved under the same name at `path`.
pub fn load_targets(
    target: &mut HashMap<String, Tensor>,
    path: &Path,
    device: &Device,
) -> Result<(), candle_core::Error> {
    if target.is_empty() {
        return Ok(());
    }
    let saved = candle_core::safetensors::load(path, device)?;
    for (k, v) in target.iter_mut() {
        *v = saved
            .get(k)
            .ok_or_else(|| {
                candle_core::Error::Msg(format!("{}: target copy lacks {k}", path.display()))
            })?
            .clone();
    }
    Ok(())
}

/// `target ← τ·online + (1 − τ)·target` for every named target tensor.
pub fn polyak_update(
    target: &mut HashMap<String, Tensor>,
    online: &ParamStore,
    tau: f64,
) -> Result<(), candle_core::Error> {
    for (name, var) in online.params() {
        if let Some(t) = target.get_mut(name) {
            // Target copies own their storage (`snapshot` copies), so they update in place.
            super::inplace::polyak_in_place(t, var.as_tensor(), tau)?;
        }
    }
    Ok(())
}
