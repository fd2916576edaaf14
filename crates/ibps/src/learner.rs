//! The learner: an ask/tell engine that owns no loop (paper section 2.5, docs/algorithm.md §6).
//!
//! - [`Learner::ask`] says what to demonstrate next and changes nothing: first a uniformly random
//!   behaviour, then the policy chosen by [`crate::select::select`]. Its randomness comes from a
//!   stream derived from the seed and the number of demonstrations so far, so asking twice gives
//!   the same answer, and so does a learner rebuilt by replaying its archive.
//! - [`Learner::tell`] records the demonstrated trajectory and the expert's verdict, and updates
//!   the posterior.
//! - [`Learner::best_policy`] is the answer at any time: Policy Iteration on the posterior mean.
//!
//! [`run_simulated`] is the short loop on top for a simulated expert, with an [`Observer`];
//! [`crate::metrics`] records what a study measures.

use std::time::Instant;

pub use crate::belief::{Answer, Archive, Belief, Judgment};
use crate::error::{Error, Result};
use crate::expert::{Expert, Grade, Shown, Verdict};
use crate::mdp::{
    Behaviour, Environment, MAX_FEATURE, Mdp, Policy, expected_features, policy_iteration,
};
use crate::posterior::{Diffs, Posterior, UpdateReport};
use crate::rng::{Rng64, role, stream};
use crate::select::{Selection, add_feature_candidates, select_avoiding};

mod choice;
mod settings;
pub use choice::run_simulated_choosing;
pub use settings::{
    GivenNoise, IntoValidSettings, PartialSettings, Settings, ValidSettings, discount_warning,
};

/// The most particle coordinates (`particles x D`) a learner holds: 10^8 numbers, 800 MB, held
/// about twice (the particles and the selection's column copy).
pub const MAX_PARTICLE_NUMBERS: usize = 100_000_000;

/// Refuses a particle cloud that would not fit in memory, before allocating it.
///
/// # Errors
/// [`Error::Config`] naming `particles` when `particles x dim` exceeds [`MAX_PARTICLE_NUMBERS`].
pub fn check_memory(dim: usize, particles: usize) -> Result<()> {
    match dim.checked_mul(particles) {
        Some(k) if k <= MAX_PARTICLE_NUMBERS => Ok(()),
        _ => Err(Error::Config {
            name: "particles",
            message: format!(
                "{particles} particles x D = {dim} is more than the {MAX_PARTICLE_NUMBERS} \
                 numbers a particle cloud may hold; describe the states by a few features \
                 (an ibps-mdp/1 `features` table, or --tiles for the grid world) or use fewer \
                 particles"
            ),
        }),
    }
}

/// A particle cloud of `particles` points on the sphere of `R^dim` says little when `dim` is
/// large: the particle of a uniform prior closest to any given utility lies, typically, at a
/// cosine of about `sqrt(2 ln n / D)` from it. Returns a warning for the person running the
/// learner when that falls below 1/2 (about `D > 8 ln n`: 61 dimensions for 2,000 particles, 74
/// for 10,000), and `None` otherwise. See docs/scale.md for the measurements behind it.
pub fn dimension_warning(dim: usize, particles: usize) -> Option<String> {
    let n = particles.max(2) as f64;
    let cosine = (2.0 * n.ln() / dim as f64).sqrt();
    (cosine < 0.5).then(|| {
        format!(
            "D = {dim} utility dimensions is large for {particles} particles (the nearest \
             particle of the prior lies at a cosine of about {cosine:.2} from any utility), so \
             the learner may learn little; describe the states or behaviours by a few features \
             (an ibps-mdp/1 `features` table, --tiles for the grid world, fewer columns for a \
             pool), or use more particles \
             (D <= 8 ln n takes {} particles for D = {dim})",
            particles_for(dim)
        )
    })
}

/// The particles `n` with `8 ln n >= dim`, saturating.
fn particles_for(dim: usize) -> String {
    let n = (dim as f64 / 8.0).exp();
    if n > 1e9 {
        "more than 10^9".into()
    } else {
        format!("about {:.0}", n.ceil())
    }
}

/// How [`Learner::tell_pointed`] reads a pointing at step `t` (docs/algorithm.md §6,
/// "Pointing").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Pointing {
    /// The demonstration held at `t` ([`held_at`]) over the demonstration itself: "it should
    /// have stopped there".
    Held,
    /// The state at `t` over the state at `t + 1`, each as a one-state trajectory: "that move
    /// was wrong".
    Step,
}

/// The trajectory `states` held at step `t`: `states[..=t]`, then `states[t]` to its end.
///
/// # Errors
/// [`Error::Invalid`] for `t` out of range.
pub fn held_at(states: &[usize], t: usize) -> Result<Vec<usize>> {
    let Some(&s) = states.get(t) else {
        return Err(Error::invalid(
            format!("step {t}"),
            format!("the demonstration has {} states", states.len()),
        ));
    };
    let mut out = states.to_vec();
    out[t..].fill(s);
    Ok(out)
}

/// The IBPS learner for one tabular model.
#[derive(Debug, Clone)]
pub struct Learner {
    mdp: Mdp,
    settings: ValidSettings,
    belief: Belief,
    /// With [`crate::SelectOptions::no_dead_ends`]: for each demonstration, the `u_bar` of the policy the
    /// learner asked for (`None` for the first, a random walk).
    asked: Vec<Option<Vec<f64>>>,
    /// The `u_bar` of the policy [`Learner::ask`] chose at this many demonstrations, so that
    /// [`Learner::tell`] need not choose it again (a cache: a pure function of the learner).
    chosen: std::sync::OnceLock<(usize, Vec<f64>)>,
    /// The same for [`Learner::ask_set`]: at this many demonstrations, for this many shown, the
    /// `u_bar` of each policy chosen.
    chosen_set: std::sync::OnceLock<(usize, usize, Vec<Vec<f64>>)>,
}

impl Learner {
    /// A fresh learner: prior particles drawn from the seed's prior stream.
    ///
    /// # Errors
    /// [`Error::Config`] for invalid settings.
    pub fn new(mdp: Mdp, settings: impl IntoValidSettings, seed: u64) -> Result<Self> {
        let settings = settings.into_valid()?;
        let belief = Belief::new(mdp.dim(), settings, seed)?.with_max_feature(
            if settings.select.normalize {
                MAX_FEATURE
            } else {
                MAX_FEATURE * (settings.select.horizon as f64 + 1.0)
            },
        );
        Ok(Learner {
            mdp,
            settings,
            belief,
            asked: Vec::new(),
            chosen: std::sync::OnceLock::new(),
            chosen_set: std::sync::OnceLock::new(),
        })
    }

    /// The tabular model.
    pub fn mdp(&self) -> &Mdp {
        &self.mdp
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
    /// The archive `U_t`.
    pub fn archive(&self) -> &Archive {
        self.belief.archive()
    }
    /// The judgments so far as the posterior sees them: difference vectors `winner - loser` (and
    /// `new - best` for "can't tell" answers), in the order they were given.
    pub fn diffs(&self) -> &Diffs {
        self.belief.diffs()
    }
    /// What the last judgment's update did.
    pub fn last_update(&self) -> Option<UpdateReport> {
        self.belief.last_update()
    }
    /// Number of demonstrations told so far (`u_0` included).
    pub fn n_demonstrations(&self) -> usize {
        self.belief.n_demonstrations()
    }
    /// The best-so-far trajectory's features, once there is one.
    pub fn u_best(&self) -> Option<&[f64]> {
        self.belief.u_best()
    }

    /// The random stream for `role` at the current step.
    fn step_stream(&self, role: u64, extra: u64) -> Rng64 {
        stream(self.seed(), &[role, self.n_demonstrations() as u64, extra])
    }

    /// What to demonstrate next: a uniformly random behaviour first, then the selected policy.
    /// Changes nothing; the same state gives the same answer.
    ///
    /// # Errors
    /// Errors of [`select_avoiding`].
    pub fn ask(&self) -> Result<Behaviour> {
        Ok(match self.selection()? {
            None => Behaviour::UniformRandom,
            Some(sel) => Behaviour::Policy(sel.policy),
        })
    }

    /// The full selection behind [`Learner::ask`] (`None` before the first demonstration).
    ///
    /// # Errors
    /// Errors of [`select_avoiding`].
    pub fn selection(&self) -> Result<Option<Selection>> {
        let Some(u_best) = self.u_best() else {
            return Ok(None);
        };
        let mut rng = self.step_stream(role::SELECT, 0);
        let avoid = self.dead_ends();
        let mut sel = select_avoiding(
            self.settings.strategy,
            &self.mdp,
            self.posterior(),
            u_best,
            &self.settings.select,
            &avoid,
            &mut rng,
        )?;
        if self.settings.select.feature_candidates {
            add_feature_candidates(
                self.settings.strategy,
                &self.mdp,
                self.posterior(),
                u_best,
                &self.settings.select,
                &avoid,
                &mut sel,
                &mut rng,
            )?;
        }
        if self.settings.select.no_dead_ends {
            let n = self.n_demonstrations();
            let _ = self.chosen.set((n, self.u_bar_of(&sel)));
        }
        Ok(Some(sel))
    }

    /// The `u_bar` of a selection's policy.
    fn u_bar_of(&self, sel: &Selection) -> Vec<f64> {
        sel.candidates
            .iter()
            .find(|c| c.policy == sel.policy)
            .map(|c| c.u_bar.clone())
            .unwrap_or_else(|| self.expected_features(&sel.policy))
    }

    /// The behaviours the next selection must not show, with [`crate::SelectOptions::no_dead_ends`] (empty
    /// without): the `u_bar` of the policy behind the best so far, and of every policy tied to it
    /// through "can't tell" ([`crate::belief::Belief::tied_to_best`]). Each demonstration is taken to be of the
    /// policy the learner asked for.
    pub fn dead_ends(&self) -> Vec<Vec<f64>> {
        if !self.settings.select.no_dead_ends {
            return Vec::new();
        }
        self.belief
            .tied_to_best()
            .into_iter()
            .filter_map(|k| self.asked.get(k).cloned().flatten())
            .collect()
    }

    /// The feature vector of a trajectory of model states, with the session's `gamma` and normalisation.
    ///
    /// # Errors
    /// [`Error::Invalid`] for an empty trajectory or a state out of range.
    pub fn features(&self, states: &[usize]) -> Result<Vec<f64>> {
        self.mdp.trajectory_features(
            states,
            self.settings.select.gamma,
            self.settings.select.normalize,
        )
    }

    /// The largest magnitude [`Learner::tell`] accepts in a trajectory's features: [`MAX_FEATURE`]
    /// (a normalised trajectory's features are an average of feature rows), times `H + 1` without
    /// normalisation. Beyond it the posterior's likelihoods could overflow.
    pub fn max_feature(&self) -> f64 {
        self.belief.max_feature()
    }

    /// Records a demonstration `u` and, except for the first, the expert's verdict on it against
    /// the best so far; updates the posterior.
    ///
    /// # Errors
    /// [`Error::OutOfTurn`] for a verdict on the first demonstration or none on a later one;
    /// [`Error::Dimension`] / [`Error::Invalid`] for a bad `u` (of the wrong length, or not finite,
    /// or above [`Learner::max_feature`]); [`Error::Inconsistent`] when the
    /// judgments admit no utility (the learner is then left as it was before the call); with
    /// [`crate::SelectOptions::no_dead_ends`], the errors of [`Learner::selection`] (the policy the learner
    /// asked for is recorded with the demonstration, and chosen again when `ask` was not called).
    pub fn tell(&mut self, u: &[f64], verdict: Option<Verdict>) -> Result<Option<UpdateReport>> {
        self.tell_answer(u, verdict, Answer::Plain)
    }

    /// [`Learner::tell`] with a grade ("much" or "slightly") on a "better" or "worse" verdict,
    /// read by the answer model when [`crate::PosteriorConfig::much`] is positive
    /// (docs/algorithm.md §2, "Graded answers") and kept in the archive's `grades` either way.
    /// [`Learner::history`] and [`Learner::replay`] carry no grades.
    ///
    /// # Errors
    /// As [`Learner::tell`]; [`Error::OutOfTurn`] for a grade on "can't tell".
    pub fn tell_graded(
        &mut self,
        u: &[f64],
        verdict: Option<Verdict>,
        grade: Option<Grade>,
    ) -> Result<Option<UpdateReport>> {
        self.tell_answer(u, verdict, grade.map_or(Answer::Plain, Answer::Graded))
    }

    /// [`Learner::tell`] with the person pointing at step `t` of the demonstration `states` as
    /// where it went wrong (docs/algorithm.md §6, "Pointing"), read as `reading` says: one more
    /// preference in the same update. [`Learner::history`] and [`Learner::replay`] carry no
    /// pointing.
    ///
    /// # Errors
    /// As [`Learner::tell`]; [`Error::Invalid`] for `t` out of range (the step reading needs a
    /// step after `t`) or a bad state; [`Error::OutOfTurn`] on the first demonstration.
    pub fn tell_pointed(
        &mut self,
        states: &[usize],
        verdict: Option<Verdict>,
        t: usize,
        reading: Pointing,
    ) -> Result<Option<UpdateReport>> {
        let u = self.features(states)?;
        let (winner, loser) = match reading {
            Pointing::Held => (self.features(&held_at(states, t)?)?, u.clone()),
            Pointing::Step => {
                let (Some(&a), Some(&b)) = (states.get(t), states.get(t + 1)) else {
                    return Err(Error::invalid(
                        format!("step {t}"),
                        format!(
                            "the step reading needs a step after it; the demonstration has {} states",
                            states.len()
                        ),
                    ));
                };
                (self.features(&[a])?, self.features(&[b])?)
            }
        };
        self.tell_answer(
            &u,
            verdict,
            Answer::Pointed {
                winner: &winner,
                loser: &loser,
            },
        )
    }

    fn tell_answer(
        &mut self,
        u: &[f64],
        verdict: Option<Verdict>,
        answer: Answer<'_>,
    ) -> Result<Option<UpdateReport>> {
        let n = self.n_demonstrations();
        let asked = if self.settings.select.no_dead_ends && n > 0 && verdict.is_some() {
            match self.chosen.get() {
                Some((k, u_bar)) if *k == n => Some(u_bar.clone()),
                _ => self.selection()?.map(|sel| self.u_bar_of(&sel)),
            }
        } else {
            None
        };
        self.tell_asked(u, verdict, answer, asked)
    }

    /// [`Learner::tell`] with the `u_bar` of the policy the learner asked for given (recorded
    /// with [`crate::SelectOptions::no_dead_ends`]).
    fn tell_asked(
        &mut self,
        u: &[f64],
        verdict: Option<Verdict>,
        answer: Answer<'_>,
        asked: Option<Vec<f64>>,
    ) -> Result<Option<UpdateReport>> {
        let report = self.belief.tell_answer(u, verdict, answer)?;
        if self.settings.select.no_dead_ends {
            self.asked.push(asked);
        }
        self.chosen = std::sync::OnceLock::new();
        self.chosen_set = std::sync::OnceLock::new();
        Ok(report)
    }

    /// Rebuilds a learner by replaying an archive's demonstrations and verdicts: the result is the
    /// same learner, posterior included, as the one that produced the archive.
    ///
    /// # Errors
    /// Errors of [`Learner::new`] and [`Learner::tell`].
    pub fn replay(
        mdp: Mdp,
        settings: impl IntoValidSettings,
        seed: u64,
        demos: &[(Vec<f64>, Option<Verdict>)],
    ) -> Result<Self> {
        let mut l = Learner::new(mdp, settings, seed)?;
        for (u, v) in demos {
            l.tell(u, *v)?;
        }
        Ok(l)
    }

    /// The (demonstration, verdict) sequence that [`Learner::replay`] takes.
    pub fn history(&self) -> Vec<(Vec<f64>, Option<Verdict>)> {
        self.belief.history()
    }

    /// The posterior mean utility `w_bar`.
    pub fn posterior_mean(&self) -> Vec<f64> {
        self.posterior().mean()
    }

    /// The current answer: the policy maximising EU (Policy Iteration on `<w_bar, phi>`).
    pub fn best_policy(&self) -> Policy {
        let reward = self
            .mdp
            .reward(&self.posterior().mean())
            .expect("posterior has the MDP's dimension");
        policy_iteration(&self.mdp, &reward, &self.settings.select.pi())
            .expect("validated settings")
    }

    /// `u_bar` of a policy under the session's horizon, discount and normalisation.
    pub fn expected_features(&self, policy: &Policy) -> Vec<f64> {
        let s = &self.settings;
        expected_features(
            &self.mdp,
            policy,
            s.select.gamma,
            s.select.horizon,
            s.select.normalize,
        )
    }
}

/// What happened in one interaction of a simulated session, as [`run_simulated`] hands it to an
/// [`Observer`] after the learner was told the verdict.
#[derive(Debug, Clone, Copy)]
pub struct Step<'a> {
    /// 1-based interaction number.
    pub interaction: usize,
    /// What the learner asked to demonstrate.
    pub behaviour: &'a Behaviour,
    /// The demonstration's states.
    pub states: &'a [usize],
    /// The demonstration's features `u`.
    pub u: &'a [f64],
    /// The best-so-far features it was compared with.
    pub u_best: &'a [f64],
    /// The expert's verdict.
    pub verdict: Verdict,
    /// What the posterior update did (`None`: a "can't tell" the learner does not use).
    pub report: Option<UpdateReport>,
    /// Wall time the learner spent choosing the behaviour, in milliseconds.
    pub select_ms: f64,
    /// Wall time the learner spent on the update, in milliseconds.
    pub update_ms: f64,
}

/// Watches a simulated session: called after each interaction with the learner as it is then.
/// The loop itself measures nothing; what a study records (true utilities, goal visits) is an
/// observer's business ([`crate::metrics::Recorder`]), so an embedding pays only for what it asks.
pub trait Observer {
    /// Called after each interaction.
    fn on_step(&mut self, _learner: &Learner, _step: &Step<'_>) {}
}

impl Observer for () {}

impl<F: FnMut(&Learner, &Step<'_>)> Observer for F {
    fn on_step(&mut self, learner: &Learner, step: &Step<'_>) {
        self(learner, step)
    }
}

/// Runs `interactions` rounds of IBPS against `expert` in `env`, handing each to `observer`
/// ([`crate::metrics::run_recorded`] records the study's metrics on top).
/// The world's randomness comes from `world_rng`; the learner's from `learner.seed()`.
///
/// # Errors
/// Errors of the learner.
pub fn run_simulated(
    env: &dyn Environment,
    learner: &mut Learner,
    expert: &mut dyn Expert,
    interactions: usize,
    world_rng: &mut Rng64,
    observer: &mut dyn Observer,
) -> Result<()> {
    let horizon = learner.settings().select.horizon;
    let mut best_states = if learner.n_demonstrations() == 0 {
        let states = env.demonstrate(&Behaviour::UniformRandom, horizon, world_rng);
        let u0 = learner.features(&states)?;
        learner.tell(&u0, None)?;
        states
    } else {
        Vec::new()
    };
    for interaction in 1..=interactions {
        let clock = Instant::now();
        let behaviour = learner.ask()?;
        let select_ms = clock.elapsed().as_secs_f64() * 1e3;
        let states = env.demonstrate(&behaviour, horizon, world_rng);
        let u = learner.features(&states)?;
        let u_best = learner.u_best().expect("u_0 was told").to_vec();
        let verdict = expert.judge(
            Shown {
                states: &states,
                u: &u,
            },
            Shown {
                states: &best_states,
                u: &u_best,
            },
        );
        let clock = Instant::now();
        let report = learner.tell(&u, Some(verdict))?;
        let update_ms = clock.elapsed().as_secs_f64() * 1e3;
        observer.on_step(
            learner,
            &Step {
                interaction,
                behaviour: &behaviour,
                states: &states,
                u: &u,
                u_best: &u_best,
                verdict,
                report,
                select_ms,
                update_ms,
            },
        );
        if verdict == Verdict::Better {
            best_states = states;
        }
    }
    Ok(())
}
