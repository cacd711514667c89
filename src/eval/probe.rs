//! How well a learned distance orders a maze: Spearman's rank correlation between an agent's
//! distance (TempDATA ‖φ(s) − φ(g)‖, GC-IQL −V(s, g)) and the maze's shortest-path distance,
//! over sample points of every open cell (states) and every open cell's centre (goals). 1 is a
//! distance that ranks every pair as the maze does; a distance that points the wrong way from
//! part of the maze (the failure the heatmap shows) scores well below it.

use serde::{Deserialize, Serialize};

use super::EvalError;
use crate::agents::Agent;
use crate::data::Matrix;
use crate::envs::MazeEnv;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DistanceProbe {
    /// Spearman ρ over every (state, goal) pair.
    pub spearman: f64,
    /// Spearman ρ per goal, averaged over goals: the order of states toward one goal, the
    /// part the policy's direction depends on.
    pub spearman_per_goal: f64,
    /// Goals whose own ρ is below 0.5: the learned distance misleads from much of the maze.
    pub goals_below_half: usize,
    pub goals: usize,
    pub states: usize,
    pub per_cell: usize,
}

/// Ranks with ties given their average rank (1-based).
pub fn ranks(xs: &[f64]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..xs.len()).collect();
    order.sort_by(|&a, &b| xs[a].total_cmp(&xs[b]));
    let mut r = vec![0.0; xs.len()];
    let mut i = 0;
    while i < order.len() {
        let mut j = i;
        while j + 1 < order.len() && xs[order[j + 1]] == xs[order[i]] {
            j += 1;
        }
        let avg = (i + j) as f64 / 2.0 + 1.0;
        for &k in &order[i..=j] {
            r[k] = avg;
        }
        i = j + 1;
    }
    r
}

/// Spearman's ρ: Pearson's correlation of the average ranks; NaN when either side is constant.
pub fn spearman(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len(), "spearman: paired samples");
    let (ra, rb) = (ranks(a), ranks(b));
    let n = a.len() as f64;
    let (ma, mb) = (ra.iter().sum::<f64>() / n, rb.iter().sum::<f64>() / n);
    let (mut cov, mut va, mut vb) = (0.0, 0.0, 0.0);
    for (x, y) in ra.iter().zip(&rb) {
        cov += (x - ma) * (y - mb);
        va += (x - ma) * (x - ma);
        vb += (y - mb) * (y - mb);
    }
    cov / (va * vb).sqrt()
}

/// Probes `agent`'s distance on `env`'s maze with `per_cell`² states per open cell; `None` for
/// an agent that learns no distance (GCBC). Observations are `reference` with x-y replaced, as
/// in the heatmap.
pub fn probe_distance(
    agent: &dyn Agent,
    env: &mut dyn MazeEnv,
    reference: &[f32],
    per_cell: usize,
) -> Result<Option<DistanceProbe>, EvalError> {
    if per_cell == 0 {
        return Err(EvalError::Usage("per_cell must be at least 1".into()));
    }
    let maze = env.maze().clone();
    let cells = maze.grid.open_cells();
    let size = maze.cell_size();
    // States: a per_cell × per_cell lattice inside each open cell.
    let mut states: Vec<([f64; 2], (usize, usize))> = Vec::new();
    for &cell in &cells {
        let c = maze.cell_center(cell);
        for i in 0..per_cell {
            for j in 0..per_cell {
                let off = |k: usize| ((k as f64 + 0.5) / per_cell as f64 - 0.5) * size;
                states.push(([c[0] + off(i), c[1] + off(j)], cell));
            }
        }
    }
    let (mut learned, mut truth) = (Vec::new(), Vec::new());
    let (mut per_goal, mut below) = (Vec::new(), 0);
    for &goal in &cells {
        env.set_goal_xy(maze.cell_center(goal))?;
        let goal_obs = env.goal_observation(Some(reference));
        let steps = maze.grid.bfs_distances(goal);
        let mut obs = Matrix::with_cols(reference.len());
        let mut goals = Matrix::with_cols(reference.len());
        let mut t = Vec::new();
        for (xy, cell) in &states {
            let Some(d) = steps[cell.0 * maze.grid.cols() + cell.1] else {
                continue;
            };
            let mut o = reference.to_vec();
            o[0] = xy[0] as f32;
            o[1] = xy[1] as f32;
            obs.push_row(&o);
            goals.push_row(&goal_obs);
            t.push(d as f64);
        }
        let distances = agent
            .distance(&obs, &goals)
            .map_err(|e| EvalError::Policy(e.to_string()))?;
        let Some(d) = distances else {
            return Ok(None);
        };
        let d: Vec<f64> = d.into_iter().map(f64::from).collect();
        let rho = spearman(&d, &t);
        if rho.is_finite() {
            per_goal.push(rho);
            below += (rho < 0.5) as usize;
        }
        learned.extend(d);
        truth.extend(t);
    }
    if per_goal.is_empty() {
        return Err(EvalError::Usage(
            "the maze has too few open cells to rank distances".into(),
        ));
    }
    Ok(Some(DistanceProbe {
        spearman: spearman(&learned, &truth),
        spearman_per_goal: per_goal.iter().sum::<f64>() / per_goal.len() as f64,
        goals_below_half: below,
        goals: per_goal.len(),
        states: states.len(),
        per_cell,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranks_average_ties() {
        assert_eq!(ranks(&[10.0, 20.0, 20.0, 5.0]), vec![2.0, 3.5, 3.5, 1.0]);
    }

    #[test]
    fn spearman_by_hand() {
        assert_eq!(spearman(&[1.0, 2.0, 3.0], &[10.0, 20.0, 30.0]), 1.0);
        assert_eq!(spearman(&[1.0, 2.0, 3.0], &[9.0, 4.0, 1.0]), -1.0);
        // Ranks (1 2 3 4) against (2 1 4 3): d² sums to 4 → 1 − 6·4 / (4·15) = 0.6.
        assert!((spearman(&[1.0, 2.0, 3.0, 4.0], &[2.0, 1.0, 4.0, 3.0]) - 0.6).abs() < 1e-12);
        // Monotone transforms do not change it.
        assert!((spearman(&[0.1, 0.5, 0.2, 9.0], &[1.0, 3.0, 2.0, 4.0]) - 1.0).abs() < 1e-12);
        assert!(spearman(&[1.0, 1.0], &[1.0, 2.0]).is_nan());
    }
}
