//! The choice of the best of several through the API: asking for K demonstrations at once,
//! posting the choice, undoing it whole, restoring it exactly from the store, and the refusals
//! of choices that do not fit.

use axum::http::StatusCode;
use ibps_web::{AppState, Config, app, store::Store};
use serde_json::{Value, json};

use crate::common::*;

async fn get(app: &axum::Router, uri: &str, secret: &str) -> (StatusCode, Value) {
    send(app, request("GET", uri, None, Some(secret), None)).await
}

async fn post(app: &axum::Router, uri: &str, secret: &str, body: Value) -> (StatusCode, Value) {
    send(
        app,
        request("POST", uri, Some(&body.to_string()), Some(secret), None),
    )
    .await
}

fn assert_error(status: StatusCode, v: &Value, want: StatusCode, needle: &str) {
    assert_eq!(status, want, "{v}");
    let msg = v["error"]
        .as_str()
        .unwrap_or_else(|| panic!("no error message in {v}"));
    assert!(msg.contains(needle), "message `{msg}` lacks `{needle}`");
}

/// The view without what depends on the clock.
fn timeless(mut v: Value) -> Value {
    v["next"]["shown_ms"] = json!(0);
    v["next"]["select_ms"] = json!(0);
    v["belief"]["update_ms"] = json!(0);
    v
}

fn timeless_set(mut v: Value) -> Value {
    v["shown_ms"] = json!(0);
    v["select_ms"] = json!(0);
    v
}

#[tokio::test]
async fn a_choice_of_three_is_told_undone_whole_and_restored_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("choice.db");
    let state = || AppState::new(Store::open(&db).unwrap(), Config::default()).unwrap();
    let app = app(state());
    let (id, secret, _) = create(&app, 21, None).await;
    let base = format!("/api/sessions/{id}");
    post_demo(&app, &id, &secret, json!({ "step": 0 })).await;
    let (_, after_baseline) = get(&app, &base, &secret).await;

    let (status, set) = get(&app, &format!("{base}/choice?k=3"), &secret).await;
    assert_eq!(status, StatusCode::OK, "{set}");
    assert_eq!(set["step"], 1);
    assert_eq!(set["k"], 3);
    let shown = set["demonstrations"].as_array().unwrap();
    assert_eq!(
        shown.len(),
        3,
        "the grid world has three behaviours worth showing"
    );
    for (j, d) in shown.iter().enumerate() {
        assert_eq!(d["index"], j);
        assert_eq!(d["behaviour"]["kind"], "policy");
        assert_eq!(d["states"].as_array().unwrap().len(), 50);
    }
    assert_ne!(shown[0]["states"], shown[1]["states"]);
    // Asked again, the same set.
    let (_, again) = get(&app, &format!("{base}/choice?k=3"), &secret).await;
    assert_eq!(again, set);

    let (status, r) = post(
        &app,
        &format!("{base}/choice"),
        &secret,
        json!({ "step": 1, "k": 3, "choice": 1 }),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{r}");
    let rec = &r["recorded"];
    assert_eq!(rec["step"], 1);
    assert_eq!(rec["k"], 3);
    assert_eq!(rec["choice"], 1);
    assert_eq!(rec["duplicate"], false);
    // Rank breaking: the chosen one is better than the best so far, the others worse than it.
    assert_eq!(
        rec["tells"],
        json!([
            { "step": 1, "shown": 1, "verdict": "better" },
            { "step": 2, "shown": 0, "verdict": "worse" },
            { "step": 3, "shown": 2, "verdict": "worse" },
        ])
    );
    let after_one = r["session"].clone();
    assert_eq!(after_one["step"], 4);
    assert_eq!(after_one["belief"]["n_judgments"], 3);
    assert_eq!(after_one["best"]["step"], 1);
    assert_eq!(after_one["best"]["states"], shown[1]["states"]);
    assert_eq!(after_one["last"]["step"], 3);
    assert_eq!(
        after_one["last"]["choice"],
        json!({ "step": 1, "k": 3, "choice": 1 })
    );
    assert_ne!(
        after_one["belief"]["posterior_mean"],
        after_baseline["belief"]["posterior_mean"]
    );

    // A second choice: the best so far stays best.
    let (_, set2) = get(&app, &format!("{base}/choice?k=3"), &secret).await;
    assert_eq!(set2["step"], 4);
    let (status, r2) = post(
        &app,
        &format!("{base}/choice"),
        &secret,
        json!({ "step": 4, "k": 3, "choice": "kept" }),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{r2}");
    let n2 = r2["recorded"]["k"].as_u64().unwrap() as usize;
    let last = 3 + n2;
    assert_eq!(r2["session"]["step"], last + 1);
    assert_eq!(r2["session"]["best"]["step"], 1);
    let after_two = r2["session"].clone();
    let (_, set3) = get(&app, &format!("{base}/choice?k=3"), &secret).await;

    // Restarted from the store: the same posterior, the same next demonstrations.
    drop(app);
    let app = ibps_web::app(state());
    let (status, restored) = get(&app, &base, &secret).await;
    assert_eq!(status, StatusCode::OK, "{restored}");
    assert_eq!(timeless(restored.clone()), timeless(after_two.clone()));
    assert_eq!(
        restored["belief"]["posterior_mean"],
        after_two["belief"]["posterior_mean"]
    );
    let (_, set3_again) = get(&app, &format!("{base}/choice?k=3"), &secret).await;
    assert_eq!(timeless_set(set3_again), timeless_set(set3));

    // The export says which demonstrations were shown together.
    let (_, export) = get(&app, &format!("{base}/export"), &secret).await;
    let demos = export["demonstrations"].as_array().unwrap();
    assert_eq!(demos.len(), last + 1);
    assert!(demos[0].get("choice").is_none());
    assert_eq!(
        demos[2]["choice"],
        json!({ "first": 1, "k": 3, "shown": 0, "choice": 1 })
    );

    let (_, csv) = get(&app, &format!("{base}/export?format=csv"), &secret).await;
    let lines: Vec<&str> = csv.as_str().unwrap().lines().collect();
    assert!(lines[0].ends_with(",features,choice"), "{}", lines[0]);
    assert!(
        lines[1].ends_with(','),
        "the baseline was shown alone: {}",
        lines[1]
    );
    assert!(
        lines[3].ends_with(",first=1 k=3 shown=0 choice=1"),
        "{}",
        lines[3]
    );

    // Undo removes the whole last choice; a second click on the same undo is refused.
    let (status, u) = undo(&app, &id, &secret, last).await;
    assert_eq!(status, StatusCode::OK, "{u}");
    assert_eq!(u["undone"], 4);
    assert_eq!(timeless(u["session"].clone()), timeless(after_one.clone()));
    let (status, v) = undo(&app, &id, &secret, last).await;
    assert_error(status, &v, StatusCode::CONFLICT, "undo out of turn");
    // ... and is durable: restarted again, the session is as after the first choice.
    drop(app);
    let app = ibps_web::app(state());
    let (_, restored) = get(&app, &base, &secret).await;
    assert_eq!(timeless(restored), timeless(after_one));
    // The choice after the undo is asked again, identically.
    let (_, set2_again) = get(&app, &format!("{base}/choice?k=3"), &secret).await;
    assert_eq!(timeless_set(set2_again), timeless_set(set2));
    // Undoing the first choice leaves the baseline alone.
    let (status, u) = undo(&app, &id, &secret, 3).await;
    assert_eq!(status, StatusCode::OK, "{u}");
    assert_eq!(u["undone"], 1);
    assert_eq!(timeless(u["session"].clone()), timeless(after_baseline));
}

#[tokio::test]
async fn a_choice_of_one_is_a_verdict() {
    let app = test_app(Config::default());
    let (id, secret, _) = create(&app, 22, None).await;
    let base = format!("/api/sessions/{id}");
    post_demo(&app, &id, &secret, json!({ "step": 0 })).await;
    let (_, view) = get(&app, &base, &secret).await;
    let (_, set) = get(&app, &format!("{base}/choice?k=1"), &secret).await;
    assert_eq!(
        set["demonstrations"][0]["behaviour"],
        view["next"]["behaviour"]
    );
    let (status, r) = post(
        &app,
        &format!("{base}/choice"),
        &secret,
        json!({ "step": 1, "k": 1, "choice": 0 }),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{r}");
    assert_eq!(
        r["recorded"]["tells"],
        json!([{ "step": 1, "shown": 0, "verdict": "better" }])
    );
    let b = test_app(Config::default());
    let (bid, bsecret, _) = create(&b, 22, None).await;
    post_demo(&b, &bid, &bsecret, json!({ "step": 0 })).await;
    let (_, rb) = post_demo(
        &b,
        &bid,
        &bsecret,
        json!({ "step": 1, "states": set["demonstrations"][0]["states"], "verdict": "better" }),
    )
    .await;
    assert_eq!(
        r["session"]["belief"]["posterior_mean"],
        rb["session"]["belief"]["posterior_mean"]
    );
}

#[tokio::test]
async fn a_robot_posts_its_own_demonstrations_and_a_key_records_once() {
    let app = test_app(Config::default());
    let (id, secret, _) = create(&app, 23, None).await;
    let uri = format!("/api/sessions/{id}/choice");
    post_demo(&app, &id, &secret, json!({ "step": 0 })).await;
    let body = json!({
        "step": 1,
        "choice": "cant_tell",
        "demonstrations": [{ "states": [12, 13, 14] }, { "features": vec![0.04; 25] }],
        "idempotency_key": "c-1",
    });
    let (status, r) = post(&app, &uri, &secret, body.clone()).await;
    assert_eq!(status, StatusCode::OK, "{r}");
    assert_eq!(r["recorded"]["k"], 2);
    assert_eq!(r["session"]["step"], 3);
    assert_eq!(r["session"]["belief"]["n_cant_tell"], 2);
    let (status, again) = post(&app, &uri, &secret, body.clone()).await;
    assert_eq!(status, StatusCode::OK, "{again}");
    assert_eq!(again["recorded"]["duplicate"], true);
    assert_eq!(again["recorded"]["tells"], r["recorded"]["tells"]);
    assert_eq!(again["session"]["step"], 3);
    let mut other = body;
    other["choice"] = json!("kept");
    let (status, v) = post(&app, &uri, &secret, other).await;
    assert_error(status, &v, StatusCode::CONFLICT, "already used");
}

#[tokio::test]
async fn bad_choices_get_4xx_with_clear_messages() {
    let app = test_app(Config::default());
    let (id, secret, _) = create(&app, 24, None).await;
    let base = format!("/api/sessions/{id}");
    let uri = format!("{base}/choice");
    // Before any demonstration there is no best so far to choose against.
    let (status, v) = get(&app, &format!("{uri}?k=2"), &secret).await;
    assert_error(status, &v, StatusCode::CONFLICT, "no demonstration yet");
    let (status, v) = post(
        &app,
        &uri,
        &secret,
        json!({ "step": 0, "k": 2, "choice": 0 }),
    )
    .await;
    assert_error(
        status,
        &v,
        StatusCode::CONFLICT,
        "post the first one (step 0) alone",
    );
    post_demo(&app, &id, &secret, json!({ "step": 0 })).await;

    for (query, want, needle) in [
        (
            "?k=9",
            StatusCode::UNPROCESSABLE_ENTITY,
            "1 to 8 new demonstrations",
        ),
        ("?k=0", StatusCode::UNPROCESSABLE_ENTITY, "`k` = 0"),
        ("", StatusCode::BAD_REQUEST, "give `k`"),
        ("?k=two", StatusCode::BAD_REQUEST, "not a whole number"),
        (
            "?k=2&n=3",
            StatusCode::BAD_REQUEST,
            "unknown query parameter `n`",
        ),
    ] {
        let (status, v) = get(&app, &format!("{uri}{query}"), &secret).await;
        assert_error(status, &v, want, needle);
    }
    let horizon_states: Vec<usize> = vec![12; 51];
    for (body, want, needle) in [
        (
            json!({ "step": 1, "k": 3, "choice": 3 }),
            StatusCode::UNPROCESSABLE_ENTITY,
            "`choice` = 3 is out of range: 3 new demonstrations were shown, so it is 0 to 2",
        ),
        (
            json!({ "step": 1, "k": 9, "choice": 0 }),
            StatusCode::UNPROCESSABLE_ENTITY,
            "`k` = 9",
        ),
        (
            json!({ "step": 1, "choice": 0 }),
            StatusCode::BAD_REQUEST,
            "give `k`",
        ),
        (
            json!({ "step": 1, "k": 2, "choice": -1 }),
            StatusCode::UNPROCESSABLE_ENTITY,
            "0 or more",
        ),
        (
            json!({ "step": 1, "k": 2, "choice": "best" }),
            StatusCode::UNPROCESSABLE_ENTITY,
            "unknown choice `best`",
        ),
        (
            json!({ "step": 2, "k": 2, "choice": 0 }),
            StatusCode::CONFLICT,
            "choice out of turn",
        ),
        (
            json!({ "step": 1, "k": 3, "choice": 0, "demonstrations": [{ "states": [1] }] }),
            StatusCode::BAD_REQUEST,
            "`k` = 3, but 1 demonstrations were posted",
        ),
        (
            json!({ "step": 1, "choice": 0, "demonstrations": [{ "states": [1] }, { "states": [25] }] }),
            StatusCode::UNPROCESSABLE_ENTITY,
            "demonstrations[1].states[0] = 25 is out of range",
        ),
        (
            json!({ "step": 1, "choice": 0, "demonstrations": [{ "states": horizon_states }] }),
            StatusCode::UNPROCESSABLE_ENTITY,
            "more than this session's horizon",
        ),
        (
            json!({ "step": 1, "choice": 0, "demonstrations": [{ "features": [0.0] }] }),
            StatusCode::UNPROCESSABLE_ENTITY,
            "in `demonstrations[0]`: `features` has 1 numbers",
        ),
        (
            json!({ "step": 1, "choice": 0, "demonstrations": [{}] }),
            StatusCode::BAD_REQUEST,
            "give `demonstrations[0].states` or `demonstrations[0].features`",
        ),
        (
            json!({ "step": 1, "choice": 0, "demonstrations": [] }),
            StatusCode::UNPROCESSABLE_ENTITY,
            "0 new demonstrations posted",
        ),
        (
            json!({ "step": 1, "choice": 0, "demonstrations": vec![json!({ "states": [1] }); 9] }),
            StatusCode::UNPROCESSABLE_ENTITY,
            "9 new demonstrations posted",
        ),
        (
            json!({ "step": 1, "choice": 0, "candidates": [0, 1] }),
            StatusCode::UNPROCESSABLE_ENTITY,
            "only pool sessions have candidates",
        ),
        (
            json!({ "step": 1, "k": 2, "choice": 0, "verdict": "better" }),
            StatusCode::UNPROCESSABLE_ENTITY,
            "unknown field `verdict`",
        ),
        (
            json!({ "step": 1, "k": 2, "choice": 0, "idempotency_key": "" }),
            StatusCode::BAD_REQUEST,
            "idempotency_key",
        ),
    ] {
        let (status, v) = post(&app, &uri, &secret, body.clone()).await;
        assert_error(status, &v, want, needle);
    }
    // Nothing was recorded.
    let (_, v) = get(&app, &base, &secret).await;
    assert_eq!(v["step"], 1);
}

#[tokio::test]
async fn a_pool_session_chooses_among_candidates_and_restores_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("pool-choice.db");
    let state = || AppState::new(Store::open(&db).unwrap(), Config::default()).unwrap();
    let app = app(state());
    let (id, secret, _) = crate::pool::create_pool(&app, crate::pool::pool_doc(30), 25).await;
    let base = format!("/api/sessions/{id}");
    post_demo(&app, &id, &secret, json!({ "step": 0 })).await;
    let (status, set) = get(&app, &format!("{base}/choice?k=3"), &secret).await;
    assert_eq!(status, StatusCode::OK, "{set}");
    let candidates: Vec<u64> = set["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["index"].as_u64().unwrap())
        .collect();
    assert_eq!(candidates.len(), 3);
    assert!(set["candidates"][0]["id"].is_string());
    let (status, r) = post(
        &app,
        &format!("{base}/choice"),
        &secret,
        json!({ "step": 1, "k": 3, "choice": 2 }),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{r}");
    assert_eq!(r["session"]["step"], 4);
    // A robot names the candidates it showed.
    let (status, r2) = post(
        &app,
        &format!("{base}/choice"),
        &secret,
        json!({ "step": 4, "choice": "kept", "candidates": [candidates[0], 29] }),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{r2}");
    let (status, v) = post(
        &app,
        &format!("{base}/choice"),
        &secret,
        json!({ "step": 6, "choice": 0, "candidates": [30] }),
    )
    .await;
    assert_error(
        status,
        &v,
        StatusCode::UNPROCESSABLE_ENTITY,
        "candidates[0] = 30 is not a candidate",
    );
    let (status, v) = post(
        &app,
        &format!("{base}/choice"),
        &secret,
        json!({ "step": 6, "choice": 0, "candidates": [3, 3] }),
    )
    .await;
    assert_error(
        status,
        &v,
        StatusCode::UNPROCESSABLE_ENTITY,
        "shown already",
    );
    let (_, export) = get(&app, &format!("{base}/export"), &secret).await;
    let told: Vec<Value> = export["demonstrations"].as_array().unwrap()[1..4]
        .iter()
        .map(|d| d["candidate"].clone())
        .collect();
    assert_eq!(
        told,
        vec![
            json!(candidates[2]),
            json!(candidates[0]),
            json!(candidates[1])
        ]
    );
    let live = r2["session"].clone();
    drop(app);
    let app = ibps_web::app(state());
    let (_, restored) = get(&app, &base, &secret).await;
    assert_eq!(
        restored["belief"]["posterior_mean"],
        live["belief"]["posterior_mean"]
    );
    assert_eq!(restored["next"]["candidate"], live["next"]["candidate"]);
    let (status, u) = undo(&app, &id, &secret, 5).await;
    assert_eq!(status, StatusCode::OK, "{u}");
    assert_eq!(u["undone"], 4);
    assert_eq!(
        u["session"]["belief"]["posterior_mean"],
        r["session"]["belief"]["posterior_mean"]
    );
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
async fn the_documented_choice_schemas_are_what_the_server_serves_and_checks() {
    let max = ibps::select::MAX_CHOICE;
    let path = "/paths/~1api~1sessions~1{id}~1choice";
    assert_eq!(
        schema_at(&format!("{path}/get/parameters/1/schema/maximum")),
        max
    );
    for field in ["demonstrations", "candidates"] {
        assert_eq!(
            schema_at(&format!(
                "/components/schemas/PostedChoice/properties/{field}/maxItems"
            )),
            max
        );
    }
    assert_eq!(
        schema_at("/components/schemas/PostedChoice/properties/k/maximum"),
        max
    );
    let app = test_app(Config::default());
    let (id, secret, _) = create(&app, 26, None).await;
    let base = format!("/api/sessions/{id}");
    post_demo(&app, &id, &secret, json!({ "step": 0 })).await;
    let (_, set) = get(&app, &format!("{base}/choice?k=2"), &secret).await;
    assert_documented(&set, "NextSet");
    assert_documented(&set["demonstrations"][0], "ShownDemo");
    let (_, r) = post(
        &app,
        &format!("{base}/choice"),
        &secret,
        json!({ "step": 1, "k": 2, "choice": 0 }),
    )
    .await;
    assert_documented(&r["recorded"], "RecordedChoice");
    assert_documented(
        &r["recorded"]["tells"][0],
        "RecordedChoice/properties/tells/items",
    );
    assert_documented(&r["session"], "Session");
    let (pid, psecret, _) = crate::pool::create_pool(&app, crate::pool::pool_doc(12), 5).await;
    post_demo(&app, &pid, &psecret, json!({ "step": 0 })).await;
    let (_, pset) = get(&app, &format!("/api/sessions/{pid}/choice?k=2"), &psecret).await;
    assert_documented(&pset, "PoolNextSet");
    for method in ["get", "post"] {
        let op = schema_at(&format!("{path}/{method}"));
        for code in ["400", "404", "409", "422"] {
            assert!(op["responses"].get(code).is_some(), "{method} {code}");
        }
    }
}
