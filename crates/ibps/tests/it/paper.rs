//! Tests from the paper's own statements: Lemma 1, Claim 1, Theorem 1.

use ibps::criteria::{epu_n, eu_star_over, eus_n, eus_nl};
use ibps::mdp::{Mdp, Policy, all_policies, expected_features};
use ibps::posterior::{Diffs, Posterior, PosteriorConfig};
use ibps::rng::stream;
use ibps::select::{QueryCache, SelectOptions};
use ibps::{GridWorld, Noise, lemma1_constant};
use proptest::prelude::*;
use rand::RngExt;

fn unit(v: &[f64]) -> Vec<f64> {
    let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    v.iter().map(|x| x / n).collect()
}

/// A posterior from explicit random points and log-weights.
fn random_posterior(seed: u64, n: usize, dim: usize, noise: Noise) -> Posterior {
    let mut rng = stream(seed, &[1]);
    let mut points = Vec::new();
    for _ in 0..n {
        let v: Vec<f64> = (0..dim).map(|_| rng.random::<f64>() - 0.5).collect();
        points.extend(unit(&v));
    }
    let lw = (0..n).map(|_| -5.0 * rng.random::<f64>()).collect();
    Posterior::from_points(dim, points, lw, noise).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]
    /// Lemma 1: EUS_NL - L_N <= EUS_N <= EUS_NL for every posterior and pair of trajectories.
    #[test]
    fn lemma1_brackets_eus_n_between_eus_nl_and_eus_nl_minus_l_n(
        seed in 0u64..10_000, m in 0.01f64..2.0, dim in 2usize..6, n in 1usize..40,
    ) {
        let noise = Noise::RidgeIntegrated(m);
        let post = random_posterior(seed, n, dim, noise);
        let mut rng = stream(seed, &[2]);
        // L1-normalised non-negative trajectory features, as IBPS produces
        let mut traj = || { let v: Vec<f64> = (0..dim).map(|_| rng.random::<f64>()).collect(); let s: f64 = v.iter().sum(); v.iter().map(|x| x / s).collect::<Vec<_>>() };
        let (u, ub) = (traj(), traj());
        let nl = eus_nl(&post, &u, &ub);
        let n_ = eus_n(&post, &noise, &u, &ub);
        let l = lemma1_constant(m);
        prop_assert!(n_ <= nl + 1e-12, "EUS_N {} > EUS_NL {}", n_, nl);
        prop_assert!(n_ >= nl - l - 1e-12, "EUS_N {} < EUS_NL {} - L_N {}", n_, nl, l);
    }
}

#[test]
fn lemma1_lower_bound_is_tight_for_a_point_mass_at_the_worst_margin() {
    // A posterior concentrated where z = <w, u - u'> = M / lambda attains the bound.
    let m = 0.5;
    let noise = Noise::RidgeIntegrated(m);
    let z = m / ibps::noise::lemma1_lambda();
    let w = vec![1.0, 0.0];
    let post = Posterior::from_points(2, w, vec![0.0], noise).unwrap();
    let (u, ub) = (vec![z, 0.0], vec![0.0, 0.0]);
    let gap = eus_nl(&post, &u, &ub) - eus_n(&post, &noise, &u, &ub);
    assert!(
        (gap - lemma1_constant(m)).abs() < 1e-12,
        "gap {gap} vs L_N {}",
        lemma1_constant(m)
    );
}

/// A grid-world posterior after a few judgments between random trajectories.
fn grid_posterior(seed: u64, n: usize, judgments: usize) -> (Mdp, Posterior, Vec<f64>) {
    let g = GridWorld::paper();
    let mdp = g.build().unwrap();
    let noise = Noise::RidgeIntegrated(0.25);
    let cfg = PosteriorConfig {
        particles: n,
        thin: 5,
        ..PosteriorConfig::default()
    };
    let mut post = Posterior::prior(mdp.dim(), cfg, noise, &mut stream(seed, &[3])).unwrap();
    let mut rng = stream(seed, &[4]);
    let w_star = g.true_utility();
    let mut diffs = Diffs::new(mdp.dim());
    let mut best: Option<Vec<f64>> = None;
    for _ in 0..judgments {
        let policy = Policy((0..25).map(|_| rng.random_range(0..5)).collect());
        let u = expected_features(&mdp, &policy, 0.95, 300, true);
        if let Some(b) = &best {
            let z: f64 = w_star
                .iter()
                .zip(u.iter().zip(b))
                .map(|(w, (a, c))| w * (a - c))
                .sum();
            if z > 0.0 {
                diffs.push(&u, b)
            } else {
                diffs.push(b, &u)
            }
        }
        let z_keep = best.as_ref().is_none_or(|b| {
            w_star
                .iter()
                .zip(u.iter().zip(b))
                .map(|(w, (a, c))| w * (a - c))
                .sum::<f64>()
                > 0.0
        });
        if z_keep {
            best = Some(u);
        }
    }
    post.observe(&diffs, |c| stream(seed, &[5, c as u64]))
        .unwrap();
    (mdp, post, best.unwrap())
}

#[test]
fn eus_nl_never_decreases_along_query_iteration() {
    // Claim 1. A long horizon makes u_bar the exact discounted occupancy that Policy Iteration maximises.
    let opts = SelectOptions {
        horizon: 1500,
        k_max: 50,
        ..SelectOptions::default()
    };
    let mut checked = 0;
    for seed in 0..6 {
        let (mdp, post, u_best) = grid_posterior(seed, 400, 6);
        let mut cache = QueryCache::new(&mdp, &post, &u_best, opts);
        let mut rng = stream(seed, &[6]);
        for _ in 0..10 {
            let w0: Vec<f64> = post.point(post.sample_index(&mut rng)).to_vec();
            let trace = cache.iterate(&w0, false).unwrap();
            for pair in trace.windows(2) {
                assert!(
                    pair[1].1 >= pair[0].1 - 1e-12,
                    "seed {seed}: EUS_NL fell from {} to {}",
                    pair[0].1,
                    pair[1].1
                );
            }
            checked += trace.len();
        }
    }
    assert!(
        checked > 60,
        "query iteration visited too few policies to test anything: {checked}"
    );
}

#[test]
fn theorem1_eus_n_star_is_within_l_n_of_epu_n_star() {
    // A 4-state, 2-action MDP: EPU_N is exact with EU* over every deterministic policy's u_bar.
    let t = vec![
        vec![vec![(1, 0.7), (0, 0.3)], vec![(2, 0.6), (3, 0.4)]],
        vec![vec![(1, 1.0)], vec![(0, 0.5), (3, 0.5)]],
        vec![vec![(2, 0.9), (1, 0.1)], vec![(3, 1.0)]],
        vec![vec![(0, 1.0)], vec![(3, 0.8), (2, 0.2)]],
    ];
    let mdp = Mdp::new(4, 2, &t, &[(0, 1.0)]).unwrap();
    let cands: Vec<Vec<f64>> = all_policies(4, 2)
        .map(|p| expected_features(&mdp, &p, 0.9, 200, true))
        .collect();
    for (seed, m) in [(1u64, 0.1), (2, 0.25), (3, 0.5), (4, 1.0)] {
        let noise = Noise::RidgeIntegrated(m);
        let post = random_posterior(seed, 300, 4, noise);
        let eu_star = eu_star_over(&cands);
        let (mut eus_star, mut epu_star) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        for (i, a) in cands.iter().enumerate() {
            for b in &cands[i..] {
                let e = eus_n(&post, &noise, a, b);
                let p = epu_n(&post, &noise, a, b, &eu_star);
                assert!(p >= e - 1e-12, "EPU_N {p} < EUS_N {e} for one pair");
                eus_star = eus_star.max(e);
                epu_star = epu_star.max(p);
            }
        }
        let l = lemma1_constant(m);
        assert!(
            eus_star >= epu_star - l - 1e-12,
            "M = {m}: EUS_N* {eus_star} < EPU_N* {epu_star} - L_N {l}"
        );
        assert!(eus_star <= epu_star + 1e-12);
    }
}
