//! Tabular Markov decision processes: the validated [`Mdp`], its file format, Policy Iteration,
//! exact discounted occupancies and trajectory rollouts.
//!
//! A policy is deterministic and stationary ([`Policy`]: one action per state). A trajectory is
//! the `H` states `s_0 ... s_{H-1}`; its feature vector is `u = sum_{h<H} gamma^h phi(s_h)`,
//! divided by the discount mass `sum_{h<H} gamma^h` unless normalisation is turned off.
//!
//! # Why the discount mass
//!
//! For one-hot features (the paper's case) and any other non-negative features whose rows sum to
//! 1 (a tiling, an aggregation of states), the discount mass is exactly the L1 norm of `u`, so
//! this is the paper's L1 normalisation. For general features (counts, signed indicators) the L1
//! norm differs from one trajectory to the next; dividing by it would make `<w, u>` a ratio rather
//! than a linear function of the occupancy, and the policy Policy Iteration finds for the reward
//! `<w, phi(s)>` would no longer maximise it (a learned policy could then score above the
//! "optimal" one). The discount mass is one constant for every trajectory and policy of a session,
//! so utilities keep the meaning "the discounted average of `<w, phi(s)>` along the trajectory",
//! and Policy Iteration is exact for them.
//!
//! Policy evaluation is exact: one dense solve up to [`DENSE_LIMIT`] states; above, the policy's
//! transition graph is split into strongly connected components, solved successors first, each
//! exactly (a single state costs one division) unless it has more than [`BLOCK_DENSE_LIMIT`]
//! states, when Gauss-Seidel sweeps bring it within [`ITERATIVE_TOLERANCE`] of the value scale
//! (near-ties that close are then broken by the lowest action index, as exact ties are).

pub(crate) mod file;
mod rollout;
mod solve;

pub use file::{
    MAX_FILE_BYTES, MAX_STATE_ACTIONS, MAX_STATES, MdpFile, load_mdp, load_utility, parse_mdp,
    parse_utility, read_mdp_document,
};
pub use rollout::{Behaviour, Environment, sample_start, sample_step, sample_trajectory};
pub use solve::{
    BLOCK_DENSE_LIMIT, DENSE_LIMIT, ITERATIVE_TOLERANCE, MAX_VALUE, PiOptions, all_policies,
    check_reward, expected_features, occupancy, policy_iteration, policy_iteration_from,
    policy_value,
};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// Tolerance on the sum of a probability row.
pub const SUM_TOLERANCE: f64 = 1e-6;

/// Largest magnitude of a feature. A trajectory's features are sums of up to `H` (or
/// `1 / (1 - gamma)`) discounted feature rows, utilities are inner products of them, and some noise
/// models square their differences: with every number at most `1e100` all of these stay finite
/// for any horizon and dimension the engine can represent, so no NaN or infinity reaches the learner.
pub const MAX_FEATURE: f64 = 1e100;

/// A deterministic stationary policy: `actions[s]` is the action taken in state `s`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Policy(pub Vec<usize>);

impl std::hash::Hash for Policy {
    /// Folds the actions into four words (multiply-rotate, four independent lanes) before handing
    /// them to the hasher: the selection step keys its caches by policies of thousands of
    /// states, and the fold costs a fraction of a general-purpose hash of every action. Equal
    /// policies fold equally, as `Eq` requires.
    fn hash<H: std::hash::Hasher>(&self, state: &mut H) {
        const K: u64 = 0x517c_c1b7_2722_0a95;
        let mix = |h: u64, a: usize| (h.rotate_left(5) ^ a as u64).wrapping_mul(K);
        let mut lanes = [self.0.len() as u64; 4];
        let mut chunks = self.0.chunks_exact(4);
        for c in &mut chunks {
            for (h, &a) in lanes.iter_mut().zip(c) {
                *h = mix(*h, a);
            }
        }
        for (h, &a) in lanes.iter_mut().zip(chunks.remainder()) {
            *h = mix(*h, a);
        }
        for h in lanes {
            state.write_u64(h);
        }
    }
}

impl Policy {
    /// The action in state `s`.
    #[inline]
    pub fn action(&self, s: usize) -> usize {
        self.0[s]
    }

    /// Checks that the policy fits `mdp`.
    ///
    /// # Errors
    /// [`Error::Dimension`] or [`Error::Invalid`] when it has the wrong length or an action out of range.
    pub fn check(&self, mdp: &Mdp) -> Result<()> {
        if self.0.len() != mdp.n_states() {
            return Err(Error::Dimension {
                what: "policy",
                got: self.0.len(),
                expected: mdp.n_states(),
            });
        }
        match self.0.iter().position(|&a| a >= mdp.n_actions()) {
            Some(s) => Err(Error::invalid(
                format!("policy[{s}]"),
                format!(
                    "action {} out of range (the MDP has {} actions)",
                    self.0[s],
                    mdp.n_actions()
                ),
            )),
            None => Ok(()),
        }
    }
}

/// State features `phi(s)`.
#[derive(Debug, Clone, PartialEq)]
pub enum Features {
    /// The canonical one-hot map: `phi(s) = e_s`, `D = S`.
    OneHot,
    /// Dense features, `D` numbers per state, row-major.
    Dense {
        /// Feature dimension `D`.
        dim: usize,
        /// `S * D` numbers.
        data: Vec<f64>,
    },
}

/// How to draw the states of an MDP on a grid (for plots and the web page).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Layout {
    /// Grid rows.
    pub rows: usize,
    /// Grid columns.
    pub cols: usize,
    /// `(row, col)` of each state.
    pub cells: Vec<(usize, usize)>,
}

/// A validated tabular MDP with sparse transitions.
#[derive(Debug, Clone, PartialEq)]
pub struct Mdp {
    name: String,
    n_states: usize,
    n_actions: usize,
    /// CSR offsets: the row of `(s, a)` is `row_start[s * A + a] .. row_start[s * A + a + 1]`.
    row_start: Vec<usize>,
    next: Vec<usize>,
    prob: Vec<f64>,
    start: Vec<(usize, f64)>,
    features: Features,
    state_names: Option<Vec<String>>,
    action_names: Option<Vec<String>>,
    layout: Option<Layout>,
}

/// Checks a sparse distribution over `n` outcomes and merges repeated entries.
fn check_distribution(
    place: &str,
    entries: &[(usize, f64)],
    n: usize,
) -> Result<Vec<(usize, f64)>> {
    if entries.is_empty() {
        return Err(Error::invalid(place, "empty distribution"));
    }
    let mut merged: Vec<(usize, f64)> = Vec::with_capacity(entries.len());
    let mut sum = 0.0;
    for (i, &(s, p)) in entries.iter().enumerate() {
        if s >= n {
            return Err(Error::invalid(
                format!("{place}[{i}]"),
                format!("state {s} out of range (0..{n})"),
            ));
        }
        if !p.is_finite() || !(0.0..=1.0).contains(&p) {
            return Err(Error::invalid(
                format!("{place}[{i}]"),
                format!("probability {p} is not in [0, 1]"),
            ));
        }
        sum += p;
        match merged.iter_mut().find(|(t, _)| *t == s) {
            Some(e) => e.1 += p,
            None => merged.push((s, p)),
        }
    }
    if (sum - 1.0).abs() > SUM_TOLERANCE {
        return Err(Error::NotNormalized {
            place: crate::error::Place(place.to_string()),
            sum,
        });
    }
    merged.retain(|&(_, p)| p > 0.0);
    merged.sort_by_key(|&(s, _)| s);
    Ok(merged)
}

impl Mdp {
    /// Builds an MDP from `transitions[s][a]` (lists of `(next_state, probability)`) and a sparse
    /// start distribution, with one-hot features. Repeated next states add up.
    ///
    /// # Errors
    /// [`Error::Invalid`] for no states, no actions, a row count that disagrees, an index out of
    /// range or a bad probability; [`Error::NotNormalized`] for a row or start that does not sum to 1.
    pub fn new(
        n_states: usize,
        n_actions: usize,
        transitions: &[Vec<Vec<(usize, f64)>>],
        start: &[(usize, f64)],
    ) -> Result<Mdp> {
        if n_states == 0 {
            return Err(Error::invalid(
                "num_states",
                "an MDP needs at least one state",
            ));
        }
        if n_actions == 0 {
            return Err(Error::invalid(
                "num_actions",
                "an MDP needs at least one action",
            ));
        }
        if transitions.len() != n_states {
            return Err(Error::invalid(
                "transitions",
                format!(
                    "{} entries, but num_states is {n_states}",
                    transitions.len()
                ),
            ));
        }
        let mut row_start = Vec::with_capacity(n_states * n_actions + 1);
        let mut next = Vec::new();
        let mut prob = Vec::new();
        row_start.push(0);
        for (s, rows) in transitions.iter().enumerate() {
            if rows.len() != n_actions {
                return Err(Error::invalid(
                    format!("transitions[{s}]"),
                    format!(
                        "{} actions listed, but num_actions is {n_actions}",
                        rows.len()
                    ),
                ));
            }
            for (a, row) in rows.iter().enumerate() {
                for (t, p) in check_distribution(&format!("transitions[{s}][{a}]"), row, n_states)?
                {
                    next.push(t);
                    prob.push(p);
                }
                row_start.push(next.len());
            }
        }
        let start = check_distribution("start", start, n_states)?;
        Ok(Mdp {
            name: String::new(),
            n_states,
            n_actions,
            row_start,
            next,
            prob,
            start,
            features: Features::OneHot,
            state_names: None,
            action_names: None,
            layout: None,
        })
    }

    /// Sets dense features, one row of `D` numbers per state.
    ///
    /// # Errors
    /// [`Error::Invalid`] for a wrong row count, rows of unequal length, `D = 0` or a non-finite number.
    pub fn with_features(mut self, rows: &[Vec<f64>]) -> Result<Mdp> {
        if rows.len() != self.n_states {
            return Err(Error::invalid(
                "features",
                format!("{} rows, but num_states is {}", rows.len(), self.n_states),
            ));
        }
        let dim = rows.first().map_or(0, Vec::len);
        if dim == 0 {
            return Err(Error::invalid(
                "features[0]",
                "a feature row needs at least one number",
            ));
        }
        let mut data = Vec::with_capacity(dim * rows.len());
        for (s, row) in rows.iter().enumerate() {
            if row.len() != dim {
                return Err(Error::invalid(
                    format!("features[{s}]"),
                    format!("{} numbers, but features[0] has {dim}", row.len()),
                ));
            }
            if let Some(j) = row.iter().position(|x| !x.is_finite()) {
                return Err(Error::invalid(
                    format!("features[{s}][{j}]"),
                    format!("{} is not finite", row[j]),
                ));
            }
            if let Some(j) = row.iter().position(|x| x.abs() > MAX_FEATURE) {
                return Err(Error::invalid(
                    format!("features[{s}][{j}]"),
                    format!(
                        "{:e} is too large: features must be at most {MAX_FEATURE:e} in magnitude, so that their sums over a trajectory stay finite",
                        row[j]
                    ),
                ));
            }
            data.extend_from_slice(row);
        }
        self.features = Features::Dense { dim, data };
        Ok(self)
    }

    /// Sets the layout used to draw the states.
    ///
    /// # Errors
    /// [`Error::Invalid`] when the cell count is not the state count or a cell lies outside the grid.
    pub fn with_layout(mut self, layout: Layout) -> Result<Mdp> {
        if layout.cells.len() != self.n_states {
            return Err(Error::invalid(
                "layout.cells",
                format!(
                    "{} cells, but num_states is {}",
                    layout.cells.len(),
                    self.n_states
                ),
            ));
        }
        if let Some(i) = layout
            .cells
            .iter()
            .position(|&(r, c)| r >= layout.rows || c >= layout.cols)
        {
            return Err(Error::invalid(
                format!("layout.cells[{i}]"),
                format!(
                    "cell {:?} outside the {} x {} grid",
                    layout.cells[i], layout.rows, layout.cols
                ),
            ));
        }
        self.layout = Some(layout);
        Ok(self)
    }

    /// Sets state and action names.
    ///
    /// # Errors
    /// [`Error::Invalid`] when a list's length disagrees with the counts.
    pub fn with_names(
        mut self,
        states: Option<Vec<String>>,
        actions: Option<Vec<String>>,
    ) -> Result<Mdp> {
        if let Some(s) = &states
            && s.len() != self.n_states
        {
            return Err(Error::invalid(
                "state_names",
                format!("{} names, but num_states is {}", s.len(), self.n_states),
            ));
        }
        if let Some(a) = &actions
            && a.len() != self.n_actions
        {
            return Err(Error::invalid(
                "action_names",
                format!("{} names, but num_actions is {}", a.len(), self.n_actions),
            ));
        }
        self.state_names = states;
        self.action_names = actions;
        Ok(self)
    }

    /// Sets the MDP's name.
    pub fn with_name(mut self, name: impl Into<String>) -> Mdp {
        self.name = name.into();
        self
    }

    /// The MDP's name (may be empty).
    pub fn name(&self) -> &str {
        &self.name
    }
    /// Number of states `S`.
    pub fn n_states(&self) -> usize {
        self.n_states
    }
    /// Number of actions `A`.
    pub fn n_actions(&self) -> usize {
        self.n_actions
    }
    /// Feature dimension `D`.
    pub fn dim(&self) -> usize {
        match &self.features {
            Features::OneHot => self.n_states,
            Features::Dense { dim, .. } => *dim,
        }
    }
    /// The features.
    pub fn features(&self) -> &Features {
        &self.features
    }
    /// The start distribution, sparse and sorted by state.
    pub fn start(&self) -> &[(usize, f64)] {
        &self.start
    }
    /// The layout, if any.
    pub fn layout(&self) -> Option<&Layout> {
        self.layout.as_ref()
    }
    /// State names, if given.
    pub fn state_names(&self) -> Option<&[String]> {
        self.state_names.as_deref()
    }
    /// Action names, if given.
    pub fn action_names(&self) -> Option<&[String]> {
        self.action_names.as_deref()
    }

    /// The sparse row `P(. | s, a)`: next states and their probabilities.
    #[inline]
    pub fn transitions(&self, s: usize, a: usize) -> (&[usize], &[f64]) {
        let i = s * self.n_actions + a;
        let (lo, hi) = (self.row_start[i], self.row_start[i + 1]);
        (&self.next[lo..hi], &self.prob[lo..hi])
    }

    /// The CSR offsets of state `s`'s rows: the row of action `a` is `entries()` at
    /// `rows[a]..rows[a + 1]` (`A + 1` offsets).
    #[inline]
    pub(crate) fn rows_of(&self, s: usize) -> &[usize] {
        let i = s * self.n_actions;
        &self.row_start[i..=i + self.n_actions]
    }

    /// Every row's next states and probabilities, back to back (see [`Mdp::rows_of`]).
    #[inline]
    pub(crate) fn entries(&self) -> (&[usize], &[f64]) {
        (&self.next, &self.prob)
    }

    /// How many states can be reached from the start distribution under some sequence of actions.
    pub fn reachable_states(&self) -> usize {
        let mut seen = vec![false; self.n_states];
        let mut todo: Vec<usize> = self.start.iter().map(|&(s, _)| s).collect();
        todo.iter().for_each(|&s| seen[s] = true);
        let mut count = todo.len();
        while let Some(s) = todo.pop() {
            for a in 0..self.n_actions {
                for &t in self.transitions(s, a).0 {
                    if !seen[t] {
                        seen[t] = true;
                        count += 1;
                        todo.push(t);
                    }
                }
            }
        }
        count
    }

    /// The terminal states: those every action leaves in place with probability 1.
    pub fn terminal_states(&self) -> Vec<usize> {
        (0..self.n_states)
            .filter(|&s| (0..self.n_actions).all(|a| self.transitions(s, a).0 == [s]))
            .collect()
    }

    /// Whether every feature row is a one-hot vector (one-hot features, or an aggregation of the
    /// states into `D` groups such as a tiling). For such features the discount mass is the L1
    /// norm of every trajectory's features.
    pub fn features_are_indicators(&self) -> bool {
        match &self.features {
            Features::OneHot => true,
            Features::Dense { dim, data } => data.chunks_exact(*dim).all(|row| {
                row.iter().filter(|&&x| x == 1.0).count() == 1
                    && row.iter().all(|&x| x == 0.0 || x == 1.0)
            }),
        }
    }

    /// The state reward `r(s) = <w, phi(s)>` for every state.
    ///
    /// # Errors
    /// [`Error::Dimension`] when `w` does not have length `D`; [`Error::Invalid`] naming the
    /// first entry of `w` that is not finite, or the first state whose reward overflows.
    pub fn reward(&self, w: &[f64]) -> Result<Vec<f64>> {
        if w.len() != self.dim() {
            return Err(Error::Dimension {
                what: "utility",
                got: w.len(),
                expected: self.dim(),
            });
        }
        if let Some(i) = w.iter().position(|x| !x.is_finite()) {
            return Err(Error::invalid(
                format!("utility[{i}]"),
                format!("{} is not a finite number", w[i]),
            ));
        }
        let r: Vec<f64> = match &self.features {
            Features::OneHot => w.to_vec(),
            Features::Dense { dim, data } => data
                .chunks_exact(*dim)
                .map(|row| row.iter().zip(w).map(|(a, b)| a * b).sum())
                .collect(),
        };
        if let Some(s) = r.iter().position(|x| !x.is_finite()) {
            return Err(Error::invalid(
                format!("reward[{s}]"),
                "<w, phi(s)> overflows: the utility is too large for these features",
            ));
        }
        Ok(r)
    }

    /// Maps per-state weights `x` (discounted visits or an occupancy) to `sum_s x_s phi(s)`, then,
    /// when `normalize` is set, divides it by the total weight `sum_s x_s`: for the visits of a
    /// trajectory or the occupancy of a policy over horizon `H`, that is the discount mass
    /// `sum_{h<H} gamma^h`, the same number for every trajectory and policy, so `<w, u>` stays
    /// linear in the occupancy (a zero vector stays zero). See [the module docs](self).
    pub fn features_of_visits(&self, x: &[f64], normalize: bool) -> Vec<f64> {
        let mut u = match &self.features {
            Features::OneHot => x.to_vec(),
            Features::Dense { dim, data } => {
                let mut u = vec![0.0; *dim];
                for (row, &xs) in data.chunks_exact(*dim).zip(x) {
                    if xs != 0.0 {
                        u.iter_mut().zip(row).for_each(|(ui, fi)| *ui += xs * fi);
                    }
                }
                u
            }
        };
        if normalize {
            let mass: f64 = x.iter().map(|v| v.abs()).sum();
            if mass > 0.0 {
                u.iter_mut().for_each(|v| *v /= mass);
            }
        }
        u
    }

    /// The feature vector of a trajectory `s_0 ... s_{H-1}`:
    /// `u = sum_h gamma^h phi(s_h)`, divided by the discount mass `sum_h gamma^h` when `normalize`
    /// is set.
    ///
    /// # Errors
    /// [`Error::Invalid`] for an empty trajectory or a state out of range.
    pub fn trajectory_features(
        &self,
        states: &[usize],
        gamma: f64,
        normalize: bool,
    ) -> Result<Vec<f64>> {
        if states.is_empty() {
            return Err(Error::invalid(
                "states",
                "a trajectory needs at least one state",
            ));
        }
        let mut visits = vec![0.0; self.n_states];
        let mut g = 1.0;
        for (h, &s) in states.iter().enumerate() {
            if s >= self.n_states {
                return Err(Error::invalid(
                    format!("states[{h}]"),
                    format!("state {s} out of range (0..{})", self.n_states),
                ));
            }
            visits[s] += g;
            g *= gamma;
        }
        Ok(self.features_of_visits(&visits, normalize))
    }
}

/// Divides `u` by its L1 norm (leaves a zero vector alone). Trajectory features are normalised by
/// the discount mass instead ([`Mdp::features_of_visits`]); this is for other vectors.
pub fn l1_normalize(u: &mut [f64]) {
    let n: f64 = u.iter().map(|x| x.abs()).sum();
    if n > 0.0 {
        u.iter_mut().for_each(|x| *x /= n);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reward_refuses_a_utility_that_is_not_finite_or_overflows() {
        let m = Mdp::new(
            2,
            1,
            &[vec![vec![(0, 1.0)]], vec![vec![(1, 1.0)]]],
            &[(0, 1.0)],
        )
        .unwrap()
        .with_features(&[vec![MAX_FEATURE, MAX_FEATURE], vec![0.0, 1.0]])
        .unwrap();
        let e = m.reward(&[f64::NAN, 0.0]).unwrap_err().to_string();
        assert!(e.starts_with("utility[0]: NaN"), "{e}");
        let e = m.reward(&[1.0, f64::INFINITY]).unwrap_err().to_string();
        assert!(e.starts_with("utility[1]: inf"), "{e}");
        let e = m.reward(&[1e300, 1e300]).unwrap_err().to_string();
        assert!(e.starts_with("reward[0]: "), "{e}");
        assert_eq!(m.reward(&[1.0, 1.0]).unwrap(), vec![2.0 * MAX_FEATURE, 1.0]);
    }

    fn two_state() -> Mdp {
        Mdp::new(
            2,
            1,
            &[vec![vec![(1, 1.0)]], vec![vec![(1, 0.5), (1, 0.5)]]],
            &[(0, 1.0)],
        )
        .unwrap()
    }

    #[test]
    fn policies_hash_by_every_action() {
        use std::hash::{BuildHasher, BuildHasherDefault, DefaultHasher};
        let hash = |p: &Policy| BuildHasherDefault::<DefaultHasher>::default().hash_one(p);
        for n in [1, 3, 4, 5, 9, 2500] {
            let base = Policy((0..n).map(|s| (s * 7 + 3) % 5).collect());
            assert_eq!(hash(&base), hash(&base.clone()));
            // the fold is a bijection of each lane, so any one changed action changes the words
            for s in 0..n {
                let mut other = base.clone();
                other.0[s] = (other.0[s] + 1) % 5;
                assert_ne!(hash(&base), hash(&other), "n {n}, state {s}");
            }
            assert_ne!(hash(&base), hash(&Policy(vec![0; n + 1])), "length counts");
        }
    }

    #[test]
    fn repeated_next_states_add_up() {
        let m = two_state();
        assert_eq!(m.transitions(1, 0), (&[1usize][..], &[1.0][..]));
    }

    #[test]
    fn trajectory_features_are_discounted_and_normalised() {
        let m = two_state();
        let u = m.trajectory_features(&[0, 1, 1], 0.5, false).unwrap();
        assert_eq!(u, vec![1.0, 0.75]);
        let u = m.trajectory_features(&[0, 1, 1], 0.5, true).unwrap();
        assert!((u[0] - 1.0 / 1.75).abs() < 1e-15 && (u[1] - 0.75 / 1.75).abs() < 1e-15);
        assert!(m.trajectory_features(&[0, 2], 0.5, true).is_err());
        assert!(m.trajectory_features(&[], 0.5, true).is_err());
    }

    #[test]
    fn dense_features_map_visits() {
        let m = two_state()
            .with_features(&[vec![1.0, 2.0, 0.0], vec![0.0, 1.0, 1.0]])
            .unwrap();
        assert_eq!(m.dim(), 3);
        assert_eq!(m.reward(&[1.0, 1.0, 1.0]).unwrap(), vec![3.0, 2.0]);
        assert_eq!(
            m.features_of_visits(&[1.0, 2.0], false),
            vec![1.0, 4.0, 2.0]
        );
        assert!(
            two_state()
                .with_features(&[vec![1.0], vec![1.0, 2.0]])
                .is_err()
        );
        assert!(
            two_state()
                .with_features(&[vec![f64::NAN], vec![1.0]])
                .is_err()
        );
    }

    #[test]
    fn features_whose_sums_would_overflow_are_refused_with_their_place() {
        for big in [1e307, 1e308, -1e200] {
            let e = two_state()
                .with_features(&[vec![1.0, 0.0], vec![0.0, big]])
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("features[1][1]") && e.contains("too large"),
                "{e}"
            );
        }
        assert!(
            two_state()
                .with_features(&[vec![MAX_FEATURE], vec![-MAX_FEATURE]])
                .is_ok()
        );
    }
}
