//! The routes and the view of pool sessions: `GET /api/sessions/{id}` of a pool ([`PoolView`]),
//! `POST /api/sessions/{id}/candidates` ([`append`]) and `GET /api/sessions/{id}/best`
//! ([`best`]). Creating a pool session, asking for its next candidate, posting a verdict, undo,
//! export and delete go through the same routes as every session ([`crate::api`]).

use axum::Json;
use axum::extract::State;
use axum::http::HeaderMap;
use ibps::Settings;
use serde::Serialize;
use serde_json::json;

use crate::api::{
    AnyView, ApiJson, ApiPath, LastJudgment, authorised, blocking, competence_in_words, finite,
    view,
};
use crate::error::{AppError, AppResult};
use crate::pool::{BestCandidate, Candidate, Candidates, PoolBelief, PoolNext, best_candidate};
use crate::session::Session;
use crate::state::AppState;

/// The best-so-far demonstration of a pool session.
#[derive(Debug, Clone, Serialize)]
pub struct PoolBestSoFar {
    /// Its step.
    pub step: usize,
    /// The candidate it was (`None` when it was told by its features alone).
    pub candidate: Option<Candidate>,
    /// Its features.
    pub features: Vec<f64>,
}

/// A pool session's full view: what the page draws and what a robot needs.
#[derive(Debug, Clone, Serialize)]
pub struct PoolView {
    /// Identifier.
    pub id: String,
    /// Label.
    pub name: String,
    /// Environment kind: `pool`.
    pub environment: &'static str,
    /// Why this session may learn little (`D` large for the number of particles), when it may.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub warning: Option<String>,
    /// The learner's seed, as a decimal string (exact in JavaScript).
    pub seed: String,
    /// The settings.
    pub settings: Settings,
    /// Candidates in the pool `N` (appended ones included).
    pub n_candidates: usize,
    /// Features per candidate `D`.
    pub dim: usize,
    /// The features' names, when the pool names them.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub feature_names: Option<Vec<String>>,
    /// The step the session waits for.
    pub step: usize,
    /// The last judged demonstration.
    pub last: Option<LastJudgment>,
    /// The best so far.
    pub best: Option<PoolBestSoFar>,
    /// The candidate waiting for a verdict.
    pub next: PoolNext,
    /// The belief.
    pub belief: PoolBelief,
}

/// Builds the view of a pool session (computes the next candidate if needed).
///
/// # Errors
/// [`AppError::Conflict`] for a session that is not over a pool; [`AppError::Internal`] if the
/// learner fails; [`AppError::SessionFailed`] for a non-finite number.
pub fn pool_view(s: &mut Session) -> AppResult<PoolView> {
    let next = s.pool_pending()?.clone();
    let learner = s.pool_learner()?;
    let pool = learner.pool();
    let (best, expected_utility, mean) = best_candidate(learner)?;
    let spread = learner.posterior().spread();
    let (n_judgments, n_cant_tell) = s.n_judgments();
    let competence = learner
        .posterior()
        .learns_competence()
        .then(|| learner.posterior().competence())
        .flatten();
    let feature_names = pool.feature_names().map(<[String]>::to_vec);
    let belief = PoolBelief {
        n_judgments,
        n_cant_tell,
        particles: learner.posterior().n_particles(),
        ess: learner.posterior().ess(),
        certainty: mean.iter().map(|x| x * x).sum::<f64>().sqrt(),
        spread: spread.iter().sum::<f64>() / spread.len().max(1) as f64,
        posterior_mean: mean,
        feature_names: feature_names.clone(),
        best,
        expected_utility,
        last_update: s.last_update(),
        update_ms: s.update_ms(),
        competence,
        competence_words: competence.map(|c| competence_in_words(&c)),
    };
    let best_so_far = s.best().map(|d| PoolBestSoFar {
        step: d.step,
        candidate: d.candidate.and_then(|c| Candidate::of(pool, c).ok()),
        features: d.features.clone(),
    });
    finite(PoolView {
        id: s.row().id.clone(),
        name: s.row().name.clone(),
        environment: s.spec().kind(),
        warning: ibps::dimension_warning(pool.dim(), learner.settings().posterior.particles),
        seed: s.row().seed.to_string(),
        settings: learner.settings().into_inner(),
        n_candidates: pool.len(),
        dim: pool.dim(),
        feature_names,
        step: s.step(),
        last: s.demos().last().map(LastJudgment::of),
        best: best_so_far,
        next,
        belief,
    })
}

/// `POST /api/sessions/{id}/candidates`: appends candidates to a pool session. The batch is
/// checked (its rows against the pool's `D`, its ids and media against the pool's), the
/// session's new size against the limits and the memory budget, and durably stored before the
/// answer; the next question considers the new candidates.
pub async fn append(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
    headers: HeaderMap,
    ApiJson(batch): ApiJson<Candidates>,
) -> AppResult<Json<serde_json::Value>> {
    blocking(move || {
        let cell = authorised(&state, &id, &headers)?;
        let mut s = state.lock(&id, &cell)?;
        let learner = s.pool_learner()?;
        let pool = learner.pool();
        batch.check(pool.dim())?;
        let n = pool.len().saturating_add(batch.features.len());
        let settings = *learner.settings();
        state.limits().check_pool(&settings, n, pool.dim())?;
        if n.saturating_mul(pool.dim()) > ibps::pool::MAX_NUMBERS {
            return Err(AppError::Invalid(format!(
                "the pool would hold {n} candidates x D = {}, more than the {} numbers a pool may hold",
                pool.dim(),
                ibps::pool::MAX_NUMBERS
            )));
        }
        let text = crate::pool::text_bytes(pool.ids(), pool.media()) + batch.text_bytes();
        let bytes = crate::pool::pool_bytes(&settings, n, pool.dim(), text, s.demos().len());
        state.registry().reserve(&id, bytes)?;
        let body = serde_json::to_string(&batch).map_err(AppError::internal)?;
        let first = match s.append(batch) {
            Ok(first) => first,
            Err(e) => {
                // The budget counts the session as it is.
                let _ = state.registry().reserve(&id, s.bytes(false));
                return Err(e);
            }
        };
        let stored = state.store()?.insert_candidates(&id, &body);
        if let Err(e) = stored {
            s.drop_last_batch()?;
            return Err(e);
        }
        let n_candidates = s.pool_learner()?.pool().len();
        let session: AnyView = view(&mut s, None)?;
        Ok(Json(
            json!({ "first": first, "n_candidates": n_candidates, "session": session }),
        ))
    })
    .await
}

/// `GET /api/sessions/{id}/best`: a pool session's answer, the candidate of highest posterior
/// expected utility, with the posterior mean's weight of each feature.
pub async fn best(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
    headers: HeaderMap,
) -> AppResult<Json<BestCandidate>> {
    blocking(move || {
        let cell = authorised(&state, &id, &headers)?;
        let s = state.lock(&id, &cell)?;
        let learner = s.pool_learner()?;
        let (candidate, expected_utility, posterior_mean) = best_candidate(learner)?;
        Ok(Json(finite(BestCandidate {
            step: s.step(),
            candidate,
            expected_utility,
            posterior_mean,
            feature_names: learner.pool().feature_names().map(<[String]>::to_vec),
        })?))
    })
    .await
}
