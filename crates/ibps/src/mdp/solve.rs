//! Policy Iteration and exact discounted occupancies (paper section 2.3, docs/algorithm.md §5).
//!
//! The value of a policy for the state reward `r` satisfies `V = r + gamma P_pi V` (the reward
//! counts in every visited state, `s_0` included). For `gamma < 1` Policy Iteration solves this
//! system exactly: by dense Gaussian elimination up to [`DENSE_LIMIT`] states; beyond, component
//! by component of the policy's transition graph (strongly connected components, successors
//! first), so that on sparse MDPs (a few successors per state-action) the cost is about linear in
//! the number of states. Components of more than [`BLOCK_DENSE_LIMIT`] states are iterated
//! (Gauss-Seidel, warm-started from the previous policy's values) until the error bound falls
//! below [`ITERATIVE_TOLERANCE`] of the value scale. For `gamma = 1` the value is the `H`-step
//! sum `sum_{h<H} P_pi^h r`.
//!
//! Ties in the greedy step go to the lowest action index among actions within a relative `1e-12`
//! of the best (widened by the error bound of an iterated evaluation), so the answer is a
//! deterministic function of the reward, and a warm start changes only the work, not the answer.

use serde::{Deserialize, Serialize};

use super::{Mdp, Policy};
use crate::error::{Error, Result};

/// Up to this many states, policy evaluation solves one dense system; above, it goes component by
/// component of the policy's transition graph.
pub const DENSE_LIMIT: usize = 64;

/// Options of [`policy_iteration`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PiOptions {
    /// Discount `gamma` in `(0, 1]`.
    pub gamma: f64,
    /// Horizon used to evaluate policies when `gamma = 1`.
    pub horizon: usize,
    /// Upper bound on improvement steps (Policy Iteration converges in a handful on tabular MDPs).
    pub max_iterations: usize,
}

impl Default for PiOptions {
    fn default() -> Self {
        PiOptions {
            gamma: 0.95,
            horizon: 300,
            max_iterations: 1000,
        }
    }
}

/// Solves `(I - gamma P) V = r` by Gaussian elimination with partial pivoting (`P` dense, row-major).
fn solve_dense(mdp: &Mdp, policy: &Policy, reward: &[f64], gamma: f64) -> Vec<f64> {
    let n = mdp.n_states();
    let mut a = vec![0.0; n * (n + 1)];
    let w = n + 1;
    for s in 0..n {
        a[s * w + s] = 1.0;
        let (next, prob) = mdp.transitions(s, policy.action(s));
        for (&t, &p) in next.iter().zip(prob) {
            a[s * w + t] -= gamma * p;
        }
        a[s * w + n] = reward[s];
    }
    eliminate(&mut a, n)
}

/// Solves the `n x n` system whose augmented matrix (`n` rows of `n + 1` numbers, right-hand side
/// last) is `a`, by Gaussian elimination with partial pivoting.
fn eliminate(a: &mut [f64], n: usize) -> Vec<f64> {
    let w = n + 1;
    for col in 0..n {
        let piv = (col..n)
            .max_by(|&i, &j| a[i * w + col].abs().total_cmp(&a[j * w + col].abs()))
            .expect("non-empty range");
        if piv != col {
            for k in 0..w {
                a.swap(piv * w + k, col * w + k);
            }
        }
        let d = a[col * w + col];
        for row in col + 1..n {
            let f = a[row * w + col] / d;
            if f != 0.0 {
                for k in col..w {
                    a[row * w + k] -= f * a[col * w + k];
                }
            }
        }
    }
    let mut v = vec![0.0; n];
    for row in (0..n).rev() {
        let mut s = a[row * w + n];
        for k in row + 1..n {
            s -= a[row * w + k] * v[k];
        }
        v[row] = s / a[row * w + row];
    }
    v
}

/// `P_pi V` at state `s` under action `a`.
#[inline]
fn expect_next(mdp: &Mdp, s: usize, a: usize, v: &[f64]) -> f64 {
    let (next, prob) = mdp.transitions(s, a);
    next.iter().zip(prob).map(|(&t, &p)| p * v[t]).sum()
}

/// Calls `visit` on every strongly connected component of the graph of `P_pi` (an edge `s -> t`
/// for every successor `t` of `s` under `policy`), successors first: every edge leaving a
/// component goes to a component visited before it. Each component's states come in the order
/// Tarjan's algorithm pops them. Iterative, `O(S + nnz)`, each state's row looked up once.
fn for_each_component(mdp: &Mdp, policy: &Policy, mut visit: impl FnMut(&[usize])) {
    const UNSEEN: usize = usize::MAX;
    // a state whose component has been visited (and so is off the stack)
    const DONE: usize = usize::MAX - 1;
    let n = mdp.n_states();
    let (next, _) = mdp.entries();
    let row = |s: usize| {
        let (rows, a) = (mdp.rows_of(s), policy.action(s));
        (rows[a], rows[a + 1])
    };
    let mut index = vec![UNSEEN; n];
    let mut low = vec![0usize; n];
    let mut stack: Vec<usize> = Vec::new();
    // (state, its next successor's place in `next`, the end of its row)
    let mut call: Vec<(usize, usize, usize)> = Vec::new();
    let mut counter = 0;
    for root in 0..n {
        if index[root] != UNSEEN {
            continue;
        }
        index[root] = counter;
        low[root] = counter;
        counter += 1;
        stack.push(root);
        let (lo, hi) = row(root);
        call.push((root, lo, hi));
        while let Some(top) = call.last_mut() {
            let (v, pos, end) = *top;
            if pos < end {
                top.1 = pos + 1;
                let t = next[pos];
                match index[t] {
                    UNSEEN => {
                        index[t] = counter;
                        low[t] = counter;
                        counter += 1;
                        stack.push(t);
                        let (lo, hi) = row(t);
                        call.push((t, lo, hi));
                    }
                    DONE => {}
                    i => low[v] = low[v].min(i),
                }
            } else {
                call.pop();
                let lv = low[v];
                if let Some(&(u, _, _)) = call.last() {
                    low[u] = low[u].min(lv);
                }
                if lv == index[v] {
                    let at = stack
                        .iter()
                        .rposition(|&t| t == v)
                        .expect("v is on the stack");
                    // popped order: the top of the stack first
                    stack[at..].reverse();
                    visit(&stack[at..]);
                    for &t in &stack[at..] {
                        index[t] = DONE;
                    }
                    stack.truncate(at);
                }
            }
        }
    }
}

/// The strongly connected components of the graph of `P_pi`, successors first: the states of
/// component `k` are `order[starts[k]..starts[k + 1]]`, and every edge leaving a component goes
/// to an earlier one ([`for_each_component`] collected).
#[cfg(test)]
fn components(mdp: &Mdp, policy: &Policy) -> (Vec<usize>, Vec<usize>) {
    let mut order = Vec::with_capacity(mdp.n_states());
    let mut starts = vec![0];
    for_each_component(mdp, policy, |block| {
        order.extend_from_slice(block);
        starts.push(order.len());
    });
    (order, starts)
}

/// Components of at most this many states are solved exactly by Gaussian elimination; larger ones
/// by Gauss-Seidel sweeps to [`ITERATIVE_TOLERANCE`].
pub const BLOCK_DENSE_LIMIT: usize = 64;

/// The sup-norm error bound at which Gauss-Seidel evaluation of a large component stops, relative
/// to the value scale `max |r| / (1 - gamma)`.
pub const ITERATIVE_TOLERANCE: f64 = 1e-11;

/// Sparse evaluation of `policy` for `gamma < 1`: the components of `P_pi` are solved one by one,
/// successors first, each given its successors' final values. A single state (the common case:
/// a state whose successors lie downstream, with or without a self-loop) costs one division, a
/// small component a dense solve; only a component of more than [`BLOCK_DENSE_LIMIT`] states is
/// iterated (Gauss-Seidel, from `warm` when given). Returns `V` and a bound on its sup-norm error
/// (0 when no component was iterated, up to rounding).
fn evaluate_sparse(
    mdp: &Mdp,
    policy: &Policy,
    reward: &[f64],
    gamma: f64,
    warm: Option<&[f64]>,
) -> (Vec<f64>, f64) {
    let n = mdp.n_states();
    let mut v = match warm {
        Some(w) => w.to_vec(),
        None => vec![0.0; n],
    };
    let scale = reward.iter().fold(0.0f64, |m, r| m.max(r.abs())) / (1.0 - gamma);
    let tol = ITERATIVE_TOLERANCE * scale;
    let mut error: f64 = 0.0;
    let mut local = vec![usize::MAX; 0];
    for_each_component(mdp, policy, |block| {
        if let [s] = *block {
            let (next, prob) = mdp.transitions(s, policy.action(s));
            let (mut acc, mut stay) = (0.0, 0.0);
            for (&t, &p) in next.iter().zip(prob) {
                if t == s {
                    stay += p;
                } else {
                    acc += p * v[t];
                }
            }
            v[s] = (reward[s] + gamma * acc) / (1.0 - gamma * stay);
        } else if block.len() <= BLOCK_DENSE_LIMIT {
            if local.is_empty() {
                local = vec![usize::MAX; n];
            }
            let b = block.len();
            let w = b + 1;
            for (i, &s) in block.iter().enumerate() {
                local[s] = i;
            }
            let mut a = vec![0.0; b * w];
            for (i, &s) in block.iter().enumerate() {
                a[i * w + i] = 1.0;
                let (next, prob) = mdp.transitions(s, policy.action(s));
                let mut rhs = reward[s];
                for (&t, &p) in next.iter().zip(prob) {
                    match local[t] {
                        usize::MAX => rhs += gamma * p * v[t],
                        j => a[i * w + j] -= gamma * p,
                    }
                }
                a[i * w + b] = rhs;
            }
            for (&s, x) in block.iter().zip(eliminate(&mut a, b)) {
                v[s] = x;
                local[s] = usize::MAX;
            }
        } else {
            // Gauss-Seidel is a gamma-contraction in the sup norm, so a sweep that moves no value
            // by more than delta leaves an error of at most gamma / (1 - gamma) * delta.
            let stop = tol * (1.0 - gamma) / gamma;
            loop {
                let mut delta: f64 = 0.0;
                for &s in block {
                    let (next, prob) = mdp.transitions(s, policy.action(s));
                    let (mut acc, mut stay) = (0.0, 0.0);
                    for (&t, &p) in next.iter().zip(prob) {
                        if t == s {
                            stay += p;
                        } else {
                            acc += p * v[t];
                        }
                    }
                    let x = (reward[s] + gamma * acc) / (1.0 - gamma * stay);
                    delta = delta.max((x - v[s]).abs());
                    v[s] = x;
                }
                if delta <= stop || !delta.is_finite() {
                    break;
                }
            }
            // an error downstream reaches this component damped, never amplified
            error += tol;
        }
    });
    (v, error)
}

/// The value of `policy` and a bound on its error (0 for the exact solves).
fn evaluate(
    mdp: &Mdp,
    policy: &Policy,
    reward: &[f64],
    opts: &PiOptions,
    warm: Option<&[f64]>,
) -> (Vec<f64>, f64) {
    let n = mdp.n_states();
    if opts.gamma < 1.0 {
        if n <= DENSE_LIMIT {
            return (solve_dense(mdp, policy, reward, opts.gamma), 0.0);
        }
        return evaluate_sparse(mdp, policy, reward, opts.gamma, warm);
    }
    let mut v = vec![0.0; n];
    let mut next_v = vec![0.0; n];
    for _ in 0..opts.horizon {
        for s in 0..n {
            next_v[s] = reward[s] + opts.gamma * expect_next(mdp, s, policy.action(s), &v);
        }
        std::mem::swap(&mut v, &mut next_v);
    }
    (v, 0.0)
}

/// The value `V` of `policy` for the state reward `reward`: exact for `gamma < 1` (dense up to
/// [`DENSE_LIMIT`] states; beyond, component by component, exact for components of up to
/// [`BLOCK_DENSE_LIMIT`] states and within [`ITERATIVE_TOLERANCE`] of the value scale for larger
/// ones); for `gamma = 1` the `H`-step sum.
pub fn policy_value(mdp: &Mdp, policy: &Policy, reward: &[f64], opts: &PiOptions) -> Vec<f64> {
    evaluate(mdp, policy, reward, opts, None).0
}

/// The greedy policy for `V` with the tie-break of docs/algorithm.md §5.
/// Actions within `slack` more of the best (twice the Q error of an iterated evaluation) count as
/// tied too.
///
/// # Errors
/// [`Error::Invalid`] naming the first state whose action values are not finite numbers (which
/// [`check_reward`] rules out; this is the last guard, never a panic).
fn greedy(mdp: &Mdp, v: &[f64], gamma: f64, slack: f64) -> Result<Policy> {
    let (next, prob) = mdp.entries();
    let mut q = vec![0.0; mdp.n_actions()];
    (0..mdp.n_states())
        .map(|s| {
            let mut best = f64::NEG_INFINITY;
            for (x, r) in q.iter_mut().zip(mdp.rows_of(s).windows(2)) {
                let (ts, ps) = (&next[r[0]..r[1]], &prob[r[0]..r[1]]);
                *x = gamma * ts.iter().zip(ps).map(|(&t, &p)| p * v[t]).sum::<f64>();
                best = best.max(*x);
            }
            let tol = 1e-12 * best.abs().max(f64::MIN_POSITIVE) + slack;
            q.iter()
                .position(|&x| best.is_finite() && x >= best - tol)
                .ok_or_else(|| {
                    Error::invalid(
                        format!("value[{s}]"),
                        "the action values are not finite numbers: the reward overflows",
                    )
                })
        })
        .collect::<Result<Vec<_>>>()
        .map(Policy)
}

/// Largest magnitude of a policy's value that Policy Iteration works with: a state reward times
/// the horizon (`H` for `gamma = 1`, `1 / (1 - gamma)` otherwise) must stay below it, so that the
/// values, their sums over successors and the Gaussian elimination's intermediates stay finite.
pub const MAX_VALUE: f64 = 1e300;

/// Checks a state reward for Policy Iteration: every entry finite, and the largest value a
/// policy can reach ([`MAX_VALUE`]) representable.
///
/// # Errors
/// [`Error::Invalid`] naming the first entry that is not finite, or the largest one when the
/// values would overflow.
pub fn check_reward(reward: &[f64], opts: &PiOptions) -> Result<()> {
    if let Some(s) = reward.iter().position(|r| !r.is_finite()) {
        return Err(Error::invalid(
            format!("reward[{s}]"),
            format!("{} is not a finite number", reward[s]),
        ));
    }
    let Some((s, r)) = reward
        .iter()
        .map(|r| r.abs())
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(&b.1))
    else {
        return Ok(());
    };
    let scale = if opts.gamma < 1.0 {
        1.0 / (1.0 - opts.gamma)
    } else {
        opts.horizon.max(1) as f64
    };
    if r * scale > MAX_VALUE {
        return Err(Error::invalid(
            format!("reward[{s}]"),
            format!(
                "{:e} is too large: a policy's value (up to {scale:e} times the reward) would exceed {MAX_VALUE:e}",
                reward[s]
            ),
        ));
    }
    Ok(())
}

/// Value-iteration sweeps that warm-start Policy Iteration above [`DENSE_LIMIT`] states.
const WARM_SWEEPS: usize = 4;

/// One Gauss-Seidel sweep of the Bellman optimality operator over the states in increasing (or,
/// with `backward`, decreasing) index order, each state's self-loop solved exactly. With `choice`,
/// also records in each state the first action attaining its new value.
fn bellman_sweep(
    mdp: &Mdp,
    reward: &[f64],
    gamma: f64,
    v: &mut [f64],
    backward: bool,
    mut choice: Option<&mut [usize]>,
) {
    let n = mdp.n_states();
    let (next, prob) = mdp.entries();
    for i in 0..n {
        let s = if backward { n - 1 - i } else { i };
        let (mut best, mut arg) = (f64::NEG_INFINITY, 0);
        for (a, r) in mdp.rows_of(s).windows(2).enumerate() {
            let (mut acc, mut stay) = (0.0, 0.0);
            for (&t, &p) in next[r[0]..r[1]].iter().zip(&prob[r[0]..r[1]]) {
                if t == s {
                    stay += p;
                } else {
                    acc += p * v[t];
                }
            }
            let x = (reward[s] + gamma * acc) / (1.0 - gamma * stay);
            if x > best {
                (best, arg) = (x, a);
            }
        }
        v[s] = best;
        if let Some(c) = choice.as_deref_mut() {
            c[s] = arg;
        }
    }
}

/// Policy Iteration: the optimal deterministic policy for the state reward `reward`.
///
/// # Errors
/// [`Error::Dimension`] for a reward of the wrong length; [`Error::Config`] for `gamma` outside
/// `(0, 1]`; [`Error::Invalid`] for a reward that is not finite or whose values would overflow
/// ([`check_reward`]).
pub fn policy_iteration(mdp: &Mdp, reward: &[f64], opts: &PiOptions) -> Result<Policy> {
    policy_iteration_from(mdp, reward, opts, Policy(vec![0; mdp.n_states()]))
}

/// Every deterministic policy of an MDP with `n_states` states and `n_actions` actions
/// (`A^S` of them: for brute-force checks on small MDPs).
pub fn all_policies(n_states: usize, n_actions: usize) -> impl Iterator<Item = Policy> {
    let total = n_actions.pow(n_states as u32);
    (0..total).map(move |mut k| {
        Policy(
            (0..n_states)
                .map(|_| {
                    let x = k % n_actions;
                    k /= n_actions;
                    x
                })
                .collect(),
        )
    })
}

/// [`policy_iteration`] started from `init` (a warm start: the answer is the same optimal policy,
/// reached in fewer improvement steps when `init` is close to it).
///
/// # Errors
/// As [`policy_iteration`], and [`Error::Dimension`] / [`Error::Invalid`] for an `init` that does not fit.
pub fn policy_iteration_from(
    mdp: &Mdp,
    reward: &[f64],
    opts: &PiOptions,
    init: Policy,
) -> Result<Policy> {
    if reward.len() != mdp.n_states() {
        return Err(Error::Dimension {
            what: "reward",
            got: reward.len(),
            expected: mdp.n_states(),
        });
    }
    if !(opts.gamma > 0.0 && opts.gamma <= 1.0) {
        return Err(Error::Config {
            name: "gamma",
            message: format!("must lie in (0, 1], got {}", opts.gamma),
        });
    }
    init.check(mdp)?;
    check_reward(reward, opts)?;
    let mut policy = init;
    let mut warm: Option<Vec<f64>> = None;
    if opts.gamma < 1.0 && mdp.n_states() > DENSE_LIMIT {
        // A few Gauss-Seidel value-iteration sweeps from the start policy's value carry the
        // reward across the state space in both index orders, and the last sweep's maximising
        // actions are where Policy Iteration starts: close to its answer, which is still Policy
        // Iteration's fixed point.
        let (mut v, _) = evaluate(mdp, &policy, reward, opts, None);
        for k in 0..WARM_SWEEPS {
            let last = (k + 1 == WARM_SWEEPS).then_some(&mut policy.0[..]);
            bellman_sweep(mdp, reward, opts.gamma, &mut v, k % 2 == 1, last);
        }
        warm = Some(v);
    }
    for _ in 0..opts.max_iterations.max(1) {
        let (v, error) = evaluate(mdp, &policy, reward, opts, warm.as_deref());
        let next = greedy(mdp, &v, opts.gamma, 2.0 * opts.gamma * error)?;
        if next == policy {
            break;
        }
        policy = next;
        warm = Some(v);
    }
    Ok(policy)
}

/// The exact discounted visit weights of `policy` over horizon `H`: `x = sum_{h<H} gamma^h mu0 P_pi^h`,
/// by `H` sparse vector-matrix products that touch only the states the distribution reaches (in
/// increasing state order, so the sums do not depend on the size of the rest of the MDP).
pub fn occupancy(mdp: &Mdp, policy: &Policy, gamma: f64, horizon: usize) -> Vec<f64> {
    let n = mdp.n_states();
    let mut dist = vec![0.0; n];
    let mut active: Vec<usize> = Vec::new();
    for &(s, p) in mdp.start() {
        dist[s] = p;
        active.push(s);
    }
    let mut acc = vec![0.0; n];
    let mut next = vec![0.0; n];
    let mut next_active: Vec<usize> = Vec::new();
    let mut g = 1.0;
    for h in 0..horizon {
        for &s in &active {
            acc[s] += g * dist[s];
        }
        if h + 1 == horizon {
            break;
        }
        next_active.clear();
        for &s in &active {
            let d = dist[s];
            if d != 0.0 {
                let (ts, ps) = mdp.transitions(s, policy.action(s));
                for (&t, &p) in ts.iter().zip(ps) {
                    if next[t] == 0.0 {
                        next_active.push(t);
                    }
                    next[t] += d * p;
                }
            }
        }
        next_active.sort_unstable();
        next_active.dedup();
        for &s in &active {
            dist[s] = 0.0;
        }
        std::mem::swap(&mut dist, &mut next);
        std::mem::swap(&mut active, &mut next_active);
        g *= gamma;
    }
    acc
}

/// `u_bar`: the expected discounted feature vector of `policy` from `mu0` over horizon `H`,
/// divided by the discount mass when `normalize` is set (docs/algorithm.md §1).
pub fn expected_features(
    mdp: &Mdp,
    policy: &Policy,
    gamma: f64,
    horizon: usize,
    normalize: bool,
) -> Vec<f64> {
    mdp.features_of_visits(&occupancy(mdp, policy, gamma, horizon), normalize)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mdp::{Behaviour, sample_trajectory};
    use crate::rng::stream;
    use rand::RngExt;

    /// A random MDP with `s` states, `a` actions, up to 3 successors per row.
    fn random_mdp(seed: u64, s: usize, a: usize) -> Mdp {
        let mut rng = stream(seed, &[99]);
        let transitions: Vec<Vec<Vec<(usize, f64)>>> = (0..s)
            .map(|_| {
                (0..a)
                    .map(|_| {
                        let k = rng.random_range(1..=3usize);
                        let raw: Vec<f64> = (0..k).map(|_| rng.random::<f64>() + 0.1).collect();
                        let tot: f64 = raw.iter().sum();
                        raw.iter()
                            .map(|p| (rng.random_range(0..s), p / tot))
                            .collect()
                    })
                    .collect()
            })
            .collect();
        Mdp::new(s, a, &transitions, &[(0, 0.5), (s - 1, 0.5)]).unwrap()
    }

    #[test]
    fn policy_iteration_matches_brute_force_on_small_random_mdps() {
        let opts = PiOptions {
            gamma: 0.9,
            ..PiOptions::default()
        };
        for seed in 0..30 {
            let (s, a) = (3 + (seed % 3) as usize, 2 + (seed % 2) as usize);
            let mdp = random_mdp(seed, s, a);
            let mut rng = stream(seed, &[7]);
            let reward: Vec<f64> = (0..s).map(|_| rng.random::<f64>() - 0.5).collect();
            let pi = policy_iteration(&mdp, &reward, &opts).unwrap();
            let v = policy_value(&mdp, &pi, &reward, &opts);
            let warm = policy_iteration_from(&mdp, &reward, &opts, Policy(vec![a - 1; s])).unwrap();
            let vw = policy_value(&mdp, &warm, &reward, &opts);
            for other in all_policies(s, a) {
                let vo = policy_value(&mdp, &other, &reward, &opts);
                for st in 0..s {
                    assert!((vw[st] - v[st]).abs() < 1e-9, "warm start differs");
                    assert!(
                        v[st] >= vo[st] - 1e-9,
                        "seed {seed}: PI policy {pi:?} beaten at state {st} by {other:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn dense_and_iterative_evaluation_agree() {
        let mdp = random_mdp(3, 6, 2);
        let reward = vec![1.0, -1.0, 0.5, 0.0, 2.0, -0.3];
        let pi = Policy(vec![0, 1, 0, 1, 1, 0]);
        let opts = PiOptions {
            gamma: 0.9,
            ..PiOptions::default()
        };
        let dense = solve_dense(&mdp, &pi, &reward, 0.9);
        let mut v = vec![0.0; 6];
        for _ in 0..2000 {
            v = (0..6)
                .map(|s| reward[s] + 0.9 * expect_next(&mdp, s, pi.action(s), &v))
                .collect();
        }
        for s in 0..6 {
            assert!((dense[s] - v[s]).abs() < 1e-9);
        }
        // the value is also the occupancy-weighted reward over a long horizon
        let occ = occupancy(&mdp, &pi, 0.9, 2000);
        let from_occ: f64 = occ.iter().zip(&reward).map(|(x, r)| x * r).sum();
        let from_v: f64 = mdp.start().iter().map(|&(s, p)| p * dense[s]).sum();
        assert!((from_occ - from_v).abs() < 1e-9);
        // above DENSE_LIMIT states, policy_value iterates: it must agree with the dense solve
        let big = random_mdp(4, DENSE_LIMIT + 20, 2);
        let reward: Vec<f64> = (0..big.n_states())
            .map(|s| (s as f64 * 0.37).sin())
            .collect();
        let pi = Policy((0..big.n_states()).map(|s| s % 2).collect());
        let iterative = policy_value(&big, &pi, &reward, &opts);
        let dense = solve_dense(&big, &pi, &reward, opts.gamma);
        for s in 0..big.n_states() {
            assert!((iterative[s] - dense[s]).abs() < 1e-9, "state {s}");
        }
    }

    /// A random MDP whose states are mostly in small components: each state moves to a few
    /// states of lower index, to itself, and (for a few states) into a larger cycle.
    fn layered_mdp(seed: u64, s: usize, a: usize) -> Mdp {
        let mut rng = stream(seed, &[98]);
        let transitions: Vec<Vec<Vec<(usize, f64)>>> = (0..s)
            .map(|i| {
                (0..a)
                    .map(|_| {
                        let k = rng.random_range(1..=3usize);
                        let raw: Vec<f64> = (0..k).map(|_| rng.random::<f64>() + 0.1).collect();
                        let tot: f64 = raw.iter().sum();
                        raw.iter()
                            .map(|p| {
                                let t = match rng.random_range(0..10) {
                                    0 => i,
                                    1 => (i + 1) % s,
                                    _ => rng.random_range(0..=i),
                                };
                                (t, p / tot)
                            })
                            .collect()
                    })
                    .collect()
            })
            .collect();
        Mdp::new(s, a, &transitions, &[(s - 1, 1.0)]).unwrap()
    }

    #[test]
    fn sparse_evaluation_and_policy_iteration_agree_with_the_dense_solve() {
        let opts = PiOptions {
            gamma: 0.95,
            ..PiOptions::default()
        };
        for seed in 0..12u64 {
            let n = [20, 63, 150, 300][seed as usize % 4];
            // one giant component (random successors) and many small ones (layered)
            for mdp in [random_mdp(seed, n, 3), layered_mdp(seed, n, 3)] {
                let mut rng = stream(seed, &[5]);
                let reward: Vec<f64> = (0..n).map(|_| rng.random::<f64>() - 0.3).collect();
                let pi = Policy((0..n).map(|_| rng.random_range(0..3)).collect());
                let dense = solve_dense(&mdp, &pi, &reward, opts.gamma);
                let (sparse, err) = evaluate_sparse(&mdp, &pi, &reward, opts.gamma, None);
                let scale = 0.7 / (1.0 - opts.gamma);
                assert!(err <= 1e-10 * scale, "error bound {err}");
                for s in 0..n {
                    assert!(
                        (dense[s] - sparse[s]).abs() <= 1e-9 * scale,
                        "seed {seed}, n {n}, state {s}: {} vs {}",
                        dense[s],
                        sparse[s]
                    );
                }
                // Policy Iteration with the dense solve throughout, against the sparse path
                let mut exact = Policy(vec![0; n]);
                loop {
                    let v = solve_dense(&mdp, &exact, &reward, opts.gamma);
                    let next = greedy(&mdp, &v, opts.gamma, 0.0).unwrap();
                    if next == exact {
                        break;
                    }
                    exact = next;
                }
                let mut sparse_pi = Policy(vec![0; n]);
                let mut warm: Option<Vec<f64>> = None;
                loop {
                    let (v, e) =
                        evaluate_sparse(&mdp, &sparse_pi, &reward, opts.gamma, warm.as_deref());
                    let next = greedy(&mdp, &v, opts.gamma, 2.0 * opts.gamma * e).unwrap();
                    if next == sparse_pi {
                        break;
                    }
                    sparse_pi = next;
                    warm = Some(v);
                }
                let ve = solve_dense(&mdp, &exact, &reward, opts.gamma);
                let vs = solve_dense(&mdp, &sparse_pi, &reward, opts.gamma);
                for s in 0..n {
                    assert!(
                        (ve[s] - vs[s]).abs() <= 1e-9 * scale,
                        "seed {seed}, n {n}, state {s}"
                    );
                }
                // and the public entry point, warm-started or not, gives an optimal policy too
                let public = policy_iteration(&mdp, &reward, &opts).unwrap();
                let warm = policy_iteration_from(&mdp, &reward, &opts, pi.clone()).unwrap();
                let (vp, vw) = (
                    solve_dense(&mdp, &public, &reward, opts.gamma),
                    solve_dense(&mdp, &warm, &reward, opts.gamma),
                );
                for s in 0..n {
                    assert!((ve[s] - vp[s]).abs() <= 1e-9 * scale);
                    assert!((ve[s] - vw[s]).abs() <= 1e-9 * scale);
                }
            }
        }
    }

    #[test]
    fn components_come_successors_first() {
        for seed in 0..6 {
            let mdp = layered_mdp(seed, 120, 2);
            let pi = Policy((0..120).map(|s| (s + seed as usize) % 2).collect());
            let (order, starts) = components(&mdp, &pi);
            let mut comp = vec![usize::MAX; 120];
            for k in 0..starts.len() - 1 {
                for &s in &order[starts[k]..starts[k + 1]] {
                    comp[s] = k;
                }
            }
            assert!(comp.iter().all(|&c| c != usize::MAX), "every state once");
            for s in 0..120 {
                for &t in mdp.transitions(s, pi.action(s)).0 {
                    assert!(
                        comp[t] <= comp[s],
                        "edge {s} -> {t} goes to a later component"
                    );
                }
            }
        }
    }

    #[test]
    fn occupancy_matches_monte_carlo_rollouts() {
        let mdp = random_mdp(11, 5, 2);
        let pi = Policy(vec![1, 0, 1, 1, 0]);
        let (gamma, h) = (0.9, 30);
        let exact = expected_features(&mdp, &pi, gamma, h, false);
        let mut rng = stream(5, &[]);
        let k = 40_000;
        let mut mc = [0.0; 5];
        for _ in 0..k {
            let states = sample_trajectory(&mdp, &Behaviour::Policy(pi.clone()), h, &mut rng);
            let u = mdp.trajectory_features(&states, gamma, false).unwrap();
            mc.iter_mut().zip(&u).for_each(|(m, x)| *m += x / k as f64);
        }
        let total: f64 = exact.iter().sum();
        assert!((total - (1.0 - 0.9f64.powi(30)) / 0.1).abs() < 1e-9);
        for s in 0..5 {
            // standard error of each coordinate is below 10 / sqrt(k) = 0.05; allow ~4 sigma of a tighter bound
            assert!(
                (mc[s] - exact[s]).abs() < 0.06,
                "state {s}: mc {} vs exact {}",
                mc[s],
                exact[s]
            );
        }
    }

    #[test]
    fn undiscounted_policy_iteration_uses_the_horizon() {
        // chain 0 -> 1 -> 2 (absorbing); action 1 stays. Reward only in 2.
        let t = vec![
            vec![vec![(1, 1.0)], vec![(0, 1.0)]],
            vec![vec![(2, 1.0)], vec![(1, 1.0)]],
            vec![vec![(2, 1.0)], vec![(2, 1.0)]],
        ];
        let mdp = Mdp::new(3, 2, &t, &[(0, 1.0)]).unwrap();
        let opts = PiOptions {
            gamma: 1.0,
            horizon: 10,
            ..PiOptions::default()
        };
        let pi = policy_iteration(&mdp, &[0.0, 0.0, 1.0], &opts).unwrap();
        assert_eq!(pi.0[..2], [0, 0]);
        assert!(
            policy_iteration(&mdp, &[0.0, 0.0, 1.0], &PiOptions { gamma: 1.5, ..opts }).is_err()
        );
    }

    #[test]
    fn policy_iteration_refuses_rewards_it_cannot_use_instead_of_panicking() {
        let t = vec![
            vec![vec![(1, 1.0)], vec![(0, 1.0)]],
            vec![vec![(0, 1.0)], vec![(1, 1.0)]],
        ];
        let mdp = Mdp::new(2, 2, &t, &[(0, 1.0)]).unwrap();
        for gamma in [0.95, 1.0] {
            let opts = PiOptions {
                gamma,
                horizon: 300,
                ..PiOptions::default()
            };
            for bad in [
                f64::NAN,
                f64::INFINITY,
                f64::NEG_INFINITY,
                1e308,
                -1.7976931348623157e308,
            ] {
                let e = policy_iteration(&mdp, &[0.0, bad], &opts)
                    .expect_err("a reward that is not finite, or whose values overflow");
                assert!(e.to_string().starts_with("reward[1]: "), "{e}");
            }
            // A reward just within the bound is solved as its unit-scale copy is.
            let r = MAX_VALUE / 300.0 / 2.0;
            assert_eq!(
                policy_iteration(&mdp, &[0.0, r], &opts).unwrap(),
                policy_iteration(&mdp, &[0.0, 1.0], &opts).unwrap()
            );
        }
    }
}
