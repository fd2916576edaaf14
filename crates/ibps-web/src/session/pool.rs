//! The pool side of a [`Session`]: creating one over a pool, the candidate it waits for, a
//! verdict on a candidate (or on a behaviour's features), appending candidates, and rebuilding
//! the pool and its learner from the stored document, batches and rows.

use std::time::Instant;

use ibps::pool::PoolLearner;
use ibps::{IntoValidSettings, ValidSettings};

use super::{Engine, EnvironmentSpec, Limits, Posted, Session};
use crate::error::{AppError, AppResult};
use crate::pool::{Candidates, PoolNext, render_pool_next};
use crate::render::now_ms;
use crate::store::{DemoRow, SessionRow};

pub(super) fn pool_replay(
    row: &SessionRow,
    pool: ibps::Pool,
    settings: ValidSettings,
    demos: &[DemoRow],
) -> AppResult<PoolLearner> {
    let failed = |e: ibps::Error| {
        AppError::Internal(format!(
            "session {}: replaying its archive failed: {e}",
            row.id
        ))
    };
    let mut learner = PoolLearner::new(pool, settings, row.seed).map_err(failed)?;
    // As [`PoolLearner::replay`]: a demonstration that names a candidate has its features.
    let check = |learner: &PoolLearner, d: &DemoRow, c: usize| {
        if learner.pool().get(c) == Some(d.features.as_slice()) {
            Ok(())
        } else {
            Err(AppError::Internal(format!(
                "session {}: stored demonstration {} names candidate {c}, whose features in the pool differ from the recorded ones",
                row.id, d.step
            )))
        }
    };
    for told in super::choice::told(row, demos)? {
        match told {
            super::Told::One(d) => {
                match d.candidate {
                    Some(c) => {
                        check(&learner, d, c)?;
                        learner.tell(c, d.verdict)
                    }
                    None => learner.tell_features(&d.features, d.verdict),
                }
                .map_err(failed)?;
            }
            super::Told::Choice { choice, shown } => {
                let mut indices = Vec::with_capacity(shown.len());
                for d in &shown {
                    let c = d.candidate.ok_or_else(|| {
                        AppError::Internal(format!(
                            "session {}: stored demonstration {} was shown for a choice over the pool but names no candidate",
                            row.id, d.step
                        ))
                    })?;
                    check(&learner, d, c)?;
                    indices.push(c);
                }
                learner.tell_choice(&indices, choice).map_err(failed)?;
            }
        }
    }
    Ok(learner)
}

/// The session's pool as it is now: the created one with the appended batches.
pub(super) fn grown_pool(
    row: &SessionRow,
    spec: &EnvironmentSpec,
    appended: &[Candidates],
) -> AppResult<ibps::Pool> {
    let mut pool = crate::world::build_pool(spec)
        .map_err(|e| AppError::Internal(format!("session {}: stored pool: {e}", row.id)))?;
    for (k, batch) in appended.iter().enumerate() {
        let rows: Vec<Vec<f64>> = batch.features.clone();
        pool.append(&rows, batch.ids.clone(), batch.media.clone())
            .map_err(|e| {
                AppError::Internal(format!(
                    "session {}: stored candidates, batch {k}: {e}",
                    row.id
                ))
            })?;
    }
    Ok(pool)
}

impl Session {
    /// A new pool session (not yet stored): the settings checked against `limits` and `fits`
    /// asked, with the session's estimated bytes ([`crate::pool::pool_bytes`]), from the
    /// document's size before the pool is built; then the document validated by the core and the
    /// learner's particles drawn.
    ///
    /// # Errors
    /// [`AppError::Invalid`] for an invalid pool (naming the place) or settings; what `fits`
    /// returns.
    pub fn create_pool(
        row: SessionRow,
        spec: EnvironmentSpec,
        settings: impl IntoValidSettings,
        limits: &Limits,
        fits: impl FnOnce(usize) -> AppResult<()>,
    ) -> AppResult<Self> {
        let settings = settings
            .into_valid()
            .map_err(|e| AppError::Invalid(e.to_string()))?;
        // The limits and the budget first, from the document's size: a pool refused for its size
        // is never built.
        if let EnvironmentSpec::Pool { pool } = &spec {
            let dim = pool.features.dim;
            if let Some(n) = pool.features.data.len().checked_div(dim) {
                let text = crate::pool::text_bytes(pool.ids.as_deref(), pool.media.as_deref());
                limits.check_pool(&settings, n, dim)?;
                fits(crate::pool::pool_bytes(&settings, n, dim, text, 0))?;
            }
        }
        let pool = crate::world::build_pool(&spec)?;
        limits.check_pool(&settings, pool.len(), pool.dim())?;
        let learner = PoolLearner::new(pool, settings, row.seed)
            .map_err(|e| AppError::Invalid(e.to_string()))?;
        Ok(Session {
            row,
            spec,
            engine: Engine::Pool {
                learner,
                appended: Vec::new(),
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

    /// The candidate a pool session waits for, computed once per step (and again after
    /// candidates were appended, which the next question considers).
    ///
    /// # Errors
    /// [`AppError::Conflict`] for a session that is not over a pool; [`AppError::Internal`] if
    /// the learner fails to choose.
    pub fn pool_pending(&mut self) -> AppResult<&PoolNext> {
        let step = self.step();
        if self.pool_next.as_ref().is_none_or(|n| n.step != step) {
            let next = render_pool_next(self.pool_learner()?)?;
            self.pool_next = Some(next);
        }
        Ok(self.pool_next.as_ref().expect("just computed"))
    }

    pub(super) fn tell_pool(&mut self, posted: Posted) -> AppResult<DemoRow> {
        let step = self.step();
        let learner = self.pool_learner()?;
        let (n, dim) = (learner.pool().len(), learner.pool().dim());
        let (features, candidate, shown_ms) = match (
            posted.states,
            posted.features,
            posted.candidate,
        ) {
            (Some(_), _, _) => {
                return Err(AppError::Invalid(
                    "`states`: a pool session has no model states; post `candidate` (an index into the pool), `features`, or neither (the candidate of /next)".into(),
                ));
            }
            (None, Some(_), Some(_)) => {
                return Err(AppError::BadRequest(
                    "give either `candidate` or `features`, not both".into(),
                ));
            }
            (None, Some(u), None) => {
                super::check_posted_features(
                    &u,
                    dim,
                    &format!("the pool's candidates have D = {dim}"),
                )?;
                (u, None, None)
            }
            (None, None, Some(c)) => {
                if c >= n {
                    return Err(AppError::Invalid(format!(
                        "`candidate` = {c} is not a candidate: the pool has {n} (indices 0 to {})",
                        n - 1
                    )));
                }
                let shown = self
                    .pool_next
                    .as_ref()
                    .filter(|p| p.step == step && p.candidate.index == c)
                    .map(|p| p.shown_ms);
                (learner.pool().row(c).to_vec(), Some(c), shown)
            }
            (None, None, None) => {
                let next = self.pool_pending()?;
                (
                    next.candidate.features.clone(),
                    Some(next.candidate.index),
                    Some(next.shown_ms),
                )
            }
        };
        let Engine::Pool { learner, .. } = &mut self.engine else {
            return Err(AppError::Internal("not a pool session".into()));
        };
        let clock = Instant::now();
        let report = match candidate {
            Some(c) => learner.tell(c, posted.verdict)?,
            None => learner.tell_features(&features, posted.verdict)?,
        };
        self.update_ms = Some(clock.elapsed().as_secs_f64() * 1e3);
        self.last_update = report;
        self.used_speculation = false;
        let row = DemoRow {
            step,
            states: None,
            poses: None,
            features,
            verdict: posted.verdict,
            idempotency_key: posted.idempotency_key,
            shown_ms,
            recorded_ms: now_ms(),
            candidate,
            choice: None,
        };
        self.demos.push(row.clone());
        Ok(row)
    }

    /// Appends candidates to a pool session's pool (the caller has checked the batch and the
    /// budget); returns the index of the first new one. The judgments and the posterior are
    /// untouched; the next question considers the new candidates.
    ///
    /// # Errors
    /// [`AppError::Conflict`] for a session that is not over a pool; [`AppError::Invalid`]
    /// naming the place for candidates the pool refuses (ids used twice, ids or media missing or
    /// extra); the session is then unchanged.
    pub fn append(&mut self, batch: Candidates) -> AppResult<usize> {
        self.pool_learner()?;
        let Engine::Pool { learner, appended } = &mut self.engine else {
            return Err(AppError::Internal("not a pool session".into()));
        };
        let first = learner
            .append(&batch.features, batch.ids.clone(), batch.media.clone())
            .map_err(|e| AppError::Invalid(format!("the candidates are invalid: {e}")))?;
        appended.push(batch);
        self.pool_next = None;
        self.pool_next_set = None;
        Ok(first)
    }

    /// Removes the last appended batch (its row could not be stored), rebuilding the pool and
    /// the learner without it.
    ///
    /// # Errors
    /// [`AppError::Internal`] if the replay fails.
    pub fn drop_last_batch(&mut self) -> AppResult<()> {
        if let Engine::Pool { appended, .. } = &mut self.engine {
            appended.pop();
        }
        self.rebuild()
    }
}
