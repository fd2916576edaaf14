//! One selection over a pool of candidate behaviours: n = 10,000 particles, R = 50 restarts,
//! `K_max = 20`, after 20 judgments of a simulated expert, for 10^4 candidates with D = 8 and
//! 10^5 candidates with D = 32 (features uniform in [-1, 1]); and the parts of it: one argmax
//! pass of 50 utilities over the pool, and scoring one candidate against the particles.
//!
//! `cargo bench -p ibps --bench pool`; figures and their reading are in `BENCHMARKS.md`.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use ibps::expert::SimulatedExpert;
use ibps::pool::{Pool, PoolLearner, run_pool_simulated};
use ibps::rng::{role, stream};
use ibps::{Noise, Settings};
use rand::RngExt;

/// (candidates, D)
const POOLS: [(usize, usize); 2] = [(10_000, 8), (100_000, 32)];

fn pool(n: usize, dim: usize) -> Pool {
    let mut rng = stream(7, &[n as u64, dim as u64]);
    let data: Vec<f64> = (0..n * dim)
        .map(|_| rng.random::<f64>() * 2.0 - 1.0)
        .collect();
    Pool::from_flat(data, dim).expect("a valid pool")
}

/// A learner after 20 judgments of an expert with `M_E = 1/4` (rejuvenated with a short chain:
/// the selection's cost depends on the particles, not on how they were drawn).
fn learner(n: usize, dim: usize) -> PoolLearner {
    let mut settings = Settings::PAPER;
    settings.posterior.particles = 10_000;
    settings.posterior.thin = 5;
    settings.posterior.rejuvenation = ibps::Rejuvenation::ResampleMove;
    let mut learner = PoolLearner::new(pool(n, dim), settings, 3).expect("learner");
    let w_star: Vec<f64> = (0..dim).map(|j| ((j * 7 % 5) as f64) - 2.0).collect();
    let mut expert = SimulatedExpert::new(
        &w_star,
        Noise::RidgeIntegrated(0.25),
        stream(3, &[role::EXPERT]),
    )
    .expect("expert");
    run_pool_simulated(&mut learner, &mut expert, 20, &mut |_, _| {}).expect("session");
    learner
}

fn benches(c: &mut Criterion) {
    let mut group = c.benchmark_group("pool_select");
    group.sample_size(10);
    for (n, dim) in POOLS {
        let learner = learner(n, dim);
        let id = format!("{n}x{dim}");
        group.bench_function(BenchmarkId::new("selection", &id), |b| {
            b.iter(|| black_box(learner.selection().expect("select")))
        });
        let post = learner.posterior();
        let ws: Vec<Vec<f64>> = (0..50).map(|i| post.point(i * 97).to_vec()).collect();
        let refs: Vec<&[f64]> = ws.iter().map(Vec::as_slice).collect();
        group.bench_function(BenchmarkId::new("argmax_50", &id), |b| {
            b.iter(|| black_box(learner.pool().argmax_many(&refs).expect("argmax")))
        });
        let scorer = ibps::criteria::Scorer::new(post, learner.u_best().expect("u_best"));
        let u = learner.pool().row(0).to_vec();
        group.bench_function(BenchmarkId::new("score_one", &id), |b| {
            b.iter(|| black_box(scorer.eus_nl(&u)))
        });
        let sel = learner.selection().expect("select").expect("a selection");
        eprintln!(
            "{id}: {} candidates found, {} utilities through the argmax",
            sel.candidates.len(),
            sel.argmaxes
        );
    }
    group.finish();
}

criterion_group!(pool_benches, benches);
criterion_main!(pool_benches);
