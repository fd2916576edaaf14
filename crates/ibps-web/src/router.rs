//! The axum [`Router`]: the page, the OpenAPI file, the API routes, the server token's and the
//! host name's guards; binding and serving.

use std::net::SocketAddr;

use axum::extract::{DefaultBodyLimit, Request, State};
use axum::http::{HeaderValue, header};
use axum::middleware::{self, Next};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};

use crate::api;
use crate::auth::constant_time_eq;
use crate::config::Config;
use crate::conn::{BodyLimits, closing, read_body_in_time, serve_limited};
use crate::error::{AppError, AppResult};
use crate::pool_api;
use crate::state::AppState;

/// The page: one self-contained HTML file (no external resources).
pub const PAGE: &str = include_str!("page.html");

/// The OpenAPI 3.1 description of the API.
pub const OPENAPI: &str = include_str!("openapi.json");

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
            // Refused before the body is read; the connection is closed after the answer, so
            // a client without the token holds no connection.
            Some(_) => return closing(AppError::Unauthorized("wrong access token".into())),
            None => {
                return closing(AppError::Unauthorized(
                    "this server requires its access token: send `Authorization: Bearer <token>`"
                        .into(),
                ));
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
                // A pool's media (clips and pictures) may live on any web server the person's
                // browser reaches; scripts, styles and requests stay on this server.
                HeaderValue::from_static(
                    "default-src 'self' 'unsafe-inline' data: blob:; img-src 'self' data: blob: http: https:; media-src 'self' data: blob: http: https:; frame-ancestors 'none'",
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
        .route(
            "/sessions/{id}/choice",
            get(api::next_set).post(api::post_choice),
        )
        .route("/sessions/{id}/undo", post(api::undo))
        .route("/sessions/{id}/export", get(api::export))
        .route("/sessions/{id}/candidates", post(pool_api::append))
        .route("/sessions/{id}/best", get(pool_api::best))
        .route("/health", get(health))
        // Inner to outer: the body is read (in time) only after the token was checked.
        .route_layer(middleware::from_fn_with_state(
            BodyLimits {
                max_bytes: state.config().max_body,
                timeout: state.config().conn.body_timeout,
            },
            read_body_in_time,
        ))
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

/// Serves the app on a bound listener until `shutdown` completes (for example on Ctrl-C), within
/// the configured timeouts and cap on connections ([`crate::conn`]).
///
/// # Errors
/// [`AppError::Internal`] if serving fails.
pub async fn serve(
    listener: tokio::net::TcpListener,
    state: AppState,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> AppResult<()> {
    let limits = state.config().conn;
    serve_limited(listener, app(state), limits, shutdown).await
}
