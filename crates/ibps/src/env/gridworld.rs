//! The grid world of the paper's section 3.2 (docs/algorithm.md §8).
//!
//! 5 x 5 cells, state `row * 5 + col` with row 0 at the top; start in the centre (12); goal the
//! upper-right cell (4). Actions up, down, left, right, stay. A move succeeds with probability 1/2
//! and otherwise leaves the robot in place; a move into a wall leaves it in place. Features are
//! one-hot per cell. The paper shows its true utility only as a picture; this project uses
//! `w*(s) ~ 2^{-d(s)}`, `d(s)` the Manhattan distance from `s` to the goal, unit-normalised.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::mdp::{Layout, Mdp};

/// A rectangular grid world with a goal cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridWorld {
    /// Rows.
    pub rows: usize,
    /// Columns.
    pub cols: usize,
    /// Start cell `(row, col)`.
    pub start: (usize, usize),
    /// Goal cell `(row, col)`.
    pub goal: (usize, usize),
    /// Probability that a move succeeds.
    pub success: f64,
}

/// The most cells [`GridWorld::build_nearness`] describes (a 20 x 20 grid): its features are
/// `cells^2` numbers, and `D = cells` is what the particles must cover.
pub const NEARNESS_MAX_CELLS: usize = 400;

/// Action names, in index order.
pub const ACTIONS: [&str; 5] = ["up", "down", "left", "right", "stay"];

impl GridWorld {
    /// The paper's 5 x 5 world.
    pub fn paper() -> Self {
        GridWorld {
            rows: 5,
            cols: 5,
            start: (2, 2),
            goal: (0, 4),
            success: 0.5,
        }
    }

    /// The state index of a cell.
    pub fn state(&self, row: usize, col: usize) -> usize {
        row * self.cols + col
    }

    /// The goal's state index.
    pub fn goal_state(&self) -> usize {
        self.state(self.goal.0, self.goal.1)
    }

    /// Builds the MDP.
    ///
    /// # Errors
    /// [`Error::Config`] for an empty grid, more than [`crate::mdp::MAX_STATES`] cells, cells
    /// outside it or a success probability outside `[0, 1]`.
    pub fn build(&self) -> Result<Mdp> {
        let (r, c) = (self.rows, self.cols);
        let inside = |(a, b): (usize, usize)| a < r && b < c;
        if r == 0
            || c == 0
            || !inside(self.start)
            || !inside(self.goal)
            || !(0.0..=1.0).contains(&self.success)
            || r.saturating_mul(c) > crate::mdp::MAX_STATES
        {
            return Err(Error::Config {
                name: "gridworld",
                message: format!("invalid grid world {self:?}"),
            });
        }
        let mut transitions = Vec::with_capacity(r * c);
        for row in 0..r {
            for col in 0..c {
                let s = self.state(row, col);
                let targets = [
                    (row > 0).then(|| self.state(row - 1, col)),
                    (row + 1 < r).then(|| self.state(row + 1, col)),
                    (col > 0).then(|| self.state(row, col - 1)),
                    (col + 1 < c).then(|| self.state(row, col + 1)),
                ];
                let mut rows: Vec<Vec<(usize, f64)>> = targets
                    .iter()
                    .map(|t| match t {
                        Some(t) => vec![(*t, self.success), (s, 1.0 - self.success)],
                        None => vec![(s, 1.0)],
                    })
                    .collect();
                rows.push(vec![(s, 1.0)]);
                transitions.push(rows);
            }
        }
        let cells = (0..r * c).map(|s| (s / c, s % c)).collect();
        Mdp::new(
            r * c,
            5,
            &transitions,
            &[(self.state(self.start.0, self.start.1), 1.0)],
        )?
        .with_name(format!("gridworld-{r}x{c}"))
        .with_names(
            Some(
                (0..r * c)
                    .map(|s| format!("({}, {})", s / c, s % c))
                    .collect(),
            ),
            Some(ACTIONS.iter().map(|a| a.to_string()).collect()),
        )?
        .with_layout(Layout {
            rows: r,
            cols: c,
            cells,
        })
    }

    /// The true utility used for the paper's study: `w*(s) ~ 2^{-d(s)}`, unit-normalised.
    pub fn true_utility(&self) -> Vec<f64> {
        let w: Vec<f64> = (0..self.rows * self.cols)
            .map(|s| {
                let d =
                    (s / self.cols).abs_diff(self.goal.0) + (s % self.cols).abs_diff(self.goal.1);
                0.5f64.powi(d as i32)
            })
            .collect();
        let n = crate::sphere::norm(&w);
        w.into_iter().map(|x| x / n).collect()
    }

    /// A `size x size` world with the paper's dynamics: start in the centre cell, goal in the
    /// upper-right corner (`GridWorld::square(5)` is [`GridWorld::paper`]).
    pub fn square(size: usize) -> Self {
        GridWorld {
            rows: size,
            cols: size,
            start: (size / 2, size / 2),
            goal: (0, size.saturating_sub(1)),
            success: 0.5,
        }
    }

    /// The tile of each cell for a `tiles x tiles` tiling: cell `(r, c)` lies in tile
    /// `(r * tiles / rows) * tiles + c * tiles / cols`, so tiles differ in size by at most one
    /// row or column.
    ///
    /// # Errors
    /// [`Error::Config`] when `tiles` is 0 or larger than a side of the grid.
    pub fn tile_of_cells(&self, tiles: usize) -> Result<Vec<usize>> {
        if tiles == 0 || tiles > self.rows || tiles > self.cols {
            return Err(Error::Config {
                name: "tiles",
                message: format!(
                    "must lie in 1..={} for a {} x {} grid, got {tiles}",
                    self.rows.min(self.cols),
                    self.rows,
                    self.cols
                ),
            });
        }
        Ok((0..self.rows * self.cols)
            .map(|s| {
                let (r, c) = (s / self.cols, s % self.cols);
                (r * tiles / self.rows) * tiles + c * tiles / self.cols
            })
            .collect())
    }

    /// Builds the MDP with `tiles x tiles` tile features (`D = tiles^2`, `phi(s)` the one-hot
    /// vector of the cell's tile; see [`GridWorld::tile_of_cells`]), or one-hot cell features
    /// for `None`.
    ///
    /// # Errors
    /// As [`GridWorld::build`] and [`GridWorld::tile_of_cells`].
    pub fn build_tiled(&self, tiles: Option<usize>) -> Result<Mdp> {
        let mdp = self.build()?;
        let Some(k) = tiles else {
            return Ok(mdp);
        };
        let rows: Vec<Vec<f64>> = self
            .tile_of_cells(k)?
            .into_iter()
            .map(|t| {
                let mut f = vec![0.0; k * k];
                f[t] = 1.0;
                f
            })
            .collect();
        let (r, c) = (self.rows, self.cols);
        Ok(mdp
            .with_features(&rows)?
            .with_name(format!("gridworld-{r}x{c}-tiles{k}x{k}")))
    }

    /// Builds the MDP with nearness features: one per cell `c`, `phi_c(s) = decay^d(s, c)`, `d`
    /// the Manhattan distance (`D` the number of cells, as one-hot; `phi_c(c) = 1`). A utility
    /// over these features is smooth over the grid: a cell's worth is shared with its
    /// neighbours in proportion to their nearness, so what a judgment says of one cell says
    /// something of the cells around it. `decay -> 0` gives the one-hot features back.
    ///
    /// # Errors
    /// As [`GridWorld::build`]; [`Error::Config`] when `decay` is not in `(0, 1)` or the grid
    /// has more than [`NEARNESS_MAX_CELLS`] cells (its features are `cells^2` numbers).
    pub fn build_nearness(&self, decay: f64) -> Result<Mdp> {
        self.check_nearness(decay)?;
        let mdp = self.build()?;
        let (r, c) = (self.rows, self.cols);
        let rows: Vec<Vec<f64>> = (0..r * c)
            .map(|s| {
                (0..r * c)
                    .map(|t| {
                        let d = (s / c).abs_diff(t / c) + (s % c).abs_diff(t % c);
                        decay.powi(d as i32)
                    })
                    .collect()
            })
            .collect();
        Ok(mdp
            .with_features(&rows)?
            .with_name(format!("gridworld-{r}x{c}-nearness{decay}")))
    }

    /// The decay and the grid's size [`GridWorld::build_nearness`] takes.
    fn check_nearness(&self, decay: f64) -> Result<()> {
        if !(decay > 0.0 && decay < 1.0) {
            return Err(Error::Config {
                name: "nearness",
                message: format!("the decay must lie in (0, 1), got {decay}"),
            });
        }
        let (r, c) = (self.rows, self.cols);
        if r == 0 || c == 0 {
            return Err(Error::Config {
                name: "nearness",
                message: format!("an empty grid ({r} x {c}) has no cells to describe"),
            });
        }
        if r.saturating_mul(c) > NEARNESS_MAX_CELLS {
            return Err(Error::Config {
                name: "nearness",
                message: format!(
                    "nearness features describe each cell by its nearness to every cell, \
                     {NEARNESS_MAX_CELLS} cells at most (20 x 20), but the grid is {r} x {c}: \
                     use one feature per cell or tiles"
                ),
            });
        }
        Ok(())
    }

    /// The weights `w` of the nearness features ([`GridWorld::build_nearness`]) whose utility of
    /// each cell, `<w, phi(s)>`, is `cell_utility[s]`: the features' matrix is the Kronecker
    /// product of the rows' and the columns' kernels `decay^|i - j|`, each of which has a
    /// tridiagonal inverse, so `w` is exact. A teacher whose utility of the cells is the one-hot
    /// grid's has these weights under nearness features.
    ///
    /// # Errors
    /// [`Error::Config`] for a decay or a grid [`GridWorld::build_nearness`] refuses, or when
    /// `cell_utility` does not have one number per cell.
    pub fn nearness_weights(&self, decay: f64, cell_utility: &[f64]) -> Result<Vec<f64>> {
        self.check_nearness(decay)?;
        let (r, c) = (self.rows, self.cols);
        if cell_utility.len() != r * c {
            return Err(Error::Config {
                name: "nearness",
                message: format!("{} cell utilities for a {r} x {c} grid", cell_utility.len()),
            });
        }
        // K^-1 x for the kernel K_ij = decay^|i - j| of one line of n cells
        let line = |x: &[f64]| -> Vec<f64> {
            let n = x.len();
            if n == 1 {
                return x.to_vec();
            }
            let (a, scale) = (decay, 1.0 / (1.0 - decay * decay));
            (0..n)
                .map(|i| {
                    let left = if i > 0 { x[i - 1] } else { 0.0 };
                    let right = if i + 1 < n { x[i + 1] } else { 0.0 };
                    let diagonal = if i == 0 || i + 1 == n {
                        1.0
                    } else {
                        1.0 + a * a
                    };
                    (diagonal * x[i] - a * (left + right)) * scale
                })
                .collect()
        };
        let mut w: Vec<f64> = cell_utility.chunks(c).flat_map(line).collect();
        for col in 0..c {
            let column: Vec<f64> = (0..r).map(|row| w[row * c + col]).collect();
            for (row, x) in line(&column).into_iter().enumerate() {
                w[row * c + col] = x;
            }
        }
        Ok(w)
    }

    /// The true utility for the features of [`GridWorld::build_tiled`]: for tiles,
    /// `w*(tile) ~ 2^{-d}`, `d` the Manhattan distance in tiles from the goal's tile,
    /// unit-normalised; for `None`, [`GridWorld::true_utility`].
    ///
    /// # Errors
    /// As [`GridWorld::tile_of_cells`].
    pub fn true_utility_tiled(&self, tiles: Option<usize>) -> Result<Vec<f64>> {
        let Some(k) = tiles else {
            return Ok(self.true_utility());
        };
        let goal = self.tile_of_cells(k)?[self.goal_state()];
        let w: Vec<f64> = (0..k * k)
            .map(|t| {
                let d = (t / k).abs_diff(goal / k) + (t % k).abs_diff(goal % k);
                0.5f64.powi(d as i32)
            })
            .collect();
        let n = crate::sphere::norm(&w);
        Ok(w.into_iter().map(|x| x / n).collect())
    }

    /// The goal-only utility for the features of [`GridWorld::build_tiled`]: 1 for the goal's
    /// tile (or cell, for `None`), 0 elsewhere.
    ///
    /// # Errors
    /// As [`GridWorld::tile_of_cells`].
    pub fn goal_only_utility_tiled(&self, tiles: Option<usize>) -> Result<Vec<f64>> {
        let Some(k) = tiles else {
            return Ok(self.goal_only_utility());
        };
        let mut w = vec![0.0; k * k];
        w[self.tile_of_cells(k)?[self.goal_state()]] = 1.0;
        Ok(w)
    }

    /// A goal-only utility (1 at the goal, 0 elsewhere), for robustness studies.
    pub fn goal_only_utility(&self) -> Vec<f64> {
        let mut w = vec![0.0; self.rows * self.cols];
        w[self.goal_state()] = 1.0;
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mdp::{PiOptions, policy_iteration};

    #[test]
    fn nearness_features_are_the_decay_to_the_power_of_the_distance() {
        let g = GridWorld::paper();
        let m = g.build_nearness(0.5).unwrap();
        assert_eq!((m.n_states(), m.dim()), (25, 25));
        // the same dynamics and layout as one feature per cell
        let cells = g.build().unwrap();
        assert_eq!(m.layout(), cells.layout());
        assert_eq!(m.start(), cells.start());
        // a unit weight on the goal (0, 4) is the utility 2^-d of the paper's grid: 1 at the
        // goal, 1/2 beside it, 2^-8 at the far corner (4, 0), 2^-4 at the start
        let mut w = vec![0.0; 25];
        w[4] = 1.0;
        let r = m.reward(&w).unwrap();
        assert_eq!(
            (r[4], r[3], r[9], r[20], r[12]),
            (1.0, 0.5, 0.5, 0.00390625, 0.0625)
        );
        let star = g.true_utility();
        for s in 0..25 {
            assert!(
                (r[s] / r[12] - star[s] / star[12]).abs() < 1e-12,
                "cell {s}"
            );
        }
        // every cell's worth is shared: a weight on the centre rates its neighbours 0.3 of it
        let m = g.build_nearness(0.3).unwrap();
        let mut w = vec![0.0; 25];
        w[12] = 1.0;
        let r = m.reward(&w).unwrap();
        assert!((r[7] - 0.3).abs() < 1e-15 && (r[0] - 0.3f64.powi(4)).abs() < 1e-15);
        for bad in [0.0, 1.0, f64::NAN, -0.2] {
            assert!(g.build_nearness(bad).is_err(), "{bad}");
        }
        assert!(GridWorld::square(20).build_nearness(0.5).is_ok());
        let e = GridWorld::square(21).build_nearness(0.5).unwrap_err();
        assert!(e.to_string().contains("21 x 21"), "{e}");
    }

    #[test]
    fn nearness_weights_give_each_cell_the_utility_asked_for() {
        // the paper's w* ~ 2^-d is a unit weight on the goal under decay 1/2
        let g = GridWorld::paper();
        let w = g.nearness_weights(0.5, &g.true_utility()).unwrap();
        let top = w[4];
        for (s, x) in w.iter().enumerate() {
            let want = if s == 4 { top } else { 0.0 };
            assert!((x - want).abs() < 1e-12, "cell {s}: {x}");
        }
        // any utility of the cells, on a grid that is not square, at another decay
        let g = GridWorld {
            rows: 3,
            cols: 4,
            start: (1, 1),
            goal: (0, 3),
            success: 0.5,
        };
        let r: Vec<f64> = (0..12).map(|s| (s as f64 * 0.7).sin()).collect();
        let w = g.nearness_weights(0.3, &r).unwrap();
        let back = g.build_nearness(0.3).unwrap().reward(&w).unwrap();
        for s in 0..12 {
            assert!((back[s] - r[s]).abs() < 1e-12, "cell {s}");
        }
        // a line of one cell
        let one = GridWorld::square(1);
        assert_eq!(one.nearness_weights(0.5, &[2.0]).unwrap(), vec![2.0]);
        assert!(g.nearness_weights(0.3, &r[..5]).is_err());
        assert!(g.nearness_weights(1.0, &r).is_err());
        let empty = GridWorld { cols: 0, ..g };
        assert!(empty.nearness_weights(0.3, &[]).is_err());
        assert!(empty.build_nearness(0.3).is_err());
    }

    #[test]
    fn paper_grid_has_the_papers_dynamics() {
        let g = GridWorld::paper();
        let m = g.build().unwrap();
        assert_eq!(
            (m.n_states(), m.n_actions(), m.start()),
            (25, 5, &[(12, 1.0)][..])
        );
        // up from the centre: (1, 2) with 1/2, stay with 1/2
        assert_eq!(m.transitions(12, 0), (&[7usize, 12][..], &[0.5, 0.5][..]));
        // up from the top row is a wall: stay with probability 1
        assert_eq!(m.transitions(2, 0), (&[2usize][..], &[1.0][..]));
        assert_eq!(m.transitions(4, 3), (&[4usize][..], &[1.0][..]));
        let w = g.true_utility();
        assert!((crate::sphere::norm(&w) - 1.0).abs() < 1e-12);
        assert!((w[4] / w[3] - 2.0).abs() < 1e-12 && (w[4] / w[12] - 16.0).abs() < 1e-12);
    }

    #[test]
    fn square_worlds_and_tilings() {
        assert_eq!(GridWorld::square(5), GridWorld::paper());
        let g = GridWorld::square(20);
        let tiles = g.tile_of_cells(4).unwrap();
        // 4 x 4 tiles of 5 x 5 cells each
        for t in 0..16 {
            assert_eq!(tiles.iter().filter(|&&x| x == t).count(), 25);
        }
        assert_eq!((tiles[0], tiles[19], tiles[399]), (0, 3, 15));
        let m = g.build_tiled(Some(4)).unwrap();
        assert_eq!((m.n_states(), m.dim()), (400, 16));
        let w = g.true_utility_tiled(Some(4)).unwrap();
        assert!((crate::sphere::norm(&w) - 1.0).abs() < 1e-12);
        assert!(
            (w[3] / w[2] - 2.0).abs() < 1e-12,
            "goal tile (0, 3) is best"
        );
        assert!(g.tile_of_cells(0).is_err() && g.tile_of_cells(21).is_err());
        // uneven tilings still cover every cell, sizes differ by at most one row or column
        let t = GridWorld::square(7).tile_of_cells(3).unwrap();
        let sizes: Vec<usize> = (0..9)
            .map(|k| t.iter().filter(|&&x| x == k).count())
            .collect();
        assert!(sizes.iter().all(|&c| (4..=9).contains(&c)), "{sizes:?}");
        assert_eq!(sizes.iter().sum::<usize>(), 49);
    }

    #[test]
    fn optimal_policy_heads_for_the_goal() {
        let g = GridWorld::paper();
        let m = g.build().unwrap();
        let pi = policy_iteration(&m, &g.true_utility(), &PiOptions::default()).unwrap();
        // from the centre, go up or right; at the goal, stay
        assert!(pi.action(12) == 0 || pi.action(12) == 3);
        assert_eq!(
            m.transitions(4, pi.action(4)),
            (&[4usize][..], &[1.0][..]),
            "stays at the goal"
        );
        assert_eq!(pi.action(3), 3);
        assert_eq!(pi.action(9), 0);
    }
}
