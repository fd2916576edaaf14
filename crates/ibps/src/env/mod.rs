//! The paper's environments, each a constructor that returns an [`crate::Mdp`].

pub mod gridworld;
pub mod reaching;

pub use gridworld::GridWorld;
pub use reaching::{ReachingRobot, ReachingWorld};
pub mod taxi;
