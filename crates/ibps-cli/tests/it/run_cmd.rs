//! `ibps run` and `ibps bound`, run as a user runs them.

use std::path::Path;
use std::process::{Command, Output};

const SMALL: &[&str] = &[
    "--particles",
    "300",
    "--thin",
    "5",
    "--restarts",
    "5",
    "--samples",
    "2",
    "--horizon",
    "60",
    "-q",
];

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

/// Rows of a results file with the wall-time fields removed.
fn rows_without_timing(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            let o = v.as_object_mut().unwrap();
            o.remove("select_ms");
            o.remove("update_ms");
            v
        })
        .collect()
}

#[test]
fn run_writes_a_header_and_one_row_per_interaction() {
    let dir = tempfile::tempdir().unwrap();
    let mut args = vec![
        "run",
        "--interactions",
        "6",
        "--runs",
        "2",
        "--seed",
        "5",
        "--out",
        "r.jsonl",
    ];
    args.extend_from_slice(SMALL);
    let o = ibps(dir.path(), &args);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(dir.path().join("r.jsonl")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 1 + 2 * 6);
    let header: serde_json::Value = serde_json::from_str(lines[0]).unwrap();
    assert_eq!(header["header"]["seed"], 5);
    assert_eq!(header["header"]["settings"][0]["learner"]["particles"], 300);
    for l in &lines[1..] {
        let v: serde_json::Value = serde_json::from_str(l).unwrap();
        for key in [
            "setting",
            "run",
            "seed",
            "interaction",
            "true_utility",
            "optimal_true_utility",
            "expert_error",
            "ess",
            "rejuvenated",
            "select_ms",
        ] {
            assert!(v.get(key).is_some(), "missing {key} in {l}");
        }
    }
    assert!(
        stderr(&o).contains("true utility"),
        "a summary for the user: {}",
        stderr(&o)
    );
}

#[test]
fn runs_are_reproducible_and_independent_of_the_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let mut base = vec!["run", "--interactions", "5", "--runs", "3", "--seed", "9"];
    base.extend_from_slice(SMALL);
    let run = |out: &str, threads: &str| {
        let mut a = base.clone();
        a.extend_from_slice(&["--out", out]);
        let o = Command::new(env!("CARGO_BIN_EXE_ibps"))
            .current_dir(dir.path())
            .env("RAYON_NUM_THREADS", threads)
            .args(&a)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        rows_without_timing(&dir.path().join(out))
    };
    let a = run("a.jsonl", "1");
    let b = run("b.jsonl", "2");
    let c = run("c.jsonl", "2");
    assert_eq!(a, b);
    assert_eq!(b, c);
}

#[test]
fn bound_prints_lemma1_constant() {
    let dir = tempfile::tempdir().unwrap();
    let o = ibps(dir.path(), &["bound", "--m", "0.5"]);
    assert!(o.status.success());
    let v: f64 = String::from_utf8_lossy(&o.stdout).trim().parse().unwrap();
    assert!((v - 0.5 / 19.6433).abs() < 1e-6, "{v}");
    let o = ibps(dir.path(), &["bound", "--m", "-1"]);
    assert!(!o.status.success());
}

#[test]
fn bad_arguments_and_files_give_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["run", "--gamma", "1.5"], "gamma"),
        (vec!["run", "--particles", "0"], "particles"),
        (vec!["run", "--agent-noise", "ridge:-1"], "noise"),
        (vec!["run", "--expert-noise", "wobbly:1"], "wobbly"),
        (
            vec!["run", "--mdp", "missing.json", "--utility", "u.json"],
            "missing.json",
        ),
        (
            vec!["run", "--mdp", "bad.json", "--utility", "u.json"],
            "transitions[0][0]",
        ),
        (
            vec!["run", "--mdp", "good.json", "--utility", "short.json"],
            "short.json",
        ),
        (vec!["run", "--utility", "u.json"], "--mdp"),
    ];
    std::fs::write(
        p.join("bad.json"),
        r#"{"format": "ibps-mdp/1", "num_states": 2, "num_actions": 1, "start": [[0, 1]],
            "transitions": [[[[0, 0.5]]], [[[1, 1.0]]]]}"#,
    )
    .unwrap();
    std::fs::write(
        p.join("good.json"),
        r#"{"format": "ibps-mdp/1", "num_states": 2, "num_actions": 2, "start": [[0, 1]],
            "transitions": [[[[0, 1.0]], [[1, 1.0]]], [[[1, 1.0]], [[0, 1.0]]]]}"#,
    )
    .unwrap();
    std::fs::write(
        p.join("short.json"),
        r#"{"format": "ibps-utility/1", "weights": [1]}"#,
    )
    .unwrap();
    std::fs::write(
        p.join("u.json"),
        r#"{"format": "ibps-utility/1", "weights": [0, 1]}"#,
    )
    .unwrap();
    for (args, needle) in cases {
        let o = ibps(p, &args);
        assert!(!o.status.success(), "{args:?} should fail");
        let e = stderr(&o);
        assert!(e.contains(needle), "{args:?}: expected `{needle}` in: {e}");
        assert!(!e.contains("panicked"), "{args:?} panicked: {e}");
    }
}

#[test]
fn run_learns_on_a_user_mdp_file() {
    // A 2-state chain where action 1 moves to the rewarding state 1 and stays there.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path();
    std::fs::write(
        p.join("chain.json"),
        r#"{"format": "ibps-mdp/1", "name": "chain", "num_states": 2, "num_actions": 2, "start": [[0, 1]],
            "transitions": [[[[0, 1.0]], [[1, 1.0]]], [[[0, 1.0]], [[1, 1.0]]]]}"#,
    )
    .unwrap();
    std::fs::write(
        p.join("u.json"),
        r#"{"format": "ibps-utility/1", "weights": [0, 1]}"#,
    )
    .unwrap();
    let mut args = vec![
        "run",
        "--mdp",
        "chain.json",
        "--utility",
        "u.json",
        "--interactions",
        "8",
        "--out",
        "r.jsonl",
    ];
    args.extend_from_slice(SMALL);
    let o = ibps(p, &args);
    assert!(o.status.success(), "{}", stderr(&o));
    let rows = rows_without_timing(&p.join("r.jsonl"));
    let last = rows.last().unwrap();
    let (t, opt) = (
        last["true_utility"].as_f64().unwrap(),
        last["optimal_true_utility"].as_f64().unwrap(),
    );
    assert!(t >= 0.99 * opt, "true utility {t} of {opt}");
}

#[test]
fn a_reader_that_closes_the_pipe_early_ends_the_run_quietly() {
    use std::io::{BufRead, BufReader};
    use std::process::Stdio;
    let dir = tempfile::tempdir().unwrap();
    // Enough rows (well over a pipe's 64 KiB buffer) that the writer meets the closed pipe.
    let mut child = Command::new(env!("CARGO_BIN_EXE_ibps"))
        .current_dir(dir.path())
        .args(["run", "--runs", "2", "--interactions", "300"])
        .args(SMALL)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run ibps");
    let mut first = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut first)
        .unwrap();
    assert!(first.starts_with("{\"header\""), "{first}");
    // the reader is gone, as `ibps run | head -n 1` leaves it
    let out = child.wait_with_output().unwrap();
    let err = stderr(&out);
    assert!(out.status.success(), "{:?}: {err}", out.status);
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn the_binarys_default_settings_are_the_engines() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("defaults.jsonl");
    let o = ibps(
        dir.path(),
        &[
            "run",
            "--interactions",
            "1",
            "-q",
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&out).unwrap();
    let line: serde_json::Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
    let header = &line["header"];
    let setting = &header["settings"][0];
    // The simulated expert never says "can't tell": the default is fitted to it.
    let mut fitted = ibps::Settings::default();
    fitted.posterior.cant_tell = 0.0;
    assert_eq!(setting["learner"], serde_json::to_value(fitted).unwrap());
    assert_eq!(
        setting["teacher"]["noise"],
        serde_json::to_value(ibps::Noise::default()).unwrap()
    );
    assert_eq!(header["interactions"], 1);
    assert_eq!(header["seed"], 0);
}

#[test]
fn a_lapse_given_on_the_command_line_reaches_the_header_and_a_bad_one_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let o = ibps(
        dir.path(),
        &[
            &[
                "run",
                "--interactions",
                "3",
                "--lapse",
                "0.1",
                "--out",
                "lapse.jsonl",
            ][..],
            SMALL,
        ]
        .concat(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(dir.path().join("lapse.jsonl")).unwrap();
    let line: serde_json::Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
    assert_eq!(line["header"]["settings"][0]["learner"]["lapse"], 0.1);
    assert_eq!(text.lines().count(), 4, "a header and three rows");
    // without the flag the header has no lapse, as before it existed
    let o = ibps(
        dir.path(),
        &[
            &["run", "--interactions", "1", "--out", "none.jsonl"][..],
            SMALL,
        ]
        .concat(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(dir.path().join("none.jsonl")).unwrap();
    assert!(!text.lines().next().unwrap().contains("lapse"));
    let o = ibps(
        dir.path(),
        &["run", "--interactions", "1", "--lapse", "1.5"],
    );
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(err.contains("lapse") && err.contains("[0, 1)"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn a_short_discount_given_on_the_command_line_is_warned_of_and_the_papers_is_not() {
    let dir = tempfile::tempdir().unwrap();
    let runs = std::cell::Cell::new(0);
    let run = |extra: &[&str]| {
        runs.set(runs.get() + 1);
        let out = format!("out{}.jsonl", runs.get());
        // 300 steps, the default horizon; few particles and restarts for speed.
        let mut args = vec![
            "run",
            "--interactions",
            "1",
            "-q",
            "--out",
            &out,
            "--particles",
            "100",
            "--restarts",
            "2",
            "--samples",
            "1",
        ];
        args.extend_from_slice(extra);
        let o = ibps(dir.path(), &args);
        assert!(o.status.success(), "{}", stderr(&o));
        stderr(&o)
    };
    let short = run(&["--gamma", "0.95"]);
    assert!(
        short.contains("warning: gamma = 0.95 weighs step 150 of a 300-step demonstration"),
        "{short}"
    );
    assert!(short.contains("leave gamma out"), "{short}");
    for quiet in [
        &[][..],
        &["--preset", "paper", "--gamma", "0.95"][..],
        &["--gamma", "0.999"][..],
    ] {
        let err = run(quiet);
        assert!(!err.contains("gamma ="), "{quiet:?}: {err}");
    }
}

#[test]
fn run_with_choose_writes_one_row_per_demonstration_judged_and_records_the_choice() {
    let dir = tempfile::tempdir().unwrap();
    let run = |choose: &str, out: &str| {
        let mut args = vec![
            "run",
            "--interactions",
            "7",
            "--seed",
            "3",
            "--no-timing",
            "--choose",
            choose,
            "--out",
            out,
        ];
        args.extend_from_slice(SMALL);
        let o = ibps(dir.path(), &args);
        assert!(o.status.success(), "{}", stderr(&o));
        std::fs::read_to_string(dir.path().join(out)).unwrap()
    };
    let text = run("3", "c3.jsonl");
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 1 + 7, "one row per demonstration judged");
    let header: serde_json::Value = serde_json::from_str(lines[0]).unwrap();
    assert_eq!(header["header"]["settings"][0]["choose"], 3);
    for (i, l) in lines[1..].iter().enumerate() {
        let v: serde_json::Value = serde_json::from_str(l).unwrap();
        assert_eq!(v["interaction"], i + 1);
        assert!(v.get("shown").is_none(), "shown is interaction + 1");
    }
    assert_eq!(run("3", "again.jsonl"), text, "reproducible");
    // a choice of 1 is the pairwise run, header included
    let one = run("1", "c1.jsonl");
    assert!(!one.lines().next().unwrap().contains("choose"));
    let mut args = vec![
        "run",
        "--interactions",
        "7",
        "--seed",
        "3",
        "--no-timing",
        "--out",
        "p.jsonl",
    ];
    args.extend_from_slice(SMALL);
    assert!(ibps(dir.path(), &args).status.success());
    assert_eq!(
        std::fs::read_to_string(dir.path().join("p.jsonl")).unwrap(),
        one
    );
    // out of range
    let mut args = vec!["run", "--interactions", "2", "--choose", "0"];
    args.extend_from_slice(SMALL);
    let o = ibps(dir.path(), &args);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("choose"), "{}", stderr(&o));
}

#[test]
fn run_teaches_the_grid_on_nearness_features_and_refuses_bad_decays() {
    let dir = tempfile::tempdir().unwrap();
    let mut args = vec![
        "run",
        "--interactions",
        "4",
        "--nearness",
        "0.5",
        "--out",
        "n.jsonl",
    ];
    args.extend_from_slice(SMALL);
    let o = ibps(dir.path(), &args);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(dir.path().join("n.jsonl")).unwrap();
    let header: serde_json::Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
    let env = &header["header"]["settings"][0]["environment"];
    assert_eq!(env["nearness"], 0.5, "{header}");
    assert_eq!(text.lines().count(), 1 + 4);
    // the expert's utility of each cell is the one-hot grid's up to its scale: the same optimal
    // policy, whose true utility is the one-hot one's times |2^-d| over the cells (1.33203125),
    // the unit weight on the goal against w* ~ 2^-d normalised
    let optimum = |file: &str| -> f64 {
        let text = std::fs::read_to_string(dir.path().join(file)).unwrap();
        let row: serde_json::Value = serde_json::from_str(text.lines().nth(1).unwrap()).unwrap();
        row["optimal_true_utility"].as_f64().unwrap()
    };
    let mut args = vec!["run", "--interactions", "4", "--out", "c.jsonl"];
    args.extend_from_slice(SMALL);
    let o = ibps(dir.path(), &args);
    assert!(o.status.success(), "{}", stderr(&o));
    let ratio = optimum("n.jsonl") / optimum("c.jsonl");
    assert!((ratio - 1.332_031_25).abs() < 1e-9, "{ratio}");
    for (bad, needle) in [("1.5", "(0, 1)"), ("0", "(0, 1)")] {
        let mut args = vec!["run", "--interactions", "2", "--nearness", bad];
        args.extend_from_slice(SMALL);
        let o = ibps(dir.path(), &args);
        assert!(!o.status.success());
        assert!(stderr(&o).contains(needle), "{bad}: {}", stderr(&o));
    }
    let o = ibps(
        dir.path(),
        &[
            "run",
            "--nearness",
            "0.5",
            "--tiles",
            "2",
            "--interactions",
            "2",
        ],
    );
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--tiles"), "{}", stderr(&o));
}
