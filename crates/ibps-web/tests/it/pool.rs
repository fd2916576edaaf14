//! Pool sessions through the API: the robot's whole loop (create, ask, verdict, append, best),
//! restoring after a restart, undo, and the refusals of bad pools and bad batches.

use axum::http::StatusCode;
use ibps_web::limits::Budget;
use ibps_web::{AppState, Config, app, store::Store};
use serde_json::{Value, json};

use crate::common::*;

/// A pool of `n` candidates in D = 3, with ids, media of both kinds and feature names.
pub fn pool_doc(n: usize) -> Value {
    let features: Vec<Value> = (0..n)
        .map(|c| {
            let x = c as f64 / n as f64;
            json!([x, 1.0 - x, ((c * 7) % 5) as f64 / 5.0])
        })
        .collect();
    let ids: Vec<String> = (0..n).map(|c| format!("run-{c}")).collect();
    let media: Vec<Value> = (0..n)
        .map(|c| {
            if c % 2 == 0 {
                json!(format!("clips/{c}.mp4"))
            } else {
                json!([[0.0, 0.0], [c as f64, 1.0]])
            }
        })
        .collect();
    json!({
        "format": "ibps-pool/1",
        "features": features,
        "ids": ids,
        "media": media,
        "feature_names": ["height", "speed", "energy"],
    })
}

fn create_body(pool: Value, seed: u64) -> String {
    json!({
        "environment": { "kind": "pool", "pool": pool },
        "settings": { "particles": 300, "thin": 5, "restarts": 5 },
        "seed": seed,
    })
    .to_string()
}

pub async fn create_pool(app: &axum::Router, pool: Value, seed: u64) -> (String, String, Value) {
    let (status, v) = send(
        app,
        request(
            "POST",
            "/api/sessions",
            Some(&create_body(pool, seed)),
            None,
            None,
        ),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{v}");
    (
        v["id"].as_str().unwrap().to_string(),
        v["secret"].as_str().unwrap().to_string(),
        v["session"].clone(),
    )
}

async fn get(app: &axum::Router, uri: &str, secret: &str) -> Value {
    let (status, v) = send(app, request("GET", uri, None, Some(secret), None)).await;
    assert_eq!(status, StatusCode::OK, "{uri}: {v}");
    v
}

async fn post(app: &axum::Router, uri: &str, secret: &str, body: Value) -> (StatusCode, Value) {
    send(
        app,
        request("POST", uri, Some(&body.to_string()), Some(secret), None),
    )
    .await
}

fn assert_error(status: StatusCode, v: &Value, want: StatusCode, needles: &[&str]) {
    assert_eq!(status, want, "{v}");
    let msg = v["error"]
        .as_str()
        .unwrap_or_else(|| panic!("no error message in {v}"));
    for needle in needles {
        assert!(msg.contains(needle), "message `{msg}` lacks `{needle}`");
    }
}

#[tokio::test]
async fn a_robot_teaches_over_a_pool_and_a_restarted_server_asks_the_identical_next_question() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("pool.db");
    let state = || AppState::new(Store::open(&db).unwrap(), Config::default()).unwrap();
    let app = app(state());
    let (id, secret, view) = create_pool(&app, pool_doc(40), 11).await;
    assert_eq!(view["environment"], "pool");
    assert_eq!(view["n_candidates"], 40);
    assert_eq!(view["dim"], 3);
    assert_eq!(view["feature_names"], json!(["height", "speed", "energy"]));
    let base = format!("/api/sessions/{id}");

    // Ask: the first candidate, with its id, media and features; no verdict on step 0.
    let next = get(&app, &format!("{base}/next"), &secret).await;
    assert_eq!(next["step"], 0);
    assert_eq!(next["needs_verdict"], false);
    let c = next["candidate"]["index"].as_u64().unwrap() as usize;
    assert_eq!(next["candidate"]["id"], format!("run-{c}"));
    assert!(next["candidate"]["media"].is_string() || next["candidate"]["media"].is_array());
    assert_eq!(next["candidate"]["features"].as_array().unwrap().len(), 3);
    let (status, r) = post_demo(&app, &id, &secret, json!({ "step": 0 })).await;
    assert_eq!(status, StatusCode::OK, "{r}");
    assert_eq!(r["session"]["best"]["candidate"]["index"], c);

    // Verdicts: the server's proposal, a candidate the robot chose itself, a behaviour outside
    // the pool by its features, and a "can't tell".
    let (status, r) = post_demo(
        &app,
        &id,
        &secret,
        json!({ "step": 1, "verdict": "better" }),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{r}");
    assert_eq!(r["session"]["belief"]["n_judgments"], 1);
    let (status, r) = post_demo(
        &app,
        &id,
        &secret,
        json!({ "step": 2, "verdict": "worse", "candidate": 39, "idempotency_key": "k2" }),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{r}");
    let (status, r) = post_demo(
        &app,
        &id,
        &secret,
        json!({ "step": 2, "verdict": "worse", "candidate": 39, "idempotency_key": "k2" }),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{r}");
    assert_eq!(r["recorded"]["duplicate"], true);
    let (status, r) = post_demo(
        &app,
        &id,
        &secret,
        json!({ "step": 3, "verdict": "better", "features": [0.9, 0.9, 0.1] }),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{r}");
    let (status, r) = post_demo(
        &app,
        &id,
        &secret,
        json!({ "step": 4, "verdict": "cant_tell" }),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{r}");
    assert_eq!(r["session"]["belief"]["n_cant_tell"], 1);

    // Append: the next question considers the new candidates.
    let (status, r) = post(
        &app,
        &format!("{base}/candidates"),
        &secret,
        json!({
            "features": [[1.0, 1.0, 0.0], [0.5, 0.5, 0.5]],
            "ids": ["new-0", "new-1"],
            "media": ["clips/new-0.gif", [[0.0, 1.0]]],
        }),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{r}");
    assert_eq!(r["first"], 40);
    assert_eq!(r["n_candidates"], 42);
    assert_eq!(r["session"]["n_candidates"], 42);

    // The answer and the belief: one weight per feature, named.
    let best = get(&app, &format!("{base}/best"), &secret).await;
    assert_eq!(best["step"], 5);
    assert_eq!(best["posterior_mean"].as_array().unwrap().len(), 3);
    assert_eq!(best["feature_names"], json!(["height", "speed", "energy"]));
    let w: Vec<f64> = best["posterior_mean"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let u: Vec<f64> = best["candidate"]["features"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let eu: f64 = w.iter().zip(&u).map(|(a, b)| a * b).sum();
    assert!((eu - best["expected_utility"].as_f64().unwrap()).abs() < 1e-12);
    let session = get(&app, &base, &secret).await;
    assert_eq!(session["belief"]["posterior_mean"], best["posterior_mean"]);
    assert_eq!(session["belief"]["best"], best["candidate"]);
    let before = get(&app, &format!("{base}/next"), &secret).await;
    assert_eq!(before["step"], 5);

    // A restarted server (a fresh state on the same database) asks the identical question.
    drop(app);
    let app = ibps_web::app(state());
    let after = get(&app, &format!("{base}/next"), &secret).await;
    assert_eq!(after["candidate"], before["candidate"]);
    assert_eq!(get(&app, &format!("{base}/best"), &secret).await, best);
    let restored = get(&app, &base, &secret).await;
    assert_eq!(
        restored["belief"]["posterior_mean"],
        session["belief"]["posterior_mean"]
    );
    assert_eq!(restored["n_candidates"], 42);

    // Undo returns to the learner before the "can't tell": the same question as then.
    let (status, r) = undo(&app, &id, &secret, 4).await;
    assert_eq!(status, StatusCode::OK, "{r}");
    assert_eq!(r["session"]["step"], 4);
    assert_eq!(r["session"]["belief"]["n_cant_tell"], 0);

    // The export names the candidates and carries the appended ones.
    let export = get(&app, &format!("{base}/export"), &secret).await;
    assert_eq!(export["environment"]["kind"], "pool");
    assert_eq!(export["demonstrations"][2]["candidate"], 39);
    assert_eq!(export["demonstrations"][3]["candidate"], Value::Null);
    assert_eq!(
        export["appended_candidates"][0]["ids"],
        json!(["new-0", "new-1"])
    );
    let (status, csv) = send(
        &app,
        request(
            "GET",
            &format!("{base}/export?format=csv"),
            None,
            Some(&secret),
            None,
        ),
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    assert!(csv.as_str().unwrap().starts_with(
        "step,verdict,shown_ms,recorded_ms,idempotency_key,candidate,features,choice\n"
    ));
}

#[tokio::test]
async fn bad_pool_documents_are_refused_with_the_place_named() {
    let app = test_app(Config::default());
    let doc = |features: Value| json!({ "format": "ibps-pool/1", "features": features });
    let wide: Vec<f64> = vec![0.5; ibps::pool::MAX_DIM + 1];
    let cases: Vec<(Value, &[&str])> = vec![
        (
            doc(json!([[0.0, 1.0], [1.0]])),
            &["features[1]", "same length"],
        ),
        (doc(json!([[0.0, 1e300]])), &["features[0][1]", "too large"]),
        (doc(json!([])), &["N = 0"]),
        (doc(json!([[]])), &["D = 0"]),
        (doc(json!([wide])), &["features[0]", "10000"]),
        (
            json!({ "format": "ibps-pool/2", "features": [[1.0]] }),
            &["format", "ibps-pool/1"],
        ),
        (
            json!({ "format": "ibps-pool/1", "features": [[1.0], [2.0]], "ids": ["a", "a"] }),
            &["ids[1]", "already"],
        ),
        (
            json!({ "format": "ibps-pool/1", "features": [[1.0], [2.0]], "media": ["x.gif"] }),
            &["media", "1 media for 2"],
        ),
        (
            json!({ "format": "ibps-pool/1", "features": [[1.0, 2.0]], "feature_names": ["a"] }),
            &["feature_names"],
        ),
        (
            json!({ "format": "ibps-pool/1", "features": [[1.0]], "colour": 1 }),
            &["colour"],
        ),
        (json!({ "format": "ibps-pool/1" }), &["features"]),
    ];
    for (pool, needles) in cases {
        let (status, v) = send(
            &app,
            request(
                "POST",
                "/api/sessions",
                Some(&create_body(pool.clone(), 1)),
                None,
                None,
            ),
        )
        .await;
        assert_error(status, &v, StatusCode::UNPROCESSABLE_ENTITY, needles);
    }
    // A number JSON cannot hold as an f64 is a client's error too.
    let body =
        r#"{"environment":{"kind":"pool","pool":{"format":"ibps-pool/1","features":[[1e400]]}}}"#;
    let (status, v) = send(
        &app,
        request("POST", "/api/sessions", Some(body), None, None),
    )
    .await;
    assert!(status.is_client_error(), "{status} {v}");
    // Nothing was stored.
    let (_, list) = send(&app, request("GET", "/api/sessions", None, None, None)).await;
    assert_eq!(list, json!([]));
}

#[tokio::test]
async fn a_pool_session_respects_the_memory_budget_the_limits_and_the_body_size() {
    let small = Config {
        budget: Budget {
            max_live: 8,
            max_bytes: 4 << 20,
        },
        ..Config::default()
    };
    let app = test_app(small);
    // 20,000 candidates x D = 10: its three copies alone are 4.8 MB, above a 4 MiB budget.
    let rows: Vec<Vec<f64>> = (0..20_000)
        .map(|c| vec![(c % 7) as f64 / 7.0; 10])
        .collect();
    let doc = json!({ "format": "ibps-pool/1", "features": rows });
    let (status, v) = send(
        &app,
        request(
            "POST",
            "/api/sessions",
            Some(&create_body(doc, 1)),
            None,
            None,
        ),
    )
    .await;
    assert_error(
        status,
        &v,
        StatusCode::UNPROCESSABLE_ENTITY,
        &["memory", "budget"],
    );

    // Appending past the budget is refused, and the session goes on unchanged.
    let (id, secret, _) = create_pool(&app, pool_doc(10), 2).await;
    let rows: Vec<Vec<f64>> = (0..200_000).map(|_| vec![0.5, 0.5, 0.5]).collect();
    let (status, v) = post(
        &app,
        &format!("/api/sessions/{id}/candidates"),
        &secret,
        json!({ "features": rows, "ids": vec!["x"; 200_000], "media": vec!["m"; 200_000] }),
    )
    .await;
    assert_error(status, &v, StatusCode::UNPROCESSABLE_ENTITY, &["memory"]);
    let v = get(&app, &format!("/api/sessions/{id}"), &secret).await;
    assert_eq!(v["n_candidates"], 10);

    // The selection's work over the pool is bounded.
    let limited = Config {
        limits: ibps_web::limits::Limits {
            max_pool_work: 1000,
            ..Default::default()
        },
        ..Config::default()
    };
    let app = test_app(limited);
    let (status, v) = send(
        &app,
        request(
            "POST",
            "/api/sessions",
            Some(&create_body(pool_doc(100), 1)),
            None,
            None,
        ),
    )
    .await;
    assert_error(
        status,
        &v,
        StatusCode::UNPROCESSABLE_ENTITY,
        &["restarts * k_max * N * D", "100 candidates"],
    );

    // The body size limit holds for pools as for every request.
    let tiny = Config {
        max_body: 1000,
        ..Config::default()
    };
    let app = test_app(tiny);
    let (status, _) = send(
        &app,
        request(
            "POST",
            "/api/sessions",
            Some(&create_body(pool_doc(100), 1)),
            None,
            None,
        ),
    )
    .await;
    assert_eq!(status, StatusCode::PAYLOAD_TOO_LARGE);
}

#[tokio::test]
async fn bad_batches_and_routes_of_the_other_kind_are_refused() {
    let app = test_app(Config::default());
    let (id, secret, _) = create_pool(&app, pool_doc(10), 3).await;
    let uri = format!("/api/sessions/{id}/candidates");
    for (body, needles) in [
        (
            json!({ "features": [[0.1, 0.2]], "ids": ["a"], "media": ["m"] }),
            &["features[0]", "D = 3"][..],
        ),
        (
            json!({ "features": [[0.1, 0.2, 1e200]], "ids": ["a"], "media": ["m"] }),
            &["features[0][2]"][..],
        ),
        (json!({ "features": [] }), &["empty"][..]),
        (json!({ "features": [[0.1, 0.2, 0.3]] }), &["ids"][..]),
        (
            json!({ "features": [[0.1, 0.2, 0.3]], "ids": ["run-1"], "media": ["m"] }),
            &["run-1"][..],
        ),
        (
            json!({ "features": [[0.1, 0.2, 0.3]], "ids": ["a", "b"], "media": ["m"] }),
            &["`ids` has 2"][..],
        ),
    ] {
        let (status, v) = post(&app, &uri, &secret, body.clone()).await;
        assert_error(status, &v, StatusCode::UNPROCESSABLE_ENTITY, needles);
    }
    let v = get(&app, &format!("/api/sessions/{id}"), &secret).await;
    assert_eq!(v["n_candidates"], 10);
    // Verdicts that do not fit a pool.
    let (status, v) = post_demo(&app, &id, &secret, json!({ "step": 0, "states": [1, 2] })).await;
    assert_error(
        status,
        &v,
        StatusCode::UNPROCESSABLE_ENTITY,
        &["states", "pool"],
    );
    let (status, v) = post_demo(&app, &id, &secret, json!({ "step": 0, "candidate": 10 })).await;
    assert_error(
        status,
        &v,
        StatusCode::UNPROCESSABLE_ENTITY,
        &["candidate", "10"],
    );
    let (status, v) = post_demo(&app, &id, &secret, json!({ "step": 0, "features": [1.0] })).await;
    assert_error(status, &v, StatusCode::UNPROCESSABLE_ENTITY, &["D = 3"]);
    let (status, v) = post_demo(
        &app,
        &id,
        &secret,
        json!({ "step": 0, "features": [1.0, 1.0, 1.0], "candidate": 1 }),
    )
    .await;
    assert_error(status, &v, StatusCode::BAD_REQUEST, &["not both"]);
    // A pool has no policy; a model has no pool.
    let (status, v) = send(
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
    assert_error(status, &v, StatusCode::CONFLICT, &["pool", "/best"]);
    let (gid, gsecret, _) = create(&app, 4, None).await;
    let (status, v) = send(
        &app,
        request(
            "GET",
            &format!("/api/sessions/{gid}/best"),
            None,
            Some(&gsecret),
            None,
        ),
    )
    .await;
    assert_error(status, &v, StatusCode::CONFLICT, &["gridworld", "/policy"]);
    let (status, v) = post(
        &app,
        &format!("/api/sessions/{gid}/candidates"),
        &gsecret,
        json!({ "features": [[1.0]] }),
    )
    .await;
    assert_error(status, &v, StatusCode::CONFLICT, &["not over a pool"]);
    let (status, v) = post_demo(&app, &gid, &gsecret, json!({ "step": 0, "candidate": 1 })).await;
    assert_error(
        status,
        &v,
        StatusCode::UNPROCESSABLE_ENTITY,
        &["only pool sessions"],
    );
    // A wrong secret is refused on the new routes as on the others.
    let (status, _) = send(
        &app,
        request(
            "GET",
            &format!("/api/sessions/{id}/best"),
            None,
            Some("wrong"),
            None,
        ),
    )
    .await;
    assert_eq!(status, StatusCode::FORBIDDEN);
}

#[tokio::test]
async fn a_pool_session_evicted_and_rebuilt_asks_what_it_would_have_asked() {
    // One live session at a time: each request on the other session evicts this one.
    let config = Config {
        budget: Budget {
            max_live: 1,
            max_bytes: 2 << 30,
        },
        ..Config::default()
    };
    let dir = tempfile::tempdir().unwrap();
    let app = app(AppState::new(Store::open(dir.path().join("e.db")).unwrap(), config).unwrap());
    let (id, secret, _) = create_pool(&app, pool_doc(30), 9).await;
    let (other, other_secret, _) = create_pool(&app, pool_doc(5), 10).await;
    let mut shown = Vec::new();
    for step in 0..6 {
        let next = get(&app, &format!("/api/sessions/{id}/next"), &secret).await;
        // Evict it, then ask again: the rebuilt session asks the same.
        get(&app, &format!("/api/sessions/{other}"), &other_secret).await;
        let again = get(&app, &format!("/api/sessions/{id}/next"), &secret).await;
        assert_eq!(next["candidate"], again["candidate"], "step {step}");
        shown.push(next["candidate"]["index"].clone());
        let body = if step == 0 {
            json!({ "step": 0 })
        } else {
            json!({ "step": step, "verdict": if step % 2 == 0 { "better" } else { "worse" } })
        };
        let (status, r) = post_demo(&app, &id, &secret, body).await;
        assert_eq!(status, StatusCode::OK, "{r}");
        if step == 2 {
            let (status, r) = post(
                &app,
                &format!("/api/sessions/{id}/candidates"),
                &secret,
                json!({ "features": [[0.3, 0.3, 0.3]], "ids": ["late"], "media": [[[1.0, 2.0]]] }),
            )
            .await;
            assert_eq!(status, StatusCode::OK, "{r}");
        }
    }
    let export = get(&app, &format!("/api/sessions/{id}/export"), &secret).await;
    let told: Vec<Value> = export["demonstrations"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d["candidate"].clone())
        .collect();
    assert_eq!(told, shown);
}

/// The OpenAPI document's schema at `pointer`.
fn schema_at(pointer: &str) -> Value {
    let doc: Value = serde_json::from_str(ibps_web::OPENAPI).unwrap();
    doc.pointer(pointer)
        .unwrap_or_else(|| panic!("the document has no {pointer}"))
        .clone()
}

fn assert_documented(value: &Value, schema: &str) {
    let props = schema_at(&format!("/components/schemas/{schema}/properties"));
    for key in value.as_object().unwrap().keys() {
        assert!(
            props.get(key).is_some(),
            "`{key}` is served but not documented in {schema}"
        );
    }
}

#[tokio::test]
async fn the_documented_pool_schemas_are_what_the_server_serves_and_checks() {
    use ibps::pool::{MAX_DIM, MAX_MEDIA_POINTS, MAX_TEXT};
    let doc = "/components/schemas/PoolDocument/properties";
    assert_eq!(
        schema_at(&format!("{doc}/features/items/maxItems")),
        MAX_DIM
    );
    assert_eq!(
        schema_at(&format!("{doc}/features/items/items/maximum")),
        ibps::mdp::MAX_FEATURE
    );
    assert_eq!(schema_at(&format!("{doc}/ids/items/maxLength")), MAX_TEXT);
    assert_eq!(
        schema_at("/components/schemas/Media/oneOf/0/maxLength"),
        MAX_TEXT
    );
    assert_eq!(
        schema_at("/components/schemas/Media/oneOf/1/maxItems"),
        MAX_MEDIA_POINTS
    );
    assert_eq!(
        schema_at("/components/schemas/Candidates/properties/features/items/maxItems"),
        MAX_DIM
    );
    assert_eq!(
        schema_at("/components/schemas/Posted/properties/candidate/minimum"),
        0
    );
    let app = test_app(Config::default());
    let (id, secret, view) = create_pool(&app, pool_doc(12), 5).await;
    assert_documented(&view, "PoolSession");
    assert_documented(&view["next"], "PoolNext");
    assert_documented(&view["next"]["candidate"], "Candidate");
    assert_documented(&view["belief"], "PoolBelief");
    let best = get(&app, &format!("/api/sessions/{id}/best"), &secret).await;
    assert_documented(&best, "BestCandidate");
    for (path, method) in [
        ("~1api~1sessions~1{id}~1best", "get"),
        ("~1api~1sessions~1{id}~1candidates", "post"),
    ] {
        let op = schema_at(&format!("/paths/{path}/{method}"));
        assert!(op["responses"].get("409").is_some(), "{path}");
        assert!(op["responses"].get("404").is_some(), "{path}");
    }
}
