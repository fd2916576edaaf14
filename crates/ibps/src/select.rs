//! Choosing the next policy to demonstrate: query iteration with restarts (paper sections 2.3 and
//! 2.5, SPEC 5).
//!
//! For each of `R` restarts: sample `w_0` from the posterior; then repeat
//! `pi_k = PI(<w_k, phi>)`, `u_bar_k = u_bar(pi_k)`, `w_{k+1} = sum omega_i w_i 1{<w_i, u_bar_k - u_best> > 0}`
//! until a fixed point, until `EUS_NL` stops increasing (the candidate is then the last strictly
//! improving policy), until `w_{k+1} = 0`, or after `K_max` Policy Iteration solves. `EUS_NL`
//! never decreases along the iteration (supplementary Claim 1).
//!
//! Among the candidates (policies with the same `u_bar` are one candidate), the chosen one has the
//! best average `EUS_NL` over `m` trajectories sampled from it in the learner's tabular model
//! (`m = 0`: `EUS_NL(u_bar)`, the Jensen lower bound).
//!
//! Everything `w_{k+1}` and `pi_{k+1}` depend on is a function of `pi_k`, so the work for a policy
//! is cached across restarts: restarts that meet a policy already seen cost nothing more.

use std::collections::HashMap;

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::mdp::{
    Behaviour, Mdp, PiOptions, Policy, expected_features, policy_iteration, sample_trajectory,
};
use crate::posterior::Posterior;
use crate::sphere::dot;

/// Settings of the selection step; `Default` is the paper's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SelectOptions {
    /// Restarts `R`.
    pub restarts: usize,
    /// Policy Iteration solves per restart, at most (`K_max`).
    pub k_max: usize,
    /// Trajectories `m` sampled to score each candidate (0: score `u_bar`).
    pub samples: usize,
    /// Demonstration horizon `H`.
    pub horizon: usize,
    /// Discount `gamma` in `(0, 1]`.
    pub gamma: f64,
    /// L1-normalise trajectory features.
    pub normalize: bool,
}

impl Default for SelectOptions {
    fn default() -> Self {
        SelectOptions {
            restarts: 50,
            k_max: 20,
            samples: 10,
            horizon: 300,
            gamma: 0.95,
            normalize: true,
        }
    }
}

impl SelectOptions {
    /// The Policy Iteration options these settings imply.
    pub fn pi(&self) -> PiOptions {
        PiOptions {
            gamma: self.gamma,
            horizon: self.horizon,
            ..PiOptions::default()
        }
    }

    /// Checks every field.
    ///
    /// # Errors
    /// [`Error::Config`] naming the first field out of range.
    pub fn validate(&self) -> Result<()> {
        let bad = |name, message: String| Err(Error::Config { name, message });
        if self.restarts == 0 {
            return bad("restarts", "needs at least one restart".into());
        }
        if self.k_max == 0 {
            return bad("k_max", "needs at least one Policy Iteration solve".into());
        }
        if self.horizon == 0 {
            return bad("horizon", "must be at least 1".into());
        }
        if !(self.gamma > 0.0 && self.gamma <= 1.0) {
            return bad("gamma", format!("must lie in (0, 1], got {}", self.gamma));
        }
        Ok(())
    }
}

/// How the learner chooses the next policy to demonstrate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Strategy {
    /// The paper's: query iteration on `EUS_NL`, candidates scored by sampled `EUS_NL` (SPEC 5).
    #[default]
    Eus,
}

impl std::fmt::Display for Strategy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Strategy::Eus => "eus",
        })
    }
}

impl std::str::FromStr for Strategy {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        serde_json::from_value(serde_json::Value::String(s.to_string())).map_err(|_| {
            Error::Config {
                name: "strategy",
                message: format!("unknown strategy `{s}`"),
            }
        })
    }
}

/// Chooses the next policy with `strategy`.
///
/// # Errors
/// The errors of [`select`].
pub fn select_with<R: Rng + ?Sized>(
    strategy: Strategy,
    mdp: &Mdp,
    post: &Posterior,
    u_best: &[f64],
    opts: &SelectOptions,
    rng: &mut R,
) -> Result<Selection> {
    match strategy {
        Strategy::Eus => select(mdp, post, u_best, opts, rng),
    }
}

/// One candidate policy found by query iteration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    /// The policy.
    pub policy: Policy,
    /// Its expected discounted feature vector.
    pub u_bar: Vec<f64>,
    /// `EUS_NL(u_bar; u_best)`.
    pub eus_nl: f64,
    /// The average `EUS_NL` over the sampled trajectories (the selection score).
    pub score: f64,
    /// How many restarts ended on it.
    pub restarts: usize,
}

/// The outcome of [`select`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Selection {
    /// The policy to demonstrate next.
    pub policy: Policy,
    /// Its score.
    pub score: f64,
    /// Every distinct candidate, in the order first found.
    pub candidates: Vec<Candidate>,
    /// Policy Iteration solves actually run (the rest came from the cache).
    pub solves: usize,
}

/// Scores feature vectors against the posterior with `<w_i, u_best>` precomputed, skipping
/// particles of zero weight.
pub struct Scorer<'a> {
    post: &'a Posterior,
    alive: Vec<usize>,
    best: Vec<f64>,
}

impl<'a> Scorer<'a> {
    /// Prepares scoring against `u_best`.
    pub fn new(post: &'a Posterior, u_best: &[f64]) -> Self {
        let alive: Vec<usize> = (0..post.n()).filter(|&i| post.weights()[i] > 0.0).collect();
        let best = alive.iter().map(|&i| dot(post.point(i), u_best)).collect();
        Scorer { post, alive, best }
    }

    /// `<w_i, u>` for the live particles, using the sparsity of `u` when it pays.
    fn utilities(&self, u: &[f64]) -> Vec<f64> {
        let nz: Vec<usize> = (0..u.len()).filter(|&j| u[j] != 0.0).collect();
        if nz.len() * 2 < u.len() {
            self.alive
                .iter()
                .map(|&i| {
                    let p = self.post.point(i);
                    nz.iter().map(|&j| p[j] * u[j]).sum()
                })
                .collect()
        } else {
            self.alive
                .iter()
                .map(|&i| dot(self.post.point(i), u))
                .collect()
        }
    }

    /// `EUS_NL(u; u_best)`.
    pub fn eus_nl(&self, u: &[f64]) -> f64 {
        let w = self.post.weights();
        self.utilities(u)
            .iter()
            .zip(&self.best)
            .zip(&self.alive)
            .map(|((&b, &a), &i)| w[i] * b.max(a))
            .sum()
    }

    /// `EUS_NL(u; u_best)` and `w_next = sum omega_i w_i 1{<w_i, u - u_best> > 0}`.
    pub fn eus_nl_and_next(&self, u: &[f64]) -> (f64, Vec<f64>) {
        let w = self.post.weights();
        let mut next = vec![0.0; self.post.dim()];
        let mut eus = 0.0;
        for ((&b, &a), &i) in self.utilities(u).iter().zip(&self.best).zip(&self.alive) {
            eus += w[i] * b.max(a);
            if b > a {
                next.iter_mut()
                    .zip(self.post.point(i))
                    .for_each(|(n, x)| *n += w[i] * x);
            }
        }
        (eus, next)
    }
}

/// What query iteration learned about one policy.
#[derive(Clone)]
struct Node {
    u_bar: Vec<f64>,
    eus: f64,
    w_next: Vec<f64>,
}

/// Caches Policy Iteration solves and policy evaluations within one selection step.
pub struct QueryCache<'a> {
    mdp: &'a Mdp,
    scorer: Scorer<'a>,
    opts: SelectOptions,
    nodes: HashMap<Policy, Node>,
    next: HashMap<Policy, Option<Policy>>,
    solves: usize,
}

impl<'a> QueryCache<'a> {
    /// An empty cache for one (posterior, `u_best`) pair.
    pub fn new(mdp: &'a Mdp, post: &'a Posterior, u_best: &[f64], opts: SelectOptions) -> Self {
        QueryCache {
            mdp,
            scorer: Scorer::new(post, u_best),
            opts,
            nodes: HashMap::new(),
            next: HashMap::new(),
            solves: 0,
        }
    }

    fn solve(&mut self, w: &[f64]) -> Result<Policy> {
        self.solves += 1;
        policy_iteration(self.mdp, &self.mdp.reward(w)?, &self.opts.pi())
    }

    fn node(&mut self, pi: &Policy) -> &Node {
        if !self.nodes.contains_key(pi) {
            let u_bar = expected_features(
                self.mdp,
                pi,
                self.opts.gamma,
                self.opts.horizon,
                self.opts.normalize,
            );
            let (eus, w_next) = self.scorer.eus_nl_and_next(&u_bar);
            self.nodes.insert(pi.clone(), Node { u_bar, eus, w_next });
        }
        &self.nodes[pi]
    }

    /// `pi_{k+1}` from `pi_k`, or `None` when `w_{k+1} = 0`.
    fn successor(&mut self, pi: &Policy) -> Result<Option<Policy>> {
        if let Some(n) = self.next.get(pi) {
            return Ok(n.clone());
        }
        let w = self.node(pi).w_next.clone();
        let n = if w.iter().all(|&x| x == 0.0) {
            None
        } else {
            Some(self.solve(&w)?)
        };
        self.next.insert(pi.clone(), n.clone());
        Ok(n)
    }

    /// Runs query iteration from `w0` and returns the visited policies with their `EUS_NL`.
    /// With `stop_when_flat`, it stops (as the selection does) at the first policy whose
    /// `EUS_NL` does not strictly increase, which is then left out; without it, it runs until a
    /// fixed point, `w = 0` or `K_max` solves (used to check Claim 1).
    ///
    /// # Errors
    /// Errors of Policy Iteration (a dimension mismatch).
    pub fn iterate(&mut self, w0: &[f64], stop_when_flat: bool) -> Result<Vec<(Policy, f64)>> {
        let mut pi = self.solve(w0)?;
        let mut trace = vec![(pi.clone(), self.node(&pi).eus)];
        for _ in 1..self.opts.k_max {
            let Some(next) = self.successor(&pi)? else {
                break;
            };
            self.node(&next);
            let same = next == pi || self.nodes[&next].u_bar == self.nodes[&pi].u_bar;
            if same {
                break;
            }
            let eus = self.node(&next).eus;
            if stop_when_flat && eus <= trace.last().expect("non-empty").1 {
                break;
            }
            trace.push((next.clone(), eus));
            pi = next;
        }
        Ok(trace)
    }
}

/// Chooses the next policy to demonstrate (SPEC 5).
///
/// # Errors
/// [`Error::Config`] for invalid options; [`Error::Dimension`] when `u_best` does not fit.
pub fn select<R: Rng + ?Sized>(
    mdp: &Mdp,
    post: &Posterior,
    u_best: &[f64],
    opts: &SelectOptions,
    rng: &mut R,
) -> Result<Selection> {
    opts.validate()?;
    if u_best.len() != mdp.dim() || post.dim() != mdp.dim() {
        return Err(Error::Dimension {
            what: "u_best",
            got: u_best.len(),
            expected: mdp.dim(),
        });
    }
    let mut cache = QueryCache::new(mdp, post, u_best, *opts);
    let mut candidates: Vec<Candidate> = Vec::new();
    for _ in 0..opts.restarts {
        // step 1: w_0 sampled from the posterior
        let w0 = post.point(post.sample_index(rng)).to_vec();
        let trace = cache.iterate(&w0, true)?;
        let (pi, eus) = trace
            .last()
            .expect("query iteration visits at least one policy")
            .clone();
        let u_bar = cache.node(&pi).u_bar.clone();
        match candidates.iter_mut().find(|c| c.u_bar == u_bar) {
            Some(c) => c.restarts += 1,
            None => candidates.push(Candidate {
                policy: pi,
                u_bar,
                eus_nl: eus,
                score: eus,
                restarts: 1,
            }),
        }
    }
    // Final choice: the best empirical average EUS_NL over m sampled trajectories.
    if opts.samples > 0 {
        for c in &mut candidates {
            let behaviour = Behaviour::Policy(c.policy.clone());
            let mut total = 0.0;
            for _ in 0..opts.samples {
                let states = sample_trajectory(mdp, &behaviour, opts.horizon, rng);
                let u = mdp.trajectory_features(&states, opts.gamma, opts.normalize)?;
                total += cache.scorer.eus_nl(&u);
            }
            c.score = total / opts.samples as f64;
        }
    }
    let best = candidates
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.score.total_cmp(&b.1.score).then(b.0.cmp(&a.0)))
        .map(|(i, _)| i)
        .expect("at least one restart");
    Ok(Selection {
        policy: candidates[best].policy.clone(),
        score: candidates[best].score,
        candidates,
        solves: cache.solves,
    })
}
