//! Policy Iteration and exact discounted occupancies (paper section 2.3, SPEC section 5).
//!
//! The value of a policy for the state reward `r` satisfies `V = r + gamma P_pi V` (the reward
//! counts in every visited state, `s_0` included). For `gamma < 1` Policy Iteration solves this
//! system exactly (dense Gaussian elimination up to [`DENSE_LIMIT`] states, iterative evaluation
//! beyond); for `gamma = 1` the value is the `H`-step sum `sum_{h<H} P_pi^h r`.
//!
//! Ties in the greedy step go to the lowest action index among actions within a relative `1e-12`
//! of the best, so the answer is a deterministic function of the reward.

use serde::{Deserialize, Serialize};

use super::{Mdp, Policy};
use crate::error::{Error, Result};

/// Above this many states, policy evaluation iterates instead of solving a dense system.
pub const DENSE_LIMIT: usize = 400;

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

/// The value `V` of `policy` for the state reward `reward`.
pub fn policy_value(mdp: &Mdp, policy: &Policy, reward: &[f64], opts: &PiOptions) -> Vec<f64> {
    let n = mdp.n_states();
    if opts.gamma < 1.0 && n <= DENSE_LIMIT {
        return solve_dense(mdp, policy, reward, opts.gamma);
    }
    let steps = if opts.gamma < 1.0 {
        // enough sweeps for gamma^k below 1e-14
        ((1e-14f64).ln() / opts.gamma.ln()).ceil() as usize
    } else {
        opts.horizon
    };
    let mut v = vec![0.0; n];
    let mut next_v = vec![0.0; n];
    for _ in 0..steps {
        for s in 0..n {
            next_v[s] = reward[s] + opts.gamma * expect_next(mdp, s, policy.action(s), &v);
        }
        std::mem::swap(&mut v, &mut next_v);
    }
    v
}

/// The greedy policy for `V` with the SPEC's tie-break.
fn greedy(mdp: &Mdp, v: &[f64], gamma: f64) -> Policy {
    let mut q = vec![0.0; mdp.n_actions()];
    Policy(
        (0..mdp.n_states())
            .map(|s| {
                q.iter_mut()
                    .enumerate()
                    .for_each(|(a, x)| *x = gamma * expect_next(mdp, s, a, v));
                let best = q.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let tol = 1e-12 * best.abs().max(f64::MIN_POSITIVE);
                q.iter()
                    .position(|&x| x >= best - tol)
                    .expect("some action attains the max")
            })
            .collect(),
    )
}

/// Policy Iteration: the optimal deterministic policy for the state reward `reward`.
///
/// # Errors
/// [`Error::Dimension`] for a reward of the wrong length; [`Error::Config`] for `gamma` outside `(0, 1]`.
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
    let mut policy = init;
    for _ in 0..opts.max_iterations.max(1) {
        let v = policy_value(mdp, &policy, reward, opts);
        let next = greedy(mdp, &v, opts.gamma);
        if next == policy {
            break;
        }
        policy = next;
    }
    Ok(policy)
}

/// The exact discounted visit weights of `policy` over horizon `H`: `x = sum_{h<H} gamma^h mu0 P_pi^h`,
/// by `H` sparse vector-matrix products.
pub fn occupancy(mdp: &Mdp, policy: &Policy, gamma: f64, horizon: usize) -> Vec<f64> {
    let n = mdp.n_states();
    let mut dist = vec![0.0; n];
    for &(s, p) in mdp.start() {
        dist[s] = p;
    }
    let mut acc = vec![0.0; n];
    let mut next = vec![0.0; n];
    let mut g = 1.0;
    for h in 0..horizon {
        acc.iter_mut().zip(&dist).for_each(|(a, d)| *a += g * d);
        if h + 1 == horizon {
            break;
        }
        next.iter_mut().for_each(|x| *x = 0.0);
        for s in 0..n {
            let d = dist[s];
            if d != 0.0 {
                let (ts, ps) = mdp.transitions(s, policy.action(s));
                for (&t, &p) in ts.iter().zip(ps) {
                    next[t] += d * p;
                }
            }
        }
        std::mem::swap(&mut dist, &mut next);
        g *= gamma;
    }
    acc
}

/// `u_bar`: the expected discounted feature vector of `policy` from `mu0` over horizon `H`,
/// L1-normalised when `normalize` is set (SPEC 5, step 3).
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
}
