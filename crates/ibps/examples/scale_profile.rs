//! Times the selection step of the scale bench (`benches/scale.rs`) in CPU time: an N x N grid
//! world with K x K tile features (K = 0: one-hot cells), the paper's EUS settings with the given
//! particle count, the posterior after T interactions of the bench's seeded simulated session.
//! Prints this thread's CPU time, immune to the machine's load, for three selections.
//!
//! `cargo run --release -p ibps --example scale_profile -- N K [particles] [T]`
//! (defaults: 2,000 particles, T = 10, as the bench)

use std::time::Instant;

use ibps::rng::{role, stream};
use ibps::{GridWorld, Learner, Noise, Settings, SimulatedExpert, run_simulated};

/// CPU time of this thread (ns), immune to the machine's load.
fn cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|x| x.parse().ok()))
        .unwrap_or(0)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<usize> = match std::env::args()
        .skip(1)
        .map(|a| a.parse())
        .collect::<Result<_, _>>()
    {
        Ok(a) if (2..=4).contains(&Vec::len(&a)) => a,
        _ => {
            eprintln!("usage: scale_profile N K [particles] [interactions]   (K = 0: one-hot)");
            std::process::exit(2);
        }
    };
    let (n, k) = (args[0], args[1]);
    let particles = args.get(2).copied().unwrap_or(2000);
    let interactions = args.get(3).copied().unwrap_or(10);
    let tiles = (k > 0).then_some(k);
    let g = GridWorld::square(n);
    let mdp = g.build_tiled(tiles)?;
    // the paper's settings renewed by resample-move, as when docs/scale.md was measured
    let mut settings = Settings::PAPER;
    settings.posterior.particles = particles;
    settings.posterior.rejuvenation = ibps::Rejuvenation::ResampleMove;
    let mut learner = Learner::new(mdp.clone(), settings, 1)?;
    let mut expert = SimulatedExpert::new(
        &g.true_utility_tiled(tiles)?,
        Noise::RidgeIntegrated(0.25),
        stream(1, &[role::EXPERT]),
    )?;
    let mut world = stream(1, &[role::WORLD]);
    let t = Instant::now();
    run_simulated(
        &mdp,
        &mut learner,
        &mut expert,
        interactions,
        &mut world,
        &mut (),
    )?;
    eprintln!(
        "{} states, D = {}: {interactions} interactions in {:.2?}",
        n * n,
        mdp.dim(),
        t.elapsed()
    );
    for _ in 0..3 {
        let t = Instant::now();
        let c = cpu_ns();
        let Some(sel) = learner.selection()? else {
            eprintln!("no selection before the first demonstration");
            return Ok(());
        };
        eprintln!(
            "cpu {:.1} ms, wall {:.2?}: {} solves, {} candidates, score {}",
            (cpu_ns() - c) as f64 / 1e6,
            t.elapsed(),
            sel.solves,
            sel.candidates.len(),
            sel.score
        );
    }
    Ok(())
}
