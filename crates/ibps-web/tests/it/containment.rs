//! A failure inside one session (a panic, a NaN) stays inside it: the other sessions, the
//! listing and deletion go on, before and after a restart, and no response carries a
//! non-finite number.

use axum::Router;
use axum::http::StatusCode;
use ibps_web::{AppState, Config, app, store::Store};
use serde_json::{Value, json};

use crate::common::*;

fn faulty_app(db: &std::path::Path) -> Router {
    let config = Config {
        inject_faults: true,
        ..Config::default()
    };
    app(AppState::new(Store::open(db).unwrap(), config).unwrap())
}

/// Creates a grid-world session of this name; returns (id, secret).
async fn named(app: &Router, name: &str, seed: u64) -> (String, String) {
    let body = json!({ "name": name, "settings": small_settings(), "seed": seed }).to_string();
    let (status, v) = send(
        app,
        request("POST", "/api/sessions", Some(&body), None, None),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{v}");
    (
        v["id"].as_str().unwrap().into(),
        v["secret"].as_str().unwrap().into(),
    )
}

async fn get(app: &Router, uri: &str, secret: Option<&str>) -> (StatusCode, Value) {
    send(app, request("GET", uri, None, secret, None)).await
}

async fn listing(app: &Router) -> Vec<String> {
    let (status, v) = get(app, "/api/sessions", None).await;
    assert_eq!(status, StatusCode::OK, "the listing must not fail: {v}");
    v.as_array()
        .unwrap()
        .iter()
        .map(|s| s["name"].as_str().unwrap().to_string())
        .collect()
}

fn assert_contained(status: StatusCode, v: &Value) {
    assert_eq!(status, StatusCode::INTERNAL_SERVER_ERROR, "{v}");
    assert!(
        v["error"].as_str().unwrap().contains("only this session"),
        "{v}"
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn a_panic_or_a_nan_in_one_session_leaves_the_others_and_the_listing_alone() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("teach.db");
    let app = faulty_app(&db);
    let (good, good_secret) = named(&app, "good", 7).await;
    let (boom, boom_secret) = named(&app, "inject-panic", 8).await;
    let (nan, nan_secret) = named(&app, "inject-nan", 9).await;

    // Choosing the demonstration after the baseline fails inside the engine: the request fails,
    // and nothing of it is stored.
    let (status, v) = post_demo(&app, &boom, &boom_secret, json!({ "step": 0 })).await;
    assert_contained(status, &v);
    let (status, v) = post_demo(&app, &nan, &nan_secret, json!({ "step": 0 })).await;
    assert_contained(status, &v);
    assert!(
        v["error"].as_str().unwrap().contains("learner"),
        "a NaN is reported, not written as null: {v}"
    );

    // Every retry fails the same way, never as a poisoned lock or as out of turn, and the
    // sessions stay readable as they were before it ...
    for _ in 0..2 {
        for (id, secret) in [(&boom, &boom_secret), (&nan, &nan_secret)] {
            let (status, v) = post_demo(&app, id, secret, json!({ "step": 0 })).await;
            assert_contained(status, &v);
            let (status, v) = get(&app, &format!("/api/sessions/{id}"), Some(secret)).await;
            assert_eq!(status, StatusCode::OK, "{v}");
            assert_eq!(v["step"], 0, "{v}");
        }
    }
    // ... while the other session goes on, and everything is listed.
    let (status, v) = post_demo(&app, &good, &good_secret, json!({ "step": 0 })).await;
    assert_eq!(status, StatusCode::OK, "{v}");
    let (status, v) = post_demo(
        &app,
        &good,
        &good_secret,
        json!({ "step": 1, "verdict": "better" }),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{v}");
    let before = v["session"].clone();
    assert_eq!(listing(&app).await, ["good", "inject-panic", "inject-nan"]);
    let (status, v) = get(&app, "/api/sessions", None).await;
    assert_eq!(status, StatusCode::OK);
    let boom_row = v
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["id"] == boom)
        .unwrap();
    assert_eq!(
        boom_row["n_demonstrations"], 0,
        "nothing of the failed request was kept: {v}"
    );
    // The failed session's archive can still be exported.
    let (status, v) = get(
        &app,
        &format!("/api/sessions/{boom}/export"),
        Some(&boom_secret),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{v}");
    assert_eq!(v["demonstrations"].as_array().unwrap().len(), 0);
    drop(app);

    // After a restart: the same, and the failed sessions can be deleted.
    let app = faulty_app(&db);
    assert_eq!(listing(&app).await, ["good", "inject-panic", "inject-nan"]);
    for (id, secret) in [(&boom, &boom_secret), (&nan, &nan_secret)] {
        let (status, v) = post_demo(&app, id, secret, json!({ "step": 0 })).await;
        assert_contained(status, &v);
    }
    let (status, v) = get(&app, &format!("/api/sessions/{good}"), Some(&good_secret)).await;
    assert_eq!(status, StatusCode::OK, "{v}");
    for key in ["step", "behaviour", "states", "features"] {
        assert_eq!(
            v["next"][key], before["next"][key],
            "the good session restored identically"
        );
    }
    for (id, secret) in [(&boom, &boom_secret), (&nan, &nan_secret)] {
        let (status, v) = send(
            &app,
            request(
                "DELETE",
                &format!("/api/sessions/{id}"),
                None,
                Some(secret),
                None,
            ),
        )
        .await;
        assert_eq!(status, StatusCode::NO_CONTENT, "{v}");
    }
    assert_eq!(listing(&app).await, ["good"]);
    let (status, v) = post_demo(
        &app,
        &good,
        &good_secret,
        json!({ "step": 2, "verdict": "worse" }),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{v}");
}

#[test]
fn finite_names_the_place_of_a_non_finite_number() {
    let ok = ibps_web::api::finite(json!({ "a": [1.0, 2.0] }));
    assert!(ok.is_ok());
    let err = ibps_web::api::finite(vec![(1.0, vec![0.0, f64::INFINITY])]).unwrap_err();
    assert!(err.to_string().contains("[0][1][1]"), "{err}");
    assert_eq!(err.status(), StatusCode::INTERNAL_SERVER_ERROR);
}
