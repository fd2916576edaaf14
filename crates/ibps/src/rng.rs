//! Seeded, portable random streams.
//!
//! One generator type, [`Rng64`] (xoshiro256++), whose output never changes between releases.
//! Streams for different roles (learner, expert, world, ...) and different steps are derived from a
//! master seed with [`stream`], so that results depend only on seeds, never on thread counts or on
//! the order in which independent work is scheduled.

use rand::SeedableRng;

/// The project's one random generator: xoshiro256++, portable and serialisable.
pub type Rng64 = rand_xoshiro::Xoshiro256PlusPlus;

/// SplitMix64 finaliser: a bijective mixing of 64 bits.
pub fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Derives a sub-seed from a seed and a path of labels (role, run, step, ...).
pub fn derive(seed: u64, path: &[u64]) -> u64 {
    path.iter()
        .fold(mix64(seed), |acc, &p| mix64(acc ^ mix64(p)))
}

/// A generator for the stream named by `path` under `seed`.
pub fn stream(seed: u64, path: &[u64]) -> Rng64 {
    Rng64::seed_from_u64(derive(seed, path))
}

/// The stream demonstration `step` (the number of demonstrations told before it) draws its
/// randomness from, `(seed, WORLD, step)`, or `(seed, WORLD, step, j)` for the `j`-th of a set
/// shown together: how the web app renders a session's demonstrations, and how the teach study
/// replays the page's sessions, so that the two draw the same.
pub fn demonstration(seed: u64, step: usize, j: Option<usize>) -> Rng64 {
    match j {
        None => stream(seed, &[role::WORLD, step as u64]),
        Some(j) => stream(seed, &[role::WORLD, step as u64, j as u64]),
    }
}

/// Labels of the random streams a session uses.
pub mod role {
    /// The learner's choice of the next policy (one stream per interaction).
    pub const SELECT: u64 = 1;
    /// The rejuvenation chains (one stream per interaction and chain).
    pub const MCMC: u64 = 2;
    /// The initial particles.
    pub const PRIOR: u64 = 3;
    /// The simulated expert's answers.
    pub const EXPERT: u64 = 4;
    /// The environment's demonstrations.
    pub const WORLD: u64 = 5;
    /// Per-run seeds of a sweep.
    pub const RUN: u64 = 6;
    /// The rollouts of the reaching robot's goal-visits metric (one stream per interaction).
    pub const GOAL_VISITS: u64 = 100;
    /// The path of the stream a tabular model is estimated from (the reaching robot's model of
    /// a web session): a path rather than one label, because stored sessions were built with it.
    pub const MODEL: [u64; 2] = [WORLD, u64::MAX];
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: u64 = stream(7, &[1, 2]).random();
        let b: u64 = stream(7, &[1, 2]).random();
        let c: u64 = stream(7, &[2, 1]).random();
        let d: u64 = stream(8, &[1, 2]).random();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, d);
    }
}
