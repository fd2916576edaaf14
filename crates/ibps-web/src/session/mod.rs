//! One teaching session: its environment, its learner, its archive, and the turn rules.
//!
//! A session is a [`Learner`] plus the rows it was told. The next demonstration is a pure
//! function of the session's seed and step: the learner's [`Learner::ask`] draws from
//! `(seed, SELECT, step)`, and the server's own rendition of that behaviour in the environment
//! draws from `(seed, WORLD, step)`. So a session rebuilt from its rows ([`Session::restore`])
//! shows exactly the demonstration it would have shown before a crash, and undo ([`Session::undo`])
//! returns to exactly the state before the undone judgment.

use std::sync::Arc;
use std::time::Instant;

use ibps::World;
use ibps::belief::Belief;
use ibps::mdp::Layout;
use ibps::pool::PoolLearner;
use ibps::posterior::UpdateReport;
use ibps::{IntoValidSettings, Learner, Mdp, Settings, ValidSettings, Verdict};
use serde::{Deserialize, Serialize};

use crate::error::{AppError, AppResult};
mod choice;
mod pool;
use choice::Told;
pub use choice::{PostedChoice, PostedShown, RecordedChoice, Tell, check_k};
use pool::{grown_pool, pool_replay};

pub use crate::fault::Fault;
pub use crate::limits::Limits;
use crate::pool::{Candidates, PoolNext, PoolNextSet};
pub use crate::render::{Next, NextSet, ShownDemo, now_ms, render_next};
use crate::speculate::{Outcome, Ready, Speculation, Speculator};
use crate::store::{DemoRow, SessionRow};
pub use crate::world::{EnvironmentSpec, Frame, frames};

/// The longest idempotency key, in characters (Unicode scalar values, as JSON Schema counts).
pub const MAX_KEY_CHARS: usize = 200;

/// The largest magnitude of a posted feature, as of a feature in an `ibps-mdp/1` file
/// ([`ibps::mdp::MAX_FEATURE`]).
pub const MAX_FEATURE: f64 = ibps::mdp::MAX_FEATURE;

/// A demonstration posted by a client.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Posted {
    /// The demonstration's index in the session; must be the one the session expects.
    pub step: usize,
    /// The verdict against the best so far; absent (or null) for the first demonstration.
    #[serde(default)]
    pub verdict: Option<Verdict>,
    /// The visited model states (the robot's demonstration).
    #[serde(default)]
    pub states: Option<Vec<usize>>,
    /// Or its feature vector `u`.
    #[serde(default)]
    pub features: Option<Vec<f64>>,
    /// The pool candidate shown (pool sessions only; default: the one `/next` proposes).
    #[serde(default)]
    pub candidate: Option<usize>,
    /// A key that makes posting twice record once.
    #[serde(default)]
    pub idempotency_key: Option<String>,
}

/// What posting a demonstration did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Recorded {
    /// The demonstration's step.
    pub step: usize,
    /// Its verdict.
    pub verdict: Option<Verdict>,
    /// Whether this idempotency key had already been recorded (nothing was recorded now).
    pub duplicate: bool,
    /// Whether the learner after this verdict had been computed while the expert watched
    /// ([`crate::speculate`]), so that recording it only installed the result.
    pub speculated: bool,
    /// Time the server took to answer, from the request's arrival to the response, ms (filled in
    /// by the handler).
    pub server_ms: f64,
}

/// What a session learns with: a tabular model and its world, or a pool of candidates.
#[derive(Debug)]
enum Engine {
    /// A world with a model to plan in (grid world, uploaded MDP, reaching robot).
    Tabular { world: Arc<World>, learner: Learner },
    /// A pool of candidate behaviours, with the batches appended since the session was created.
    Pool {
        learner: PoolLearner,
        appended: Vec<Candidates>,
    },
}

/// A live session.
#[derive(Debug)]
pub struct Session {
    row: SessionRow,
    spec: EnvironmentSpec,
    engine: Engine,
    demos: Vec<DemoRow>,
    next: Option<Next>,
    pool_next: Option<PoolNext>,
    next_set: Option<NextSet>,
    pool_next_set: Option<PoolNextSet>,
    update_ms: Option<f64>,
    last_update: Option<UpdateReport>,
    speculation: Option<Speculation>,
    used_speculation: bool,
    fault: Option<Fault>,
}

fn replay(
    row: &SessionRow,
    mdp: Mdp,
    settings: ValidSettings,
    demos: &[DemoRow],
) -> AppResult<Learner> {
    let failed = |e: ibps::Error| {
        AppError::Internal(format!(
            "session {}: replaying its archive failed: {e}",
            row.id
        ))
    };
    let mut learner = Learner::new(mdp, settings, row.seed).map_err(failed)?;
    for told in choice::told(row, demos)? {
        match told {
            Told::One(d) => learner.tell(&d.features, d.verdict).map(|_| ()),
            Told::Choice { choice, shown } => {
                let us: Vec<Vec<f64>> = shown.iter().map(|d| d.features.clone()).collect();
                learner.tell_choice(&us, choice).map(|_| ())
            }
        }
        .map_err(failed)?;
    }
    Ok(learner)
}

impl Session {
    /// A new session (not yet stored). `fits` is asked, before the learner's particles are
    /// drawn, whether the settings and the model fit the server's memory budget.
    ///
    /// # Errors
    /// [`AppError::Invalid`] for an invalid MDP or settings; what `fits` returns.
    pub fn create(
        row: SessionRow,
        spec: EnvironmentSpec,
        settings: impl IntoValidSettings,
        limits: &Limits,
        fits: impl FnOnce(&Settings, &Mdp) -> AppResult<()>,
    ) -> AppResult<Self> {
        let settings = settings
            .into_valid()
            .map_err(|e| AppError::Invalid(e.to_string()))?;
        let world = crate::world::build(&spec, row.seed)?;
        limits.check(&settings, world.model())?;
        fits(&settings, world.model())?;
        let learner = Learner::new(world.model().clone(), settings, row.seed)
            .map_err(|e| AppError::Invalid(e.to_string()))?;
        Ok(Session {
            row,
            spec,
            engine: Engine::Tabular {
                world: Arc::new(world),
                learner,
            },
            demos: Vec::new(),
            next: None,
            pool_next: None,
            next_set: None,
            pool_next_set: None,
            update_ms: None,
            last_update: None,
            speculation: None,
            used_speculation: false,
            fault: None,
        })
    }

    /// Checks that a stored session's settings can be read and are valid (without reading its
    /// environment, which is checked when the session is rebuilt).
    ///
    /// # Errors
    /// [`AppError::Internal`] naming what cannot be read.
    pub fn check_settings(id: &str, settings: &str) -> AppResult<()> {
        // Reading `ValidSettings` validates them.
        serde_json::from_str::<ValidSettings>(settings)
            .map(drop)
            .map_err(|e| AppError::Internal(format!("session {id}: stored settings: {e}")))
    }

    /// The estimated memory this session takes ([`crate::limits::estimate_bytes`]).
    pub fn bytes(&self, speculate: bool) -> usize {
        match &self.engine {
            Engine::Tabular { learner, .. } => crate::limits::estimate_bytes(
                learner.settings(),
                learner.mdp(),
                self.demos.len(),
                speculate,
            ),
            Engine::Pool { learner, .. } => {
                crate::pool::bytes_of(learner.settings(), learner.pool(), self.demos.len())
            }
        }
    }

    /// Rebuilds a stored session by replaying its demonstrations with its seed; a pool session's
    /// pool is the stored one grown by its appended batches (`appended`, their JSON, in order).
    ///
    /// # Errors
    /// [`AppError::Internal`] when the stored rows do not replay.
    pub fn restore(
        mut row: SessionRow,
        demos: Vec<DemoRow>,
        appended: &[String],
    ) -> AppResult<Self> {
        let bad = |what: &str, e: serde_json::Error| {
            AppError::Internal(format!("session {}: stored {what}: {e}", row.id))
        };
        // Parsed, the environment's text (tens of megabytes for a large MDP or pool) is not kept.
        let spec = crate::world::from_json(&std::mem::take(&mut row.environment)).map_err(|e| {
            AppError::Internal(format!("session {}: stored environment: {e}", row.id))
        })?;
        let settings: ValidSettings =
            serde_json::from_str(&row.settings).map_err(|e| bad("settings", e))?;
        if let Some((i, d)) = demos.iter().enumerate().find(|(i, d)| d.step != *i) {
            return Err(AppError::Internal(format!(
                "session {}: stored demonstration {i} is missing (the next stored one is step {})",
                row.id, d.step
            )));
        }
        let engine = if spec.is_pool() {
            let appended = appended
                .iter()
                .enumerate()
                .map(|(k, b)| {
                    serde_json::from_str(b).map_err(|e| bad(&format!("candidates (batch {k})"), e))
                })
                .collect::<AppResult<Vec<Candidates>>>()?;
            let pool = grown_pool(&row, &spec, &appended)?;
            let learner = pool_replay(&row, pool, settings, &demos)?;
            Engine::Pool { learner, appended }
        } else {
            let world = crate::world::build(&spec, row.seed)?;
            let learner = replay(&row, world.model().clone(), settings, &demos)?;
            Engine::Tabular {
                world: Arc::new(world),
                learner,
            }
        };
        let mut session = Session {
            row,
            spec,
            engine,
            demos,
            next: None,
            pool_next: None,
            next_set: None,
            pool_next_set: None,
            update_ms: None,
            last_update: None,
            speculation: None,
            used_speculation: false,
            fault: None,
        };
        session.last_update = session.belief().last_update();
        Ok(session)
    }

    /// Injects a fault into this session's engine (tests only, see [`Fault`]).
    pub fn inject(&mut self, fault: Option<Fault>) {
        self.fault = fault;
    }

    /// The stored row (its `environment` is empty once stored: the session keeps it parsed,
    /// [`Session::spec`]).
    pub fn row(&self) -> &SessionRow {
        &self.row
    }
    /// Takes the environment's text out of the row (to store it).
    pub fn take_environment(&mut self) -> String {
        std::mem::take(&mut self.row.environment)
    }
    /// The environment.
    pub fn spec(&self) -> &EnvironmentSpec {
        &self.spec
    }
    /// The tabular learner.
    ///
    /// # Errors
    /// [`AppError::Conflict`] for a pool session, which has a pool learner
    /// ([`Session::pool_learner`]).
    pub fn learner(&self) -> AppResult<&Learner> {
        match &self.engine {
            Engine::Tabular { learner, .. } => Ok(learner),
            Engine::Pool { .. } => Err(AppError::Conflict(format!(
                "session {} teaches over a pool of candidates, which has no model or policy: its answer is at /api/sessions/{}/best",
                self.row.id, self.row.id
            ))),
        }
    }
    /// The pool learner.
    ///
    /// # Errors
    /// [`AppError::Conflict`] for a session whose world is a model, not a pool.
    pub fn pool_learner(&self) -> AppResult<&PoolLearner> {
        match &self.engine {
            Engine::Pool { learner, .. } => Ok(learner),
            Engine::Tabular { .. } => Err(AppError::Conflict(format!(
                "session {} teaches in a {} world, not over a pool of candidates: its answer is at /api/sessions/{}/policy",
                self.row.id,
                self.spec.kind(),
                self.row.id
            ))),
        }
    }
    /// Whether the session teaches over a pool.
    pub fn is_pool(&self) -> bool {
        matches!(self.engine, Engine::Pool { .. })
    }
    /// The learner's settings.
    pub fn settings(&self) -> &Settings {
        match &self.engine {
            Engine::Tabular { learner, .. } => learner.settings(),
            Engine::Pool { learner, .. } => learner.settings(),
        }
    }
    /// What the learner believes: archive, judgments, posterior.
    pub fn belief(&self) -> &Belief {
        match &self.engine {
            Engine::Tabular { learner, .. } => learner.belief(),
            Engine::Pool { learner, .. } => learner.belief(),
        }
    }
    /// The batches of candidates appended to a pool session since its creation.
    pub fn appended(&self) -> &[Candidates] {
        match &self.engine {
            Engine::Pool { appended, .. } => appended,
            Engine::Tabular { .. } => &[],
        }
    }
    /// The demonstrations told so far.
    pub fn demos(&self) -> &[DemoRow] {
        &self.demos
    }
    /// The index of the demonstration the session waits for.
    pub fn step(&self) -> usize {
        self.demos.len()
    }
    /// What the last judgment's posterior update did.
    pub fn last_update(&self) -> Option<UpdateReport> {
        self.last_update
    }
    /// Time the last posterior update took, in milliseconds (since the server started).
    pub fn update_ms(&self) -> Option<f64> {
        self.update_ms
    }

    /// The demonstration the session waits for, computed once per step.
    ///
    /// # Errors
    /// [`AppError::Internal`] if the learner fails to choose.
    pub fn pending(&mut self) -> AppResult<&Next> {
        let step = self.step();
        if self.next.as_ref().is_none_or(|n| n.step != step) {
            if step > 0 && self.fault == Some(Fault::Panic) {
                panic!("injected fault: the learner panics choosing demonstration {step}");
            }
            let Engine::Tabular { world, learner } = &self.engine else {
                return Err(AppError::Internal(
                    "a pool session has candidates, not demonstrations to render".into(),
                ));
            };
            let mut next = render_next(learner, self.row.seed, world)?;
            if step > 0 && self.fault == Some(Fault::NonFinite) {
                next.features[0] = f64::NAN;
            }
            self.next = Some(next);
        }
        Ok(self.next.as_ref().expect("just computed"))
    }

    /// Queues on `pool` the learner after each possible verdict on the pending demonstration, and
    /// the demonstration that would follow ([`crate::speculate`]). While the person watches the
    /// animation the expensive part (a rejuvenation, the next selection) is done; the verdict then
    /// only installs the result, which is identical to computing it after the verdict. Nothing is
    /// started while the client posts its own demonstrations.
    ///
    /// # Errors
    /// [`AppError::Internal`] if the pending demonstration cannot be computed.
    pub fn speculate(&mut self, pool: &Speculator) -> AppResult<()> {
        let step = self.step();
        // Pool sessions do not speculate: their selection is an exact argmax over the pool (fast),
        // and the rejuvenation after a verdict is computed when the verdict comes.
        if self.is_pool()
            || step == 0
            || self.speculation.as_ref().is_some_and(|s| s.step() == step)
        {
            return Ok(());
        }
        // A client that demonstrates on its own (a robot posting its states or features) will not
        // post the server's rendition: computing verdicts on it would only waste CPU.
        if self.demos.last().is_some_and(|d| d.shown_ms.is_none()) {
            return Ok(());
        }
        // Nor while a client chooses among several: its next answer is a choice, not a verdict.
        if self.demos.last().is_some_and(|d| d.choice.is_some()) {
            return Ok(());
        }
        let features = self.pending()?.features.clone();
        if let Engine::Tabular { world, learner } = &self.engine {
            self.speculation = Some(pool.start(step, learner, features, self.row.seed, world));
        }
        Ok(())
    }

    /// Whether the last judgment installed a result computed in the background.
    pub fn used_speculation(&self) -> bool {
        self.used_speculation
    }

    /// The speculated result for `verdict` on `features` at the current step, if there is one.
    fn take_speculation(&mut self, features: &[f64], verdict: Option<Verdict>) -> Option<Ready> {
        let spec = self.speculation.take()?;
        match spec.take(self.step(), features, verdict?) {
            Outcome::Ready(ready) => Some(*ready),
            Outcome::Missing => None,
        }
    }

    /// The demonstration an idempotency key was recorded with, if it was.
    pub fn step_of_key(&self, key: &str) -> Option<&DemoRow> {
        self.demos
            .iter()
            .find(|d| d.idempotency_key.as_deref() == Some(key))
    }

    /// Whether `posted` repeats a judgment already recorded under its idempotency key: then
    /// nothing is to be recorded, and the answer is the earlier record.
    ///
    /// # Errors
    /// [`AppError::Conflict`] when the key was recorded with another step, verdict or
    /// demonstration: a key names one judgment.
    pub fn repeated(&self, posted: &Posted) -> AppResult<Option<Recorded>> {
        let Some(key) = posted.idempotency_key.as_deref() else {
            return Ok(None);
        };
        let Some(prev) = self.step_of_key(key) else {
            return Ok(None);
        };
        let same = prev.step == posted.step
            && prev.verdict == posted.verdict
            && posted
                .states
                .as_ref()
                .is_none_or(|s| Some(s) == prev.states.as_ref())
            && posted.features.as_ref().is_none_or(|u| *u == prev.features)
            && posted.candidate.is_none_or(|c| Some(c) == prev.candidate);
        if !same {
            let verdict = prev.verdict.map_or("none", crate::store::verdict_str);
            return Err(AppError::Conflict(format!(
                "idempotency key `{key}` was already used for another judgment (demonstration {}, verdict {verdict}): \
                 a key names one judgment, send a new key for a new one",
                prev.step
            )));
        }
        Ok(Some(Recorded {
            step: prev.step,
            verdict: prev.verdict,
            duplicate: true,
            speculated: false,
            server_ms: 0.0,
        }))
    }

    /// Checks a posted demonstration and tells it to the learner; returns the row to store.
    /// On error the session is unchanged. The caller stores the row, and calls
    /// [`Session::rollback`] if storing failed.
    ///
    /// # Errors
    /// [`AppError::Conflict`] out of turn (wrong step, a verdict on the first demonstration, none on
    /// a later one, judgments no utility explains); [`AppError::BadRequest`] / [`AppError::Invalid`]
    /// for a malformed trajectory.
    pub fn tell(&mut self, posted: Posted) -> AppResult<DemoRow> {
        let step = self.step();
        if posted.step != step {
            return Err(AppError::Conflict(format!(
                "judgment out of turn: this session expects demonstration {step}, got step {}",
                posted.step
            )));
        }
        check_key(posted.idempotency_key.as_deref())?;
        match (step, posted.verdict) {
            (0, Some(_)) => {
                return Err(AppError::Conflict(
                    "judgment out of turn: the first demonstration (step 0) is the baseline and takes no verdict".into(),
                ));
            }
            (s, None) if s > 0 => {
                return Err(AppError::Conflict(format!(
                    "judgment out of turn: demonstration {s} needs a verdict (better, worse or cant_tell)"
                )));
            }
            _ => {}
        }
        // The demonstrations a choice would show follow from the learner as it is now.
        self.next_set = None;
        self.pool_next_set = None;
        if self.is_pool() {
            return self.tell_pool(posted);
        }
        if posted.candidate.is_some() {
            return Err(AppError::Invalid(format!(
                "`candidate`: only pool sessions have candidates; this session's world is {}: post `states` or `features`",
                self.spec.kind()
            )));
        }
        self.tell_tabular(posted)
    }

    /// Checks a trajectory a client posted to a tabular session, as `states` or `features`
    /// (`place` prefixes the fields' names in the messages: `demonstrations[1].`); returns its
    /// states, when given, and its features.
    ///
    /// # Errors
    /// [`AppError::BadRequest`] for both or neither; [`AppError::Invalid`] naming the bad part.
    fn client_trajectory(
        &self,
        place: &str,
        states: Option<Vec<usize>>,
        features: Option<Vec<f64>>,
    ) -> AppResult<(Option<Vec<usize>>, Vec<f64>)> {
        let learner = self.learner()?;
        let (n_states, horizon, dim) = (
            learner.mdp().n_states(),
            learner.settings().select.horizon,
            learner.mdp().dim(),
        );
        match (states, features) {
            (Some(_), Some(_)) => Err(AppError::BadRequest(format!(
                "give either `{place}states` or `{place}features`, not both"
            ))),
            (None, None) => Err(AppError::BadRequest(format!(
                "give `{place}states` or `{place}features`"
            ))),
            (Some(states), None) => {
                if states.is_empty() {
                    return Err(AppError::Invalid(format!(
                        "`{place}states` is empty: a trajectory visits at least one state"
                    )));
                }
                if states.len() > horizon {
                    return Err(AppError::Invalid(format!(
                        "`{place}states` has {} states, more than this session's horizon of {horizon}",
                        states.len()
                    )));
                }
                if let Some(i) = states.iter().position(|&s| s >= n_states) {
                    return Err(AppError::Invalid(format!(
                        "{place}states[{i}] = {} is out of range: the MDP has {n_states} states",
                        states[i]
                    )));
                }
                let u = learner.features(&states)?;
                Ok((Some(states), u))
            }
            (None, Some(u)) => {
                check_posted_features(&u, dim, &format!("the MDP's features have {dim}")).map_err(
                    |e| match e {
                        AppError::Invalid(m) if !place.is_empty() => {
                            AppError::Invalid(format!("in `{}`: {m}", place.trim_end_matches('.')))
                        }
                        e => e,
                    },
                )?;
                Ok((None, u))
            }
        }
    }

    fn tell_tabular(&mut self, posted: Posted) -> AppResult<DemoRow> {
        let step = self.step();
        let mut poses = None;
        let (states, features, shown_ms) = match (posted.states, posted.features) {
            (None, None) => {
                let next = self.pending()?;
                poses = next
                    .frames
                    .as_ref()
                    .map(|f| f.iter().map(|f| f.pose).collect());
                (
                    Some(next.states.clone()),
                    next.features.clone(),
                    Some(next.shown_ms),
                )
            }
            (states, features) => {
                let (states, u) = self.client_trajectory("", states, features)?;
                (states, u, None)
            }
        };
        if let Some(i) = features.iter().position(|x| !x.is_finite()) {
            let message = format!(
                "feature {i} of demonstration {step} is {}: the MDP's features overflow along this trajectory",
                features[i]
            );
            // The server's own rendition is ours to get right; the client's states are its input.
            return Err(if shown_ms.is_some() {
                AppError::SessionFailed(message)
            } else {
                AppError::Invalid(message)
            });
        }
        if let Some(ready) = self.take_speculation(&features, posted.verdict) {
            if let Engine::Tabular { learner, .. } = &mut self.engine {
                *learner = ready.learner;
            }
            self.next = Some(Next {
                shown_ms: now_ms(),
                ..ready.next
            });
            self.update_ms = Some(ready.update_ms);
            self.last_update = ready.report;
            self.used_speculation = true;
        } else {
            self.used_speculation = false;
            let clock = Instant::now();
            let report = match &mut self.engine {
                Engine::Tabular { learner, .. } => learner.tell(&features, posted.verdict)?,
                Engine::Pool { .. } => {
                    return Err(AppError::Internal("not a tabular session".into()));
                }
            };
            self.update_ms = Some(clock.elapsed().as_secs_f64() * 1e3);
            self.last_update = report;
        }
        let row = DemoRow {
            step,
            states,
            poses,
            features,
            verdict: posted.verdict,
            idempotency_key: posted.idempotency_key,
            shown_ms,
            recorded_ms: now_ms(),
            candidate: None,
            choice: None,
        };
        self.demos.push(row.clone());
        Ok(row)
    }

    /// Undoes a [`Session::tell`] whose row could not be stored: rebuilds the learner without it.
    ///
    /// # Errors
    /// [`AppError::Internal`] if the replay fails.
    pub fn rollback(&mut self) -> AppResult<()> {
        self.demos.pop();
        self.rebuild()
    }

    /// Undoes a [`Session::tell_choice`] whose rows could not be stored (or any tells from
    /// `step` on): rebuilds the learner without them.
    ///
    /// # Errors
    /// [`AppError::Internal`] if the replay fails.
    pub fn rollback_to(&mut self, step: usize) -> AppResult<()> {
        self.demos.truncate(step);
        self.rebuild()
    }

    /// The first step the undo of the last judgment removes: the last demonstration's, or, when
    /// it was shown for a choice of the best, the choice's first (undo removes the whole choice).
    pub fn undo_from(&self) -> usize {
        let last = self.demos.len().saturating_sub(1);
        self.demos
            .last()
            .and_then(|d| d.choice)
            .map_or(last, |m| m.first)
    }

    /// Checks that `step` is the last judgment, the only one undo may remove.
    ///
    /// # Errors
    /// [`AppError::Conflict`] when there is no judgment to undo, or `step` is not the last one
    /// (for example a second click on undo that another undo already served).
    pub fn check_undo(&self, step: usize) -> AppResult<()> {
        if self.demos.len() < 2 {
            return Err(AppError::Conflict(
                "nothing to undo: this session has no judgment yet".into(),
            ));
        }
        let last = self.demos.len() - 1;
        if step != last {
            return Err(AppError::Conflict(format!(
                "undo out of turn: the last judgment is on demonstration {last}, not {step}; only the last judgment can be undone"
            )));
        }
        Ok(())
    }

    /// Removes the last judged demonstration, `step` (with the others of its choice, when it was
    /// shown for a choice of the best: [`Session::undo_from`]), and rebuilds the learner exactly
    /// as it was before. Returns the first removed step. The caller deletes the rows from the
    /// store first.
    ///
    /// # Errors
    /// [`AppError::Conflict`] as [`Session::check_undo`].
    pub fn undo(&mut self, step: usize) -> AppResult<usize> {
        self.check_undo(step)?;
        let from = self.undo_from();
        self.rollback_to(from)?;
        Ok(from)
    }

    fn rebuild(&mut self) -> AppResult<()> {
        self.speculation = None;
        self.pool_next = None;
        self.next_set = None;
        self.pool_next_set = None;
        match &mut self.engine {
            Engine::Tabular { learner, .. } => {
                *learner = replay(
                    &self.row,
                    learner.mdp().clone(),
                    *learner.settings(),
                    &self.demos,
                )?;
            }
            Engine::Pool { learner, appended } => {
                let pool = grown_pool(&self.row, &self.spec, appended)?;
                *learner = pool_replay(&self.row, pool, *learner.settings(), &self.demos)?;
            }
        }
        self.last_update = self.belief().last_update();
        self.update_ms = None;
        Ok(())
    }

    /// The best-so-far demonstration, when there is one.
    pub fn best(&self) -> Option<&DemoRow> {
        if self.demos.is_empty() {
            return None;
        }
        self.demos.get(self.belief().archive().best)
    }

    /// The world (`None` for a pool session).
    pub fn world(&self) -> Option<&World> {
        match &self.engine {
            Engine::Tabular { world, .. } => Some(world),
            Engine::Pool { .. } => None,
        }
    }

    /// Counts of verdicts: (better or worse, can't tell).
    pub fn n_judgments(&self) -> (usize, usize) {
        let v = &self.belief().archive().verdicts;
        let cant = v.iter().filter(|&&v| v == Verdict::CantTell).count();
        (v.len() - cant, cant)
    }

    /// The layout to draw the states on: the world's, or one row.
    pub fn layout(&self) -> Layout {
        let (world, n) = match &self.engine {
            Engine::Tabular { world, learner } => (world, learner.mdp().n_states()),
            Engine::Pool { .. } => {
                return Layout {
                    rows: 0,
                    cols: 0,
                    cells: Vec::new(),
                };
            }
        };
        world.layout().unwrap_or_else(|| Layout {
            rows: 1,
            cols: n,
            cells: (0..n).map(|s| (0, s)).collect(),
        })
    }
}

/// Checks an idempotency key's length.
///
/// # Errors
/// [`AppError::BadRequest`] for an empty key or one longer than [`MAX_KEY_CHARS`].
fn check_key(key: Option<&str>) -> AppResult<()> {
    if let Some(k) = key
        && (k.is_empty() || k.chars().count() > MAX_KEY_CHARS)
    {
        return Err(AppError::BadRequest(format!(
            "`idempotency_key` must have 1 to {MAX_KEY_CHARS} characters (Unicode scalar values)"
        )));
    }
    Ok(())
}

/// Checks posted `features` (of a tabular or a pool session): `dim` numbers (`expected` says
/// whose, in the message), each finite and of magnitude at most [`MAX_FEATURE`].
///
/// # Errors
/// [`AppError::Invalid`] naming the count or the first bad number (`features[3] = ...`).
fn check_posted_features(u: &[f64], dim: usize, expected: &str) -> AppResult<()> {
    if u.len() != dim {
        return Err(AppError::Invalid(format!(
            "`features` has {} numbers, {expected}",
            u.len()
        )));
    }
    if let Some(i) = u
        .iter()
        .position(|x| !x.is_finite() || x.abs() > MAX_FEATURE)
    {
        return Err(AppError::Invalid(format!(
            "features[{i}] = {:e} is not a finite number of magnitude at most {MAX_FEATURE:e}",
            u[i]
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn session() -> Session {
        let row = SessionRow {
            id: "t".into(),
            secret: "s".into(),
            name: String::new(),
            created_ms: 0,
            seed: 3,
            environment: "{\"kind\":\"gridworld\"}".into(),
            settings: "{}".into(),
        };
        let mut settings = Settings::default();
        settings.posterior.particles = 200;
        settings.posterior.thin = 2;
        settings.select.restarts = 3;
        settings.select.samples = 2;
        settings.select.horizon = 30;
        Session::create(
            row,
            EnvironmentSpec::Gridworld {
                size: None,
                tiles: None,
                nearness: None,
            },
            settings,
            &Limits::default(),
            |_, _| Ok(()),
        )
        .unwrap()
    }

    fn posted(step: usize, verdict: Option<Verdict>) -> Posted {
        Posted {
            step,
            verdict,
            ..Posted::default()
        }
    }

    fn conflict(r: AppResult<impl std::fmt::Debug>, needle: &str) {
        match r {
            Err(AppError::Conflict(m)) => assert!(m.contains(needle), "`{m}` lacks `{needle}`"),
            other => panic!("expected a conflict about `{needle}`, got {other:?}"),
        }
    }

    #[test]
    fn the_baseline_takes_no_verdict_and_later_steps_need_one() {
        let mut s = session();
        conflict(s.tell(posted(0, Some(Verdict::Better))), "baseline");
        s.tell(posted(0, None)).unwrap();
        conflict(s.tell(posted(1, None)), "needs a verdict");
        s.tell(posted(1, Some(Verdict::Worse))).unwrap();
        assert_eq!(s.step(), 2);
    }

    #[test]
    fn a_judgment_out_of_turn_changes_nothing() {
        let mut s = session();
        s.tell(posted(0, None)).unwrap();
        let before = s.learner().unwrap().posterior_mean();
        conflict(s.tell(posted(2, Some(Verdict::Better))), "out of turn");
        conflict(s.tell(posted(0, None)), "out of turn");
        assert_eq!(s.step(), 1);
        assert_eq!(s.learner().unwrap().posterior_mean(), before);
    }

    #[test]
    fn undo_removes_only_the_last_judgment() {
        let mut s = session();
        conflict(s.undo(0), "nothing to undo");
        s.tell(posted(0, None)).unwrap();
        conflict(s.undo(0), "nothing to undo");
        let after_baseline = s.learner().unwrap().posterior_mean();
        s.tell(posted(1, Some(Verdict::Better))).unwrap();
        s.tell(posted(2, Some(Verdict::Worse))).unwrap();
        conflict(s.undo(1), "not 1");
        assert_eq!(s.undo(2).unwrap(), 2);
        conflict(s.undo(2), "not 2");
        assert_eq!(s.undo(1).unwrap(), 1);
        assert_eq!(s.learner().unwrap().posterior_mean(), after_baseline);
    }

    #[test]
    fn an_idempotency_key_repeats_one_judgment_only() {
        let mut s = session();
        s.tell(posted(0, None)).unwrap();
        let p = Posted {
            idempotency_key: Some("k".into()),
            ..posted(1, Some(Verdict::Better))
        };
        assert!(s.repeated(&p).unwrap().is_none());
        s.tell(p.clone()).unwrap();
        assert!(s.repeated(&p).unwrap().unwrap().duplicate);
        let other = Posted {
            verdict: Some(Verdict::Worse),
            ..p
        };
        conflict(s.repeated(&other), "already used");
    }

    #[test]
    fn states_and_features_are_checked() {
        let mut s = session();
        let both = Posted {
            states: Some(vec![12]),
            features: Some(vec![0.0; 25]),
            ..posted(0, None)
        };
        assert!(matches!(s.tell(both), Err(AppError::BadRequest(_))));
        let out = Posted {
            states: Some(vec![12, 25]),
            ..posted(0, None)
        };
        assert!(matches!(s.tell(out), Err(AppError::Invalid(m)) if m.contains("states[1]")));
        let short = Posted {
            features: Some(vec![0.0; 3]),
            ..posted(0, None)
        };
        assert!(matches!(s.tell(short), Err(AppError::Invalid(_))));
        assert_eq!(s.step(), 0);
    }
}
