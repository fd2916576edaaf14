//! Accuracy per CPU-second of the two Metropolis proposals (`proposal = paper` and `adaptive`) on
//! a fixed archive of 60 judgments in `R^25` from a simulated grid-world session (the paper's
//! grid, `M_E = M_A = 1/4`, seed 1, 2,000 particles while the archive is made).
//!
//! 1. Ground truth: the posterior mean direction from `TRUTH_CHAINS` long chains of each proposal
//!    (`TRUTH_STEPS` steps each after a burn-in), pooled; the angle between the two proposals'
//!    own estimates is printed as a check of the truth.
//! 2. For each proposal and each budget `thin`, `REPS` independent chains (each started at a
//!    different state of the truth chains, so in the posterior's mass) keep `KEPT` states, one
//!    every `thin` steps, as the rejuvenation does; per chain: CPU-seconds (this thread's, the
//!    adaptation phase included; the mean over at least `REPS` chains and 0.25 CPU-seconds, as
//!    the thread's clock is coarse), the angle between the kept states' mean direction and the truth,
//!    and the effective sample size of the projection on the true mean direction (Geyer's initial
//!    positive sequence of autocorrelations).
//!
//! The "mean-direction ESS" is the number of independent posterior draws whose mean direction
//! has the chains' RMS angle to the truth (the truth's covariance orthogonal to its mean, over
//! `|E w|^2`, divided by the squared RMS angle).
//!
//! Prints a table of medians and writes every chain's row to `results/proposal-study.csv`.
//!
//! `cargo run --release -p ibps --example proposal_study [-- OUT.csv]`

use std::io::Write;

use ibps::posterior::study::{engine, mcmc};
use ibps::posterior::{PosteriorConfig, Proposal};
use ibps::rng::stream;
use ibps::{GridWorld, Noise};

#[path = "../benches/shared/session.rs"]
mod session;

const TRUTH_CHAINS: usize = 8;
const TRUTH_BURN: usize = 200_000;
const TRUTH_STEPS: usize = 2_000_000;
const TRUTH_THIN: usize = 100;
const REPS: usize = 16;
const KEPT: usize = 1_000;
const MIN_CPU_S: f64 = 0.25;
const BUDGETS: [usize; 5] = [1, 5, 25, 100, 500];

fn main() {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "results/proposal-study.csv".into());
    let diffs = session::learner_after(session::PAPER, 60, 2_000)
        .diffs()
        .clone();
    let dim = diffs.dim;
    let noise = Noise::RidgeIntegrated(0.25);
    let base = PosteriorConfig {
        chains: 1,
        ..PosteriorConfig::default()
    };
    let cfg_of = |proposal, particles, thin| PosteriorConfig {
        proposal,
        particles,
        thin,
        ..base
    };
    let w0 = ibps::sphere::unit(&GridWorld::paper().true_utility(), dim, "w").expect("w*");

    // 1. the ground truth
    let mut pooled = vec![0.0; dim];
    let mut truth_states: Vec<Vec<f64>> = Vec::new();
    let mut second = vec![0.0; dim * dim];
    let mut count = 0.0;
    let mut own = Vec::new();
    for (k, proposal) in [Proposal::Paper, Proposal::Adaptive]
        .into_iter()
        .enumerate()
    {
        let mut sum = vec![0.0; dim];
        for c in 0..TRUTH_CHAINS {
            let seed = 1000 + (k * TRUTH_CHAINS + c) as u64;
            let burn = cfg_of(Proposal::Paper, 1, TRUTH_BURN);
            let start = engine::rejuvenate_with_threads(
                &w0,
                &diffs,
                &noise,
                &burn,
                |_| stream(seed, &[0]),
                1,
            );
            let cfg = cfg_of(proposal, TRUTH_STEPS / TRUTH_THIN, TRUTH_THIN);
            let states = engine::rejuvenate_with_threads(
                &start,
                &diffs,
                &noise,
                &cfg,
                |_| stream(seed, &[1]),
                1,
            );
            for w in states.chunks(dim) {
                for i in 0..dim {
                    sum[i] += w[i];
                    for j in 0..dim {
                        second[i * dim + j] += w[i] * w[j];
                    }
                }
                count += 1.0;
            }
            truth_states.push(states[states.len() - dim..].to_vec());
        }
        pooled.iter_mut().zip(&sum).for_each(|(p, s)| *p += s);
        own.push(ibps::sphere::unit(&sum, dim, "mean").expect("a mean"));
    }
    let mean: Vec<f64> = pooled.iter().map(|s| s / count).collect();
    let truth = ibps::sphere::unit(&mean, dim, "mean").expect("a mean");
    // tr of the covariance orthogonal to the mean, over |mean|^2: the variance of an i.i.d.
    // sample's mean direction is this over n (to first order)
    let norm2: f64 = mean.iter().map(|x| x * x).sum();
    let trace: f64 = (0..dim).map(|i| second[i * dim + i] / count).sum::<f64>() - norm2;
    let along: f64 = {
        let mut v = 0.0;
        for i in 0..dim {
            for j in 0..dim {
                v += truth[i] * truth[j] * (second[i * dim + j] / count - mean[i] * mean[j]);
            }
        }
        v
    };
    let dir_var = (trace - along) / norm2;
    println!(
        "archive: {} judgments in R^{dim}; truth from {} chains of {} steps; |E w| = {:.4}; \
         paper vs adaptive truth: {:.3} degrees apart; i.i.d. mean-direction sd at n = {KEPT}: \
         {:.3} degrees",
        diffs.len(),
        2 * TRUTH_CHAINS,
        TRUTH_STEPS,
        norm2.sqrt(),
        angle(&own[0], &own[1]),
        (dir_var / KEPT as f64).sqrt().to_degrees()
    );
    for proposal in [Proposal::Paper, Proposal::Adaptive] {
        let cfg = cfg_of(proposal, 1, 1);
        let scale = mcmc::chain_scale(&truth_states[0], &diffs, &noise, &cfg, &mut stream(9, &[]));
        let acc = mcmc::acceptance_rate(
            &truth_states[0],
            &diffs,
            &noise,
            &cfg,
            200_000,
            &mut stream(9, &[]),
        );
        println!("{proposal}: scale {scale:.4}, acceptance {acc:.3}");
    }

    // 2. the budgets
    let mut csv = std::fs::File::create(&out).unwrap_or_else(|e| panic!("{out}: {e}"));
    writeln!(csv, "proposal,thin,rep,cpu_s,angle_deg,ess,ess_per_cpu_s").expect("write");
    println!(
        "\n| proposal | thin | steps | CPU-s per chain | angle to truth, degrees (median) | RMS angle | ESS (median) | ESS / CPU-s | mean-direction ESS | per CPU-s |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for proposal in [Proposal::Paper, Proposal::Adaptive] {
        for thin in BUDGETS {
            let cfg = cfg_of(proposal, KEPT, thin);
            // This thread's CPU clock ticks coarsely (the scheduler's tick), so the CPU time of a
            // chain is the mean over at least REPS chains and MIN_CPU_S seconds of them.
            let mut rows = Vec::new();
            let (mut total, mut timed) = (0.0, 0usize);
            while timed < REPS || total < MIN_CPU_S {
                let rep = timed;
                let start = &truth_states[rep % truth_states.len()];
                let cpu = cpu_ns();
                let states = engine::rejuvenate_with_threads(
                    start,
                    &diffs,
                    &noise,
                    &cfg,
                    |_| stream(2000 + rep as u64, &[thin as u64]),
                    1,
                );
                total += (cpu_ns() - cpu) as f64 * 1e-9;
                timed += 1;
                if rep >= REPS {
                    continue;
                }
                let mut m = vec![0.0; dim];
                for w in states.chunks(dim) {
                    m.iter_mut().zip(w).for_each(|(a, b)| *a += b);
                }
                let m = ibps::sphere::unit(&m, dim, "mean").expect("a mean");
                let proj: Vec<f64> = states
                    .chunks(dim)
                    .map(|w| ibps::sphere::dot(w, &truth))
                    .collect();
                rows.push((angle(&m, &truth), ess(&proj)));
            }
            let cpu = total / timed as f64;
            for (rep, (a, ess)) in rows.iter().enumerate() {
                writeln!(
                    csv,
                    "{proposal},{thin},{rep},{cpu:.6},{a:.6},{ess:.2},{:.2}",
                    ess / cpu
                )
                .expect("write");
            }
            let med = |f: &dyn Fn(&(f64, f64)) -> f64| {
                let mut v: Vec<f64> = rows.iter().map(f).collect();
                v.sort_by(f64::total_cmp);
                (v[REPS / 2 - 1] + v[REPS / 2]) / 2.0
            };
            let rms = (rows.iter().map(|r| r.0.powi(2)).sum::<f64>() / REPS as f64).sqrt();
            // the number of i.i.d. draws whose mean direction has this RMS error
            let dir_ess = dir_var / rms.to_radians().powi(2);
            println!(
                "| {proposal} | {thin} | {} | {cpu:.3} | {:.3} | {rms:.3} | {:.0} | {:.0} | {dir_ess:.0} | {:.0} |",
                thin * KEPT,
                med(&|r| r.0),
                med(&|r| r.1),
                med(&|r| r.1) / cpu,
                dir_ess / cpu
            );
        }
    }
    println!("\nwrote {out}");
}

/// The angle between two unit vectors, in degrees.
fn angle(a: &[f64], b: &[f64]) -> f64 {
    ibps::sphere::dot(a, b).clamp(-1.0, 1.0).acos().to_degrees()
}

/// The effective sample size of a series, `n / tau` with Geyer's initial positive sequence:
/// `tau = -1 + 2 sum_m (rho_2m + rho_2m+1)` over the pairs of autocorrelations before the first
/// pair whose sum is not positive (at most `n`).
fn ess(x: &[f64]) -> f64 {
    let n = x.len();
    let m = x.iter().sum::<f64>() / n as f64;
    let c: Vec<f64> = x.iter().map(|v| v - m).collect();
    let c0 = c.iter().map(|v| v * v).sum::<f64>();
    if c0 <= 0.0 {
        return 0.0;
    }
    let rho = |k: usize| {
        c[..n - k]
            .iter()
            .zip(&c[k..])
            .map(|(a, b)| a * b)
            .sum::<f64>()
            / c0
    };
    let mut tau = -1.0;
    let mut k = 0;
    while k + 1 < n {
        let pair = rho(k) + rho(k + 1);
        if pair <= 0.0 {
            break;
        }
        tau += 2.0 * pair;
        k += 2;
    }
    (n as f64 / tau.max(1e-12)).min(n as f64)
}

/// This thread's CPU time in nanoseconds (Linux `schedstat`; 0 elsewhere).
fn cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse().ok())
        .unwrap_or(0)
}
