//! `ibps run --pool` and `ibps sweep` over a pool, run as a user runs them.

use std::path::Path;
use std::process::{Command, Output};

const SMALL: &[&str] = &["--particles", "300", "--thin", "5", "--restarts", "8", "-q"];

fn ibps(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ibps"))
        .current_dir(dir)
        .args(args)
        .output()
        .expect("run ibps")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A pool of `n` candidates in R^3 on a lattice, and a utility file.
fn write_pool(dir: &Path, n: usize) {
    let rows: Vec<String> = (0..n)
        .map(|i| {
            let (a, b, c) = (i % 7, (i / 7) % 5, (i * 13) % 11);
            format!(
                "[{}, {}, {}]",
                a as f64 / 7.0,
                b as f64 / 5.0 - 0.5,
                c as f64 / 11.0
            )
        })
        .collect();
    std::fs::write(
        dir.join("pool.json"),
        format!(
            r#"{{"format": "ibps-pool/1", "features": [{}]}}"#,
            rows.join(", ")
        ),
    )
    .unwrap();
    std::fs::write(
        dir.join("w.json"),
        r#"{"format": "ibps-utility/1", "weights": [1.0, -0.5, 0.3]}"#,
    )
    .unwrap();
}

fn lines(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn run_on_a_pool_writes_the_pools_utilities_and_is_reproducible() {
    let dir = tempfile::tempdir().unwrap();
    write_pool(dir.path(), 300);
    let mut args = vec![
        "run",
        "--pool",
        "pool.json",
        "--utility",
        "w.json",
        "--interactions",
        "15",
        "--runs",
        "2",
        "--no-timing",
        "--out",
        "a.jsonl",
    ];
    args.extend_from_slice(SMALL);
    let o = ibps(dir.path(), &args);
    assert!(o.status.success(), "{}", stderr(&o));
    let a = lines(&dir.path().join("a.jsonl"));
    assert_eq!(a.len(), 1 + 2 * 15);
    let setting = &a[0]["header"]["settings"][0];
    assert_eq!(setting["environment"]["kind"], "pool");
    let random = setting["random_true_utility"].as_f64().unwrap();
    // The header's mean and the rows' optimum are the pool's: computed here from the lattice.
    let w = [1.0f64, -0.5, 0.3];
    let norm = w.iter().map(|x| x * x).sum::<f64>().sqrt();
    let values: Vec<f64> = (0..300)
        .map(|i| {
            let u = [
                (i % 7) as f64 / 7.0,
                ((i / 7) % 5) as f64 / 5.0 - 0.5,
                ((i * 13) % 11) as f64 / 11.0,
            ];
            (u[0] * w[0] + u[1] * w[1] + u[2] * w[2]) / norm
        })
        .collect();
    let best = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mean = values.iter().sum::<f64>() / 300.0;
    assert!((random - mean).abs() < 1e-12, "{random} vs {mean}");
    for row in &a[1..] {
        assert!((row["optimal_true_utility"].as_f64().unwrap() - best).abs() < 1e-12);
        let u = row["true_utility"].as_f64().unwrap();
        assert!(
            u <= best + 1e-12 && values.iter().any(|v| (v - u).abs() < 1e-12),
            "{u}"
        );
    }
    // Learnt: the last answer is within a tenth of the way from the best, for both runs.
    for run in 0..2 {
        let last = a.iter().rfind(|r| r["run"] == run).unwrap();
        let u = last["true_utility"].as_f64().unwrap();
        assert!((u - random) / (best - random) > 0.9, "run {run}: {u}");
    }
    // The same command gives the same file, byte for byte.
    let mut again = args.clone();
    let at = again.iter().position(|a| *a == "a.jsonl").unwrap();
    again[at] = "b.jsonl";
    assert!(ibps(dir.path(), &again).status.success());
    assert_eq!(
        std::fs::read(dir.path().join("a.jsonl")).unwrap(),
        std::fs::read(dir.path().join("b.jsonl")).unwrap()
    );
    // The summary speaks of the pool's mean and best.
    let mut loud: Vec<&str> = args.iter().copied().filter(|a| *a != "-q").collect();
    let at = loud.iter().position(|a| *a == "a.jsonl").unwrap();
    loud[at] = "c.jsonl";
    let o = ibps(dir.path(), &loud);
    assert!(
        stderr(&o).contains("of the way from the mean to the best"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn a_sweep_over_a_pool_file_and_an_npy_array_runs() {
    let dir = tempfile::tempdir().unwrap();
    write_pool(dir.path(), 50);
    // the same features as a .npy array, written by the core's own writer
    let pool = ibps::pool::load_pool(dir.path().join("pool.json")).unwrap();
    let npy = ibps::pool::file::npy_bytes(&pool);
    std::fs::write(dir.path().join("pool.npy"), npy).unwrap();
    std::fs::write(
        dir.path().join("s.toml"),
        r#"seed = 3
runs = 2
interactions = 5

[learner]
particles = 200
thin = 3
restarts = 4

[[setting]]
label = "json"
environment = { kind = "pool", pool = "pool.json", utility = "w.json" }

[[setting]]
label = "npy"
environment = { kind = "pool", pool = "pool.npy", utility = "w.json" }
learner = { strategy = "thompson" }
"#,
    )
    .unwrap();
    let o = ibps(
        dir.path(),
        &["sweep", "s.toml", "--out", "s.jsonl", "--no-timing", "-q"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let s = lines(&dir.path().join("s.jsonl"));
    assert_eq!(s.len(), 1 + 2 * 2 * 5);
    let o = ibps(dir.path(), &["table", "s.jsonl"]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn bad_pool_files_are_refused_with_the_file_and_the_place() {
    let dir = tempfile::tempdir().unwrap();
    write_pool(dir.path(), 10);
    let cases: &[(&str, &str, &[&str])] = &[
        (
            "ragged.json",
            r#"{"format": "ibps-pool/1", "features": [[1, 2, 3], [1, 2]]}"#,
            &["ragged.json", "features[1]"],
        ),
        (
            "empty.json",
            r#"{"format": "ibps-pool/1", "features": []}"#,
            &["empty.json", "N = 0"],
        ),
        (
            "big.json",
            r#"{"format": "ibps-pool/1", "features": [[1, 2, 1e300]]}"#,
            &["big.json", "features[0][2]", "too large"],
        ),
        (
            "format.json",
            r#"{"format": "ibps-mdp/1", "features": [[1, 2, 3]]}"#,
            &["format.json", "format"],
        ),
        ("text.json", "not json", &["text.json", "line 1"]),
    ];
    for (name, text, want) in cases {
        std::fs::write(dir.path().join(name), text).unwrap();
        let o = ibps(
            dir.path(),
            &["run", "--pool", name, "--utility", "w.json", "-q"],
        );
        assert!(!o.status.success(), "{name} was accepted");
        let e = stderr(&o);
        assert!(!e.contains("panicked"), "{e}");
        for w in *want {
            assert!(e.contains(w), "{name}: `{e}` lacks `{w}`");
        }
    }
    // A utility of the wrong length, a missing file, --pool with --mdp.
    std::fs::write(
        dir.path().join("w2.json"),
        r#"{"format": "ibps-utility/1", "weights": [1, 2]}"#,
    )
    .unwrap();
    let o = ibps(
        dir.path(),
        &["run", "--pool", "pool.json", "--utility", "w2.json", "-q"],
    );
    assert!(
        !o.status.success() && stderr(&o).contains("w2.json"),
        "{}",
        stderr(&o)
    );
    let o = ibps(
        dir.path(),
        &["run", "--pool", "nope.npy", "--utility", "w.json", "-q"],
    );
    assert!(
        !o.status.success() && stderr(&o).contains("nope.npy"),
        "{}",
        stderr(&o)
    );
    let o = ibps(
        dir.path(),
        &[
            "run",
            "--pool",
            "pool.json",
            "--mdp",
            "x.json",
            "--utility",
            "w.json",
        ],
    );
    assert!(
        !o.status.success() && stderr(&o).contains("cannot be used with"),
        "{}",
        stderr(&o)
    );
}
