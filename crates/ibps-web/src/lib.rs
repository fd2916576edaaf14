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
pub mod registry;
pub mod session;
pub mod speculate;
pub mod store;

use std::net::{IpAddr, SocketAddr};
use std::ops::{Deref, DerefMut};
use std::sync::{Arc, Mutex, MutexGuard};

use axum::extract::{DefaultBodyLimit, Request, State};
use axum::http::{HeaderValue, header};
use axum::middleware::{self, Next};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};

pub use error::{AppError, AppResult};
use registry::{Budget, Cell, Registry};
use session::{Limits, Session};
use speculate::Speculator;
use store::Store;

/// The header that carries a session's secret.
pub const SESSION_SECRET_HEADER: &str = "x-session-secret";

/// The page: one self-contained HTML file (no external resources).
pub const PAGE: &str = include_str!("page.html");

/// The OpenAPI 3.1 description of the API.
pub const OPENAPI: &str = include_str!("openapi.json");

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
    /// ([`speculate`]). Costs CPU; off by default, on in `ibps teach`.
    pub speculate: bool,
    /// Worker threads for speculation (0: one per core).
    pub speculation_threads: usize,
    /// Host names (besides IP addresses, and `localhost` on a loopback address) the server answers
    /// to: a request naming another host in its `Host` header is refused, which defeats DNS
    /// rebinding (a page elsewhere whose name resolves to this server).
    pub allowed_hosts: Vec<String>,
    /// How many sessions, and how much memory, the live sessions may take.
    pub budget: Budget,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            bind: IpAddr::from([127, 0, 0, 1]),
            port: 8080,
            token: None,
            max_body: 64 * 1024 * 1024,
            limits: Limits::default(),
            speculate: false,
            speculation_threads: 0,
            allowed_hosts: Vec::new(),
            budget: Budget::default(),
        }
    }
}

impl Config {
    /// Checks the security rules: a non-loopback address needs a token; a token has at least 8
    /// characters and no white space.
    ///
    /// # Errors
    /// [`AppError::BadRequest`] explaining the rule.
    pub fn check(&self) -> AppResult<()> {
        if let Some(t) = &self.token {
            if t.chars().any(|c| c.is_whitespace() || c.is_control()) {
                return Err(AppError::BadRequest(
                    "the access token must not contain spaces or control characters".into(),
                ));
            }
            if t.chars().count() < 8 {
                return Err(AppError::BadRequest(
                    "the access token must have at least 8 characters".into(),
                ));
            }
        }
        if !self.bind.is_loopback() && self.token.is_none() {
            return Err(AppError::BadRequest(format!(
                "binding {} (not a loopback address) exposes the server to the network: give an access token (--token)",
                self.bind
            )));
        }
        if self.budget.max_live == 0 {
            return Err(AppError::BadRequest(
                "the budget must allow at least one live session".into(),
            ));
        }
        Ok(())
    }

    /// Whether a request's `Host` header names this server: any IP address, `localhost` (and
    /// `*.localhost`) on a loopback address, or one of [`Config::allowed_hosts`].
    pub fn host_allowed(&self, host: &str) -> bool {
        let name = if let Some(rest) = host.strip_prefix('[') {
            rest.split(']').next().unwrap_or("")
        } else {
            host.rsplit_once(':').map_or(host, |(h, port)| {
                if port.bytes().all(|b| b.is_ascii_digit()) {
                    h
                } else {
                    host
                }
            })
        };
        let name = name.trim_end_matches('.').to_ascii_lowercase();
        if name.parse::<IpAddr>().is_ok() {
            return true;
        }
        if self.bind.is_loopback() && (name == "localhost" || name.ends_with(".localhost")) {
            return true;
        }
        self.allowed_hosts
            .iter()
            .any(|h| h.trim_end_matches('.').eq_ignore_ascii_case(&name))
    }
}

#[derive(Debug)]
struct Inner {
    store: Mutex<Store>,
    registry: Registry,
    speculator: Option<Speculator>,
    config: Config,
}

/// The server's state: the store, the sessions and the speculation pool. Cheap to clone.
#[derive(Debug, Clone)]
pub struct AppState {
    inner: Arc<Inner>,
}

/// A live session, locked.
#[derive(Debug)]
pub struct SessionGuard<'a>(MutexGuard<'a, Option<Session>>);

impl Deref for SessionGuard<'_> {
    type Target = Session;
    fn deref(&self) -> &Session {
        self.0
            .as_ref()
            .expect("a guard is only made for a live session")
    }
}

impl DerefMut for SessionGuard<'_> {
    fn deref_mut(&mut self) -> &mut Session {
        self.0
            .as_mut()
            .expect("a guard is only made for a live session")
    }
}

impl AppState {
    /// Opens the state on a store. No session is rebuilt now: each is rebuilt by replaying its
    /// archive the first time a request needs it, so the server answers at once. Sessions whose
    /// rows cannot be read are logged by id ([`AppState::damaged`]) and answer with an error.
    ///
    /// # Errors
    /// [`AppError::Internal`] if the store cannot be read or the speculation pool cannot start.
    pub fn new(store: Store, config: Config) -> AppResult<Self> {
        let (registry, damaged) = Registry::open(&store, config.budget)?;
        for (id, problem) in &damaged {
            eprintln!("ibps-web: session {id} cannot be restored: {problem}");
        }
        let speculator = if config.speculate {
            let threads = match config.speculation_threads {
                0 => std::thread::available_parallelism().map_or(1, usize::from),
                n => n,
            };
            Some(Speculator::new(threads)?)
        } else {
            None
        };
        Ok(AppState {
            inner: Arc::new(Inner {
                store: Mutex::new(store),
                registry,
                speculator,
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

    /// The speculation pool, when the server speculates.
    pub fn speculator(&self) -> Option<&Speculator> {
        self.inner.speculator.as_ref()
    }

    /// The sessions.
    pub fn registry(&self) -> &Registry {
        &self.inner.registry
    }

    /// The damaged sessions: id and what is wrong.
    ///
    /// # Errors
    /// [`AppError::Internal`] if a lock is poisoned.
    pub fn damaged(&self) -> AppResult<Vec<(String, String)>> {
        let mut d: Vec<_> = self.inner.registry.damaged_ids()?.into_iter().collect();
        d.sort();
        Ok(d)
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

    /// A session's cell.
    ///
    /// # Errors
    /// [`AppError::NotFound`] for an unknown id, [`AppError::Damaged`] for a damaged one.
    pub fn session(&self, id: &str) -> AppResult<Cell> {
        self.inner.registry.cell(id)
    }

    /// Locks a session, rebuilding it from the store if it is not live (waits only for this
    /// session's own work).
    ///
    /// # Errors
    /// [`AppError::Damaged`] if it does not rebuild; [`AppError::Busy`] / [`AppError::Invalid`]
    /// when the budget has no room for it.
    pub fn lock<'a>(&self, id: &str, cell: &'a Cell) -> AppResult<SessionGuard<'a>> {
        let mut guard = cell.lock().map_err(|_| {
            AppError::Internal("a session's lock was poisoned by an earlier failure".into())
        })?;
        if guard.is_none() {
            let (row, demos) = {
                let store = self.store()?;
                let row = store.session(id)?;
                (row, store.demos(id))
            };
            let rebuilt = match (row, demos) {
                (Some(row), Ok(demos)) => Session::restore(row, demos),
                (None, _) => {
                    return Err(AppError::NotFound(format!(
                        "no session `{id}` on this server"
                    )));
                }
                (_, Err(e)) => Err(e),
            };
            let session = match rebuilt {
                Ok(s) => s,
                Err(e) => {
                    self.inner.registry.mark_damaged(id, e.to_string())?;
                    return Err(self.inner.registry.cell(id).err().unwrap_or(e));
                }
            };
            self.inner
                .registry
                .reserve(id, session.bytes(self.config().speculate))?;
            *guard = Some(session);
        }
        Ok(SessionGuard(guard))
    }

    /// Stores a new session and makes it live.
    ///
    /// # Errors
    /// [`AppError::Busy`] when the budget has no room; [`AppError::Internal`] if the store fails.
    pub fn insert(&self, session: Session) -> AppResult<()> {
        let row = session.row().clone();
        let bytes = session.bytes(self.config().speculate);
        self.inner.registry.insert_live(session, bytes)?;
        if let Err(e) = self.store()?.insert_session(&row) {
            self.inner.registry.forget(&row.id)?;
            return Err(e);
        }
        Ok(())
    }

    /// Deletes a session from the store and the live set.
    ///
    /// # Errors
    /// [`AppError::NotFound`] for an unknown id.
    pub fn remove(&self, id: &str) -> AppResult<()> {
        self.store()?.delete_session(id)?;
        if self.inner.registry.forget(id)? {
            Ok(())
        } else {
            Err(AppError::NotFound(format!(
                "no session `{id}` on this server"
            )))
        }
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
        // The scheme name is case-insensitive (RFC 9110, section 11.1).
        let given = req
            .headers()
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.trim().split_once(' '))
            .filter(|(scheme, _)| scheme.eq_ignore_ascii_case("bearer"))
            .map(|(_, t)| t.trim());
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

/// Refuses requests whose `Host` this server does not answer to ([`Config::host_allowed`]), and
/// forbids framing every response (clickjacking).
async fn guard_host(State(state): State<AppState>, req: Request, next: Next) -> Response {
    if let Some(host) = req.headers().get(header::HOST) {
        let host = host.to_str().unwrap_or("");
        if !state.config().host_allowed(host) {
            return AppError::Forbidden(format!(
                "this server does not answer to the host name `{}`: open it by its address, or start it with `--allow-host NAME`",
                host.chars().take(100).collect::<String>()
            ))
            .into_response();
        }
    }
    let mut resp = next.run(req).await;
    let h = resp.headers_mut();
    h.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    h.entry(header::CONTENT_SECURITY_POLICY)
        .or_insert(HeaderValue::from_static("frame-ancestors 'none'"));
    resp
}

async fn page() -> impl IntoResponse {
    (
        [
            (
                header::CONTENT_SECURITY_POLICY,
                HeaderValue::from_static(
                    "default-src 'self' 'unsafe-inline' data: blob:; frame-ancestors 'none'",
                ),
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
        .layer(middleware::from_fn_with_state(state.clone(), guard_host))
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
