//! `ibps teach` survives `kill -9`: every judgment is in the database, and the restarted server
//! shows the identical posterior and the identical next demonstration.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};

use serde_json::{Value, json};

#[path = "../../../ibps-web/tests/it/http.rs"]
mod http;
use http::Http;

/// The server process; killed on drop.
struct Server(Child);
impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn start(db: &Path) -> (Server, Http) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_ibps"))
        .args(["teach", "--port", "0", "--db"])
        .arg(db)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("ibps teach starts");
    let stdout = child.stdout.take().unwrap();
    let mut reader = BufReader::new(stdout);
    let mut line = String::new();
    reader.read_line(&mut line).unwrap();
    // keep draining the server's stdout, as a terminal would
    std::thread::spawn(move || std::io::copy(&mut reader, &mut std::io::sink()));
    let url = line
        .trim()
        .strip_prefix("ibps teach: serving ")
        .unwrap_or_else(|| panic!("unexpected first line `{line}`"));
    (Server(child), Http::from_url(url))
}

fn comparable(session: &Value) -> Value {
    json!({
        "step": session["step"],
        "best": session["best"],
        "next_behaviour": session["next"]["behaviour"],
        "next_states": session["next"]["states"],
        "next_features": session["next"]["features"],
        "posterior_mean": session["belief"]["posterior_mean"],
        "ess": session["belief"]["ess"],
        "n_judgments": session["belief"]["n_judgments"],
        "n_cant_tell": session["belief"]["n_cant_tell"],
        "best_policy": session["belief"]["best_policy"],
    })
}

#[test]
fn a_killed_server_resumes_every_session_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("teach.db");
    let (mut server, http) = start(&db);
    let settings =
        json!({ "particles": 300, "thin": 5, "restarts": 5, "samples": 2, "horizon": 50 });
    let (status, created) = http.send(
        "POST",
        "/api/sessions",
        Some(&json!({ "settings": settings, "seed": 99 })),
        None,
    );
    assert_eq!(status, 201, "{created}");
    let id = created["id"].as_str().unwrap().to_string();
    let secret = created["secret"].as_str().unwrap().to_string();
    let path = format!("/api/sessions/{id}/demonstrations");
    let verdicts = [
        None,
        Some("better"),
        Some("worse"),
        Some("cant_tell"),
        Some("better"),
        Some("worse"),
        Some("better"),
    ];
    let mut last = Value::Null;
    for (step, v) in verdicts.iter().enumerate() {
        let (status, r) = http.send(
            "POST",
            &path,
            Some(&json!({ "step": step, "verdict": v })),
            Some(&secret),
        );
        assert_eq!(status, 200, "{r}");
        last = r["session"].clone();
    }
    // SIGKILL: no shutdown, no flush.
    server.0.kill().unwrap();
    server.0.wait().unwrap();
    drop(server);

    let (_server, http) = start(&db);
    let (status, resumed) = http.send("GET", &format!("/api/sessions/{id}"), None, Some(&secret));
    assert_eq!(status, 200, "{resumed}");
    assert_eq!(
        comparable(&resumed),
        comparable(&last),
        "identical posterior and next demonstration"
    );
    let (status, export) = http.send(
        "GET",
        &format!("/api/sessions/{id}/export"),
        None,
        Some(&secret),
    );
    assert_eq!(status, 200);
    let stored: Vec<Value> = export["demonstrations"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d["verdict"].clone())
        .collect();
    assert_eq!(
        stored,
        verdicts.iter().map(|v| json!(v)).collect::<Vec<_>>(),
        "every judgment is there"
    );
    // and the session goes on
    let (status, r) = http.send(
        "POST",
        &path,
        Some(&json!({ "step": verdicts.len(), "verdict": "better" })),
        Some(&secret),
    );
    assert_eq!(status, 200, "{r}");
}

#[test]
fn binding_a_public_address_needs_a_token() {
    let out = Command::new(env!("CARGO_BIN_EXE_ibps"))
        .args(["teach", "--bind", "0.0.0.0", "--port", "0", "--db"])
        .arg(tempfile::tempdir().unwrap().path().join("x.db"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--token"), "{err}");
}

#[test]
fn the_example_robot_client_plays_a_session() {
    let dir = tempfile::tempdir().unwrap();
    let (_server, http) = start(&dir.path().join("robot.db"));
    let client = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/robot_client.py");
    let out = Command::new("python3")
        .arg(client)
        .args([
            "--url",
            &format!("http://{}", http.addr),
            "--judgments",
            "4",
            "--particles",
            "300",
        ])
        .output()
        .expect("python3 runs (the example client needs only its standard library)");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("judgments   4"), "{stdout}");
    assert!(stdout.contains("learned policy"), "{stdout}");
}
