//! What the `bench` commands time on: synthetic datasets whose contents do not change an
//! update's cost, and the phase-by-phase update rate of an agent on them.

use std::time::Instant;

use rand::Rng as _;

use tempdata::rng;

/// Random-walk trajectories of 500 steps, `trajectories` of them: what a batch costs does not
/// depend on what the rows hold.
pub(super) fn synthetic_dataset(
    obs_dim: usize,
    act_dim: usize,
    trajectories: usize,
) -> tempdata::data::Dataset {
    use tempdata::data::{Dataset, Matrix};
    let mut r = rng::stream(0, "bench-data", 0);
    let (mut o, mut n, mut a) = (
        Matrix::with_cols(obs_dim),
        Matrix::with_cols(obs_dim),
        Matrix::with_cols(act_dim),
    );
    let mut dones = Vec::new();
    for _ in 0..trajectories {
        let mut s: Vec<f32> = (0..obs_dim).map(|_| r.random_range(-1.0..1.0)).collect();
        for t in 0..500 {
            let next: Vec<f32> = s.iter().map(|x| x + r.random_range(-0.05..0.05)).collect();
            o.push_row(&s);
            n.push_row(&next);
            a.push_row(
                &(0..act_dim)
                    .map(|_| r.random_range(-1.0..1.0))
                    .collect::<Vec<f32>>(),
            );
            dones.push(t == 499);
            s = next;
        }
    }
    let len = dones.len();
    Dataset::assemble(o, n, a, vec![0.0; len], vec![false; len], dones, None)
}

/// `data` with a 64×64×3 noise image per row; a transition's next image is the next row's
/// (its own at a trajectory's end). What the images show does not change an update's cost.
pub(super) fn with_synthetic_pixels(mut data: tempdata::data::Dataset) -> tempdata::data::Dataset {
    use rand::RngCore as _;
    use tempdata::data::{Frames, Pixels};
    let rows = data.len();
    let mut bytes = vec![0u8; rows * 64 * 64 * 3];
    rng::stream(0, "bench-pixels", 0).fill_bytes(&mut bytes);
    data.frames = Some(Frames {
        pixels: std::sync::Arc::new(Pixels {
            rows,
            height: 64,
            width: 64,
            data: bytes,
        }),
        obs_rows: (0..rows as u32).collect(),
        next_rows: (0..rows)
            .map(|i| {
                if data.dones[i] {
                    i as u32
                } else {
                    i as u32 + 1
                }
            })
            .collect(),
    });
    data
}

/// Updates per second of each phase of `cfg`'s agent that `timed` selects, `updates` timed
/// updates each after two warm-up updates; the other phases run their warm-up only. Rollouts
/// are left out for TempDATA (`tempdata bench loop` times them); MOPO's first addition falls in
/// its policy phase's warm-up, and with more than `mopo.rollout_every` updates its later ones are
/// timed with the phase, as training runs them.
pub(super) fn phase_rates(
    cfg: &tempdata::agents::TrainConfig,
    data: std::sync::Arc<tempdata::data::Dataset>,
    updates: u64,
    timed: &dyn Fn(&str) -> bool,
) -> anyhow::Result<Vec<(&'static str, f64)>> {
    let mut cfg = cfg.clone();
    let steps = |phase: &str| if timed(phase) { updates + 2 } else { 2 };
    cfg.tempdata.repr_steps = steps("repr");
    cfg.tempdata.model_steps = steps("model");
    cfg.mopo.model_steps = steps("model");
    cfg.tempdata.rollout_fraction = 0.0;
    cfg.steps = steps("policy");
    let mut agent = tempdata::agents::build(&cfg, data, &candle_core::Device::Cpu)?;
    let mut rates = Vec::new();
    let mut step = 0;
    while step < agent.total_steps() {
        let phase = agent.phase(step);
        let end = (step..agent.total_steps())
            .find(|&s| agent.phase(s) != phase)
            .unwrap_or(agent.total_steps());
        for s in step..step + 2 {
            agent.train_step(s)?;
        }
        // As a training run's steps between two log lines.
        let t = Instant::now();
        for s in step + 2..end {
            agent.train_step_unlogged(s)?;
        }
        if timed(phase) {
            rates.push((phase, (end - step - 2) as f64 / t.elapsed().as_secs_f64()));
        }
        step = end;
    }
    Ok(rates)
}
