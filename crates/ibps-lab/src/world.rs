//! The worlds of sweep files: the `[environment]` table ([`EnvSpec`]) and what it builds
//! ([`World`]: the environment that demonstrates, the teacher's true utility, the metrics).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use ibps::env::ReachingRobot;
use ibps::mdp::Layout;
use ibps::rng::{role, stream};
use ibps::{Behaviour, Environment, GridWorld};
use serde::{Deserialize, Serialize};

/// Which true utility a grid world's teacher has.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GridUtility {
    /// The project's `w*(s) ~ 2^{-d(s)}`, `d` the Manhattan distance to the goal
    /// (docs/algorithm.md §8).
    #[default]
    Distance,
    /// 1 at the goal, 0 elsewhere.
    GoalOnly,
}

/// The environment of a setting.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum EnvSpec {
    /// The paper's 5 x 5 grid world (section 3.2).
    Gridworld {
        /// The teacher's true utility.
        #[serde(default)]
        utility: GridUtility,
        /// Side `N` of an `N x N` grid with the paper's dynamics, start in the centre and goal
        /// in the upper-right corner (default: the paper's 5).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        size: Option<usize>,
        /// Describe the cells by a `K x K` tiling (`D = K^2`) instead of one-hot cells; the
        /// true utility is then `2^-d` per tile (or 1 at the goal's tile).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        tiles: Option<usize>,
    },
    /// An `ibps-mdp/1` file and an `ibps-utility/1` file (paths relative to the sweep file).
    File {
        /// The MDP file.
        mdp: PathBuf,
        /// The true-utility file.
        utility: PathBuf,
    },
    /// The reaching robot of section 3.1 (`ibps::env::reaching`): demonstrations run in the
    /// simulator, the learner plans in a tabular model estimated from it once per setting, and
    /// every row carries `goal_visits` (Fig. 1.b). The teacher's `w*` is
    /// `ReachingRobot::true_utility()`.
    Reaching {
        /// The simulator's geometry and noise (default: the project's reproduction).
        #[serde(default)]
        robot: ReachingRobot,
        /// Simulated transitions the model is estimated from.
        #[serde(default = "default_model_samples")]
        model_samples: usize,
        /// Seed of the model estimation.
        #[serde(default)]
        model_seed: u64,
        /// Simulated demonstrations of the current answer that `goal_visits` averages.
        #[serde(default = "default_goal_rollouts")]
        goal_rollouts: usize,
    },
}

fn default_model_samples() -> usize {
    ibps::env::reaching::MODEL_SAMPLES
}
fn default_goal_rollouts() -> usize {
    20
}

impl Default for EnvSpec {
    fn default() -> Self {
        EnvSpec::Gridworld {
            utility: GridUtility::Distance,
            size: None,
            tiles: None,
        }
    }
}

/// The goal-visits metric of an environment, evaluated on the learner after each interaction.
pub type GoalVisits = Box<dyn Fn(&ibps::Learner) -> f64 + Send + Sync>;

/// A built environment: what demonstrates, the teacher's `w*`, and how to draw it.
pub struct World {
    /// Rolls out demonstrations; its `model()` is what the learner plans with.
    pub env: Box<dyn Environment + Send + Sync>,
    /// The true utility, unit-normalised.
    pub w_star: Vec<f64>,
    /// A human-readable name.
    pub name: String,
    /// The model's layout, if any.
    pub layout: Option<Layout>,
    /// The model's state names, when features are one per state and the model names them.
    pub state_names: Option<Vec<String>>,
    /// The goal-visits metric, for environments that have one.
    pub goal_visits: Option<GoalVisits>,
}

impl EnvSpec {
    /// Builds the environment; relative paths are taken from `base_dir`.
    ///
    /// # Errors
    /// Files that cannot be loaded, named.
    pub fn build(&self, base_dir: &Path) -> Result<World> {
        match self {
            EnvSpec::Gridworld {
                utility,
                size,
                tiles,
            } => {
                let n = size.unwrap_or(5);
                let g = GridWorld::square(n);
                let mdp = g.build_tiled(*tiles)?;
                let (w_star, what) = match utility {
                    GridUtility::Distance => (g.true_utility_tiled(*tiles)?, "w* ~ 2^-d"),
                    GridUtility::GoalOnly => (g.goal_only_utility_tiled(*tiles)?, "goal-only w*"),
                };
                let tiling = tiles.map_or_else(String::new, |k| format!(", {k}x{k} tiles"));
                Ok(World {
                    layout: mdp.layout().cloned(),
                    state_names: None,
                    env: Box::new(mdp),
                    w_star,
                    name: format!("gridworld {n}x{n}{tiling}, {what}"),
                    goal_visits: None,
                })
            }
            EnvSpec::Reaching {
                robot,
                model_samples,
                model_seed,
                goal_rollouts,
            } => {
                let world = robot
                    .world(*model_samples, &mut stream(*model_seed, &[]))
                    .context("cannot estimate the reaching robot's model")?;
                let (robot, rollouts) = (*robot, *goal_rollouts);
                let metric = move |l: &ibps::Learner| {
                    // Seeded by the run and the interaction: reproducible, thread-independent.
                    let mut rng =
                        stream(l.seed(), &[role::GOAL_VISITS, l.n_demonstrations() as u64]);
                    let behaviour = Behaviour::Policy(l.best_policy());
                    robot.goal_visits(&behaviour, l.settings().horizon, rollouts, &mut rng)
                };
                Ok(World {
                    layout: world.model.layout().cloned(),
                    state_names: world.model.state_names().map(<[String]>::to_vec),
                    env: Box::new(world),
                    w_star: ReachingRobot::true_utility(),
                    name: format!("reaching robot, model from {model_samples} transitions"),
                    goal_visits: Some(Box::new(metric)),
                })
            }
            EnvSpec::File { mdp, utility } => {
                let (m, u) = (base_dir.join(mdp), base_dir.join(utility));
                let model = ibps::mdp::load_mdp(&m)
                    .with_context(|| format!("cannot load the MDP {}", m.display()))?;
                let w_star = ibps::mdp::load_utility(&u, model.dim())
                    .with_context(|| format!("cannot load the utility {}", u.display()))?;
                Ok(World {
                    layout: model.layout().cloned(),
                    state_names: (model.dim() == model.n_states())
                        .then(|| model.state_names().map(<[String]>::to_vec))
                        .flatten(),
                    env: Box::new(model),
                    w_star,
                    name: mdp.display().to_string(),
                    goal_visits: None,
                })
            }
        }
    }
}
