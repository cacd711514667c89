//! Network blocks: initialisation, gradients through LayerNorm MLPs, the Gaussian head, Adam
//! against hand-computed numbers, Polyak averaging, save/load.

use candle_core::{Device, Tensor};
use tempdata::nn::{
    polyak_update, Adam, AdamConfig, Dense, GaussianHead, Mlp, MlpConfig, ParamStore,
};

fn dev() -> Device {
    Device::Cpu
}

#[test]
fn adam_first_step_matches_hand_computation() {
    // p = 1, loss = 0.5·p·... with gradient 0.5: m = 0.05, v = 2.5e-4, m̂ = 0.5, v̂ = 0.25,
    // update = lr·0.5/(0.5 + 1e-8) = lr; with lr 0.1, p becomes 0.9.
    let mut store = ParamStore::new(dev(), 0);
    let p = store.constant("p", 1, 1.0).unwrap();
    let mut adam = Adam::new(
        store.params().to_vec(),
        AdamConfig {
            lr: 0.1,
            ..Default::default()
        },
    )
    .unwrap();
    let loss = (p.as_tensor() * 0.5).unwrap().sum_all().unwrap();
    adam.step(&loss.backward().unwrap()).unwrap();
    let v = p.as_tensor().to_vec1::<f32>().unwrap()[0];
    assert!((v - 0.9).abs() < 1e-6, "{v}");
    // Second step, same gradient: m = 0.095, v = 4.9975e-4; m̂ = 0.5, v̂ = 0.25 → again −0.1.
    let loss = (p.as_tensor() * 0.5).unwrap().sum_all().unwrap();
    adam.step(&loss.backward().unwrap()).unwrap();
    let v = p.as_tensor().to_vec1::<f32>().unwrap()[0];
    assert!((v - 0.8).abs() < 1e-5, "{v}");
}

#[test]
fn layer_norm_mlp_passes_gradient_to_its_first_layer() {
    let mut store = ParamStore::new(dev(), 1);
    let mlp = Mlp::new(&mut store, "net", MlpConfig::layer_norm(5, &[16, 16], 3)).unwrap();
    let x = Tensor::randn(0f32, 1.0, (8, 5), &dev()).unwrap();
    let loss = mlp.forward(&x).unwrap().sqr().unwrap().mean_all().unwrap();
    let grads = loss.backward().unwrap();
    for (name, var) in store.params() {
        let g = grads
            .get(var.as_tensor())
            .unwrap_or_else(|| panic!("{name} has no gradient"));
        let norm = g
            .sqr()
            .unwrap()
            .sum_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap();
        assert!(
            norm > 0.0 || name.contains("norm1"),
            "{name}: zero gradient"
        );
    }
    assert!(
        grads.get(store.params()[0].1.as_tensor()).is_some(),
        "first layer weight"
    );
}

#[test]
fn regression_converges_with_adam() {
    let mut store = ParamStore::new(dev(), 2);
    let mlp = Mlp::new(&mut store, "f", MlpConfig::layer_norm(1, &[32, 32], 1)).unwrap();
    let mut adam = Adam::new(
        store.params().to_vec(),
        AdamConfig {
            lr: 3e-3,
            ..Default::default()
        },
    )
    .unwrap();
    let xs: Vec<f32> = (0..64).map(|i| i as f32 / 32.0 - 1.0).collect();
    let ys: Vec<f32> = xs.iter().map(|x| (3.0 * x).sin()).collect();
    let x = Tensor::from_slice(&xs, (64, 1), &dev()).unwrap();
    let y = Tensor::from_slice(&ys, (64, 1), &dev()).unwrap();
    let mut first = None;
    let mut last = 0.0;
    for _ in 0..400 {
        let loss = (mlp.forward(&x).unwrap() - &y)
            .unwrap()
            .sqr()
            .unwrap()
            .mean_all()
            .unwrap();
        last = loss.to_scalar::<f32>().unwrap();
        first.get_or_insert(last);
        adam.step(&loss.backward().unwrap()).unwrap();
    }
    assert!(
        last < 0.02 && last < first.unwrap() / 10.0,
        "loss {} -> {last}",
        first.unwrap()
    );
}

#[test]
fn gaussian_log_prob_matches_the_closed_form() {
    let mut store = ParamStore::new(dev(), 3);
    let head = GaussianHead::new(&mut store, "pi", 3, &[8], 2, -5.0).unwrap();
    let x = Tensor::randn(0f32, 1.0, (4, 3), &dev()).unwrap();
    let y = Tensor::randn(0f32, 1.0, (4, 2), &dev()).unwrap();
    let lp = head.log_prob(&x, &y).unwrap().to_vec1::<f32>().unwrap();
    let mean = head.mean(&x).unwrap().to_vec2::<f32>().unwrap();
    let yv = y.to_vec2::<f32>().unwrap();
    for b in 0..4 {
        // log_std starts at 0: log N(y; μ, I) = −Σ (y − μ)²/2 − log(2π).
        let expect: f32 = -(0..2)
            .map(|k| (yv[b][k] - mean[b][k]).powi(2) / 2.0)
            .sum::<f32>()
            - (2.0 * std::f32::consts::PI).ln();
        assert!((lp[b] - expect).abs() < 1e-5, "{} vs {expect}", lp[b]);
    }
    // The mean layer starts small (init scale 1e-2).
    assert!(mean.iter().flatten().all(|m| m.abs() < 0.5));
}

#[test]
fn polyak_moves_targets_by_tau() {
    let mut store = ParamStore::new(dev(), 4);
    let _ = Dense::new(&mut store, "d", 2, 2, 1.0).unwrap();
    let mut target = store.snapshot("d").unwrap();
    let (name, w) = store.params()[0].clone();
    let before = target[&name].to_vec2::<f32>().unwrap();
    w.set(&(w.as_tensor() + 1.0).unwrap()).unwrap();
    polyak_update(&mut target, &store, 0.25).unwrap();
    let after = target[&name].to_vec2::<f32>().unwrap();
    for (a, b) in after.iter().flatten().zip(before.iter().flatten()) {
        assert!((a - (b + 0.25)).abs() < 1e-6);
    }
}

#[test]
fn save_and_load_restore_identical_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let mut a = ParamStore::new(dev(), 5);
    let net_a = Mlp::new(&mut a, "n", MlpConfig::layer_norm(3, &[8], 2)).unwrap();
    let mut b = ParamStore::new(dev(), 6);
    let net_b = Mlp::new(&mut b, "n", MlpConfig::layer_norm(3, &[8], 2)).unwrap();
    let x = Tensor::randn(0f32, 1.0, (5, 3), &dev()).unwrap();
    assert_ne!(
        net_a.forward(&x).unwrap().to_vec2::<f32>().unwrap(),
        net_b.forward(&x).unwrap().to_vec2::<f32>().unwrap()
    );
    a.save(&dir.path().join("p.safetensors")).unwrap();
    b.load(&dir.path().join("p.safetensors")).unwrap();
    assert_eq!(
        net_a.forward(&x).unwrap().to_vec2::<f32>().unwrap(),
        net_b.forward(&x).unwrap().to_vec2::<f32>().unwrap()
    );
    // A store of another shape is refused with the parameter's name.
    let mut c = ParamStore::new(dev(), 7);
    let _ = Mlp::new(&mut c, "n", MlpConfig::layer_norm(4, &[8], 2)).unwrap();
    let err = c
        .load(&dir.path().join("p.safetensors"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("n.layer0.weight"), "{err}");
}
