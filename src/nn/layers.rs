//! Dense layers and the two MLP kinds of the reference code: plain ReLU MLPs (policies, dynamics)
//! and LayerNorm MLPs (Dense → GELU → LayerNorm; values, critics, phi, decoder).
//!
//! LayerNorm is written from differentiable primitives: candle's own `layer_norm` has no
//! backward pass, which would silently stop every gradient below it (candle-nn 0.11 `ops::layer_norm`).

use std::collections::HashMap;

use candle_core::{Tensor, Var, D};

use super::fused::bias_gelu_layer_norm;
use super::store::ParamStore;
use super::taped::{self, After, Buffers, LayerParams, Taped};

/// flax LayerNorm's epsilon.
const LN_EPS: f64 = 1e-6;

/// The hidden activation of an MLP.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    Relu,
    /// tanh-approximate GELU (flax `nn.gelu` default).
    Gelu,
    /// x·sigmoid(x), the activation of MBPO's and MOPO's dynamics ensembles.
    Swish,
}

/// `y = x·W + b`.
#[derive(Clone)]
pub struct Dense {
    pub name: String,
    weight: Var,
    bias: Var,
}

impl Dense {
    /// A layer with variance-scaling init (`scale` 1 = Xavier-uniform) and zero bias.
    pub fn new(
        store: &mut ParamStore,
        name: &str,
        input: usize,
        output: usize,
        scale: f64,
    ) -> candle_core::Result<Dense> {
        let weight = store.weight(&format!("{name}.weight"), input, output, scale)?;
        let bias = store.constant(&format!("{name}.bias"), output, 0.0)?;
        Ok(Dense {
            name: name.into(),
            weight,
            bias,
        })
    }

    /// A layer with flax's default init (variance 1/fan_in, [`ParamStore::fan_in_weight`]).
    pub fn new_fan_in(
        store: &mut ParamStore,
        name: &str,
        input: usize,
        output: usize,
    ) -> candle_core::Result<Dense> {
        let weight = store.fan_in_weight(&format!("{name}.weight"), input, output)?;
        let bias = store.constant(&format!("{name}.bias"), output, 0.0)?;
        Ok(Dense {
            name: name.into(),
            weight,
            bias,
        })
    }

    /// # Shapes
    /// `x: (batch, input)` → `(batch, output)`.
    pub fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        x.matmul(self.weight.as_tensor())?
            .broadcast_add(self.bias.as_tensor())
    }

    /// The layer with its parameters held constant: no graph.
    pub fn forward_frozen(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        x.detach()
            .matmul(&self.weight.as_detached_tensor())?
            .broadcast_add(&self.bias.as_detached_tensor())
    }

    /// `(x·W, b)`: the product and the bias apart, for kernels that add the bias themselves.
    pub fn product_and_bias(
        &self,
        x: &Tensor,
        params: Option<&HashMap<String, Tensor>>,
    ) -> candle_core::Result<(Tensor, Tensor)> {
        match params {
            Some(p) => Ok((
                x.matmul(lookup(p, &format!("{}.weight", self.name))?)?,
                lookup(p, &format!("{}.bias", self.name))?.clone(),
            )),
            None => Ok((
                x.matmul(self.weight.as_tensor())?,
                self.bias.as_tensor().clone(),
            )),
        }
    }

    /// The layer as the graph-free passes read it: a plain output layer after another network.
    fn as_output_layer(&self) -> candle_core::Result<LayerParams> {
        let (input, output) = self.weight.as_tensor().dims2()?;
        Ok(LayerParams {
            weight: self.weight.as_tensor().clone(),
            bias: self.bias.as_tensor().clone(),
            after: After::Nothing,
            input,
            output,
        })
    }

    /// The same layer with parameters taken from `params` (a target copy) by name.
    pub fn forward_with(
        &self,
        x: &Tensor,
        params: &HashMap<String, Tensor>,
    ) -> candle_core::Result<Tensor> {
        let w = lookup(params, &format!("{}.weight", self.name))?;
        let b = lookup(params, &format!("{}.bias", self.name))?;
        x.matmul(w)?.broadcast_add(b)
    }
}

fn lookup<'a>(params: &'a HashMap<String, Tensor>, name: &str) -> candle_core::Result<&'a Tensor> {
    params
        .get(name)
        .ok_or_else(|| candle_core::Error::Msg(format!("target copy lacks parameter {name}")))
}

/// LayerNorm over the last dimension with learned scale and bias.
///
/// # Shapes
/// `x: (batch, n)`, `scale, bias: (n)` → `(batch, n)`.
pub fn layer_norm(x: &Tensor, scale: &Tensor, bias: &Tensor) -> candle_core::Result<Tensor> {
    let mean = x.mean_keepdim(D::Minus1)?;
    let centred = x.broadcast_sub(&mean)?;
    let var = centred.sqr()?.mean_keepdim(D::Minus1)?;
    let normed = centred.broadcast_div(&(var + LN_EPS)?.sqrt()?)?;
    normed.broadcast_mul(scale)?.broadcast_add(bias)
}

/// Shape and kind of an MLP.
#[derive(Debug, Clone, PartialEq)]
pub struct MlpConfig {
    pub input: usize,
    /// Hidden widths followed by the output width, e.g. `[512, 512, 512, 32]`.
    pub widths: Vec<usize>,
    pub activation: Activation,
    /// LayerNorm after the activation of every hidden layer.
    pub layer_norm: bool,
    /// Also activate (and normalise) the last layer.
    pub activate_final: bool,
}

impl MlpConfig {
    /// The reference `LayerNormMLP`: GELU + LayerNorm, no final activation.
    pub fn layer_norm(input: usize, hidden: &[usize], output: usize) -> MlpConfig {
        MlpConfig {
            input,
            widths: [hidden, &[output]].concat(),
            activation: Activation::Gelu,
            layer_norm: true,
            activate_final: false,
        }
    }

    /// The reference plain `MLP` with ReLU; `activate_final` as the policy trunk uses it.
    pub fn relu(input: usize, widths: &[usize], activate_final: bool) -> MlpConfig {
        MlpConfig {
            input,
            widths: widths.to_vec(),
            activation: Activation::Relu,
            layer_norm: false,
            activate_final,
        }
    }
}

/// A multilayer perceptron.
#[derive(Clone)]
pub struct Mlp {
    pub name: String,
    cfg: MlpConfig,
    layers: Vec<Dense>,
    norms: Vec<Option<(Var, Var)>>,
    /// Scratch kept between steps by the graph-free passes ([`Mlp::forward_taped`]).
    buffers: Buffers,
}

impl Mlp {
    pub fn new(store: &mut ParamStore, name: &str, cfg: MlpConfig) -> candle_core::Result<Mlp> {
        let mut layers = Vec::new();
        let mut norms = Vec::new();
        let mut input = cfg.input;
        for (i, &w) in cfg.widths.iter().enumerate() {
            layers.push(Dense::new(
                store,
                &format!("{name}.layer{i}"),
                input,
                w,
                1.0,
            )?);
            let activated = i + 1 < cfg.widths.len() || cfg.activate_final;
            norms.push(if activated && cfg.layer_norm {
                Some((
                    store.constant(&format!("{name}.norm{i}.scale"), w, 1.0)?,
                    store.constant(&format!("{name}.norm{i}.bias"), w, 0.0)?,
                ))
            } else {
                None
            });
            input = w;
        }
        Ok(Mlp {
            name: name.into(),
            cfg,
            layers,
            norms,
            buffers: Buffers::default(),
        })
    }

    pub fn output_dim(&self) -> usize {
        *self
            .cfg
            .widths
            .last()
            .expect("invariant: an MLP has a layer")
    }

    fn run(
        &self,
        x: &Tensor,
        params: Option<&HashMap<String, Tensor>>,
    ) -> candle_core::Result<Tensor> {
        let mut h = x.clone();
        let n = self.layers.len();
        for (i, (layer, norm)) in self.layers.iter().zip(&self.norms).enumerate() {
            let activated = i + 1 < n || self.cfg.activate_final;
            // Dense bias, GELU and LayerNorm run as one fused kernel (forward and backward).
            if let (true, Activation::Gelu, Some((scale, beta))) =
                (activated, self.cfg.activation, norm)
            {
                let (product, bias) = layer.product_and_bias(&h, params)?;
                h = match params {
                    Some(p) => bias_gelu_layer_norm(
                        &product,
                        &bias,
                        lookup(p, &format!("{}.norm{i}.scale", self.name))?,
                        lookup(p, &format!("{}.norm{i}.bias", self.name))?,
                    )?,
                    None => {
                        bias_gelu_layer_norm(&product, &bias, scale.as_tensor(), beta.as_tensor())?
                    }
                };
                continue;
            }
            h = match params {
                Some(p) => layer.forward_with(&h, p)?,
                None => layer.forward(&h)?,
            };
            if activated {
                h = match self.cfg.activation {
                    Activation::Relu => h.relu()?,
                    Activation::Gelu => h.gelu()?,
                    Activation::Swish => h.silu()?,
                };
                if let Some((scale, bias)) = norm {
                    h = match params {
                        Some(p) => {
                            let s = lookup(p, &format!("{}.norm{i}.scale", self.name))?;
                            let b = lookup(p, &format!("{}.norm{i}.bias", self.name))?;
                            layer_norm(&h, s, b)?
                        }
                        None => layer_norm(&h, scale.as_tensor(), bias.as_tensor())?,
                    };
                }
            }
        }
        Ok(h)
    }

    /// The parameters as the graph-free passes read them (online, or a target copy's by name),
    /// or `None` when those passes do not cover this network. They cover the reference's two
    /// MLP kinds in f32 on the CPU: GELU + LayerNorm hidden layers with a plain output layer,
    /// and plain ReLU MLPs (output activated or not).
    fn layer_params(
        &self,
        x: &Tensor,
        params: Option<&HashMap<String, Tensor>>,
    ) -> candle_core::Result<Option<Vec<LayerParams>>> {
        let kind_covered = match self.cfg.activation {
            Activation::Gelu => self.cfg.layer_norm && !self.cfg.activate_final,
            Activation::Relu => !self.cfg.layer_norm,
            Activation::Swish => false,
        };
        let covered = kind_covered
            && x.device().is_cpu()
            && x.dtype() == candle_core::DType::F32
            && x.rank() == 2;
        if !covered {
            return Ok(None);
        }
        let get = |name: String, own: &Var| -> candle_core::Result<Tensor> {
            match params {
                Some(p) => lookup(p, &name).cloned(),
                None => Ok(own.as_tensor().clone()),
            }
        };
        let n = self.layers.len();
        let mut input = self.cfg.input;
        let mut out = Vec::with_capacity(n);
        for (i, (layer, norm)) in self.layers.iter().zip(&self.norms).enumerate() {
            let activated = i + 1 < n || self.cfg.activate_final;
            let after = match (activated, norm) {
                (false, _) => After::Nothing,
                (true, Some((scale, beta))) => After::GeluLayerNorm(
                    get(format!("{}.norm{i}.scale", self.name), scale)?,
                    get(format!("{}.norm{i}.bias", self.name), beta)?,
                ),
                (true, None) => After::Relu,
            };
            out.push(LayerParams {
                weight: get(format!("{}.weight", layer.name), &layer.weight)?,
                bias: get(format!("{}.bias", layer.name), &layer.bias)?,
                after,
                input,
                output: self.cfg.widths[i],
            });
            input = self.cfg.widths[i];
        }
        Ok(Some(out))
    }

    /// The forward pass outside candle's graph, its tape recorded in `taped` so that
    /// [`Taped::backward`] gives this network's parameters their gradients. An input that
    /// carries a graph (an encoder's output) gets its gradient too: the pass then joins the
    /// graph as one op. Networks the graph-free passes do not cover run through the graph.
    ///
    /// # Shapes
    /// `x: (batch, input)` → `(batch, output)`.
    pub fn forward_taped(&self, x: &Tensor, taped: &mut Taped) -> candle_core::Result<Tensor> {
        self.forward_taped_rows(x, usize::MAX, taped)
    }

    /// [`Mlp::forward_taped`] where rows from `grad_rows` on are held constant: the loss reads
    /// their outputs detached (a bootstrap target beside the rows it trains), so the backward
    /// leaves them out. [`Taped::backward`] fails if one of them receives a gradient.
    pub fn forward_taped_rows(
        &self,
        x: &Tensor,
        grad_rows: usize,
        taped: &mut Taped,
    ) -> candle_core::Result<Tensor> {
        match self.layer_params(x, None)? {
            Some(p) if !taped.uses_graph() => {
                taped::forward_taped(p, x, &self.buffers, taped, grad_rows)
            }
            _ => self.forward(x),
        }
    }

    /// [`Mlp::forward_taped`] followed by `head`, a plain Dense layer on this network's output,
    /// in the same pass: a Gaussian head's mean layer then stays out of candle's graph too, so
    /// the graph holds only the loss on the head's narrow output.
    ///
    /// # Shapes
    /// `x: (batch, input)` → `(batch, head output)`.
    pub fn forward_taped_then(
        &self,
        x: &Tensor,
        head: &Dense,
        taped: &mut Taped,
    ) -> candle_core::Result<Tensor> {
        match self.layer_params(x, None)? {
            Some(mut p) if !taped.uses_graph() => {
                p.push(head.as_output_layer()?);
                taped::forward_taped(p, x, &self.buffers, taped, usize::MAX)
            }
            _ => head.forward(&self.forward(x)?),
        }
    }

    /// [`Mlp::forward_frozen`] followed by `head` in the same graph-free pass.
    pub fn forward_frozen_then(&self, x: &Tensor, head: &Dense) -> candle_core::Result<Tensor> {
        match self.layer_params(x, None)? {
            Some(mut p) => {
                p.push(head.as_output_layer()?);
                taped::forward(p, &x.detach(), &self.buffers)
            }
            None => head.forward_frozen(&self.forward_frozen(x)?),
        }
    }

    /// The forward pass with the online parameters held constant: no graph, no gradient.
    ///
    /// # Shapes
    /// `x: (batch, input)` → `(batch, output)`.
    pub fn forward_frozen(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        match self.layer_params(x, None)? {
            Some(p) => taped::forward(p, &x.detach(), &self.buffers),
            None => Ok(self.forward(&x.detach())?.detach()),
        }
    }

    /// # Shapes
    /// `x: (batch, input)` → `(batch, output)`.
    pub fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        self.run(x, None)
    }

    /// Forward with the parameters of a target copy (same names), no gradient to the online net.
    pub fn forward_with(
        &self,
        x: &Tensor,
        params: &HashMap<String, Tensor>,
    ) -> candle_core::Result<Tensor> {
        // A copy's tensors carry no graph, so on data the graph-free pass computes the same
        // values. An input with a graph (SAC's actor loss reaches its action through the
        // critics' detached copies) keeps its gradient through the graph path.
        if x.track_op() {
            return self.run(x, Some(params));
        }
        match self.layer_params(x, Some(params))? {
            Some(p) => taped::forward(p, x, &self.buffers),
            None => self.run(x, Some(params)),
        }
    }
}

/// Which parameters a network's forward runs on: the one choice an agent makes per pass, so its
/// networks' code is written once for targets, frozen features and taped updates.
pub enum Params<'a> {
    /// A copy's, by name: a target, or the online values detached.
    Copy(&'a HashMap<String, Tensor>),
    /// The online parameters, held constant: no graph.
    Frozen,
    /// The online parameters, the backward taped.
    Online(&'a mut Taped),
}

impl Params<'_> {
    /// `mlp` on `x` with these parameters.
    pub fn forward(&mut self, mlp: &Mlp, x: &Tensor) -> candle_core::Result<Tensor> {
        match self {
            Params::Copy(p) => mlp.forward_with(x, p),
            Params::Frozen => mlp.forward_frozen(x),
            Params::Online(taped) => mlp.forward_taped(x, taped),
        }
    }

    /// The copy's parameters, if these are a copy's (for encoders, which take them by name).
    pub fn copy(&self) -> Option<&HashMap<String, Tensor>> {
        match self {
            Params::Copy(p) => Some(p),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    /// The kinds the graph-free passes cover, with odd widths: the LayerNorm MLP, and ReLU MLPs
    /// with and without an activated output.
    fn kinds() -> [MlpConfig; 3] {
        [
            MlpConfig::layer_norm(29, &[64, 48], 7),
            MlpConfig::relu(29, &[64, 48, 7], false),
            MlpConfig::relu(29, &[64, 48, 7], true),
        ]
    }

    /// A LayerNorm MLP with odd widths, its LayerNorm parameters moved off their initial 1 and 0.
    fn net() -> (ParamStore, Mlp) {
        net_of(kinds()[0].clone())
    }

    fn net_of(cfg: MlpConfig) -> (ParamStore, Mlp) {
        let mut store = ParamStore::new(Device::Cpu, 7);
        let mlp = Mlp::new(&mut store, "net", cfg).unwrap();
        for (name, var) in store.params() {
            if name.contains(".norm") {
                let n = var.as_tensor().elem_count();
                let shifted = Tensor::randn(0f32, 0.3, n, &Device::Cpu).unwrap();
                var.set(&(var.as_tensor() + shifted).unwrap()).unwrap();
            }
        }
        (store, mlp)
    }

    fn values(t: &Tensor) -> Vec<f32> {
        t.flatten_all().unwrap().to_vec1::<f32>().unwrap()
    }

    /// A loss that is not linear in the output, so the output gradient varies by element.
    fn loss(out: &Tensor, w: &Tensor) -> Tensor {
        ((out * w).unwrap().sum_all().unwrap() + out.sqr().unwrap().sum_all().unwrap()).unwrap()
    }

    #[test]
    fn taped_pass_gives_the_graph_values_and_gradients_bit_for_bit() {
        for cfg in kinds() {
            let (store, mlp) = net_of(cfg.clone());
            let x = Tensor::randn(0f32, 1.0, (300, 29), &Device::Cpu).unwrap();
            let w = Tensor::randn(0f32, 1.0, (300, 7), &Device::Cpu).unwrap();
            let graph_out = mlp.forward(&x).unwrap();
            let graph = loss(&graph_out, &w).backward().unwrap();
            let mut taped = Taped::default();
            let taped_out = mlp.forward_taped(&x, &mut taped).unwrap();
            assert!(taped_out.is_variable(), "{cfg:?}: ran the graph");
            assert_eq!(values(&taped_out), values(&graph_out), "{cfg:?}");
            assert_eq!(values(&mlp.forward_frozen(&x).unwrap()), values(&graph_out));
            let grads = taped.backward(&loss(&taped_out, &w)).unwrap();
            for (name, var) in store.params() {
                let g = values(graph.get(var.as_tensor()).unwrap());
                let t = values(grads.get(var.as_tensor()).unwrap());
                assert!(
                    g.iter().any(|v| v.abs() > 1e-4),
                    "{cfg:?} {name}: a zero gradient proves nothing"
                );
                assert_eq!(t, g, "{cfg:?} {name}");
            }
        }
    }

    /// The trained rows' loss (`w`'s rows, the first half of `x`) plus the held rows' outputs
    /// read detached: every parameter's gradient with the held rows left out of the backward is
    /// the full backward's, bit for bit, and larger than `nonzero` somewhere.
    fn held_rows_keep_the_bits(
        store: &ParamStore,
        mlp: &Mlp,
        x: &Tensor,
        w: &Tensor,
        nonzero: f32,
        label: &str,
    ) {
        let rows = w.dim(0).unwrap();
        let run = |grad_rows: usize| {
            let mut taped = Taped::default();
            let out = mlp.forward_taped_rows(x, grad_rows, &mut taped).unwrap();
            let held = out.narrow(0, rows, rows).unwrap().detach();
            let l = (loss(&out.narrow(0, 0, rows).unwrap(), w)
                + (held.sum_all().unwrap() * 0.5).unwrap())
            .unwrap();
            taped.backward(&l).unwrap()
        };
        let (all, part) = (run(usize::MAX), run(rows));
        for (name, var) in store.params() {
            let a = values(all.get(var.as_tensor()).unwrap());
            assert!(a.iter().any(|v| v.abs() > nonzero), "{label} {name}");
            assert_eq!(
                values(part.get(var.as_tensor()).unwrap()),
                a,
                "{label}: {name}"
            );
        }
    }

    /// Rows held constant (a bootstrap target read detached, stacked after the trained rows)
    /// leave the backward: the gradients are the full backward's, bit for bit, and a gradient
    /// that does reach such a row is an error, not a silently dropped term.
    #[test]
    fn rows_held_constant_leave_the_backward_without_changing_a_bit() {
        for cfg in kinds() {
            let (store, mlp) = net_of(cfg.clone());
            let x = Tensor::randn(0f32, 1.0, (512, 29), &Device::Cpu).unwrap();
            let w = Tensor::randn(0f32, 1.0, (256, 7), &Device::Cpu).unwrap();
            held_rows_keep_the_bits(&store, &mlp, &x, &w, 1e-4, &format!("{cfg:?}"));
            let mut taped = Taped::default();
            let out = mlp.forward_taped_rows(&x, 256, &mut taped).unwrap();
            let err = taped.backward(&out.sum_all().unwrap()).unwrap_err();
            assert!(
                err.to_string()
                    .contains("rows 256 to 512 are held constant"),
                "{err}"
            );
        }
    }

    /// The same at the presets' widths and policy batches (256 wide, 256 to 1024 trained rows
    /// over as many held), where the weight gradients' row sums are long enough for the GEMM to
    /// block them. (Row counts between the presets' can block 2B rows otherwise than B; there
    /// the bits may differ from the full backward's in the last place.)
    #[test]
    fn rows_held_constant_keep_the_bits_at_the_presets_sizes() {
        for (cfg, out_dim) in [
            (MlpConfig::layer_norm(29, &[256, 256], 33), 33),
            (MlpConfig::relu(29, &[256, 256, 1], false), 1),
        ] {
            let (store, mlp) = net_of(cfg.clone());
            for rows in [256, 512, 1024] {
                let x = Tensor::randn(0f32, 1.0, (2 * rows, 29), &Device::Cpu).unwrap();
                let w = Tensor::randn(0f32, 1.0, (rows, out_dim), &Device::Cpu).unwrap();
                held_rows_keep_the_bits(
                    &store,
                    &mlp,
                    &x,
                    &w,
                    1e-6,
                    &format!("{cfg:?} {rows} rows"),
                );
            }
        }
    }

    /// An input with a graph behind it (an encoder's output) gets its gradient: the taped pass
    /// joins the graph as one op, and gives the graph path's bits for the input and every
    /// parameter.
    #[test]
    fn an_input_inside_the_graph_gets_the_graph_paths_gradients() {
        for cfg in kinds() {
            let (store, mlp) = net_of(cfg.clone());
            let x = Var::from_tensor(&Tensor::randn(0f32, 1.0, (300, 29), &Device::Cpu).unwrap())
                .unwrap();
            // A graph in front of the network, as an encoder would be.
            let input = (x.as_tensor() * 1.5).unwrap();
            let w = Tensor::randn(0f32, 1.0, (300, 7), &Device::Cpu).unwrap();
            let graph = loss(&mlp.forward(&input).unwrap(), &w).backward().unwrap();
            let mut taped = Taped::default();
            let out = mlp.forward_taped(&input, &mut taped).unwrap();
            assert!(
                !out.is_variable(),
                "{cfg:?}: the output must stay in the graph"
            );
            let grads = taped.backward(&loss(&out, &w)).unwrap();
            let vars = store.params().iter().map(|(n, v)| (n.as_str(), v));
            for (name, var) in vars.chain([("input", &x)]) {
                let g = values(graph.get(var.as_tensor()).unwrap());
                let t = values(grads.get(var.as_tensor()).expect(name));
                assert!(
                    g.iter().any(|v| v.abs() > 1e-4),
                    "{cfg:?} {name}: zero gradient"
                );
                assert_eq!(t, g, "{cfg:?} {name}");
            }
        }
    }

    /// A copy's forward on an input with a graph passes the gradient on to the input.
    #[test]
    fn copy_forward_keeps_the_inputs_gradient() {
        let (store, mlp) = net();
        let copy = store.snapshot("net").unwrap();
        let x =
            Var::from_tensor(&Tensor::randn(0f32, 1.0, (20, 29), &Device::Cpu).unwrap()).unwrap();
        let out = mlp
            .forward_with(&(x.as_tensor() * 2.0).unwrap(), &copy)
            .unwrap();
        let grads = out.sqr().unwrap().sum_all().unwrap().backward().unwrap();
        let dx = values(grads.get(x.as_tensor()).expect("the input's gradient"));
        assert!(dx.iter().any(|v| v.abs() > 1e-6));
    }

    #[test]
    fn target_copy_forward_matches_the_graph_path() {
        let (store, mlp) = net();
        let target = store.snapshot("net").unwrap();
        let x = Tensor::randn(0f32, 1.0, (100, 29), &Device::Cpu).unwrap();
        assert_eq!(
            values(&mlp.forward_with(&x, &target).unwrap()),
            values(&mlp.run(&x, Some(&target)).unwrap())
        );
    }

    #[test]
    fn taped_gradients_do_not_depend_on_the_thread_count() {
        let (store, mlp) = net();
        let x = Tensor::randn(0f32, 1.0, (333, 29), &Device::Cpu).unwrap();
        let w = Tensor::randn(0f32, 1.0, (333, 7), &Device::Cpu).unwrap();
        let grads = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut taped = Taped::default();
                let out = mlp.forward_taped(&x, &mut taped).unwrap();
                let g = taped.backward(&loss(&out, &w)).unwrap();
                store
                    .params()
                    .iter()
                    .map(|(_, v)| values(g.get(v.as_tensor()).unwrap()))
                    .collect::<Vec<_>>()
            })
        };
        let one = grads(1);
        for threads in [2, 3] {
            assert_eq!(grads(threads), one, "{threads} threads");
        }
    }
}
