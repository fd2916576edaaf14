//! The peers' tasks (benchmarks/dps/, written by scripts/make-dps-tasks.py) load, and their sweep
//! files run.

use std::path::{Path, PathBuf};

use ibps::mdp::{PiOptions, policy_iteration};
use ibps_lab::config::{Override, Plan};
use ibps_lab::world::EnvSpec;
use ibps_lab::{ResultsFile, SweepOptions, sweep};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn riverswim_loads_with_pair_features_and_its_optimum_swims_right() {
    let spec = EnvSpec::File {
        mdp: "benchmarks/dps/riverswim.json".into(),
        utility: "benchmarks/dps/riverswim-utility.json".into(),
    };
    let world = spec.build(&root()).expect("the task loads");
    let mdp = world.env.model().expect("a tabular task");
    assert_eq!((mdp.n_states(), mdp.n_actions(), mdp.dim()), (78, 2, 12));
    let reward = mdp.reward(&world.w_star).expect("reward");
    let opts = PiOptions {
        gamma: 1.0,
        horizon: 51,
        ..PiOptions::default()
    };
    let pi = policy_iteration(mdp, &reward, &opts).expect("solved");
    // In every state reached from the start (s, none), the optimal action is right.
    for s in 0..6 {
        assert_eq!(pi.action(s), 1, "state {s}");
    }
    for task in ["randommdp", "mountaincar"] {
        let spec = EnvSpec::File {
            mdp: format!("benchmarks/dps/{task}.json").into(),
            utility: format!("benchmarks/dps/{task}-utility.json").into(),
        };
        spec.build(&root()).expect("the task loads");
    }
}

#[test]
fn a_dps_sweep_file_runs_one_short_run() {
    let o: Vec<Override> = [
        "runs=1",
        "interactions=2",
        "learner.particles=100",
        "learner.restarts=2",
    ]
    .iter()
    .map(|s| s.parse().expect("override"))
    .collect();
    let plan = Plan::load(&root().join("experiments/dps-riverswim.toml"), &o).expect("valid");
    assert_eq!(plan.settings.len(), 28);
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("r.jsonl");
    let opts = SweepOptions {
        out: out.clone(),
        shard: None,
        threads: Some(2),
        timing: false,
        command: "sweep",
    };
    sweep(&plan, &opts, &()).expect("the sweep runs");
    let file = ResultsFile::read(&out).expect("results");
    assert_eq!(file.lines.len(), 28 * 2);
    assert!(file.lines.iter().all(|l| l.row.alignment.is_some()));
    assert!(
        file.header
            .settings
            .iter()
            .all(|s| s.random_true_utility.is_some())
    );
}
