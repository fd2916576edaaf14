use std::path::{Path, PathBuf};

use ibps_lab::config::Plan;
use ibps_lab::merge::merge;
use ibps_lab::records::Shard;
use ibps_lab::{SweepOptions, sweep};

/// Two settings x 3 runs x 8 interactions at small sizes.
pub const SMALL: &str = concat!("seed = 7\n", include_str!("../small-sweep.toml"));

fn plan(text: &str) -> Plan {
    Plan::parse(text, "small.toml", PathBuf::from("."), &[]).expect("valid plan")
}

fn opts(out: &Path, shard: Option<Shard>, threads: usize) -> SweepOptions {
    SweepOptions {
        out: out.to_path_buf(),
        shard,
        threads: Some(threads),
        timing: false,
        command: "sweep",
    }
}

fn run(text: &str, out: &Path, threads: usize) -> String {
    sweep(&plan(text), &opts(out, None, threads), &()).expect("sweep runs");
    std::fs::read_to_string(out).expect("results written")
}

#[test]
fn same_seed_reproduces_a_sweep_whatever_the_thread_count() {
    let dir = tempfile::tempdir().expect("temp dir");
    let one = run(SMALL, &dir.path().join("one.jsonl"), 1);
    let two = run(SMALL, &dir.path().join("two.jsonl"), 2);
    assert_eq!(one, two, "1 and 2 threads must give the same file");
    assert_eq!(one.lines().count(), 1 + 2 * 3 * 8);
    let other = run(
        &SMALL.replace("seed = 7", "seed = 8"),
        &dir.path().join("other.jsonl"),
        2,
    );
    assert_ne!(one, other, "another seed gives other results");
}

#[test]
fn resume_after_a_kill_gives_the_uninterrupted_results() {
    let dir = tempfile::tempdir().expect("temp dir");
    let full = run(SMALL, &dir.path().join("full.jsonl"), 2);
    // A kill mid-write: some complete runs, a partial run, and half a line at the end.
    for cut in [
        full.len() * 2 / 3 + 17,
        full.find('\n').expect("header") + 40,
    ] {
        let killed = dir.path().join(format!("killed-{cut}.jsonl"));
        std::fs::write(&killed, &full[..cut]).expect("write");
        let summary = sweep(&plan(SMALL), &opts(&killed, None, 2), &()).expect("resume");
        assert_eq!(summary.jobs, 6);
        assert_eq!(summary.skipped + summary.ran, 6);
        assert_eq!(
            std::fs::read_to_string(&killed).expect("read"),
            full,
            "resumed at byte {cut}"
        );
    }
    // Killed while writing the header: starts afresh.
    let killed = dir.path().join("killed-header.jsonl");
    std::fs::write(&killed, &full[..20]).expect("write");
    sweep(&plan(SMALL), &opts(&killed, None, 2), &()).expect("restart");
    assert_eq!(std::fs::read_to_string(&killed).expect("read"), full);
    // Re-running a finished sweep runs nothing and changes nothing.
    let again = dir.path().join("full.jsonl");
    let s = sweep(&plan(SMALL), &opts(&again, None, 2), &()).expect("rerun");
    assert_eq!((s.ran, s.skipped), (0, 6));
    assert_eq!(std::fs::read_to_string(&again).expect("read"), full);
}

#[test]
fn shards_merged_equal_the_unsharded_sweep() {
    let dir = tempfile::tempdir().expect("temp dir");
    let full = run(SMALL, &dir.path().join("full.jsonl"), 2);
    let shards: Vec<PathBuf> = (1..=4)
        .map(|i| {
            let p = dir.path().join(format!("shard-{i}.jsonl"));
            let s = Shard { index: i, count: 4 };
            sweep(&plan(SMALL), &opts(&p, Some(s), 1), &()).expect("shard runs");
            p
        })
        .collect();
    let merged = dir.path().join("merged.jsonl");
    // Inputs in any order, one given twice: duplicates are dropped.
    let mut inputs = shards.clone();
    inputs.reverse();
    inputs.push(shards[0].clone());
    let m = merge(&inputs, &merged).expect("merge");
    assert_eq!((m.runs, m.missing), (6, 0));
    assert_eq!(std::fs::read_to_string(&merged).expect("read"), full);
}

#[test]
fn a_different_sweep_never_overwrites_a_results_file() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("r.jsonl");
    let before = run(SMALL, &out, 2);
    let other = SMALL.replace("restarts = 5", "restarts = 4");
    let e = sweep(&plan(&other), &opts(&out, None, 2), &()).expect_err("refused");
    assert!(format!("{e:#}").contains("different sweep"), "{e:#}");
    assert_eq!(std::fs::read_to_string(&out).expect("read"), before);
    // Shards of different sweeps do not merge.
    let b = dir.path().join("b.jsonl");
    run(&other, &b, 2);
    assert!(merge(&[out, b], &dir.path().join("m.jsonl")).is_err());
}

#[test]
fn reaching_rows_carry_goal_visits_and_plot_them() {
    let dir = tempfile::tempdir().expect("temp dir");
    let text = r#"
runs = 2
interactions = 3

[environment]
kind = "reaching"
model_samples = 3000
goal_rollouts = 2

[learner]
particles = 200
rejuvenate = false
restarts = 3
horizon = 30
samples = 2

[[setting]]
label = "reaching"
"#;
    let out = dir.path().join("r.jsonl");
    run(text, &out, 2);
    let study = ibps_lab::stats::Study::read(&out).expect("readable");
    assert_eq!(study.runs.len(), 2);
    assert!(study.runs.iter().all(|r| {
        r.goal_visits
            .as_ref()
            .is_some_and(|g| g.len() == 3 && g.iter().all(|x| (0.0..=1.0).contains(x)))
    }));
    let figs = dir.path().join("figs");
    let written = ibps_lab::plot::plot_all(&study, &figs, &Default::default()).expect("plots");
    assert!(written.contains(&figs.join("goal-visits.png")));
    assert!(
        std::fs::read_to_string(figs.join("goal-visits.svg"))
            .expect("svg")
            .contains("reaching (2 runs)")
    );
}

#[test]
fn every_shipped_experiment_file_is_valid() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../experiments");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let plan =
                Plan::load(&path, &[]).unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
            assert!(
                !plan.settings.is_empty() && plan.runs > 0,
                "{}",
                path.display()
            );
            n += 1;
        }
    }
    assert!(
        n >= 6,
        "found only {n} experiment files in {}",
        dir.display()
    );
}

#[test]
fn runs_that_stop_with_an_error_are_recorded_and_count_as_done() {
    // A noiseless agent facing a fallible teacher meets a contradiction in some runs.
    let text = SMALL
        .replace("runs = 3", "runs = 6")
        .replace("interactions = 8", "interactions = 25")
        .replace(
            "learner = { agent_noise = \"ridge-integrated:1\" }",
            "learner = { agent_noise = \"noiseless\" }",
        )
        .replace(
            "ridge-integrated:1/4\" }\nlearner",
            "ridge-integrated:1\" }\nlearner",
        );
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("failing.jsonl");
    let err = sweep(&plan(&text), &opts(&out, None, 2), &()).expect_err("some runs fail");
    assert!(format!("{err:#}").contains("failure records"), "{err:#}");
    let file = ibps_lab::records::ResultsFile::read(&out).expect("readable");
    assert!(
        !file.failures.is_empty(),
        "a noiseless agent should meet a contradiction"
    );
    let done = file.done_runs();
    assert_eq!(
        done.len(),
        2 * 6,
        "every run is complete or recorded as failed"
    );
    for f in &file.failures {
        assert_eq!(f.failure.setting, "ME=1/4 MA=1");
        assert!(!file.complete_runs().contains(&f.key));
        assert!(f.failure.error.contains("consistent") || !f.failure.error.is_empty());
    }
    // Resuming does not redo them, and the table lists them.
    let before = std::fs::read_to_string(&out).expect("read");
    let _ = sweep(&plan(&text), &opts(&out, None, 2), &());
    assert_eq!(before, std::fs::read_to_string(&out).expect("read"));
    let study = ibps_lab::stats::Study::read(&out).expect("study");
    let md = ibps_lab::table::markdown(&study, &[], &[]).expect("table");
    assert!(md.contains("stopped with an error"), "{md}");
}
