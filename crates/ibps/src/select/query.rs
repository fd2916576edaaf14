//! Query iteration's memory within one selection step: every Policy Iteration solve and every
//! policy's evaluation, shared across restarts.

use std::collections::HashMap;

use super::SelectOptions;
use crate::criteria::Scorer;
use crate::error::Result;
use crate::mdp::{Mdp, Policy, expected_features, policy_iteration, policy_iteration_from};
use crate::posterior::Posterior;

/// What query iteration learned about one policy.
#[derive(Clone)]
pub(super) struct Node {
    pub(super) u_bar: Vec<f64>,
    eus: f64,
    /// `<w_i, u_bar>` for the live particles, kept for `w_next`.
    utilities: Vec<f64>,
}

/// Caches Policy Iteration solves and policy evaluations within one selection step.
pub struct QueryCache<'a> {
    mdp: &'a Mdp,
    pub(super) scorer: Scorer<'a>,
    opts: SelectOptions,
    nodes: HashMap<Policy, Node>,
    next: HashMap<Policy, Option<Policy>>,
    /// Every solve so far: the unit reward weights and the optimal policy, for warm starts.
    solved: Vec<(Vec<f64>, Policy)>,
    /// The answer for each reward weight vector solved so far, by its bits: restarts often draw
    /// the same particle `w_0`, and policies whose utilities pick the same particles give the
    /// same `w_{k+1}`.
    answers: HashMap<Vec<u64>, Policy>,
    pub(super) solves: usize,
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
            solved: Vec::new(),
            answers: HashMap::new(),
            solves: 0,
        }
    }

    /// Policy Iteration for the reward `<w, phi>`, warm-started from the policy solved so far
    /// for the reward weights closest in direction to `w` (or from `fallback`). The answer does
    /// not depend on the start (ties go to the lowest action), only the number of improvement
    /// steps does; weights solved before (bit for bit) get their answer from the cache.
    fn solve(&mut self, w: &[f64], fallback: Option<&Policy>) -> Result<Policy> {
        let key: Vec<u64> = w.iter().map(|x| x.to_bits()).collect();
        if let Some(p) = self.answers.get(&key) {
            return Ok(p.clone());
        }
        self.solves += 1;
        let norm = crate::sphere::norm(w);
        let unit: Vec<f64> = w.iter().map(|x| x / norm).collect();
        let nearest = self
            .solved
            .iter()
            .map(|(v, p)| (crate::sphere::dot(v, &unit), p))
            .max_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, p)| p);
        let reward = self.mdp.reward(w)?;
        let pi = match nearest.or(fallback) {
            Some(init) => policy_iteration_from(self.mdp, &reward, &self.opts.pi(), init.clone())?,
            None => policy_iteration(self.mdp, &reward, &self.opts.pi())?,
        };
        self.solved.push((unit, pi.clone()));
        self.answers.insert(key, pi.clone());
        Ok(pi)
    }

    pub(super) fn node(&mut self, pi: &Policy) -> &Node {
        if !self.nodes.contains_key(pi) {
            let u_bar = expected_features(
                self.mdp,
                pi,
                self.opts.gamma,
                self.opts.horizon,
                self.opts.normalize,
            );
            let utilities = self.scorer.utilities(&u_bar);
            let eus = self.scorer.eus_nl_of(&utilities);
            self.nodes.insert(
                pi.clone(),
                Node {
                    u_bar,
                    eus,
                    utilities,
                },
            );
        }
        &self.nodes[pi]
    }

    /// `pi_{k+1}` from `pi_k`, or `None` when `w_{k+1} = 0`.
    fn successor(&mut self, pi: &Policy) -> Result<Option<Policy>> {
        if let Some(n) = self.next.get(pi) {
            return Ok(n.clone());
        }
        // w_{k+1} is only needed for policies the iteration moves on from.
        self.node(pi);
        let w = self.scorer.next_of(&self.nodes[pi].utilities);
        let n = if w.iter().all(|&x| x == 0.0) {
            None
        } else {
            Some(self.solve(&w, Some(pi))?)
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
        let mut pi = self.solve(w0, None)?;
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
