//! `ibps mdp check` and `ibps mdp grid`, run as a user runs them.

use std::path::Path;
use std::process::{Command, Output};

fn ibps(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ibps"))
        .current_dir(dir)
        .args(args)
        .output()
        .expect("run ibps")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn mdp_grid_writes_a_file_that_mdp_check_describes_and_run_accepts() {
    let dir = tempfile::tempdir().unwrap();
    let o = ibps(
        dir.path(),
        &[
            "mdp",
            "grid",
            "--grid",
            "20",
            "--tiles",
            "4",
            "--out",
            "g.json",
            "--utility-out",
            "w.json",
        ],
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    let o = ibps(dir.path(), &["mdp", "check", "g.json"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let report = text(&o.stdout);
    for line in [
        "states: 400\n",
        "actions: 5\n",
        "reachable states: 400 of 400\n",
        "feature dimension D: 16\n",
        "features: one-hot per row",
        "terminal states: 0\n",
    ] {
        assert!(report.contains(line), "missing {line:?} in\n{report}");
    }
    assert!(!report.contains("warning"), "{report}");
    // the written pair runs
    let o = ibps(
        dir.path(),
        &[
            "run",
            "--mdp",
            "g.json",
            "--utility",
            "w.json",
            "--interactions",
            "2",
            "--particles",
            "200",
            "--thin",
            "2",
            "--restarts",
            "3",
            "--samples",
            "1",
            "--horizon",
            "40",
            "-q",
            "--out",
            "r.jsonl",
        ],
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    // one-hot cells: D = 400 draws the dimension warning
    let o = ibps(
        dir.path(),
        &["mdp", "grid", "--grid", "20", "--out", "h.json"],
    );
    assert!(o.status.success());
    let report = text(&ibps(dir.path(), &["mdp", "check", "h.json"]).stdout);
    assert!(
        report.contains("features: one-hot (one dimension per state)"),
        "{report}"
    );
    assert!(report.contains("warning: D = 400"), "{report}");
}

#[test]
fn mdp_check_reports_terminal_states_and_the_first_error() {
    let dir = tempfile::tempdir().unwrap();
    let good = r#"{"format": "ibps-mdp/1", "name": "chain", "num_states": 3, "num_actions": 2,
      "start": [[0, 1.0]],
      "transitions": [[[[1, 1.0]], [[0, 1.0]]], [[[2, 1.0]], [[0, 1.0]]], [[[2, 1.0]], [[2, 1.0]]]],
      "features": [[1, 0], [0.5, 0.5], [0, 2]]}"#;
    std::fs::write(dir.path().join("c.json"), good).unwrap();
    let o = ibps(dir.path(), &["mdp", "check", "c.json"]);
    let report = text(&o.stdout);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(report.contains("terminal states: 1 (2)"), "{report}");
    assert!(report.contains("features: general"), "{report}");
    std::fs::write(
        dir.path().join("bad.json"),
        good.replace("[[2, 1.0]], [[0, 1.0]]", "[[2, 0.7]], [[0, 1.0]]"),
    )
    .unwrap();
    let o = ibps(dir.path(), &["mdp", "check", "bad.json"]);
    assert!(!o.status.success());
    let e = text(&o.stderr);
    assert!(
        e.contains("bad.json") && e.contains("transitions[1][0]"),
        "{e}"
    );
    // a declared million states: refused from the counts
    std::fs::write(
        dir.path().join("huge.json"),
        good.replace("\"num_states\": 3", "\"num_states\": 1000000"),
    )
    .unwrap();
    let o = ibps(dir.path(), &["mdp", "check", "huge.json"]);
    assert!(!o.status.success());
    let e = text(&o.stderr);
    assert!(
        e.contains("huge.json") && e.contains("1000000 states"),
        "{e}"
    );
}
