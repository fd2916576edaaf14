//! CPU time of the importance update (one judgment on a fresh prior in `R^25`,
//! `ridge-integrated`, `M = 1/4`) with the scalar and the lane sampler, and of the lane update's
//! passes on warm buffers (a quick check under load, where wall times say little; the benchmark
//! of record is `benches/engine.rs`, `importance_update`).
//!
//! `cargo run --release -p ibps --features lanes --example update_speed -- [PARTICLES] [REPEATS]`
//!
//! With `ONLY=add` or `ONLY=normalize` it runs that pass alone (for a profiler).

use std::hint::black_box;

use ibps::Noise;
use ibps::posterior::{Diffs, Posterior, PosteriorConfig, Sampler, update};
use ibps::rng::stream;
use rand::RngExt;

/// CPU time of this thread in nanoseconds (the scheduler's account: exact over many calls, not
/// for one short call).
fn cpu_ns() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<u64>().ok())
        .unwrap_or(0) as f64
}

/// Mean CPU time of `f` over `repeats` calls, in microseconds.
fn cpu_us(repeats: usize, mut f: impl FnMut()) -> f64 {
    let t = cpu_ns();
    for _ in 0..repeats {
        f();
    }
    (cpu_ns() - t) / 1e3 / repeats as f64
}

fn main() {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("a number"))
        .collect();
    let n = args.first().copied().unwrap_or(10_000);
    let repeats = args.get(1).copied().unwrap_or(2000);
    let dim = 25;
    let noise = Noise::RidgeIntegrated(0.25);
    let mut rng = stream(4, &[]);
    let mut one = Diffs::new(dim);
    if std::env::var_os("BENCH_JUDGMENT").is_some() {
        // The judgment of the criterion benchmark: the first of a simulated session's archive.
        one.data.extend_from_slice(bench_judgment(n).get(0));
    } else {
        let a: Vec<f64> = (0..dim).map(|_| rng.random::<f64>() / 5.0).collect();
        let b: Vec<f64> = (0..dim).map(|_| rng.random::<f64>() / 5.0).collect();
        one.push(&a, &b);
    }
    let cfg = |sampler| PosteriorConfig {
        particles: n,
        rejuvenate: false,
        sampler,
        ..PosteriorConfig::default()
    };
    let fresh =
        Posterior::prior(dim, cfg(Sampler::Lanes), noise, &mut stream(2, &[])).expect("prior");
    let points = fresh.points();
    let d = one.get(0);
    let z: Vec<f64> = points
        .chunks_exact(dim)
        .map(|p| ibps::sphere::dot(p, d))
        .collect();
    let share = |f: &dyn Fn(f64) -> bool| z.iter().filter(|&&z| f(z)).count() as f64 / n as f64;
    println!(
        "margins: |d| = {:.3}; share with |z| >= M {:.3}, 0.7 M <= |z| < M {:.3}, z > 0 {:.3}",
        ibps::sphere::norm(d),
        share(&|z| z.abs() >= 0.25),
        share(&|z| z.abs() >= 0.175 && z.abs() < 0.25),
        share(&|z| z > 0.0)
    );
    let mut lw = vec![0.0; n];
    let mut w = vec![0.0; n];
    if let Ok(part) = std::env::var("ONLY") {
        let us = cpu_us(repeats, || match part.as_str() {
            "add" => {
                black_box(update::add_ln_p(points, dim, d, &noise, &mut lw));
            }
            _ => {
                black_box(update::normalize(&lw, &mut w, Some(0.0)));
            }
        });
        println!("{part}: {us:.1} us");
        return;
    }
    for sampler in [Sampler::Scalar, Sampler::Lanes] {
        let fresh = Posterior::prior(dim, cfg(sampler), noise, &mut stream(2, &[])).expect("prior");
        let clone = cpu_us(repeats, || {
            black_box(fresh.clone());
        });
        let both = cpu_us(repeats, || {
            let mut p = fresh.clone();
            black_box(p.observe(&one, |c| stream(3, &[c as u64])).expect("update"));
        });
        println!(
            "{sampler}: observe {:.1} us (clone and observe {both:.1} us, clone {clone:.1} us)",
            both - clone
        );
        // As the criterion benchmark times it: a fresh clone, then the update and the drop.
        let mut wall = Vec::with_capacity(repeats);
        let mut wall_kept = Vec::with_capacity(repeats);
        for _ in 0..repeats {
            let mut p = black_box(fresh.clone());
            let t = std::time::Instant::now();
            black_box(p.observe(&one, |c| stream(3, &[c as u64])).expect("update"));
            drop(p);
            wall.push(t.elapsed().as_secs_f64() * 1e6);
            let mut p = black_box(fresh.clone());
            let t = std::time::Instant::now();
            black_box(p.observe(&one, |c| stream(3, &[c as u64])).expect("update"));
            wall_kept.push(t.elapsed().as_secs_f64() * 1e6);
            drop(black_box(p));
        }
        wall.sort_by(f64::total_cmp);
        wall_kept.sort_by(f64::total_cmp);
        println!(
            "{sampler}: wall-clock median on a fresh clone {:.1} us with the drop, {:.1} us without",
            wall[repeats / 2],
            wall_kept[repeats / 2]
        );
    }
    let add = cpu_us(repeats, || {
        lw.iter_mut().for_each(|x| *x = 0.0);
        black_box(update::add_ln_p(points, dim, d, &noise, &mut lw));
    });
    let max = update::max(&lw);
    let norm = cpu_us(repeats, || {
        black_box(update::normalize(&lw, &mut w, Some(max)));
    });
    let max_us = cpu_us(repeats, || {
        black_box(update::max(&lw));
    });
    let ess = cpu_us(repeats, || {
        black_box(update::sum_sq(&w));
    });
    println!(
        "lanes passes, warm: add_ln_p {add:.1} us, normalize {norm:.1} us, max {max_us:.1} us, \
         sum of squares {ess:.1} us"
    );
}

/// The judgments of a 60-interaction simulated session, as the benchmark makes them.
fn bench_judgment(particles: usize) -> Diffs {
    use ibps::rng::role;
    use ibps::{GridWorld, Learner, Settings, SimulatedExpert, run_simulated};
    let g = GridWorld::paper();
    let mdp = g.build().expect("paper grid");
    let settings = Settings {
        particles,
        ..Settings::default()
    };
    let mut learner = Learner::new(mdp.clone(), settings, 1).expect("settings");
    let mut expert = SimulatedExpert::new(
        &g.true_utility(),
        Noise::RidgeIntegrated(0.25),
        stream(1, &[role::EXPERT]),
    )
    .expect("expert");
    let mut world = stream(1, &[role::WORLD]);
    run_simulated(&mdp, &mut learner, &mut expert, 60, &mut world, &mut ()).expect("session");
    let a = learner.archive();
    let mut d = Diffs::new(learner.mdp().dim());
    for j in &a.judgments {
        d.push(&a.trajectories[j.winner], &a.trajectories[j.loser]);
    }
    d
}
