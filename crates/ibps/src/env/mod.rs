//! The environments: the paper's grid world and reaching robot, Taxi, and [`world`], the one
//! catalogue that names a world and builds it.

pub mod gridworld;
pub mod reaching;
pub mod taxi;
pub mod world;

pub use gridworld::GridWorld;
pub use reaching::{ReachingRobot, ReachingWorld};
pub use world::{Built, GRID_SIZE, World, WorldSpec};
