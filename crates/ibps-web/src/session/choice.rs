//! The choice of the best of several in a [`Session`] (docs/algorithm.md §11): the
//! demonstrations (or a pool's candidates) to show together, the choice posted on them, and the
//! grouping of the stored rows into the tells they were made as.
//!
//! A choice is recorded as what it is: its `k` demonstrations are `k` consecutive rows, in the
//! order of the choice's pairwise tells ([`Choice::tells`]), each carrying the choice and its own
//! place in the order shown ([`ChoiceMark`]). A restored session tells the choice again with
//! [`ibps::Learner::tell_choice`] (or the pool learner's), which derives the pairwise tells, so
//! it replays exactly; undo removes the whole choice.

use ibps::select::{MAX_CHOICE, check_choice};
use ibps::{Choice, Verdict};
use serde::{Deserialize, Serialize};

use super::{Engine, Session, check_key};
use crate::error::{AppError, AppResult};
use crate::pool::{PoolNextSet, render_pool_set};
use crate::render::{NextSet, now_ms, render_set};
use crate::store::{ChoiceMark, DemoRow, SessionRow};

/// One of the new demonstrations a client posts with a choice it demonstrated itself: its
/// visited states or its feature vector.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PostedShown {
    /// The visited model states.
    #[serde(default)]
    pub states: Option<Vec<usize>>,
    /// Or its feature vector `u`.
    #[serde(default)]
    pub features: Option<Vec<f64>>,
}

/// A choice of the best posted by a client (`POST /api/sessions/{id}/choice`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PostedChoice {
    /// The step of the first new demonstration (the session's `step`).
    pub step: usize,
    /// The 0-based index of the new demonstration named best, `"kept"` (the best so far stays
    /// best) or `"cant_tell"`.
    #[serde(with = "crate::choice_json")]
    pub choice: Choice,
    /// The `k` of `GET /choice?k=K` whose demonstrations (or candidates) were shown; needed
    /// unless `demonstrations` or `candidates` are given.
    #[serde(default)]
    pub k: Option<usize>,
    /// The new demonstrations, when the client demonstrated them itself (tabular sessions).
    #[serde(default)]
    pub demonstrations: Option<Vec<PostedShown>>,
    /// The candidates shown, in order (pool sessions; default: those of `GET /choice?k=K`).
    #[serde(default)]
    pub candidates: Option<Vec<usize>>,
    /// A key that makes posting twice record once.
    #[serde(default)]
    pub idempotency_key: Option<String>,
}

/// What posting a choice did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecordedChoice {
    /// The step of its first demonstration.
    pub step: usize,
    /// How many new demonstrations were shown.
    pub k: usize,
    /// The choice.
    #[serde(with = "crate::choice_json")]
    pub choice: Choice,
    /// The pairwise tells it stands for, in the order told: the place of the new demonstration
    /// in the order shown, and its verdict (each is one demonstration of the session, at steps
    /// `step`, `step + 1`, ...).
    pub tells: Vec<Tell>,
    /// Whether this idempotency key had already been recorded (nothing was recorded now).
    pub duplicate: bool,
    /// Time the server took to answer, from the request's arrival to the response, ms (filled in
    /// by the handler).
    pub server_ms: f64,
}

/// One pairwise tell of a choice.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Tell {
    /// The step the tell is recorded at.
    pub step: usize,
    /// The new demonstration's 0-based index in the order shown.
    pub shown: usize,
    /// Its verdict against the best so far at that point.
    pub verdict: Verdict,
}

/// The stored rows grouped as they were told.
pub(super) enum Told<'a> {
    /// A demonstration judged alone (or the first).
    One(&'a DemoRow),
    /// The demonstrations of one choice, in the order shown.
    Choice {
        /// The choice.
        choice: Choice,
        /// Its demonstrations, in the order shown.
        shown: Vec<&'a DemoRow>,
    },
}

/// Groups a session's stored rows into the tells they were made as, checking that each
/// choice's rows are whole and in the order of its pairwise tells.
///
/// # Errors
/// [`AppError::Internal`] naming the first row that does not fit its choice.
pub(super) fn told<'a>(row: &SessionRow, demos: &'a [DemoRow]) -> AppResult<Vec<Told<'a>>> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < demos.len() {
        let Some(mark) = demos[i].choice else {
            out.push(Told::One(&demos[i]));
            i += 1;
            continue;
        };
        let bad = |step: usize, why: &str| {
            AppError::Internal(format!(
                "session {}: stored demonstration {step} does not fit the choice stored at step {i}: {why}",
                row.id
            ))
        };
        if mark.first != i {
            return Err(bad(i, "its choice starts at another step"));
        }
        if !(1..=MAX_CHOICE).contains(&mark.k) {
            return Err(bad(i, &format!("it names {} demonstrations shown", mark.k)));
        }
        if i + mark.k > demos.len() {
            return Err(bad(i, "the choice's demonstrations are missing"));
        }
        let tells = mark
            .choice
            .tells(mark.k)
            .map_err(|e| bad(i, &e.to_string()))?;
        let mut shown: Vec<Option<&DemoRow>> = vec![None; mark.k];
        for (t, &(j, verdict)) in tells.iter().enumerate() {
            let d = &demos[i + t];
            let expected = ChoiceMark { shown: j, ..mark };
            if d.choice != Some(expected) || d.verdict != Some(verdict) {
                return Err(bad(
                    i + t,
                    "its place or verdict is not the choice's pairwise tell",
                ));
            }
            shown[j] = Some(d);
        }
        out.push(Told::Choice {
            choice: mark.choice,
            shown: shown
                .into_iter()
                .map(|d| d.expect("every place told"))
                .collect(),
        });
        i += mark.k;
    }
    Ok(out)
}

/// Checks `k`, the number of new demonstrations to show together.
///
/// # Errors
/// [`AppError::Invalid`] naming `k` out of range.
pub fn check_k(k: usize) -> AppResult<()> {
    check_choice(k).map_err(|_| {
        AppError::Invalid(format!(
            "`k` = {k}: a choice shows 1 to {MAX_CHOICE} new demonstrations at once"
        ))
    })
}

impl Session {
    /// Checks that the session may take a choice now: after the first demonstration.
    fn check_choice_turn(&self) -> AppResult<()> {
        if self.step() == 0 {
            return Err(AppError::Conflict(format!(
                "choice out of turn: a choice needs a best so far, and session {} has no demonstration yet: post the first one (step 0) alone to /api/sessions/{}/demonstrations",
                self.row.id, self.row.id
            )));
        }
        Ok(())
    }

    /// The `k` demonstrations a tabular session shows together next, computed once per step.
    ///
    /// # Errors
    /// [`AppError::Invalid`] for `k` out of range; [`AppError::Conflict`] before the first
    /// demonstration and for a pool session ([`Session::pool_pending_set`]).
    pub fn pending_set(&mut self, k: usize) -> AppResult<&NextSet> {
        check_k(k)?;
        self.check_choice_turn()?;
        let step = self.step();
        if self
            .next_set
            .as_ref()
            .is_none_or(|n| n.step != step || n.k != k)
        {
            let Engine::Tabular { world, learner } = &self.engine else {
                return Err(AppError::Internal(
                    "a pool session has candidates, not demonstrations to render".into(),
                ));
            };
            self.next_set = Some(render_set(learner, self.row.seed, world, k)?);
        }
        Ok(self.next_set.as_ref().expect("just computed"))
    }

    /// The `k` candidates a pool session shows together next, computed once per step (and again
    /// after candidates were appended).
    ///
    /// # Errors
    /// As [`Session::pending_set`].
    pub fn pool_pending_set(&mut self, k: usize) -> AppResult<&PoolNextSet> {
        check_k(k)?;
        self.check_choice_turn()?;
        let step = self.step();
        if self
            .pool_next_set
            .as_ref()
            .is_none_or(|n| n.step != step || n.k != k)
        {
            let set = render_pool_set(self.pool_learner()?, k)?;
            self.pool_next_set = Some(set);
        }
        Ok(self.pool_next_set.as_ref().expect("just computed"))
    }

    /// Whether `posted` repeats a choice already recorded under its idempotency key: then
    /// nothing is to be recorded, and the answer is the earlier record.
    ///
    /// # Errors
    /// [`AppError::Conflict`] when the key was recorded with another judgment.
    pub fn repeated_choice(&self, posted: &PostedChoice) -> AppResult<Option<RecordedChoice>> {
        let Some(key) = posted.idempotency_key.as_deref() else {
            return Ok(None);
        };
        let Some(prev) = self.step_of_key(key) else {
            return Ok(None);
        };
        let same = prev.choice.filter(|m| {
            let rows = &self.demos[m.first..(m.first + m.k).min(self.demos.len())];
            let at = |j: usize| rows.iter().find(|d| d.choice.is_some_and(|c| c.shown == j));
            m.first == posted.step
                && m.choice == posted.choice
                && posted.k.is_none_or(|k| k == m.k)
                && posted.demonstrations.as_ref().is_none_or(|ds| {
                    ds.len() == m.k
                        && ds.iter().enumerate().all(|(j, d)| {
                            at(j).is_some_and(|r| {
                                d.states
                                    .as_ref()
                                    .is_none_or(|s| Some(s) == r.states.as_ref())
                                    && d.features.as_ref().is_none_or(|u| *u == r.features)
                            })
                        })
                })
                && posted.candidates.as_ref().is_none_or(|cs| {
                    cs.len() == m.k
                        && cs
                            .iter()
                            .enumerate()
                            .all(|(j, &c)| at(j).is_some_and(|r| r.candidate == Some(c)))
                })
        });
        let Some(mark) = same else {
            return Err(AppError::Conflict(format!(
                "idempotency key `{key}` was already used for another judgment (at demonstration {}): \
                 a key names one judgment, send a new key for a new one",
                prev.step
            )));
        };
        Ok(Some(self.recorded_choice(mark, true)))
    }

    /// The record of the choice whose rows start at `mark.first`.
    fn recorded_choice(&self, mark: ChoiceMark, duplicate: bool) -> RecordedChoice {
        let rows = &self.demos[mark.first..(mark.first + mark.k).min(self.demos.len())];
        RecordedChoice {
            step: mark.first,
            k: mark.k,
            choice: mark.choice,
            tells: rows
                .iter()
                .map(|d| Tell {
                    step: d.step,
                    shown: d.choice.map_or(0, |c| c.shown),
                    verdict: d.verdict.unwrap_or(Verdict::CantTell),
                })
                .collect(),
            duplicate,
            server_ms: 0.0,
        }
    }

    /// Checks a posted choice and tells it to the learner as its pairwise tells; returns the
    /// record and the rows to store (one per new demonstration, in the order told). On error the
    /// session is unchanged. The caller stores the rows, and calls [`Session::rollback_to`] with
    /// `record.step` if storing failed.
    ///
    /// # Errors
    /// [`AppError::Conflict`] out of turn (wrong step, before the first demonstration, judgments
    /// no utility explains); [`AppError::BadRequest`] / [`AppError::Invalid`] for a `k`, a
    /// `choice`, demonstrations or candidates that do not fit.
    pub fn tell_choice(
        &mut self,
        posted: PostedChoice,
    ) -> AppResult<(RecordedChoice, Vec<DemoRow>)> {
        let step = self.step();
        if posted.step != step {
            return Err(AppError::Conflict(format!(
                "choice out of turn: this session expects demonstration {step}, got step {}",
                posted.step
            )));
        }
        check_key(posted.idempotency_key.as_deref())?;
        if let Some(k) = posted.k {
            check_k(k)?;
        }
        self.check_choice_turn()?;
        let given = posted
            .demonstrations
            .as_ref()
            .map(Vec::len)
            .or(posted.candidates.as_ref().map(Vec::len));
        if let (Some(k), Some(n)) = (posted.k, given)
            && k != n
        {
            return Err(AppError::BadRequest(format!(
                "`k` = {k}, but {n} {} were posted: give one or the other, or the same number",
                if posted.candidates.is_some() {
                    "candidates"
                } else {
                    "demonstrations"
                }
            )));
        }
        if let Some(n) = given {
            check_k(n).map_err(|_| {
                AppError::Invalid(format!(
                    "{n} new demonstrations posted: a choice shows 1 to {MAX_CHOICE} at once"
                ))
            })?;
        }
        let shown = if self.is_pool() {
            self.pool_shown(&posted)?
        } else {
            self.tabular_shown(&posted)?
        };
        let k = shown.len();
        if let Choice::New(c) = posted.choice
            && c >= k
        {
            return Err(AppError::Invalid(format!(
                "`choice` = {c} is out of range: {k} new demonstrations were shown, so it is 0 to {}, \"kept\" or \"cant_tell\"",
                k - 1
            )));
        }
        for (j, s) in shown.iter().enumerate() {
            if let Some(i) = s.features.iter().position(|x| !x.is_finite()) {
                let message = format!(
                    "feature {i} of new demonstration {j} is {}: the features overflow along this trajectory",
                    s.features[i]
                );
                return Err(if s.shown_ms.is_some() {
                    AppError::SessionFailed(message)
                } else {
                    AppError::Invalid(message)
                });
            }
        }
        let tells = posted.choice.tells(k)?;
        let clock = std::time::Instant::now();
        match &mut self.engine {
            Engine::Tabular { learner, .. } => {
                let us: Vec<Vec<f64>> = shown.iter().map(|s| s.features.clone()).collect();
                learner.tell_choice(&us, posted.choice)?;
            }
            Engine::Pool { learner, .. } => {
                let indices: Vec<usize> = shown.iter().filter_map(|s| s.candidate).collect();
                learner.tell_choice(&indices, posted.choice)?;
            }
        }
        self.update_ms = Some(clock.elapsed().as_secs_f64() * 1e3);
        self.last_update = self.belief().last_update();
        self.speculation = None;
        self.used_speculation = false;
        self.next_set = None;
        self.pool_next_set = None;
        let recorded_ms = now_ms();
        let mut key = posted.idempotency_key;
        let rows: Vec<DemoRow> = tells
            .iter()
            .enumerate()
            .map(|(t, &(j, verdict))| {
                let s = &shown[j];
                DemoRow {
                    step: step + t,
                    states: s.states.clone(),
                    poses: s.poses.clone(),
                    features: s.features.clone(),
                    verdict: Some(verdict),
                    idempotency_key: key.take(),
                    shown_ms: s.shown_ms,
                    recorded_ms,
                    candidate: s.candidate,
                    choice: Some(ChoiceMark {
                        first: step,
                        k,
                        shown: j,
                        choice: posted.choice,
                    }),
                }
            })
            .collect();
        self.demos.extend(rows.iter().cloned());
        let mark = rows[0].choice.expect("just marked");
        Ok((self.recorded_choice(mark, false), rows))
    }

    /// The new demonstrations of a choice on a tabular session: the client's, or those of
    /// [`Session::pending_set`].
    fn tabular_shown(&mut self, posted: &PostedChoice) -> AppResult<Vec<ShownRow>> {
        if posted.candidates.is_some() {
            return Err(AppError::Invalid(format!(
                "`candidates`: only pool sessions have candidates; this session's world is {}: post `demonstrations` (their `states` or `features`), or `k` alone",
                self.spec.kind()
            )));
        }
        if let Some(ds) = &posted.demonstrations {
            return ds
                .iter()
                .enumerate()
                .map(|(j, d)| {
                    let (states, features) = self.client_trajectory(
                        &format!("demonstrations[{j}]."),
                        d.states.clone(),
                        d.features.clone(),
                    )?;
                    Ok(ShownRow {
                        states,
                        poses: None,
                        features,
                        shown_ms: None,
                        candidate: None,
                    })
                })
                .collect();
        }
        let k = posted.k.ok_or_else(no_k)?;
        let set = self.pending_set(k)?;
        Ok(set
            .demonstrations
            .iter()
            .map(|d| ShownRow {
                states: Some(d.states.clone()),
                poses: d
                    .frames
                    .as_ref()
                    .map(|f| f.iter().map(|f| f.pose).collect()),
                features: d.features.clone(),
                shown_ms: Some(set.shown_ms),
                candidate: None,
            })
            .collect())
    }

    /// The candidates of a choice on a pool session: the client's, or those of
    /// [`Session::pool_pending_set`].
    fn pool_shown(&mut self, posted: &PostedChoice) -> AppResult<Vec<ShownRow>> {
        if posted.demonstrations.is_some() {
            return Err(AppError::Invalid(
                "`demonstrations`: a pool session chooses among its candidates: post `candidates` (their indices in the pool), or `k` alone".into(),
            ));
        }
        if let Some(cs) = &posted.candidates {
            let pool = self.pool_learner()?.pool();
            let mut rows = Vec::with_capacity(cs.len());
            for (j, &c) in cs.iter().enumerate() {
                let u = pool.get(c).ok_or_else(|| {
                    AppError::Invalid(format!(
                        "candidates[{j}] = {c} is not a candidate: the pool has {} (indices 0 to {})",
                        pool.len(),
                        pool.len().saturating_sub(1)
                    ))
                })?;
                if cs[..j].contains(&c) {
                    return Err(AppError::Invalid(format!(
                        "candidates[{j}] = {c} was shown already: each candidate is shown once in a choice"
                    )));
                }
                let shown_ms = self
                    .pool_next_set
                    .as_ref()
                    .filter(|p| p.step == self.step() && p.candidates.iter().any(|x| x.index == c))
                    .map(|p| p.shown_ms);
                rows.push(ShownRow {
                    states: None,
                    poses: None,
                    features: u.to_vec(),
                    shown_ms,
                    candidate: Some(c),
                });
            }
            return Ok(rows);
        }
        let k = posted.k.ok_or_else(no_k)?;
        let set = self.pool_pending_set(k)?;
        Ok(set
            .candidates
            .iter()
            .map(|c| ShownRow {
                states: None,
                poses: None,
                features: c.features.clone(),
                shown_ms: Some(set.shown_ms),
                candidate: Some(c.index),
            })
            .collect())
    }
}

fn no_k() -> AppError {
    AppError::BadRequest(
        "give `k` (the K of GET /choice?k=K whose demonstrations were shown), or the new demonstrations themselves (`demonstrations`, or a pool's `candidates`)".into(),
    )
}

/// A new demonstration of a choice, before it is told.
struct ShownRow {
    states: Option<Vec<usize>>,
    poses: Option<Vec<ibps::env::reaching::Pose>>,
    features: Vec<f64>,
    shown_ms: Option<i64>,
    candidate: Option<usize>,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row() -> SessionRow {
        SessionRow {
            id: "t".into(),
            secret: "s".into(),
            name: String::new(),
            created_ms: 0,
            seed: 1,
            environment: String::new(),
            settings: String::new(),
        }
    }

    fn demo(step: usize, verdict: Option<Verdict>, choice: Option<ChoiceMark>) -> DemoRow {
        DemoRow {
            step,
            states: None,
            poses: None,
            features: vec![step as f64],
            verdict,
            idempotency_key: None,
            shown_ms: None,
            recorded_ms: 0,
            candidate: None,
            choice,
        }
    }

    fn rows_of(choice: Choice) -> Vec<DemoRow> {
        let mut rows = vec![demo(0, None, None)];
        for (t, (j, v)) in choice.tells(3).unwrap().into_iter().enumerate() {
            let mark = ChoiceMark {
                first: 1,
                k: 3,
                shown: j,
                choice,
            };
            rows.push(demo(1 + t, Some(v), Some(mark)));
        }
        rows.push(demo(4, Some(Verdict::Worse), None));
        rows
    }

    #[test]
    fn stored_rows_group_back_into_the_choice_in_the_order_shown() {
        let rows = rows_of(Choice::New(2));
        let told = told(&row(), &rows).unwrap();
        assert_eq!(told.len(), 3);
        let Told::Choice { choice, shown } = &told[1] else {
            panic!("the second tell is the choice");
        };
        assert_eq!(*choice, Choice::New(2));
        // Told as 2 (better), 0, 1 (worse): shown in the order 0, 1, 2 = steps 2, 3, 1.
        let steps: Vec<usize> = shown.iter().map(|d| d.step).collect();
        assert_eq!(steps, vec![2, 3, 1]);
        assert!(matches!(told[2], Told::One(d) if d.step == 4));
    }

    #[test]
    fn a_choice_whose_rows_do_not_fit_it_is_refused_naming_the_row() {
        let mut rows = rows_of(Choice::Kept);
        rows[2].verdict = Some(Verdict::Better);
        let Err(AppError::Internal(m)) = told(&row(), &rows) else {
            panic!("a wrong verdict is refused");
        };
        assert!(
            m.contains("demonstration 2 does not fit the choice stored at step 1"),
            "{m}"
        );
        let mut rows = rows_of(Choice::CantTell);
        rows.truncate(3);
        let Err(AppError::Internal(m)) = told(&row(), &rows) else {
            panic!("a choice missing a row is refused");
        };
        assert!(m.contains("missing"), "{m}");
    }
}
