//! The HTTP handlers of the robot API (also used by the page), and the JSON they return.
//!
//! Every handler that touches a learner runs on tokio's blocking pool
//! ([`tokio::task::spawn_blocking`]): choosing a policy at paper scale takes tens of milliseconds,
//! a rejuvenation longer, and neither may stall the async runtime. A session is guarded by its own
//! mutex, so sessions progress in parallel while one session's requests are serialised.

use std::collections::HashMap;

use axum::Json;
use axum::body::Body;
use axum::extract::{FromRequest, FromRequestParts, Path, Query, Request, State};
use axum::http::request::Parts;
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use ibps::posterior::UpdateReport;
use ibps::{PartialSettings, Settings, Verdict};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::auth::{SESSION_SECRET_HEADER, random_hex};
use crate::error::{AppError, AppResult};
use crate::registry::Cell;
use crate::session::{EnvironmentSpec, Next, Posted, PostedChoice, Recorded, Session, now_ms};
use crate::speculate::Speculator;
use crate::state::AppState;
use crate::store::{DemoRow, SessionRow};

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

/// Runs `f` on the blocking pool. A panic inside it (a bug in the engine) ends only this
/// request, as a [`AppError::SessionFailed`]; the session it held is dropped and rebuilt from
/// the store by the next request on it ([`AppState::lock`]).
pub(crate) async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> AppResult<T> + Send + 'static,
) -> AppResult<T> {
    match tokio::task::spawn_blocking(f).await {
        Ok(result) => result,
        Err(e) if e.is_panic() => {
            let payload = e.into_panic();
            let message = payload
                .downcast_ref::<&str>()
                .map(|s| (*s).to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "a panic without a message".into());
            Err(AppError::SessionFailed(format!("panic: {message}")))
        }
        Err(e) => Err(AppError::Internal(format!("worker task failed: {e}"))),
    }
}

/// Checks that `value` holds no NaN or infinity before it goes into a response: JSON has no
/// such numbers (serde_json would write `null`, which a client takes for a missing value).
///
/// # Errors
/// [`AppError::SessionFailed`] naming the first non-finite number's place.
pub fn finite<T: Serialize>(value: T) -> AppResult<T> {
    fn walk(v: &serde_value::Value, path: &mut String) -> Result<(), String> {
        use serde_value::Value as V;
        let bad = |x: f64, path: &str| {
            Err(format!(
                "`{}` is {x}",
                if path.is_empty() { "." } else { path }
            ))
        };
        let child = |path: &mut String, key: String, v: &V| {
            let len = path.len();
            path.push_str(&key);
            walk(v, path)?;
            path.truncate(len);
            Ok(())
        };
        match v {
            V::F64(x) if !x.is_finite() => bad(*x, path),
            V::F32(x) if !x.is_finite() => bad(f64::from(*x), path),
            V::Option(Some(v)) | V::Newtype(v) => walk(v, path),
            V::Seq(items) => items
                .iter()
                .enumerate()
                .try_for_each(|(i, v)| child(path, format!("[{i}]"), v)),
            V::Map(entries) => entries.iter().try_for_each(|(k, v)| {
                let key = match k {
                    V::String(k) => format!(".{k}"),
                    other => format!(".{other:?}"),
                };
                child(path, key, v)
            }),
            _ => Ok(()),
        }
    }
    let tree = serde_value::to_value(&value).map_err(AppError::internal)?;
    walk(&tree, &mut String::new()).map_err(|place| {
        AppError::SessionFailed(format!("a non-finite number in a response: {place}"))
    })?;
    Ok(value)
}

/// The longest session name, in characters (Unicode scalar values, as JSON Schema counts).
pub const MAX_NAME_CHARS: usize = 200;

/// `GET /api/sessions/{id}/policy`: the learner's current answer.
#[derive(Debug, Clone, Serialize)]
pub struct PolicyView {
    /// The step the session waits for.
    pub step: usize,
    /// The EU-optimal policy: an action per state.
    pub best_policy: Vec<usize>,
    /// The posterior mean utility `w_bar`.
    pub posterior_mean: Vec<f64>,
    /// `<w_bar, phi(s)>` for each state.
    pub state_utility: Vec<f64>,
}

/// `Path` whose rejections (a path that is not UTF-8, for example) are [`AppError`]s, as JSON.
#[derive(Debug, Clone)]
pub struct ApiPath<T>(pub T);

impl<S: Send + Sync, T: DeserializeOwned + Send> FromRequestParts<S> for ApiPath<T> {
    type Rejection = AppError;
    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, AppError> {
        let Path(v) = Path::<T>::from_request_parts(parts, state).await?;
        Ok(ApiPath(v))
    }
}

/// `Query` whose rejections are [`AppError`]s, as JSON.
#[derive(Debug, Clone)]
pub struct ApiQuery<T>(pub T);

impl<S: Send + Sync, T: DeserializeOwned> FromRequestParts<S> for ApiQuery<T> {
    type Rejection = AppError;
    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, AppError> {
        let Query(v) = Query::<T>::from_request_parts(parts, state).await?;
        Ok(ApiQuery(v))
    }
}

/// A request to create a session.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CreateSession {
    /// A label.
    #[serde(default)]
    pub name: Option<String>,
    /// The world (default: the grid world).
    #[serde(
        default = "default_env",
        deserialize_with = "crate::world::deserialize_streamed"
    )]
    pub environment: EnvironmentSpec,
    /// The learner's settings; omitted fields take the learner's defaults ([`Settings::DEFAULT`],
    /// made for people), or those of the preset named by `"preset"` (`"paper"`: the paper's
    /// settings exactly, or `"default"`). `agent_noise` may also be written as on the command line, `"MODEL:PARAM"` or `"MODEL:learn"` (learn the teacher's
    /// competence).
    /// They are completed when the session is created ([`PartialSettings::complete`]).
    #[serde(default)]
    pub settings: PartialSettings,
    /// The learner's seed, a number or a decimal string from 0 to 2^64 - 1 (default: drawn from
    /// the operating system, and returned, as a string: JavaScript's numbers are exact only below
    /// 2^53).
    #[serde(default)]
    pub seed: Option<serde_json::Value>,
}

/// A seed given as a JSON number or a decimal string.
fn parse_seed(v: &serde_json::Value) -> AppResult<u64> {
    let bad = || {
        AppError::Invalid(format!(
            "`seed` must be an integer from 0 to 18446744073709551615, as a number or a string (got {v})"
        ))
    };
    match v {
        serde_json::Value::Number(n) => n.as_u64().ok_or_else(bad),
        serde_json::Value::String(s) => s.trim().parse().map_err(|_| bad()),
        _ => Err(bad()),
    }
}

fn default_env() -> EnvironmentSpec {
    EnvironmentSpec::Gridworld {
        size: None,
        tiles: None,
        nearness: None,
    }
}

/// A session's public summary, as listed.
#[derive(Debug, Clone, Serialize)]
pub struct SessionSummary {
    /// Identifier.
    pub id: String,
    /// Label.
    pub name: String,
    /// Environment kind (empty when its stored row is damaged).
    pub environment: String,
    /// Creation time, ms since the Unix epoch.
    pub created_ms: i64,
    /// Demonstrations told.
    pub n_demonstrations: usize,
    /// Better/worse judgments.
    pub n_judgments: usize,
    /// Whether its stored rows cannot be restored (it answers with an error).
    pub damaged: bool,
}

/// The demonstration last judged.
#[derive(Debug, Clone, Serialize)]
pub struct LastJudgment {
    /// Its step.
    pub step: usize,
    /// The verdict.
    pub verdict: Option<Verdict>,
    /// The choice of the best it was shown for, when it was shown with others (undo removes the
    /// whole choice).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub choice: Option<LastChoice>,
}

/// The choice of the best the last judged demonstration was shown for.
#[derive(Debug, Clone, Serialize)]
pub struct LastChoice {
    /// The step of its first demonstration.
    pub step: usize,
    /// How many new demonstrations were shown together.
    pub k: usize,
    /// The choice.
    #[serde(with = "crate::choice_json")]
    pub choice: ibps::Choice,
}

impl LastJudgment {
    /// The last judgment of a session whose last row is `d`.
    pub fn of(d: &DemoRow) -> LastJudgment {
        LastJudgment {
            step: d.step,
            verdict: d.verdict,
            choice: d.choice.map(|m| LastChoice {
                step: m.first,
                k: m.k,
                choice: m.choice,
            }),
        }
    }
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
    pub frames: Option<Vec<crate::world::Frame>>,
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
    /// Why this session may learn little (the utility's dimension `D` is large for the number
    /// of particles; [`ibps::dimension_warning`]), when it may.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub warning: Option<String>,
    /// The learner's seed, as a decimal string (exact in JavaScript).
    pub seed: String,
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

/// A session's view: of a tabular world, or of a pool.
#[derive(Debug, Clone, Serialize)]
#[serde(untagged)]
pub enum AnyView {
    /// A grid world, an uploaded MDP, the reaching robot.
    Tabular(Box<SessionView>),
    /// A pool of candidates.
    Pool(Box<crate::pool_api::PoolView>),
}

/// What a session waits for: a demonstration, or a pool's candidate.
#[derive(Debug, Clone, Serialize)]
#[serde(untagged)]
pub enum AnyNext {
    /// The demonstration of a tabular world.
    Tabular(Box<Next>),
    /// The candidate of a pool.
    Pool(Box<crate::pool::PoolNext>),
}

/// What a session shows together for a choice of the best: demonstrations, or a pool's
/// candidates.
#[derive(Debug, Clone, Serialize)]
#[serde(untagged)]
pub enum AnyNextSet {
    /// The demonstrations of a tabular world.
    Tabular(Box<crate::render::NextSet>),
    /// The candidates of a pool.
    Pool(Box<crate::pool::PoolNextSet>),
}

/// Builds the session's view, of a tabular world or of a pool ([`tabular_view`],
/// [`crate::pool_api::pool_view`]).
pub fn view(s: &mut Session, speculate: Option<&Speculator>) -> AppResult<AnyView> {
    if s.is_pool() {
        return Ok(AnyView::Pool(Box::new(crate::pool_api::pool_view(s)?)));
    }
    Ok(AnyView::Tabular(Box::new(tabular_view(s, speculate)?)))
}

/// Builds the view of a tabular session (computes the next demonstration if needed). With
/// `speculate`, starts precomputing the learner after each possible verdict
/// ([`Session::speculate`]).
pub fn tabular_view(s: &mut Session, speculate: Option<&Speculator>) -> AppResult<SessionView> {
    let next = s.pending()?.clone();
    if let Some(pool) = speculate {
        s.speculate(pool)?;
    }
    let learner = s.learner()?;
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
        particles: learner.posterior().n_particles(),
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
    finite(SessionView {
        id: s.row().id.clone(),
        name: s.row().name.clone(),
        environment: s.spec().kind(),
        mdp_name: mdp.name().to_string(),
        warning: ibps::dimension_warning(mdp.dim(), learner.settings().posterior.particles),
        seed: s.row().seed.to_string(),
        settings: learner.settings().into_inner(),
        n_states: mdp.n_states(),
        n_actions: mdp.n_actions(),
        action_names,
        layout: s.layout(),
        step: s.step(),
        last: s.demos().last().map(LastJudgment::of),
        best: s.best().map(|d| BestView {
            step: d.step,
            states: d.states.clone(),
            frames: d.poses.as_deref().and_then(|p| {
                s.world()
                    .and_then(|w| w.robot())
                    .map(|r| crate::world::frames(r, p))
            }),
        }),
        next,
        belief,
    })
}

pub(crate) fn secret_of(headers: &HeaderMap) -> Option<&str> {
    headers
        .get(SESSION_SECRET_HEADER)
        .and_then(|v| v.to_str().ok())
}

/// Finds a session and checks the caller's secret (without waiting for the session's work).
pub(crate) fn authorised(state: &AppState, id: &str, headers: &HeaderMap) -> AppResult<Cell> {
    state.registry().authorise(id, secret_of(headers))
}

/// `POST /api/sessions`.
pub async fn create(
    State(state): State<AppState>,
    ApiJson(req): ApiJson<CreateSession>,
) -> AppResult<Response> {
    blocking(move || {
        // Refused before anything is built.
        state.check_room()?;
        let name = req.name.unwrap_or_default();
        if name.chars().count() > MAX_NAME_CHARS {
            return Err(AppError::BadRequest(format!(
                "`name` is longer than {MAX_NAME_CHARS} characters (Unicode scalar values)"
            )));
        }
        // A person never says "can't tell" only by choice: a missing `cant_tell` keeps the
        // preset's value (with a threshold model).
        let settings = req
            .settings
            .complete(true)
            .map_err(|e| AppError::Invalid(format!("settings: {e}")))?;
        // What the page shows beside the first demonstration (a session is created anyway).
        let warnings: Vec<String> = req
            .settings
            .discount_warning(&settings)
            .into_iter()
            .collect();
        let row = SessionRow {
            id: random_hex(8)?,
            secret: random_hex(16)?,
            name,
            created_ms: now_ms(),
            seed: match &req.seed {
                Some(s) if !s.is_null() => parse_seed(s)?,
                _ => u64::from_str_radix(&random_hex(8)?, 16).map_err(AppError::internal)?,
            },
            environment: serde_json::to_string(&req.environment).map_err(AppError::internal)?,
            settings: serde_json::to_string(&settings).map_err(AppError::internal)?,
        };
        let speculate = state.config().speculate;
        let registry = state.registry();
        let (id, secret) = (row.id.clone(), row.secret.clone());
        let mut session = if req.environment.is_pool() {
            Session::create_pool(row, req.environment, settings, &state.limits(), |bytes| {
                registry.check_size(bytes)
            })?
        } else {
            Session::create(
                row,
                req.environment,
                settings,
                &state.limits(),
                |settings, mdp| {
                    registry.check_size(crate::limits::estimate_bytes(settings, mdp, 0, speculate))
                },
            )?
        };
        let v = view(&mut session, None)?;
        state.insert(session)?;
        let body = json!({ "id": id, "secret": secret, "session": v, "warnings": warnings });
        Ok((StatusCode::CREATED, Json(body)).into_response())
    })
    .await
}

/// `GET /api/sessions`.
pub async fn list(State(state): State<AppState>) -> AppResult<Json<Vec<SessionSummary>>> {
    blocking(move || {
        // From the store alone: listing never waits for a session's computation.
        let damaged = state.registry().damaged_ids()?;
        let out = state
            .store()?
            .summaries()?
            .into_iter()
            .map(|s| SessionSummary {
                damaged: damaged.contains_key(&s.id),
                id: s.id,
                name: s.name,
                environment: s.environment,
                created_ms: s.created_ms,
                n_demonstrations: s.n_demonstrations,
                n_judgments: s.n_judgments,
            })
            .collect();
        Ok(Json(out))
    })
    .await
}

/// `GET /api/sessions/{id}`.
pub async fn get(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
    headers: HeaderMap,
) -> AppResult<Json<AnyView>> {
    blocking(move || {
        let cell = authorised(&state, &id, &headers)?;
        let mut s = state.lock(&id, &cell)?;
        Ok(Json(view(&mut s, state.speculator())?))
    })
    .await
}

/// `GET /api/sessions/{id}/next`.
pub async fn next(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
    headers: HeaderMap,
) -> AppResult<Json<AnyNext>> {
    blocking(move || {
        let cell = authorised(&state, &id, &headers)?;
        let mut s = state.lock(&id, &cell)?;
        let next = if s.is_pool() {
            AnyNext::Pool(Box::new(s.pool_pending()?.clone()))
        } else {
            AnyNext::Tabular(Box::new(s.pending()?.clone()))
        };
        Ok(Json(finite(next)?))
    })
    .await
}

/// `GET /api/sessions/{id}/policy`.
pub async fn policy(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
    headers: HeaderMap,
) -> AppResult<Json<PolicyView>> {
    blocking(move || {
        let cell = authorised(&state, &id, &headers)?;
        let s = state.lock(&id, &cell)?;
        let l = s.learner()?;
        let mean = l.posterior_mean();
        Ok(Json(finite(PolicyView {
            step: s.step(),
            best_policy: l.best_policy().0,
            state_utility: l.mdp().reward(&mean).map_err(AppError::internal)?,
            posterior_mean: mean,
        })?))
    })
    .await
}

/// `POST /api/sessions/{id}/demonstrations`: a demonstration and its verdict.
pub async fn post_demo(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
    headers: HeaderMap,
    ApiJson(posted): ApiJson<Posted>,
) -> AppResult<Json<serde_json::Value>> {
    let clock = std::time::Instant::now();
    blocking(move || {
        let cell = authorised(&state, &id, &headers)?;
        let mut s = state.lock(&id, &cell)?;
        if let Some(mut recorded) = s.repeated(&posted)? {
            recorded.server_ms = clock.elapsed().as_secs_f64() * 1e3;
            return Ok(Json(
                json!({ "recorded": recorded, "session": view(&mut s, state.speculator())? }),
            ));
        }
        let row = s.tell(posted)?;
        // The learner goes on from the judgment (its next demonstration and the view are
        // computed) before anything is stored: a judgment it cannot go on from is refused and
        // leaves the session as it was. A panic here drops the session, which is then rebuilt
        // from the store, without the row.
        let session = match view(&mut s, None) {
            Ok(v) => v,
            Err(e) => {
                s.rollback()?;
                return Err(e);
            }
        };
        // Durably commit before the response carries the next demonstration.
        let stored = {
            let store = state.store()?;
            store.insert_demo(&id, &row).map_err(|e| {
                // A session deleted while this judgment was computed is gone, not broken.
                match store.exists(&id) {
                    Ok(false) => AppError::NotFound(format!(
                        "no session `{id}` on this server (it was deleted while this judgment was computed)"
                    )),
                    _ => e,
                }
            })
        };
        if let Err(e) = stored {
            s.rollback()?;
            return Err(e);
        }
        if let Some(pool) = state.speculator() {
            s.speculate(pool)?;
        }
        let recorded = Recorded {
            step: row.step,
            verdict: row.verdict,
            duplicate: false,
            speculated: s.used_speculation(),
            server_ms: clock.elapsed().as_secs_f64() * 1e3,
        };
        Ok(Json(json!({ "recorded": recorded, "session": session })))
    })
    .await
}

/// `GET /api/sessions/{id}/choice?k=K`: the `K` new demonstrations (or a pool's candidates) to
/// show together with the best so far for a choice of the best.
pub async fn next_set(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
    ApiQuery(q): ApiQuery<HashMap<String, String>>,
    headers: HeaderMap,
) -> AppResult<Json<AnyNextSet>> {
    let k = query_k(&q)?;
    blocking(move || {
        let cell = authorised(&state, &id, &headers)?;
        let mut s = state.lock(&id, &cell)?;
        let set = if s.is_pool() {
            AnyNextSet::Pool(Box::new(s.pool_pending_set(k)?.clone()))
        } else {
            AnyNextSet::Tabular(Box::new(s.pending_set(k)?.clone()))
        };
        Ok(Json(finite(set)?))
    })
    .await
}

/// The `k` of `?k=K`.
fn query_k(q: &HashMap<String, String>) -> AppResult<usize> {
    if let Some(other) = q.keys().find(|name| *name != "k") {
        return Err(AppError::BadRequest(format!(
            "unknown query parameter `{}`; this route takes `k`",
            other.chars().take(40).collect::<String>()
        )));
    }
    let text = q.get("k").ok_or_else(|| {
        AppError::BadRequest(
            "give `k`, the number of new demonstrations to show at once: `?k=3`".into(),
        )
    })?;
    let k: usize = text.trim().parse().map_err(|_| {
        AppError::BadRequest(format!(
            "`k` = `{}` is not a whole number: give the number of new demonstrations to show at once",
            text.chars().take(40).collect::<String>()
        ))
    })?;
    crate::session::check_k(k)?;
    Ok(k)
}

/// `POST /api/sessions/{id}/choice`: the choice of the best among the new demonstrations shown
/// together and the best so far.
pub async fn post_choice(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
    headers: HeaderMap,
    ApiJson(posted): ApiJson<PostedChoice>,
) -> AppResult<Json<serde_json::Value>> {
    let clock = std::time::Instant::now();
    blocking(move || {
        let cell = authorised(&state, &id, &headers)?;
        let mut s = state.lock(&id, &cell)?;
        if let Some(mut recorded) = s.repeated_choice(&posted)? {
            recorded.server_ms = clock.elapsed().as_secs_f64() * 1e3;
            return Ok(Json(
                json!({ "recorded": recorded, "session": view(&mut s, state.speculator())? }),
            ));
        }
        let (mut recorded, rows) = s.tell_choice(posted)?;
        // As for a verdict: the learner goes on from the choice before anything is stored.
        let session = match view(&mut s, None) {
            Ok(v) => v,
            Err(e) => {
                s.rollback_to(recorded.step)?;
                return Err(e);
            }
        };
        let stored = {
            let store = state.store()?;
            store.insert_demos(&id, &rows).map_err(|e| match store.exists(&id) {
                Ok(false) => AppError::NotFound(format!(
                    "no session `{id}` on this server (it was deleted while this choice was computed)"
                )),
                _ => e,
            })
        };
        if let Err(e) = stored {
            s.rollback_to(recorded.step)?;
            return Err(e);
        }
        recorded.server_ms = clock.elapsed().as_secs_f64() * 1e3;
        Ok(Json(json!({ "recorded": recorded, "session": session })))
    })
    .await
}

/// The body of an undo: the judgment the client means to remove.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UndoRequest {
    /// The step of the last judgment; anything else is refused (409), so that two clicks on undo
    /// remove one judgment.
    pub step: usize,
}

/// `POST /api/sessions/{id}/undo`: removes the last judgment.
pub async fn undo(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
    headers: HeaderMap,
    ApiJson(req): ApiJson<UndoRequest>,
) -> AppResult<Json<serde_json::Value>> {
    blocking(move || {
        state.registry().check_secret(&id, secret_of(&headers))?;
        if state.registry().damaged(&id)?.is_some() {
            // A stored session that cannot be rebuilt: undo removes its last stored row (the
            // one that broke it, when a row did) and tries again.
            let removed = state.repair_by_undo(&id, req.step)?;
            let cell = authorised(&state, &id, &headers)?;
            let mut s = state.lock(&id, &cell)?;
            return Ok(Json(
                json!({ "undone": removed, "session": view(&mut s, state.speculator())? }),
            ));
        }
        let cell = authorised(&state, &id, &headers)?;
        let mut s = state.lock(&id, &cell)?;
        s.check_undo(req.step)?;
        // A choice is undone whole: its demonstrations from its first on.
        state.store()?.delete_demos_from(&id, s.undo_from())?;
        let removed = s.undo(req.step)?;
        Ok(Json(
            json!({ "undone": removed, "session": view(&mut s, state.speculator())? }),
        ))
    })
    .await
}

/// `DELETE /api/sessions/{id}`.
pub async fn delete(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
    headers: HeaderMap,
) -> AppResult<StatusCode> {
    blocking(move || {
        state.registry().check_secret(&id, secret_of(&headers))?;
        state.remove(&id)?;
        Ok(StatusCode::NO_CONTENT)
    })
    .await
}

fn demo_json(d: &DemoRow, pool: bool) -> serde_json::Value {
    let mut v = demo_json_alone(d, pool);
    if let Some(mark) = d.choice {
        v["choice"] = json!(mark);
    }
    v
}

fn demo_json_alone(d: &DemoRow, pool: bool) -> serde_json::Value {
    if pool {
        return json!({
            "step": d.step,
            "verdict": d.verdict,
            "candidate": d.candidate,
            "features": d.features,
            "idempotency_key": d.idempotency_key,
            "shown_ms": d.shown_ms,
            "recorded_ms": d.recorded_ms,
        });
    }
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

/// One CSV cell, quoted. A cell a spreadsheet would read as a formula (starting with `=`, `+`,
/// `-`, `@`, a tab or a carriage return) and that is not a plain number gets a leading `'`, so
/// opening the export never runs what a client put in it.
fn cell(s: &str) -> String {
    let formula = s.starts_with(['=', '+', '-', '@', '\t', '\r']) && s.parse::<f64>().is_err();
    let s = s.replace('"', "\"\"");
    if formula {
        format!("\"'{s}\"")
    } else {
        format!("\"{s}\"")
    }
}

/// The CSV export: one row per demonstration (a pool session's name their candidates where a
/// tabular session's list their states); the last column, for a demonstration shown with others
/// for a choice of the best, says which choice (`first=1 k=3 shown=0 choice=kept`).
fn csv(demos: &[DemoRow], pool: bool) -> String {
    let mut out = String::from(if pool {
        "step,verdict,shown_ms,recorded_ms,idempotency_key,candidate,features,choice\n"
    } else {
        "step,verdict,shown_ms,recorded_ms,idempotency_key,states,features,choice\n"
    });
    for d in demos {
        let verdict = d.verdict.map_or(String::new(), |v| {
            serde_json::to_value(v)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_default()
        });
        let choice = d.choice.map_or(String::new(), |m| {
            let c = match m.choice {
                ibps::Choice::New(c) => c.to_string(),
                ibps::Choice::Kept => "kept".into(),
                ibps::Choice::CantTell => "cant_tell".into(),
            };
            format!("first={} k={} shown={} choice={c}", m.first, m.k, m.shown)
        });
        out.push_str(&format!(
            "{},{},{},{},{},{},{},{}\n",
            d.step,
            verdict,
            d.shown_ms.map_or(String::new(), |t| t.to_string()),
            d.recorded_ms,
            cell(d.idempotency_key.as_deref().unwrap_or("")),
            if pool {
                d.candidate.map_or(String::new(), |c| c.to_string())
            } else {
                d.states.as_deref().map_or(String::new(), join)
            },
            cell(&join(&d.features)),
            choice,
        ));
    }
    out
}

/// `GET /api/sessions/{id}/export?format=json|csv`.
pub async fn export(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
    ApiQuery(q): ApiQuery<HashMap<String, String>>,
    headers: HeaderMap,
) -> AppResult<Response> {
    let format = q.get("format").map_or("json", String::as_str).to_string();
    if format != "json" && format != "csv" {
        return Err(AppError::BadRequest(format!(
            "unknown export format `{format}`; expected json or csv"
        )));
    }
    blocking(move || {
        let cell = authorised(&state, &id, &headers)?;
        let s = state.lock(&id, &cell)?;
        let demos = s.demos();
        for d in demos {
            finite(&d.features)?;
        }
        let file = format!("ibps-session-{id}.{format}");
        let disposition = format!("attachment; filename=\"{file}\"");
        if format == "csv" {
            return Ok((
                [
                    (header::CONTENT_TYPE, "text/csv; charset=utf-8".to_string()),
                    (header::CONTENT_DISPOSITION, disposition),
                ],
                Body::from(csv(demos, s.is_pool())),
            )
                .into_response());
        }
        let row = s.row();
        let body = json!({
            "format": "ibps-session/1",
            "id": row.id,
            "name": row.name,
            "created_ms": row.created_ms,
            "seed": row.seed.to_string(),
            "environment": s.spec(),
            "settings": s.settings(),
            "demonstrations": demos.iter().map(|d| demo_json(d, s.is_pool())).collect::<Vec<_>>(),
        });
        let mut body = body;
        if s.is_pool() {
            body["appended_candidates"] = json!(s.appended());
        }
        Ok(([(header::CONTENT_DISPOSITION, disposition)], Json(body)).into_response())
    })
    .await
}
