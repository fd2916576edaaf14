//! Engine benchmarks at the paper's scale (grid world, n = 10,000 particles).
//!
//! `cargo bench -p ibps --bench engine`; figures and their reading are in `BENCHMARKS.md`.

use std::hint::black_box;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use ibps::Noise;
use ibps::posterior::Sampler;
use ibps::posterior::study::{engine, mcmc, smc};
use ibps::posterior::{Diffs, Posterior, PosteriorConfig, Rejuvenation};
use ibps::rng::stream;

#[path = "shared/session.rs"]
mod session;

/// The judgments of a 60-interaction session as difference vectors.
fn benches(c: &mut Criterion) {
    let mut group = c.benchmark_group("paper_scale");
    group.sample_size(20);

    let learner = session::learner_after(session::PAPER, 10, 10_000);
    group.bench_function("select_step_n10000_r50", |b| {
        b.iter(|| black_box(learner.selection().expect("select")))
    });

    let small = session::learner_after(session::PAPER, 60, 10_000);
    let diffs = small.diffs().clone();
    let noise = Noise::RidgeIntegrated(0.25);
    let post = small.posterior().clone();
    let start = post.point(post.best_index()).to_vec();
    let cfg = PosteriorConfig {
        particles: 10_000,
        thin: 500,
        rejuvenation: Rejuvenation::Paper,
        ..PosteriorConfig::default()
    };
    group.sample_size(10);
    // Resample-move from the session's weighted cloud, at 60 and at 200 judgments (the paper's
    // chain at 200 too).
    let rm = PosteriorConfig {
        rejuvenation: Rejuvenation::ResampleMove,
        ..cfg
    };
    let long = session::learner_after(session::PAPER, 200, 10_000);
    for learner in [&small, &long] {
        let diffs = learner.diffs();
        let post = learner.posterior();
        let target = smc::Target {
            n: 10_000,
            dim: diffs.dim,
            diffs,
            noise: &noise,
            cfg: &rm,
            three: false,
        };
        group.bench_function(
            format!(
                "rejuvenate_resample_move_n10000_moves{}_{}judgments",
                rm.moves,
                diffs.len()
            ),
            |b| {
                b.iter(|| {
                    black_box(smc::rejuvenate_with_threads(
                        smc::Start::Cloud {
                            points: post.points(),
                            weights: post.weights(),
                            params: None,
                        },
                        target,
                        |c| stream(9, &[c as u64]),
                        1,
                    ))
                })
            },
        );
    }
    // The paper's chain from the best particle, at 200 and at 60 judgments.
    for learner in [&long, &small] {
        let diffs = learner.diffs();
        let post = learner.posterior();
        let start = post.point(post.best_index()).to_vec();
        group.bench_function(
            format!("rejuvenate_n10000_thin500_{}judgments", diffs.len()),
            |b| {
                b.iter(|| {
                    black_box(engine::rejuvenate_with_threads(
                        &start,
                        diffs,
                        &noise,
                        &cfg,
                        |c| stream(9, &[c as u64]),
                        1,
                    ))
                })
            },
        );
    }
    // The vectorised chain.
    {
        let lane_cfg = PosteriorConfig {
            sampler: Sampler::Lanes,
            ..cfg
        };
        group.bench_function(
            format!("rejuvenate_lanes_n10000_thin500_{}judgments", diffs.len()),
            |b| {
                b.iter(|| {
                    black_box(engine::rejuvenate_with_threads(
                        &start,
                        &diffs,
                        &noise,
                        &lane_cfg,
                        |c| stream(9, &[c as u64]),
                        1,
                    ))
                })
            },
        );
    }
    group.bench_function("metropolis_full_sum_100k_steps", |b| {
        b.iter(|| {
            black_box(mcmc::reference_chain(
                &start,
                &diffs,
                &noise,
                &cfg,
                100_000,
                &mut stream(9, &[]),
            ))
        })
    });

    group.sample_size(50);
    let fresh = Posterior::prior(
        25,
        PosteriorConfig {
            rejuvenate: false,
            ..cfg
        },
        noise,
        &mut stream(2, &[]),
    )
    .expect("prior");
    let one = {
        let mut d = Diffs::new(25);
        d.data.extend_from_slice(diffs.get(0));
        d
    };
    group.bench_function("importance_update_n10000", |b| {
        b.iter_batched(
            || fresh.clone(),
            |mut p| black_box(p.observe(&one, |c| stream(3, &[c as u64])).expect("update")),
            BatchSize::LargeInput,
        )
    });
    {
        let fresh_lanes = Posterior::prior(
            25,
            PosteriorConfig {
                rejuvenate: false,
                sampler: Sampler::Lanes,
                ..cfg
            },
            noise,
            &mut stream(2, &[]),
        )
        .expect("prior");
        group.bench_function("importance_update_lanes_n10000", |b| {
            b.iter_batched(
                || fresh_lanes.clone(),
                |mut p| black_box(p.observe(&one, |c| stream(3, &[c as u64])).expect("update")),
                BatchSize::LargeInput,
            )
        });
    }
    group.finish();
}

criterion_group!(engine, benches);
criterion_main!(engine);
