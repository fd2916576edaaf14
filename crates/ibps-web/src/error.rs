//! [`AppError`]: every failure of a request, as an HTTP response.
//!
//! A client's mistake is a 4xx with a message that says what to fix; a failure of ours is a 500
//! whose details go to the server's log, never a panic.

use axum::Json;
use axum::extract::rejection::{JsonRejection, PathRejection, QueryRejection};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde_json::json;

/// Everything a request can fail with.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum AppError {
    /// The request is malformed or its values are out of range (400).
    #[error("{0}")]
    BadRequest(String),
    /// The body is well-formed JSON of the right shape, but its content is invalid, for example
    /// an MDP that fails validation (422).
    #[error("{0}")]
    Invalid(String),
    /// The server's access token is missing or wrong (401).
    #[error("{0}")]
    Unauthorized(String),
    /// The session's secret is missing or wrong (403).
    #[error("{0}")]
    Forbidden(String),
    /// No such session (404).
    #[error("{0}")]
    NotFound(String),
    /// The route exists, but not with this method (405).
    #[error("{0}")]
    MethodNotAllowed(String),
    /// The request does not fit the session's turn, for example a judgment out of turn (409).
    #[error("{0}")]
    Conflict(String),
    /// The body is larger than the limit (413).
    #[error("{0}")]
    TooLarge(String),
    /// The request's body did not arrive in time (408).
    #[error("{0}")]
    Timeout(String),
    /// The server is at its budget of live sessions, all of them busy (429): try again shortly.
    #[error("{0}")]
    Busy(String),
    /// The server's disk is full: nothing was recorded (507).
    #[error("{0}")]
    StorageFull(String),
    /// A stored session cannot be restored (500); the message names it, the details are logged.
    #[error("{0}")]
    Damaged(String),
    /// A request on one session failed inside the learner (a panic, a non-finite number): a bug
    /// of ours, contained to that session (500). The details are logged; the client is told
    /// that the other sessions are unaffected.
    #[error("{0}")]
    SessionFailed(String),
    /// A failure on our side (500); the message is logged, the client gets a generic one.
    #[error("internal error: {0}")]
    Internal(String),
}

impl AppError {
    /// The HTTP status of this error.
    pub fn status(&self) -> StatusCode {
        match self {
            AppError::BadRequest(_) => StatusCode::BAD_REQUEST,
            AppError::Invalid(_) => StatusCode::UNPROCESSABLE_ENTITY,
            AppError::Unauthorized(_) => StatusCode::UNAUTHORIZED,
            AppError::Forbidden(_) => StatusCode::FORBIDDEN,
            AppError::NotFound(_) => StatusCode::NOT_FOUND,
            AppError::MethodNotAllowed(_) => StatusCode::METHOD_NOT_ALLOWED,
            AppError::Conflict(_) => StatusCode::CONFLICT,
            AppError::TooLarge(_) => StatusCode::PAYLOAD_TOO_LARGE,
            AppError::Timeout(_) => StatusCode::REQUEST_TIMEOUT,
            AppError::Busy(_) => StatusCode::TOO_MANY_REQUESTS,
            AppError::StorageFull(_) => StatusCode::INSUFFICIENT_STORAGE,
            AppError::Damaged(_) | AppError::SessionFailed(_) | AppError::Internal(_) => {
                StatusCode::INTERNAL_SERVER_ERROR
            }
        }
    }

    /// An internal error from anything displayable.
    pub fn internal(e: impl std::fmt::Display) -> Self {
        AppError::Internal(e.to_string())
    }
}

impl IntoResponse for AppError {
    fn into_response(self) -> Response {
        let status = self.status();
        let message = match &self {
            AppError::Internal(m) => {
                eprintln!("ibps-web: internal error: {m}");
                "internal server error (details are in the server's log)".to_string()
            }
            AppError::SessionFailed(m) => {
                eprintln!("ibps-web: a session failed: {m}");
                "this request failed inside the learner, a bug of the server (details are in its log); \
                 it touched only this session: the others go on, and this one can still be listed, \
                 exported or deleted"
                    .to_string()
            }
            other => other.to_string(),
        };
        (
            status,
            Json(json!({ "error": message, "status": status.as_u16() })),
        )
            .into_response()
    }
}

/// Maps the core's errors: a client's input the engine rejects is a 4xx.
impl From<ibps::Error> for AppError {
    fn from(e: ibps::Error) -> Self {
        use ibps::Error as E;
        match e {
            E::OutOfTurn(_) => AppError::Conflict(e.to_string()),
            E::Inconsistent { .. } => AppError::Conflict(e.to_string()),
            E::Io(_) => AppError::Internal(e.to_string()),
            other => AppError::Invalid(other.to_string()),
        }
    }
}

impl From<rusqlite::Error> for AppError {
    fn from(e: rusqlite::Error) -> Self {
        if e.sqlite_error_code() == Some(rusqlite::ErrorCode::DiskFull) {
            eprintln!("ibps-web: database: {e}");
            return AppError::StorageFull(
                "the server's disk is full: nothing was recorded; free some space on the server and send the request again".into(),
            );
        }
        AppError::Internal(format!("database: {e}"))
    }
}

impl From<JsonRejection> for AppError {
    fn from(r: JsonRejection) -> Self {
        match r {
            JsonRejection::JsonDataError(e) => {
                AppError::Invalid(format!("wrong JSON shape: {}", e.body_text()))
            }
            JsonRejection::JsonSyntaxError(e) => {
                AppError::BadRequest(format!("malformed JSON: {}", e.body_text()))
            }
            JsonRejection::MissingJsonContentType(_) => AppError::BadRequest(
                "expected a JSON body with `Content-Type: application/json`".into(),
            ),
            JsonRejection::BytesRejection(e) if e.status() == StatusCode::PAYLOAD_TOO_LARGE => {
                AppError::TooLarge(format!("request body too large: {}", e.body_text()))
            }
            other => AppError::BadRequest(other.body_text()),
        }
    }
}

impl From<PathRejection> for AppError {
    fn from(r: PathRejection) -> Self {
        AppError::BadRequest(r.body_text())
    }
}

impl From<QueryRejection> for AppError {
    fn from(r: QueryRejection) -> Self {
        AppError::BadRequest(r.body_text())
    }
}

/// The web crate's result type.
pub type AppResult<T> = Result<T, AppError>;
