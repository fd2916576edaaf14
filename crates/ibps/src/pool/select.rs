//! Choosing the next candidate of a pool: the paper's query iteration with the argmax over the
//! pool in place of Policy Iteration (docs/algorithm.md §10).
//!
//! For each of `R` restarts: draw `w_0` from the posterior; then repeat
//! `c_k = argmax_c <w_k, u_c>`, `w_{k+1} = sum omega_i w_i 1{<w_i, u_{c_k} - u_best> > 0}` until a
//! fixed point (`c_{k+1} = c_k`), until `EUS_NL` stops increasing (the restart's candidate is
//! then the last strictly improving one), until `w_{k+1} = 0`, or after `K_max` argmaxes: the
//! same stopping rules as the tabular selection, so `EUS_NL` never decreases along a restart
//! (Claim 1 holds for any behaviour set). The candidates found are then scored exactly at their
//! `u` by the strategy's criterion (there is nothing to sample: a candidate's `u` is known).
//!
//! The restarts advance level by level: at each level the utilities of every restart still
//! running are put through one [`super::Blocks::argmax_many`] pass over the pool, and each
//! candidate's successor is computed once however many restarts reach it. A restart's path is
//! the one it would take alone, so the result does not depend on this batching.

use std::collections::HashMap;

use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use super::Pool;
use crate::criteria::{Criterion, Scorer};
use crate::error::{Error, Result};
use crate::posterior::Posterior;
use crate::select::{SelectOptions, Strategy, avoided};

/// One candidate found by query iteration over a pool.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoolCandidate {
    /// Its index in the pool.
    pub index: usize,
    /// `EUS_NL(u_c; u_best)`.
    pub eus_nl: f64,
    /// The strategy's criterion at `u_c`.
    pub score: f64,
    /// How many restarts ended on it.
    pub restarts: usize,
}

/// The outcome of [`select_pool`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoolSelection {
    /// The candidate to demonstrate next.
    pub index: usize,
    /// Its score.
    pub score: f64,
    /// Every distinct candidate, in the order of the restarts that found them.
    pub candidates: Vec<PoolCandidate>,
    /// Utilities put through the argmax (restarts that met a candidate already seen cost none).
    pub argmaxes: usize,
}

/// What query iteration learned about one candidate.
struct Node {
    eus: f64,
    /// `<w_i, u_c>` for the live particles.
    utilities: Vec<f64>,
}

/// Query iteration's memory within one selection.
struct Walker<'a> {
    pool: &'a Pool,
    scorer: Scorer<'a>,
    nodes: HashMap<usize, Node>,
    /// `c -> c_{k+1}` (`None`: `w_{k+1} = 0`).
    next: HashMap<usize, Option<usize>>,
    argmaxes: usize,
}

impl Walker<'_> {
    fn eus(&mut self, c: usize) -> f64 {
        let (pool, scorer) = (self.pool, &self.scorer);
        self.nodes
            .entry(c)
            .or_insert_with(|| {
                let utilities = scorer.utilities(pool.row(c));
                Node {
                    eus: scorer.eus_nl_of(&utilities),
                    utilities,
                }
            })
            .eus
    }

    /// The argmax of each `w`, each distinct `w` (bit for bit) put through once.
    fn argmax(&mut self, ws: &[Vec<f64>]) -> Vec<usize> {
        let mut distinct: Vec<&[f64]> = Vec::new();
        let mut slot: HashMap<Vec<u64>, usize> = HashMap::new();
        let which: Vec<usize> = ws
            .iter()
            .map(|w| {
                let key = w.iter().map(|x| x.to_bits()).collect();
                *slot.entry(key).or_insert_with(|| {
                    distinct.push(w);
                    distinct.len() - 1
                })
            })
            .collect();
        self.argmaxes += distinct.len();
        let found = self.pool.blocks.argmax_many(&distinct);
        which.into_iter().map(|k| found[k]).collect()
    }

    /// Fills in the successors of `cs` that are not known yet, with one argmax pass.
    fn successors(&mut self, cs: &[usize]) {
        let mut owners = Vec::new();
        let mut ws = Vec::new();
        for &c in cs {
            if self.next.contains_key(&c) || owners.contains(&c) {
                continue;
            }
            self.eus(c);
            let w = self.scorer.next_of(&self.nodes[&c].utilities);
            if w.iter().all(|&x| x == 0.0) {
                self.next.insert(c, None);
            } else {
                owners.push(c);
                ws.push(w);
            }
        }
        if !ws.is_empty() {
            for (c, n) in owners.into_iter().zip(self.argmax(&ws)) {
                self.next.insert(c, Some(n));
            }
        }
    }
}

/// Checks the options and that `u_best` and the posterior fit the pool.
fn check(pool: &Pool, post: &Posterior, u_best: &[f64], opts: &SelectOptions) -> Result<()> {
    opts.validate()?;
    for (what, got) in [("u_best", u_best.len()), ("posterior", post.dim())] {
        if got != pool.dim() {
            return Err(Error::Dimension {
                what,
                got,
                expected: pool.dim(),
            });
        }
    }
    Ok(())
}

/// Chooses the next candidate of `pool` to demonstrate with `strategy`; `opts.restarts` and
/// `opts.k_max` are the query iteration's (the horizon, discount and samples of a tabular world
/// play no part).
///
/// # Errors
/// [`Error::Config`] for invalid options; [`Error::Dimension`] when `u_best` or the posterior
/// does not fit the pool.
pub fn select_pool<R: Rng + ?Sized>(
    strategy: Strategy,
    pool: &Pool,
    post: &Posterior,
    u_best: &[f64],
    opts: &SelectOptions,
    rng: &mut R,
) -> Result<PoolSelection> {
    check(pool, post, u_best, opts)?;
    let single = |index: usize, argmaxes: usize| {
        let eus_nl = Scorer::new(post, u_best).eus_nl(pool.row(index));
        PoolSelection {
            index,
            score: eus_nl,
            candidates: vec![PoolCandidate {
                index,
                eus_nl,
                score: eus_nl,
                restarts: 1,
            }],
            argmaxes,
        }
    };
    match strategy.criterion() {
        Some(criterion) => Ok(query_iteration(pool, post, u_best, opts, criterion, rng)),
        None => Ok(match strategy {
            Strategy::Random => single(rng.random_range(0..pool.len()), 0),
            Strategy::Thompson => {
                let w = post.point(post.sample_index(rng));
                single(pool.blocks.argmax_many(&[w])[0], 1)
            }
            _ => single(pool.blocks.argmax_many(&[&post.mean()])[0], 1),
        }),
    }
}

/// [`select_pool`], with no dead ends (docs/algorithm.md §10): the chosen candidate's features
/// must not be [`crate::select::equivalent`] to any of `avoid` (the best so far and the
/// behaviours judged "can't tell" against it). The selection runs as [`select_pool`] does, with
/// the same random numbers; when its choice is to be avoided, the best-scoring candidate found
/// that is not is chosen instead, and when there is none, the candidate of the whole pool with
/// the highest score (the strategy's criterion, `EUS_NL` for the strategies without one) that
/// is not, the lowest index among ties; when every candidate is to be avoided, the choice of
/// [`select_pool`].
///
/// # Errors
/// As [`select_pool`].
pub fn select_pool_avoiding<R: Rng + ?Sized>(
    strategy: Strategy,
    pool: &Pool,
    post: &Posterior,
    u_best: &[f64],
    opts: &SelectOptions,
    avoid: &[Vec<f64>],
    rng: &mut R,
) -> Result<PoolSelection> {
    let mut sel = select_pool(strategy, pool, post, u_best, opts, rng)?;
    if !avoided(pool.row(sel.index), avoid) {
        return Ok(sel);
    }
    let found = sel
        .candidates
        .iter()
        .enumerate()
        .filter(|(_, c)| !avoided(pool.row(c.index), avoid))
        .max_by(|a, b| a.1.score.total_cmp(&b.1.score).then(b.0.cmp(&a.0)))
        .map(|(_, c)| (c.index, c.score));
    let found = found.or_else(|| {
        let criterion = strategy.criterion().unwrap_or(Criterion::EusNl);
        let scorer = Scorer::new(post, u_best);
        (0..pool.len())
            .filter(|&c| !avoided(pool.row(c), avoid))
            .map(|c| (c, scorer.score(criterion, pool.row(c))))
            .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)))
    });
    if let Some((index, score)) = found {
        if !sel.candidates.iter().any(|c| c.index == index) {
            sel.candidates.push(PoolCandidate {
                index,
                eus_nl: Scorer::new(post, u_best).eus_nl(pool.row(index)),
                score,
                restarts: 0,
            });
        }
        (sel.index, sel.score) = (index, score);
    }
    Ok(sel)
}

/// Query iteration with `opts.restarts` restarts, the candidates scored by `criterion`.
fn query_iteration<R: Rng + ?Sized>(
    pool: &Pool,
    post: &Posterior,
    u_best: &[f64],
    opts: &SelectOptions,
    criterion: Criterion,
    rng: &mut R,
) -> PoolSelection {
    let w0: Vec<Vec<f64>> = (0..opts.restarts)
        .map(|_| post.point(post.sample_index(rng)).to_vec())
        .collect();
    let mut walker = Walker {
        pool,
        scorer: Scorer::new(post, u_best),
        nodes: HashMap::new(),
        next: HashMap::new(),
        argmaxes: 0,
    };
    // (current candidate, its EUS_NL, still running)
    let mut walks: Vec<(usize, f64, bool)> = walker
        .argmax(&w0)
        .into_iter()
        .map(|c| (c, walker.eus(c), true))
        .collect();
    for _ in 1..opts.k_max {
        let running: Vec<usize> = walks.iter().filter(|w| w.2).map(|w| w.0).collect();
        if running.is_empty() {
            break;
        }
        walker.successors(&running);
        for walk in walks.iter_mut().filter(|w| w.2) {
            match walker.next[&walk.0] {
                Some(n) if n != walk.0 => {
                    let eus = walker.eus(n);
                    if eus > walk.1 {
                        (walk.0, walk.1) = (n, eus);
                    } else {
                        walk.2 = false;
                    }
                }
                _ => walk.2 = false,
            }
        }
    }
    let mut candidates: Vec<PoolCandidate> = Vec::new();
    for &(index, eus_nl, _) in &walks {
        match candidates.iter_mut().find(|c| c.index == index) {
            Some(c) => c.restarts += 1,
            None => candidates.push(PoolCandidate {
                index,
                eus_nl,
                score: match criterion {
                    Criterion::EusNl => eus_nl,
                    other => walker.scorer.score(other, pool.row(index)),
                },
                restarts: 1,
            }),
        }
    }
    let best = candidates
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.score.total_cmp(&b.1.score).then(b.0.cmp(&a.0)))
        .map(|(i, _)| i)
        .expect("at least one restart");
    PoolSelection {
        index: candidates[best].index,
        score: candidates[best].score,
        candidates,
        argmaxes: walker.argmaxes,
    }
}
