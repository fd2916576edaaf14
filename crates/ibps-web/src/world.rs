//! The worlds a session teaches in, as the API describes them ([`EnvironmentSpec`]), built
//! through the core's catalogue, and the reaching robot's camera frames.

use ibps::env::reaching::Pose;
use ibps::env::{ReachingRobot, World, WorldSpec};
use ibps::pool::{Pool, PoolFile};
use ibps::rng::{role, stream};
use serde::{Deserialize, Serialize};

use crate::error::{AppError, AppResult};

/// The world a session teaches in.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum EnvironmentSpec {
    /// The grid world of section 3.2: the paper's 5 x 5, or `size x size` cells, described by
    /// one-hot cells or a `tiles x tiles` tiling (`D = tiles^2`).
    Gridworld {
        /// Side of the square grid (default 5).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        size: Option<usize>,
        /// Tiles per side (default: one-hot cells).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        tiles: Option<usize>,
    },
    /// An uploaded `ibps-mdp/1` document (drawn on its `layout`, or on one row without one).
    Mdp {
        /// The MDP document itself.
        mdp: serde_json::Value,
    },
    /// The paper's reaching robot (section 3.1): demonstrations run in the simulator, the
    /// learner plans in a model estimated from it with the session's seed.
    Reaching {},
    /// A pool of candidate behaviours, an `ibps-pool/1` document (features, and optional ids,
    /// media and feature names): the learner asks about its candidates ([`ibps::PoolLearner`]).
    Pool {
        /// The pool document itself.
        pool: PoolFile,
    },
}

/// One step of a reaching demonstration: the robot's pose (top-down) and what its camera sees.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Frame {
    /// Position and heading on the floor.
    pub pose: Pose,
    /// The lit pixels `(column, row)` of the target's LEDs in the 52 x 39 image.
    pub pixels: Vec<(usize, usize)>,
}

/// A pool environment as read from JSON: the document is read straight from the text (its
/// rows checked while they are read, [`ibps::pool::file::Rows`]), never buffered first as the
/// tagged enum's generic content would be.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PoolEnvironment {
    #[allow(dead_code)]
    kind: String,
    pool: PoolFile,
}

/// The `kind` of an environment, the other fields skipped unread.
#[derive(Deserialize)]
struct Kind {
    kind: Option<String>,
}

impl EnvironmentSpec {
    /// Reads an environment from JSON. A pool is read straight into its document: the generic
    /// reading of a tagged enum first buffers the whole value (tens of bytes per number, far more
    /// than the pool itself), so a pool's `kind` is looked up first.
    ///
    /// # Errors
    /// The message of the first problem, with its path (`pool.features[3]: ...`).
    pub fn from_json(text: &str) -> Result<EnvironmentSpec, String> {
        let pool =
            serde_json::from_str::<Kind>(text).is_ok_and(|k| k.kind.as_deref() == Some("pool"));
        if pool {
            let read: PoolEnvironment =
                serde_path_to_error::deserialize(&mut serde_json::Deserializer::from_str(text))
                    .map_err(|e| e.to_string())?;
            return Ok(EnvironmentSpec::Pool { pool: read.pool });
        }
        serde_path_to_error::deserialize(&mut serde_json::Deserializer::from_str(text))
            .map_err(|e| e.to_string())
    }

    /// [`EnvironmentSpec::from_json`] as a field's deserializer (the request's `environment`).
    ///
    /// # Errors
    /// As [`EnvironmentSpec::from_json`].
    pub fn deserialize_streamed<'de, D: serde::Deserializer<'de>>(
        d: D,
    ) -> Result<EnvironmentSpec, D::Error> {
        let raw = Box::<serde_json::value::RawValue>::deserialize(d)?;
        EnvironmentSpec::from_json(raw.get()).map_err(serde::de::Error::custom)
    }

    /// The environment's kind, as in the JSON.
    pub fn kind(&self) -> &'static str {
        match self {
            EnvironmentSpec::Gridworld { .. } => "gridworld",
            EnvironmentSpec::Mdp { .. } => "mdp",
            EnvironmentSpec::Reaching {} => "reaching",
            EnvironmentSpec::Pool { .. } => "pool",
        }
    }

    /// Whether the world is a pool of candidates (taught by a pool learner, not planned in).
    pub fn is_pool(&self) -> bool {
        matches!(self, EnvironmentSpec::Pool { .. })
    }

    /// Validates a pool document with the core's checks and builds the [`Pool`].
    ///
    /// # Errors
    /// [`AppError::Invalid`] naming the place of the document that fails validation (`format`,
    /// `features[3][1]`, `ids[2]`, ...); [`AppError::Internal`] for a world that is not a pool.
    pub fn build_pool(&self) -> AppResult<Pool> {
        match self {
            EnvironmentSpec::Pool { pool } => pool
                .clone()
                .into_pool()
                .map_err(|e| AppError::Invalid(format!("the pool is invalid: {e}"))),
            other => Err(AppError::Internal(format!(
                "a {} world is not a pool",
                other.kind()
            ))),
        }
    }

    /// Builds the world through the core's catalogue; the reaching robot's model is estimated
    /// from the stream `(seed, MODEL)`, so a restored session gets the identical model.
    ///
    /// # Errors
    /// [`AppError::Invalid`] naming the place of the MDP document that fails validation;
    /// [`AppError::Internal`] for a pool, which has no model ([`EnvironmentSpec::build_pool`]).
    pub fn build(&self, seed: u64) -> AppResult<World> {
        let spec = match self {
            EnvironmentSpec::Gridworld { size, tiles } => WorldSpec::Gridworld {
                size: size.unwrap_or(5),
                tiles: *tiles,
            },
            EnvironmentSpec::Mdp { mdp } => WorldSpec::Model(
                ibps::mdp::parse_mdp(&mdp.to_string())
                    .map_err(|e| AppError::Invalid(format!("the MDP is invalid: {e}")))?,
            ),
            EnvironmentSpec::Reaching {} => WorldSpec::reaching(),
            EnvironmentSpec::Pool { .. } => WorldSpec::Pool(self.build_pool()?),
        };
        spec.build(&mut stream(seed, &role::MODEL))
            .and_then(ibps::env::Built::into_model)
            .map_err(|e| match self {
                EnvironmentSpec::Gridworld { .. } => {
                    AppError::Invalid(format!("the grid world is invalid: {e}"))
                }
                _ => AppError::internal(e),
            })
    }
}

/// The camera frames of a run of poses in the reaching simulator.
pub fn frames(robot: &ReachingRobot, poses: &[Pose]) -> Vec<Frame> {
    poses
        .iter()
        .map(|p| Frame {
            pose: *p,
            pixels: robot.led_pixels(p),
        })
        .collect()
}
