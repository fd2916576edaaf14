//! The choice of the best of several demonstrations shown together (docs/algorithm.md §11):
//! [`Learner::ask_set`] says which `K` behaviours to show, [`Learner::tell_choice`] records
//! the demonstrations and which of them (or the best so far) the expert named best, as the
//! pairwise tells [`Choice::tells`] lists; [`run_simulated_choosing`] is the loop for a
//! simulated expert.

use std::time::Instant;

use super::{Answer, Learner, Observer, Step};
use crate::belief::Belief;
use crate::error::{Error, Result};
use crate::expert::{Choice, Expert, Shown, Verdict};
use crate::mdp::{Behaviour, Environment};
use crate::posterior::UpdateReport;
use crate::rng::{Rng64, role};
use crate::select::{SetSelection, check_choice, select_set};

impl Belief {
    /// Records the demonstrations `shown` together and the choice among them and the best so
    /// far, as the pairwise tells of [`Choice::tells`] (each one demonstration, in that order);
    /// returns each tell's update. All or nothing: on an error the belief is as it was.
    ///
    /// # Errors
    /// [`Error::OutOfTurn`] before the first demonstration; the errors of [`Choice::tells`] and
    /// of [`Belief::tell`].
    pub fn tell_choice(
        &mut self,
        shown: &[Vec<f64>],
        choice: Choice,
    ) -> Result<Vec<Option<UpdateReport>>> {
        if self.n_demonstrations() == 0 {
            return Err(Error::OutOfTurn(
                "a choice needs a best so far: tell the first demonstration alone".into(),
            ));
        }
        let tells = choice.tells(shown.len())?;
        for u in shown {
            self.check(u)?;
        }
        let mut next = self.clone();
        let mut reports = Vec::with_capacity(tells.len());
        for (j, verdict) in tells {
            reports.push(next.tell(&shown[j], Some(verdict))?);
        }
        *self = next;
        Ok(reports)
    }
}

impl Learner {
    /// What to demonstrate next when the expert chooses among `k` new demonstrations and the
    /// best so far: before the first demonstration, one uniformly random behaviour (told alone,
    /// with no verdict); then the policies of [`Learner::set_selection`], at most `k`. Changes
    /// nothing; the same state gives the same answer, and `k = 1` gives [`Learner::ask`]'s.
    ///
    /// # Errors
    /// [`Error::Config`] for `k` out of range; the errors of [`select_set`].
    pub fn ask_set(&self, k: usize) -> Result<Vec<Behaviour>> {
        check_choice(k)?;
        Ok(match self.set_selection(k)? {
            None => vec![Behaviour::UniformRandom],
            Some(sel) => sel.policies.into_iter().map(Behaviour::Policy).collect(),
        })
    }

    /// The set selection behind [`Learner::ask_set`] (`None` before the first demonstration):
    /// [`select_set`] with the learner's strategy, options and dead ends, drawing from the
    /// same random stream as [`Learner::selection`].
    ///
    /// # Errors
    /// The errors of [`select_set`].
    pub fn set_selection(&self, k: usize) -> Result<Option<SetSelection>> {
        let Some(u_best) = self.u_best() else {
            return Ok(None);
        };
        let mut rng = self.step_stream(role::SELECT, 0);
        let sel = select_set(
            self.settings.strategy,
            &self.mdp,
            self.posterior(),
            u_best,
            &self.settings.select,
            &self.dead_ends(),
            k,
            &mut rng,
        )?;
        if self.settings.select.no_dead_ends {
            let n = self.n_demonstrations();
            let _ = self.chosen_set.set((n, k, sel.u_bars.clone()));
        }
        Ok(Some(sel))
    }

    /// Records the demonstrations `shown` of the behaviours [`Learner::ask_set`] gave, in its
    /// order, and the expert's choice among them and the best so far, as the pairwise tells of
    /// [`Choice::tells`]: each is one demonstration (so [`Learner::n_demonstrations`] grows by
    /// `shown.len()`). All or nothing: on an error the learner is as it was.
    ///
    /// # Errors
    /// [`Error::OutOfTurn`] before the first demonstration; [`Error::Config`] for too many
    /// demonstrations ([`check_choice`]); the errors of [`Choice::tells`] and of
    /// [`Learner::tell`] (with [`crate::SelectOptions::no_dead_ends`], the set selection is made
    /// again when `ask_set` was not called for this many).
    pub fn tell_choice(
        &mut self,
        shown: &[Vec<f64>],
        choice: Choice,
    ) -> Result<Vec<Option<UpdateReport>>> {
        let n = self.n_demonstrations();
        if n == 0 {
            return Err(Error::OutOfTurn(
                "a choice needs a best so far: tell the first demonstration alone".into(),
            ));
        }
        check_choice(shown.len())?;
        let tells = choice.tells(shown.len())?;
        for u in shown {
            self.belief.check(u)?;
        }
        let asked: Vec<Option<Vec<f64>>> = if self.settings.select.no_dead_ends {
            let u_bars = match self.chosen_set.get() {
                Some((at, k, u_bars)) if *at == n && *k == shown.len() => u_bars.clone(),
                _ => self
                    .set_selection(shown.len())?
                    .map(|s| s.u_bars)
                    .unwrap_or_default(),
            };
            (0..shown.len()).map(|j| u_bars.get(j).cloned()).collect()
        } else {
            vec![None; shown.len()]
        };
        let mut next = self.clone();
        let mut reports = Vec::with_capacity(tells.len());
        for (j, verdict) in tells {
            reports.push(next.tell_asked(
                &shown[j],
                Some(verdict),
                Answer::Plain,
                asked[j].clone(),
            )?);
        }
        *self = next;
        Ok(reports)
    }
}

/// [`super::run_simulated`] with the expert choosing among `k` new demonstrations and the best
/// so far ([`Expert::choose`]): rounds that each show the behaviours of [`Learner::ask_set`] and
/// tell the choice, until `interactions` pairwise tells ([`Choice::tells`], one per
/// demonstration shown after the first) have been made; the last round asks for no more
/// demonstrations than are left. `observer` is called after each tell, as for one interaction
/// of the pairwise loop: its `interaction` counts the tells, so `interaction + 1`
/// demonstrations have been watched. `select_ms` is the set selection's time on the round's
/// first tell, 0 on the others; `update_ms` each tell's own. With `k = 1` this is
/// [`super::run_simulated`]'s session.
///
/// # Errors
/// [`Error::Config`] for `k` out of range; errors of the learner.
#[allow(clippy::too_many_arguments)]
pub fn run_simulated_choosing(
    env: &dyn Environment,
    learner: &mut Learner,
    expert: &mut dyn Expert,
    k: usize,
    interactions: usize,
    world_rng: &mut Rng64,
    observer: &mut dyn Observer,
) -> Result<()> {
    check_choice(k)?;
    let horizon = learner.settings().select.horizon;
    let mut best_states = if learner.n_demonstrations() == 0 {
        let states = env.demonstrate(&Behaviour::UniformRandom, horizon, world_rng);
        let u0 = learner.features(&states)?;
        learner.tell(&u0, None)?;
        states
    } else {
        Vec::new()
    };
    let mut interaction = 0;
    while interaction < interactions {
        let clock = Instant::now();
        let sel = learner
            .set_selection(k.min(interactions - interaction))?
            .expect("the first demonstration was told");
        let mut select_ms = clock.elapsed().as_secs_f64() * 1e3;
        let behaviours: Vec<Behaviour> = sel.policies.into_iter().map(Behaviour::Policy).collect();
        let states: Vec<Vec<usize>> = behaviours
            .iter()
            .map(|b| env.demonstrate(b, horizon, world_rng))
            .collect();
        let us = states
            .iter()
            .map(|s| learner.features(s))
            .collect::<Result<Vec<_>>>()?;
        let choice = {
            let u_best = learner.u_best().expect("u_0 was told");
            let shown: Vec<Shown<'_>> = states
                .iter()
                .zip(&us)
                .map(|(s, u)| Shown { states: s, u })
                .collect();
            expert.choose(
                &shown,
                Shown {
                    states: &best_states,
                    u: u_best,
                },
            )
        };
        let asked = sel.u_bars;
        for (j, verdict) in choice.tells(us.len())? {
            let u_best = learner.u_best().expect("u_0 was told").to_vec();
            let clock = Instant::now();
            let asked_j = learner
                .settings
                .select
                .no_dead_ends
                .then(|| asked[j].clone());
            let report = learner.tell_asked(&us[j], Some(verdict), Answer::Plain, asked_j)?;
            let update_ms = clock.elapsed().as_secs_f64() * 1e3;
            interaction += 1;
            observer.on_step(
                learner,
                &Step {
                    interaction,
                    behaviour: &behaviours[j],
                    states: &states[j],
                    u: &us[j],
                    u_best: &u_best,
                    verdict,
                    report,
                    select_ms,
                    update_ms,
                },
            );
            select_ms = 0.0;
            if verdict == Verdict::Better {
                best_states = states[j].clone();
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests;
