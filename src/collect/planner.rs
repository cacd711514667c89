//! D4RL maze2d's waypoint planner and PD controller (`d4rl/pointmaze/waypoint_controller.py`,
//! D4RL `d4rl/pointmaze/waypoint_controller.py`), rewritten from the description.
//!
//! Planning runs Q-iteration on the maze grid (moves noop / up / down / left / right, each
//! replaced by a random legal move with probability 0.2), rolls the greedy policy out to a
//! list of cells, and turns the cells into slightly jittered waypoints ending at the exact target.

use rand::Rng as _;

use crate::envs::Grid;
use crate::rng::Rng;

/// Controller constants from D4RL.
pub const P_GAIN: f64 = 10.0;
pub const D_GAIN: f64 = -1.0;
pub const SOLVE_THRESH: f64 = 0.1;
pub const VEL_THRESH: f64 = 0.1;
const Q_ITERATIONS: usize = 50;
const DISCOUNT: f64 = 0.99;
const MOVE_NOISE: f64 = 0.2;
const MAX_PLAN_STEPS: usize = 100;
/// Waypoints sit up to this far below the grid point in each axis.
const WAYPOINT_JITTER: f64 = 0.2;

/// Grid moves: noop, up, down, left, right in maze2d (row = x, col = y) coordinates.
const MOVES: [(i64, i64); 5] = [(0, 0), (-1, 0), (1, 0), (0, -1), (0, 1)];

/// Plans a cell path from `start` to `target` with noisy-transition Q-iteration and a greedy
/// rollout. The path excludes `start` and ends at `target` (empty if they coincide).
pub fn plan_cells(
    grid: &Grid,
    start: (usize, usize),
    target: (usize, usize),
) -> Vec<(usize, usize)> {
    let cols = grid.cols();
    let idx = |(r, c): (usize, usize)| r * cols + c;
    let open = grid.open_cells();
    let next_of = |cell: (usize, usize), m: (i64, i64)| -> (usize, usize) {
        let (r, c) = (cell.0 as i64 + m.0, cell.1 as i64 + m.1);
        if grid.get(r, c).is_open() {
            (r as usize, c as usize)
        } else {
            cell
        }
    };
    let mut value = vec![0.0f64; grid.rows() * cols];
    let mut q = vec![[0.0f64; 5]; grid.rows() * cols];
    for _ in 0..Q_ITERATIONS {
        for &cell in &open {
            // Legal moves from here, for the random-move branch of the transition model.
            let legal: Vec<(usize, usize)> = MOVES.iter().map(|&m| next_of(cell, m)).collect();
            let mean_random =
                legal.iter().map(|&n| value[idx(n)]).sum::<f64>() / legal.len() as f64;
            let reward = if cell == target { 1.0 } else { 0.0 };
            for (a, &n) in legal.iter().enumerate() {
                let expected = (1.0 - MOVE_NOISE) * value[idx(n)] + MOVE_NOISE * mean_random;
                q[idx(cell)][a] = reward + DISCOUNT * expected;
            }
        }
        for &cell in &open {
            value[idx(cell)] = q[idx(cell)]
                .iter()
                .cloned()
                .fold(f64::NEG_INFINITY, f64::max);
        }
    }
    let mut path = Vec::new();
    let mut cell = start;
    for _ in 0..MAX_PLAN_STEPS {
        if cell == target {
            break;
        }
        let qa = &q[idx(cell)];
        // Greedy move; ties go to the first best move, and noop only when nothing improves.
        let best = (1..5).fold(0, |b, a| if qa[a] > qa[b] + 1e-12 { a } else { b });
        let next = next_of(cell, MOVES[best]);
        if next == cell {
            break;
        }
        path.push(next);
        cell = next;
    }
    path
}

/// The PD waypoint follower of D4RL's maze2d collector.
pub struct WaypointController {
    grid: Grid,
    target: [f64; 2],
    target_cell: Option<(usize, usize)>,
    waypoints: Vec<[f64; 2]>,
    index: usize,
    prev_pos: Option<[f64; 2]>,
}

impl WaypointController {
    pub fn new(grid: Grid) -> WaypointController {
        WaypointController {
            grid,
            target: [0.0; 2],
            target_cell: None,
            waypoints: Vec::new(),
            index: 0,
            prev_pos: None,
        }
    }

    /// The waypoints of the current plan (the last one is the exact target).
    pub fn waypoints(&self) -> &[[f64; 2]] {
        &self.waypoints
    }

    /// Index of the waypoint being steered to.
    pub fn waypoint_index(&self) -> usize {
        self.index
    }

    /// Rounds a maze2d position to its grid cell (D4RL `gridify_state`).
    fn gridify(&self, xy: [f64; 2]) -> (usize, usize) {
        let r = xy[0].round().clamp(0.0, (self.grid.rows() - 1) as f64) as usize;
        let c = xy[1].round().clamp(0.0, (self.grid.cols() - 1) as f64) as usize;
        (r, c)
    }

    fn replan(&mut self, pos: [f64; 2], target: [f64; 2], rng: &mut Rng) {
        let cells = plan_cells(&self.grid, self.gridify(pos), self.gridify(target));
        let mut waypoints: Vec<[f64; 2]> = cells
            .iter()
            .take(cells.len().saturating_sub(1))
            .map(|&(r, c)| {
                [
                    r as f64 - rng.random::<f64>() * WAYPOINT_JITTER,
                    c as f64 - rng.random::<f64>() * WAYPOINT_JITTER,
                ]
            })
            .collect();
        waypoints.push(target);
        self.waypoints = waypoints;
        self.index = 0;
        self.target = target;
        self.target_cell = Some(self.gridify(target));
    }

    /// One control: the clipped PD action toward the current waypoint, and whether the task is
    /// solved (at the target and nearly still).
    pub fn action(
        &mut self,
        pos: [f64; 2],
        vel: [f64; 2],
        target: [f64; 2],
        rng: &mut Rng,
    ) -> ([f64; 2], bool) {
        if self.target_cell != Some(self.gridify(target)) || self.target != target {
            self.replan(pos, target, rng);
        }
        let moved = self.prev_pos.map_or(f64::INFINITY, |p| dist(p, pos));
        let solved = dist(pos, self.target) < SOLVE_THRESH && moved < VEL_THRESH;
        let waypoint = if solved {
            self.target
        } else {
            self.waypoints[self.index]
        };
        let mut action = [0.0; 2];
        for k in 0..2 {
            action[k] = (P_GAIN * (waypoint[k] - pos[k]) + D_GAIN * vel[k]).clamp(-1.0, 1.0);
        }
        if !solved
            && dist(pos, waypoint) < SOLVE_THRESH
            && moved < VEL_THRESH
            && self.index + 1 < self.waypoints.len()
        {
            self.index += 1;
        }
        self.prev_pos = Some(pos);
        (action, solved)
    }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::envs::layouts;

    #[test]
    fn planned_path_is_a_shortest_path_of_adjacent_cells() {
        let g = layouts::grid(layouts::POINT_LARGE);
        let (start, target) = ((1, 1), (7, 9));
        let path = plan_cells(&g, start, target);
        assert_eq!(path.last(), Some(&target));
        assert_eq!(path.len() as u32, g.path_length(start, target).unwrap());
        let mut prev = start;
        for &cell in &path {
            assert!(g.get(cell.0 as i64, cell.1 as i64).is_open());
            assert_eq!(
                prev.0.abs_diff(cell.0) + prev.1.abs_diff(cell.1),
                1,
                "{prev:?} -> {cell:?}"
            );
            prev = cell;
        }
        assert!(plan_cells(&g, target, target).is_empty());
    }
}
