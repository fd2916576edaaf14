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
    Behaviour, Mdp, PiOptions, Policy, expected_features, policy_iteration, sample_trajectory,
};
use crate::posterior::Posterior;

mod query;
mod set;
mod strategy;

pub use crate::criteria::{Criterion, Scorer};
pub use query::QueryCache;
pub use set::{MAX_CHOICE, SetSelection, check_choice, select_set};
pub use strategy::Strategy;

/// Settings of the selection step, the selection's part of [`crate::Settings`]; `Default` is the
/// paper's, and a file without a field means the paper's value.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SelectOptions {
    /// Restarts `R`.
    pub restarts: usize,
    /// Policy Iteration solves per restart, at most (`K_max`).
    pub k_max: usize,
    /// Trajectories `m` sampled to score each candidate (0: score `u_bar`).
    pub samples: usize,
    /// No dead ends (docs/algorithm.md §5): never show again a behaviour equivalent to the best
    /// so far, nor one already judged "can't tell" against it; the best-scoring different one
    /// is shown instead. On in [`crate::Settings::DEFAULT`]; off in the paper's selection, and
    /// absent from a file means off.
    #[serde(skip_serializing_if = "is_false")]
    pub no_dead_ends: bool,
    /// After "can't tell", the newer demonstration becomes the best so far, the one the next
    /// is judged against and the selection's `u_best` (docs/algorithm.md §6, "Ties"): the
    /// person said the two look the same, so either may stand for the best, and the newer one
    /// moves the comparison on. With [`SelectOptions::no_dead_ends`] every demonstration tied
    /// to the best through "can't tell" stays a dead end. On in [`crate::Settings::DEFAULT`];
    /// off in the paper's loop (the best so far changes only on "better"), and absent from a
    /// file means off.
    #[serde(skip_serializing_if = "is_false")]
    pub cant_tell_newer: bool,
    /// Feature candidates (docs/algorithm.md §5): the selection also scores, for each feature
    /// (up to [`MAX_FEATURE_CANDIDATES`], those of the largest posterior spread), the policy
    /// optimal for the posterior mean with that feature raised to the top, and shows it when it
    /// scores higher ([`add_feature_candidates`]). Off in both presets, and absent from a file
    /// means off. Pairwise selections only (not [`crate::Learner::ask_set`]).
    #[serde(skip_serializing_if = "is_false")]
    pub feature_candidates: bool,
    /// Demonstration horizon `H`.
    pub horizon: usize,
    /// Discount `gamma` in `(0, 1]`.
    pub gamma: f64,
    /// L1-normalise trajectory features.
    pub normalize: bool,
}

impl Default for SelectOptions {
    fn default() -> Self {
        SelectOptions::DEFAULT
    }
}

impl SelectOptions {
    /// The selection's defaults, the paper's (R = 50, K_max = 20, m = 10, H = 300, gamma = .95);
    /// [`crate::Settings::DEFAULT`] is made of these and [`PosteriorConfig::DEFAULT`](crate::posterior::PosteriorConfig::DEFAULT).
    pub const DEFAULT: SelectOptions = SelectOptions {
        restarts: 50,
        k_max: 20,
        samples: 10,
        no_dead_ends: false,
        cant_tell_newer: false,
        feature_candidates: false,
        horizon: 300,
        gamma: 0.95,
        normalize: true,
    };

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

fn is_false(x: &bool) -> bool {
    !*x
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

/// Two behaviours are *equivalent* when their feature vectors differ, in L1, by at most this
/// fraction of the larger one's L1 norm (for normalised features, 0.1% of the visits): a person
/// cannot tell them apart, and neither can a ridge model with any sensible threshold.
pub const EQUIVALENT_L1: f64 = 1e-3;

/// Whether `a` and `b` describe equivalent behaviours ([`EQUIVALENT_L1`]).
pub fn equivalent(a: &[f64], b: &[f64]) -> bool {
    let l1 = |v: &[f64]| v.iter().map(|x| x.abs()).sum::<f64>();
    let diff: f64 = a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum();
    diff <= EQUIVALENT_L1 * l1(a).max(l1(b))
}

/// Whether `u` is equivalent to any of `avoid`.
pub fn avoided(u: &[f64], avoid: &[Vec<f64>]) -> bool {
    avoid.iter().any(|a| equivalent(u, a))
}

/// Random deterministic policies tried, at most, when every policy the posterior suggests is
/// to be avoided.
const RANDOM_TRIES: usize = 100;

/// [`select_with`], with no dead ends (docs/algorithm.md §5): the chosen policy's `u_bar` must
/// not be [`equivalent`] to any of `avoid` (the best so far and the behaviours judged "can't
/// tell" against it). The selection runs as [`select_with`] does, with the same random numbers;
/// only when its choice is to be avoided does it go on, drawing further numbers from `rng`:
///
/// 1. the best-scoring candidate it found that is not to be avoided;
/// 2. otherwise, Policy Iteration for `restarts` more particles drawn by weight; the distinct
///    policies not to be avoided are scored like the candidates (by the strategy's criterion,
///    `EUS_NL` for the strategies without one, over `samples` sampled trajectories) and the best
///    wins;
/// 3. otherwise, the first of up to 100 uniformly random deterministic policies not to be
///    avoided;
/// 4. otherwise (every policy tried is equivalent to one to avoid), the choice of
///    [`select_with`].
///
/// # Errors
/// The errors of [`select_with`].
pub fn select_avoiding<R: Rng + ?Sized>(
    strategy: Strategy,
    mdp: &Mdp,
    post: &Posterior,
    u_best: &[f64],
    opts: &SelectOptions,
    avoid: &[Vec<f64>],
    rng: &mut R,
) -> Result<Selection> {
    let mut sel = select_with(strategy, mdp, post, u_best, opts, rng)?;
    let u_of = |p: &Policy| expected_features(mdp, p, opts.gamma, opts.horizon, opts.normalize);
    let chosen = sel
        .candidates
        .iter()
        .find(|c| c.policy == sel.policy)
        .map(|c| c.u_bar.clone())
        .unwrap_or_else(|| u_of(&sel.policy));
    if !avoided(&chosen, avoid) {
        return Ok(sel);
    }
    let pick = |sel: &mut Selection, from: usize| {
        let best = sel
            .candidates
            .iter()
            .enumerate()
            .skip(from)
            .filter(|(_, c)| !avoided(&c.u_bar, avoid))
            .max_by(|a, b| a.1.score.total_cmp(&b.1.score).then(b.0.cmp(&a.0)))
            .map(|(i, _)| i);
        if let Some(i) = best {
            sel.policy = sel.candidates[i].policy.clone();
            sel.score = sel.candidates[i].score;
        }
        best.is_some()
    };
    // 1. the best-scoring candidate that is no dead end
    if pick(&mut sel, 0) {
        return Ok(sel);
    }
    // 2. the optimal policies of more particles
    let criterion = strategy.criterion().unwrap_or(Criterion::EusNl);
    let scorer = Scorer::new(post, u_best);
    let from = sel.candidates.len();
    for _ in 0..opts.restarts {
        let w = post.point(post.sample_index(rng));
        let policy = policy_iteration(mdp, &mdp.reward(w)?, &opts.pi())?;
        sel.solves += 1;
        let u_bar = u_of(&policy);
        if avoided(&u_bar, avoid) || sel.candidates.iter().any(|c| c.u_bar == u_bar) {
            continue;
        }
        let eus_nl = scorer.eus_nl(&u_bar);
        sel.candidates.push(Candidate {
            score: scorer.score(criterion, &u_bar),
            policy,
            u_bar,
            eus_nl,
            restarts: 0,
        });
    }
    if opts.samples > 0 {
        let mut memo = Scored::new();
        for c in &mut sel.candidates[from..] {
            c.score = sampled_score(mdp, &scorer, criterion, &c.policy, opts, &mut memo, rng)?;
        }
    }
    if pick(&mut sel, from) {
        return Ok(sel);
    }
    // 3. a random policy
    for _ in 0..RANDOM_TRIES {
        let policy = Policy(
            (0..mdp.n_states())
                .map(|_| rng.random_range(0..mdp.n_actions()))
                .collect(),
        );
        let u_bar = u_of(&policy);
        if !avoided(&u_bar, avoid) {
            let eus_nl = scorer.eus_nl(&u_bar);
            sel.policy = policy.clone();
            sel.score = eus_nl;
            sel.candidates.push(Candidate {
                policy,
                u_bar,
                eus_nl,
                score: eus_nl,
                restarts: 0,
            });
            return Ok(sel);
        }
    }
    // 4. nothing else to show
    Ok(sel)
}

/// The most features [`add_feature_candidates`] tries, those of the largest posterior spread.
pub const MAX_FEATURE_CANDIDATES: usize = 32;

/// Widens a selection's search (docs/algorithm.md §5, "feature candidates"): for each of the
/// features with the largest posterior spread (at most [`MAX_FEATURE_CANDIDATES`]), the policy
/// optimal for the posterior mean with that feature's weight raised just above the largest is
/// scored like the other candidates (the strategy's criterion, `EUS_NL` for the strategies
/// without one, averaged over `samples` sampled trajectories), and chosen if it scores higher
/// than the selection's choice. Query iteration starts from particles drawn by weight, so a
/// policy heading for a feature that no demonstration has visited is rarely among its
/// candidates, even when its score would be the highest. Policies already among the
/// candidates, and those equivalent to one of `avoid`, are skipped. The criterion is unchanged:
/// only more policies are compared.
///
/// # Errors
/// Errors of Policy Iteration and of the model's features.
#[allow(clippy::too_many_arguments)]
pub fn add_feature_candidates<R: Rng + ?Sized>(
    strategy: Strategy,
    mdp: &Mdp,
    post: &Posterior,
    u_best: &[f64],
    opts: &SelectOptions,
    avoid: &[Vec<f64>],
    sel: &mut Selection,
    rng: &mut R,
) -> Result<()> {
    check(mdp, post, u_best, opts)?;
    let mean = post.mean();
    let spread = post.spread();
    let mut order: Vec<usize> = (0..mean.len()).collect();
    order.sort_by(|&a, &b| spread[b].total_cmp(&spread[a]).then(a.cmp(&b)));
    order.truncate(MAX_FEATURE_CANDIDATES);
    let (lo, hi) = mean
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &x| {
            (lo.min(x), hi.max(x))
        });
    let margin = 0.1 * (hi - lo) + 1e-3;
    let criterion = strategy.criterion().unwrap_or(Criterion::EusNl);
    let scorer = Scorer::new(post, u_best);
    let mut memo = Scored::new();
    // a choice to be avoided (every policy tried was) yields to any new one that is not
    let mut top = if avoided(
        &expected_features(mdp, &sel.policy, opts.gamma, opts.horizon, opts.normalize),
        avoid,
    ) {
        f64::NEG_INFINITY
    } else {
        sel.score
    };
    for k in order {
        let mut w = mean.clone();
        w[k] = hi + margin;
        let policy = policy_iteration(mdp, &mdp.reward(&w)?, &opts.pi())?;
        sel.solves += 1;
        if sel.candidates.iter().any(|c| c.policy == policy) {
            continue;
        }
        let u_bar = expected_features(mdp, &policy, opts.gamma, opts.horizon, opts.normalize);
        if avoided(&u_bar, avoid) || sel.candidates.iter().any(|c| c.u_bar == u_bar) {
            continue;
        }
        let eus_nl = scorer.eus_nl(&u_bar);
        let score = if opts.samples > 0 {
            sampled_score(mdp, &scorer, criterion, &policy, opts, &mut memo, rng)?
        } else {
            scorer.score(criterion, &u_bar)
        };
        if score > top {
            top = score;
            sel.policy = policy.clone();
            sel.score = score;
        }
        sel.candidates.push(Candidate {
            policy,
            u_bar,
            eus_nl,
            score,
            restarts: 0,
        });
    }
    Ok(())
}

/// Scores of sampled trajectories within one selection step (one scorer, one criterion), by the
/// bits of their feature vectors: a policy's sampled runs, and different policies' runs, often
/// have the same features (about a fifth of them at paper scale on the grid world), and the
/// score of a feature vector is a function of it alone.
type Scored = HashMap<Vec<u64>, f64>;

/// The mean of `criterion` over `opts.samples` trajectories of `policy` in the model; the
/// trajectories are drawn whether or not their scores are in `memo`, so the random stream is
/// the same either way.
fn sampled_score<R: Rng + ?Sized>(
    mdp: &Mdp,
    scorer: &Scorer<'_>,
    criterion: Criterion,
    policy: &Policy,
    opts: &SelectOptions,
    memo: &mut Scored,
    rng: &mut R,
) -> Result<f64> {
    let behaviour = Behaviour::Policy(policy.clone());
    let mut total = 0.0;
    for _ in 0..opts.samples {
        let states = sample_trajectory(mdp, &behaviour, opts.horizon, rng);
        let u = mdp.trajectory_features(&states, opts.gamma, opts.normalize)?;
        let key = u.iter().map(|x| x.to_bits()).collect();
        total += *memo
            .entry(key)
            .or_insert_with(|| scorer.score(criterion, &u));
    }
    Ok(total / opts.samples as f64)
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
        let mut memo = Scored::new();
        for c in &mut candidates {
            c.score = sampled_score(
                mdp,
                &cache.scorer,
                criterion,
                &c.policy,
                opts,
                &mut memo,
                rng,
            )?;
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
        // The simulated expert never says "can't tell" (`Settings::fit_default_cant_tell`).
        let mut s = Settings::default();
        s.posterior.particles = 400;
        s.posterior.thin = 5;
        s.select.restarts = 5;
        s.select.samples = 2;
        s.select.horizon = 60;
        s.posterior.cant_tell = 0.0;
        s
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
        let opts = learner.settings().select;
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
    fn feature_candidates_head_for_every_feature_and_keep_the_best_score() {
        let (mdp, learner, _) = trained(Strategy::Eus, 3, 3);
        let opts = learner.settings().select;
        let post = learner.posterior();
        let u_best = learner.u_best().unwrap();
        let base = select_with(
            Strategy::Eus,
            &mdp,
            post,
            u_best,
            &opts,
            &mut stream(9, &[1]),
        )
        .unwrap();
        let widen = |avoid: &[Vec<f64>]| {
            let mut sel = base.clone();
            add_feature_candidates(
                Strategy::Eus,
                &mdp,
                post,
                u_best,
                &opts,
                avoid,
                &mut sel,
                &mut stream(9, &[2]),
            )
            .unwrap();
            sel
        };
        let sel = widen(&[]);
        assert_eq!(sel, widen(&[]), "deterministic");
        // the old candidates stay, in order, and new ones join them
        assert_eq!(sel.candidates[..base.candidates.len()], base.candidates[..]);
        assert!(sel.candidates.len() > base.candidates.len());
        assert_eq!(
            sel.solves,
            base.solves + mdp.dim().min(MAX_FEATURE_CANDIDATES)
        );
        // every cell of the grid (one-hot features) is the destination of some candidate: the
        // policy stays in it once there
        let stays = |k: usize, a: usize| {
            let (next, _) = mdp.transitions(k, a);
            next.iter().all(|&n| n == k)
        };
        for k in 0..mdp.dim() {
            assert!(
                sel.candidates.iter().any(|c| stays(k, c.policy.0[k])),
                "no candidate stays in cell {k}"
            );
        }
        // the choice is the best-scoring candidate
        let top = sel
            .candidates
            .iter()
            .map(|c| c.score)
            .fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(sel.score, top);
        assert!(sel.score >= base.score);
        // a behaviour to avoid is never chosen among the new ones
        let chosen = sel
            .candidates
            .iter()
            .find(|c| c.policy == sel.policy)
            .unwrap()
            .u_bar
            .clone();
        let other = widen(std::slice::from_ref(&chosen));
        if other.policy != base.policy {
            let u = &other
                .candidates
                .iter()
                .find(|c| c.policy == other.policy)
                .unwrap()
                .u_bar;
            assert!(!avoided(u, std::slice::from_ref(&chosen)));
        }
    }

    #[test]
    fn eu_optimal_strategy_is_the_learners_best_policy() {
        let (mdp, learner, _) = trained(Strategy::EuOptimal, 5, 4);
        let opts = learner.settings().select;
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
                &learner.settings().select,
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

    /// EUS must beat random demonstrations on the grid world: over 16 seeds and 8 interactions,
    /// the mean true utility of the learner's answer is higher. Eight well-chosen comparisons
    /// already point the posterior mean at the goal corner, while random deterministic policies
    /// mostly sit in place or wander, so their comparisons say little about the goal. Measured
    /// with the paper's chain over 4 seeds: 0.329 (eus) vs 0.170 (random); with resample-move,
    /// the default, over 16 seeds: 0.245 vs 0.154 (over 4 seeds the gap was within 0.01, so 4
    /// were too few). The threshold asks for a margin of 0.05, about half the gap.
    #[test]
    fn eus_beats_random_demonstrations_on_the_grid_world() {
        let mean_final = |s: Strategy| {
            let seeds = 0..16u64;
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
