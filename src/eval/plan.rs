//! Test-time planning for skill policies, as HILP proposes it (Park et al., "Foundation Policies
//! with Hilbert Representations", ICML 2024, "test-time planning"; `hilp_gcrl`'s
//! `goal_skill_planning`). The plain skill policy walks along w* = (phi(g) − phi(s)) / ‖·‖, a
//! straight line in phi's space; toward a far goal that line can cut through a wall of the maze.
//! Planning aims at a waypoint instead: among dataset states drawn at random, the `neighbours`
//! whose larger distance to the state and to the goal, max(‖phi(w) − phi(s)‖, ‖phi(w) − phi(g)‖),
//! is smallest, averaged in phi. Repeated `recursions` times toward the state, each step halves
//! the way, so the policy follows the first stretch of a path through states the data visited.
//!
//! The TempDATA paper and its code evaluate without planning; here it is an evaluation option
//! (`tempdata eval --plan`), never part of a run's own result.

use rand::Rng as _;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::{EvalError, Policy};
use crate::agents::{Agent, SkillPolicy};
use crate::data::{Dataset, Matrix};
use crate::rng;

/// How a plan is made: HILP's `planning_num_recursions`, `planning_num_states` and
/// `planning_num_knns`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PlanSettings {
    /// Midpoint refinements toward the state (HILP-Plan: 3).
    pub recursions: usize,
    /// Dataset states drawn, with replacement, as candidate waypoints (HILP: 50 000).
    pub states: usize,
    /// Candidates averaged into one waypoint (HILP: 50).
    pub neighbours: usize,
}

impl PlanSettings {
    /// HILP-Plan's settings with `recursions` refinements.
    pub fn hilp(recursions: usize) -> PlanSettings {
        PlanSettings {
            recursions,
            states: 50_000,
            neighbours: 50,
        }
    }

    /// Refuses settings that make no plan or one too large to hold.
    pub fn check(&self) -> Result<(), EvalError> {
        let bad = |what: String| Err(EvalError::Usage(format!("test-time planning: {what}")));
        if !(1..=MAX_RECURSIONS).contains(&self.recursions) {
            return bad(format!(
                "give 1 to {MAX_RECURSIONS} recursions, not {}",
                self.recursions
            ));
        }
        if !(1..=MAX_STATES).contains(&self.states) {
            return bad(format!(
                "give 1 to {MAX_STATES} candidate states, not {}",
                self.states
            ));
        }
        if !(1..=self.states).contains(&self.neighbours) {
            return bad(format!(
                "give 1 to {} neighbours (the candidate states), not {}",
                self.states, self.neighbours
            ));
        }
        Ok(())
    }
}

/// The most refinements: past about 10 a waypoint is the state's own neighbourhood.
pub const MAX_RECURSIONS: usize = 16;
/// The most candidate states (their phi are held in memory and scanned at every step).
pub const MAX_STATES: usize = 1_000_000;

/// Candidate waypoints in phi's space, and how to choose among them.
#[derive(Debug, Clone)]
pub struct Planner {
    settings: PlanSettings,
    /// phi of the candidate states, one row each.
    candidates: Matrix,
}

impl Planner {
    /// Draws `settings.states` dataset observations with the evaluation's `seed` and embeds them
    /// with the agent's phi. Refused for an agent without a skill policy, and for one that reads
    /// images (the candidates are the dataset's state vectors).
    pub fn for_agent(
        agent: &dyn Agent,
        data: &Dataset,
        settings: PlanSettings,
        seed: u64,
    ) -> Result<Planner, EvalError> {
        settings.check()?;
        let skills = agent.skill_policy().ok_or_else(no_skill_policy)?;
        if skills.reads_pixels() {
            return Err(EvalError::Usage(
                "test-time planning embeds the dataset's states, and this run's networks read images"
                    .into(),
            ));
        }
        let rows = data.observations.rows;
        if rows == 0 {
            return Err(EvalError::Usage(
                "test-time planning: the dataset has no states to plan through".into(),
            ));
        }
        let mut draw = rng::stream(seed, "plan-candidates", 0);
        let picks: Vec<usize> = (0..settings.states)
            .map(|_| draw.random_range(0..rows))
            .collect();
        let policy_error = |e: candle_core::Error| EvalError::Policy(e.to_string());
        let mut candidates: Option<Matrix> = None;
        for chunk in picks.chunks(4096) {
            let mut obs = Matrix::with_cols(data.observations.cols);
            for &i in chunk {
                obs.push_row(data.observations.row(i));
            }
            let phi = skills.embed(&obs).map_err(policy_error)?;
            match &mut candidates {
                None => candidates = Some(phi),
                Some(all) => (0..phi.rows).for_each(|r| all.push_row(phi.row(r))),
            }
        }
        Ok(Planner::new(
            settings,
            candidates.expect("at least one candidate state"),
        ))
    }

    /// A planner over given candidate embeddings (one row each).
    pub fn new(settings: PlanSettings, candidates: Matrix) -> Planner {
        Planner {
            settings,
            candidates,
        }
    }

    pub fn settings(&self) -> PlanSettings {
        self.settings
    }

    /// The waypoint of each row, in phi's space: starting from the goal's embedding, each of
    /// the `recursions` refinements takes the `neighbours` candidates with the smallest
    /// max(d(w, from), d(w, to)) and averages them into the new `to`. Ties go to the candidate
    /// drawn first, so the result does not depend on threads.
    ///
    /// # Shapes
    /// `from, to: (batch, skill_dim)` → `(batch, skill_dim)`.
    pub fn waypoints(&self, from: &Matrix, to: &Matrix) -> Matrix {
        let dim = from.cols;
        let rows: Vec<Vec<f32>> = (0..from.rows)
            .into_par_iter()
            .map(|r| self.waypoint(from.row(r), to.row(r)))
            .collect();
        Matrix::new(from.rows, dim, rows.concat())
    }

    fn waypoint(&self, from: &[f32], to: &[f32]) -> Vec<f32> {
        let c = &self.candidates;
        let squared =
            |a: &[f32], b: &[f32]| -> f32 { a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum() };
        // Squared distances order the candidates as the distances do.
        let to_state: Vec<f32> = (0..c.rows).map(|j| squared(c.row(j), from)).collect();
        let mut goal = to.to_vec();
        let k = self.settings.neighbours.min(c.rows);
        let mut order: Vec<usize> = (0..c.rows).collect();
        for _ in 0..self.settings.recursions {
            let key: Vec<f32> = (0..c.rows)
                .map(|j| to_state[j].max(squared(c.row(j), &goal)))
                .collect();
            let by_key = |a: &usize, b: &usize| key[*a].total_cmp(&key[*b]).then(a.cmp(b));
            if k < order.len() {
                order.select_nth_unstable_by(k - 1, by_key);
            }
            let mut nearest = order[..k].to_vec();
            nearest.sort_unstable();
            let mut mean = vec![0.0f64; goal.len()];
            for &j in &nearest {
                for (m, &v) in mean.iter_mut().zip(c.row(j)) {
                    *m += v as f64;
                }
            }
            goal = mean.iter().map(|m| (m / k as f64) as f32).collect();
        }
        goal
    }
}

/// The unit direction from each row of `from` to the same row of `to`: the skill toward it. A
/// floor under the norm keeps a goal at the state from giving NaN.
pub fn unit_directions(from: &Matrix, to: &Matrix) -> Matrix {
    let mut out = Vec::with_capacity(from.data.len());
    for r in 0..from.rows {
        let diff: Vec<f32> = to
            .row(r)
            .iter()
            .zip(from.row(r))
            .map(|(t, f)| t - f)
            .collect();
        let norm = diff.iter().map(|d| d * d).sum::<f32>().sqrt().max(1e-6);
        out.extend(diff.iter().map(|d| d / norm));
    }
    Matrix::new(from.rows, from.cols, out)
}

fn no_skill_policy() -> EvalError {
    EvalError::Usage(
        "test-time planning steers a skill policy (TempDATA with its skill policy, HILP); this run's agent has none"
            .into(),
    )
}

/// The agent as an evaluation policy: its own actions, or with a planner, its skill policy
/// aimed at each step's waypoint.
pub fn agent_policy<'a>(
    agent: &'a dyn Agent,
    plan: Option<&'a Planner>,
) -> Result<Box<Policy<'a>>, EvalError> {
    let Some(plan) = plan else {
        return Ok(Box::new(move |o: &Matrix, g: &Matrix| {
            agent.act(o, g).map_err(|e| e.to_string())
        }));
    };
    let skills: SkillPolicy<'a> = agent.skill_policy().ok_or_else(no_skill_policy)?;
    Ok(Box::new(move |o: &Matrix, g: &Matrix| {
        let e = |e: candle_core::Error| e.to_string();
        let from = skills.embed(o).map_err(e)?;
        let to = skills.embed(g).map_err(e)?;
        let way = plan.waypoints(&from, &to);
        skills
            .act_along(o, &unit_directions(&from, &way))
            .map_err(e)
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Candidates at x = 0, 1, ..., 16 on a line in a 2-dimensional phi.
    fn line() -> Matrix {
        let data = (0..=16).flat_map(|x| [x as f32, 0.0]).collect();
        Matrix::new(17, 2, data)
    }

    fn settings(recursions: usize, neighbours: usize) -> PlanSettings {
        PlanSettings {
            recursions,
            states: 17,
            neighbours,
        }
    }

    /// Each refinement halves the way from the state: 16 → 8 → 4 → 2.
    #[test]
    fn each_recursion_takes_the_midpoint_toward_the_state() {
        let from = Matrix::new(1, 2, vec![0.0, 0.0]);
        let to = Matrix::new(1, 2, vec![16.0, 0.0]);
        for (recursions, x) in [(1, 8.0), (2, 4.0), (3, 2.0)] {
            let way = Planner::new(settings(recursions, 1), line()).waypoints(&from, &to);
            assert_eq!(way.data, vec![x, 0.0], "{recursions} recursions");
        }
        // Three neighbours around the midpoint (7, 8 and 9) average to it.
        let way = Planner::new(settings(1, 3), line()).waypoints(&from, &to);
        assert_eq!(way.data, vec![8.0, 0.0]);
    }

    /// A waypoint lies among the data: off the line the plan comes back onto it, and rows
    /// are planned each on their own.
    #[test]
    fn waypoints_come_from_the_candidates_row_by_row() {
        let from = Matrix::new(2, 2, vec![0.0, 5.0, 16.0, 0.0]);
        let to = Matrix::new(2, 2, vec![16.0, 5.0, 0.0, 0.0]);
        let way = Planner::new(settings(1, 1), line()).waypoints(&from, &to);
        assert_eq!(way.data, vec![8.0, 0.0, 8.0, 0.0]);
        let dirs = unit_directions(&from, &way);
        let expect = [8.0 / 89f32.sqrt(), -5.0 / 89f32.sqrt(), -1.0, 0.0];
        for (d, e) in dirs.data.iter().zip(expect) {
            assert!((d - e).abs() < 1e-6, "{:?}", dirs.data);
        }
        // A goal at the state: a zero direction, not NaN.
        let same = unit_directions(&from, &from);
        assert!(same.data.iter().all(|v| *v == 0.0));
    }

    #[test]
    fn settings_out_of_range_are_refused_by_name() {
        let msg = |s: PlanSettings| s.check().unwrap_err().to_string();
        assert!(msg(PlanSettings::hilp(0)).contains("recursions, not 0"));
        let many = PlanSettings {
            neighbours: 60,
            states: 50,
            recursions: 3,
        };
        assert!(msg(many).contains("neighbours"));
        assert!(PlanSettings::hilp(3).check().is_ok());
    }
}
