//! The API against the bugs a tester found: each request that once misbehaved, and what it must do.

use axum::body::Body;
use axum::http::{Request, StatusCode};
use ibps_web::registry::Budget;
use ibps_web::{AppState, Config, app, store::Store};
use serde_json::{Value, json};

use crate::common::*;

fn assert_error(status: StatusCode, v: &Value, want: StatusCode, needle: &str) {
    assert_eq!(status, want, "{v}");
    let msg = v["error"]
        .as_str()
        .unwrap_or_else(|| panic!("no JSON error message in {v}"));
    assert!(msg.contains(needle), "message `{msg}` lacks `{needle}`");
}

async fn started(app: &axum::Router, seed: u64) -> (String, String) {
    let (id, secret, _) = create(app, seed, None).await;
    let (status, v) = post_demo(app, &id, &secret, json!({ "step": 0 })).await;
    assert_eq!(status, StatusCode::OK, "{v}");
    (id, secret)
}

fn mdp_with_feature(x: f64) -> Value {
    json!({
        "format": "ibps-mdp/1", "num_states": 2, "num_actions": 1,
        "start": [[0, 1.0]],
        "transitions": [[[[1, 1.0]]], [[[0, 1.0]]]],
        "features": [[1.0, 0.0], [0.0, x]]
    })
}

#[tokio::test]
async fn features_that_would_overflow_are_refused_at_upload() {
    let app = test_app(Config::default());
    for x in [1e308, 1e307] {
        let body = json!({ "environment": { "kind": "mdp", "mdp": mdp_with_feature(x) }, "settings": small_settings() });
        let (status, v) = send(
            &app,
            request("POST", "/api/sessions", Some(&body.to_string()), None, None),
        )
        .await;
        assert_error(
            status,
            &v,
            StatusCode::UNPROCESSABLE_ENTITY,
            "features[1][1]",
        );
    }
    let body = json!({ "environment": { "kind": "mdp", "mdp": mdp_with_feature(1e6) }, "settings": small_settings() });
    let (status, v) = send(
        &app,
        request("POST", "/api/sessions", Some(&body.to_string()), None, None),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{v}");
}

#[tokio::test]
async fn concurrent_undos_remove_one_judgment() {
    let app = test_app(Config::default());
    let (id, secret) = started(&app, 11).await;
    for (step, verdict) in [(1, "better"), (2, "worse"), (3, "better")] {
        let (status, v) = post_demo(
            &app,
            &id,
            &secret,
            json!({ "step": step, "verdict": verdict }),
        )
        .await;
        assert_eq!(status, StatusCode::OK, "{v}");
    }
    // Four clicks on "undo" while the page showed step 4: each means judgment 3.
    let results = futures_all(
        (0..4)
            .map(|_| {
                let app = app.clone();
                let (id, secret) = (id.clone(), secret.clone());
                tokio::spawn(async move { undo(&app, &id, &secret, 3).await })
            })
            .collect(),
    )
    .await;
    let ok = results.iter().filter(|(s, _)| *s == StatusCode::OK).count();
    assert_eq!(ok, 1, "{results:?}");
    for (s, v) in results.iter().filter(|(s, _)| *s != StatusCode::OK) {
        assert_error(*s, v, StatusCode::CONFLICT, "only the last judgment");
    }
    let (status, v) = send(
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
    assert_eq!(status, StatusCode::OK);
    assert_eq!(v["step"], 3, "one judgment removed, two kept");
    let (status, v) = undo(&app, &id, &secret, 1).await;
    assert_error(status, &v, StatusCode::CONFLICT, "not 1");
    let (status, v) = send(
        &app,
        request(
            "POST",
            &format!("/api/sessions/{id}/undo"),
            None,
            Some(&secret),
            None,
        ),
    )
    .await;
    assert_error(status, &v, StatusCode::BAD_REQUEST, "JSON");
}

async fn futures_all(
    handles: Vec<tokio::task::JoinHandle<(StatusCode, Value)>>,
) -> Vec<(StatusCode, Value)> {
    let mut out = Vec::new();
    for h in handles {
        out.push(h.await.unwrap());
    }
    out
}

#[tokio::test]
async fn an_idempotency_key_names_one_judgment() {
    let app = test_app(Config::default());
    let (id, secret) = started(&app, 12).await;
    let first = json!({ "step": 1, "verdict": "better", "idempotency_key": "k-1" });
    let (status, v) = post_demo(&app, &id, &secret, first.clone()).await;
    assert_eq!(status, StatusCode::OK, "{v}");
    let (status, v) = post_demo(&app, &id, &secret, first).await;
    assert_eq!(status, StatusCode::OK, "{v}");
    assert_eq!(v["recorded"]["duplicate"], true);
    for other in [
        json!({ "step": 1, "verdict": "worse", "idempotency_key": "k-1" }),
        json!({ "step": 2, "verdict": "better", "idempotency_key": "k-1" }),
    ] {
        let (status, v) = post_demo(&app, &id, &secret, other).await;
        assert_error(status, &v, StatusCode::CONFLICT, "already used");
    }
    let (status, v) = send(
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
    assert_eq!(status, StatusCode::OK);
    assert_eq!(v["belief"]["n_judgments"], 1, "nothing else was recorded");
}

#[tokio::test]
async fn seeds_travel_as_exact_strings() {
    let app = test_app(Config::default());
    let seed = "14216159246494085689";
    let body = json!({ "settings": small_settings(), "seed": seed });
    let (status, v) = send(
        &app,
        request("POST", "/api/sessions", Some(&body.to_string()), None, None),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{v}");
    assert_eq!(v["session"]["seed"], seed);
    let (id, secret) = (v["id"].as_str().unwrap(), v["secret"].as_str().unwrap());
    let (_, export) = send(
        &app,
        request(
            "GET",
            &format!("/api/sessions/{id}/export"),
            None,
            Some(secret),
            None,
        ),
    )
    .await;
    assert_eq!(export["seed"], seed);
    // the same seed given as a number builds the same session
    let body = json!({ "settings": small_settings(), "seed": 14216159246494085689u64 });
    let (_, w) = send(
        &app,
        request("POST", "/api/sessions", Some(&body.to_string()), None, None),
    )
    .await;
    assert_eq!(w["session"]["seed"], seed);
    assert_eq!(w["session"]["next"], {
        let mut n = v["session"]["next"].clone();
        n["shown_ms"] = w["session"]["next"]["shown_ms"].clone();
        n["select_ms"] = w["session"]["next"]["select_ms"].clone();
        n
    });
    for bad in [
        json!("12x"),
        json!("-1"),
        json!(1.5),
        json!("18446744073709551616"),
    ] {
        let body = json!({ "settings": small_settings(), "seed": bad });
        let (status, v) = send(
            &app,
            request("POST", "/api/sessions", Some(&body.to_string()), None, None),
        )
        .await;
        assert_error(status, &v, StatusCode::UNPROCESSABLE_ENTITY, "`seed`");
    }
}

#[tokio::test]
async fn a_path_that_is_not_utf8_gets_a_json_400() {
    let app = test_app(Config::default());
    let (status, v) = send(
        &app,
        request("GET", "/api/sessions/%FF%FE", None, Some("x"), None),
    )
    .await;
    assert_eq!(status, StatusCode::BAD_REQUEST, "{v}");
    assert!(v["error"].is_string(), "{v}");
}

#[tokio::test]
async fn the_bearer_scheme_is_case_insensitive_and_tokens_have_no_spaces() {
    let token = "s3cret-token";
    let app = test_app(Config {
        token: Some(token.into()),
        ..Config::default()
    });
    for scheme in ["Bearer", "bearer", "BEARER"] {
        let req = Request::builder()
            .uri("/api/health")
            .header("authorization", format!("{scheme} {token}"))
            .body(Body::empty())
            .unwrap();
        let (status, v) = send(&app, req).await;
        assert_eq!(status, StatusCode::OK, "{scheme}: {v}");
    }
    let req = Request::builder()
        .uri("/api/health")
        .header("authorization", format!("Basic {token}"))
        .body(Body::empty())
        .unwrap();
    assert_eq!(send(&app, req).await.0, StatusCode::UNAUTHORIZED);
    for bad in ["        ", "abc def ghi", "\t\t\t\t\t\t\t\t"] {
        let config = Config {
            token: Some(bad.into()),
            ..Config::default()
        };
        let e = config.check().unwrap_err().to_string();
        assert!(e.contains("spaces"), "{e}");
    }
}

fn with_host(uri: &str, host: &str) -> Request<Body> {
    Request::builder()
        .uri(uri)
        .header("host", host)
        .body(Body::empty())
        .unwrap()
}

#[tokio::test]
async fn only_the_servers_own_host_names_are_answered() {
    let app = test_app(Config {
        allowed_hosts: vec!["robots.lab.example".into()],
        ..Config::default()
    });
    for host in [
        "127.0.0.1:8080",
        "localhost:8080",
        "LOCALHOST",
        "[::1]:8080",
        "robots.lab.example",
    ] {
        let (status, v) = send(&app, with_host("/api/health", host)).await;
        assert_eq!(status, StatusCode::OK, "{host}: {v}");
    }
    for host in [
        "attacker.example",
        "attacker.example:8080",
        "localhost.attacker.example",
    ] {
        let (status, v) = send(&app, with_host("/api/health", host)).await;
        assert_error(status, &v, StatusCode::FORBIDDEN, "host name");
        let body = json!({ "settings": small_settings() }).to_string();
        let req = Request::builder()
            .method("POST")
            .uri("/api/sessions")
            .header("host", host)
            .header("content-type", "application/json")
            .body(Body::from(body))
            .unwrap();
        assert_eq!(send(&app, req).await.0, StatusCode::FORBIDDEN, "{host}");
    }
    // No frame may hold the page or the API.
    for uri in ["/", "/api/health", "/api/nothing"] {
        let resp = tower::ServiceExt::oneshot(app.clone(), with_host(uri, "localhost"))
            .await
            .unwrap();
        let h = resp.headers();
        assert_eq!(h["x-frame-options"], "DENY", "{uri}");
        let csp = h["content-security-policy"].to_str().unwrap();
        assert!(csp.contains("frame-ancestors 'none'"), "{uri}: {csp}");
    }
}

#[tokio::test]
async fn csv_cells_that_look_like_formulas_are_neutralised() {
    let app = test_app(Config::default());
    let (id, secret) = started(&app, 13).await;
    let key = "=HYPERLINK(\"http://x.example\",\"click\")";
    let (status, v) = post_demo(
        &app,
        &id,
        &secret,
        json!({ "step": 1, "verdict": "better", "idempotency_key": key }),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{v}");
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
    let line = csv.as_str().unwrap().lines().nth(2).unwrap().to_string();
    assert!(
        line.contains("\"'=HYPERLINK(\"\"http://x.example\"\",\"\"click\"\")\""),
        "{line}"
    );
    assert!(!line.contains(",\"=") && !line.contains(",="), "{line}");
}

#[tokio::test]
async fn listing_sessions_never_waits_for_a_session_at_work() {
    let state = AppState::new(Store::open_in_memory().unwrap(), Config::default()).unwrap();
    let app = app(state.clone());
    let (id, _secret, _) = create(&app, 14, None).await;
    // Hold the session as a long computation would, for as long as the test runs.
    let cell = state.session(&id).unwrap();
    let guard = state.lock(&id, &cell).unwrap();
    let listed = tokio::time::timeout(
        std::time::Duration::from_secs(20),
        send(&app, request("GET", "/api/sessions", None, None, None)),
    )
    .await
    .expect("the list answers while a session is busy");
    drop(guard);
    assert_eq!(listed.0, StatusCode::OK);
    assert_eq!(listed.1[0]["id"], id.as_str());
    assert_eq!(listed.1[0]["n_demonstrations"], 0);
}

#[tokio::test]
async fn a_session_larger_than_the_budget_is_refused_clearly() {
    let app = test_app(Config {
        budget: Budget {
            max_live: 4,
            max_bytes: 4 << 20,
        },
        ..Config::default()
    });
    let body = json!({ "settings": { "particles": 100_000, "thin": 1, "restarts": 5, "samples": 2, "horizon": 50 } });
    let (status, v) = send(
        &app,
        request("POST", "/api/sessions", Some(&body.to_string()), None, None),
    )
    .await;
    assert_error(
        status,
        &v,
        StatusCode::UNPROCESSABLE_ENTITY,
        "above this server's budget",
    );
}

#[tokio::test]
async fn idle_sessions_are_evicted_and_rebuilt_identically() {
    let state = AppState::new(
        Store::open_in_memory().unwrap(),
        Config {
            budget: Budget {
                max_live: 1,
                max_bytes: 1 << 30,
            },
            ..Config::default()
        },
    )
    .unwrap();
    let app = app(state.clone());
    let (a, sa) = started(&app, 21).await;
    post_demo(&app, &a, &sa, json!({ "step": 1, "verdict": "better" })).await;
    let get = |id: String, secret: String| {
        let app = app.clone();
        async move {
            let (status, v) = send(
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
            assert_eq!(status, StatusCode::OK, "{v}");
            let mut v = v;
            v["next"]["shown_ms"] = json!(0);
            v["next"]["select_ms"] = json!(0);
            v["belief"]["update_ms"] = json!(0);
            v
        }
    };
    let before = get(a.clone(), sa.clone()).await;
    let (b, sb) = started(&app, 22).await;
    assert_eq!(state.registry().counts().unwrap(), (2, 1), "a was evicted");
    let after = get(a.clone(), sa.clone()).await;
    assert_eq!(after["belief"], before["belief"]);
    assert_eq!(after["next"], before["next"]);
    // b, evicted in turn, goes on where it was
    let (status, v) = post_demo(&app, &b, &sb, json!({ "step": 1, "verdict": "worse" })).await;
    assert_eq!(status, StatusCode::OK, "{v}");
    // While a request holds the only live session, another one cannot be rebuilt: 429.
    let cell = state.session(&b).unwrap();
    let guard = state.lock(&b, &cell).unwrap();
    let (status, v) = send(
        &app,
        request("GET", &format!("/api/sessions/{a}"), None, Some(&sa), None),
    )
    .await;
    drop(guard);
    assert_error(status, &v, StatusCode::TOO_MANY_REQUESTS, "budget");
    // Released, b is idle again: a is rebuilt in its place.
    drop(cell);
    assert_eq!(get(a, sa).await["belief"], before["belief"]);
}

#[test]
fn a_damaged_row_is_reported_by_id_and_the_others_are_served() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("teach.db");
    let rt = tokio::runtime::Runtime::new().unwrap();
    let (good, bad_settings, bad_blob, before) = rt.block_on(async {
        let app = app(AppState::new(Store::open(&db).unwrap(), Config::default()).unwrap());
        let mut ids = Vec::new();
        for seed in [31, 32, 33] {
            let (id, secret) = started(&app, seed).await;
            post_demo(
                &app,
                &id,
                &secret,
                json!({ "step": 1, "verdict": "better" }),
            )
            .await;
            ids.push((id, secret));
        }
        let (_, v) = send(
            &app,
            request(
                "GET",
                &format!("/api/sessions/{}", ids[0].0),
                None,
                Some(&ids[0].1),
                None,
            ),
        )
        .await;
        (ids[0].clone(), ids[1].clone(), ids[2].clone(), v)
    });
    {
        let conn = rusqlite::Connection::open(&db).unwrap();
        conn.execute(
            "UPDATE sessions SET settings = '{not json' WHERE id = ?1",
            [&bad_settings.0],
        )
        .unwrap();
        conn.execute(
            "UPDATE demonstrations SET features = x'00010203040506' WHERE session_id = ?1 AND step = 1",
            [&bad_blob.0],
        )
        .unwrap();
    }
    rt.block_on(async {
        let state = AppState::new(Store::open(&db).unwrap(), Config::default()).unwrap();
        let damaged: Vec<String> = state.damaged().unwrap().into_iter().map(|d| d.0).collect();
        let mut want = vec![bad_settings.0.clone(), bad_blob.0.clone()];
        want.sort();
        assert_eq!(damaged, want);
        let app = app(state);
        let (status, list) = send(&app, request("GET", "/api/sessions", None, None, None)).await;
        assert_eq!(status, StatusCode::OK);
        assert_eq!(list.as_array().unwrap().len(), 3, "{list}");
        for s in list.as_array().unwrap() {
            assert_eq!(s["damaged"], s["id"] != good.0.as_str(), "{s}");
        }
        for (id, secret) in [&bad_settings, &bad_blob] {
            let (status, v) = send(
                &app,
                request(
                    "GET",
                    &format!("/api/sessions/{id}"),
                    None,
                    Some(secret),
                    None,
                ),
            )
            .await;
            assert_error(status, &v, StatusCode::INTERNAL_SERVER_ERROR, id);
            assert!(v["error"].as_str().unwrap().contains("damaged"), "{v}");
        }
        let (status, v) = send(
            &app,
            request(
                "GET",
                &format!("/api/sessions/{}", good.0),
                None,
                Some(&good.1),
                None,
            ),
        )
        .await;
        assert_eq!(status, StatusCode::OK, "{v}");
        assert_eq!(
            v["belief"]["posterior_mean"],
            before["belief"]["posterior_mean"]
        );
        assert_eq!(v["next"]["states"], before["next"]["states"]);
        // a damaged session can still be deleted with its secret
        let (status, _) = send(
            &app,
            request(
                "DELETE",
                &format!("/api/sessions/{}", bad_blob.0),
                None,
                Some(&bad_blob.1),
                None,
            ),
        )
        .await;
        assert_eq!(status, StatusCode::NO_CONTENT);
    });
}

#[tokio::test]
async fn sessions_created_in_the_same_millisecond_are_listed_in_the_order_made() {
    // Creating a small session on a fast disk takes less than a millisecond, so several share
    // a `created_ms`; the listing (and a restart's registry) must still keep creation order,
    // not the order of their random ids.
    let app = test_app(Config::default());
    let mut made = Vec::new();
    for seed in 0..24 {
        let body = json!({
            "name": format!("s{seed}"),
            "environment": { "kind": "gridworld" },
            "settings": { "particles": 10, "restarts": 1, "samples": 1, "horizon": 5 },
            "seed": seed,
        })
        .to_string();
        let (status, v) = send(
            &app,
            request("POST", "/api/sessions", Some(&body), None, None),
        )
        .await;
        assert_eq!(status, StatusCode::CREATED, "{v}");
        made.push(v["id"].as_str().unwrap().to_string());
    }
    let (status, v) = send(&app, request("GET", "/api/sessions", None, None, None)).await;
    assert_eq!(status, StatusCode::OK, "{v}");
    let rows = v.as_array().unwrap();
    let listed: Vec<&str> = rows.iter().map(|s| s["id"].as_str().unwrap()).collect();
    let times: Vec<i64> = rows
        .iter()
        .map(|s| s["created_ms"].as_i64().unwrap())
        .collect();
    assert_eq!(listed, made, "creation times {times:?}");
}

/// Numbers JSON can carry, from ordinary to overflowing.
const MAGNITUDES: [f64; 11] = [
    0.0,
    1.0,
    -1.0,
    1e-300,
    5e-324,
    1e50,
    1e100,
    -1e100,
    1e200,
    1.7976931348623157e308,
    -1.7976931348623157e308,
];

#[tokio::test]
async fn posted_features_the_learner_cannot_use_are_refused_before_they_are_stored() {
    let app = test_app(Config::default());
    assert_eq!(
        schema_max("/components/schemas/Posted/properties/features/items"),
        (-1e100, 1e100)
    );
    for a in MAGNITUDES {
        let (id, secret, _) = create(&app, 1, None).await;
        let (status, v) = post_demo(
            &app,
            &id,
            &secret,
            json!({ "step": 0, "features": vec![a; 25] }),
        )
        .await;
        if a.abs() > 1e100 {
            assert_error(status, &v, StatusCode::UNPROCESSABLE_ENTITY, "features[0]");
            continue;
        }
        assert_eq!(status, StatusCode::OK, "{a}: {v}");
        for b in MAGNITUDES {
            let body = json!({ "step": 1, "verdict": "better", "features": vec![b; 25] });
            let (status, v) = post_demo(&app, &id, &secret, body).await;
            if b.abs() > 1e100 {
                assert_error(status, &v, StatusCode::UNPROCESSABLE_ENTITY, "features[0]");
            } else {
                assert_eq!(status, StatusCode::OK, "{a} then {b}: {v}");
                let (status, v) = undo(&app, &id, &secret, 1).await;
                assert_eq!(status, StatusCode::OK, "{a} then {b}: {v}");
            }
            // Nothing was kept of a refused judgment: the session still waits for step 1.
            let (status, v) = send(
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
            assert_eq!(status, StatusCode::OK, "{a} then {b}: {v}");
            assert_eq!(v["step"], 1, "{a} then {b}");
        }
        // The first judgment's retry is recorded once, not refused as out of turn.
        let body = json!({ "step": 1, "verdict": "better", "features": vec![a; 25] });
        let (status, v) = post_demo(&app, &id, &secret, body).await;
        assert_eq!(status, StatusCode::OK, "{a}: {v}");
    }
}

fn schema_max(pointer: &str) -> (f64, f64) {
    let doc: Value = serde_json::from_str(ibps_web::OPENAPI).unwrap();
    let s = doc.pointer(pointer).unwrap();
    (
        s["minimum"].as_f64().unwrap_or(f64::NEG_INFINITY),
        s["maximum"].as_f64().unwrap_or(f64::INFINITY),
    )
}

#[test]
fn a_stored_session_that_cannot_be_rebuilt_is_listed_damaged_and_undo_repairs_it() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("teach.db");
    let rt = tokio::runtime::Runtime::new().unwrap();
    let (broken, gap, before) = rt.block_on(async {
        let app = app(AppState::new(Store::open(&db).unwrap(), Config::default()).unwrap());
        let mut ids = Vec::new();
        for seed in [41, 42] {
            let (id, secret) = started(&app, seed).await;
            for (step, verdict) in [(1, "better"), (2, "worse")] {
                let body = json!({ "step": step, "verdict": verdict });
                let (status, v) = post_demo(&app, &id, &secret, body).await;
                assert_eq!(status, StatusCode::OK, "{v}");
            }
            ids.push((id, secret));
        }
        let (_, v) = send(
            &app,
            request(
                "GET",
                &format!("/api/sessions/{}", ids[0].0),
                None,
                Some(&ids[0].1),
                None,
            ),
        )
        .await;
        (ids[0].clone(), ids[1].clone(), v)
    });
    {
        // As an older server stored them: a judgment on overflowing features, and a lost row.
        let conn = rusqlite::Connection::open(&db).unwrap();
        let huge: Vec<u8> = [f64::MAX; 25]
            .iter()
            .flat_map(|x| x.to_le_bytes())
            .collect();
        conn.execute(
            "INSERT INTO demonstrations (session_id, step, features, verdict, recorded_ms) VALUES (?1, 3, ?2, 'better', 0)",
            rusqlite::params![broken.0, huge],
        )
        .unwrap();
        conn.execute(
            "DELETE FROM demonstrations WHERE session_id = ?1 AND step = 1",
            [&gap.0],
        )
        .unwrap();
    }
    rt.block_on(async {
        let app = app(AppState::new(Store::open(&db).unwrap(), Config::default()).unwrap());
        let get = |id: String, secret: String| {
            let app = app.clone();
            async move {
                send(
                    &app,
                    request(
                        "GET",
                        &format!("/api/sessions/{id}"),
                        None,
                        Some(&secret),
                        None,
                    ),
                )
                .await
            }
        };
        let listed = |app: axum::Router| async move {
            let (_, list) = send(&app, request("GET", "/api/sessions", None, None, None)).await;
            list.as_array()
                .unwrap()
                .iter()
                .map(|s| {
                    (
                        s["id"].as_str().unwrap().to_string(),
                        s["damaged"].as_bool().unwrap(),
                    )
                })
                .collect::<Vec<_>>()
        };
        for (id, secret) in [&broken, &gap] {
            let (status, v) = get(id.clone(), secret.clone()).await;
            assert_error(status, &v, StatusCode::INTERNAL_SERVER_ERROR, "damaged");
        }
        assert_eq!(
            listed(app.clone()).await,
            [(broken.0.clone(), true), (gap.0.clone(), true)]
        );
        // A verdict on a damaged session is refused without touching its rows.
        let (status, v) = post_demo(
            &app,
            &gap.0,
            &gap.1,
            json!({ "step": 2, "verdict": "better" }),
        )
        .await;
        assert_error(status, &v, StatusCode::INTERNAL_SERVER_ERROR, "damaged");
        // Undo of anything but the last stored judgment is refused; of it, repairs the session.
        let (status, v) = undo(&app, &broken.0, &broken.1, 2).await;
        assert_error(status, &v, StatusCode::CONFLICT, "demonstration 3");
        let (status, v) = undo(&app, &broken.0, &broken.1, 3).await;
        assert_eq!(status, StatusCode::OK, "{v}");
        assert_eq!(v["undone"], 3);
        assert_eq!(v["session"]["step"], 3);
        assert_eq!(v["session"]["next"]["states"], before["next"]["states"]);
        assert_eq!(
            v["session"]["belief"]["posterior_mean"],
            before["belief"]["posterior_mean"]
        );
        // The session with a lost row: undo down to the gap, then it goes on.
        let (status, v) = undo(&app, &gap.0, &gap.1, 2).await;
        assert_eq!(status, StatusCode::OK, "{v}");
        assert_eq!(v["session"]["step"], 1);
        let (status, v) = post_demo(
            &app,
            &gap.0,
            &gap.1,
            json!({ "step": 1, "verdict": "worse" }),
        )
        .await;
        assert_eq!(status, StatusCode::OK, "{v}");
        assert_eq!(
            listed(app.clone()).await,
            [(broken.0.clone(), false), (gap.0.clone(), false)]
        );
    });
}

#[tokio::test(flavor = "multi_thread")]
async fn deleting_a_session_while_its_verdict_is_computed_answers_404() {
    // A session whose judgments take a while (many particles, rejuvenated on each judgment).
    let app = test_app(Config::default());
    let body = json!({
        "settings": { "particles": 20000, "thin": 50, "restarts": 10, "horizon": 50, "ess_ratio": 1.001 },
        "seed": 5
    })
    .to_string();
    let (status, v) = send(
        &app,
        request("POST", "/api/sessions", Some(&body), None, None),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{v}");
    let (id, secret) = (
        v["id"].as_str().unwrap().to_string(),
        v["secret"].as_str().unwrap().to_string(),
    );
    let (status, v) = post_demo(&app, &id, &secret, json!({ "step": 0 })).await;
    assert_eq!(status, StatusCode::OK, "{v}");
    let verdict = {
        let (app, id, secret) = (app.clone(), id.clone(), secret.clone());
        tokio::spawn(async move {
            post_demo(
                &app,
                &id,
                &secret,
                json!({ "step": 1, "verdict": "better" }),
            )
            .await
        })
    };
    // The deletion waits for nothing: it lands while the verdict is computed, or after it.
    tokio::task::yield_now().await;
    let (status, v) = send(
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
    assert_eq!(status, StatusCode::NO_CONTENT, "{v}");
    // Whether it was deleted before the verdict was read or while it was computed, the verdict
    // finds no session: a 404, never a 500 from the database.
    let (status, v) = verdict.await.unwrap();
    assert_error(status, &v, StatusCode::NOT_FOUND, "no session");
}

#[tokio::test]
async fn a_policy_search_beyond_the_budget_or_the_compute_bound_is_refused_at_creation() {
    let app = test_app(Config::default());
    // Within each cap, but one selection would score 100,000 particles on up to 10,000 policies.
    let body =
        json!({ "settings": { "particles": 100000, "restarts": 500, "thin": 1 } }).to_string();
    let (status, v) = send(
        &app,
        request("POST", "/api/sessions", Some(&body), None, None),
    )
    .await;
    assert_error(
        status,
        &v,
        StatusCode::UNPROCESSABLE_ENTITY,
        "particles * restarts * k_max",
    );
    // Within the compute bound, but its policy search alone needs more than a small budget.
    let small = test_app(Config {
        budget: Budget {
            max_bytes: 100 << 20,
            ..Budget::default()
        },
        ..Config::default()
    });
    let body = json!({ "settings": { "particles": 20000, "restarts": 50, "thin": 1 } }).to_string();
    let (status, v) = send(
        &small,
        request("POST", "/api/sessions", Some(&body), None, None),
    )
    .await;
    assert_error(status, &v, StatusCode::UNPROCESSABLE_ENTITY, "budget");
}

#[test]
fn rebuilding_a_session_does_not_hold_the_stores_lock() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("teach.db");
    let rt = tokio::runtime::Runtime::new().unwrap();
    let (id, _) = rt.block_on(async {
        let app = app(AppState::new(Store::open(&db).unwrap(), Config::default()).unwrap());
        started(&app, 51).await
    });
    // A restarted server: nothing is live. While another request holds the store (a write, the
    // listing), the session is rebuilt from the read-only connection.
    let state = AppState::new(Store::open(&db).unwrap(), Config::default()).unwrap();
    let held = state.store().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::scope(|scope| {
        let state = &state;
        let id = &id;
        scope.spawn(move || {
            let cell = state.session(id).unwrap();
            let step = state.lock(id, &cell).map(|s| s.step());
            tx.send(step.unwrap()).unwrap();
        });
        // A guard against a hang, not a measured time: the rebuild takes milliseconds.
        let step = rx
            .recv_timeout(std::time::Duration::from_secs(60))
            .expect("the rebuild waited for the store's lock");
        assert_eq!(step, 1);
        drop(held);
    });
}
