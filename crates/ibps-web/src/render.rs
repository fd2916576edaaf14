//! The next demonstration as the server renders it ([`Next`]): the learner's choice, run in the
//! world with the world stream of `(seed, step)`.

use std::time::Instant;

use ibps::rng::demonstration;
use ibps::{Behaviour, Learner, World};
use serde::Serialize;

use crate::error::{AppError, AppResult};
use crate::world::{Frame, frames};

/// The demonstration the session waits a verdict on, as the server renders it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Next {
    /// Its index in the session (the `step` to post with the verdict).
    pub step: usize,
    /// What the robot is asked to demonstrate: `uniform_random` first, then a `policy` (an action per state).
    pub behaviour: Behaviour,
    /// The server's own rendition in the environment: the visited states.
    pub states: Vec<usize>,
    /// Their feature vector `u`.
    pub features: Vec<f64>,
    /// The reaching robot's poses and camera images, step by step (reaching robot only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frames: Option<Vec<Frame>>,
    /// Whether a verdict is expected (false for the first demonstration).
    pub needs_verdict: bool,
    /// When it was first computed, milliseconds since the Unix epoch.
    pub shown_ms: i64,
    /// Time the learner spent choosing it, in milliseconds.
    pub select_ms: f64,
}

/// The demonstration `learner` asks for next, rendered in the world with the world stream of
/// `(seed, step)`.
pub fn render_next(learner: &Learner, seed: u64, world: &World) -> AppResult<Next> {
    let step = learner.n_demonstrations();
    let clock = Instant::now();
    let behaviour = learner.ask().map_err(AppError::internal)?;
    let select_ms = clock.elapsed().as_secs_f64() * 1e3;
    let mut rng = demonstration(seed, step, None);
    let horizon = learner.settings().select.horizon;
    let (states, poses) = world.demonstrate_with_poses(&behaviour, horizon, &mut rng);
    let frames = world.robot().zip(poses).map(|(r, p)| frames(r, &p));
    let features = learner.features(&states).map_err(AppError::internal)?;
    Ok(Next {
        step,
        behaviour,
        states,
        features,
        frames,
        needs_verdict: step > 0,
        shown_ms: now_ms(),
        select_ms,
    })
}

/// One of the demonstrations shown together for a choice of the best, as the server renders it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ShownDemo {
    /// Its 0-based index in the order shown (the `choice` that names it best).
    pub index: usize,
    /// What the robot is asked to demonstrate (a `policy`: an action per state).
    pub behaviour: Behaviour,
    /// The server's own rendition in the environment: the visited states.
    pub states: Vec<usize>,
    /// Their feature vector `u`.
    pub features: Vec<f64>,
    /// The reaching robot's poses and camera images, step by step (reaching robot only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frames: Option<Vec<Frame>>,
}

/// The demonstrations the session shows together for a choice of the best (docs/algorithm.md
/// §11), as the server renders them.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NextSet {
    /// The step of the first of them (the `step` to post with the choice).
    pub step: usize,
    /// How many were asked for; `demonstrations` has fewer when the learner finds fewer
    /// behaviours worth showing.
    pub k: usize,
    /// The new demonstrations, in the order shown.
    pub demonstrations: Vec<ShownDemo>,
    /// When they were first computed, milliseconds since the Unix epoch.
    pub shown_ms: i64,
    /// Time the learner spent choosing them, in milliseconds.
    pub select_ms: f64,
}

/// The `k` demonstrations `learner` asks to show together next ([`Learner::ask_set`]), the
/// `j`-th rendered in the world with the world stream of `(seed, step, j)`.
///
/// # Errors
/// [`AppError::Internal`] if the learner fails to choose.
pub fn render_set(learner: &Learner, seed: u64, world: &World, k: usize) -> AppResult<NextSet> {
    let step = learner.n_demonstrations();
    let clock = Instant::now();
    let behaviours = learner.ask_set(k).map_err(AppError::internal)?;
    let select_ms = clock.elapsed().as_secs_f64() * 1e3;
    let horizon = learner.settings().select.horizon;
    let demonstrations = behaviours
        .into_iter()
        .enumerate()
        .map(|(j, behaviour)| {
            let mut rng = demonstration(seed, step, Some(j));
            let (states, poses) = world.demonstrate_with_poses(&behaviour, horizon, &mut rng);
            let frames = world.robot().zip(poses).map(|(r, p)| frames(r, &p));
            let features = learner.features(&states).map_err(AppError::internal)?;
            Ok(ShownDemo {
                index: j,
                behaviour,
                states,
                features,
                frames,
            })
        })
        .collect::<AppResult<Vec<_>>>()?;
    Ok(NextSet {
        step,
        k,
        demonstrations,
        shown_ms: now_ms(),
        select_ms,
    })
}

/// Milliseconds since the Unix epoch.
pub fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as i64)
}
