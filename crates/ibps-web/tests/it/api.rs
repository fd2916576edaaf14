//! The API through tower's `oneshot`: the loop, every bad request, the token and the secrets.

use axum::http::StatusCode;
use ibps_web::Config;
use serde_json::{Value, json};

use crate::common::*;

async fn started(seed: u64) -> (axum::Router, String, String) {
    let app = test_app(Config::default());
    let (id, secret, _) = create(&app, seed, None).await;
    let (status, v) = post_demo(&app, &id, &secret, json!({ "step": 0 })).await;
    assert_eq!(status, StatusCode::OK, "{v}");
    (app, id, secret)
}

async fn session(app: &axum::Router, id: &str, secret: &str) -> Value {
    let (status, v) = send(
        app,
        request(
            "GET",
            &format!("/api/sessions/{id}"),
            None,
            Some(secret),
            None,
        ),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{v}");
    v
}

fn assert_error(status: StatusCode, v: &Value, want: StatusCode, needle: &str) {
    assert_eq!(status, want, "{v}");
    let msg = v["error"]
        .as_str()
        .unwrap_or_else(|| panic!("no error message in {v}"));
    assert!(msg.contains(needle), "message `{msg}` lacks `{needle}`");
}

#[tokio::test]
async fn a_session_runs_the_loop_and_counts_judgments() {
    let (app, id, secret) = started(1).await;
    let v = session(&app, &id, &secret).await;
    assert_eq!(v["step"], 1);
    assert_eq!(v["next"]["behaviour"]["kind"], "policy");
    assert_eq!(
        v["next"]["behaviour"]["actions"].as_array().unwrap().len(),
        25
    );
    assert_eq!(v["best"]["step"], 0);
    for (step, verdict) in [(1, "better"), (2, "worse"), (3, "better")] {
        let (status, r) = post_demo(
            &app,
            &id,
            &secret,
            json!({ "step": step, "verdict": verdict }),
        )
        .await;
        assert_eq!(status, StatusCode::OK, "{r}");
        assert_eq!(r["recorded"]["step"], step);
        assert_eq!(r["session"]["step"], step + 1);
    }
    let v = session(&app, &id, &secret).await;
    assert_eq!(v["belief"]["n_judgments"], 3);
    assert_eq!(v["best"]["step"], 3);
    assert_eq!(v["belief"]["state_utility"].as_array().unwrap().len(), 25);
    let (status, p) = send(
        &app,
        request(
            "GET",
            &format!("/api/sessions/{id}/policy"),
            None,
            Some(&secret),
            None,
        ),
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(p["best_policy"], v["belief"]["best_policy"]);
    assert_eq!(p["posterior_mean"], v["belief"]["posterior_mean"]);
}

#[tokio::test]
async fn a_short_discount_given_explicitly_is_created_with_a_warning() {
    let app = test_app(Config::default());
    let create = |settings: Value| {
        let body = json!({ "settings": settings, "seed": 3 }).to_string();
        request("POST", "/api/sessions", Some(&body), None, None)
    };
    let mut short = small_settings();
    short["horizon"] = json!(300);
    short["gamma"] = json!(0.95);
    let (status, v) = send(&app, create(short.clone())).await;
    assert_eq!(status, StatusCode::CREATED, "{v}");
    let warnings = v["warnings"].as_array().unwrap();
    assert_eq!(warnings.len(), 1, "{v}");
    let text = warnings[0].as_str().unwrap();
    assert!(
        text.contains("gamma = 0.95") && text.contains("300-step"),
        "{text}"
    );
    // Left out, the discount is fitted to the horizon; the paper's preset keeps 0.95 on purpose.
    short.as_object_mut().unwrap().remove("gamma");
    let (_, v) = send(&app, create(short.clone())).await;
    assert_eq!(v["warnings"], json!([]), "{v}");
    short["gamma"] = json!(0.95);
    short["preset"] = json!("paper");
    let (_, v) = send(&app, create(short)).await;
    assert_eq!(v["warnings"], json!([]), "{v}");
}

#[tokio::test]
async fn cant_tell_is_recorded_and_informs_the_posterior_by_default() {
    let (app, id, secret) = started(2).await;
    let before = session(&app, &id, &secret).await;
    let (status, r) = post_demo(
        &app,
        &id,
        &secret,
        json!({ "step": 1, "verdict": "cant_tell" }),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{r}");
    let after = &r["session"];
    assert_eq!(after["belief"]["n_judgments"], 0);
    assert_eq!(after["belief"]["n_cant_tell"], 1);
    // `cant_tell = 1/2` by default: "the two are close" moves the posterior
    assert_ne!(
        after["belief"]["posterior_mean"],
        before["belief"]["posterior_mean"]
    );
    assert_eq!(after["step"], 2, "the learner shows another demonstration");
    assert_ne!(after["next"]["states"], before["next"]["states"]);
}

#[tokio::test]
async fn undo_restores_the_learner_exactly() {
    let (app, id, secret) = started(3).await;
    post_demo(
        &app,
        &id,
        &secret,
        json!({ "step": 1, "verdict": "better" }),
    )
    .await;
    let before = session(&app, &id, &secret).await;
    let (status, _) = post_demo(&app, &id, &secret, json!({ "step": 2, "verdict": "worse" })).await;
    assert_eq!(status, StatusCode::OK);
    let (status, u) = undo(&app, &id, &secret, 2).await;
    assert_eq!(status, StatusCode::OK, "{u}");
    assert_eq!(u["undone"], 2);
    let mut after = u["session"].clone();
    let mut before = before;
    for v in [&mut after, &mut before] {
        v["next"]["shown_ms"] = json!(0);
        v["next"]["select_ms"] = json!(0);
        v["belief"]["update_ms"] = json!(0);
    }
    assert_eq!(after, before);
    // undo down to the baseline, then nothing is left to undo
    undo(&app, &id, &secret, 1).await;
    let (status, v) = undo(&app, &id, &secret, 0).await;
    assert_error(status, &v, StatusCode::CONFLICT, "nothing to undo");
}

#[tokio::test]
async fn the_same_idempotency_key_records_once() {
    let (app, id, secret) = started(4).await;
    let body = json!({ "step": 1, "verdict": "better", "idempotency_key": "robot-7-1" });
    let (s1, r1) = post_demo(&app, &id, &secret, body.clone()).await;
    let (s2, r2) = post_demo(&app, &id, &secret, body).await;
    assert_eq!((s1, s2), (StatusCode::OK, StatusCode::OK));
    assert_eq!(r1["recorded"]["duplicate"], false);
    assert_eq!(r2["recorded"]["duplicate"], true);
    assert_eq!(r2["recorded"]["step"], 1);
    assert_eq!(r2["session"]["step"], 2);
    assert_eq!(r2["session"]["belief"]["n_judgments"], 1);
}

#[tokio::test]
async fn a_robot_posts_its_own_states_or_features() {
    let (app, id, secret) = started(5).await;
    let (status, r) = post_demo(
        &app,
        &id,
        &secret,
        json!({ "step": 1, "verdict": "better", "states": [12, 7, 2, 3, 4, 4] }),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{r}");
    assert_eq!(r["session"]["best"]["states"], json!([12, 7, 2, 3, 4, 4]));
    let mut u = vec![0.0; 25];
    u[4] = 1.0;
    let (status, r) = post_demo(
        &app,
        &id,
        &secret,
        json!({ "step": 2, "verdict": "better", "features": u }),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{r}");
    assert_eq!(
        r["session"]["best"]["states"],
        Value::Null,
        "features only: states unknown"
    );
}

#[tokio::test]
async fn bad_bodies_get_4xx_with_clear_messages() {
    let (app, id, secret) = started(6).await;
    let uri = format!("/api/sessions/{id}/demonstrations");
    let cases: Vec<(&str, StatusCode, &str)> = vec![
        ("{\"step\": 1, ", StatusCode::BAD_REQUEST, "malformed JSON"),
        (
            "{\"step\": \"one\", \"verdict\": \"better\"}",
            StatusCode::UNPROCESSABLE_ENTITY,
            "wrong JSON shape",
        ),
        (
            "{\"step\": 1, \"verdict\": \"maybe\"}",
            StatusCode::UNPROCESSABLE_ENTITY,
            "unknown variant",
        ),
        (
            "{\"step\": 1, \"verdict\": \"better\", \"colour\": 3}",
            StatusCode::UNPROCESSABLE_ENTITY,
            "unknown field",
        ),
        (
            "{\"step\": -1, \"verdict\": \"better\"}",
            StatusCode::UNPROCESSABLE_ENTITY,
            "wrong JSON shape",
        ),
        (
            "{\"step\": 1, \"verdict\": \"better\", \"states\": [12, 99]}",
            StatusCode::UNPROCESSABLE_ENTITY,
            "states[1] = 99",
        ),
        (
            "{\"step\": 1, \"verdict\": \"better\", \"states\": []}",
            StatusCode::UNPROCESSABLE_ENTITY,
            "empty",
        ),
        (
            "{\"step\": 1, \"verdict\": \"better\", \"features\": [1, 2]}",
            StatusCode::UNPROCESSABLE_ENTITY,
            "2 numbers",
        ),
        (
            "{\"step\": 1, \"verdict\": \"better\", \"features\": [1], \"states\": [1]}",
            StatusCode::BAD_REQUEST,
            "not both",
        ),
        (
            "{\"step\": 1, \"verdict\": \"better\", \"idempotency_key\": \"\"}",
            StatusCode::BAD_REQUEST,
            "idempotency_key",
        ),
        (
            "{\"step\": 5, \"verdict\": \"better\"}",
            StatusCode::CONFLICT,
            "expects demonstration 1",
        ),
        ("{\"step\": 1}", StatusCode::CONFLICT, "needs a verdict"),
    ];
    for (body, want, needle) in cases {
        let (status, v) = send(&app, request("POST", &uri, Some(body), Some(&secret), None)).await;
        assert_error(status, &v, want, needle);
    }
    // no content type
    let req = axum::http::Request::builder()
        .method("POST")
        .uri(&uri)
        .header("x-session-secret", &secret)
        .body(axum::body::Body::from("{\"step\": 1}"))
        .unwrap();
    let (status, v) = send(&app, req).await;
    assert_error(status, &v, StatusCode::BAD_REQUEST, "Content-Type");
    // nothing was recorded by the bad requests
    assert_eq!(session(&app, &id, &secret).await["step"], 1);
}

#[tokio::test]
async fn a_verdict_on_the_baseline_is_out_of_turn() {
    let app = test_app(Config::default());
    let (id, secret, _) = create(&app, 7, None).await;
    let (status, v) = post_demo(
        &app,
        &id,
        &secret,
        json!({ "step": 0, "verdict": "better" }),
    )
    .await;
    assert_error(status, &v, StatusCode::CONFLICT, "takes no verdict");
    let (status, v) = undo(&app, &id, &secret, 0).await;
    assert_error(status, &v, StatusCode::CONFLICT, "nothing to undo");
}

#[tokio::test]
async fn bad_sessions_and_settings_are_rejected() {
    let app = test_app(Config::default());
    let post = |body: Value| request("POST", "/api/sessions", Some(&body.to_string()), None, None);
    let bad_mdp = json!({ "environment": { "kind": "mdp", "mdp": {
        "format": "ibps-mdp/1", "num_states": 2, "num_actions": 1, "start": [[0, 1.0]],
        "transitions": [[[[0, 0.5], [1, 0.4]]], [[[1, 1.0]]]] } } });
    let (status, v) = send(&app, post(bad_mdp)).await;
    assert_error(
        status,
        &v,
        StatusCode::UNPROCESSABLE_ENTITY,
        "transitions[0][0]",
    );
    let (status, v) = send(
        &app,
        post(json!({ "environment": { "kind": "mdp", "mdp": { "format": "other" } } })),
    )
    .await;
    assert_error(
        status,
        &v,
        StatusCode::UNPROCESSABLE_ENTITY,
        "the MDP is invalid",
    );
    let (status, v) = send(&app, post(json!({ "environment": { "kind": "moon" } }))).await;
    assert_error(
        status,
        &v,
        StatusCode::UNPROCESSABLE_ENTITY,
        "unknown variant",
    );
    let (status, v) = send(&app, post(json!({ "settings": { "particles": 0 } }))).await;
    assert_error(status, &v, StatusCode::UNPROCESSABLE_ENTITY, "particles");
    let (status, v) = send(
        &app,
        post(json!({ "settings": { "particles": 10_000_000 } })),
    )
    .await;
    assert_error(status, &v, StatusCode::UNPROCESSABLE_ENTITY, "limit");
    // a renewal that would take the server's cores for hours
    let (status, v) = send(
        &app,
        post(json!({ "settings": { "moves": 1_000_000_000u64, "particles": 1000 } })),
    )
    .await;
    assert_error(
        status,
        &v,
        StatusCode::UNPROCESSABLE_ENTITY,
        "moves * particles",
    );
    let (status, v) = send(&app, post(json!({ "settings": { "moves": 0 } }))).await;
    assert_error(status, &v, StatusCode::UNPROCESSABLE_ENTITY, "moves");
    let (status, v) = send(
        &app,
        post(json!({ "settings": { "rejuvenation": "fast" } })),
    )
    .await;
    assert_error(status, &v, StatusCode::UNPROCESSABLE_ENTITY, "rejuvenation");
    let (status, v) = send(&app, post(json!({ "settings": { "gamma": "high" } }))).await;
    assert_error(status, &v, StatusCode::UNPROCESSABLE_ENTITY, "gamma");
    let (status, v) = send(&app, post(json!({ "seed": -1 }))).await;
    assert_error(status, &v, StatusCode::UNPROCESSABLE_ENTITY, "seed");
}

#[tokio::test]
async fn an_uploaded_mdp_with_a_layout_is_taught() {
    let app = test_app(Config::default());
    let mdp = json!({
        "format": "ibps-mdp/1", "name": "corridor", "num_states": 3, "num_actions": 2,
        "action_names": ["left", "right"], "start": [[1, 1.0]],
        "transitions": [
            [[[0, 1.0]], [[1, 1.0]]],
            [[[0, 1.0]], [[2, 1.0]]],
            [[[1, 1.0]], [[2, 1.0]]]
        ],
        "layout": { "rows": 1, "cols": 3, "cells": [[0, 0], [0, 1], [0, 2]] }
    });
    let body = json!({ "environment": { "kind": "mdp", "mdp": mdp }, "settings": small_settings(), "seed": 9 });
    let (status, v) = send(
        &app,
        request("POST", "/api/sessions", Some(&body.to_string()), None, None),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{v}");
    assert_eq!(v["session"]["mdp_name"], "corridor");
    assert_eq!(v["session"]["layout"]["cols"], 3);
    assert_eq!(v["session"]["action_names"], json!(["left", "right"]));
}

#[tokio::test]
async fn unknown_sessions_and_routes_are_404() {
    let app = test_app(Config::default());
    let (status, v) = send(
        &app,
        request("GET", "/api/sessions/nope", None, Some("x"), None),
    )
    .await;
    assert_error(status, &v, StatusCode::NOT_FOUND, "no session `nope`");
    let (status, v) = post_demo(&app, "nope", "x", json!({ "step": 0 })).await;
    assert_error(status, &v, StatusCode::NOT_FOUND, "no session");
    let (status, v) = send(&app, request("GET", "/api/what", None, None, None)).await;
    assert_error(status, &v, StatusCode::NOT_FOUND, "openapi");
    let (status, v) = send(&app, request("PUT", "/api/sessions", None, None, None)).await;
    assert_error(status, &v, StatusCode::METHOD_NOT_ALLOWED, "openapi");
}

#[tokio::test]
async fn each_session_has_its_own_secret() {
    let app = test_app(Config::default());
    let (a, secret_a, _) = create(&app, 10, None).await;
    let (_b, secret_b, _) = create(&app, 11, None).await;
    assert_ne!(secret_a, secret_b);
    for path in ["", "/next", "/policy", "/export"] {
        let uri = format!("/api/sessions/{a}{path}");
        let (status, v) = send(&app, request("GET", &uri, None, None, None)).await;
        assert_error(status, &v, StatusCode::FORBIDDEN, "x-session-secret");
        let (status, v) = send(&app, request("GET", &uri, None, Some(&secret_b), None)).await;
        assert_error(status, &v, StatusCode::FORBIDDEN, "wrong session secret");
    }
    let (status, v) = post_demo(&app, &a, &secret_b, json!({ "step": 0 })).await;
    assert_error(status, &v, StatusCode::FORBIDDEN, "wrong session secret");
    let (status, v) = send(
        &app,
        request(
            "DELETE",
            &format!("/api/sessions/{a}"),
            None,
            Some(&secret_b),
            None,
        ),
    )
    .await;
    assert_error(status, &v, StatusCode::FORBIDDEN, "wrong session secret");
    // the listing shows ids and counts, never secrets
    let (status, list) = send(&app, request("GET", "/api/sessions", None, None, None)).await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(list.as_array().unwrap().len(), 2);
    assert!(!list.to_string().contains(&secret_a));
}

#[tokio::test]
async fn the_server_token_guards_the_api_but_not_the_page() {
    let token = "s3cret-token";
    let app = test_app(Config {
        token: Some(token.into()),
        ..Config::default()
    });
    let (status, v) = send(&app, request("GET", "/api/sessions", None, None, None)).await;
    assert_error(status, &v, StatusCode::UNAUTHORIZED, "Bearer");
    let (status, v) = send(
        &app,
        request("GET", "/api/sessions", None, None, Some("guess")),
    )
    .await;
    assert_error(status, &v, StatusCode::UNAUTHORIZED, "wrong access token");
    let body = json!({ "settings": small_settings() }).to_string();
    let (status, _) = send(
        &app,
        request("POST", "/api/sessions", Some(&body), None, None),
    )
    .await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    let (id, secret, _) = create(&app, 12, Some(token)).await;
    let (status, _) = send(
        &app,
        request(
            "GET",
            &format!("/api/sessions/{id}"),
            None,
            Some(&secret),
            None,
        ),
    )
    .await;
    assert_eq!(
        status,
        StatusCode::UNAUTHORIZED,
        "the session secret alone is not enough"
    );
    let (status, _) = send(
        &app,
        request(
            "GET",
            &format!("/api/sessions/{id}"),
            None,
            Some(&secret),
            Some(token),
        ),
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    let (status, page) = send(&app, request("GET", "/", None, None, None)).await;
    assert_eq!(status, StatusCode::OK);
    assert!(page.as_str().unwrap().contains("<html"));
    let (status, spec) = send(&app, request("GET", "/api/openapi.json", None, None, None)).await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(spec["openapi"], "3.1.0");
}

#[test]
fn binding_beyond_loopback_needs_a_token() {
    let open = Config {
        bind: "0.0.0.0".parse().unwrap(),
        ..Config::default()
    };
    let err = open.check().unwrap_err().to_string();
    assert!(err.contains("--token"), "{err}");
    assert!(
        Config {
            token: Some("long-enough".into()),
            ..open.clone()
        }
        .check()
        .is_ok()
    );
    assert!(
        Config {
            token: Some("short".into()),
            ..open
        }
        .check()
        .is_err()
    );
    assert!(
        Config {
            bind: "::1".parse().unwrap(),
            ..Config::default()
        }
        .check()
        .is_ok()
    );
}

#[tokio::test]
async fn large_bodies_are_refused() {
    let app = test_app(Config {
        max_body: 1024,
        ..Config::default()
    });
    let body = json!({ "name": "x".repeat(4000) }).to_string();
    let (status, v) = send(
        &app,
        request("POST", "/api/sessions", Some(&body), None, None),
    )
    .await;
    assert_error(status, &v, StatusCode::PAYLOAD_TOO_LARGE, "too large");
}

#[tokio::test]
async fn export_lists_every_demonstration_and_delete_removes_the_session() {
    let (app, id, secret) = started(13).await;
    post_demo(
        &app,
        &id,
        &secret,
        json!({ "step": 1, "verdict": "better", "idempotency_key": "k1" }),
    )
    .await;
    post_demo(
        &app,
        &id,
        &secret,
        json!({ "step": 2, "verdict": "cant_tell" }),
    )
    .await;
    let (status, v) = send(
        &app,
        request(
            "GET",
            &format!("/api/sessions/{id}/export"),
            None,
            Some(&secret),
            None,
        ),
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    let demos = v["demonstrations"].as_array().unwrap();
    assert_eq!(demos.len(), 3);
    assert_eq!(demos[1]["verdict"], "better");
    assert_eq!(demos[1]["idempotency_key"], "k1");
    assert!(demos[2]["recorded_ms"].as_i64().unwrap() > 0);
    let (status, csv) = send(
        &app,
        request(
            "GET",
            &format!("/api/sessions/{id}/export?format=csv"),
            None,
            Some(&secret),
            None,
        ),
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    let csv = csv.as_str().unwrap();
    assert_eq!(csv.lines().count(), 4, "{csv}");
    assert!(csv.lines().nth(3).unwrap().starts_with("2,cant_tell,"));
    let (status, v) = send(
        &app,
        request(
            "GET",
            &format!("/api/sessions/{id}/export?format=xml"),
            None,
            Some(&secret),
            None,
        ),
    )
    .await;
    assert_error(status, &v, StatusCode::BAD_REQUEST, "unknown export format");
    let (status, _) = send(
        &app,
        request(
            "DELETE",
            &format!("/api/sessions/{id}"),
            None,
            Some(&secret),
            None,
        ),
    )
    .await;
    assert_eq!(status, StatusCode::NO_CONTENT);
    let (status, _) = send(
        &app,
        request(
            "GET",
            &format!("/api/sessions/{id}"),
            None,
            Some(&secret),
            None,
        ),
    )
    .await;
    assert_eq!(status, StatusCode::NOT_FOUND);
}

#[tokio::test]
async fn speculating_servers_show_exactly_what_plain_servers_show() {
    let plain = test_app(Config::default());
    let fast = test_app(Config {
        speculate: true,
        ..Config::default()
    });
    let mut views = Vec::new();
    for app in [&plain, &fast] {
        let (id, secret, _) = create(app, 21, None).await;
        post_demo(app, &id, &secret, json!({ "step": 0 })).await;
        let mut seen = Vec::new();
        for (step, verdict) in [
            (1, "better"),
            (2, "worse"),
            (3, "cant_tell"),
            (4, "better"),
            (5, "worse"),
        ] {
            if step == 3 {
                // a robot's own demonstration on a speculating server: computed directly
                let (status, r) = post_demo(
                    app,
                    &id,
                    &secret,
                    json!({ "step": step, "verdict": verdict, "states": [12, 13, 8] }),
                )
                .await;
                assert_eq!(status, StatusCode::OK, "{r}");
                seen.push(r["session"]["next"]["states"].clone());
                continue;
            }
            let (status, r) = post_demo(
                app,
                &id,
                &secret,
                json!({ "step": step, "verdict": verdict }),
            )
            .await;
            assert_eq!(status, StatusCode::OK, "{r}");
            let s = &r["session"];
            seen.push(json!([
                s["next"]["behaviour"],
                s["next"]["states"],
                s["belief"]["posterior_mean"],
                s["belief"]["ess"]
            ]));
        }
        let (_, u) = undo(app, &id, &secret, 3).await;
        seen.push(json!([
            u["session"]["next"]["states"],
            u["session"]["belief"]["posterior_mean"]
        ]));
        views.push(seen);
    }
    assert_eq!(views[0], views[1]);
}

#[tokio::test]
async fn the_reaching_robot_demonstrates_in_its_simulator_and_restores_identically() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("reach.db");
    let state = || {
        ibps_web::AppState::new(
            ibps_web::store::Store::open(&db).unwrap(),
            Config::default(),
        )
        .unwrap()
    };
    let app = ibps_web::app(state());
    let mut settings = small_settings();
    settings["horizon"] = json!(20);
    let body = json!({ "environment": { "kind": "reaching" }, "settings": settings, "seed": 31 });
    let (status, v) = send(
        &app,
        request("POST", "/api/sessions", Some(&body.to_string()), None, None),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{v}");
    let (id, secret) = (
        v["id"].as_str().unwrap().to_string(),
        v["secret"].as_str().unwrap().to_string(),
    );
    assert_eq!(v["session"]["n_states"], 16);
    assert_eq!(v["session"]["layout"]["rows"], 6);
    let frames = v["session"]["next"]["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 20);
    assert!(
        frames[0]["pixels"]
            .as_array()
            .is_some_and(|p| !p.is_empty()),
        "the target is in sight at the start"
    );
    post_demo(&app, &id, &secret, json!({ "step": 0 })).await;
    let (status, r) = post_demo(
        &app,
        &id,
        &secret,
        json!({ "step": 1, "verdict": "better" }),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{r}");
    assert_eq!(
        r["session"]["best"]["frames"].as_array().unwrap().len(),
        20,
        "the best keeps its poses"
    );
    drop(app);
    let (status, again) = send(
        &ibps_web::app(state()),
        request(
            "GET",
            &format!("/api/sessions/{id}"),
            None,
            Some(&secret),
            None,
        ),
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    for key in ["states", "frames", "behaviour"] {
        assert_eq!(again["next"][key], r["session"]["next"][key], "{key}");
    }
    assert_eq!(
        again["belief"]["posterior_mean"],
        r["session"]["belief"]["posterior_mean"]
    );
    assert_eq!(again["best"], r["session"]["best"]);
}

#[tokio::test]
async fn the_name_limit_counts_characters() {
    let app = test_app(Config::default());
    for (n, want) in [(200, StatusCode::CREATED), (201, StatusCode::BAD_REQUEST)] {
        let name = "é".repeat(n);
        let body = json!({ "name": name, "settings": small_settings(), "seed": 1 }).to_string();
        let (status, v) = send(
            &app,
            request("POST", "/api/sessions", Some(&body), None, None),
        )
        .await;
        assert_eq!(status, want, "{n} characters ({} bytes): {v}", name.len());
        if want == StatusCode::CREATED {
            assert_eq!(v["session"]["name"], name);
        } else {
            assert!(
                v["error"].as_str().unwrap().contains("200 characters"),
                "{v}"
            );
        }
    }
}

/// The OpenAPI document's schema at `pointer` (JSON Pointer into the document).
fn schema_at(pointer: &str) -> Value {
    let doc: Value = serde_json::from_str(ibps_web::OPENAPI).unwrap();
    doc.pointer(pointer)
        .unwrap_or_else(|| panic!("the document has no {pointer}"))
        .clone()
}

#[test]
fn the_documented_settings_are_the_servers_settings() {
    let documented = schema_at("/components/schemas/Settings/properties");
    let mut keys: Vec<&String> = documented.as_object().unwrap().keys().collect();
    keys.sort();
    // `preset` names the settings the others override; it is read, not kept.
    keys.retain(|k| k.as_str() != "preset");
    // Every field the server reads (the optional ones too), and nothing else.
    let mut full = ibps::Settings::default();
    full.posterior.competence_prior = Some([0.1, 1.0]);
    full.posterior.cant_tell = 0.5;
    full.posterior.lapse = 0.1;
    full.posterior.sampler = ibps::Sampler::Lanes;
    full.posterior.proposal = ibps::Proposal::Adaptive;
    full.posterior.moves = ibps::posterior::DEFAULT_MOVES + 1;
    full.select.no_dead_ends = true;
    full.select.feature_candidates = true;
    let mut all = serde_json::to_value(full).unwrap();
    let mut served: Vec<&String> = all.as_object().unwrap().keys().collect();
    served.sort();
    assert_eq!(
        keys, served,
        "Settings in openapi.json and ibps::Settings differ"
    );
    all["strategy"] = json!("nonsense");
    let strategies = schema_at("/components/schemas/Settings/properties/strategy/enum");
    for s in ibps::select::Strategy::ALL {
        assert!(
            strategies.as_array().unwrap().contains(&json!(s.name())),
            "strategy {} is not documented",
            s.name()
        );
    }
}

#[test]
fn the_documented_defaults_are_the_engines_defaults() {
    let documented = schema_at("/components/schemas/Settings/properties");
    let mut defaults = serde_json::to_value(ibps::Settings::default()).unwrap();
    // Serialisation leaves out `cant_tell` at its default.
    defaults["cant_tell"] = json!(ibps::Settings::default().posterior.cant_tell);
    // and `sampler` at its default
    defaults["sampler"] = json!(ibps::Settings::default().posterior.sampler);
    // and `proposal` at its default
    defaults["proposal"] = json!(ibps::Settings::default().posterior.proposal);
    // and `moves` at its default
    defaults["moves"] = json!(ibps::Settings::default().posterior.moves);
    // and `no_dead_ends` at its default
    defaults["no_dead_ends"] = json!(ibps::Settings::default().select.no_dead_ends);
    // and `feature_candidates` when off
    defaults["feature_candidates"] = json!(ibps::Settings::default().select.feature_candidates);
    // and `lapse` at 0
    defaults["lapse"] = json!(ibps::Settings::default().posterior.lapse);
    let mut checked = 0;
    for (key, schema) in documented.as_object().unwrap() {
        let Some(default) = schema.get("default") else {
            continue;
        };
        let engine = &defaults[key.as_str()];
        let same = match (default.as_f64(), engine.as_f64()) {
            (Some(a), Some(b)) => a == b,
            _ => default == engine,
        };
        assert!(same, "`{key}`: documented {default}, engine {engine}");
        checked += 1;
    }
    assert!(checked >= 14, "only {checked} documented defaults");
}

#[tokio::test]
async fn a_session_without_settings_has_the_engines_defaults() {
    let app = test_app(Config::default());
    let (status, v) = send(
        &app,
        request(
            "POST",
            "/api/sessions",
            Some(r#"{ "environment": { "kind": "gridworld" }, "seed": 1 }"#),
            None,
            None,
        ),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{v}");
    assert_eq!(
        v["session"]["settings"],
        serde_json::to_value(ibps::Settings::default()).unwrap(),
        "{v}"
    );
}

#[tokio::test]
async fn omitted_settings_take_the_defaults_or_the_named_preset() {
    let app = test_app(Config::default());
    let post = |body: Value| request("POST", "/api/sessions", Some(&body.to_string()), None, None);
    let (status, v) = send(
        &app,
        post(json!({ "settings": { "particles": 300 }, "seed": 1 })),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{v}");
    let mut people = ibps::Settings::DEFAULT;
    people.posterior.particles = 300;
    assert_eq!(
        v["session"]["settings"],
        serde_json::to_value(people).unwrap()
    );
    let (status, v) = send(
        &app,
        post(json!({ "settings": { "preset": "paper", "particles": 300 }, "seed": 1 })),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{v}");
    let mut paper = ibps::Settings::PAPER;
    paper.posterior.particles = 300;
    assert_eq!(
        v["session"]["settings"],
        serde_json::to_value(paper).unwrap()
    );
    // a model without a threshold: the default "can't tell" gives way, a given one is refused
    let (status, v) = send(
        &app,
        post(json!({ "settings": { "agent_noise": "logistic:0.05", "particles": 300 } })),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{v}");
    assert!(v["session"]["settings"].get("cant_tell").is_none(), "{v}");
    let (status, v) = send(
        &app,
        post(json!({ "settings": { "agent_noise": "logistic:0.05", "cant_tell": 0.5 } })),
    )
    .await;
    assert_error(status, &v, StatusCode::UNPROCESSABLE_ENTITY, "threshold");
    let (status, v) = send(&app, post(json!({ "settings": { "preset": "fast" } }))).await;
    assert_error(
        status,
        &v,
        StatusCode::UNPROCESSABLE_ENTITY,
        "unknown preset",
    );
}

#[tokio::test]
async fn a_lapse_in_the_settings_is_kept_and_one_out_of_range_is_refused() {
    let app = test_app(Config::default());
    let post = |body: Value| request("POST", "/api/sessions", Some(&body.to_string()), None, None);
    let (status, v) = send(
        &app,
        post(json!({ "settings": { "particles": 300, "lapse": 0.05 }, "seed": 1 })),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{v}");
    assert_eq!(v["session"]["settings"]["lapse"], 0.05, "{v}");
    let (status, v) = send(&app, post(json!({ "settings": { "particles": 300 } }))).await;
    assert_eq!(status, StatusCode::CREATED, "{v}");
    assert!(v["session"]["settings"].get("lapse").is_none(), "{v}");
    for bad in [json!(1.0), json!(-0.5)] {
        let (status, v) = send(&app, post(json!({ "settings": { "lapse": bad } }))).await;
        assert_error(status, &v, StatusCode::UNPROCESSABLE_ENTITY, "lapse");
    }
    assert_eq!(
        schema_at("/components/schemas/Settings/properties/lapse/exclusiveMaximum"),
        1
    );
}

#[tokio::test]
async fn what_the_document_forbids_the_server_refuses() {
    let app = test_app(Config::default());
    let (id, secret, _) = create(&app, 3, None).await;
    // minimum 0 on `step` and on the states: the server's 422 is documented.
    assert_eq!(
        schema_at("/components/schemas/Posted/properties/step/minimum"),
        0
    );
    assert_eq!(
        schema_at("/components/schemas/Posted/properties/states/items/minimum"),
        0
    );
    let responses = "/paths/~1api~1sessions~1{id}~1demonstrations/post/responses";
    assert!(schema_at(responses).get("422").is_some());
    for body in [json!({ "step": -1 }), json!({ "step": 0, "states": [-1] })] {
        let (status, v) = post_demo(&app, &id, &secret, body).await;
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{v}");
    }
    // An empty idempotency key: minLength 1.
    assert_eq!(
        schema_at("/components/schemas/Posted/properties/idempotency_key/minLength"),
        1
    );
    let (status, v) = post_demo(
        &app,
        &id,
        &secret,
        json!({ "step": 0, "idempotency_key": "" }),
    )
    .await;
    assert!(status.is_client_error(), "{status} {v}");
    // The name's maxLength is the server's limit, in characters.
    assert_eq!(
        schema_at("/components/schemas/CreateSession/properties/name/maxLength"),
        ibps_web::api::MAX_NAME_CHARS
    );
    // Settings out of their documented range, and unknown keys in Environment and Noise.
    let settings = schema_at("/components/schemas/Settings/properties");
    for (key, bad) in [
        ("particles", json!(0)),
        ("thin", json!(0)),
        ("restarts", json!(0)),
        ("k_max", json!(0)),
        ("horizon", json!(0)),
        ("chains", json!(0)),
        ("gamma", json!(0.0)),
        ("gamma", json!(1.5)),
        ("ess_ratio", json!(1.0)),
        ("d_min", json!(0.0)),
    ] {
        let s = &settings[key];
        assert!(
            s.get("minimum").or(s.get("exclusiveMinimum")).is_some(),
            "{key} has no documented minimum"
        );
        let body = json!({ "settings": { key: bad } }).to_string();
        let (status, v) = send(
            &app,
            request("POST", "/api/sessions", Some(&body), None, None),
        )
        .await;
        assert_eq!(
            status,
            StatusCode::UNPROCESSABLE_ENTITY,
            "{key} = {bad}: {v}"
        );
    }
    for body in [
        json!({ "environment": { "kind": "gridworld", "colour": 3 } }),
        json!({ "settings": { "agent_noise": { "model": "ridge", "param": 0.1, "x": 1 } } }),
        json!({ "settings": { "agent_noise": { "model": "ridge" } } }),
        json!({ "settings": { "agent_noise": { "model": "ridge", "param": 0.0 } } }),
    ] {
        let (status, v) = send(
            &app,
            request("POST", "/api/sessions", Some(&body.to_string()), None, None),
        )
        .await;
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}: {v}");
    }
    for b in schema_at("/components/schemas/Environment/oneOf")
        .as_array()
        .unwrap()
    {
        assert_eq!(b["additionalProperties"], false);
    }
    for b in schema_at("/components/schemas/Noise/oneOf")
        .as_array()
        .unwrap()
    {
        assert_eq!(b["additionalProperties"], false);
    }
    // The server token is optional: without one, no operation needs it.
    assert_eq!(schema_at("/security"), json!([{}, { "serverToken": [] }]));
}

#[tokio::test]
async fn a_session_can_learn_the_teachers_competence_and_says_so_in_words() {
    let app = test_app(Config::default());
    let mut settings = small_settings();
    settings["agent_noise"] = json!("ridge-integrated:learn");
    let body = json!({ "environment": { "kind": "gridworld" }, "settings": settings, "seed": 5 })
        .to_string();
    let (status, v) = send(
        &app,
        request("POST", "/api/sessions", Some(&body), None, None),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{v}");
    assert_eq!(
        v["session"]["settings"]["competence_prior"],
        json!([0.0625, 2.0])
    );
    let (id, secret) = (
        v["id"].as_str().unwrap().to_string(),
        v["secret"].as_str().unwrap().to_string(),
    );
    for (step, verdict) in [(0, None), (1, Some("better")), (2, Some("worse"))] {
        let body = match verdict {
            Some(x) => json!({ "step": step, "verdict": x }),
            None => json!({ "step": step }),
        };
        let (status, r) = post_demo(&app, &id, &secret, body).await;
        assert_eq!(status, StatusCode::OK, "{r}");
    }
    let v = session(&app, &id, &secret).await;
    let c = &v["belief"]["competence"];
    let (lo, mean, hi) = (
        c["lo"].as_f64().unwrap(),
        c["mean"].as_f64().unwrap(),
        c["hi"].as_f64().unwrap(),
    );
    assert!(0.0625 <= lo && lo <= mean && mean <= hi && hi <= 2.0, "{c}");
    let words = v["belief"]["competence_words"].as_str().unwrap();
    assert!(
        words.starts_with("The robot believes the teacher is"),
        "{words}"
    );
    // a bad spelling is a clear error
    let mut bad = small_settings();
    bad["agent_noise"] = json!("ridge-integrated:lern");
    let body = json!({ "environment": { "kind": "gridworld" }, "settings": bad }).to_string();
    let (status, v) = send(
        &app,
        request("POST", "/api/sessions", Some(&body), None, None),
    )
    .await;
    assert_error(status, &v, StatusCode::UNPROCESSABLE_ENTITY, "lern");
}

/// Sessions stored by an earlier server (tests/fixtures/sessions-v3.db, made by the server of
/// the commit before the environment became the core's `WorldSpec`: a 4x4 grid world of 2x2
/// tiles, a three-state MDP, the reaching robot and a pool, each with two verdicts) restore to
/// the belief and the next demonstration they had (tests/fixtures/sessions-v3.json), and their
/// export gives back the stored environment as it was written.
#[tokio::test]
async fn sessions_stored_before_the_core_world_spec_restore_as_they_were() {
    let fixtures = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("old.db");
    std::fs::copy(fixtures.join("sessions-v3.db"), &db).unwrap();
    let stored: Vec<(String, String)> = {
        let conn = rusqlite::Connection::open(&db).unwrap();
        let mut q = conn
            .prepare("SELECT session_id, environment FROM environments ORDER BY session_id")
            .unwrap();
        q.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
            .unwrap()
            .map(Result::unwrap)
            .collect()
    };
    let expected: Value =
        serde_json::from_str(&std::fs::read_to_string(fixtures.join("sessions-v3.json")).unwrap())
            .unwrap();
    let app = ibps_web::app(
        ibps_web::AppState::new(
            ibps_web::store::Store::open(&db).unwrap(),
            Config::default(),
        )
        .unwrap(),
    );
    let kinds = expected.as_object().unwrap();
    assert_eq!(kinds.len(), 4);
    for (kind, e) in kinds {
        let (id, secret) = (e["id"].as_str().unwrap(), e["secret"].as_str().unwrap());
        let uri = format!("/api/sessions/{id}");
        let (status, v) = send(&app, request("GET", &uri, None, Some(secret), None)).await;
        assert_eq!(status, StatusCode::OK, "{kind}: {v}");
        assert_eq!(v["environment"], e["environment"], "{kind}");
        assert_eq!(v["step"], e["step"], "{kind}");
        for (field, value) in e["next"].as_object().unwrap() {
            assert_eq!(&v["next"][field], value, "{kind}: next.{field}");
        }
        for (field, value) in e["belief"].as_object().unwrap() {
            assert_eq!(&v["belief"][field], value, "{kind}: belief.{field}");
        }
        let (status, x) = send(
            &app,
            request("GET", &format!("{uri}/export"), None, Some(secret), None),
        )
        .await;
        assert_eq!(status, StatusCode::OK, "{kind}: {x}");
        let text = &stored.iter().find(|(s, _)| s == id).unwrap().1;
        let text: Value = serde_json::from_str(text).unwrap();
        assert_eq!(x["environment"], text, "{kind}: exported environment");
    }
}

#[tokio::test]
async fn a_reaching_robot_other_than_the_papers_is_refused_naming_the_fields() {
    let app = test_app(Config::default());
    for env in [
        json!({ "kind": "reaching", "model_samples": 1000 }),
        json!({ "kind": "reaching", "robot": { "start_sigma": 0.5 } }),
    ] {
        let body = json!({ "environment": env, "settings": small_settings() }).to_string();
        let (status, v) = send(
            &app,
            request("POST", "/api/sessions", Some(&body), None, None),
        )
        .await;
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{env}: {v}");
        let e = v["error"].as_str().unwrap();
        assert!(e.contains("`robot`, `model_samples`"), "{env}: {e}");
    }
}

#[tokio::test]
async fn a_grid_with_nearness_features_is_taught_and_kept_and_bad_ones_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("s.db");
    let open = || {
        ibps_web::app(
            ibps_web::AppState::new(
                ibps_web::store::Store::open(&db).unwrap(),
                Config::default(),
            )
            .unwrap(),
        )
    };
    let app = open();
    let body = json!({
        "environment": { "kind": "gridworld", "nearness": 0.5 },
        "settings": small_settings(),
        "seed": 3
    })
    .to_string();
    let (status, v) = send(
        &app,
        request("POST", "/api/sessions", Some(&body), None, None),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{v}");
    let (id, secret) = (v["id"].as_str().unwrap(), v["secret"].as_str().unwrap());
    for step in 0..3 {
        let verdict = if step == 0 {
            json!(null)
        } else {
            json!("better")
        };
        let (status, v) = post_demo(
            &app,
            id,
            secret,
            json!({ "step": step, "verdict": verdict }),
        )
        .await;
        assert_eq!(status, StatusCode::OK, "{v}");
    }
    let uri = format!("/api/sessions/{id}");
    let (_, before) = get(&app, &uri, secret).await;
    assert_eq!(before["mdp_name"], "gridworld-5x5-nearness0.5", "{before}");
    assert_eq!(
        before["belief"]["state_utility"].as_array().unwrap().len(),
        25
    );
    let (status, x) = get(&app, &format!("{uri}/export"), secret).await;
    assert_eq!(status, StatusCode::OK, "{x}");
    assert_eq!(
        x["environment"],
        json!({ "kind": "gridworld", "nearness": 0.5 })
    );
    // a restarted server restores the session on the same features, to the same belief
    drop(app);
    let app = open();
    let (status, mut after) = get(&app, &uri, secret).await;
    assert_eq!(status, StatusCode::OK, "{after}");
    assert_eq!(after["mdp_name"], before["mdp_name"]);
    // wall times (of the last update, of the selection, of showing) are not the session's
    let mut before = before;
    for v in [&mut before, &mut after] {
        v["belief"].as_object_mut().unwrap().remove("update_ms");
        let next = v["next"].as_object_mut().unwrap();
        next.remove("select_ms");
        next.remove("shown_ms");
    }
    assert_eq!(after["belief"], before["belief"]);
    assert_eq!(after["next"], before["next"]);
    for (environment, needle) in [
        (
            json!({ "kind": "gridworld", "tiles": 2, "nearness": 0.5 }),
            "nearness",
        ),
        (json!({ "kind": "gridworld", "nearness": 1.0 }), "(0, 1)"),
        (
            json!({ "kind": "gridworld", "size": 21, "nearness": 0.5 }),
            "20 x 20",
        ),
    ] {
        let body = json!({ "environment": environment, "settings": small_settings() }).to_string();
        let (status, v) = send(
            &app,
            request("POST", "/api/sessions", Some(&body), None, None),
        )
        .await;
        assert_error(status, &v, StatusCode::UNPROCESSABLE_ENTITY, needle);
    }
}
