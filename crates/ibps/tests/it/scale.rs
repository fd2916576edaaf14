//! Beyond the paper's 25 states: tiled grid worlds, memory limits and the dimension warning.

use ibps::rng::{role, stream};
use ibps::{
    GridWorld, Learner, Noise, Settings, SimulatedExpert, check_memory, dimension_warning,
    run_recorded,
};

#[test]
fn the_dimension_warning_fires_for_one_hot_utilities_in_hundreds_of_dimensions() {
    assert_eq!(dimension_warning(25, 2_000), None);
    assert_eq!(dimension_warning(16, 2_000), None);
    assert_eq!(dimension_warning(60, 2_000), None);
    let w = dimension_warning(500, 2_000).expect("D = 500 is large for 2,000 particles");
    assert!(w.contains("D = 500") && w.contains("features"), "{w}");
    assert!(dimension_warning(64, 2_000).is_some());
    assert!(dimension_warning(64, 10_000).is_none());
}

#[test]
fn a_particle_cloud_too_large_for_memory_is_refused_before_it_is_drawn() {
    assert!(check_memory(25, 10_000).is_ok());
    let e = check_memory(1_000_000, 2_000).unwrap_err().to_string();
    assert!(e.contains("particles") && e.contains("features"), "{e}");
    // a 200 x 200 grid with one-hot features and 10,000 particles: 4 * 10^8 numbers
    let mdp = GridWorld::square(200).build().unwrap();
    let mut paper_scale = Settings::default();
    paper_scale.posterior.particles = 10_000;
    let e = Learner::new(mdp, paper_scale, 0).unwrap_err().to_string();
    assert!(e.contains("particles"), "{e}");
}

/// A 20 x 20 grid (400 states) with 4 x 4 tiles (D = 16): the learner's answer approaches the
/// optimum within 30 judgments (mean over 4 seeds >= 0.9 of the optimum), and never exceeds it (the utility is linear in the occupancy,
/// so Policy Iteration's optimum is the optimum). The full-size version (60 judgments, the
/// paper's particle budget, 4 seeds) is experiments/scale-grid20.toml.
#[test]
fn learning_on_a_tiled_20_by_20_grid() {
    let g = GridWorld::square(20);
    let tiles = Some(4);
    let mdp = g.build_tiled(tiles).unwrap();
    let w_star = g.true_utility_tiled(tiles).unwrap();
    let mut settings = Settings::default();
    settings.posterior.particles = 1_000;
    settings.posterior.thin = 20;
    settings.select.restarts = 10;
    settings.select.samples = 4;
    let mut finals = Vec::new();
    for seed in 0..4u64 {
        let mut learner = Learner::new(mdp.clone(), settings, seed).unwrap();
        let mut expert = SimulatedExpert::new(
            &w_star,
            Noise::RidgeIntegrated(0.25),
            stream(seed, &[role::EXPERT]),
        )
        .unwrap();
        let mut world = stream(seed, &[role::WORLD]);
        let records = run_recorded(&mdp, &mut learner, &mut expert, 30, &mut world).unwrap();
        for r in &records {
            assert!(
                r.true_utility <= r.optimal_true_utility,
                "seed {seed}, interaction {}: {} > optimal {}",
                r.interaction,
                r.true_utility,
                r.optimal_true_utility
            );
        }
        let last = records.last().unwrap();
        finals.push(last.true_utility / last.optimal_true_utility);
    }
    let mean = finals.iter().sum::<f64>() / finals.len() as f64;
    eprintln!("normalised true utility after 30 judgments: {finals:?}");
    assert!(mean >= 0.9, "{finals:?}");
}

/// The 500-state Taxi world with five general (not one-hot) features: with trajectory features
/// divided by the discount mass, `<w, u_bar>` is linear in the occupancy, so no record may score
/// above the optimum, and a precise teacher (M = 0.05) gets a near-optimal answer in 15
/// judgments. The full-size version is experiments/scale-taxi.toml.
#[test]
fn learning_taxi_with_general_features_never_beats_the_optimum() {
    let mdp = ibps::env::taxi::taxi().unwrap();
    let w_star = ibps::env::taxi::true_utility();
    let mut settings = Settings::default();
    settings.posterior.particles = 1_000;
    settings.posterior.thin = 20;
    settings.select.restarts = 10;
    settings.select.samples = 4;
    settings.agent_noise = Noise::RidgeIntegrated(0.05);
    let mut finals = Vec::new();
    for seed in 0..2u64 {
        let mut learner = Learner::new(mdp.clone(), settings, seed).unwrap();
        let mut expert = SimulatedExpert::new(
            &w_star,
            Noise::RidgeIntegrated(0.05),
            stream(seed, &[role::EXPERT]),
        )
        .unwrap();
        let mut world = stream(seed, &[role::WORLD]);
        let records = run_recorded(&mdp, &mut learner, &mut expert, 15, &mut world).unwrap();
        for r in &records {
            assert!(
                r.true_utility <= r.optimal_true_utility,
                "seed {seed}: {r:?}"
            );
        }
        let last = records.last().unwrap();
        finals.push(last.true_utility / last.optimal_true_utility);
    }
    assert!(finals.iter().all(|&x| x >= 0.9), "{finals:?}");
}
