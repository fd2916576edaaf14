//! # ibps — Interactive Bayesian Policy Search
//!
//! A robot demonstrates a behaviour; a fallible human says whether it is better or worse than the
//! best one so far; the robot keeps a Bayesian posterior over the human's utility on the unit
//! sphere ([`posterior`]), models the human's mistakes with a noise model ([`noise`]), and picks
//! the next behaviour by maximising the Expected Utility of Selection ([`criteria`]), found by
//! query iteration around Policy Iteration ([`mod@select`], [`mdp`]). This crate implements the paper
//! *Interactive Robot Education* (Akrour, Schoenauer, Sebag, Souplet).
//!
//! The [`Learner`] owns no loop: [`Learner::ask`] says what to demonstrate, [`Learner::tell`]
//! records the demonstration and the verdict. The same engine serves a simulation, a person at a
//! web page and a remote robot.
//!
//! ```
//! use ibps::{GridWorld, Learner, Settings, SimulatedExpert, Noise, rng, run_recorded};
//!
//! let world = GridWorld::paper();
//! let mdp = world.build()?;
//! // The defaults, smaller: the posterior's part and the selection's.
//! let mut settings = Settings::default();
//! settings.posterior.particles = 500;
//! settings.posterior.thin = 5;
//! settings.select.restarts = 5;
//! settings.select.samples = 2;
//! let mut learner = Learner::new(mdp.clone(), settings, 42)?;
//! let mut expert = SimulatedExpert::new(&world.true_utility(), Noise::RidgeIntegrated(0.25), rng::stream(42, &[rng::role::EXPERT]))?;
//! let mut world_rng = rng::stream(42, &[rng::role::WORLD]);
//! let records = run_recorded(&mdp, &mut learner, &mut expert, 5, &mut world_rng)?;
//! assert_eq!(records.len(), 5);
//! let answer = learner.best_policy();
//! assert_eq!(answer.0.len(), 25);
//! # Ok::<(), ibps::Error>(())
//! ```

pub mod belief;
pub mod criteria;
pub mod env;
pub mod error;
pub mod expert;
pub mod learner;
pub mod mdp;
pub mod metrics;
mod named;
pub mod noise;
pub mod pool;
pub mod posterior;
pub mod rng;
pub mod select;
pub mod sphere;
pub mod teacher;

pub use env::{GridWorld, ReachingRobot, ReachingWorld, World, WorldSpec};
pub use error::{Error, Result};
pub use expert::{Choice, Expert, Grade, Shown, SimulatedExpert, Verdict};
pub use learner::{
    Answer, Archive, IntoValidSettings, Judgment, Learner, Observer, PartialSettings, Pointing,
    Settings, Step, ValidSettings, check_memory, dimension_warning, discount_warning,
    run_simulated, run_simulated_choosing,
};
pub use mdp::{Behaviour, Environment, Mdp, Policy};
pub use metrics::{InteractionRecord, Recorder, run_recorded};
pub use noise::{AgentNoise, Noise, lemma1_constant};
pub use pool::{Pool, PoolLearner};
pub use posterior::{Ellipses, Posterior, PosteriorConfig, Proposal, Rejuvenation, Sampler};
pub use select::{
    SelectOptions, Selection, SetSelection, Strategy, select, select_avoiding, select_set,
    select_with,
};
pub use teacher::{FallibleExpert, TeacherSpec};

/// The README's examples, compiled and run as doc tests.
#[cfg(doctest)]
#[doc = include_str!("../../../README.md")]
pub struct ReadmeDoctests;
