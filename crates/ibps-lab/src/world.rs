//! The worlds of sweep files: the `[environment]` table ([`EnvSpec`]) and what it builds
//! ([`World`]: the environment that demonstrates, the teacher's true utility, the metrics).
//!
//! An `[environment]` table is the world as the core names it ([`WorldSpec`], its documents
//! given by file paths relative to the sweep file) with the teacher's part beside it (the true
//! utility, the reaching robot's model seed and goal rollouts): [`EnvSpec::resolve`] separates
//! the two, and every world is built by the core. The table's form is what results headers
//! carry, so it names the files, not their contents.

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
        /// Describe the cells by their nearness to every cell at this decay
        /// ([`GridWorld::build_nearness`]); the teacher's `w*` then gives each cell the utility
        /// the one-hot grid's teacher gives it ([`GridWorld::nearness_weights`]), unit-normalised
        /// as every teacher's is.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        nearness: Option<f64>,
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
    /// A world given in memory with its true utility (`ibps.run` in Python on a model or a pool
    /// object), named `name`: the plan names it, and runs are given the built [`World`]; it
    /// cannot be built from a sweep file.
    Given {
        /// What the world is (the model's name, or the pool's size).
        name: String,
    },
}

/// The teacher's part of an environment: where its true utility comes from, and what the
/// reaching robot's metric needs.
#[derive(Debug, Clone, PartialEq)]
pub enum Teacher {
    /// A grid world's utility of the given kind, on the grid's cells or tiles.
    Grid(GridUtility),
    /// An `ibps-utility/1` file (a model's or a pool's), named by its path as written and where
    /// it is read from.
    File {
        /// The path as the sweep file writes it (what the world is named by).
        world: PathBuf,
        /// The utility file, resolved.
        utility: PathBuf,
    },
    /// The reaching robot's `w*` ([`ReachingRobot::true_utility`]) and `goal_visits` over
    /// `goal_rollouts` simulated demonstrations.
    Reaching {
        /// Simulated demonstrations of the current answer that `goal_visits` averages.
        goal_rollouts: usize,
    },
}

/// An environment resolved: the core's world, the seed its model is estimated with, and the
/// teacher's part.
#[derive(Debug, Clone, PartialEq)]
pub struct Resolved {
    /// The world, its documents read.
    pub world: WorldSpec,
    /// Seed of the model estimation (the reaching robot's; 0 for the others, which draw none).
    pub model_seed: u64,
    /// The teacher's part.
    pub teacher: Teacher,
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
            nearness: None,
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
    /// Separates the world, as the core names it, from the teacher's part; the MDP or pool file
    /// is read (relative to `base_dir`), and validated when the world is built.
    ///
    /// # Errors
    /// Files that cannot be read, named; a world given in memory, which has nothing to read.
    pub fn resolve(&self, base_dir: &Path) -> Result<Resolved> {
        let (world, model_seed, teacher) = match self {
            EnvSpec::Gridworld {
                utility,
                size,
                tiles,
                nearness,
            } => (
                WorldSpec::Gridworld {
                    size: *size,
                    tiles: *tiles,
                    nearness: *nearness,
                },
                0,
                Teacher::Grid(*utility),
            ),
            EnvSpec::Reaching {
                robot,
                model_samples,
                model_seed,
                goal_rollouts,
            } => (
                WorldSpec::Reaching {
                    robot: *robot,
                    model_samples: *model_samples,
                },
                *model_seed,
                Teacher::Reaching {
                    goal_rollouts: *goal_rollouts,
                },
            ),
            EnvSpec::File { mdp, utility } => {
                let m = base_dir.join(mdp);
                let document = ibps::mdp::read_mdp_document(&m)
                    .with_context(|| format!("cannot load the MDP {}", m.display()))?;
                let teacher = Teacher::File {
                    world: mdp.clone(),
                    utility: base_dir.join(utility),
                };
                (WorldSpec::Mdp { mdp: document }, 0, teacher)
            }
            EnvSpec::Pool { pool, utility } => {
                let p = base_dir.join(pool);
                let candidates = ibps::pool::load_pool(&p)
                    .with_context(|| format!("cannot load the pool {}", p.display()))?;
                let teacher = Teacher::File {
                    world: pool.clone(),
                    utility: base_dir.join(utility),
                };
                (WorldSpec::pool(&candidates), 0, teacher)
            }
            EnvSpec::Given { name } => anyhow::bail!(
                "the world `{name}` was given in memory: it has no file to be built from"
            ),
        };
        Ok(Resolved {
            world,
            model_seed,
            teacher,
        })
    }

    /// Builds the environment: its world through the core's [`WorldSpec`], then the teacher's
    /// true utility and metrics; relative paths are taken from `base_dir`.
    ///
    /// # Errors
    /// Files that cannot be loaded, named; an invalid world.
    pub fn build(&self, base_dir: &Path) -> Result<World> {
        let Resolved {
            world,
            model_seed,
            teacher,
        } = self.resolve(base_dir)?;
        let built = world.build(&mut stream(model_seed, &[]));
        match (teacher, &world) {
            (
                Teacher::Grid(utility),
                WorldSpec::Gridworld {
                    size,
                    tiles,
                    nearness,
                },
            ) => {
                let env = built?.into_model()?;
                let g = GridWorld::square(size.unwrap_or(ibps::env::GRID_SIZE));
                let (w_star, what) = match utility {
                    GridUtility::Distance => (g.true_utility_tiled(*tiles)?, "w* ~ 2^-d"),
                    GridUtility::GoalOnly => (g.goal_only_utility_tiled(*tiles)?, "goal-only w*"),
                };
                // the same utility of each cell, in the nearness features' weights
                let w_star = match nearness {
                    Some(decay) => {
                        let w = g.nearness_weights(*decay, &w_star)?;
                        ibps::sphere::unit(&w, w.len(), "w*")?
                    }
                    None => w_star,
                };
                let name = format!("{}, {what}", env.name());
                let mut world = World::new(env, w_star, name, false);
                world.state_names = None;
                Ok(world)
            }
            (Teacher::Reaching { goal_rollouts }, WorldSpec::Reaching { robot, .. }) => {
                let env = built
                    .and_then(ibps::env::Built::into_model)
                    .context("cannot estimate the reaching robot's model")?;
                let robot = *robot;
                let metric = move |l: &ibps::Learner| {
                    // Seeded by the run and the interaction: reproducible, thread-independent.
                    let mut rng =
                        stream(l.seed(), &[role::GOAL_VISITS, l.n_demonstrations() as u64]);
                    let behaviour = Behaviour::Policy(l.best_policy());
                    robot.goal_visits(
                        &behaviour,
                        l.settings().select.horizon,
                        goal_rollouts,
                        &mut rng,
                    )
                };
                let name = env.name().to_string();
                let mut world = World::new(env, ReachingRobot::true_utility(), name, false);
                world.goal_visits = Some(Box::new(metric));
                Ok(world)
            }
            (
                Teacher::File {
                    world: path,
                    utility,
                },
                WorldSpec::Mdp { .. },
            ) => {
                // Named as loading the file names it: the document was read from it.
                let file = base_dir.join(&path);
                let m = built
                    .and_then(ibps::env::Built::into_model)
                    .map_err(|e| e.in_file(file.display().to_string()))
                    .with_context(|| format!("cannot load the MDP {}", file.display()))?;
                let w_star = ibps::mdp::load_utility(&utility, m.model().dim())
                    .with_context(|| format!("cannot load the utility {}", utility.display()))?;
                Ok(World::new(m, w_star, path.display().to_string(), true))
            }
            (
                Teacher::File {
                    world: path,
                    utility,
                },
                WorldSpec::Pool { .. },
            ) => {
                let file = base_dir.join(&path);
                let candidates = built
                    .and_then(ibps::env::Built::into_pool)
                    .map_err(|e| e.in_file(file.display().to_string()))
                    .with_context(|| format!("cannot load the pool {}", file.display()))?;
                let w_star = ibps::mdp::load_utility(&utility, candidates.dim())
                    .with_context(|| format!("cannot load the utility {}", utility.display()))?;
                let name = format!(
                    "{} ({} candidates, D = {})",
                    path.display(),
                    candidates.len(),
                    candidates.dim()
                );
                World::from_pool(candidates, w_star, name)
            }
            (teacher, world) => Err(anyhow::anyhow!(
                "a {} world cannot have the teacher {teacher:?}",
                world.kind()
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tables_keep_the_form_results_headers_carry() {
        // As committed results files write them (results/noiseless-agent.jsonl,
        // scale-grid20.jsonl, scale-taxi.jsonl, pools.jsonl).
        for json in [
            r#"{"kind":"gridworld","utility":"distance"}"#,
            r#"{"kind":"gridworld","utility":"distance","size":20,"tiles":4}"#,
            r#"{"kind":"file","mdp":"taxi.json","utility":"taxi-utility.json"}"#,
            r#"{"kind":"pool","pool":"p.npy","utility":"u.json"}"#,
        ] {
            let spec: EnvSpec = serde_json::from_str(json).unwrap();
            assert_eq!(serde_json::to_string(&spec).unwrap(), json);
        }
        // The reaching robot's is written in full, whatever the core's form leaves out.
        let reaching: EnvSpec = serde_json::from_str(r#"{"kind":"reaching"}"#).unwrap();
        let json = serde_json::to_string(&reaching).unwrap();
        assert!(
            json.starts_with(r#"{"kind":"reaching","robot":{"camera":"#),
            "{json}"
        );
        assert!(
            json.ends_with(r#","model_samples":200000,"model_seed":0,"goal_rollouts":20}"#),
            "{json}"
        );
    }

    #[test]
    fn resolving_separates_the_cores_world_from_the_teacher() {
        let grid = EnvSpec::Gridworld {
            utility: GridUtility::GoalOnly,
            size: Some(4),
            tiles: None,
            nearness: None,
        };
        let r = grid.resolve(Path::new(".")).unwrap();
        assert_eq!(
            r.world,
            WorldSpec::Gridworld {
                size: Some(4),
                tiles: None,
                nearness: None,
            }
        );
        assert_eq!(r.teacher, Teacher::Grid(GridUtility::GoalOnly));
        let reaching = EnvSpec::Reaching {
            robot: ReachingRobot::paper(),
            model_samples: 3_000,
            model_seed: 9,
            goal_rollouts: 4,
        };
        let r = reaching.resolve(Path::new(".")).unwrap();
        assert_eq!(
            (r.world.kind(), r.model_seed, r.teacher),
            ("reaching", 9, Teacher::Reaching { goal_rollouts: 4 })
        );
        // An MDP file is read as its document, validated when built, naming the file.
        let dir = std::env::temp_dir().join(format!("ibps-lab-world-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mdp = ibps::GridWorld::square(2).build_tiled(None).unwrap();
        std::fs::write(
            dir.join("m.json"),
            serde_json::to_string(&ibps::mdp::MdpFile::from_mdp(&mdp)).unwrap(),
        )
        .unwrap();
        std::fs::write(
            dir.join("u.json"),
            r#"{"format":"ibps-utility/1","weights":[0,0,0,1]}"#,
        )
        .unwrap();
        std::fs::write(
            dir.join("bad.json"),
            r#"{"format":"ibps-mdp/1","num_states":1,"num_actions":1,"start":[[0,1]],"transitions":[[[[3,1]]]]}"#,
        )
        .unwrap();
        let file = |m: &str| EnvSpec::File {
            mdp: m.into(),
            utility: "u.json".into(),
        };
        let r = file("m.json").resolve(&dir).unwrap();
        assert!(matches!(r.world, WorldSpec::Mdp { .. }));
        let world = file("m.json").build(&dir).unwrap();
        assert_eq!(world.env.model(), Some(&mdp));
        assert_eq!(world.name, "m.json");
        let e = format!("{:#}", file("bad.json").build(&dir).err().unwrap());
        let bad = dir.join("bad.json").display().to_string();
        assert!(e.contains(&format!("{bad}: transitions[0][0][0]")), "{e}");
        let e = format!("{:#}", file("none.json").build(&dir).err().unwrap());
        assert!(e.contains("none.json"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
        // A world given in memory is named by the plan, never built from it.
        let given = EnvSpec::Given { name: "m".into() };
        assert_eq!(
            serde_json::to_string(&given).unwrap(),
            r#"{"kind":"given","name":"m"}"#
        );
        let e = given.build(Path::new(".")).err().unwrap().to_string();
        assert!(e.contains("given in memory"), "{e}");
    }
}
