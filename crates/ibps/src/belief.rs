//! What a learner believes from what it was told: the archive of demonstrations and verdicts,
//! the judgments as the posterior sees them, and the posterior itself (docs/algorithm.md §3, §6).
//!
//! [`Belief`] is the part every learner shares, whatever its behaviours are: the tabular
//! [`crate::Learner`] (behaviours are policies of an MDP) and the [`crate::pool::PoolLearner`]
//! (behaviours are the candidates of a pool) both record a demonstration by its feature vector
//! `u` and a verdict on it against the best so far, and update one posterior the same way.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::expert::{Grade, Verdict};
use crate::learner::{IntoValidSettings, check_memory};
use crate::mdp::MAX_FEATURE;
use crate::posterior::{Diffs, Posterior, UpdateReport};
use crate::rng::{role, stream};

/// One judgment: `winner > loser`, as indices into the archive's trajectories.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Judgment {
    /// The preferred trajectory.
    pub winner: usize,
    /// The other one.
    pub loser: usize,
}

/// Every demonstrated trajectory and every judgment so far, in order (`U_t`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Archive {
    /// Feature vectors of the demonstrations, `u_0` first.
    pub trajectories: Vec<Vec<f64>>,
    /// The verdict given on each demonstration after `u_0` (`verdicts[k]` is on trajectory `k + 1`).
    pub verdicts: Vec<Verdict>,
    /// The judgments, in order.
    pub judgments: Vec<Judgment>,
    /// Index of the best-so-far trajectory.
    pub best: usize,
    /// The graded verdicts: `(k, grade)` for `verdicts[k]`, increasing in `k`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub grades: Vec<(usize, Grade)>,
    /// The pointed answers: `(k, winner, loser)` when the person pointed at where trajectory
    /// `k` went wrong, read as the preference `winner > loser` (docs/algorithm.md §6,
    /// "Pointing"), increasing in `k`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub pointed: Vec<(usize, Vec<f64>, Vec<f64>)>,
}

/// What a verdict comes with, beyond itself (docs/algorithm.md §2, "Graded answers", and §6,
/// "Pointing").
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Answer<'a> {
    /// Nothing: the verdict alone.
    Plain,
    /// A grade on a "better" or "worse".
    Graded(Grade),
    /// The person pointed at where the demonstration went wrong, read as the preference
    /// `winner > loser` (features the caller derives from the demonstration and the step).
    Pointed {
        /// The preferred features.
        winner: &'a [f64],
        /// The other.
        loser: &'a [f64],
    },
}

/// The archive, the judgments and the posterior of one learning session.
#[derive(Debug, Clone)]
pub struct Belief {
    seed: u64,
    max_feature: f64,
    cant_tell: f64,
    /// After "can't tell", the newer demonstration becomes the best so far
    /// ([`crate::SelectOptions::cant_tell_newer`]).
    cant_tell_newer: bool,
    posterior: Posterior,
    archive: Archive,
    diffs: Diffs,
    last_update: Option<UpdateReport>,
}

impl Belief {
    /// The prior belief over utilities of dimension `dim`: particles drawn from the seed's prior
    /// stream.
    ///
    /// # Errors
    /// [`Error::Config`] for invalid settings or a particle cloud too large for memory.
    pub fn new(dim: usize, settings: impl IntoValidSettings, seed: u64) -> Result<Belief> {
        let settings = settings.into_valid()?;
        check_memory(dim, settings.posterior.particles)?;
        let posterior = Posterior::prior_valid(
            dim,
            settings.posterior,
            settings.agent_noise,
            &mut stream(seed, &[role::PRIOR]),
        )?;
        Ok(Belief {
            seed,
            max_feature: MAX_FEATURE,
            cant_tell: settings.posterior.cant_tell,
            cant_tell_newer: settings.select.cant_tell_newer,
            posterior,
            archive: Archive::default(),
            diffs: Diffs::new(dim),
            last_update: None,
        })
    }

    /// The same belief accepting features up to `bound` in magnitude (default [`MAX_FEATURE`]).
    pub fn with_max_feature(mut self, bound: f64) -> Belief {
        self.max_feature = bound;
        self
    }

    /// The largest magnitude [`Belief::tell`] accepts in a demonstration's features.
    pub fn max_feature(&self) -> f64 {
        self.max_feature
    }

    /// The seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }
    /// The utility dimension `D`.
    pub fn dim(&self) -> usize {
        self.diffs.dim
    }
    /// The posterior.
    pub fn posterior(&self) -> &Posterior {
        &self.posterior
    }
    /// The archive `U_t`.
    pub fn archive(&self) -> &Archive {
        &self.archive
    }
    /// The judgments as the posterior sees them: difference vectors `winner - loser` (and
    /// `new - best` for "can't tell" answers), in the order they were given.
    pub fn diffs(&self) -> &Diffs {
        &self.diffs
    }
    /// What the last judgment's update did.
    pub fn last_update(&self) -> Option<UpdateReport> {
        self.last_update
    }
    /// Number of demonstrations told so far (`u_0` included).
    pub fn n_demonstrations(&self) -> usize {
        self.archive.trajectories.len()
    }
    /// The best-so-far trajectory's features, once there is one.
    pub fn u_best(&self) -> Option<&[f64]> {
        self.archive
            .trajectories
            .get(self.archive.best)
            .map(Vec::as_slice)
    }

    /// Checks a demonstration's features: `D` numbers, each finite and at most
    /// [`Belief::max_feature`] in magnitude.
    ///
    /// # Errors
    /// [`Error::Dimension`] or [`Error::Invalid`] naming `u[i]`.
    pub fn check(&self, u: &[f64]) -> Result<()> {
        if u.len() != self.dim() {
            return Err(Error::Dimension {
                what: "trajectory features",
                got: u.len(),
                expected: self.dim(),
            });
        }
        let bound = self.max_feature;
        if let Some(i) = u.iter().position(|x| !x.is_finite() || x.abs() > bound) {
            return Err(Error::invalid(
                format!("u[{i}]"),
                format!(
                    "{} is not a finite number of magnitude at most {bound:e}",
                    u[i]
                ),
            ));
        }
        Ok(())
    }

    /// Records a demonstration `u` and, except for the first, the verdict on it against the best
    /// so far; updates the posterior.
    ///
    /// # Errors
    /// [`Error::OutOfTurn`] for a verdict on the first demonstration or none on a later one;
    /// the errors of [`Belief::check`]; [`Error::Inconsistent`] when the judgments admit no
    /// utility (the belief is then left as it was before the call).
    pub fn tell(&mut self, u: &[f64], verdict: Option<Verdict>) -> Result<Option<UpdateReport>> {
        self.tell_answer(u, verdict, Answer::Plain)
    }

    /// [`Belief::tell`] with what the verdict comes with ([`Answer`]): a grade, read by the
    /// answer model when [`crate::PosteriorConfig::much`] is positive and recorded in the
    /// archive's `grades` either way, or a pointing's preference, added to the verdict's in the
    /// same update and recorded in the archive's `pointed`.
    ///
    /// # Errors
    /// As [`Belief::tell`], the checks of `u` applying to a pointing's features too;
    /// [`Error::OutOfTurn`] for a grade on anything but "better" or "worse", or a pointing on
    /// the first demonstration.
    pub fn tell_answer(
        &mut self,
        u: &[f64],
        verdict: Option<Verdict>,
        answer: Answer<'_>,
    ) -> Result<Option<UpdateReport>> {
        let (grade, pointed) = match answer {
            Answer::Plain => (None, None),
            Answer::Graded(g) => (Some(g), None),
            Answer::Pointed { winner, loser } => (None, Some((winner, loser))),
        };
        if grade.is_some() && !matches!(verdict, Some(Verdict::Better | Verdict::Worse)) {
            return Err(Error::OutOfTurn(
                "a grade (much or slightly) goes with a \"better\" or \"worse\" verdict".into(),
            ));
        }
        if let Some((winner, loser)) = pointed {
            if verdict.is_none() {
                return Err(Error::OutOfTurn(
                    "pointing at where a demonstration went wrong goes with a verdict".into(),
                ));
            }
            self.check(winner)?;
            self.check(loser)?;
        }
        self.check(u)?;
        let first = self.archive.trajectories.is_empty();
        let verdict = match (first, verdict) {
            (true, None) => {
                self.archive.trajectories.push(u.to_vec());
                return Ok(None);
            }
            (true, Some(_)) => {
                return Err(Error::OutOfTurn(
                    "the first demonstration takes no verdict".into(),
                ));
            }
            (false, None) => {
                return Err(Error::OutOfTurn(
                    "a demonstration after the first needs a verdict".into(),
                ));
            }
            (false, Some(v)) => v,
        };
        let new = self.archive.trajectories.len();
        let best = self.archive.best;
        let judgment = match verdict {
            Verdict::Better => Some(Judgment {
                winner: new,
                loser: best,
            }),
            Verdict::Worse => Some(Judgment {
                winner: best,
                loser: new,
            }),
            Verdict::CantTell => None,
        };
        let mut diffs = self.diffs.clone();
        if verdict == Verdict::CantTell && self.cant_tell > 0.0 {
            // The three-answer model: "can't tell" says the margin is small.
            diffs.push_cant_tell(u, &self.archive.trajectories[best]);
        } else if let Some(j) = judgment {
            let side = |k: usize| {
                if k == new {
                    u
                } else {
                    &self.archive.trajectories[k]
                }
            };
            match grade {
                Some(g) if self.posterior.answers().much > 0.0 => {
                    diffs.push_graded(side(j.winner), side(j.loser), g)
                }
                _ => diffs.push(side(j.winner), side(j.loser)),
            }
        }
        if let Some((winner, loser)) = pointed {
            diffs.push(winner, loser);
        }
        let report = if diffs.len() > self.diffs.len() {
            let mut posterior = self.posterior.clone();
            let (seed, step) = (self.seed, new as u64);
            let report =
                posterior.observe(&diffs, |c| stream(seed, &[role::MCMC, step, c as u64]))?;
            self.posterior = posterior;
            self.diffs = diffs;
            if let Some(j) = judgment {
                self.archive.judgments.push(j);
            }
            Some(report)
        } else {
            None
        };
        self.archive.trajectories.push(u.to_vec());
        if let Some(g) = grade {
            self.archive.grades.push((self.archive.verdicts.len(), g));
        }
        if let Some((winner, loser)) = pointed {
            self.archive
                .pointed
                .push((new, winner.to_vec(), loser.to_vec()));
        }
        self.archive.verdicts.push(verdict);
        if self.takes_best(verdict) {
            self.archive.best = new;
        }
        self.last_update = report;
        Ok(report)
    }

    /// Whether a demonstration given `verdict` becomes the best so far: on "better", and on
    /// "can't tell" with [`crate::SelectOptions::cant_tell_newer`].
    pub fn takes_best(&self, verdict: Verdict) -> bool {
        verdict == Verdict::Better || (verdict == Verdict::CantTell && self.cant_tell_newer)
    }

    /// The demonstrations tied to the best so far through "can't tell", the best first and the
    /// others in the order shown: each was judged "can't tell" against a member, or a member
    /// was judged "can't tell" against it. In the paper's loop these are the best and every
    /// later demonstration judged "can't tell" against it; with
    /// [`crate::SelectOptions::cant_tell_newer`] the best moves along a run of "can't tell",
    /// and the run stays tied to it.
    pub fn tied_to_best(&self) -> Vec<usize> {
        let a = &self.archive;
        if a.trajectories.is_empty() {
            return Vec::new();
        }
        // the best each demonstration was judged against
        let mut against = Vec::with_capacity(a.verdicts.len());
        let mut best = 0;
        for (k, &v) in a.verdicts.iter().enumerate() {
            against.push(best);
            if self.takes_best(v) {
                best = k + 1;
            }
        }
        let mut tied = vec![false; a.trajectories.len()];
        tied[a.best] = true;
        // spread the tie along every "can't tell" until nothing changes
        let mut changed = true;
        while changed {
            changed = false;
            for (k, &v) in a.verdicts.iter().enumerate().rev() {
                let (new, old) = (k + 1, against[k]);
                if v == Verdict::CantTell && tied[new] != tied[old] {
                    tied[new] = true;
                    tied[old] = true;
                    changed = true;
                }
            }
        }
        std::iter::once(a.best)
            .chain((0..a.trajectories.len()).filter(|&k| tied[k] && k != a.best))
            .collect()
    }

    /// The (demonstration, verdict) sequence that replaying takes.
    pub fn history(&self) -> Vec<(Vec<f64>, Option<Verdict>)> {
        self.archive
            .trajectories
            .iter()
            .enumerate()
            .map(|(i, u)| {
                (
                    u.clone(),
                    i.checked_sub(1).map(|k| self.archive.verdicts[k]),
                )
            })
            .collect()
    }
}
