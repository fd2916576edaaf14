//! The worlds of sweep files: the `[environment]` table ([`EnvSpec`]) and what it builds
//! ([`World`]: the environment that demonstrates, the teacher's true utility, the metrics).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use ibps::env::ReachingRobot;
use ibps::mdp::Layout;
use ibps::rng::{role, stream};
use ibps::{Behaviour, GridWorld, WorldSpec};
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
    /// A pool of candidate behaviours (an `ibps-pool/1` file or a `.npy` array of shape
    /// `[N, D]`) and an `ibps-utility/1` file of `D` weights (paths relative to the sweep file):
    /// the learner asks about candidates of the pool, and rows score the candidate it would
    /// answer with. The header's `random_true_utility` is the pool's mean true utility.
    Pool {
        /// The pool file.
        pool: PathBuf,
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

/// What a setting's learner is taught over.
pub enum Env {
    /// A tabular world: the core's world rolls out demonstrations; its `model()` is what the
    /// learner plans with.
    Model(Box<ibps::World>),
    /// A pool of candidate behaviours.
    Pool(ibps::Pool),
}

impl Env {
    /// The utility dimension `D`.
    pub fn dim(&self) -> usize {
        match self {
            Env::Model(w) => w.model().dim(),
            Env::Pool(p) => p.dim(),
        }
    }

    /// The tabular model, for a tabular world.
    pub fn model(&self) -> Option<&ibps::Mdp> {
        match self {
            Env::Model(w) => Some(w.model()),
            Env::Pool(_) => None,
        }
    }
}

/// `u_bar` of the uniformly random stochastic policy (a fresh uniform action at every step, the
/// first demonstration's behaviour) from `mu0` over horizon `H`, exactly: the distribution over
/// states is pushed through the action-averaged transitions, as `ibps::mdp::occupancy` does for
/// a deterministic policy.
pub fn uniform_random_features(
    mdp: &ibps::Mdp,
    horizon: usize,
    gamma: f64,
    normalize: bool,
) -> Vec<f64> {
    let (n, na) = (mdp.n_states(), mdp.n_actions());
    let mut dist = vec![0.0; n];
    for &(s, p) in mdp.start() {
        dist[s] += p;
    }
    let mut visits = vec![0.0; n];
    let mut g = 1.0;
    for h in 0..horizon {
        for (v, d) in visits.iter_mut().zip(&dist) {
            *v += g * d;
        }
        if h + 1 == horizon {
            break;
        }
        let mut next = vec![0.0; n];
        for (s, &d) in dist.iter().enumerate() {
            if d == 0.0 {
                continue;
            }
            for a in 0..na {
                let (ts, ps) = mdp.transitions(s, a);
                for (&t, &p) in ts.iter().zip(ps) {
                    next[t] += d * p / na as f64;
                }
            }
        }
        dist = next;
        g *= gamma;
    }
    mdp.features_of_visits(&visits, normalize)
}

/// A built environment: what demonstrates, the teacher's `w*`, and how to draw it.
pub struct World {
    /// The world the learner is taught over.
    pub env: Env,
    /// The true utility, unit-normalised.
    pub w_star: Vec<f64>,
    /// A human-readable name.
    pub name: String,
    /// The model's layout, if any (what the records header carries).
    pub layout: Option<Layout>,
    /// The model's state names, when features are one per state and the model names them.
    pub state_names: Option<Vec<String>>,
    /// The goal-visits metric, for environments that have one.
    pub goal_visits: Option<GoalVisits>,
    /// The true utility of a uniformly random behaviour, where it is known (a pool's mean).
    pub random_utility: Option<f64>,
}

impl World {
    /// The world of a tabular model given as such (demonstrations sampled in it), named `name`.
    ///
    /// # Errors
    /// None today.
    pub fn from_model(model: ibps::Mdp, w_star: Vec<f64>, name: String) -> Result<World> {
        Ok(World::new(
            ibps::World::from_model(model),
            w_star,
            name,
            true,
        ))
    }

    /// The world of a pool of candidate behaviours, named `name`, with the unit-normalised true
    /// utility `w_star` (as `ibps::mdp::load_utility` and `ibps::sphere::unit` give it).
    ///
    /// # Errors
    /// A `w_star` that does not fit the pool.
    pub fn from_pool(pool: ibps::Pool, w_star: Vec<f64>, name: String) -> Result<World> {
        let mean = ibps::pool::PoolRecorder::new(&pool, &w_star)?.mean;
        Ok(World {
            name,
            env: Env::Pool(pool),
            w_star,
            layout: None,
            state_names: None,
            goal_visits: None,
            random_utility: Some(mean),
        })
    }

    fn new(env: ibps::World, w_star: Vec<f64>, name: String, names_if_one_hot: bool) -> World {
        let model = env.model();
        World {
            layout: model.layout().cloned(),
            state_names: (!names_if_one_hot || model.dim() == model.n_states())
                .then(|| model.state_names().map(<[String]>::to_vec))
                .flatten(),
            env: Env::Model(Box::new(env)),
            w_star,
            name,
            goal_visits: None,
            random_utility: None,
        }
    }
}

impl EnvSpec {
    /// Builds the environment through the core's [`WorldSpec`]; relative paths are taken from
    /// `base_dir`.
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
                let n = size.unwrap_or(ibps::env::GRID_SIZE);
                let env = WorldSpec::Gridworld {
                    size: *size,
                    tiles: *tiles,
                }
                .build(&mut stream(0, &[]))?
                .into_model()?;
                let g = GridWorld::square(n);
                let (w_star, what) = match utility {
                    GridUtility::Distance => (g.true_utility_tiled(*tiles)?, "w* ~ 2^-d"),
                    GridUtility::GoalOnly => (g.goal_only_utility_tiled(*tiles)?, "goal-only w*"),
                };
                let name = format!("{}, {what}", env.name());
                let mut world = World::new(env, w_star, name, false);
                world.state_names = None;
                Ok(world)
            }
            EnvSpec::Reaching {
                robot,
                model_samples,
                model_seed,
                goal_rollouts,
            } => {
                let env = WorldSpec::Reaching {
                    robot: *robot,
                    model_samples: *model_samples,
                }
                .build(&mut stream(*model_seed, &[]))
                .and_then(ibps::env::Built::into_model)
                .context("cannot estimate the reaching robot's model")?;
                let (robot, rollouts) = (*robot, *goal_rollouts);
                let metric = move |l: &ibps::Learner| {
                    // Seeded by the run and the interaction: reproducible, thread-independent.
                    let mut rng =
                        stream(l.seed(), &[role::GOAL_VISITS, l.n_demonstrations() as u64]);
                    let behaviour = Behaviour::Policy(l.best_policy());
                    robot.goal_visits(&behaviour, l.settings().horizon, rollouts, &mut rng)
                };
                let name = env.name().to_string();
                let mut world = World::new(env, ReachingRobot::true_utility(), name, false);
                world.goal_visits = Some(Box::new(metric));
                Ok(world)
            }
            EnvSpec::File { mdp, utility } => {
                let (m, u) = (base_dir.join(mdp), base_dir.join(utility));
                let model = ibps::mdp::load_mdp(&m)
                    .with_context(|| format!("cannot load the MDP {}", m.display()))?;
                let w_star = ibps::mdp::load_utility(&u, model.dim())
                    .with_context(|| format!("cannot load the utility {}", u.display()))?;
                World::from_model(model, w_star, mdp.display().to_string())
            }
            EnvSpec::Pool { pool, utility } => {
                let (p, u) = (base_dir.join(pool), base_dir.join(utility));
                let candidates = ibps::pool::load_pool(&p)
                    .with_context(|| format!("cannot load the pool {}", p.display()))?;
                let w_star = ibps::mdp::load_utility(&u, candidates.dim())
                    .with_context(|| format!("cannot load the utility {}", u.display()))?;
                let name = format!(
                    "{} ({} candidates, D = {})",
                    pool.display(),
                    candidates.len(),
                    candidates.dim()
                );
                World::from_pool(candidates, w_star, name)
            }
        }
    }
}
