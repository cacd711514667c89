//! The in-memory transition dataset that agents sample from.
//!
//! Built from a D4RL file the way HIQL/HILP/TempDATA build theirs (HIQL `src/d4rl_utils.py`, `src/gc_dataset.py`):
//! `d4rl.qlearning_dataset` pairs row i with row i + 1 and drops rows flagged `timeouts`, then a
//! trajectory ends wherever the next transition does not start where this one ended
//! (‖obs[i+1] − next_obs[i]‖ > 1e-6), and at the last transition. This one rule splits maze2d,
//! AntMaze and our own files alike, with or without a `timeouts` key.

use std::ops::Range;

use super::d4rl::D4rlFile;
use super::frames::Frames;
use super::matrix::Matrix;

/// Observation jump (L2) above which two consecutive transitions belong to different trajectories.
pub const DISCONTINUITY_EPS: f32 = 1e-6;

/// Transitions in struct-of-arrays form, with per-transition trajectory bounds.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    pub observations: Matrix,
    pub next_observations: Matrix,
    pub actions: Matrix,
    pub rewards: Vec<f32>,
    /// The file's `terminals` (kept for reward-based tasks; goal-conditioned agents ignore them).
    pub terminals: Vec<bool>,
    /// True on the last transition of each trajectory.
    pub dones: Vec<bool>,
    /// `infos/goal` of each transition, when the file has it.
    pub goals: Option<Matrix>,
    /// The rendered images of each transition's observations, when the file has `pixels`.
    pub frames: Option<Frames>,
    /// Index of each transition's trajectory in `trajectories`.
    traj_index: Vec<u32>,
    trajectories: Vec<Range<usize>>,
}

impl Dataset {
    /// Converts a file's rows into transitions and splits them into trajectories.
    pub fn from_d4rl(file: &D4rlFile) -> Dataset {
        let n = file.len();
        let timeout = |i: usize| file.timeouts.as_ref().is_some_and(|t| t[i]);
        let keep: Vec<usize> = (0..n.saturating_sub(1)).filter(|&i| !timeout(i)).collect();

        let obs_dim = file.observations.cols;
        let mut observations = Matrix::with_cols(obs_dim);
        let mut next_observations = Matrix::with_cols(obs_dim);
        let mut actions = Matrix::with_cols(file.actions.cols);
        let mut goals = file.goals.as_ref().map(|g| Matrix::with_cols(g.cols));
        let (mut rewards, mut terminals) = (
            Vec::with_capacity(keep.len()),
            Vec::with_capacity(keep.len()),
        );
        for &i in &keep {
            observations.push_row(file.observations.row(i));
            next_observations.push_row(file.observations.row(i + 1));
            actions.push_row(file.actions.row(i));
            rewards.push(file.rewards[i]);
            terminals.push(file.terminals[i]);
            if let (Some(out), Some(src)) = (goals.as_mut(), file.goals.as_ref()) {
                out.push_row(src.row(i));
            }
        }
        let m = keep.len();
        let dones: Vec<bool> = (0..m)
            .map(|i| {
                i + 1 == m
                    || l2(observations.row(i + 1), next_observations.row(i)) > DISCONTINUITY_EPS
            })
            .collect();
        let mut out = Dataset::assemble(
            observations,
            next_observations,
            actions,
            rewards,
            terminals,
            dones,
            goals,
        );
        out.frames = file.pixels.as_ref().map(|p| Frames {
            pixels: p.clone(),
            obs_rows: keep.iter().map(|&i| i as u32).collect(),
            next_rows: keep.iter().map(|&i| i as u32 + 1).collect(),
        });
        out
    }

    /// Builds a dataset from transitions whose trajectory ends are already known.
    pub fn assemble(
        observations: Matrix,
        next_observations: Matrix,
        actions: Matrix,
        rewards: Vec<f32>,
        terminals: Vec<bool>,
        dones: Vec<bool>,
        goals: Option<Matrix>,
    ) -> Dataset {
        let mut trajectories = Vec::new();
        let mut traj_index = Vec::with_capacity(dones.len());
        let mut start = 0;
        for (i, &done) in dones.iter().enumerate() {
            traj_index.push(trajectories.len() as u32);
            if done {
                trajectories.push(start..i + 1);
                start = i + 1;
            }
        }
        if start < dones.len() {
            trajectories.push(start..dones.len());
        }
        Dataset {
            observations,
            next_observations,
            actions,
            rewards,
            terminals,
            dones,
            goals,
            frames: None,
            traj_index,
            trajectories,
        }
    }

    /// HIQL's `get_dataset(filter_terminals=True)` (used for the kitchen): drops every transition
    /// flagged `terminals` and ends the trajectory on the transition before it. In a D4RL kitchen
    /// file the terminal row is a demo's last, and without `timeouts` its transition leads into
    /// the next demo.
    pub fn without_terminal_transitions(&self) -> Dataset {
        let n = self.len();
        let keep: Vec<usize> = (0..n).filter(|&i| !self.terminals[i]).collect();
        let pick = |m: &Matrix| {
            let mut out = Matrix::with_cols(m.cols);
            keep.iter().for_each(|&i| out.push_row(m.row(i)));
            out
        };
        let dones = keep
            .iter()
            .map(|&i| self.dones[i] || (i + 1 < n && self.terminals[i + 1]))
            .collect();
        let mut out = Dataset::assemble(
            pick(&self.observations),
            pick(&self.next_observations),
            pick(&self.actions),
            keep.iter().map(|&i| self.rewards[i]).collect(),
            vec![false; keep.len()],
            dones,
            self.goals.as_ref().map(pick),
        );
        out.frames = self.frames.as_ref().map(|f| f.pick(&keep));
        out
    }

    /// Keeps the first `cols` observation columns (the kitchen agents see `obs[:30]`).
    pub fn truncate_observations(&mut self, cols: usize) {
        for m in [&mut self.observations, &mut self.next_observations] {
            if cols < m.cols {
                let data = (0..m.rows)
                    .flat_map(|i| m.row(i)[..cols].to_vec())
                    .collect();
                *m = Matrix::new(m.rows, cols, data);
            }
        }
    }

    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.dones.len()
    }

    pub fn is_empty(&self) -> bool {
        self.dones.is_empty()
    }

    pub fn obs_dim(&self) -> usize {
        self.observations.cols
    }

    pub fn act_dim(&self) -> usize {
        self.actions.cols
    }

    /// The trajectories, as ranges of transition indices.
    pub fn trajectories(&self) -> &[Range<usize>] {
        &self.trajectories
    }

    /// The transition range of the trajectory that transition `i` belongs to.
    pub fn trajectory_of(&self, i: usize) -> Range<usize> {
        self.trajectories[self.traj_index[i] as usize].clone()
    }

    /// Index of the last transition of `i`'s trajectory (the furthest "future" goal for `i`).
    pub fn trajectory_end(&self, i: usize) -> usize {
        self.trajectory_of(i).end - 1
    }
}

fn l2(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f32>()
        .sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Nine rows with a large (but real) step 3→10 and a timeout flag on row 6 (12→20).
    fn file() -> D4rlFile {
        let xs = [0.0f32, 1.0, 2.0, 3.0, 10.0, 11.0, 12.0, 20.0, 21.0];
        let n = xs.len();
        D4rlFile {
            observations: Matrix::new(n, 1, xs.to_vec()),
            actions: Matrix::new(n, 1, vec![0.5; n]),
            rewards: vec![0.0; n],
            terminals: vec![false; n],
            timeouts: Some((0..n).map(|i| i == 6).collect()),
            ..Default::default()
        }
    }

    #[test]
    fn splits_on_discontinuities_and_drops_timeout_rows() {
        let d = Dataset::from_d4rl(&file());
        // Rows 0..7 give transitions 0→1 ... 7→8 except the timeout row 6 (12→20).
        assert_eq!(d.len(), 7);
        // A big step inside a transition is not a split; the dropped timeout row makes one.
        assert_eq!(d.next_observations.row(3), &[10.0]);
        assert_eq!(d.trajectories(), &[0..6, 6..7]);
        assert_eq!(d.trajectory_end(4), 5);
        assert_eq!(d.trajectory_of(6), 6..7);
        assert!(d.dones[5] && d.dones[6] && !d.dones[3] && !d.dones[0]);
    }

    #[test]
    fn filtering_terminals_drops_their_transitions_and_ends_the_one_before() {
        let mut f = file();
        f.timeouts = None;
        // Two "demos" 0..4 and 4..9 whose last rows are flagged terminal, D4RL-kitchen style.
        f.terminals = (0..9).map(|i| i == 3 || i == 8).collect();
        let d = Dataset::from_d4rl(&f).without_terminal_transitions();
        // Transitions 0..8 minus the terminal one 3→10 (row 8 pairs with nothing).
        assert_eq!(d.len(), 7);
        assert_eq!(d.trajectories(), &[0..3, 3..7]);
        assert_eq!(
            d.next_observations.row(2),
            &[3.0],
            "the demo's last kept transition ends at its terminal row"
        );
        assert_eq!(d.observations.row(3), &[10.0]);
        assert!(d.terminals.iter().all(|&t| !t));
    }

    #[test]
    fn truncating_observations_keeps_the_leading_columns() {
        let mut f = file();
        f.observations = Matrix::new(9, 2, (0..18).map(|v| v as f32).collect());
        let mut d = Dataset::from_d4rl(&f);
        d.truncate_observations(1);
        assert_eq!((d.observations.cols, d.next_observations.cols), (1, 1));
        assert_eq!(d.observations.row(1), &[2.0]);
        assert_eq!(d.next_observations.row(0), &[2.0]);
    }

    #[test]
    #[allow(clippy::single_range_in_vec_init)] // one trajectory: a slice of one range
    fn without_timeouts_rows_chain_into_one_trajectory() {
        let mut f = file();
        f.timeouts = None;
        let d = Dataset::from_d4rl(&f);
        assert_eq!(d.len(), 8);
        assert_eq!(d.trajectories(), &[0..8]);
        // Consecutive rows always chain, so without timeouts the file is one trajectory.
        assert!(d.dones[7] && d.dones.iter().filter(|&&x| x).count() == 1);
    }
}
