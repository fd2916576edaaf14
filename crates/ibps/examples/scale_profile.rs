//! Times one selection step on an N x N grid world with K x K tile features.
//! `cargo run --release -p ibps --example scale_profile -- N K [particles] [warmup]`

use std::time::Instant;

use ibps::rng::{role, stream};
use ibps::{GridWorld, Learner, Noise, Settings, SimulatedExpert, Strategy, run_simulated};

/// CPU time of this thread (ns), immune to the machine's load.
fn cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|x| x.parse().ok()))
        .unwrap_or(0)
}

fn main() {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse().unwrap())
        .collect();
    let (n, k) = (args[0], args[1]);
    let particles = args.get(2).copied().unwrap_or(2000);
    let warm = args.get(3).copied().unwrap_or(10);
    let g = GridWorld {
        rows: n,
        cols: n,
        start: (n / 2, n / 2),
        goal: (0, n - 1),
        success: 0.5,
    };
    let mut mdp = g.build().unwrap();
    let w_star_cells = g.true_utility();
    if k > 0 {
        let rows: Vec<Vec<f64>> = (0..n * n)
            .map(|s| {
                let (r, c) = (s / n, s % n);
                let mut f = vec![0.0; k * k];
                f[(r * k / n) * k + c * k / n] = 1.0;
                f
            })
            .collect();
        mdp = mdp.with_features(&rows).unwrap();
    }
    let dim = mdp.dim();
    // true utility: 2^-d of each tile's centre cell... simply: the goal's tile best
    let w_star: Vec<f64> = if k > 0 {
        let mut w = vec![0.0; dim];
        for s in 0..n * n {
            let (r, c) = (s / n, s % n);
            w[(r * k / n) * k + c * k / n] += w_star_cells[s];
        }
        let nn = w.iter().map(|x| x * x).sum::<f64>().sqrt();
        w.into_iter().map(|x| x / nn).collect()
    } else {
        w_star_cells
    };
    let settings = Settings {
        particles,
        strategy: Strategy::Thompson,
        ..Settings::default()
    };
    let mut learner = Learner::new(mdp.clone(), settings, 1).unwrap();
    let mut expert = SimulatedExpert::new(
        &w_star,
        Noise::RidgeIntegrated(0.25),
        stream(1, &[role::EXPERT]),
    )
    .unwrap();
    let mut world = stream(1, &[role::WORLD]);
    let t = Instant::now();
    run_simulated(&mdp, &mut learner, &mut expert, warm, &mut world, &mut ()).unwrap();
    eprintln!("warmup {:.2?}", t.elapsed());
    let eus = Learner::replay(
        mdp.clone(),
        Settings {
            strategy: Strategy::Eus,
            ..settings
        },
        1,
        &learner.history(),
    )
    .unwrap();
    for _ in 0..3 {
        let t = Instant::now();
        let c = cpu_ns();
        let sel = eus.selection().unwrap().unwrap();
        eprintln!(
            "cpu {:.1} ms, wall {:.2?}: {} solves, {} candidates, score {}",
            (cpu_ns() - c) as f64 / 1e6,
            t.elapsed(),
            sel.solves,
            sel.candidates.len(),
            sel.score
        );
    }
}
