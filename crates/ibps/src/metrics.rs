//! What a simulated study measures, computed by an [`crate::Observer`] of the session loop.
//!
//! [`run_simulated`] measures nothing itself; a [`Recorder`] turns each [`Step`] into an
//! [`InteractionRecord`] (the true utility of the current answer costs one Policy Iteration per
//! interaction), and [`run_recorded`] is the loop with a recorder, returning the rows.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::expert::{Expert, Verdict, is_error};
use crate::learner::{Learner, Step, run_simulated};
use crate::mdp::{Environment, policy_iteration};
use crate::posterior::Competence;
use crate::rng::Rng64;
use crate::sphere::dot;

/// One row of a simulated run (docs/algorithm.md §7), written after the `interaction`-th judgment.
///
/// In JSON, `shown` is left out when it is `interaction + 1` (the first demonstration and one
/// per judgment, as in every pairwise session started from scratch) and read back as that, so
/// results files written before it existed read the same and re-runs of them stay byte for
/// byte what they were.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(into = "Wire", from = "Wire")]
pub struct InteractionRecord {
    /// 1-based interaction number.
    pub interaction: usize,
    /// Demonstrations the teacher has watched so far, the first one included: after the
    /// `interaction`-th judgment of a session started from scratch, `interaction + 1`.
    pub shown: usize,
    /// `<w*, u_bar(pi_EU)>`.
    pub true_utility: f64,
    /// `<w*, u_bar(pi*)>` for the policy optimal under `w*`.
    pub optimal_true_utility: f64,
    /// Whether the verdict contradicted the sign of `<w*, u - u_best>`.
    pub expert_error: bool,
    /// The verdict.
    pub verdict: Verdict,
    /// ESS after the update.
    pub ess: f64,
    /// Whether the particles were rejuvenated.
    pub rejuvenated: bool,
    /// Wall time spent choosing the policy, in milliseconds.
    pub select_ms: f64,
    /// Wall time spent updating the posterior, in milliseconds.
    pub update_ms: f64,
    /// The learnt noise parameter (`M` for the ridge), posterior mean and 90% interval; only
    /// when it is learnt.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub competence: Option<Competence>,
}

/// [`InteractionRecord`] as written: `shown` only when it cannot be derived.
#[derive(Serialize, Deserialize)]
struct Wire {
    interaction: usize,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    shown: Option<usize>,
    true_utility: f64,
    optimal_true_utility: f64,
    expert_error: bool,
    verdict: Verdict,
    ess: f64,
    rejuvenated: bool,
    select_ms: f64,
    update_ms: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    competence: Option<Competence>,
}

impl From<InteractionRecord> for Wire {
    fn from(r: InteractionRecord) -> Wire {
        Wire {
            interaction: r.interaction,
            shown: (r.shown != r.interaction + 1).then_some(r.shown),
            true_utility: r.true_utility,
            optimal_true_utility: r.optimal_true_utility,
            expert_error: r.expert_error,
            verdict: r.verdict,
            ess: r.ess,
            rejuvenated: r.rejuvenated,
            select_ms: r.select_ms,
            update_ms: r.update_ms,
            competence: r.competence,
        }
    }
}

impl From<Wire> for InteractionRecord {
    fn from(w: Wire) -> InteractionRecord {
        InteractionRecord {
            interaction: w.interaction,
            shown: w.shown.unwrap_or(w.interaction + 1),
            true_utility: w.true_utility,
            optimal_true_utility: w.optimal_true_utility,
            expert_error: w.expert_error,
            verdict: w.verdict,
            ess: w.ess,
            rejuvenated: w.rejuvenated,
            select_ms: w.select_ms,
            update_ms: w.update_ms,
            competence: w.competence,
        }
    }
}

/// Builds the [`InteractionRecord`] of each step against the expert's known utility `w*`.
#[derive(Debug, Clone)]
pub struct Recorder {
    w_star: Vec<f64>,
    optimal: f64,
}

impl Recorder {
    /// A recorder for `learner`'s sessions with an expert of true utility `w_star`; computes
    /// `<w*, u_bar(pi*)>` once.
    ///
    /// # Errors
    /// [`Error::Dimension`] when `w_star` does not fit the learner's model; errors of Policy
    /// Iteration.
    pub fn new(learner: &Learner, w_star: &[f64]) -> Result<Recorder> {
        let dim = learner.mdp().dim();
        if w_star.len() != dim {
            return Err(Error::Dimension {
                what: "true utility",
                got: w_star.len(),
                expected: dim,
            });
        }
        let reward = learner.mdp().reward(w_star)?;
        let pi = policy_iteration(learner.mdp(), &reward, &learner.settings().select.pi())?;
        Ok(Recorder {
            w_star: w_star.to_vec(),
            optimal: dot(w_star, &learner.expected_features(&pi)),
        })
    }

    /// The record of `step`, with `learner` as it is after the step.
    pub fn record(&self, learner: &Learner, step: &Step<'_>) -> InteractionRecord {
        let pi_eu = learner.best_policy();
        let true_utility = dot(&self.w_star, &learner.expected_features(&pi_eu));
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

/// What every step of a simulated session shares, whatever it demonstrated (a policy's
/// trajectory or a pool's candidate).
pub(crate) struct Judged<'a> {
    pub(crate) interaction: usize,
    /// Demonstrations told to the learner so far (each one watched by the teacher).
    pub(crate) shown: usize,
    pub(crate) u: &'a [f64],
    pub(crate) u_best: &'a [f64],
    pub(crate) verdict: Verdict,
    pub(crate) report: Option<crate::posterior::UpdateReport>,
    pub(crate) select_ms: f64,
    pub(crate) update_ms: f64,
}

impl InteractionRecord {
    /// The record of a judged step, with the true utility of the learner's answer already
    /// computed, against the expert's `w*` and the posterior as it is after the step.
    pub(crate) fn of(
        w_star: &[f64],
        true_utility: f64,
        optimal: f64,
        posterior: &crate::posterior::Posterior,
        step: Judged<'_>,
    ) -> InteractionRecord {
        InteractionRecord {
            interaction: step.interaction,
            shown: step.shown,
            true_utility,
            optimal_true_utility: optimal,
            expert_error: is_error(w_star, step.u, step.u_best, step.verdict),
            verdict: step.verdict,
            ess: step.report.map_or_else(|| posterior.ess(), |r| r.ess),
            rejuvenated: step.report.is_some_and(|r| r.rejuvenated),
            select_ms: step.select_ms,
            update_ms: step.update_ms,
            competence: posterior
                .learns_competence()
                .then(|| posterior.competence())
                .flatten(),
        }
    }
}

/// [`run_simulated`] with a [`Recorder`]: the rows of the session.
///
/// # Errors
/// [`Error::Config`] when the expert has no true utility; errors of [`Recorder::new`] and of the
/// learner.
pub fn run_recorded(
    env: &dyn Environment,
    learner: &mut Learner,
    expert: &mut dyn Expert,
    interactions: usize,
    world_rng: &mut Rng64,
) -> Result<Vec<InteractionRecord>> {
    let w_star = expert
        .true_utility()
        .ok_or(Error::Config {
            name: "expert",
            message: "a recorded run needs an expert with a known utility".into(),
        })?
        .to_vec();
    let recorder = Recorder::new(learner, &w_star)?;
    let mut records = Vec::with_capacity(interactions);
    let mut observe = |l: &Learner, step: &Step<'_>| records.push(recorder.record(l, step));
    run_simulated(env, learner, expert, interactions, world_rng, &mut observe)?;
    Ok(records)
}
