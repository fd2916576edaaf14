//! The HTTP handlers of the robot API (also used by the page), and the JSON they return.
//!
//! Every handler that touches a learner runs on tokio's blocking pool
//! ([`tokio::task::spawn_blocking`]): choosing a policy at paper scale takes tens of milliseconds,
//! a rejuvenation longer, and neither may stall the async runtime. A session is guarded by its own
//! mutex, so sessions progress in parallel while one session's requests are serialised.

use std::collections::HashMap;

use axum::Json;
use axum::body::Body;
use axum::extract::{FromRequest, Path, Query, Request, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use ibps::posterior::UpdateReport;
use ibps::{Settings, Verdict};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::error::{AppError, AppResult};
use crate::session::{EnvironmentSpec, Next, Posted, Recorded, Session, now_ms};
use crate::store::{DemoRow, SessionRow};
use crate::{AppState, SESSION_SECRET_HEADER, SharedSession};

/// `Json` whose rejections are [`AppError`]s with clear messages.
#[derive(Debug, Clone, Copy, Default)]
pub struct ApiJson<T>(pub T);

impl<S: Send + Sync, T: DeserializeOwned> FromRequest<S> for ApiJson<T> {
    type Rejection = AppError;
    async fn from_request(req: Request, state: &S) -> Result<Self, AppError> {
        let Json(v) = Json::<T>::from_request(req, state).await?;
        Ok(ApiJson(v))
    }
}

/// Runs `f` on the blocking pool.
async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> AppResult<T> + Send + 'static,
) -> AppResult<T> {
    tokio::task::spawn_blocking(f)
        .await
        .map_err(|e| AppError::Internal(format!("worker task failed: {e}")))?
}

/// Locks a session's mutex (a poisoned lock means a bug: report it, keep serving).
fn lock(s: &SharedSession) -> AppResult<std::sync::MutexGuard<'_, Session>> {
    s.lock().map_err(|_| {
        AppError::Internal("a session's lock was poisoned by an earlier failure".into())
    })
}

/// A request to create a session.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CreateSession {
    /// A label.
    #[serde(default)]
    pub name: Option<String>,
    /// The world (default: the grid world).
    #[serde(default = "default_env")]
    pub environment: EnvironmentSpec,
    /// The learner's settings; omitted fields take the paper's values. `agent_noise` may also be
    /// written as on the command line, `"MODEL:PARAM"` or `"MODEL:learn"` (learn the teacher's
    /// competence).
    #[serde(default, deserialize_with = "settings_with_noise_string")]
    pub settings: Settings,
    /// The learner's seed (default: drawn from the operating system, and returned).
    #[serde(default)]
    pub seed: Option<u64>,
}

fn default_env() -> EnvironmentSpec {
    EnvironmentSpec::Gridworld
}

/// A session's public summary, as listed.
#[derive(Debug, Clone, Serialize)]
pub struct SessionSummary {
    /// Identifier.
    pub id: String,
    /// Label.
    pub name: String,
    /// Environment kind.
    pub environment: &'static str,
    /// Creation time, ms since the Unix epoch.
    pub created_ms: i64,
    /// Demonstrations told.
    pub n_demonstrations: usize,
    /// Better/worse judgments.
    pub n_judgments: usize,
}

/// The demonstration last judged.
#[derive(Debug, Clone, Serialize)]
pub struct LastJudgment {
    /// Its step.
    pub step: usize,
    /// The verdict.
    pub verdict: Option<Verdict>,
}

/// The best-so-far demonstration.
#[derive(Debug, Clone, Serialize)]
pub struct BestView {
    /// Its step.
    pub step: usize,
    /// Its visited states, when known.
    pub states: Option<Vec<usize>>,
    /// The reaching robot's poses and camera images, when the server rendered it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frames: Option<Vec<crate::session::Frame>>,
}

/// [`Settings`] whose `agent_noise` may be a command-line string (`"ridge-integrated:learn"`).
fn settings_with_noise_string<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<Settings, D::Error> {
    use serde::de::Error as _;
    let mut v = serde_json::Value::deserialize(d)?;
    let spec = match v.get("agent_noise") {
        Some(serde_json::Value::String(s)) => Some(
            s.parse::<ibps::AgentNoise>()
                .map_err(|e| D::Error::custom(format!("agent_noise = \"{s}\": {e}")))?,
        ),
        _ => None,
    };
    if let (Some(spec), Some(obj)) = (spec, v.as_object_mut()) {
        obj.remove("agent_noise");
        let learn_range = obj.contains_key("competence_prior");
        let mut settings: Settings = serde_json::from_value(v).map_err(D::Error::custom)?;
        settings.set_agent_noise(spec);
        if learn_range && !spec.learn {
            return Err(D::Error::custom(
                "competence_prior is given but agent_noise does not learn (write MODEL:learn)",
            ));
        }
        return Ok(settings);
    }
    serde_json::from_value(v).map_err(D::Error::custom)
}

/// How reliable the robot believes the teacher is, in words, from the posterior of the
/// `ridge-integrated` parameter `M`: the teacher's answers can be wrong when two demonstrations'
/// utilities differ by less than `M` (utilities of the L1-normalised features lie in `[-1, 1]`).
pub fn competence_in_words(c: &ibps::posterior::Competence) -> String {
    let m = c.mean;
    let verdict = if m < 0.1 {
        "very reliable: mistaken only between nearly equal demonstrations"
    } else if m < 0.3 {
        "reliable: may be mistaken on close calls"
    } else if m < 0.7 {
        "fairly unreliable: often mistaken unless the difference is clear"
    } else {
        "unreliable: may be mistaken even on clear differences"
    };
    let sure = if c.hi > 3.0 * c.lo {
        ", still uncertain"
    } else {
        ""
    };
    format!(
        "The robot believes the teacher is {verdict}{sure} (M about {m:.2}, 90% between {:.2} and {:.2}).",
        c.lo, c.hi
    )
}

/// What the learner believes now.
#[derive(Debug, Clone, Serialize)]
pub struct Belief {
    /// Better/worse judgments.
    pub n_judgments: usize,
    /// "Can't tell" answers (recorded, no preference).
    pub n_cant_tell: usize,
    /// Particles.
    pub particles: usize,
    /// Effective sample size.
    pub ess: f64,
    /// `|w_bar|`, the posterior mean's length: 0 for a uniform belief, 1 when every particle agrees.
    pub certainty: f64,
    /// Mean per-coordinate posterior standard deviation.
    pub spread: f64,
    /// The posterior mean utility `w_bar` (D numbers).
    pub posterior_mean: Vec<f64>,
    /// `<w_bar, phi(s)>` for each state: the heat map.
    pub state_utility: Vec<f64>,
    /// The EU-optimal policy: an action per state.
    pub best_policy: Vec<usize>,
    /// What the last posterior update did.
    pub last_update: Option<UpdateReport>,
    /// Time of the last posterior update, ms.
    pub update_ms: Option<f64>,
    /// The learnt competence (the noise parameter's posterior mean and 90% interval), when it is
    /// learnt.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub competence: Option<ibps::posterior::Competence>,
    /// [`Belief::competence`] in words.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub competence_words: Option<String>,
}

/// A session's full view: what the page draws and what a robot needs.
#[derive(Debug, Clone, Serialize)]
pub struct SessionView {
    /// Identifier.
    pub id: String,
    /// Label.
    pub name: String,
    /// Environment kind.
    pub environment: &'static str,
    /// The MDP's name.
    pub mdp_name: String,
    /// The learner's seed.
    pub seed: u64,
    /// The settings.
    pub settings: Settings,
    /// States.
    pub n_states: usize,
    /// Actions.
    pub n_actions: usize,
    /// Action names (defaults `a0`, `a1`, ...).
    pub action_names: Vec<String>,
    /// How to draw the states.
    pub layout: ibps::mdp::Layout,
    /// The step the session waits for.
    pub step: usize,
    /// The last judged demonstration.
    pub last: Option<LastJudgment>,
    /// The best so far.
    pub best: Option<BestView>,
    /// The demonstration waiting for a verdict.
    pub next: Next,
    /// The belief.
    pub belief: Belief,
}

/// Builds the view (computes the next demonstration if needed). With `speculate`, starts
/// precomputing the learner after each possible verdict ([`Session::speculate`]).
pub fn view(s: &mut Session, speculate: bool) -> AppResult<SessionView> {
    let next = s.pending()?.clone();
    if speculate {
        s.speculate()?;
    }
    let learner = s.learner();
    let mdp = learner.mdp();
    let mean = learner.posterior_mean();
    let spread = learner.posterior().spread();
    let (n_judgments, n_cant_tell) = s.n_judgments();
    let competence = learner
        .posterior()
        .learns_competence()
        .then(|| learner.posterior().competence())
        .flatten();
    let belief = Belief {
        n_judgments,
        n_cant_tell,
        particles: learner.posterior().n(),
        ess: learner.posterior().ess(),
        certainty: mean.iter().map(|x| x * x).sum::<f64>().sqrt(),
        spread: spread.iter().sum::<f64>() / spread.len().max(1) as f64,
        state_utility: mdp.reward(&mean).map_err(AppError::internal)?,
        posterior_mean: mean,
        best_policy: learner.best_policy().0,
        last_update: s.last_update(),
        update_ms: s.update_ms(),
        competence,
        competence_words: competence.map(|c| competence_in_words(&c)),
    };
    let action_names = mdp.action_names().map_or_else(
        || (0..mdp.n_actions()).map(|a| format!("a{a}")).collect(),
        <[String]>::to_vec,
    );
    Ok(SessionView {
        id: s.row().id.clone(),
        name: s.row().name.clone(),
        environment: s.spec().kind(),
        mdp_name: mdp.name().to_string(),
        seed: s.row().seed,
        settings: *learner.settings(),
        n_states: mdp.n_states(),
        n_actions: mdp.n_actions(),
        action_names,
        layout: s.layout(),
        step: s.step(),
        last: s.demos().last().map(|d| LastJudgment {
            step: d.step,
            verdict: d.verdict,
        }),
        best: s.best().map(|d| BestView {
            step: d.step,
            states: d.states.clone(),
            frames: d.poses.as_deref().and_then(|p| s.world().frames(p)),
        }),
        next,
        belief,
    })
}

fn secret_of(headers: &HeaderMap) -> Option<&str> {
    headers
        .get(SESSION_SECRET_HEADER)
        .and_then(|v| v.to_str().ok())
}

/// Finds a session and checks the caller's secret.
fn authorised(state: &AppState, id: &str, headers: &HeaderMap) -> AppResult<SharedSession> {
    let session = state.session(id)?;
    let given = secret_of(headers).ok_or_else(|| {
        AppError::Forbidden(format!(
            "this session's secret is required in the `{SESSION_SECRET_HEADER}` header"
        ))
    })?;
    let ok = crate::constant_time_eq(lock(&session)?.row().secret.as_bytes(), given.as_bytes());
    if ok {
        Ok(session)
    } else {
        Err(AppError::Forbidden("wrong session secret".into()))
    }
}

/// `POST /api/sessions`.
pub async fn create(
    State(state): State<AppState>,
    ApiJson(req): ApiJson<CreateSession>,
) -> AppResult<Response> {
    blocking(move || {
        let name = req.name.unwrap_or_default();
        if name.len() > 200 {
            return Err(AppError::BadRequest(
                "`name` is longer than 200 characters".into(),
            ));
        }
        let row = SessionRow {
            id: crate::random_hex(8)?,
            secret: crate::random_hex(16)?,
            name,
            created_ms: now_ms(),
            seed: match req.seed {
                Some(s) => s,
                None => {
                    u64::from_str_radix(&crate::random_hex(8)?, 16).map_err(AppError::internal)?
                }
            },
            environment: serde_json::to_string(&req.environment).map_err(AppError::internal)?,
            settings: serde_json::to_string(&req.settings).map_err(AppError::internal)?,
        };
        let mut session =
            Session::create(row.clone(), req.environment, req.settings, &state.limits())?;
        let v = view(&mut session, false)?;
        state.insert(session)?;
        let body = json!({ "id": row.id, "secret": row.secret, "session": v });
        Ok((StatusCode::CREATED, Json(body)).into_response())
    })
    .await
}

/// `GET /api/sessions`.
pub async fn list(State(state): State<AppState>) -> AppResult<Json<Vec<SessionSummary>>> {
    blocking(move || {
        let mut out = Vec::new();
        for s in state.sessions()? {
            let s = lock(&s)?;
            out.push(SessionSummary {
                id: s.row().id.clone(),
                name: s.row().name.clone(),
                environment: s.spec().kind(),
                created_ms: s.row().created_ms,
                n_demonstrations: s.step(),
                n_judgments: s.n_judgments().0,
            });
        }
        out.sort_by(|a, b| (a.created_ms, &a.id).cmp(&(b.created_ms, &b.id)));
        Ok(Json(out))
    })
    .await
}

/// `GET /api/sessions/{id}`.
pub async fn get(
    State(state): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> AppResult<Json<SessionView>> {
    blocking(move || {
        let s = authorised(&state, &id, &headers)?;
        let mut s = lock(&s)?;
        Ok(Json(view(&mut s, state.config().speculate)?))
    })
    .await
}

/// `GET /api/sessions/{id}/next`.
pub async fn next(
    State(state): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> AppResult<Json<Next>> {
    blocking(move || {
        let s = authorised(&state, &id, &headers)?;
        let mut s = lock(&s)?;
        Ok(Json(s.pending()?.clone()))
    })
    .await
}

/// `GET /api/sessions/{id}/policy`.
pub async fn policy(
    State(state): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> AppResult<Json<serde_json::Value>> {
    blocking(move || {
        let s = authorised(&state, &id, &headers)?;
        let s = lock(&s)?;
        let l = s.learner();
        let mean = l.posterior_mean();
        Ok(Json(json!({
            "step": s.step(),
            "best_policy": l.best_policy().0,
            "posterior_mean": mean,
            "state_utility": l.mdp().reward(&mean).map_err(AppError::internal)?,
        })))
    })
    .await
}

/// `POST /api/sessions/{id}/demonstrations`: a demonstration and its verdict.
pub async fn post_demo(
    State(state): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
    ApiJson(posted): ApiJson<Posted>,
) -> AppResult<Json<serde_json::Value>> {
    blocking(move || {
        let shared = authorised(&state, &id, &headers)?;
        let mut s = lock(&shared)?;
        if let Some(prev) = posted
            .idempotency_key
            .as_deref()
            .and_then(|k| s.step_of_key(k))
        {
            let recorded = Recorded {
                step: prev.step,
                verdict: prev.verdict,
                duplicate: true,
            };
            return Ok(Json(
                json!({ "recorded": recorded, "session": view(&mut s, state.config().speculate)? }),
            ));
        }
        let row = s.tell(posted)?;
        // Durably commit before the next demonstration is computed and shown.
        if let Err(e) = state.store()?.insert_demo(&id, &row) {
            s.rollback()?;
            return Err(e);
        }
        let recorded = Recorded {
            step: row.step,
            verdict: row.verdict,
            duplicate: false,
        };
        Ok(Json(
            json!({ "recorded": recorded, "session": view(&mut s, state.config().speculate)? }),
        ))
    })
    .await
}

/// `POST /api/sessions/{id}/undo`: removes the last judgment.
pub async fn undo(
    State(state): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> AppResult<Json<serde_json::Value>> {
    blocking(move || {
        let shared = authorised(&state, &id, &headers)?;
        let mut s = lock(&shared)?;
        if s.step() < 2 {
            return Err(AppError::Conflict(
                "nothing to undo: this session has no judgment yet".into(),
            ));
        }
        state.store()?.delete_demo(&id, s.step() - 1)?;
        let removed = s.undo()?;
        Ok(Json(
            json!({ "undone": removed, "session": view(&mut s, state.config().speculate)? }),
        ))
    })
    .await
}

/// `DELETE /api/sessions/{id}`.
pub async fn delete(
    State(state): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> AppResult<StatusCode> {
    blocking(move || {
        authorised(&state, &id, &headers)?;
        state.remove(&id)?;
        Ok(StatusCode::NO_CONTENT)
    })
    .await
}

fn demo_json(d: &DemoRow) -> serde_json::Value {
    json!({
        "step": d.step,
        "verdict": d.verdict,
        "states": d.states,
        "features": d.features,
        "poses": d.poses,
        "idempotency_key": d.idempotency_key,
        "shown_ms": d.shown_ms,
        "recorded_ms": d.recorded_ms,
    })
}

fn join<T: ToString>(xs: &[T]) -> String {
    xs.iter().map(T::to_string).collect::<Vec<_>>().join(" ")
}

/// The CSV export: one row per demonstration.
fn csv(demos: &[DemoRow]) -> String {
    let mut out =
        String::from("step,verdict,shown_ms,recorded_ms,idempotency_key,states,features\n");
    for d in demos {
        let verdict = d.verdict.map_or(String::new(), |v| {
            serde_json::to_value(v)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_default()
        });
        let key = d
            .idempotency_key
            .as_deref()
            .unwrap_or("")
            .replace('"', "\"\"");
        out.push_str(&format!(
            "{},{},{},{},\"{}\",{},{}\n",
            d.step,
            verdict,
            d.shown_ms.map_or(String::new(), |t| t.to_string()),
            d.recorded_ms,
            key,
            d.states.as_deref().map_or(String::new(), join),
            join(&d.features),
        ));
    }
    out
}

/// `GET /api/sessions/{id}/export?format=json|csv`.
pub async fn export(
    State(state): State<AppState>,
    Path(id): Path<String>,
    Query(q): Query<HashMap<String, String>>,
    headers: HeaderMap,
) -> AppResult<Response> {
    let format = q.get("format").map_or("json", String::as_str).to_string();
    if format != "json" && format != "csv" {
        return Err(AppError::BadRequest(format!(
            "unknown export format `{format}`; expected json or csv"
        )));
    }
    blocking(move || {
        let shared = authorised(&state, &id, &headers)?;
        let s = lock(&shared)?;
        let demos = s.demos();
        let file = format!("ibps-session-{id}.{format}");
        let disposition = format!("attachment; filename=\"{file}\"");
        if format == "csv" {
            return Ok((
                [
                    (header::CONTENT_TYPE, "text/csv; charset=utf-8".to_string()),
                    (header::CONTENT_DISPOSITION, disposition),
                ],
                Body::from(csv(demos)),
            )
                .into_response());
        }
        let row = s.row();
        let body = json!({
            "format": "ibps-session/1",
            "id": row.id,
            "name": row.name,
            "created_ms": row.created_ms,
            "seed": row.seed,
            "environment": s.spec(),
            "settings": s.learner().settings(),
            "demonstrations": demos.iter().map(demo_json).collect::<Vec<_>>(),
        });
        Ok(([(header::CONTENT_DISPOSITION, disposition)], Json(body)).into_response())
    })
    .await
}
