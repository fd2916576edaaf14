//! A bounded loopback load test: many robot-API sessions judging in parallel over real sockets,
//! on a file database. No error, no lost judgment; prints p50/p99 latency of a judgment
//! (recorded in BENCHMARKS.md, "Web server").

use std::time::{Duration, Instant};

use ibps_web::{AppState, Config, store::Store};
use serde_json::json;

use crate::common::small_settings;
use crate::http::Http;

const SESSIONS: usize = 32;
const JUDGMENTS: usize = 20;

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_robot_sessions_lose_no_judgment() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("load.db");
    let config = Config {
        port: 0,
        ..Config::default()
    };
    let state = AppState::new(Store::open(&db).unwrap(), config.clone()).unwrap();
    let (listener, url) = ibps_web::bind(&config).await.unwrap();
    tokio::spawn(ibps_web::serve(listener, state, std::future::pending()));
    let http = Http::from_url(&url);

    let started = Instant::now();
    let workers: Vec<_> = (0..SESSIONS)
        .map(|k| {
            let http = http.clone();
            std::thread::spawn(move || {
                let body = json!({ "settings": small_settings(), "seed": 100 + k, "name": format!("robot {k}") });
                let (status, created) = http.send("POST", "/api/sessions", Some(&body), None);
                assert_eq!(status, 201, "{created}");
                let (id, secret) = (created["id"].as_str().unwrap().to_string(), created["secret"].as_str().unwrap().to_string());
                let path = format!("/api/sessions/{id}/demonstrations");
                let mut latencies = Vec::new();
                for step in 0..=JUDGMENTS {
                    // the robot asks what to demonstrate, "runs" it (a short walk to the goal), and posts it
                    let (status, next) = http.send("GET", &format!("/api/sessions/{id}/next"), None, Some(&secret));
                    assert_eq!(status, 200, "{next}");
                    assert_eq!(next["step"], step);
                    let verdict = match step {
                        0 => None,
                        s if s % 3 == 0 => Some("worse"),
                        s if s % 5 == 0 => Some("cant_tell"),
                        _ => Some("better"),
                    };
                    let states: Vec<usize> = (0..8).map(|i| [12, 7, 8, 3, 4][(i + step) % 5]).collect();
                    let body = json!({ "step": step, "verdict": verdict, "states": states, "idempotency_key": format!("{id}-{step}") });
                    let clock = Instant::now();
                    let (status, r) = http.send("POST", &path, Some(&body), Some(&secret));
                    latencies.push(clock.elapsed().as_secs_f64() * 1e3);
                    assert_eq!(status, 200, "{r}");
                    // a retry with the same key records nothing
                    if step % 4 == 1 {
                        let (status, again) = http.send("POST", &path, Some(&body), Some(&secret));
                        assert_eq!((status, &again["recorded"]["duplicate"]), (200, &json!(true)), "{again}");
                    }
                }
                (id, secret, latencies)
            })
        })
        .collect();
    let mut all = Vec::new();
    let mut sessions = Vec::new();
    for w in workers {
        let (id, secret, lat) = w.join().expect("a worker succeeded");
        all.extend(lat);
        sessions.push((id, secret));
    }
    let elapsed = started.elapsed();
    assert!(
        elapsed < Duration::from_secs(60),
        "the load test took {elapsed:?}"
    );
    for (id, secret) in &sessions {
        let (status, export) = http.send(
            "GET",
            &format!("/api/sessions/{id}/export"),
            None,
            Some(secret),
        );
        assert_eq!(status, 200);
        let demos = export["demonstrations"].as_array().unwrap();
        assert_eq!(demos.len(), JUDGMENTS + 1, "no judgment lost, none doubled");
        assert!(demos.iter().enumerate().all(|(i, d)| d["step"] == i));
    }
    // and they are all in the file: a fresh state on the same database sees them
    let reopened = AppState::new(Store::open(&db).unwrap(), Config::default()).unwrap();
    assert_eq!(reopened.registry().counts().unwrap().0, SESSIONS);
    all.sort_by(f64::total_cmp);
    println!(
        "load: {SESSIONS} sessions x {} posts in {:.2} s: p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms",
        JUDGMENTS + 1,
        elapsed.as_secs_f64(),
        percentile(&all, 0.5),
        percentile(&all, 0.99),
        all[all.len() - 1]
    );
}

/// Sends until the answer is not a 429 (a well-behaved client waits and retries); counts the 429s
/// and checks that each one is a clean JSON refusal.
fn send_retrying(
    http: &Http,
    method: &str,
    path: &str,
    body: Option<&serde_json::Value>,
    secret: Option<&str>,
    refused: &mut usize,
) -> (u16, serde_json::Value) {
    loop {
        let (status, v) = http.send(method, path, body, secret);
        if status != 429 {
            return (status, v);
        }
        assert!(
            v["error"].as_str().is_some_and(|e| e.contains("budget")),
            "{v}"
        );
        *refused += 1;
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_small_budget_refuses_cleanly_and_loses_no_judgment() {
    const N: usize = 12;
    const STEPS: usize = 8;
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("budget.db");
    let config = Config {
        port: 0,
        budget: ibps_web::registry::Budget {
            max_live: 2,
            max_bytes: 16 << 20,
        },
        ..Config::default()
    };
    let state = AppState::new(Store::open(&db).unwrap(), config.clone()).unwrap();
    let (listener, url) = ibps_web::bind(&config).await.unwrap();
    tokio::spawn(ibps_web::serve(
        listener,
        state.clone(),
        std::future::pending(),
    ));
    let http = Http::from_url(&url);
    // A session that would not fit the whole budget is refused at once, with what it would need.
    let huge = json!({ "settings": { "particles": 100_000, "thin": 1, "restarts": 5, "samples": 2, "horizon": 50 } });
    let (status, v) = http.send("POST", "/api/sessions", Some(&huge), None);
    assert_eq!(status, 422, "{v}");
    assert!(v["error"].as_str().unwrap().contains("budget"), "{v}");

    let workers: Vec<_> = (0..N)
        .map(|k| {
            let http = http.clone();
            std::thread::spawn(move || {
                let mut refused = 0;
                let body = json!({ "settings": small_settings(), "seed": 500 + k });
                let (status, created) =
                    send_retrying(&http, "POST", "/api/sessions", Some(&body), None, &mut refused);
                assert_eq!(status, 201, "{created}");
                let id = created["id"].as_str().unwrap().to_string();
                let secret = created["secret"].as_str().unwrap().to_string();
                let path = format!("/api/sessions/{id}/demonstrations");
                let mut recorded = Vec::new();
                for step in 0..=STEPS {
                    let verdict = if step == 0 { None } else if step % 2 == 0 { Some("worse") } else { Some("better") };
                    let body = json!({ "step": step, "verdict": verdict, "idempotency_key": format!("{id}-{step}") });
                    let (status, r) = send_retrying(&http, "POST", &path, Some(&body), Some(&secret), &mut refused);
                    assert_eq!(status, 200, "{r}");
                    recorded.push(json!(verdict));
                }
                (id, secret, recorded, refused)
            })
        })
        .collect();
    let mut refused = 0;
    let mut sessions = Vec::new();
    for w in workers {
        let (id, secret, recorded, r) = w.join().expect("a worker succeeded");
        refused += r;
        sessions.push((id, secret, recorded));
    }
    let (stored, live) = state.registry().counts().unwrap();
    assert_eq!(
        stored, N,
        "every created session is stored, no refused one is"
    );
    assert!(live <= 2, "{live} sessions live");
    for (id, secret, recorded) in &sessions {
        let (status, export) = http.send(
            "GET",
            &format!("/api/sessions/{id}/export"),
            None,
            Some(secret),
        );
        assert_eq!(status, 200, "{export}");
        let verdicts: Vec<_> = export["demonstrations"]
            .as_array()
            .unwrap()
            .iter()
            .map(|d| d["verdict"].clone())
            .collect();
        assert_eq!(
            &verdicts, recorded,
            "every committed judgment is kept, once"
        );
    }
    println!(
        "budget: {N} sessions, 2 live at most: {refused} requests refused with 429 and retried"
    );
}
