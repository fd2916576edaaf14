//! `ibps sweep` on a peers' task file (experiments/dps-*.toml), one short run.

use std::path::Path;
use std::process::Command;

#[test]
fn a_dps_task_sweep_runs_one_run_from_the_command_line() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("r.jsonl");
    let o = Command::new(env!("CARGO_BIN_EXE_ibps"))
        .arg("sweep")
        .arg(root.join("experiments/dps-mountaincar.toml"))
        .arg("--out")
        .arg(&out)
        .args(["--runs", "1", "--interactions", "2", "--no-timing", "-q"])
        .args([
            "--set",
            "learner.particles=200",
            "--set",
            "learner.restarts=2",
        ])
        .output()
        .expect("the binary runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&out).expect("results");
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).expect("JSON"))
        .collect();
    assert_eq!(lines.len(), 1 + 2 * 2, "a header and 2 settings x 2 rows");
    let settings = lines[0]["header"]["settings"].as_array().expect("settings");
    assert!(settings.iter().all(|s| s["random_true_utility"].is_f64()));
    assert!(lines[1..].iter().all(|r| r["alignment"].is_f64()));
}
