//! Measures how long the next demonstration takes to appear after a judgment, at paper scale.
//!
//! ```text
//! cargo run --release -p ibps-web --example latency -- [judgments] [particles] [restarts] [think_ms] [rejuvenation] [ellipses]
//! ```
//!
//! `rejuvenation` is `resample-move` (the default) or `paper` (the paper's chain, thin 500);
//! `ellipses` is resample-move's, `fitted` (the paper preset's, the default here) or `mixed`.
//!
//! With `think_ms > 0` the server speculates (as `ibps teach` does): the expert takes `think_ms`
//! to watch each demonstration before answering, while the server precomputes the learner after
//! each possible verdict.
//!
//! Runs the real app in-process (tower `oneshot`, a SQLite file with `synchronous = FULL`), with a
//! simulated expert (the grid world's true utility, ridge-integrated noise M = 1/4) answering in
//! place of a person. Each line is one judgment: the whole request (posterior update, durable
//! commit, the choice of the next policy, its rendition and the JSON view), then the summary.

use std::time::Instant;

use axum::body::Body;
use axum::http::Request;
use http_body_util::BodyExt;
use ibps::expert::{Expert, Shown};
use ibps::rng::{role, stream};
use ibps::{GridWorld, Noise, SimulatedExpert};
use ibps_web::{AppState, Config, app, store::Store};
use serde_json::{Value, json};
use tower::ServiceExt;

async fn call(
    router: &axum::Router,
    method: &str,
    uri: &str,
    secret: Option<&str>,
    body: Value,
) -> Value {
    let mut req = Request::builder()
        .method(method)
        .uri(uri)
        .header("content-type", "application/json");
    if let Some(s) = secret {
        req = req.header("x-session-secret", s);
    }
    let resp = router
        .clone()
        .oneshot(req.body(Body::from(body.to_string())).expect("a request"))
        .await
        .expect("infallible");
    let status = resp.status();
    let bytes = resp.into_body().collect().await.expect("a body").to_bytes();
    let v: Value = serde_json::from_slice(&bytes).expect("JSON");
    assert!(status.is_success(), "{status}: {v}");
    v
}

fn numbers(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("an array")
        .iter()
        .map(|x| x.as_f64().expect("a number"))
        .collect()
}
fn states(v: &Value) -> Vec<usize> {
    v.as_array()
        .expect("an array")
        .iter()
        .map(|x| x.as_u64().expect("an index") as usize)
        .collect()
}

#[tokio::main]
async fn main() {
    let words: Vec<String> = std::env::args().skip(1).collect();
    let rejuvenation = words
        .get(4)
        .cloned()
        .unwrap_or_else(|| "resample-move".into());
    let ellipses = words.get(5).cloned().unwrap_or_else(|| "fitted".into());
    let args: Vec<usize> = words
        .iter()
        .take(4)
        .map(|a| a.parse().expect("a number"))
        .collect();
    let judgments = args.first().copied().unwrap_or(30);
    let particles = args.get(1).copied().unwrap_or(10_000);
    let restarts = args.get(2).copied().unwrap_or(50);
    let think_ms = args.get(3).copied().unwrap_or(0) as u64;
    let config = Config {
        speculate: think_ms > 0,
        ..Config::default()
    };
    let dir = std::env::temp_dir().join(format!("ibps-latency-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a temp dir");
    let router = app(AppState::new(
        Store::open(dir.join("latency.db")).expect("a store"),
        config,
    )
    .expect("state"));

    let seed = 1u64;
    let settings = json!({ "preset": "paper", "particles": particles, "restarts": restarts, "rejuvenation": rejuvenation, "ellipses": ellipses });
    let created = call(
        &router,
        "POST",
        "/api/sessions",
        None,
        json!({ "settings": settings, "seed": seed }),
    )
    .await;
    let id = created["id"].as_str().expect("id").to_string();
    let secret = created["secret"].as_str().expect("secret").to_string();
    let path = format!("/api/sessions/{id}/demonstrations");
    let world = GridWorld::paper();
    let mut expert = SimulatedExpert::new(
        &world.true_utility(),
        Noise::RidgeIntegrated(0.25),
        stream(seed, &[role::EXPERT]),
    )
    .expect("an expert");

    let mut view =
        call(&router, "POST", &path, Some(&secret), json!({ "step": 0 })).await["session"].clone();
    let (mut best_states, mut best_u) = (states(&view["best"]["states"]), Vec::new());
    best_u.extend(numbers(
        &call(
            &router,
            "GET",
            &format!("/api/sessions/{id}/export"),
            Some(&secret),
            json!({}),
        )
        .await["demonstrations"][0]["features"],
    ));
    println!(
        "particles {particles}, restarts {restarts}, horizon 300, rejuvenation {rejuvenation} \
         (thin 500 for the paper's), ellipses {ellipses}; {judgments} judgments; think {think_ms} ms{}",
        if think_ms > 0 { ", speculating" } else { "" }
    );
    println!(
        "{:>4} {:>8} {:>10} {:>10} {:>9} {:>7}",
        "t", "verdict", "total_ms", "update_ms", "select_ms", "rejuv"
    );
    let (mut plain, mut rejuvenating) = (Vec::new(), Vec::new());
    for t in 1..=judgments {
        let (new_states, new_u) = (
            states(&view["next"]["states"]),
            numbers(&view["next"]["features"]),
        );
        let verdict = expert.judge(
            Shown {
                states: &new_states,
                u: &new_u,
            },
            Shown {
                states: &best_states,
                u: &best_u,
            },
        );
        let body = json!({ "step": t, "verdict": verdict });
        tokio::time::sleep(std::time::Duration::from_millis(think_ms)).await;
        let clock = Instant::now();
        let r = call(&router, "POST", &path, Some(&secret), body).await;
        let ms = clock.elapsed().as_secs_f64() * 1e3;
        view = r["session"].clone();
        if verdict == ibps::Verdict::Better {
            (best_states, best_u) = (new_states, new_u);
        }
        let rejuv = view["belief"]["last_update"]["rejuvenated"]
            .as_bool()
            .unwrap_or(false);
        let update = view["belief"]["update_ms"].as_f64().unwrap_or(0.0);
        let select = view["next"]["select_ms"].as_f64().unwrap_or(0.0);
        println!(
            "{t:>4} {:>8} {ms:>10.1} {update:>10.1} {select:>9.1} {rejuv:>7}",
            format!("{verdict:?}")
        );
        if rejuv {
            rejuvenating.push(ms)
        } else {
            plain.push(ms)
        }
    }
    let summary = |name: &str, mut v: Vec<f64>| {
        if v.is_empty() {
            return println!("{name}: none");
        }
        v.sort_by(f64::total_cmp);
        let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
        println!(
            "{name}: n {}, p50 {:.1} ms, p90 {:.1} ms, max {:.1} ms",
            v.len(),
            q(0.5),
            q(0.9),
            v[v.len() - 1]
        );
    };
    let all: Vec<f64> = plain.iter().chain(&rejuvenating).copied().collect();
    if !all.is_empty() {
        let mut v = all;
        v.sort_by(f64::total_cmp);
        let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
        println!(
            "every judgment: n {}, p50 {:.1} ms, p95 {:.1} ms, max {:.1} ms",
            v.len(),
            q(0.5),
            q(0.95),
            v[v.len() - 1]
        );
    }
    summary("judgment -> next demonstration, no rejuvenation", plain);
    summary(
        "judgment -> next demonstration, with a rejuvenation",
        rejuvenating,
    );
    let _ = std::fs::remove_dir_all(&dir);
}
