//! One selection step beyond the paper's 25 states: N x N grid worlds with the paper's dynamics
//! and K x K tile features (D = 16-25), 2,000 particles, R = 50 restarts, m = 10 sampled
//! trajectories per candidate, the other settings the paper's.
//!
//! `cargo bench -p ibps --bench scale`; figures and their reading are in `BENCHMARKS.md`.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use ibps::rng::{role, stream};
use ibps::{GridWorld, Learner, Noise, Settings, SimulatedExpert, run_simulated};

/// (side, tiles): 25 states one-hot (the paper's grid), then 400, 2,500 and 10,000 states.
const WORLDS: [(usize, Option<usize>); 4] =
    [(5, None), (20, Some(4)), (50, Some(5)), (100, Some(5))];

/// A learner after 10 interactions of a seeded simulated session (the paper's EUS throughout).
fn learner_after(side: usize, tiles: Option<usize>, t: usize) -> Learner {
    let g = GridWorld::square(side);
    let mdp = g.build_tiled(tiles).expect("grid");
    let settings = Settings {
        particles: 2_000,
        ..Settings::default()
    };
    let mut learner = Learner::new(mdp.clone(), settings, 1).expect("settings");
    let mut expert = SimulatedExpert::new(
        &g.true_utility_tiled(tiles).expect("tiles"),
        Noise::RidgeIntegrated(0.25),
        stream(1, &[role::EXPERT]),
    )
    .expect("expert");
    let mut world = stream(1, &[role::WORLD]);
    run_simulated(&mdp, &mut learner, &mut expert, t, &mut world, &mut ()).expect("session");
    learner
}

fn benches(c: &mut Criterion) {
    let mut group = c.benchmark_group("select_step");
    group.sample_size(10);
    for (side, tiles) in WORLDS {
        let learner = learner_after(side, tiles, 10);
        let id = format!("{}_states_d{}", side * side, learner.mdp().dim());
        group.bench_function(BenchmarkId::from_parameter(id), |b| {
            b.iter(|| black_box(learner.selection().expect("select")))
        });
    }
    group.finish();
}

criterion_group!(scale, benches);
criterion_main!(scale);
