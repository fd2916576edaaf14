//! The learner over a pool: ask / tell / best, like the tabular [`crate::Learner`], with
//! candidates in place of policies.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::select::{PoolSelection, select_pool_avoiding};
use super::{Media, Pool};
use crate::belief::Belief;
use crate::error::{Error, Result};
use crate::expert::{Expert, Shown, Verdict};
use crate::learner::{IntoValidSettings, ValidSettings};
use crate::metrics::{InteractionRecord, Judged};
use crate::posterior::{Posterior, UpdateReport};
use crate::rng::{Rng64, role, stream};
use crate::sphere::dot;
use rand::RngExt;

mod choice;
pub use choice::{PoolSetSelection, select_pool_set};

/// One demonstration of a pool session, as [`PoolLearner::history`] gives it and
/// [`PoolLearner::replay`] takes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoolDemo {
    /// The pool candidate shown (`None`: a behaviour told by its features alone).
    pub candidate: Option<usize>,
    /// Its features `u`.
    pub features: Vec<f64>,
    /// The verdict against the best so far (`None` for the first demonstration).
    pub verdict: Option<Verdict>,
}

/// The IBPS learner over a pool of candidate behaviours.
///
/// - [`PoolLearner::ask`]: the candidate to show next; the first is drawn uniformly from the
///   pool (the pool's analogue of the paper's random walk `u_0`), the others chosen by
///   [`select_pool_avoiding`] with the settings' strategy. Asking changes nothing, and its randomness
///   comes from the seed and the number of demonstrations, so asking twice gives the same answer.
/// - [`PoolLearner::tell`]: the verdict on a candidate (or [`PoolLearner::tell_features`] on a
///   behaviour outside the pool), against the best so far.
/// - [`PoolLearner::best`]: the answer, the candidate of highest expected utility
///   `<w_bar, u_c>`.
#[derive(Debug, Clone)]
pub struct PoolLearner {
    pool: Pool,
    settings: ValidSettings,
    belief: Belief,
    shown: Vec<Option<usize>>,
}

impl PoolLearner {
    /// A fresh learner: prior particles drawn from the seed's prior stream. Of the settings,
    /// those of the posterior, the noise model, the strategy, `restarts` and `k_max` apply.
    ///
    /// # Errors
    /// [`Error::Config`] for invalid settings or a particle cloud too large for memory.
    pub fn new(pool: Pool, settings: impl IntoValidSettings, seed: u64) -> Result<PoolLearner> {
        let settings = settings.into_valid()?;
        let belief = Belief::new(pool.dim(), settings, seed)?;
        Ok(PoolLearner {
            pool,
            settings,
            belief,
            shown: Vec::new(),
        })
    }

    /// The pool.
    pub fn pool(&self) -> &Pool {
        &self.pool
    }
    /// The settings.
    pub fn settings(&self) -> &ValidSettings {
        &self.settings
    }
    /// The seed.
    pub fn seed(&self) -> u64 {
        self.belief.seed()
    }
    /// What the learner believes: archive, judgments, posterior.
    pub fn belief(&self) -> &Belief {
        &self.belief
    }
    /// The posterior.
    pub fn posterior(&self) -> &Posterior {
        self.belief.posterior()
    }
    /// Number of demonstrations told so far (`u_0` included).
    pub fn n_demonstrations(&self) -> usize {
        self.belief.n_demonstrations()
    }
    /// The best-so-far demonstration's features, once there is one.
    pub fn u_best(&self) -> Option<&[f64]> {
        self.belief.u_best()
    }
    /// The pool candidate that is the best so far (`None` before the first demonstration, or
    /// when the best was told by its features alone).
    pub fn best_shown(&self) -> Option<usize> {
        let best = self.belief.archive().best;
        self.shown.get(best).copied().flatten()
    }
    /// The pool candidate of each demonstration so far (`None`: told by its features).
    pub fn shown(&self) -> &[Option<usize>] {
        &self.shown
    }
    /// The posterior mean utility `w_bar`.
    pub fn posterior_mean(&self) -> Vec<f64> {
        self.posterior().mean()
    }

    /// The candidate to show next. Changes nothing; the same state gives the same answer.
    ///
    /// # Errors
    /// Errors of [`select_pool_avoiding`].
    pub fn ask(&self) -> Result<usize> {
        match self.selection()? {
            Some(sel) => Ok(sel.index),
            None => Ok(self.step_stream().random_range(0..self.pool.len())),
        }
    }

    /// The full selection behind [`PoolLearner::ask`] (`None` before the first demonstration).
    ///
    /// # Errors
    /// Errors of [`select_pool_avoiding`].
    pub fn selection(&self) -> Result<Option<PoolSelection>> {
        let Some(u_best) = self.u_best() else {
            return Ok(None);
        };
        select_pool_avoiding(
            self.settings.strategy,
            &self.pool,
            self.posterior(),
            u_best,
            &self.settings.select,
            &self.dead_ends(),
            &mut self.step_stream(),
        )
        .map(Some)
    }

    /// The behaviours the next selection must not show, with [`crate::SelectOptions::no_dead_ends`] (empty
    /// without): the best so far and every demonstration tied to it through "can't tell"
    /// ([`crate::belief::Belief::tied_to_best`]), by their features.
    pub fn dead_ends(&self) -> Vec<Vec<f64>> {
        if !self.settings.select.no_dead_ends {
            return Vec::new();
        }
        let a = self.belief.archive();
        self.belief
            .tied_to_best()
            .into_iter()
            .map(|k| a.trajectories[k].clone())
            .collect()
    }

    fn step_stream(&self) -> Rng64 {
        stream(
            self.seed(),
            &[role::SELECT, self.n_demonstrations() as u64, 0],
        )
    }

    /// Records that candidate `index` was shown and, except for the first demonstration, the
    /// verdict on it against the best so far; updates the posterior.
    ///
    /// # Errors
    /// [`Error::Invalid`] naming `index` when it is not a candidate; the errors of
    /// [`Belief::tell`] (the learner is then unchanged).
    pub fn tell(&mut self, index: usize, verdict: Option<Verdict>) -> Result<Option<UpdateReport>> {
        let u = self.pool.get(index).ok_or_else(|| {
            Error::invalid(
                "index",
                format!(
                    "{index} is not a candidate (the pool has {})",
                    self.pool.len()
                ),
            )
        })?;
        let report = self.belief.tell(u, verdict)?;
        self.shown.push(Some(index));
        Ok(report)
    }

    /// Records a behaviour that is not in the pool by its features `u`, with its verdict.
    ///
    /// # Errors
    /// The errors of [`Belief::tell`] (the learner is then unchanged).
    pub fn tell_features(
        &mut self,
        u: &[f64],
        verdict: Option<Verdict>,
    ) -> Result<Option<UpdateReport>> {
        let report = self.belief.tell(u, verdict)?;
        self.shown.push(None);
        Ok(report)
    }

    /// The learner's answer: the candidate of highest expected utility `<w_bar, u_c>` (the
    /// lowest index among ties).
    pub fn best(&self) -> usize {
        self.pool.blocks.argmax_many(&[&self.posterior_mean()])[0]
    }

    /// Appends candidates to the pool; returns the index of the first new one. The judgments
    /// and the posterior are untouched: the next [`PoolLearner::ask`] considers the new ones.
    ///
    /// # Errors
    /// The errors of [`Pool::append`] (the learner is then unchanged).
    pub fn append(
        &mut self,
        rows: &[Vec<f64>],
        ids: Option<Vec<String>>,
        media: Option<Vec<Media>>,
    ) -> Result<usize> {
        self.pool.append(rows, ids, media)
    }

    /// Every demonstration so far: the candidate, its features and its verdict.
    pub fn history(&self) -> Vec<PoolDemo> {
        self.belief
            .history()
            .into_iter()
            .zip(&self.shown)
            .map(|((features, verdict), &candidate)| PoolDemo {
                candidate,
                features,
                verdict,
            })
            .collect()
    }

    /// Rebuilds a learner by replaying `history`: the same learner, posterior included, as the
    /// one that produced it (an undo is a replay of all but the last demonstration).
    ///
    /// # Errors
    /// Errors of [`PoolLearner::new`] and of telling; [`Error::Invalid`] naming `history[k]`
    /// when a demonstration names a candidate whose features in `pool` differ from the
    /// recorded ones.
    pub fn replay(
        pool: Pool,
        settings: impl IntoValidSettings,
        seed: u64,
        history: &[PoolDemo],
    ) -> Result<PoolLearner> {
        let mut l = PoolLearner::new(pool, settings, seed)?;
        for (k, d) in history.iter().enumerate() {
            match d.candidate {
                Some(c) => {
                    if l.pool.get(c) != Some(d.features.as_slice()) {
                        return Err(Error::invalid(
                            format!("history[{k}]"),
                            format!(
                                "candidate {c} of the pool does not have the recorded features"
                            ),
                        ));
                    }
                    l.tell(c, d.verdict)?;
                }
                None => {
                    l.tell_features(&d.features, d.verdict)?;
                }
            }
        }
        Ok(l)
    }
}

/// What happened in one interaction of a simulated pool session.
#[derive(Debug, Clone, Copy)]
pub struct PoolStep<'a> {
    /// 1-based interaction number.
    pub interaction: usize,
    /// The candidate shown.
    pub shown: usize,
    /// Its features.
    pub u: &'a [f64],
    /// The best-so-far features it was compared with.
    pub u_best: &'a [f64],
    /// The expert's verdict.
    pub verdict: Verdict,
    /// What the posterior update did (`None`: a "can't tell" the learner does not use).
    pub report: Option<UpdateReport>,
    /// Wall time spent choosing the candidate, in milliseconds.
    pub select_ms: f64,
    /// Wall time spent on the update, in milliseconds.
    pub update_ms: f64,
}

/// Runs `interactions` rounds of IBPS over a pool against `expert`, handing each to `observer`.
/// The first demonstration (if none was told yet) is [`PoolLearner::ask`]'s uniform draw.
///
/// # Errors
/// Errors of the learner.
pub fn run_pool_simulated(
    learner: &mut PoolLearner,
    expert: &mut dyn Expert,
    interactions: usize,
    observer: &mut dyn FnMut(&PoolLearner, &PoolStep<'_>),
) -> Result<()> {
    if learner.n_demonstrations() == 0 {
        let first = learner.ask()?;
        learner.tell(first, None)?;
    }
    for interaction in 1..=interactions {
        let clock = Instant::now();
        let shown = learner.ask()?;
        let select_ms = clock.elapsed().as_secs_f64() * 1e3;
        let u = learner.pool().row(shown).to_vec();
        let u_best = learner.u_best().expect("u_0 was told").to_vec();
        let verdict = expert.judge(
            Shown { states: &[], u: &u },
            Shown {
                states: &[],
                u: &u_best,
            },
        );
        let clock = Instant::now();
        let report = learner.tell(shown, Some(verdict))?;
        let update_ms = clock.elapsed().as_secs_f64() * 1e3;
        observer(
            learner,
            &PoolStep {
                interaction,
                shown,
                u: &u,
                u_best: &u_best,
                verdict,
                report,
                select_ms,
                update_ms,
            },
        );
    }
    Ok(())
}

/// Builds the [`InteractionRecord`] of each pool step against the expert's utility `w*`: the
/// true utility of the learner's answer, of the pool's best candidate, and (for normalising
/// curves) the pool's mean, the true utility of a uniformly drawn candidate.
#[derive(Debug, Clone)]
pub struct PoolRecorder {
    w_star: Vec<f64>,
    /// `max_c <w*, u_c>`.
    pub optimal: f64,
    /// `mean_c <w*, u_c>`.
    pub mean: f64,
}

impl PoolRecorder {
    /// A recorder for sessions on `pool` with an expert of true utility `w_star`.
    ///
    /// # Errors
    /// [`Error::Dimension`] when `w_star` does not fit the pool.
    pub fn new(pool: &Pool, w_star: &[f64]) -> Result<PoolRecorder> {
        if w_star.len() != pool.dim() {
            return Err(Error::Dimension {
                what: "true utility",
                got: w_star.len(),
                expected: pool.dim(),
            });
        }
        let values: Vec<f64> = (0..pool.len()).map(|c| dot(w_star, pool.row(c))).collect();
        Ok(PoolRecorder {
            w_star: w_star.to_vec(),
            optimal: values.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            mean: values.iter().sum::<f64>() / values.len() as f64,
        })
    }

    /// The record of `step`, with `learner` as it is after the step.
    pub fn record(&self, learner: &PoolLearner, step: &PoolStep<'_>) -> InteractionRecord {
        let true_utility = dot(&self.w_star, learner.pool().row(learner.best()));
        InteractionRecord::of(
            &self.w_star,
            true_utility,
            self.optimal,
            learner.posterior(),
            Judged {
                interaction: step.interaction,
                shown: learner.n_demonstrations(),
                u: step.u,
                u_best: step.u_best,
                verdict: step.verdict,
                report: step.report,
                select_ms: step.select_ms,
                update_ms: step.update_ms,
            },
        )
    }
}

/// [`run_pool_simulated`] with a [`PoolRecorder`]: the rows of the session.
///
/// # Errors
/// [`Error::Config`] when the expert has no true utility; errors of the recorder and the learner.
pub fn run_pool_recorded(
    learner: &mut PoolLearner,
    expert: &mut dyn Expert,
    interactions: usize,
) -> Result<Vec<InteractionRecord>> {
    let w_star = expert
        .true_utility()
        .ok_or(Error::Config {
            name: "expert",
            message: "a recorded run needs an expert with a known utility".into(),
        })?
        .to_vec();
    let recorder = PoolRecorder::new(learner.pool(), &w_star)?;
    let mut records = Vec::with_capacity(interactions);
    run_pool_simulated(learner, expert, interactions, &mut |l, step| {
        records.push(recorder.record(l, step));
    })?;
    Ok(records)
}
