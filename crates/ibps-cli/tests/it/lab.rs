//! `ibps sweep`, `merge`, `plot` and `table`, run for real in a temporary directory.

use std::path::Path;
use std::process::Command;

const SMALL: &str = concat!(
    "seed = 3\n",
    include_str!("../../../ibps-lab/tests/small-sweep.toml")
);

fn ibps(dir: &Path, args: &[&str]) -> std::process::Output {
    let out = Command::new(env!("CARGO_BIN_EXE_ibps"))
        .current_dir(dir)
        .args(args)
        .output()
        .expect("the binary runs");
    assert!(
        out.status.success(),
        "ibps {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn read(p: impl AsRef<Path>) -> String {
    std::fs::read_to_string(p).expect("readable")
}

#[test]
fn sweep_resumes_shards_merge_and_plots() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    std::fs::write(dir.join("small.toml"), SMALL).expect("write");
    ibps(
        dir,
        &[
            "sweep",
            "small.toml",
            "--out",
            "full.jsonl",
            "--no-timing",
            "-q",
        ],
    );
    let full = read(dir.join("full.jsonl"));
    assert_eq!(full.lines().count(), 1 + 2 * 3 * 8);

    // Killed mid-write: resume gives the same file.
    std::fs::write(dir.join("killed.jsonl"), &full[..full.len() / 2 + 11]).expect("write");
    ibps(
        dir,
        &[
            "sweep",
            "small.toml",
            "--out",
            "killed.jsonl",
            "--no-timing",
            "-q",
        ],
    );
    assert_eq!(read(dir.join("killed.jsonl")), full);

    // Shards, merged, give the same file; so does another thread count.
    for i in ["1/2", "2/2"] {
        let out = format!("shard-{}.jsonl", &i[..1]);
        ibps(
            dir,
            &[
                "sweep",
                "small.toml",
                "--out",
                &out,
                "--shard",
                i,
                "--no-timing",
                "-q",
                "--threads",
                "1",
            ],
        );
    }
    ibps(
        dir,
        &[
            "merge",
            "shard-2.jsonl",
            "shard-1.jsonl",
            "--out",
            "merged.jsonl",
        ],
    );
    assert_eq!(read(dir.join("merged.jsonl")), full);

    // Plots: valid PNG and SVG files naming the series.
    ibps(dir, &["plot", "full.jsonl", "--out-dir", "figs"]);
    for name in [
        "true-utility",
        "expert-error",
        "posterior-mean",
        "posterior-heatmap",
    ] {
        let png = std::fs::read(dir.join(format!("figs/{name}.png"))).expect("png written");
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{name}.png is a PNG");
        let svg = read(dir.join(format!("figs/{name}.svg")));
        roxmltree::Document::parse(&svg).unwrap_or_else(|e| panic!("{name}.svg is not XML: {e}"));
    }
    let svg = read(dir.join("figs/true-utility.svg"));
    for series in [
        "ME=1/4 MA=1 (3 runs)",
        "ME=1/4 MA=1/4 (3 runs)",
        "optimal policy",
    ] {
        assert!(svg.contains(series), "true-utility.svg names {series}");
    }
    assert!(read(dir.join("figs/expert-error.svg")).contains("ME=1/4 MA=1/4"));
    // No goal_visits in grid-world rows: no goal-visits figure.
    assert!(!dir.join("figs/goal-visits.png").exists());

    // The table.
    let out = ibps(
        dir,
        &[
            "table",
            "full.jsonl",
            "--compare",
            "ME=1/4 MA=1,ME=1/4 MA=1/4",
        ],
    );
    let md = String::from_utf8(out.stdout).expect("utf-8");
    assert!(md.contains("interactions to 90% of optimal"), "{md}");
    assert!(md.contains("| ME=1/4 MA=1 − ME=1/4 MA=1/4 | 3 |"), "{md}");
}

#[test]
fn run_is_a_one_setting_sweep_with_the_same_seeds() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    std::fs::write(dir.join("small.toml"), SMALL).expect("write");
    ibps(
        dir,
        &[
            "sweep",
            "small.toml",
            "--out",
            "sweep.jsonl",
            "--no-timing",
            "-q",
        ],
    );
    ibps(
        dir,
        &[
            "run",
            "--runs",
            "3",
            "--interactions",
            "8",
            "--seed",
            "3",
            "--setting",
            "ME=1/4 MA=1",
            "--expert-noise",
            "ridge-integrated:0.25",
            "--agent-noise",
            "ridge-integrated:1",
            "--particles",
            "200",
            "--thin",
            "5",
            "--restarts",
            "5",
            "--horizon",
            "50",
            "--samples",
            "2",
            "--no-timing",
            "-q",
            "--out",
            "run.jsonl",
        ],
    );
    let rows = |t: String| -> Vec<String> {
        t.lines()
            .skip(1)
            .filter(|l| l.contains("\"setting\":\"ME=1/4 MA=1\""))
            .map(String::from)
            .collect()
    };
    let (a, b) = (
        rows(read(dir.join("sweep.jsonl"))),
        rows(read(dir.join("run.jsonl"))),
    );
    assert_eq!(a.len(), 24);
    assert_eq!(a, b, "`ibps run` and `ibps sweep` agree row for row");
    // Without --out, run writes the same format to standard output.
    let out = ibps(
        dir,
        &[
            "run",
            "--interactions",
            "2",
            "--particles",
            "200",
            "--thin",
            "5",
            "--restarts",
            "3",
            "--horizon",
            "30",
            "-q",
        ],
    );
    let text = String::from_utf8(out.stdout).expect("utf-8");
    assert!(text.starts_with("{\"header\":{\"format\":\"ibps-results/1\",\"command\":\"run\""));
    assert_eq!(text.lines().count(), 3);
}

#[test]
fn bad_sweep_files_are_errors_naming_file_and_line() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    std::fs::write(
        dir.join("bad.toml"),
        SMALL.replace("thin = 5", "thin = 5\nthinn = 4"),
    )
    .expect("write");
    let out = Command::new(env!("CARGO_BIN_EXE_ibps"))
        .current_dir(dir)
        .args(["sweep", "bad.toml", "--out", "x.jsonl", "-q"])
        .output()
        .expect("runs");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.toml:") && err.contains("thinn"), "{err}");
    // A results file with a broken row in the middle names its line.
    std::fs::write(dir.join("small.toml"), SMALL).expect("write");
    ibps(dir, &["sweep", "small.toml", "--out", "r.jsonl", "-q"]);
    let mut lines: Vec<String> = read(dir.join("r.jsonl"))
        .lines()
        .map(String::from)
        .collect();
    lines[3] = "{\"setting\": 1}".into();
    std::fs::write(dir.join("r.jsonl"), lines.join("\n") + "\n").expect("write");
    let out = Command::new(env!("CARGO_BIN_EXE_ibps"))
        .current_dir(dir)
        .args(["table", "r.jsonl"])
        .output()
        .expect("runs");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("r.jsonl:4"));
}

/// The repository's `scripts/` folder.
fn scripts() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts")
}

#[test]
fn the_cluster_recipes_merge_to_the_unsharded_sweep() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    // with the lane sampler too, so the recipe is tested on the fast chain
    let small = SMALL.replace("samples = 2", "samples = 2\nsampler = \"lanes\"");
    std::fs::write(dir.join("small.toml"), &small).expect("write");
    ibps(
        dir,
        &[
            "sweep",
            "small.toml",
            "--out",
            "full.jsonl",
            "--no-timing",
            "-q",
        ],
    );
    let full = read(dir.join("full.jsonl"));
    assert!(full.contains("\"sampler\":\"lanes\""));
    let bin = env!("CARGO_BIN_EXE_ibps");
    // One host: N shards side by side (GNU parallel, or xargs -P without it), then merged.
    let out = Command::new("bash")
        .arg(scripts().join("sweep-parallel.sh"))
        .args(["small.toml", "parallel.jsonl", "4", "--no-timing", "-q"])
        .env("IBPS", bin)
        .current_dir(dir)
        .output()
        .expect("bash runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(read(dir.join("parallel.jsonl")), full);
    // Slurm: each array task as sbatch would start it (an array 0-2, so task i runs shard
    // i + 1 of 3), then the merge the submit script queues after them.
    for task in 0..3 {
        let out = Command::new("bash")
            .arg(scripts().join("slurm-sweep.sbatch"))
            .args(["small.toml", "shards", "--no-timing", "-q"])
            .env("IBPS", bin)
            .env("SLURM_ARRAY_TASK_ID", task.to_string())
            .env("SLURM_ARRAY_TASK_MIN", "0")
            .env("SLURM_ARRAY_TASK_COUNT", "3")
            .env("SLURM_CPUS_PER_TASK", "1")
            .current_dir(dir)
            .output()
            .expect("bash runs");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    ibps(
        dir,
        &[
            "merge",
            "shards/shard-1.jsonl",
            "shards/shard-2.jsonl",
            "shards/shard-3.jsonl",
            "--out",
            "slurm.jsonl",
        ],
    );
    assert_eq!(read(dir.join("slurm.jsonl")), full);
    // outside an array the task script refuses to run
    let out = Command::new("bash")
        .arg(scripts().join("slurm-sweep.sbatch"))
        .args(["small.toml", "shards"])
        .env("IBPS", bin)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .current_dir(dir)
        .output()
        .expect("bash runs");
    assert!(!out.status.success());
}
