//! # ibps-web — teach a robot in the browser, or over HTTP
//!
//! A person (at the page served on `/`) or a robot's own software (through the JSON API under
//! `/api`, described by `/api/openapi.json`) runs the IBPS loop of the paper's section 2.5 with an
//! [`ibps::Learner`]: the server proposes a demonstration, the expert says whether it is better
//! or worse than the best so far (or can't tell), and the learner updates its posterior.
//!
//! - [`app`] builds the axum [`Router`] from an [`AppState`]; tests drive it with tower's
//!   `oneshot`, [`serve`] binds it to a socket.
//! - [`store::Store`] is the SQLite archive (WAL, `synchronous = FULL`): a verdict is durably
//!   committed before the next demonstration is computed. On start, every stored session is
//!   rebuilt by replaying its archive with its seed, so after a crash (even `kill -9`) each
//!   session has the identical posterior and shows the identical next demonstration.
//! - Security: each session has its own secret (header [`SESSION_SECRET_HEADER`]); an optional
//!   server token (`Authorization: Bearer ...`) guards every `/api` route but the OpenAPI file,
//!   and is required to bind a non-loopback address ([`Config::check`]); bodies are limited in size.
//!
//! ```
//! # tokio::runtime::Runtime::new().unwrap().block_on(async {
//! use ibps_web::{AppState, Config, app, store::Store};
//! let state = AppState::new(Store::open_in_memory()?, Config::default())?;
//! let router = app(state);
//! # let _ = router;
//! # Ok::<(), ibps_web::AppError>(())
//! # }).unwrap();
//! ```

pub mod api;
pub mod error;
pub mod session;
pub mod store;

use std::collections::HashMap;
use std::net::{IpAddr, SocketAddr};
use std::sync::{Arc, Mutex, MutexGuard};

use axum::extract::{DefaultBodyLimit, Request, State};
use axum::http::{HeaderValue, header};
use axum::middleware::{self, Next};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};

pub use error::{AppError, AppResult};
use session::{Limits, Session};
use store::Store;

/// The header that carries a session's secret.
pub const SESSION_SECRET_HEADER: &str = "x-session-secret";

/// The page: one self-contained HTML file (no external resources).
pub const PAGE: &str = include_str!("page.html");

/// The OpenAPI 3.1 description of the API.
pub const OPENAPI: &str = include_str!("openapi.json");

/// A live session behind its own lock.
pub type SharedSession = Arc<Mutex<Session>>;

/// How the server runs.
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// Address to bind.
    pub bind: IpAddr,
    /// Port (0 picks a free one).
    pub port: u16,
    /// Access token required on `/api` routes, if any.
    pub token: Option<String>,
    /// Largest request body, bytes.
    pub max_body: usize,
    /// Limits on what a session may ask.
    pub limits: Limits,
    /// Precompute, while the expert watches, the learner after each possible verdict on the
    /// server's own rendition of a demonstration, so the next one appears at once
    /// ([`session::Session::speculate`]). Costs CPU; off by default, on in `ibps teach`.
    pub speculate: bool,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            bind: IpAddr::from([127, 0, 0, 1]),
            port: 8080,
            token: None,
            max_body: 2 * 1024 * 1024,
            limits: Limits::default(),
            speculate: false,
        }
    }
}

impl Config {
    /// Checks the security rules: a non-loopback address needs a token; a token is not empty.
    ///
    /// # Errors
    /// [`AppError::BadRequest`] explaining the rule.
    pub fn check(&self) -> AppResult<()> {
        if let Some(t) = &self.token
            && t.len() < 8
        {
            return Err(AppError::BadRequest(
                "the access token must have at least 8 characters".into(),
            ));
        }
        if !self.bind.is_loopback() && self.token.is_none() {
            return Err(AppError::BadRequest(format!(
                "binding {} (not a loopback address) exposes the server to the network: give an access token (--token)",
                self.bind
            )));
        }
        Ok(())
    }
}

#[derive(Debug)]
struct Inner {
    store: Mutex<Store>,
    sessions: Mutex<HashMap<String, SharedSession>>,
    config: Config,
}

/// The server's state: the store and the live sessions. Cheap to clone.
#[derive(Debug, Clone)]
pub struct AppState {
    inner: Arc<Inner>,
}

impl AppState {
    /// Opens the state on a store, rebuilding every stored session by replaying its archive.
    ///
    /// # Errors
    /// [`AppError::Internal`] if the store cannot be read or a session does not replay.
    pub fn new(store: Store, config: Config) -> AppResult<Self> {
        let mut sessions = HashMap::new();
        for id in store.session_ids()? {
            let row = store
                .session(&id)?
                .ok_or_else(|| AppError::Internal(format!("session {id} vanished")))?;
            let demos = store.demos(&id)?;
            sessions.insert(id, Arc::new(Mutex::new(Session::restore(row, demos)?)));
        }
        Ok(AppState {
            inner: Arc::new(Inner {
                store: Mutex::new(store),
                sessions: Mutex::new(sessions),
                config,
            }),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.inner.config
    }

    /// The limits on sessions.
    pub fn limits(&self) -> Limits {
        self.inner.config.limits
    }

    /// The store, locked.
    ///
    /// # Errors
    /// [`AppError::Internal`] if the lock is poisoned.
    pub fn store(&self) -> AppResult<MutexGuard<'_, Store>> {
        self.inner
            .store
            .lock()
            .map_err(|_| AppError::Internal("the store's lock is poisoned".into()))
    }

    fn map(&self) -> AppResult<MutexGuard<'_, HashMap<String, SharedSession>>> {
        self.inner
            .sessions
            .lock()
            .map_err(|_| AppError::Internal("the sessions' lock is poisoned".into()))
    }

    /// A live session.
    ///
    /// # Errors
    /// [`AppError::NotFound`] for an unknown id.
    pub fn session(&self, id: &str) -> AppResult<SharedSession> {
        self.map()?
            .get(id)
            .cloned()
            .ok_or_else(|| AppError::NotFound(format!("no session `{id}` on this server")))
    }

    /// Every live session.
    ///
    /// # Errors
    /// [`AppError::Internal`] if a lock is poisoned.
    pub fn sessions(&self) -> AppResult<Vec<SharedSession>> {
        Ok(self.map()?.values().cloned().collect())
    }

    /// Stores a new session and makes it live.
    ///
    /// # Errors
    /// [`AppError::Internal`] if the store fails.
    pub fn insert(&self, session: Session) -> AppResult<()> {
        self.store()?.insert_session(session.row())?;
        let id = session.row().id.clone();
        self.map()?.insert(id, Arc::new(Mutex::new(session)));
        Ok(())
    }

    /// Deletes a session from the store and the live set.
    ///
    /// # Errors
    /// [`AppError::NotFound`] for an unknown id.
    pub fn remove(&self, id: &str) -> AppResult<()> {
        self.store()?.delete_session(id)?;
        self.map()?
            .remove(id)
            .map(|_| ())
            .ok_or_else(|| AppError::NotFound(format!("no session `{id}` on this server")))
    }
}

/// Compares two byte strings in time independent of where they differ.
pub fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// `n` random bytes from the operating system, as hex (for ids, secrets and default seeds).
///
/// # Errors
/// [`AppError::Internal`] if `/dev/urandom` cannot be read.
pub fn random_hex(n: usize) -> AppResult<String> {
    use std::io::Read;
    let mut buf = vec![0u8; n];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut buf))
        .map_err(|e| AppError::Internal(format!("cannot read /dev/urandom: {e}")))?;
    Ok(buf.iter().map(|b| format!("{b:02x}")).collect())
}

/// Rejects `/api` requests without the server's token, when it has one.
async fn require_token(State(state): State<AppState>, req: Request, next: Next) -> Response {
    if let Some(token) = &state.config().token {
        let given = req
            .headers()
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "));
        match given {
            Some(g) if constant_time_eq(g.as_bytes(), token.as_bytes()) => {}
            Some(_) => return AppError::Unauthorized("wrong access token".into()).into_response(),
            None => {
                return AppError::Unauthorized(
                    "this server requires its access token: send `Authorization: Bearer <token>`"
                        .into(),
                )
                .into_response();
            }
        }
    }
    next.run(req).await
}

async fn page() -> impl IntoResponse {
    (
        [
            (
                header::CONTENT_SECURITY_POLICY,
                HeaderValue::from_static("default-src 'self' 'unsafe-inline' data: blob:"),
            ),
            (header::CACHE_CONTROL, HeaderValue::from_static("no-store")),
        ],
        Html(PAGE),
    )
}

async fn openapi() -> impl IntoResponse {
    ([(header::CONTENT_TYPE, "application/json")], OPENAPI)
}

async fn not_found() -> AppError {
    AppError::NotFound("no such route; the API is described at /api/openapi.json".into())
}

async fn method_not_allowed() -> AppError {
    AppError::MethodNotAllowed("this route does not take this method; see /api/openapi.json".into())
}

async fn health() -> Json<serde_json::Value> {
    Json(serde_json::json!({ "ok": true, "version": env!("CARGO_PKG_VERSION") }))
}

/// The application: the page, the OpenAPI file and the API.
pub fn app(state: AppState) -> Router {
    let api = Router::new()
        .route("/sessions", get(api::list).post(api::create))
        .route("/sessions/{id}", get(api::get).delete(api::delete))
        .route("/sessions/{id}/next", get(api::next))
        .route("/sessions/{id}/policy", get(api::policy))
        .route("/sessions/{id}/demonstrations", post(api::post_demo))
        .route("/sessions/{id}/undo", post(api::undo))
        .route("/sessions/{id}/export", get(api::export))
        .route("/health", get(health))
        .route_layer(middleware::from_fn_with_state(state.clone(), require_token));
    Router::new()
        .route("/", get(page))
        .route("/api/openapi.json", get(openapi))
        .nest("/api", api)
        .fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed)
        .layer(DefaultBodyLimit::max(state.config().max_body))
        .with_state(state)
}

/// Binds the configured address and returns the listener and the URL to print.
///
/// # Errors
/// [`AppError::BadRequest`] for a configuration that breaks the security rules;
/// [`AppError::Internal`] if the address cannot be bound.
pub async fn bind(config: &Config) -> AppResult<(tokio::net::TcpListener, String)> {
    config.check()?;
    let addr = SocketAddr::new(config.bind, config.port);
    let listener = tokio::net::TcpListener::bind(addr)
        .await
        .map_err(|e| AppError::Internal(format!("cannot bind {addr}: {e}")))?;
    let local = listener.local_addr().map_err(AppError::internal)?;
    let mut url = format!("http://{local}/");
    if let Some(t) = &config.token {
        url.push_str(&format!("#token={t}"));
    }
    Ok((listener, url))
}

/// Serves the app on a bound listener until `shutdown` completes (for example on Ctrl-C).
///
/// # Errors
/// [`AppError::Internal`] if serving fails.
pub async fn serve(
    listener: tokio::net::TcpListener,
    state: AppState,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> AppResult<()> {
    axum::serve(listener, app(state))
        .with_graceful_shutdown(shutdown)
        .await
        .map_err(|e| AppError::Internal(format!("server: {e}")))
}
