//! The maze layouts of D4RL (maze2d and AntMaze) and of AntMaze-Ultra (TAP / HIQL), as grids.
//! Source of every map: D4RL `d4rl/locomotion/maze_env.py` and `d4rl/pointmaze/maze_model.py`; the ultra maze from HIQL's `d4rl_ext`.

use super::maze::{Cell, Grid};

/// maze2d `U_MAZE` (rows are D4RL's `w`, columns its `h`).
pub const POINT_UMAZE: &str = "#####/#GOO#/###O#/#OOO#/#####";
/// maze2d `MEDIUM_MAZE`.
pub const POINT_MEDIUM: &str =
    "########/#OO##OO#/#OO#OOO#/##OOO###/#OO#OOO#/#O#OO#O#/#OOO#OG#/########";
/// maze2d `LARGE_MAZE`.
pub const POINT_LARGE: &str = "############/#OOOO#OOOOO#/#O##O#O#O#O#/#OOOOOO#OOO#/#O####O###O#/#OO#O#OOOOO#/##O#O#O#O###/#OO#OOO#OGO#/############";

/// AntMaze `U_MAZE` (= `U_MAZE_TEST`).
pub const ANT_UMAZE: &str = "#####/#R..#/###.#/#G..#/#####";
/// AntMaze `BIG_MAZE`, the data-generation map of antmaze-medium (three G cells).
pub const ANT_MEDIUM: &str =
    "########/#R.##..#/#..#..G#/##...###/#..#...#/#G#..#.#/#...#G.#/########";
/// AntMaze `HARDEST_MAZE`, the data-generation map of antmaze-large (seven G cells).
pub const ANT_LARGE: &str = "############/#R...#G....#/#.##.#.#.#.#/#....G.#..G#/#.####.###.#/#.G#.#.....#/##.#.#.#.###/#..#G.G#.G.#/############";
/// `ULTRA_MAZE`, the data-generation map of antmaze-ultra (21 G cells; the bottom border has gaps
/// at columns 7 and 9 exactly as the source has them).
pub const ANT_ULTRA: &str = "################/#R..G...#..G..G#/#.###G#.#G##.#.#/#.###.#G...#.#.#/#..G#.##.###G#.#/#G#...#G..G...G#/#...#G..#.###.##/#.#G###.#..G#.##/#G.....G#.#..G.#/##.##G#...####.#/##.#..#.#G....G#/#######.#.######";
/// `ULTRA_MAZE_TEST`: one G at (10, 14), bottom border closed.
pub const ANT_ULTRA_TEST: &str = "################/#R......#......#/#.###.#.#.##.#.#/#.###.#....#.#.#/#...#.##.###.#.#/#.#...#........#/#...#...#.###.##/#.#.###.#...#.##/#.......#.#....#/##.##.#...####.#/##.#..#.#.....G#/################";

/// A copy of `grid` whose only goal cell is `goal` (the other G cells become free): how D4RL's
/// `*_TEST` maps relate to the generation maps.
pub fn with_single_goal(grid: &Grid, goal: (usize, usize)) -> Grid {
    let text: String = (0..grid.rows())
        .map(|r| {
            (0..grid.cols())
                .map(|c| match grid.get(r as i64, c as i64) {
                    _ if (r, c) == goal => 'G',
                    Cell::Wall => '#',
                    Cell::Reset => 'R',
                    Cell::Free | Cell::Goal => '.',
                })
                .collect::<String>()
        })
        .collect::<Vec<_>>()
        .join("/");
    Grid::parse(&text).expect("invariant: a re-serialised grid parses")
}

/// Parses one of the constants above.
pub fn grid(text: &str) -> Grid {
    Grid::parse(text).expect("invariant: built-in maze layouts are valid")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn goal_counts_match_the_spec() {
        assert_eq!(grid(ANT_MEDIUM).goal_cells(), vec![(2, 6), (5, 1), (6, 5)]);
        assert_eq!(grid(ANT_LARGE).goal_cells().len(), 7);
        assert_eq!(grid(ANT_ULTRA).goal_cells().len(), 21);
        assert_eq!(grid(ANT_ULTRA_TEST).goal_cells(), vec![(10, 14)]);
        assert_eq!(grid(POINT_UMAZE).goal_cells(), vec![(1, 1)]);
        assert_eq!(grid(POINT_MEDIUM).goal_cells(), vec![(6, 6)]);
        assert_eq!(grid(POINT_LARGE).goal_cells(), vec![(7, 9)]);
    }

    #[test]
    fn test_maps_keep_the_walls() {
        let g = grid(ANT_LARGE);
        let t = with_single_goal(&g, (7, 9));
        assert_eq!(t.goal_cells(), vec![(7, 9)]);
        assert_eq!(t.open_cells(), g.open_cells());
        // The ultra test map is the generation map with the goals cleared and the border closed.
        let (u, ut) = (grid(ANT_ULTRA), grid(ANT_ULTRA_TEST));
        for r in 0..11 {
            for c in 0..16 {
                assert_eq!(
                    u.get(r, c).is_open(),
                    ut.get(r, c).is_open(),
                    "cell ({r},{c})"
                );
            }
        }
        // Every open cell of every maze is reachable from every other.
        for text in [
            ANT_UMAZE,
            ANT_MEDIUM,
            ANT_LARGE,
            ANT_ULTRA_TEST,
            POINT_UMAZE,
            POINT_MEDIUM,
            POINT_LARGE,
        ] {
            let g = grid(text);
            let open = g.open_cells();
            let d = g.bfs_distances(open[0]);
            assert!(
                open.iter().all(|&(r, c)| d[r * g.cols() + c].is_some()),
                "{text}"
            );
        }
    }
}
