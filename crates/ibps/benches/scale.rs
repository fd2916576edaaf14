//! One selection step beyond the paper's 25 states: N x N grid worlds with the paper's dynamics
//! and K x K tile features (D = 16-25), 2,000 particles, R = 50 restarts, m = 10 sampled
//! trajectories per candidate, the other settings the paper's.
//!
//! `cargo bench -p ibps --bench scale`; figures and their reading are in `BENCHMARKS.md`.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};

/// (side, tiles): 25 states one-hot (the paper's grid), then 400, 2,500 and 10,000 states.
const WORLDS: [(usize, Option<usize>); 4] =
    [session::PAPER, (20, Some(4)), (50, Some(5)), (100, Some(5))];

#[path = "shared/session.rs"]
mod session;

fn benches(c: &mut Criterion) {
    let mut group = c.benchmark_group("select_step");
    group.sample_size(10);
    for (side, tiles) in WORLDS {
        let learner = session::learner_after((side, tiles), 10, 2_000);
        let id = format!("{}_states_d{}", side * side, learner.mdp().dim());
        group.bench_function(BenchmarkId::from_parameter(id), |b| {
            b.iter(|| black_box(learner.selection().expect("select")))
        });
    }
    group.finish();
}

criterion_group!(scale, benches);
criterion_main!(scale);
