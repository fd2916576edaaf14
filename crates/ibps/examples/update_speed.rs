//! Time of the importance update (one judgment on a fresh prior of 10,000 particles in `R^25`,
//! `ridge-integrated`, `M = 1/4`) with the scalar and the lane sampler, and of the lane update's
//! passes on warm buffers: medians of the wall-clock time of single calls, which leave out the
//! calls the scheduler interrupted (on a loaded machine the criterion benchmark's samples of many
//! calls each do not). The benchmark of record is `benches/engine.rs`, `importance_update`.
//!
//! `cargo run --release -p ibps --features lanes --example update_speed -- [PARTICLES] [REPEATS]`
//!
//! `BENCH_JUDGMENT=1` takes the benchmark's judgment (the first of a simulated session, which
//! takes some seconds to make) instead of a random one; `ONLY=add` or `ONLY=normalize` runs that
//! pass alone (for a profiler).

use std::hint::black_box;
use std::time::Instant;

use ibps::Noise;
use ibps::posterior::study::update;
use ibps::posterior::{Diffs, Posterior, PosteriorConfig, Sampler};
use ibps::rng::stream;
use rand::RngExt;

#[path = "../benches/shared/session.rs"]
mod session;

/// The median wall-clock time of `f` over `repeats` calls, in microseconds (the median leaves
/// out the calls that the scheduler interrupted, so on a loaded machine it is close to the time
/// on one free core).
fn median_us(repeats: usize, mut f: impl FnMut()) -> f64 {
    let mut t: Vec<f64> = (0..repeats)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[repeats / 2]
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
        one.data
            .extend_from_slice(session::learner_after(session::PAPER, 60, n).diffs().get(0));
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
        let us = median_us(repeats, || match part.as_str() {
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
    let mut z = vec![0.0; n];
    let dots = median_us(repeats, || update::margins(points, dim, d, &mut z));
    let add = median_us(repeats, || {
        black_box(update::add_ln_p(points, dim, d, &noise, &mut lw));
    });
    let max = update::max(&lw);
    let mut w = vec![1.0 / n as f64; n];
    let add_scale = median_us(repeats, || {
        black_box(update::add_ln_p_and_scale(
            points, dim, d, &noise, &mut lw, &mut w,
        ));
        update::scale(&mut w, n as f64);
    });
    let norm = median_us(repeats, || {
        black_box(update::normalize(&lw, &mut w, Some(max)));
    });
    let scale = median_us(repeats, || update::scale(&mut w, 1.0));
    let max_us = median_us(repeats, || {
        black_box(update::max(&lw));
    });
    let ess = median_us(repeats, || {
        black_box(update::sum_sq(&w));
    });
    println!(
        "lanes passes, warm buffers: margins alone {dots:.1} us, add_ln_p {add:.1} us, \
         add_ln_p_and_scale {add_scale:.1} us, \
         normalize {norm:.1} us, scale {scale:.1} us, max {max_us:.1} us, sum of squares {ess:.1} us"
    );
}
