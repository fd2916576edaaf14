//! Helpers shared by the web tests.

use axum::Router;
use axum::body::Body;
use axum::http::{Request, StatusCode};
use http_body_util::BodyExt;
use ibps_web::{AppState, Config, app, store::Store};
use serde_json::{Value, json};
use tower::ServiceExt;

/// Small settings that keep the tests fast.
pub fn small_settings() -> Value {
    json!({ "particles": 300, "thin": 5, "restarts": 5, "samples": 2, "horizon": 50 })
}

/// An app on an in-memory store.
pub fn test_app(config: Config) -> Router {
    app(AppState::new(Store::open_in_memory().unwrap(), config).unwrap())
}

/// A request with optional JSON body, secret and token.
pub fn request(
    method: &str,
    uri: &str,
    body: Option<&str>,
    secret: Option<&str>,
    token: Option<&str>,
) -> Request<Body> {
    let mut b = Request::builder().method(method).uri(uri);
    if body.is_some() {
        b = b.header("content-type", "application/json");
    }
    if let Some(s) = secret {
        b = b.header("x-session-secret", s);
    }
    if let Some(t) = token {
        b = b.header("authorization", format!("Bearer {t}"));
    }
    b.body(body.map_or_else(Body::empty, |s| Body::from(s.to_string())))
        .unwrap()
}

/// Sends a request, returns the status and the body (JSON, or a string for other bodies).
pub async fn send(app: &Router, req: Request<Body>) -> (StatusCode, Value) {
    let resp = app.clone().oneshot(req).await.unwrap();
    let status = resp.status();
    let bytes = resp.into_body().collect().await.unwrap().to_bytes();
    let v = serde_json::from_slice(&bytes)
        .unwrap_or_else(|_| Value::String(String::from_utf8_lossy(&bytes).into_owned()));
    (status, v)
}

/// A GET with the session's secret; returns status and body.
pub async fn get(app: &Router, uri: &str, secret: &str) -> (StatusCode, Value) {
    send(app, request("GET", uri, None, Some(secret), None)).await
}

/// Creates a grid-world session with small settings; returns (id, secret, session view).
pub async fn create(app: &Router, seed: u64, token: Option<&str>) -> (String, String, Value) {
    let body = json!({ "environment": { "kind": "gridworld" }, "settings": small_settings(), "seed": seed }).to_string();
    let (status, v) = send(
        app,
        request("POST", "/api/sessions", Some(&body), None, token),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{v}");
    (
        v["id"].as_str().unwrap().to_string(),
        v["secret"].as_str().unwrap().to_string(),
        v["session"].clone(),
    )
}

/// Posts a demonstration; returns status and body.
pub async fn post_demo(app: &Router, id: &str, secret: &str, body: Value) -> (StatusCode, Value) {
    send(
        app,
        request(
            "POST",
            &format!("/api/sessions/{id}/demonstrations"),
            Some(&body.to_string()),
            Some(secret),
            None,
        ),
    )
    .await
}

/// Undoes judgment `step` (which must be the last) of a session; returns status and body.
pub async fn undo(app: &Router, id: &str, secret: &str, step: usize) -> (StatusCode, Value) {
    send(
        app,
        request(
            "POST",
            &format!("/api/sessions/{id}/undo"),
            Some(&json!({ "step": step }).to_string()),
            Some(secret),
            None,
        ),
    )
    .await
}
