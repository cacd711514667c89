//! Adam (optax defaults: β1 0.9, β2 0.999, ε 1e-8, no weight decay) with state that can be saved
//! and restored, so a resumed run continues exactly.

use std::collections::HashMap;
use std::path::Path;

use candle_core::{backprop::GradStore, Tensor, Var};

use super::inplace::{adam_apply, moment_update};

/// Adam's hyper-parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamConfig {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
}

impl Default for AdamConfig {
    fn default() -> Self {
        AdamConfig {
            lr: 3e-4,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        }
    }
}

/// One Adam optimiser over a fixed set of named parameters.
pub struct Adam {
    cfg: AdamConfig,
    params: Vec<(String, Var)>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    /// Steps taken so far (for bias correction).
    pub t: u64,
    /// Treat a parameter without gradient as having gradient 0 (its moments decay and it keeps
    /// moving on its old first moment), as one optax Adam over a whole parameter tree does.
    pub dense: bool,
}

impl Adam {
    pub fn new(params: Vec<(String, Var)>, cfg: AdamConfig) -> candle_core::Result<Adam> {
        let m = params
            .iter()
            .map(|(_, p)| p.as_tensor().zeros_like())
            .collect::<candle_core::Result<Vec<_>>>()?;
        // Separate buffers: the moments are updated in place.
        let v = params
            .iter()
            .map(|(_, p)| p.as_tensor().zeros_like())
            .collect::<candle_core::Result<Vec<_>>>()?;
        Ok(Adam {
            cfg,
            params,
            m,
            v,
            t: 0,
            dense: false,
        })
    }

    /// One update from the gradients of a loss. Parameters without a gradient (not used by the
    /// loss) are left alone, and so are their moments.
    pub fn step(&mut self, grads: &GradStore) -> candle_core::Result<()> {
        self.t += 1;
        let (b1, b2) = (self.cfg.beta1, self.cfg.beta2);
        let c1 = 1.0 - b1.powi(self.t as i32);
        let c2 = 1.0 - b2.powi(self.t as i32);
        let step = self.cfg.lr / c1;
        for (i, (_, p)) in self.params.iter().enumerate() {
            match grads.get(p.as_tensor()) {
                Some(g) => {
                    // In place: one pass per buffer, no allocation (the moments are never shared).
                    moment_update(&self.m[i], g, b1, false)?;
                    moment_update(&self.v[i], g, b2, true)?;
                }
                None if self.dense => {
                    self.m[i] = (&self.m[i] * b1)?;
                    self.v[i] = (&self.v[i] * b2)?;
                }
                None => continue,
            }
            adam_apply(
                p.as_tensor(),
                &self.m[i],
                &self.v[i],
                step,
                c2,
                self.cfg.eps,
            )?;
        }
        Ok(())
    }

    /// The moments and step count as named tensors (`m.NAME`, `v.NAME`, `t`).
    pub fn state(&self) -> candle_core::Result<HashMap<String, Tensor>> {
        let mut map = HashMap::new();
        for (i, (n, _)) in self.params.iter().enumerate() {
            map.insert(format!("m.{n}"), self.m[i].clone());
            map.insert(format!("v.{n}"), self.v[i].clone());
        }
        let device = self
            .m
            .first()
            .map(|t| t.device().clone())
            .unwrap_or(candle_core::Device::Cpu);
        // u64 does not fit f32 exactly past 2^24; store the count as two u32 halves.
        let t = [(self.t & 0xffff_ffff) as u32, (self.t >> 32) as u32];
        map.insert("t".into(), Tensor::new(&t, &device)?);
        Ok(map)
    }

    pub fn save(&self, path: &Path) -> candle_core::Result<()> {
        candle_core::safetensors::save(&self.state()?, path)
    }

    pub fn load_state(
        &mut self,
        map: &HashMap<String, Tensor>,
        source: &str,
    ) -> candle_core::Result<()> {
        let get = |k: &str| {
            map.get(k).ok_or_else(|| {
                candle_core::Error::Msg(format!("{source}: optimiser state lacks {k}"))
            })
        };
        for (i, (n, _)) in self.params.iter().enumerate() {
            self.m[i] = get(&format!("m.{n}"))?.clone();
            self.v[i] = get(&format!("v.{n}"))?.clone();
        }
        let t = get("t")?.to_vec1::<u32>()?;
        self.t = t[0] as u64 | ((t[1] as u64) << 32);
        Ok(())
    }

    pub fn load(&mut self, path: &Path) -> candle_core::Result<()> {
        let device = self
            .m
            .first()
            .map(|t| t.device().clone())
            .unwrap_or(candle_core::Device::Cpu);
        let map = candle_core::safetensors::load(path, &device)?;
        self.load_state(&map, &path.display().to_string())
    }
}
