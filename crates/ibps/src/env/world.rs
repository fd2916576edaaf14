//! One catalogue of worlds: the value that names a world ([`WorldSpec`]) and what it builds
//! ([`World`]: the learner's model, how demonstrations run, how to draw them).
//!
//! The sweep files of `ibps-lab` and the web app's setup both describe their worlds in their own
//! formats and build them here, so a world added to [`WorldSpec`] is written once.

use rand::Rng;

use super::gridworld::GridWorld;
use super::reaching::{self, Pose, ReachingRobot, ReachingWorld};
use crate::error::{Error, Result};
use crate::mdp::{Behaviour, Environment, Layout, Mdp, sample_trajectory};
use crate::pool::Pool;
use crate::rng::Rng64;

/// A world a learner can be taught in.
#[derive(Debug, Clone, PartialEq)]
pub enum WorldSpec {
    /// The grid world of the paper's section 3.2 on `size x size` cells (the paper's: 5), its
    /// cells one-hot or described by a `tiles x tiles` tiling (`D = tiles^2`).
    Gridworld {
        /// Side of the square grid.
        size: usize,
        /// Tiles per side (`None`: one feature per cell).
        tiles: Option<usize>,
    },
    /// A tabular model given as such (an `ibps-mdp/1` document, a generated MDP); demonstrations
    /// are sampled in it.
    Model(Mdp),
    /// The reaching robot of the paper's section 3.1: demonstrations run in the simulator, the
    /// learner plans in a model estimated from `model_samples` simulated transitions.
    Reaching {
        /// The simulator's geometry and noise.
        robot: ReachingRobot,
        /// Simulated transitions the model is estimated from.
        model_samples: usize,
    },
    /// A pool of candidate behaviours given by their features (no model: the learner chooses
    /// among them, [`crate::PoolLearner`]).
    Pool(Pool),
}

/// What a [`WorldSpec`] builds: a tabular world, or a pool.
#[derive(Debug, Clone)]
pub enum Built {
    /// A tabular world (grid world, model, reaching robot).
    Model(Box<World>),
    /// A pool of candidate behaviours.
    Pool(Pool),
}

impl Built {
    /// The tabular world.
    ///
    /// # Errors
    /// [`Error::Config`] for a pool, which has no model to plan in.
    pub fn into_model(self) -> Result<World> {
        match self {
            Built::Model(w) => Ok(*w),
            Built::Pool(_) => Err(Error::Config {
                name: "environment",
                message: "a pool of candidate behaviours has no model to plan in;                           teach it with a pool learner"
                    .into(),
            }),
        }
    }
}

impl WorldSpec {
    /// The paper's reaching robot with its model estimated from [`reaching::MODEL_SAMPLES`]
    /// transitions.
    pub fn reaching() -> WorldSpec {
        WorldSpec::Reaching {
            robot: ReachingRobot::paper(),
            model_samples: reaching::MODEL_SAMPLES,
        }
    }

    /// Builds the world; a model that is estimated (the reaching robot's) draws from `model_rng`.
    ///
    /// # Errors
    /// An invalid grid (size, tiles) or model estimation.
    pub fn build(&self, model_rng: &mut Rng64) -> Result<Built> {
        Ok(Built::Model(Box::new(match self {
            WorldSpec::Gridworld { size, tiles } => {
                let tiling = tiles.map_or_else(String::new, |k| format!(", {k}x{k} tiles"));
                World {
                    model: GridWorld::square(*size).build_tiled(*tiles)?,
                    robot: None,
                    name: format!("gridworld {size}x{size}{tiling}"),
                }
            }
            WorldSpec::Model(mdp) => World {
                name: mdp.name().to_string(),
                model: mdp.clone(),
                robot: None,
            },
            WorldSpec::Reaching {
                robot,
                model_samples,
            } => {
                let ReachingWorld { robot, model } = robot.world(*model_samples, model_rng)?;
                World {
                    model,
                    robot: Some(robot),
                    name: format!("reaching robot, model from {model_samples} transitions"),
                }
            }
            WorldSpec::Pool(pool) => return Ok(Built::Pool(pool.clone())),
        })))
    }
}

/// A built world: the learner's tabular model and the world demonstrations run in.
#[derive(Debug, Clone)]
pub struct World {
    /// The learner's tabular model.
    model: Mdp,
    /// The simulator demonstrations run in; `None`: they are sampled in the model.
    robot: Option<ReachingRobot>,
    name: String,
}

impl World {
    /// The learner's tabular model.
    pub fn model(&self) -> &Mdp {
        &self.model
    }

    /// A human-readable name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The reaching-robot simulator demonstrations run in; `None`: they are sampled in the model.
    pub fn robot(&self) -> Option<&ReachingRobot> {
        self.robot.as_ref()
    }

    /// How the model's states are drawn: the model's own layout, or for the reaching robot the
    /// distance bins as rows (closest at the top), the orientation bins as columns, "no target
    /// in sight" below.
    pub fn layout(&self) -> Option<Layout> {
        match self.robot {
            None => self.model.layout().cloned(),
            Some(_) => Some(reaching::layout()),
        }
    }

    /// One demonstration of `behaviour`: its states and, in the reaching simulator, the poses it
    /// went through (for animation). Draws as [`Environment::demonstrate`] does.
    pub fn demonstrate_with_poses<R: Rng + ?Sized>(
        &self,
        behaviour: &Behaviour,
        horizon: usize,
        rng: &mut R,
    ) -> (Vec<usize>, Option<Vec<Pose>>) {
        match &self.robot {
            None => (
                sample_trajectory(&self.model, behaviour, horizon, rng),
                None,
            ),
            Some(robot) => {
                let poses = robot.demonstrate_poses(behaviour, horizon, rng);
                let states = poses.iter().map(|p| robot.state(p)).collect();
                (states, Some(poses))
            }
        }
    }
}

impl Environment for World {
    fn model(&self) -> &Mdp {
        World::model(self)
    }

    fn demonstrate(&self, behaviour: &Behaviour, horizon: usize, rng: &mut dyn Rng) -> Vec<usize> {
        match &self.robot {
            None => sample_trajectory(&self.model, behaviour, horizon, rng),
            Some(robot) => robot.demonstrate_states(behaviour, horizon, rng),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::stream;

    #[test]
    fn each_world_builds_its_model_and_demonstrates_in_it() {
        let grid = WorldSpec::Gridworld {
            size: 6,
            tiles: Some(3),
        }
        .build(&mut stream(1, &[]))
        .and_then(Built::into_model)
        .unwrap();
        assert_eq!((grid.model().n_states(), grid.model().dim()), (36, 9));
        assert!(grid.robot().is_none() && grid.layout().is_some());
        assert_eq!(grid.name(), "gridworld 6x6, 3x3 tiles");
        let reach = WorldSpec::Reaching {
            robot: ReachingRobot::paper(),
            model_samples: 2_000,
        }
        .build(&mut stream(1, &[]))
        .and_then(Built::into_model)
        .unwrap();
        assert_eq!(reach.model().n_states(), reaching::N_STATES);
        assert!(reach.robot().is_some());
        let layout = reach.layout().unwrap();
        assert_eq!(layout.cells.len(), reaching::N_STATES);
        // The two ways of demonstrating draw the same states from the same stream.
        let b = Behaviour::UniformRandom;
        for world in [&grid, &reach] {
            let (states, poses) = world.demonstrate_with_poses(&b, 30, &mut stream(2, &[]));
            assert_eq!(states, world.demonstrate(&b, 30, &mut stream(2, &[])));
            assert_eq!(poses.map(|p| p.len()), world.robot().map(|_| 30));
        }
    }
}
