//! CPU time per Metropolis step of the scalar and the lane chain on a synthetic archive of
//! judgments in `R^25` (a quick check; the benchmark of record is `benches/engine.rs`).
//!
//! `cargo run --release -p ibps --features lanes --example chain_speed -- [JUDGMENTS] [STEPS]`
//!
//! With `ARCHIVE=file.json`, the archive is instead the benchmark's: the judgments of a seeded
//! 60-interaction session at 10,000 particles on the paper's grid world (made once, about a
//! minute, then read from the file).

use std::time::Instant;

use ibps::posterior::study::{engine, kernel, mcmc};
use ibps::posterior::{Diffs, PosteriorConfig, Sampler};
use ibps::rng::stream;
use ibps::{Noise, Verdict};
use rand::RngExt;

#[path = "../benches/shared/session.rs"]
mod session;

fn main() {
    let only: Option<Sampler> = std::env::var("SAMPLER")
        .ok()
        .map(|s| s.parse().expect("a sampler"));
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("a number"))
        .collect();
    let judgments = args.first().copied().unwrap_or(60);
    let steps = args.get(1).copied().unwrap_or(1_000_000);
    let w_star = ibps::sphere::unit(&ibps::GridWorld::paper().true_utility(), 25, "w").expect("w*");
    let teacher = Noise::RidgeIntegrated(0.25);
    let mut rng = stream(77, &[]);
    let feature = |rng: &mut ibps::rng::Rng64| {
        let mut u: Vec<f64> = (0..25).map(|_| rng.random::<f64>().powi(3)).collect();
        let s: f64 = u.iter().sum();
        u.iter_mut().for_each(|x| *x /= s);
        u
    };
    let cached = std::env::var("ARCHIVE")
        .ok()
        .map(|path| session_archive(&path));
    let mut diffs = Diffs::new(25);
    let mut best = feature(&mut rng);
    while cached.is_none() && diffs.len() < judgments {
        let u = feature(&mut rng);
        let z = ibps::sphere::dot(&w_star, &u) - ibps::sphere::dot(&w_star, &best);
        match ibps::SimulatedExpert::answer(&teacher, z, &mut rng) {
            Verdict::Better => {
                diffs.push(&u, &best);
                best = u;
            }
            _ => diffs.push(&best, &u),
        }
    }
    let diffs = cached.unwrap_or(diffs);
    if std::env::var("PARTS").is_ok() {
        let [a, b, c, d] = kernel::profile_parts(25, 2_000_000, cpu_ns);
        println!(
            "normals for one proposal {a:.1} ns, one block's z {b:.1} ns, one block's P {c:.1} ns, \
             one eight-lane multiply-add {d:.2} ns"
        );
        return;
    }
    let noise = Noise::RidgeIntegrated(0.25);
    for sampler in [Sampler::Scalar, Sampler::Lanes] {
        if only.is_some_and(|o| o != sampler) {
            continue;
        }
        let cfg = PosteriorConfig {
            particles: 1,
            thin: steps,
            sampler,
            ..PosteriorConfig::default()
        };
        let t = Instant::now();
        let cpu = cpu_ns();
        let out = engine::rejuvenate_with_threads(
            &w_star,
            &diffs,
            &noise,
            &cfg,
            |c| stream(1, &[c as u64]),
            1,
        );
        let dt = t.elapsed().as_secs_f64();
        let cpu = (cpu_ns() - cpu) as f64 * 1e-9;
        let acc = match sampler {
            Sampler::Scalar => {
                mcmc::acceptance_rate(&w_star, &diffs, &noise, &cfg, 200_000, &mut stream(2, &[]))
            }
            Sampler::Lanes => {
                kernel::acceptance_rate(&w_star, &diffs, &noise, &cfg, 200_000, &mut stream(2, &[]))
            }
        };
        println!(
            "{sampler}: {:.1} ns CPU per step ({:.1} ns wall; {steps} steps, {judgments} judgments), acceptance {:.3}, end {:.3}",
            cpu * 1e9 / steps as f64,
            dt * 1e9 / steps as f64,
            acc,
            out[0]
        );
    }
}

/// This thread's CPU time in nanoseconds (Linux `schedstat`; 0 elsewhere).
fn cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse().ok())
        .unwrap_or(0)
}

/// The judgments of the engine benchmark's 60-interaction session, read from `path` or made and
/// written there.
fn session_archive(path: &str) -> Diffs {
    if let Ok(text) = std::fs::read_to_string(path) {
        return serde_json::from_str(&text).expect("an archive file");
    }
    let d = session::learner_after(session::PAPER, 60, 10_000)
        .diffs()
        .clone();
    std::fs::write(path, serde_json::to_string(&d).expect("json")).expect("write the archive");
    d
}
