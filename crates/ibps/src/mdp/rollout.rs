//! Sampling trajectories, and the [`Environment`] trait for worlds that demonstrate policies.

use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use super::{Mdp, Policy};

/// What the robot is asked to demonstrate.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", content = "actions")]
pub enum Behaviour {
    /// A uniformly random stochastic policy: a fresh uniform action at every step (the first
    /// demonstration, docs/algorithm.md §6).
    UniformRandom,
    /// A deterministic stationary policy.
    Policy(Policy),
}

impl Behaviour {
    /// The action to take in `s`.
    pub fn act<R: Rng + ?Sized>(&self, s: usize, n_actions: usize, rng: &mut R) -> usize {
        match self {
            Behaviour::UniformRandom => rng.random_range(0..n_actions),
            Behaviour::Policy(p) => p.action(s),
        }
    }
}

/// Draws an index from a sparse distribution given as parallel slices.
fn draw<R: Rng + ?Sized>(items: &[usize], probs: &[f64], rng: &mut R) -> usize {
    let mut u: f64 = rng.random();
    for (&s, &p) in items.iter().zip(probs) {
        if u < p {
            return s;
        }
        u -= p;
    }
    *items.last().expect("validated rows are non-empty")
}

/// A start state drawn from `mu0`.
pub fn sample_start<R: Rng + ?Sized>(mdp: &Mdp, rng: &mut R) -> usize {
    let (states, probs): (Vec<usize>, Vec<f64>) = mdp.start().iter().copied().unzip();
    draw(&states, &probs, rng)
}

/// A next state drawn from `P(. | s, a)`.
pub fn sample_step<R: Rng + ?Sized>(mdp: &Mdp, s: usize, a: usize, rng: &mut R) -> usize {
    let (next, prob) = mdp.transitions(s, a);
    draw(next, prob, rng)
}

/// A trajectory of `horizon` states `s_0 ... s_{H-1}` of `behaviour` in the tabular model.
pub fn sample_trajectory<R: Rng + ?Sized>(
    mdp: &Mdp,
    behaviour: &Behaviour,
    horizon: usize,
    rng: &mut R,
) -> Vec<usize> {
    let mut states = Vec::with_capacity(horizon);
    if horizon == 0 {
        return states;
    }
    let mut s = sample_start(mdp, rng);
    states.push(s);
    for _ in 1..horizon {
        let a = behaviour.act(s, mdp.n_actions(), rng);
        s = sample_step(mdp, s, a, rng);
        states.push(s);
    }
    states
}

/// A world in which the robot demonstrates behaviours: the learner's tabular model itself, or a
/// richer simulator (or a real robot) whose states are those of the model.
pub trait Environment {
    /// The tabular model the learner plans with.
    fn model(&self) -> &Mdp;
    /// Runs `behaviour` for `horizon` steps in the world and returns the visited model states.
    fn demonstrate(&self, behaviour: &Behaviour, horizon: usize, rng: &mut dyn Rng) -> Vec<usize>;
}

impl Environment for Mdp {
    fn model(&self) -> &Mdp {
        self
    }
    fn demonstrate(&self, behaviour: &Behaviour, horizon: usize, rng: &mut dyn Rng) -> Vec<usize> {
        sample_trajectory(self, behaviour, horizon, rng)
    }
}
