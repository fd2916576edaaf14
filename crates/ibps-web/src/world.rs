//! The worlds a session teaches in, as the API describes them ([`EnvironmentSpec`]), built
//! through the core's catalogue, and the reaching robot's camera frames.

use ibps::env::reaching::Pose;
use ibps::env::{ReachingRobot, World, WorldSpec};
use ibps::pool::{Pool, PoolFile};
use ibps::rng::{role, stream};
use serde::{Deserialize, Serialize};

use crate::error::{AppError, AppResult};

/// The world a session teaches in: the core's [`WorldSpec`], whose JSON (tagged by `kind`:
/// `gridworld`, `mdp`, `reaching`, `pool`) is the API's `environment` and what a stored session
/// keeps. The server teaches the paper's reaching robot only ([`build`] refuses another).
pub type EnvironmentSpec = WorldSpec;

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

/// Reads an environment from JSON. A pool is read straight into its document: the generic
/// reading of a tagged enum first buffers the whole value (tens of bytes per number, far more
/// than the pool itself), so a pool's `kind` is looked up first.
///
/// # Errors
/// The message of the first problem, with its path (`pool.features[3]: ...`).
pub fn from_json(text: &str) -> Result<EnvironmentSpec, String> {
    let pool = serde_json::from_str::<Kind>(text).is_ok_and(|k| k.kind.as_deref() == Some("pool"));
    if pool {
        let read: PoolEnvironment =
            serde_path_to_error::deserialize(&mut serde_json::Deserializer::from_str(text))
                .map_err(|e| e.to_string())?;
        return Ok(WorldSpec::Pool { pool: read.pool });
    }
    serde_path_to_error::deserialize(&mut serde_json::Deserializer::from_str(text))
        .map_err(|e| e.to_string())
}

/// [`from_json`] as a field's deserializer (the request's `environment`).
///
/// # Errors
/// As [`from_json`].
pub fn deserialize_streamed<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<EnvironmentSpec, D::Error> {
    let raw = Box::<serde_json::value::RawValue>::deserialize(d)?;
    from_json(raw.get()).map_err(serde::de::Error::custom)
}

/// Validates a pool document with the core's checks and builds the [`Pool`].
///
/// # Errors
/// [`AppError::Invalid`] naming the place of the document that fails validation (`format`,
/// `features[3][1]`, `ids[2]`, ...); [`AppError::Internal`] for a world that is not a pool.
pub fn build_pool(spec: &EnvironmentSpec) -> AppResult<Pool> {
    if !spec.is_pool() {
        return Err(AppError::Internal(format!(
            "a {} world is not a pool",
            spec.kind()
        )));
    }
    spec.build_pool()
        .map_err(|e| AppError::Invalid(format!("the pool is invalid: {e}")))
}

/// Builds the world through the core's catalogue; the reaching robot's model is estimated from
/// the stream `(seed, MODEL)`, so a restored session gets the identical model.
///
/// # Errors
/// [`AppError::Invalid`] for an invalid grid world, an MDP document that fails validation
/// (naming the place), or a reaching robot other than the paper's; [`AppError::Internal`] for a
/// pool, which has no model ([`build_pool`]).
pub fn build(spec: &EnvironmentSpec, seed: u64) -> AppResult<World> {
    if matches!(spec, WorldSpec::Reaching { .. }) && *spec != WorldSpec::reaching() {
        return Err(AppError::Invalid(
            "`robot`, `model_samples`: this server teaches the paper's reaching robot, \
             `{\"kind\": \"reaching\"}`"
                .into(),
        ));
    }
    spec.build(&mut stream(seed, &role::MODEL))
        .and_then(ibps::env::Built::into_model)
        .map_err(|e| match spec {
            WorldSpec::Gridworld { .. } => {
                AppError::Invalid(format!("the grid world is invalid: {e}"))
            }
            WorldSpec::Mdp { .. } => AppError::Invalid(format!("the MDP is invalid: {e}")),
            _ => AppError::internal(e),
        })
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
