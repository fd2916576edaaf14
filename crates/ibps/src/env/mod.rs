//! The paper's environments, each a constructor that returns an [`crate::Mdp`].

pub mod gridworld;

pub use gridworld::GridWorld;
