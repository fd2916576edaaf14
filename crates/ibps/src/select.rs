//! Choosing the next policy to demonstrate: query iteration with restarts (paper sections 2.3 and
//! 2.5, docs/algorithm.md §5).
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

use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::mdp::{
    Behaviour, Mdp, PiOptions, Policy, expected_features, policy_iteration, policy_iteration_from,
    sample_trajectory,
};
use crate::posterior::Posterior;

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
    /// The selection's part of [`crate::Settings::default`].
    fn default() -> Self {
        crate::learner::Settings::default().select()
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
///
/// [`Strategy::Eus`] is the paper's; the others are the baselines a reviewer asks for. Two more
/// baselines need no strategy, only settings: a *noiseless agent* (`agent_noise = noiseless`)
/// and a *mis-specified agent* (for example `agent_noise = logistic` facing a `ridge-integrated`
/// expert). Every strategy is deterministic given the random stream it is handed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Strategy {
    /// The paper's: query iteration on `EUS_NL`, candidates scored by sampled `EUS_NL`
    /// (docs/algorithm.md §5).
    #[default]
    Eus,
    /// The same query iteration, candidates scored by sampled `EUS_N` under the agent's noise model.
    EusN,
    /// The same candidates, scored by APReL's mutual information between the verdict and `w`.
    MutualInformation,
    /// The same candidates, scored by APReL's expected volume removal.
    VolumeRemoval,
    /// Thompson-style: the optimal policy for one utility sampled from the posterior.
    Thompson,
    /// Always the current EU-optimal policy (the learner's answer, [`crate::Learner::best_policy`]).
    EuOptimal,
    /// A uniformly random deterministic policy (one uniform action per state).
    Random,
}

impl Strategy {
    /// Every strategy, the paper's first.
    pub const ALL: [Strategy; 7] = [
        Strategy::Eus,
        Strategy::EusN,
        Strategy::MutualInformation,
        Strategy::VolumeRemoval,
        Strategy::Thompson,
        Strategy::EuOptimal,
        Strategy::Random,
    ];

    /// The kebab-case name used in files and on the command line.
    pub fn name(&self) -> &'static str {
        match self {
            Strategy::Eus => "eus",
            Strategy::EusN => "eus-n",
            Strategy::MutualInformation => "mutual-information",
            Strategy::VolumeRemoval => "volume-removal",
            Strategy::Thompson => "thompson",
            Strategy::EuOptimal => "eu-optimal",
            Strategy::Random => "random",
        }
    }

    /// The criterion that scores query iteration's candidates, for the strategies that use them.
    pub fn criterion(&self) -> Option<Criterion> {
        match self {
            Strategy::Eus => Some(Criterion::EusNl),
            Strategy::EusN => Some(Criterion::EusN),
            Strategy::MutualInformation => Some(Criterion::MutualInformation),
            Strategy::VolumeRemoval => Some(Criterion::VolumeRemoval),
            Strategy::Thompson | Strategy::EuOptimal | Strategy::Random => None,
        }
    }
}

impl std::fmt::Display for Strategy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Strategy {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Strategy::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| Error::Config {
                name: "strategy",
                message: format!(
                    "unknown strategy `{s}`; expected one of {}",
                    Strategy::ALL.map(|k| k.name()).join(", ")
                ),
            })
    }
}

/// What scores the candidates of query iteration for the final choice (averaged over the `m`
/// sampled trajectories, or taken at `u_bar` when `m = 0`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Criterion {
    /// `EUS_NL(u; u_best)` (the paper's).
    EusNl,
    /// `EUS_N(u; u_best)` under the agent's noise model.
    EusN,
    /// Mutual information (bits) between the verdict on `(u, u_best)` and `w`.
    MutualInformation,
    /// Expected volume removal `2 p_bar (1 - p_bar)`.
    VolumeRemoval,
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
    let scored = |criterion, rng: &mut R| select_scored(mdp, post, u_best, opts, criterion, rng);
    match strategy {
        Strategy::Eus => scored(Criterion::EusNl, rng),
        Strategy::EusN => scored(Criterion::EusN, rng),
        Strategy::MutualInformation => scored(Criterion::MutualInformation, rng),
        Strategy::VolumeRemoval => scored(Criterion::VolumeRemoval, rng),
        Strategy::Random => {
            check(mdp, post, u_best, opts)?;
            let policy = Policy(
                (0..mdp.n_states())
                    .map(|_| rng.random_range(0..mdp.n_actions()))
                    .collect(),
            );
            Ok(single(mdp, post, u_best, opts, policy, 0))
        }
        Strategy::Thompson => {
            check(mdp, post, u_best, opts)?;
            let w = post.point(post.sample_index(rng));
            let policy = policy_iteration(mdp, &mdp.reward(w)?, &opts.pi())?;
            Ok(single(mdp, post, u_best, opts, policy, 1))
        }
        Strategy::EuOptimal => {
            check(mdp, post, u_best, opts)?;
            let policy = policy_iteration(mdp, &mdp.reward(&post.mean())?, &opts.pi())?;
            Ok(single(mdp, post, u_best, opts, policy, 1))
        }
    }
}

/// The selection of one policy chosen without query iteration, scored by its `EUS_NL`.
fn single(
    mdp: &Mdp,
    post: &Posterior,
    u_best: &[f64],
    opts: &SelectOptions,
    policy: Policy,
    solves: usize,
) -> Selection {
    let u_bar = expected_features(mdp, &policy, opts.gamma, opts.horizon, opts.normalize);
    let eus_nl = Scorer::new(post, u_best).eus_nl(&u_bar);
    Selection {
        policy: policy.clone(),
        score: eus_nl,
        candidates: vec![Candidate {
            policy,
            u_bar,
            eus_nl,
            score: eus_nl,
            restarts: 1,
        }],
        solves,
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
    /// The selection score: the strategy's criterion averaged over the sampled trajectories
    /// (the paper's: the average `EUS_NL`).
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
/// particles of zero weight. The live particles are stored column by column (`D` columns of
/// `n` numbers), so `<w_i, u>` for every particle is a sum of `nnz(u)` vectorisable AXPYs.
pub struct Scorer<'a> {
    post: &'a Posterior,
    /// Normalised weights of the live particles.
    weights: Vec<f64>,
    /// `columns[j * n_alive + k]` = coordinate `j` of the `k`-th live particle.
    columns: Vec<f64>,
    n_alive: usize,
    /// Indices of the live particles in the posterior.
    alive: Vec<usize>,
    /// Each live particle's noise model (its own parameter when the competence is learnt).
    noises: Vec<crate::noise::Noise>,
    best: Vec<f64>,
}

impl<'a> Scorer<'a> {
    /// Prepares scoring against `u_best`.
    pub fn new(post: &'a Posterior, u_best: &[f64]) -> Self {
        let alive: Vec<usize> = (0..post.n_particles())
            .filter(|&i| post.weights()[i] > 0.0)
            .collect();
        let n_alive = alive.len();
        let dim = post.dim();
        let mut columns = vec![0.0; dim * n_alive];
        for (k, &i) in alive.iter().enumerate() {
            for (j, &x) in post.point(i).iter().enumerate() {
                columns[j * n_alive + k] = x;
            }
        }
        let weights = alive.iter().map(|&i| post.weights()[i]).collect();
        let noises = alive.iter().map(|&i| post.noise_at(i)).collect();
        let mut scorer = Scorer {
            post,
            weights,
            columns,
            n_alive,
            alive,
            noises,
            best: Vec::new(),
        };
        scorer.best = scorer.utilities(u_best);
        scorer
    }

    /// `<w_i, u>` for the live particles.
    pub fn utilities(&self, u: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; self.n_alive];
        for (j, &uj) in u.iter().enumerate() {
            if uj != 0.0 {
                let col = &self.columns[j * self.n_alive..(j + 1) * self.n_alive];
                out.iter_mut().zip(col).for_each(|(o, &x)| *o += uj * x);
            }
        }
        out
    }

    /// `EUS_NL(u; u_best)`.
    pub fn eus_nl(&self, u: &[f64]) -> f64 {
        self.utilities(u)
            .iter()
            .zip(&self.best)
            .zip(&self.weights)
            .map(|((&b, &a), &w)| w * b.max(a))
            .sum()
    }

    /// `(omega_i, P_A(<w_i, u - u_best>))` for the live particles, under the posterior's noise
    /// model (each particle's own parameter when it is learnt).
    fn answer_probabilities(&self, u: &[f64]) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.utilities(u)
            .into_iter()
            .zip(&self.best)
            .zip(&self.weights)
            .zip(&self.noises)
            .map(move |(((a, &b), &w), noise)| (w, noise.p(a - b)))
    }

    /// `EUS_N(u; u_best)` under the posterior's (the agent's) noise model, each particle with its
    /// own parameter when it is learnt, `P(better)` of the three-answer model when `cant_tell > 0`.
    pub fn eus_n(&self, u: &[f64]) -> f64 {
        let c = self.post.cant_tell();
        self.utilities(u)
            .iter()
            .zip(&self.best)
            .zip(&self.weights)
            .zip(&self.noises)
            .map(|(((&a, &b), &w), noise)| {
                let p = noise.p_better(a - b, c);
                w * (a * p + b * (1.0 - p))
            })
            .sum()
    }

    /// `criterion` at `u`.
    pub fn score(&self, criterion: Criterion, u: &[f64]) -> f64 {
        match criterion {
            Criterion::EusNl => self.eus_nl(u),
            Criterion::EusN => self.eus_n(u),
            Criterion::MutualInformation => {
                crate::criteria::mutual_information_of(self.answer_probabilities(u))
            }
            Criterion::VolumeRemoval => {
                crate::criteria::volume_removal_of(self.answer_probabilities(u))
            }
        }
    }

    /// `EUS_NL` from the live particles' utilities `b_i = <w_i, u>`.
    fn eus_nl_of(&self, b: &[f64]) -> f64 {
        b.iter()
            .zip(&self.best)
            .zip(&self.weights)
            .map(|((&b, &a), &w)| w * b.max(a))
            .sum()
    }

    /// `w_next = sum omega_i w_i 1{b_i > <w_i, u_best>}` from the utilities `b_i = <w_i, u>`,
    /// summing only the rows that count.
    fn next_of(&self, b: &[f64]) -> Vec<f64> {
        let mut next = vec![0.0; self.post.dim()];
        for (((&b, &a), &w), &i) in b.iter().zip(&self.best).zip(&self.weights).zip(&self.alive) {
            if b > a {
                next.iter_mut()
                    .zip(self.post.point(i))
                    .for_each(|(n, &x)| *n += w * x);
            }
        }
        next
    }

    /// `EUS_NL(u; u_best)` and `w_next = sum omega_i w_i 1{<w_i, u - u_best> > 0}`.
    pub fn eus_nl_and_next(&self, u: &[f64]) -> (f64, Vec<f64>) {
        let b = self.utilities(u);
        (self.eus_nl_of(&b), self.next_of(&b))
    }
}

/// What query iteration learned about one policy.
#[derive(Clone)]
struct Node {
    u_bar: Vec<f64>,
    eus: f64,
    /// `<w_i, u_bar>` for the live particles, kept for `w_next`.
    utilities: Vec<f64>,
}

/// Caches Policy Iteration solves and policy evaluations within one selection step.
pub struct QueryCache<'a> {
    mdp: &'a Mdp,
    scorer: Scorer<'a>,
    opts: SelectOptions,
    nodes: HashMap<Policy, Node>,
    next: HashMap<Policy, Option<Policy>>,
    /// Every solve so far: the unit reward weights and the optimal policy, for warm starts.
    solved: Vec<(Vec<f64>, Policy)>,
    /// The first policy of each `w_0` met so far (restarts often draw the same particle).
    first: HashMap<Vec<u64>, Policy>,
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
            solved: Vec::new(),
            first: HashMap::new(),
            solves: 0,
        }
    }

    /// Policy Iteration for the reward `<w, phi>`, warm-started from the policy solved so far
    /// for the reward weights closest in direction to `w` (or from `fallback`). The answer does
    /// not depend on the start (ties go to the lowest action), only the number of improvement
    /// steps does.
    fn solve(&mut self, w: &[f64], fallback: Option<&Policy>) -> Result<Policy> {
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
        Ok(pi)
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
        let key: Vec<u64> = w0.iter().map(|x| x.to_bits()).collect();
        let mut pi = match self.first.get(&key) {
            Some(p) => p.clone(),
            None => {
                let p = self.solve(w0, None)?;
                self.first.insert(key, p.clone());
                p
            }
        };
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

/// Checks the options and that `u_best` and the posterior fit the MDP.
fn check(mdp: &Mdp, post: &Posterior, u_best: &[f64], opts: &SelectOptions) -> Result<()> {
    opts.validate()?;
    if u_best.len() != mdp.dim() || post.dim() != mdp.dim() {
        return Err(Error::Dimension {
            what: "u_best",
            got: u_best.len(),
            expected: mdp.dim(),
        });
    }
    Ok(())
}

/// Chooses the next policy to demonstrate (docs/algorithm.md §5).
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
    select_scored(mdp, post, u_best, opts, Criterion::EusNl, rng)
}

/// Query iteration with restarts, the candidates scored by `criterion` ([`select`] is
/// `Criterion::EusNl`).
///
/// # Errors
/// As [`select`].
pub fn select_scored<R: Rng + ?Sized>(
    mdp: &Mdp,
    post: &Posterior,
    u_best: &[f64],
    opts: &SelectOptions,
    criterion: Criterion,
    rng: &mut R,
) -> Result<Selection> {
    check(mdp, post, u_best, opts)?;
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
            None => {
                let score = match criterion {
                    Criterion::EusNl => eus,
                    other => cache.scorer.score(other, &u_bar),
                };
                candidates.push(Candidate {
                    policy: pi,
                    u_bar,
                    eus_nl: eus,
                    score,
                    restarts: 1,
                });
            }
        }
    }
    // Final choice: the best empirical average criterion over m sampled trajectories.
    if opts.samples > 0 {
        for c in &mut candidates {
            let behaviour = Behaviour::Policy(c.policy.clone());
            let mut total = 0.0;
            for _ in 0..opts.samples {
                let states = sample_trajectory(mdp, &behaviour, opts.horizon, rng);
                let u = mdp.trajectory_features(&states, opts.gamma, opts.normalize)?;
                total += cache.scorer.score(criterion, &u);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::criteria;
    use crate::env::GridWorld;
    use crate::expert::SimulatedExpert;
    use crate::learner::{Learner, Settings, run_simulated};
    use crate::noise::Noise;
    use crate::rng::{role, stream};

    fn small() -> Settings {
        Settings {
            particles: 400,
            thin: 5,
            restarts: 5,
            samples: 2,
            horizon: 60,
            ..Settings::default()
        }
    }

    /// A learner on the paper's grid world after `n` simulated interactions.
    fn trained(strategy: Strategy, seed: u64, n: usize) -> (Mdp, Learner, Vec<f64>) {
        let world = GridWorld::paper();
        let mdp = world.build().unwrap();
        let settings = Settings {
            strategy,
            ..small()
        };
        let mut learner = Learner::new(mdp.clone(), settings, seed).unwrap();
        let w_star = world.true_utility();
        let mut expert = SimulatedExpert::new(
            &w_star,
            Noise::RidgeIntegrated(0.25),
            stream(seed, &[role::EXPERT]),
        )
        .unwrap();
        let mut world_rng = stream(seed, &[role::WORLD]);
        run_simulated(&mdp, &mut learner, &mut expert, n, &mut world_rng, &mut ()).unwrap();
        (mdp, learner, w_star)
    }

    #[test]
    fn strategy_names_round_trip_through_display_fromstr_and_serde() {
        for s in Strategy::ALL {
            assert_eq!(s.to_string().parse::<Strategy>().unwrap(), s);
            assert_eq!(
                serde_json::to_value(s).unwrap(),
                serde_json::Value::String(s.to_string())
            );
        }
        assert_eq!("eus-n".parse::<Strategy>().unwrap(), Strategy::EusN);
        assert!("nope".parse::<Strategy>().is_err());
        assert_eq!(Strategy::default(), Strategy::Eus);
    }

    #[test]
    fn every_strategy_returns_a_valid_policy_deterministically() {
        let (mdp, learner, _) = trained(Strategy::Eus, 3, 3);
        let opts = learner.settings().select();
        let u_best = learner.u_best().unwrap();
        for s in Strategy::ALL {
            let a = select_with(
                s,
                &mdp,
                learner.posterior(),
                u_best,
                &opts,
                &mut stream(9, &[1]),
            )
            .unwrap();
            let b = select_with(
                s,
                &mdp,
                learner.posterior(),
                u_best,
                &opts,
                &mut stream(9, &[1]),
            )
            .unwrap();
            a.policy.check(&mdp).unwrap();
            assert_eq!(a, b, "{s} is not deterministic");
            assert!(a.score.is_finite() && !a.candidates.is_empty(), "{s}");
        }
    }

    #[test]
    fn eu_optimal_strategy_is_the_learners_best_policy() {
        let (mdp, learner, _) = trained(Strategy::EuOptimal, 5, 4);
        let opts = learner.settings().select();
        let sel = select_with(
            Strategy::EuOptimal,
            &mdp,
            learner.posterior(),
            learner.u_best().unwrap(),
            &opts,
            &mut stream(1, &[]),
        )
        .unwrap();
        let best = learner.best_policy();
        assert_eq!(
            learner.expected_features(&sel.policy),
            learner.expected_features(&best)
        );
    }

    #[test]
    fn mutual_information_and_volume_removal_are_non_negative() {
        let (mdp, learner, _) = trained(Strategy::Eus, 7, 3);
        let post = learner.posterior();
        let u_best = learner.u_best().unwrap();
        let noise = *post.noise();
        let scorer = Scorer::new(post, u_best);
        let mut rng = stream(2, &[]);
        for _ in 0..20 {
            let pi = select_with(
                Strategy::Random,
                &mdp,
                post,
                u_best,
                &learner.settings().select(),
                &mut rng,
            )
            .unwrap()
            .policy;
            let u = learner.expected_features(&pi);
            let mi = criteria::mutual_information(post, &noise, &u, u_best);
            let vr = criteria::volume_removal(post, &noise, &u, u_best);
            assert!((0.0..=1.0 + 1e-12).contains(&mi), "{mi}");
            assert!((0.0..=0.5).contains(&vr), "{vr}");
            // the fast path agrees with the reference
            assert!((scorer.score(Criterion::MutualInformation, &u) - mi).abs() < 1e-9);
            assert!((scorer.score(Criterion::VolumeRemoval, &u) - vr).abs() < 1e-9);
            let eus_n = criteria::eus_n(post, &noise, &u, u_best);
            assert!((scorer.score(Criterion::EusN, &u) - eus_n).abs() < 1e-9);
        }
    }

    #[test]
    fn mutual_information_is_zero_for_a_point_mass() {
        let w = vec![0.6, 0.8, 0.0];
        let post = Posterior::from_points(3, w, vec![0.0], Noise::RidgeIntegrated(0.5)).unwrap();
        let (u, u2) = ([0.2, 0.3, 0.5], [0.5, 0.1, 0.4]);
        let mi = criteria::mutual_information(&post, post.noise(), &u, &u2);
        assert!(mi.abs() < 1e-12, "{mi}");
        // two particles that disagree for sure carry one bit
        let pts = vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
        let post = Posterior::from_points(3, pts, vec![0.0, 0.0], Noise::Noiseless).unwrap();
        let (u, u2) = ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
        let mi = criteria::mutual_information(&post, post.noise(), &u, &u2);
        assert!((mi - 1.0).abs() < 1e-12, "{mi}");
        assert!((criteria::volume_removal(&post, post.noise(), &u, &u2) - 0.5).abs() < 1e-12);
    }

    /// EUS must beat random demonstrations on the grid world: over 4 seeds and 8 interactions,
    /// the mean true utility of the learner's answer is higher. Eight well-chosen comparisons
    /// already point the posterior mean at the goal corner, while random deterministic policies
    /// mostly sit in place or wander, so their comparisons say little about the goal. Measured
    /// when writing this test: 0.329 (eus) vs 0.170 (random); the threshold asks for a margin of
    /// 0.05, a third of that gap, so it fails only if EUS loses most of its advantage.
    #[test]
    fn eus_beats_random_demonstrations_on_the_grid_world() {
        let mean_final = |s: Strategy| {
            let seeds = 0..4u64;
            let n = seeds.clone().count() as f64;
            seeds
                .map(|seed| {
                    let (_, learner, w_star) = trained(s, seed, 8);
                    crate::sphere::dot(&w_star, &learner.expected_features(&learner.best_policy()))
                })
                .sum::<f64>()
                / n
        };
        let (eus, random) = (mean_final(Strategy::Eus), mean_final(Strategy::Random));
        assert!(eus > random + 0.05, "eus {eus} vs random {random}");
    }
}
