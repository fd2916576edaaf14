//! `ibps teach` under hostile clients, on 127.0.0.1: connections that never finish their headers
//! or their body, more connections than the cap, requests without the token, and inputs the
//! learner cannot use.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::Duration;

use serde_json::{Value, json};

use crate::teach::start_with;

/// A guard against a hung test, never a measured duration: every read below ends long before.
const GUARD: Duration = Duration::from_secs(60);

fn connect(addr: &str) -> TcpStream {
    let s = TcpStream::connect(addr).expect("the server accepts connections");
    s.set_read_timeout(Some(GUARD)).unwrap();
    s
}

/// Reads until the server closes the connection; returns what it sent.
fn read_to_close(s: &mut TcpStream) -> String {
    let mut raw = Vec::new();
    match s.read_to_end(&mut raw) {
        Ok(_) => {}
        // A reset after the server closed with unread input is a close too.
        Err(e) if e.kind() == std::io::ErrorKind::ConnectionReset => {}
        Err(e) => panic!("the server did not close the connection: {e}"),
    }
    String::from_utf8_lossy(&raw).into_owned()
}

fn status_of(response: &str) -> u16 {
    response
        .split(' ')
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("not an HTTP response: {response:?}"))
}

#[test]
fn slow_headers_are_cut_off_and_connections_beyond_the_cap_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("teach.db");
    let (_server, http) = start_with(&db, &["--header-timeout", "1", "--max-connections", "8"]);
    // Eight connections, each with half a request line: the cap.
    let mut slow: Vec<TcpStream> = (0..8)
        .map(|_| {
            let mut s = connect(&http.addr);
            s.write_all(b"GET /api/health HTTP/1.1\r\nHost: 127")
                .unwrap();
            s
        })
        .collect();
    // The server counts a connection once it has accepted it: wait until all eight are in by
    // asking for one more until it is refused.
    let refused = (0..200).find_map(|_| {
        let mut s = connect(&http.addr);
        s.write_all(b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n")
            .unwrap();
        let r = read_to_close(&mut s);
        (status_of(&r) == 503).then_some(r)
    });
    let refused = refused.expect("a connection beyond the cap is refused");
    assert!(refused.contains("open connections"), "{refused}");
    // Each slow connection is closed by the server, not left open.
    for s in &mut slow {
        let answer = read_to_close(s);
        assert!(
            answer.is_empty() || status_of(&answer) == 408,
            "a connection that never finished its headers got {answer:?}"
        );
    }
    // Then the server answers again.
    let (status, v) = http.send("GET", "/api/health", None, None);
    assert_eq!(status, 200, "{v}");
}

#[test]
fn a_request_without_the_token_is_refused_before_its_body_and_a_slow_body_is_cut_off() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("teach.db");
    let token = "correct-horse-battery";
    let (_server, http) = start_with(&db, &["--token", token, "--body-timeout", "1"]);
    // A body of 60 MB announced, none of it sent: the 401 comes at once, and the connection is
    // closed after it.
    let mut s = connect(&http.addr);
    s.write_all(
        b"POST /api/sessions HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\nContent-Length: 60000000\r\n\r\n{",
    )
    .unwrap();
    let answer = read_to_close(&mut s);
    assert_eq!(status_of(&answer), 401, "{answer}");
    assert!(
        answer.to_ascii_lowercase().contains("connection: close"),
        "{answer}"
    );
    // With the token, a body that stops half-way gets a 408 and the connection is closed.
    let mut s = connect(&http.addr);
    s.write_all(
        format!(
            "POST /api/sessions HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer {token}\r\nContent-Type: application/json\r\nContent-Length: 100\r\n\r\n{{\"seed\":"
        )
        .as_bytes(),
    )
    .unwrap();
    let answer = read_to_close(&mut s);
    assert_eq!(status_of(&answer), 408, "{answer}");
    assert!(answer.contains("did not arrive"), "{answer}");
}

#[test]
fn the_shipped_server_refuses_overflowing_features_and_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("teach.db");
    let (server, http) = start_with(&db, &[]);
    let settings =
        json!({ "particles": 300, "thin": 5, "restarts": 5, "samples": 2, "horizon": 50 });
    let (status, created) = http.send(
        "POST",
        "/api/sessions",
        Some(&json!({ "settings": settings, "seed": 1 })),
        None,
    );
    assert_eq!(status, 201, "{created}");
    let id = created["id"].as_str().unwrap().to_string();
    let secret = created["secret"].as_str().unwrap().to_string();
    let path = format!("/api/sessions/{id}/demonstrations");
    let post = |body: Value| http.send("POST", &path, Some(&body), Some(&secret));
    let (status, v) = post(json!({ "step": 0, "features": vec![0.0; 25] }));
    assert_eq!(status, 200, "{v}");
    let (status, v) =
        post(json!({ "step": 1, "verdict": "better", "features": vec![f64::MAX; 25] }));
    assert_eq!(status, 422, "{v}");
    assert!(v["error"].as_str().unwrap().contains("features[0]"), "{v}");
    // Too many states, an idempotency key of 200 characters of 4 bytes each (allowed), 201 (not).
    let (status, v) = post(json!({ "step": 1, "verdict": "better", "states": vec![12; 51] }));
    assert_eq!(status, 422, "{v}");
    assert!(
        v["error"].as_str().unwrap().contains("horizon of 50"),
        "{v}"
    );
    let long = |n: usize| "\u{1F600}".repeat(n);
    let (status, v) = post(json!({ "step": 1, "verdict": "better", "idempotency_key": long(201) }));
    assert_eq!(status, 400, "{v}");
    let (status, v) = post(json!({ "step": 1, "verdict": "better", "idempotency_key": long(200) }));
    assert_eq!(status, 200, "{v}");
    let (status, v) = http.send("GET", &format!("/api/sessions/{id}"), None, Some(&secret));
    assert_eq!(status, 200, "{v}");
    assert_eq!(v["step"], 2);
    // And after a restart.
    drop(server);
    let (_server, http) = start_with(&db, &[]);
    let (status, v) = http.send("GET", &format!("/api/sessions/{id}"), None, Some(&secret));
    assert_eq!(status, 200, "{v}");
    assert_eq!(v["step"], 2);
    let (_, list) = http.send("GET", "/api/sessions", None, None);
    assert_eq!(list[0]["damaged"], false, "{list}");
}

#[test]
fn a_server_on_every_address_answers_to_localhost() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("teach.db");
    let token = "correct-horse-battery";
    let (_server, http) = start_with(&db, &["--bind", "0.0.0.0", "--token", token]);
    let port = http.addr.rsplit_once(':').unwrap().1.to_string();
    for (host, want) in [("localhost", 200), ("attacker.example", 403)] {
        let mut s = connect(&format!("127.0.0.1:{port}"));
        s.write_all(
            format!(
                "GET /api/health HTTP/1.1\r\nHost: {host}:{port}\r\nAuthorization: Bearer {token}\r\nConnection: close\r\n\r\n"
            )
            .as_bytes(),
        )
        .unwrap();
        let answer = read_to_close(&mut s);
        assert_eq!(status_of(&answer), want, "{host}: {answer}");
    }
}

#[test]
fn the_shipped_server_caps_its_stored_sessions() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("teach.db");
    let (_server, http) = start_with(&db, &["--max-sessions", "2"]);
    let settings =
        json!({ "particles": 50, "thin": 2, "restarts": 2, "samples": 2, "horizon": 10 });
    let create = || {
        http.send(
            "POST",
            "/api/sessions",
            Some(&json!({ "settings": settings })),
            None,
        )
    };
    let mut made = Vec::new();
    for _ in 0..2 {
        let (status, v) = create();
        assert_eq!(status, 201, "{v}");
        made.push((
            v["id"].as_str().unwrap().to_string(),
            v["secret"].as_str().unwrap().to_string(),
        ));
    }
    let (status, v) = create();
    assert_eq!(status, 507, "{v}");
    assert!(
        v["error"].as_str().unwrap().contains("--max-sessions"),
        "{v}"
    );
    let (id, secret) = &made[0];
    let (status, _) = http.send("DELETE", &format!("/api/sessions/{id}"), None, Some(secret));
    assert_eq!(status, 204);
    let (status, v) = create();
    assert_eq!(status, 201, "{v}");
    // The caps are stated in the help.
    let help = std::process::Command::new(env!("CARGO_BIN_EXE_ibps"))
        .args(["teach", "--help"])
        .output()
        .unwrap();
    let help = String::from_utf8_lossy(&help.stdout);
    for flag in [
        "--max-sessions",
        "--max-db-mib",
        "--header-timeout",
        "--max-connections",
    ] {
        assert!(help.contains(flag), "{flag} missing from\n{help}");
    }
}

#[test]
fn the_shipped_server_lists_a_session_with_a_lost_row_as_damaged_and_undo_repairs_it() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("teach.db");
    let settings =
        json!({ "particles": 300, "thin": 5, "restarts": 5, "samples": 2, "horizon": 50 });
    let (id, secret) = {
        let (_server, http) = start_with(&db, &[]);
        let (status, created) = http.send(
            "POST",
            "/api/sessions",
            Some(&json!({ "settings": settings, "seed": 3 })),
            None,
        );
        assert_eq!(status, 201, "{created}");
        let id = created["id"].as_str().unwrap().to_string();
        let secret = created["secret"].as_str().unwrap().to_string();
        let path = format!("/api/sessions/{id}/demonstrations");
        for (step, verdict) in [(0, None), (1, Some("better")), (2, Some("worse"))] {
            let (status, v) = http.send(
                "POST",
                &path,
                Some(&json!({ "step": step, "verdict": verdict })),
                Some(&secret),
            );
            assert_eq!(status, 200, "{v}");
        }
        (id, secret)
    };
    // A row lost between two runs of the server.
    rusqlite::Connection::open(&db)
        .unwrap()
        .execute(
            "DELETE FROM demonstrations WHERE session_id = ?1 AND step = 1",
            [&id],
        )
        .unwrap();
    let (_server, http) = start_with(&db, &[]);
    let (status, v) = http.send("GET", &format!("/api/sessions/{id}"), None, Some(&secret));
    assert_eq!(status, 500, "{v}");
    assert!(v["error"].as_str().unwrap().contains("damaged"), "{v}");
    let (_, list) = http.send("GET", "/api/sessions", None, None);
    assert_eq!(list[0]["damaged"], true, "{list}");
    // A verdict is refused without touching the rows (no unique-constraint 500 later).
    let path = format!("/api/sessions/{id}/demonstrations");
    let (status, v) = http.send(
        "POST",
        &path,
        Some(&json!({ "step": 2, "verdict": "better" })),
        Some(&secret),
    );
    assert_eq!(status, 500, "{v}");
    let (status, v) = http.send(
        "POST",
        &format!("/api/sessions/{id}/undo"),
        Some(&json!({ "step": 2 })),
        Some(&secret),
    );
    assert_eq!(status, 200, "{v}");
    assert_eq!(v["session"]["step"], 1);
    let (status, v) = http.send(
        "POST",
        &path,
        Some(&json!({ "step": 1, "verdict": "worse" })),
        Some(&secret),
    );
    assert_eq!(status, 200, "{v}");
    let (_, list) = http.send("GET", "/api/sessions", None, None);
    assert_eq!(list[0]["damaged"], false, "{list}");
    assert_eq!(list[0]["n_demonstrations"], 2, "{list}");
}

#[test]
fn the_shipped_server_answers_a_verdict_racing_its_sessions_deletion_with_a_404() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("teach.db");
    let (_server, http) = start_with(&db, &[]);
    // Judgments that take a while: many particles, rejuvenated on every judgment.
    let settings = json!({ "particles": 20000, "thin": 50, "restarts": 10, "horizon": 50, "ess_ratio": 1.001 });
    let (status, created) = http.send(
        "POST",
        "/api/sessions",
        Some(&json!({ "settings": settings, "seed": 5 })),
        None,
    );
    assert_eq!(status, 201, "{created}");
    let id = created["id"].as_str().unwrap().to_string();
    let secret = created["secret"].as_str().unwrap().to_string();
    let path = format!("/api/sessions/{id}/demonstrations");
    let (status, v) = http.send("POST", &path, Some(&json!({ "step": 0 })), Some(&secret));
    assert_eq!(status, 200, "{v}");
    let verdict = {
        let (http, path, secret) = (http.clone(), path.clone(), secret.clone());
        std::thread::spawn(move || {
            http.send(
                "POST",
                &path,
                Some(&json!({ "step": 1, "verdict": "better" })),
                Some(&secret),
            )
        })
    };
    let (status, v) = http.send(
        "DELETE",
        &format!("/api/sessions/{id}"),
        None,
        Some(&secret),
    );
    assert_eq!(status, 204, "{v}");
    // Deleted before the verdict was read or while it was computed: a 404 either way, never the
    // database's foreign-key 500.
    let (status, v) = verdict.join().unwrap();
    assert_eq!(status, 404, "{v}");
    assert!(v["error"].as_str().unwrap().contains("no session"), "{v}");
}
