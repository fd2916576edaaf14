//! `ibps teach` survives `kill -9`: every judgment is in the database, and the restarted server
//! shows the identical posterior and the identical next demonstration.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};

use serde_json::{Value, json};

#[path = "../../../ibps-web/tests/it/http.rs"]
pub mod http;
use http::Http;

/// The server process; killed on drop.
pub struct Server(pub Child);
impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn start(db: &Path) -> (Server, Http) {
    start_with(db, &[])
}

/// Starts `ibps teach --port 0 --db DB` with more flags.
pub fn start_with(db: &Path, flags: &[&str]) -> (Server, Http) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_ibps"))
        .args(["teach", "--port", "0", "--db"])
        .arg(db)
        .args(flags)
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

#[test]
fn the_example_robot_client_names_the_best_of_three() {
    let dir = tempfile::tempdir().unwrap();
    let (_server, http) = start(&dir.path().join("robot-choice.db"));
    let client = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/robot_client.py");
    let out = Command::new("python3")
        .arg(client)
        .args([
            "--url",
            &format!("http://{}", http.addr),
            "--judgments",
            "6",
            "--choose",
            "3",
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
    assert!(stdout.contains("step   1: "), "{stdout}");
    assert!(stdout.contains("learned policy"), "{stdout}");
}

#[test]
fn the_example_robot_client_teaches_over_a_pool() {
    let dir = tempfile::tempdir().unwrap();
    let (_server, http) = start(&dir.path().join("pool.db"));
    let pool = dir.path().join("pool.json");
    let features: Vec<Value> = (0..30)
        .map(|c| json!([c as f64 / 30.0, ((c * 7) % 11) as f64 / 11.0]))
        .collect();
    let ids: Vec<String> = (0..30).map(|c| format!("run-{c}")).collect();
    let doc = json!({ "format": "ibps-pool/1", "features": features, "ids": ids,
                      "feature_names": ["height", "energy"] });
    std::fs::write(&pool, doc.to_string()).unwrap();
    let client = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/robot_client.py");
    let out = Command::new("python3")
        .arg(client)
        .args([
            "--url",
            &format!("http://{}", http.addr),
            "--judgments",
            "6",
        ])
        .args(["--particles", "300", "--prefer", "1,-0.5", "--pool"])
        .arg(&pool)
        .output()
        .expect("python3 runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("judgments   6"), "{stdout}");
    assert!(
        stdout.contains("appended 2 candidates from index 30"),
        "{stdout}"
    );
    assert!(stdout.contains("best candidate: candidate"), "{stdout}");
    assert!(stdout.contains("weights: height"), "{stdout}");
}

/// User plus system CPU time of a process, in clock ticks (fields 14 and 15 of /proc/PID/stat).
fn cpu_ticks(pid: u32) -> u64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).expect("/proc is readable");
    // The command name (field 2) is in parentheses and may hold spaces: count after it.
    let rest = &stat[stat.rfind(')').expect("a command name") + 2..];
    let fields: Vec<&str> = rest.split(' ').collect();
    fields[11].parse::<u64>().unwrap() + fields[12].parse::<u64>().unwrap()
}

/// Waits until the process has spent no CPU for a while (its speculation is done); returns the
/// ticks it spent meanwhile.
fn wait_until_idle(pid: u32) -> u64 {
    let start = cpu_ticks(pid);
    let mut last = start;
    for _ in 0..300 {
        std::thread::sleep(std::time::Duration::from_millis(200));
        let now = cpu_ticks(pid);
        if now == last {
            return now - start;
        }
        last = now;
    }
    panic!("the server kept computing for a minute while nobody asked anything");
}

#[test]
fn the_shipped_server_speculates_while_the_person_watches() {
    let dir = tempfile::tempdir().unwrap();
    let (server, http) = start(&dir.path().join("spec.db"));
    let pid = server.0.id();
    // Enough particles and MCMC steps that a rejuvenation costs real time.
    let settings =
        json!({ "particles": 3000, "thin": 100, "restarts": 10, "samples": 4, "horizon": 60 });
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
    let (status, r) = http.send("POST", &path, Some(&json!({ "step": 0 })), Some(&secret));
    assert_eq!(status, 200, "{r}");
    let mut rejuvenations = 0;
    let mut watched_ticks = 0;
    for step in 1..=12 {
        // The person watches the demonstration: the server computes the possible answers.
        watched_ticks += wait_until_idle(pid);
        let verdict = if step % 3 == 0 { "worse" } else { "better" };
        let (status, r) = http.send(
            "POST",
            &path,
            Some(&json!({ "step": step, "verdict": verdict })),
            Some(&secret),
        );
        assert_eq!(status, 200, "{r}");
        let recorded = &r["recorded"];
        assert_eq!(
            recorded["speculated"], true,
            "step {step}: the verdict installs the result computed while the person watched: {recorded}"
        );
        // A rejuvenated posterior installed from the speculation: the verdict's request did not
        // run the chain (how fast that is is measured by the latency example, not here).
        if r["session"]["belief"]["last_update"]["rejuvenated"] == true {
            rejuvenations += 1;
        }
    }
    assert!(rejuvenations > 0, "no judgment rejuvenated the particles");
    assert!(
        watched_ticks > 0,
        "the server spent no CPU while the person watched"
    );
}

#[test]
fn a_port_that_cannot_be_bound_creates_no_database() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().port().to_string();
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("never.db");
    let out = Command::new(env!("CARGO_BIN_EXE_ibps"))
        .args(["teach", "--port", &port, "--db"])
        .arg(&db)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("cannot bind"), "{err}");
    assert!(!db.exists(), "the database file was created");
}

#[test]
fn someone_elses_sqlite_file_is_refused_and_left_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("photos.db");
    {
        let conn = rusqlite::Connection::open(&db).unwrap();
        conn.execute_batch("CREATE TABLE photos (id INTEGER PRIMARY KEY, path TEXT);")
            .unwrap();
    }
    let before = std::fs::read(&db).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_ibps"))
        .args(["teach", "--port", "0", "--db"])
        .arg(&db)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("not an ibps teach database") && err.contains("photos"),
        "{err}"
    );
    assert_eq!(std::fs::read(&db).unwrap(), before, "the file was changed");
    assert!(!dir.path().join("photos.db-wal").exists());
}

#[test]
fn a_token_of_spaces_is_refused() {
    let out = Command::new(env!("CARGO_BIN_EXE_ibps"))
        .args(["teach", "--port", "0", "--token", "          ", "--db"])
        .arg(tempfile::tempdir().unwrap().path().join("x.db"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("spaces"), "{err}");
}
