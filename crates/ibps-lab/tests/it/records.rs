//! The optional metrics of `[record]`: off, a sweep writes what it always wrote; on, rows carry
//! `alignment` and the header `random_true_utility` for tabular worlds, and nothing else changes.

use std::path::PathBuf;

use ibps::Mdp;
use ibps_lab::config::Plan;
use ibps_lab::records::ResultsFile;
use ibps_lab::world::uniform_random_features;
use ibps_lab::{SweepOptions, sweep};

use crate::sweeps::SMALL;

fn run(text: &str, out: &std::path::Path) -> ResultsFile {
    let plan = Plan::parse(text, "small.toml", PathBuf::from("."), &[]).expect("valid plan");
    let opts = SweepOptions {
        out: out.to_path_buf(),
        shard: None,
        threads: Some(2),
        timing: false,
        command: "sweep",
    };
    sweep(&plan, &opts, &()).expect("sweep runs");
    ResultsFile::read(out).expect("results")
}

const WITH_RECORD: &str = "[record]\nalignment = true\nrandom_baseline = true\n\n";

#[test]
fn record_options_add_alignment_and_the_random_baseline_and_change_nothing_else() {
    let dir = tempfile::tempdir().expect("temp dir");
    let plain_path = dir.path().join("plain.jsonl");
    let plain = run(SMALL, &plain_path);
    let text = std::fs::read_to_string(&plain_path).expect("read");
    assert!(!text.contains("alignment") && !text.contains("random_true_utility"));
    assert!(!text.contains("\"record\""));

    // After the top-level keys, before the first table.
    let with = SMALL.replacen("[learner]", &format!("{WITH_RECORD}[learner]"), 1);
    let rich = run(&with, &dir.path().join("rich.jsonl"));
    assert!(rich.header.record.alignment && rich.header.record.random_baseline);
    assert_eq!(rich.lines.len(), plain.lines.len());
    for (a, b) in rich.lines.iter().zip(&plain.lines) {
        let c = a.row.alignment.expect("every row has an alignment");
        assert!((-1.0 - 1e-12..=1.0 + 1e-12).contains(&c), "cosine {c}");
        let mut stripped = a.row.clone();
        stripped.alignment = None;
        assert_eq!(stripped, b.row, "only the alignment is new");
    }
    for s in &rich.header.settings {
        let random = s.random_true_utility.expect("a tabular random baseline");
        let optimal = rich.lines[0].row.record.optimal_true_utility;
        assert!(random < optimal, "random {random} < optimal {optimal}");
    }
    // The posterior mean's direction is learnt: the last alignment beats the first on average.
    let mean = |t: usize| {
        let xs: Vec<f64> = rich
            .lines
            .iter()
            .filter(|l| l.row.record.interaction == t)
            .map(|l| l.row.alignment.unwrap())
            .collect();
        xs.iter().sum::<f64>() / xs.len() as f64
    };
    assert!(mean(8) > mean(1), "{} > {}", mean(8), mean(1));
}

#[test]
fn the_uniformly_random_policys_features_are_exact() {
    // Action 0 stays, action 1 switches; start in state 0. Over H = 3: visits (2, 1).
    let t = vec![
        vec![vec![(0, 1.0)], vec![(1, 1.0)]],
        vec![vec![(1, 1.0)], vec![(0, 1.0)]],
    ];
    let mdp = Mdp::new(2, 2, &t, &[(0, 1.0)]).expect("valid MDP");
    let u = uniform_random_features(&mdp, 3, 1.0, false);
    assert!(
        (u[0] - 2.0).abs() < 1e-12 && (u[1] - 1.0).abs() < 1e-12,
        "{u:?}"
    );
    let u = uniform_random_features(&mdp, 3, 0.5, true);
    // Discounted visits (1 + 0.5 * 0.5 + 0.25 * 0.5, 0.5 * 0.5 + 0.25 * 0.5) / 1.75.
    assert!((u[0] - 1.375 / 1.75).abs() < 1e-12, "{u:?}");
    assert!((u[1] - 0.375 / 1.75).abs() < 1e-12, "{u:?}");
}
