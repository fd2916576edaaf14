//! One catalogue of worlds: the value that names a world ([`WorldSpec`], with its JSON form) and
//! what it builds ([`World`]: the learner's model, how demonstrations run, how to draw them).
//!
//! The web app's sessions and API hold a [`WorldSpec`] as it is; the sweep files of `ibps-lab`
//! resolve their file paths and teacher into one. A world added to [`WorldSpec`] is written once.
//!
//! The JSON form is tagged by `kind`:
//! ```json
//! {"kind": "gridworld", "size": 6, "tiles": 3}
//! {"kind": "gridworld", "nearness": 0.5}
//! {"kind": "mdp", "mdp": {"format": "ibps-mdp/1", "...": "..."}}
//! {"kind": "reaching"}
//! {"kind": "pool", "pool": {"format": "ibps-pool/1", "features": [[0.1, 2.0], [0.3, 1.0]]}}
//! ```
//! Documents are held as written and validated when the world is built ([`WorldSpec::build`]),
//! each failure naming its place in the document.

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::gridworld::GridWorld;
use super::reaching::{self, Pose, ReachingRobot, ReachingWorld};
use crate::error::{Error, Result};
use crate::mdp::file::MdpFile;
use crate::mdp::{Behaviour, Environment, Layout, Mdp, sample_trajectory};
use crate::pool::{Pool, PoolFile};
use crate::rng::Rng64;

/// The side of the paper's grid world (section 3.2), a grid world's default size.
pub const GRID_SIZE: usize = 5;

/// A world a learner can be taught in, as its JSON names it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum WorldSpec {
    /// The grid world of the paper's section 3.2 on `size x size` cells (default: the paper's
    /// [`GRID_SIZE`]), its cells one-hot, described by a `tiles x tiles` tiling
    /// (`D = tiles^2`) or by their nearness to every cell ([`GridWorld::build_nearness`]).
    /// Without `tiles` and `nearness` the features are one per cell, so a stored session's
    /// world keeps its meaning.
    Gridworld {
        /// Side of the square grid (`None`: [`GRID_SIZE`]).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        size: Option<usize>,
        /// Tiles per side (`None`: one feature per cell, or nearness).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        tiles: Option<usize>,
        /// The decay of nearness features (`None`: one feature per cell, or tiles); not with
        /// `tiles`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        nearness: Option<f64>,
    },
    /// A tabular model, an `ibps-mdp/1` document (docs/algorithm.md §9) held as written;
    /// demonstrations are sampled in it.
    Mdp {
        /// The document itself.
        mdp: serde_json::Value,
    },
    /// The reaching robot of the paper's section 3.1: demonstrations run in the simulator, the
    /// learner plans in a model estimated from `model_samples` simulated transitions. Both fields
    /// are left out of the JSON when they are the paper's.
    Reaching {
        /// The simulator's geometry and noise (default: [`ReachingRobot::paper`]).
        #[serde(default, skip_serializing_if = "is_paper_robot")]
        robot: ReachingRobot,
        /// Simulated transitions the model is estimated from (default:
        /// [`reaching::MODEL_SAMPLES`]).
        #[serde(
            default = "default_model_samples",
            skip_serializing_if = "is_default_model_samples"
        )]
        model_samples: usize,
    },
    /// A pool of candidate behaviours, an `ibps-pool/1` document (no model: the learner chooses
    /// among its candidates, [`crate::PoolLearner`]).
    Pool {
        /// The document itself (its rows checked for shape and limits while they are read).
        pool: PoolFile,
    },
}

fn is_paper_robot(robot: &ReachingRobot) -> bool {
    *robot == ReachingRobot::paper()
}
fn default_model_samples() -> usize {
    reaching::MODEL_SAMPLES
}
fn is_default_model_samples(n: &usize) -> bool {
    *n == reaching::MODEL_SAMPLES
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
    /// The pool of candidates.
    ///
    /// # Errors
    /// [`Error::Config`] for a tabular world, which is not a pool.
    pub fn into_pool(self) -> Result<Pool> {
        match self {
            Built::Pool(p) => Ok(p),
            Built::Model(w) => Err(Error::Config {
                name: "environment",
                message: format!("the {} is a model, not a pool of candidates", w.name()),
            }),
        }
    }

    /// The tabular world.
    ///
    /// # Errors
    /// [`Error::Config`] for a pool, which has no model to plan in.
    pub fn into_model(self) -> Result<World> {
        match self {
            Built::Model(w) => Ok(*w),
            Built::Pool(_) => Err(Error::Config {
                name: "environment",
                message: "a pool of candidate behaviours has no model to plan in; teach it with a pool learner"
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

    /// The document of a tabular model (as [`MdpFile::from_mdp`] writes it).
    pub fn mdp(mdp: &Mdp) -> WorldSpec {
        WorldSpec::Mdp {
            mdp: serde_json::to_value(MdpFile::from_mdp(mdp)).expect("an MDP serialises"),
        }
    }

    /// The document of a pool (as [`PoolFile::from_pool`] writes it).
    pub fn pool(pool: &Pool) -> WorldSpec {
        WorldSpec::Pool {
            pool: PoolFile::from_pool(pool),
        }
    }

    /// The world's `kind`, as in the JSON.
    pub fn kind(&self) -> &'static str {
        match self {
            WorldSpec::Gridworld { .. } => "gridworld",
            WorldSpec::Mdp { .. } => "mdp",
            WorldSpec::Reaching { .. } => "reaching",
            WorldSpec::Pool { .. } => "pool",
        }
    }

    /// Whether the world is a pool of candidates (taught by a pool learner, not planned in).
    pub fn is_pool(&self) -> bool {
        matches!(self, WorldSpec::Pool { .. })
    }

    /// Validates the pool document and builds the [`Pool`].
    ///
    /// # Errors
    /// [`Error::Config`] for a world that is not a pool; the errors of [`PoolFile::into_pool`],
    /// each naming its place in the document (`format`, `features[3][1]`, `ids[2]`, ...).
    pub fn build_pool(&self) -> Result<Pool> {
        match self {
            WorldSpec::Pool { pool } => pool.clone().into_pool(),
            other => Err(Error::Config {
                name: "environment",
                message: format!("a {} world is not a pool of candidates", other.kind()),
            }),
        }
    }

    /// Validates and builds the world; a model that is estimated (the reaching robot's) draws
    /// from `model_rng`.
    ///
    /// # Errors
    /// An invalid grid (size, tiles); an invalid MDP or pool document, naming the place (as
    /// [`crate::mdp::parse_mdp`] and [`PoolFile::into_pool`]); model estimation.
    pub fn build(&self, model_rng: &mut Rng64) -> Result<Built> {
        Ok(Built::Model(Box::new(match self {
            WorldSpec::Gridworld {
                size,
                tiles,
                nearness,
            } => {
                let size = size.unwrap_or(GRID_SIZE);
                let grid = GridWorld::square(size);
                let (model, described) = match (tiles, nearness) {
                    (Some(_), Some(_)) => {
                        return Err(Error::Config {
                            name: "nearness",
                            message: "`tiles` and `nearness` are two kinds of features: give one"
                                .into(),
                        });
                    }
                    (None, Some(decay)) => {
                        (grid.build_nearness(*decay)?, format!(", nearness {decay}"))
                    }
                    (Some(k), None) => (grid.build_tiled(Some(*k))?, format!(", {k}x{k} tiles")),
                    (None, None) => (grid.build()?, String::new()),
                };
                World {
                    model,
                    robot: None,
                    name: format!("gridworld {size}x{size}{described}"),
                }
            }
            // Through the text, so that the declared counts are checked before the arrays are
            // built and a malformed document is reported with its line and column.
            WorldSpec::Mdp { mdp } => World::from_model(crate::mdp::parse_mdp(&mdp.to_string())?),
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
            WorldSpec::Pool { .. } => return Ok(Built::Pool(self.build_pool()?)),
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
    /// The world of a tabular model given as such, named by the model: demonstrations are
    /// sampled in it.
    pub fn from_model(model: Mdp) -> World {
        World {
            name: model.name().to_string(),
            model,
            robot: None,
        }
    }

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
            size: Some(6),
            tiles: Some(3),
            nearness: None,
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

    #[test]
    fn the_json_form_is_tagged_by_kind_and_leaves_defaults_out() {
        let mdp = GridWorld::square(2)
            .build_tiled(None)
            .unwrap()
            .with_name("two");
        let pool = Pool::from_flat(vec![1.0, 0.0, 0.5, 0.5], 2).unwrap();
        let cases = [
            (
                r#"{"kind":"gridworld"}"#,
                WorldSpec::Gridworld {
                    size: None,
                    tiles: None,
                    nearness: None,
                },
            ),
            (
                r#"{"kind":"gridworld","size":6,"tiles":3}"#,
                WorldSpec::Gridworld {
                    size: Some(6),
                    tiles: Some(3),
                    nearness: None,
                },
            ),
            (
                r#"{"kind":"gridworld","nearness":0.5}"#,
                WorldSpec::Gridworld {
                    size: None,
                    tiles: None,
                    nearness: Some(0.5),
                },
            ),
            (r#"{"kind":"reaching"}"#, WorldSpec::reaching()),
            (
                r#"{"kind":"reaching","model_samples":2000}"#,
                WorldSpec::Reaching {
                    robot: ReachingRobot::paper(),
                    model_samples: 2_000,
                },
            ),
            (
                r#"{"kind":"pool","pool":{"format":"ibps-pool/1","features":[[1.0,0.0],[0.5,0.5]]}}"#,
                WorldSpec::pool(&pool),
            ),
        ];
        for (json, spec) in cases {
            assert_eq!(serde_json::to_string(&spec).unwrap(), json);
            assert_eq!(
                serde_json::from_str::<WorldSpec>(json).unwrap(),
                spec,
                "{json}"
            );
        }
        // A model's document is held as written, and builds the model it describes.
        let spec = WorldSpec::mdp(&mdp);
        let back: WorldSpec = serde_json::from_str(&serde_json::to_string(&spec).unwrap()).unwrap();
        assert_eq!(back, spec);
        let built = back
            .build(&mut stream(0, &[]))
            .and_then(Built::into_model)
            .unwrap();
        assert_eq!(built.model(), &mdp);
        assert_eq!(built.name(), "two");
        assert_eq!(
            WorldSpec::pool(&pool).build_pool().unwrap().features(),
            pool.features()
        );
        for (json, wanted) in [
            (
                r#"{"kind":"gridworld","colour":1}"#,
                "unknown field `colour`",
            ),
            (r#"{"kind":"maze"}"#, "unknown variant `maze`"),
            (r#"{"size":5}"#, "missing field `kind`"),
            (r#"{"kind":"mdp"}"#, "missing field `mdp`"),
            (
                r#"{"kind":"reaching","robot":{"arm":2}}"#,
                "unknown field `arm`",
            ),
        ] {
            let e = serde_json::from_str::<WorldSpec>(json)
                .unwrap_err()
                .to_string();
            assert!(e.contains(wanted), "{json}: {e}");
        }
    }

    #[test]
    fn invalid_documents_fail_when_built_naming_the_place() {
        let build = |json: &str| {
            serde_json::from_str::<WorldSpec>(json)
                .unwrap()
                .build(&mut stream(0, &[]))
                .map(|_| ())
                .unwrap_err()
                .to_string()
        };
        let e = build(
            r#"{"kind":"mdp","mdp":{"format":"ibps-mdp/1","num_states":2,"num_actions":1,
                "start":[[0,1]],"transitions":[[[[1,1]]],[[[5,1]]]]}}"#,
        );
        assert!(
            e.contains("transitions[1][0][0]") && e.contains("out of range"),
            "{e}"
        );
        let e = build(r#"{"kind":"pool","pool":{"format":"ibps-pool/2","features":[[1]]}}"#);
        assert!(e.contains("format") && e.contains("ibps-pool/1"), "{e}");
        let e = build(r#"{"kind":"gridworld","size":0}"#);
        assert!(!e.is_empty());
        let e = build(r#"{"kind":"gridworld","tiles":2,"nearness":0.5}"#);
        assert!(e.contains("tiles") && e.contains("nearness"), "{e}");
        for bad in ["0", "1", "-0.5", "1.5"] {
            let e = build(&format!(r#"{{"kind":"gridworld","nearness":{bad}}}"#));
            assert!(e.contains("decay") && e.contains("(0, 1)"), "{bad}: {e}");
        }
        let e = build(r#"{"kind":"gridworld","size":21,"nearness":0.5}"#);
        assert!(e.contains("21 x 21") && e.contains("20 x 20"), "{e}");
        // A pool's rows are checked while they are read.
        let e = serde_json::from_str::<WorldSpec>(
            r#"{"kind":"pool","pool":{"format":"ibps-pool/1","features":[[1,2],[3]]}}"#,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("features[1]"), "{e}");
        let grid = WorldSpec::Gridworld {
            size: None,
            tiles: None,
            nearness: None,
        };
        assert!(
            grid.build_pool()
                .unwrap_err()
                .to_string()
                .contains("not a pool")
        );
    }

    #[test]
    fn an_mdp_world_builds_the_model_its_text_describes_to_the_last_bit() {
        // Features of 17 significant digits, which a parser that is not exact gets wrong in the
        // last bit now and then: the document read back from its JSON gives the same numbers.
        let mut rng = stream(3, &[]);
        let n = 400;
        let features: Vec<String> = (0..n)
            .map(|_| {
                let x: f64 = rand::RngExt::random::<f64>(&mut rng) * 1_000.0;
                format!("[{x:.16e},{:.16e}]", 1.0 / (1.0 + x))
            })
            .collect();
        let transitions = vec!["[[[0,1]]]"; n].join(",");
        let doc = format!(
            r#"{{"format":"ibps-mdp/1","num_states":{n},"num_actions":1,"start":[[0,1]],
                "transitions":[{transitions}],"features":[{}]}}"#,
            features.join(",")
        );
        let spec: WorldSpec =
            serde_json::from_str(&format!(r#"{{"kind":"mdp","mdp":{doc}}}"#)).unwrap();
        let built = spec
            .build(&mut stream(0, &[]))
            .and_then(Built::into_model)
            .unwrap();
        let direct = crate::mdp::parse_mdp(&doc).unwrap();
        assert!(
            built.model() == &direct,
            "a number changed on the way through the JSON"
        );
    }
}
