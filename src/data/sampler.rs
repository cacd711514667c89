//! Goal-conditioned batches with hindsight relabelling (TempDATA/HIQL `GCDataset`,
//! TempDATA `src/dataset_utils.py`), and uniform transition batches for the rollout buffer.
//!
//! For each sampled transition i the goal is, by the configured mix: i itself ("current"), a
//! state of the same trajectory a geometric number of steps ahead ("future", capped at the
//! trajectory's end), or any state of the dataset ("random"). `success` is 1 where the goal is
//! the state itself; agents turn it into reward −1 until the goal and a done mask there.

use rand::Rng as _;
use serde::{Deserialize, Serialize};

use super::dataset::Dataset;
use super::matrix::Matrix;
use crate::rng::Rng;

/// The relabelling mix.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GoalMix {
    /// Probability of the state itself as goal.
    pub p_currgoal: f64,
    /// Probability of a future state of the same trajectory.
    pub p_trajgoal: f64,
    /// Probability of a uniformly random dataset state (the remainder: 1 − curr − traj).
    pub p_randomgoal: f64,
    /// Discount of the geometric offset of future goals (mean offset 1/(1 − γ)).
    pub discount: f64,
}

impl GoalMix {
    /// The TempDATA notebook's and HILP's: 0 / 0.625 / 0.375.
    pub const TEMPDATA: GoalMix = GoalMix {
        p_currgoal: 0.0,
        p_trajgoal: 0.625,
        p_randomgoal: 0.375,
        discount: 0.99,
    };
    /// HIQL (and its GC-IQL / GCBC): 0.2 / 0.5 / 0.3.
    pub const HIQL: GoalMix = GoalMix {
        p_currgoal: 0.2,
        p_trajgoal: 0.5,
        p_randomgoal: 0.3,
        discount: 0.99,
    };
    /// The TempDATA paper's (appendix, "Procedures: Goal labeling"): 20% the state itself, 50%
    /// a future state, 30% a random state; HIQL's values.
    pub const PAPER: GoalMix = GoalMix::HIQL;

    /// Checks that the probabilities are valid and sum to one.
    pub fn validate(&self) -> Result<(), String> {
        let ps = [self.p_currgoal, self.p_trajgoal, self.p_randomgoal];
        if ps.iter().any(|p| !(0.0..=1.0).contains(p))
            || (ps.iter().sum::<f64>() - 1.0).abs() > 1e-6
        {
            return Err(format!("goal probabilities must be in [0, 1] and sum to 1, got current {} + trajectory {} + random {}", ps[0], ps[1], ps[2]));
        }
        if !(0.0..1.0).contains(&self.discount) {
            return Err(format!(
                "goal discount must be in [0, 1), got {}",
                self.discount
            ));
        }
        Ok(())
    }
}

/// A sampled batch: row b of every matrix belongs to transition `indices[b]`.
#[derive(Debug, Clone, PartialEq)]
pub struct GoalBatch {
    pub indices: Vec<usize>,
    pub observations: Matrix,
    pub next_observations: Matrix,
    pub actions: Matrix,
    /// Dataset index of each value goal.
    pub goal_indices: Vec<usize>,
    pub goals: Matrix,
    /// 1 where the goal is the state itself, else 0.
    pub success: Vec<f32>,
    /// Goals for the actor (HIQL's `high_goals`): a uniform future state of the trajectory, or a
    /// random state with probability `actor_p_randomgoal`.
    pub actor_goals: Matrix,
    /// Dataset index of each actor goal.
    pub actor_goal_indices: Vec<usize>,
    /// Whether each actor goal was the random draw (HIQL caps its waypoint differently then).
    pub actor_goal_random: Vec<bool>,
}

impl GoalBatch {
    /// Appends `other`'s rows. Its indices keep their own meaning: a batch drawn from two
    /// datasets (MOPO's data and model rollouts) indexes each half into its own.
    pub fn append(&mut self, other: GoalBatch) {
        self.indices.extend(other.indices);
        self.observations.extend(&other.observations);
        self.next_observations.extend(&other.next_observations);
        self.actions.extend(&other.actions);
        self.goal_indices.extend(other.goal_indices);
        self.goals.extend(&other.goals);
        self.success.extend(other.success);
        self.actor_goals.extend(&other.actor_goals);
        self.actor_goal_indices.extend(other.actor_goal_indices);
        self.actor_goal_random.extend(other.actor_goal_random);
    }
}

/// A goal for a rollout that starts at dataset row `i`, drawn as the actor's goals are: a
/// uniform later state of its trajectory, or with probability `p_random` a random state (the
/// model-based agents roll their goal-conditioned actors out toward these).
pub fn rollout_goal(data: &Dataset, i: usize, p_random: f64, rng: &mut Rng) -> usize {
    let last = data.trajectory_end(i);
    if rng.random::<f64>() < p_random {
        rng.random_range(0..data.len())
    } else {
        rng.random_range((i + 1).min(last)..=last)
    }
}

/// Draws a future offset k ≥ 1 with P(k) = γ^(k−1)(1 − γ) (HIQL `geom_sample`).
fn geometric_offset(rng: &mut Rng, discount: f64) -> usize {
    let u: f64 = rng.random();
    ((1.0 - u).ln() / discount.ln()).ceil().max(1.0) as usize
}

/// Samples a goal-conditioned batch.
pub fn sample_goal_batch(
    data: &Dataset,
    mix: &GoalMix,
    actor_p_randomgoal: f64,
    batch: usize,
    rng: &mut Rng,
) -> GoalBatch {
    let n = data.len();
    let d = data.obs_dim();
    let mut out = GoalBatch {
        indices: Vec::with_capacity(batch),
        observations: Matrix::with_cols(d),
        next_observations: Matrix::with_cols(d),
        actions: Matrix::with_cols(data.act_dim()),
        goal_indices: Vec::with_capacity(batch),
        goals: Matrix::with_cols(d),
        success: Vec::with_capacity(batch),
        actor_goals: Matrix::with_cols(d),
        actor_goal_indices: Vec::with_capacity(batch),
        actor_goal_random: Vec::with_capacity(batch),
    };
    let p_traj_given_not_curr = if mix.p_currgoal < 1.0 {
        mix.p_trajgoal / (1.0 - mix.p_currgoal)
    } else {
        0.0
    };
    for _ in 0..batch {
        let i = rng.random_range(0..n);
        let last = data.trajectory_end(i);
        let random_goal = rng.random_range(0..n);
        let future = (i + geometric_offset(rng, mix.discount)).min(last);
        let mut g = if rng.random::<f64>() < p_traj_given_not_curr {
            future
        } else {
            random_goal
        };
        if rng.random::<f64>() < mix.p_currgoal {
            g = i;
        }
        // Actor goal: uniform over [min(i + 1, last), last], or random.
        let lo = (i + 1).min(last);
        let uniform_future = lo + ((last - lo) as f64 * rng.random::<f64>()).round() as usize;
        let actor_random = rng.random_range(0..n);
        let ag_random = rng.random::<f64>() < actor_p_randomgoal;
        let ag = if ag_random {
            actor_random
        } else {
            uniform_future
        };

        out.indices.push(i);
        out.observations.push_row(data.observations.row(i));
        out.next_observations
            .push_row(data.next_observations.row(i));
        out.actions.push_row(data.actions.row(i));
        out.goal_indices.push(g);
        out.goals.push_row(data.observations.row(g));
        out.success.push((g == i) as u8 as f32);
        out.actor_goals.push_row(data.observations.row(ag));
        out.actor_goal_indices.push(ag);
        out.actor_goal_random.push(ag_random);
    }
    out
}

/// HIQL's waypoints for a batch (HIQL `src/gc_dataset.py`, `use_waypoints`): for each row, the
/// low-level goal `way_steps` ahead, capped at the trajectory's end, and the high-level target,
/// `way_steps` ahead but capped at the actor goal when that goal is a future state of the same
/// trajectory (a random goal caps at the trajectory's end only).
pub fn waypoint_indices(
    data: &Dataset,
    b: &GoalBatch,
    way_steps: usize,
) -> (Vec<usize>, Vec<usize>) {
    b.indices
        .iter()
        .zip(&b.actor_goal_indices)
        .zip(&b.actor_goal_random)
        .map(|((&i, &ag), &random)| {
            let low = (i + way_steps).min(data.trajectory_end(i));
            let high = if random { low } else { (i + way_steps).min(ag) };
            (low, high)
        })
        .unzip()
}

/// Plain (s, a, s') transitions: the rollout buffer's contents and its batches.
#[derive(Debug, Clone, PartialEq)]
pub struct Transitions {
    pub observations: Matrix,
    pub actions: Matrix,
    pub next_observations: Matrix,
}

impl Transitions {
    pub fn new(obs_dim: usize, act_dim: usize) -> Transitions {
        Transitions {
            observations: Matrix::with_cols(obs_dim),
            actions: Matrix::with_cols(act_dim),
            next_observations: Matrix::with_cols(obs_dim),
        }
    }

    pub fn len(&self) -> usize {
        self.observations.rows
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn push(&mut self, obs: &[f32], act: &[f32], next: &[f32]) {
        self.observations.push_row(obs);
        self.actions.push_row(act);
        self.next_observations.push_row(next);
    }

    pub fn extend(&mut self, other: &Transitions) {
        self.observations.extend(&other.observations);
        self.actions.extend(&other.actions);
        self.next_observations.extend(&other.next_observations);
    }

    /// `batch` rows drawn uniformly with replacement.
    pub fn sample(&self, batch: usize, rng: &mut Rng) -> Transitions {
        let mut out = Transitions::new(self.observations.cols, self.actions.cols);
        for _ in 0..batch {
            let i = rng.random_range(0..self.len());
            out.push(
                self.observations.row(i),
                self.actions.row(i),
                self.next_observations.row(i),
            );
        }
        out
    }

    /// The dataset's own transitions at the given indices.
    pub fn from_dataset(data: &Dataset, indices: &[usize]) -> Transitions {
        let mut out = Transitions::new(data.obs_dim(), data.act_dim());
        for &i in indices {
            out.push(
                data.observations.row(i),
                data.actions.row(i),
                data.next_observations.row(i),
            );
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng;

    /// 10 trajectories of 100 steps each; observation = [trajectory, step].
    fn data() -> Dataset {
        let (mut o, mut n, mut a) = (
            Matrix::with_cols(2),
            Matrix::with_cols(2),
            Matrix::with_cols(1),
        );
        let mut dones = Vec::new();
        for t in 0..10 {
            for s in 0..100 {
                o.push_row(&[t as f32, s as f32]);
                n.push_row(&[t as f32, s as f32 + 1.0]);
                a.push_row(&[0.0]);
                dones.push(s == 99);
            }
        }
        Dataset::assemble(o, n, a, vec![0.0; 1000], vec![false; 1000], dones, None)
    }

    #[test]
    fn mix_proportions_and_future_goals() {
        let d = data();
        let mut r = rng::stream(0, "test", 0);
        let b = sample_goal_batch(&d, &GoalMix::HIQL, 0.3, 20_000, &mut r);
        let (mut curr, mut future, mut other) = (0, 0, 0);
        for k in 0..b.indices.len() {
            let (i, g) = (b.indices[k], b.goal_indices[k]);
            assert_eq!(b.goals.row(k), d.observations.row(g));
            if g == i {
                curr += 1;
                assert_eq!(b.success[k], 1.0);
            } else if d.trajectory_of(i).contains(&g) && g > i {
                future += 1;
            } else {
                other += 1;
            }
            if g != i {
                assert_eq!(b.success[k], 0.0);
            }
        }
        let n = b.indices.len() as f64;
        // Current goals: 0.2 plus the random/trajectory draws that land on i itself (rare).
        assert!((curr as f64 / n - 0.2).abs() < 0.015, "current {curr}");
        // Random goals land in the same trajectory's future 1/10·(fraction ahead) of the time.
        assert!((future as f64 / n - 0.5).abs() < 0.04, "future {future}");
        assert!((other as f64 / n - 0.3).abs() < 0.04, "other {other}");
    }

    #[test]
    fn future_goals_are_later_in_the_same_trajectory_and_capped() {
        let d = data();
        let mut r = rng::stream(1, "test", 0);
        let mix = GoalMix {
            p_currgoal: 0.0,
            p_trajgoal: 1.0,
            p_randomgoal: 0.0,
            discount: 0.99,
        };
        let b = sample_goal_batch(&d, &mix, 0.0, 5_000, &mut r);
        let mut offsets = Vec::new();
        for k in 0..b.indices.len() {
            let (i, g) = (b.indices[k], b.goal_indices[k]);
            let traj = d.trajectory_of(i);
            assert!(
                traj.contains(&g) && g >= i,
                "goal {g} of {i} outside {traj:?}"
            );
            assert!(
                g > i || i == traj.end - 1,
                "a future goal is strictly later unless i is last"
            );
            let ag = b.actor_goals.row(k);
            assert_eq!(
                ag[0],
                d.observations.row(i)[0],
                "actor goal in the same trajectory"
            );
            assert!(ag[1] >= d.observations.row(i)[1]);
            if g < traj.end - 1 {
                offsets.push((g - i) as f64);
            }
        }
        // Uncapped offsets are geometric with mean 1/(1-0.99) = 100, truncated by the trajectory,
        // so their mean is well below 100 but far above 1.
        let mean = offsets.iter().sum::<f64>() / offsets.len() as f64;
        assert!(mean > 15.0 && mean < 60.0, "mean offset {mean}");
    }

    #[test]
    fn waypoints_are_way_steps_ahead_and_capped() {
        let d = data();
        let mut r = rng::stream(2, "test", 0);
        let b = sample_goal_batch(&d, &GoalMix::HIQL, 0.3, 10_000, &mut r);
        let (low, high) = waypoint_indices(&d, &b, 25);
        let mut random = 0;
        for k in 0..b.indices.len() {
            let (i, ag) = (b.indices[k], b.actor_goal_indices[k]);
            let end = d.trajectory_end(i);
            assert_eq!(low[k], (i + 25).min(end), "row {k}");
            assert!(d.trajectory_of(i).contains(&high[k]) && high[k] >= i);
            if b.actor_goal_random[k] {
                random += 1;
                assert_eq!(high[k], low[k]);
            } else {
                assert!(d.trajectory_of(i).contains(&ag) && ag >= i);
                assert_eq!(high[k], (i + 25).min(ag), "capped at the actor goal");
            }
        }
        let share = random as f64 / b.indices.len() as f64;
        assert!((share - 0.3).abs() < 0.02, "random share {share}");
    }

    /// Recording which actor goals were random draws no extra numbers: a seeded batch keeps the
    /// indices it had before (recorded from the sampler before the field existed).
    #[test]
    fn seeded_batches_are_unchanged_by_the_waypoint_bookkeeping() {
        let d = data();
        let b = sample_goal_batch(&d, &GoalMix::HIQL, 0.3, 3, &mut rng::stream(7, "batch", 11));
        assert_eq!(
            (
                b.indices.clone(),
                b.goal_indices.clone(),
                b.actor_goal_indices.clone()
            ),
            (vec![87, 95, 79], vec![925, 240, 79], vec![521, 97, 96])
        );
    }

    #[test]
    fn invalid_mixes_are_rejected() {
        assert!(GoalMix {
            p_currgoal: 0.5,
            p_trajgoal: 0.6,
            p_randomgoal: 0.0,
            discount: 0.99
        }
        .validate()
        .is_err());
        assert!(GoalMix {
            discount: 1.0,
            ..GoalMix::HIQL
        }
        .validate()
        .is_err());
        GoalMix::TEMPDATA.validate().unwrap();
    }
}
