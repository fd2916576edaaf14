//! The seeded simulated sessions the benchmarks measure on, shared by the benchmarks and the
//! examples that measure the same work (each includes this file with `#[path]`).

use ibps::rng::{role, stream};
use ibps::{GridWorld, Learner, Noise, Rejuvenation, Settings, SimulatedExpert, run_simulated};

/// The paper's grid world: side 5, one-hot cell features.
pub const PAPER: (usize, Option<usize>) = (5, None);

/// A learner after `t` interactions of a simulated session (learner seed 1, a
/// `ridge-integrated` expert with `M = 1/4`, the paper's settings (its chain among them) but
/// `particles`) on the
/// `side x side` grid world with `tiles x tiles` tile features (one-hot cells for `None`;
/// [`PAPER`] is the paper's world).
pub fn learner_after((side, tiles): (usize, Option<usize>), t: usize, particles: usize) -> Learner {
    let g = GridWorld::square(side);
    let mdp = g.build_tiled(tiles).expect("grid");
    let mut settings = Settings::PAPER;
    settings.posterior.particles = particles;
    settings.posterior.rejuvenation = Rejuvenation::Paper;
    let mut learner = Learner::new(mdp.clone(), settings, 1).expect("settings");
    let mut expert = SimulatedExpert::new(
        &g.true_utility_tiled(tiles).expect("tiles"),
        Noise::RidgeIntegrated(0.25),
        stream(1, &[role::EXPERT]),
    )
    .expect("expert");
    let mut world = stream(1, &[role::WORLD]);
    run_simulated(&mdp, &mut learner, &mut expert, t, &mut world, &mut ()).expect("session");
    learner
}
