//! What one session, and the live sessions together, may ask of the server: the caps on the
//! settings ([`Limits`]), the memory budget ([`Budget`]) and the estimate it is checked against
//! ([`estimate_bytes`]).

use ibps::{Mdp, Settings, ValidSettings};

use crate::error::{AppError, AppResult};

/// Upper bounds on what one session may ask of the server.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Most particles.
    pub max_particles: usize,
    /// Most MCMC steps of one rejuvenation by the paper's chain (`thin * particles`).
    pub max_chain_steps: usize,
    /// Most elliptical slice moves of one resample-move rejuvenation (`moves * particles`).
    pub max_moves: usize,
    /// Most restarts.
    pub max_restarts: usize,
    /// Longest horizon.
    pub max_horizon: usize,
    /// Most trajectories scoring a candidate.
    pub max_samples: usize,
    /// Most states of an uploaded MDP.
    pub max_states: usize,
    /// Most work of one selection, `particles x restarts x k_max` (each restart scores every
    /// particle on at most `k_max` policies): the compute one request may take.
    pub max_selection_work: usize,
    /// Most work of one selection's argmaxes over a pool, `restarts x k_max x N x D` (each level
    /// of query iteration passes at most `restarts` utilities over the pool's `N x D` numbers).
    pub max_pool_work: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_particles: 100_000,
            max_chain_steps: 50_000_000,
            max_moves: 5_000_000,
            max_restarts: 500,
            max_horizon: 10_000,
            max_samples: 100,
            max_states: 20_000,
            max_selection_work: 200_000_000,
            max_pool_work: 2_000_000_000,
        }
    }
}

impl Limits {
    /// Checks settings and a model against the limits, and the settings themselves.
    ///
    /// # Errors
    /// [`AppError::Invalid`] naming the first setting out of range.
    pub fn check(&self, settings: &ValidSettings, mdp: &Mdp) -> AppResult<()> {
        self.check_learner(settings)?;
        let over = |name: &str, got: usize, max: usize| {
            Err(AppError::Invalid(format!(
                "setting `{name}` is {got}, above this server's limit of {max}"
            )))
        };
        if settings.select.horizon > self.max_horizon {
            return over("horizon", settings.select.horizon, self.max_horizon);
        }
        if settings.select.samples > self.max_samples {
            return over("samples", settings.select.samples, self.max_samples);
        }
        if mdp.n_states() > self.max_states {
            return over("num_states", mdp.n_states(), self.max_states);
        }
        Ok(())
    }

    /// Checks settings and a pool of `n` candidates of `dim` features against the limits (the
    /// horizon, samples and states of a model play no part in a pool).
    ///
    /// # Errors
    /// [`AppError::Invalid`] naming the first setting out of range, or the pool's size when its
    /// argmaxes would take more than [`Limits::max_pool_work`].
    pub fn check_pool(&self, settings: &ValidSettings, n: usize, dim: usize) -> AppResult<()> {
        self.check_learner(settings)?;
        let select = &settings.select;
        let work = select
            .restarts
            .saturating_mul(select.k_max)
            .saturating_mul(n)
            .saturating_mul(dim);
        if work > self.max_pool_work {
            return Err(AppError::Invalid(format!(
                "`restarts * k_max * N * D` is {work} for this pool ({n} candidates, D = {dim}), above this server's limit of {}: use fewer restarts, or a smaller pool",
                self.max_pool_work
            )));
        }
        Ok(())
    }

    /// The checks of the learner's own settings, common to models and pools.
    fn check_learner(&self, settings: &ValidSettings) -> AppResult<()> {
        let over = |name: &str, got: usize, max: usize| {
            Err(AppError::Invalid(format!(
                "setting `{name}` is {got}, above this server's limit of {max}"
            )))
        };
        let (post, select) = (&settings.posterior, &settings.select);
        if post.particles > self.max_particles {
            return over("particles", post.particles, self.max_particles);
        }
        let steps = post.thin.saturating_mul(post.particles);
        if steps > self.max_chain_steps {
            return over("thin * particles", steps, self.max_chain_steps);
        }
        let moves = post.moves.saturating_mul(post.particles);
        if moves > self.max_moves {
            return over("moves * particles", moves, self.max_moves);
        }
        if select.restarts > self.max_restarts {
            return over("restarts", select.restarts, self.max_restarts);
        }
        let work = post
            .particles
            .saturating_mul(select.restarts)
            .saturating_mul(select.k_max);
        if work > self.max_selection_work {
            return over(
                "particles * restarts * k_max",
                work,
                self.max_selection_work,
            );
        }
        Ok(())
    }
}

/// How much the live sessions may take.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Budget {
    /// Most sessions in memory at once.
    pub max_live: usize,
    /// Most estimated bytes of the live sessions together (and of any one session).
    pub max_bytes: usize,
}

impl Default for Budget {
    fn default() -> Self {
        Budget {
            max_live: 64,
            max_bytes: 2 << 30,
        }
    }
}

/// An upper bound on the memory a session takes, in bytes, with the working memory of the
/// requests on it:
///
/// - its posterior: `particles x (D + 1)` numbers, twice over during a rejuvenation, and once more
///   for each of the three speculated verdicts when the server speculates;
/// - the policy search of one selection ([`selection_bytes`]), once for the request and once
///   more for each speculated verdict computed at the same time (at most three);
/// - its model (transitions, features, the planner's value tables) and its archive's feature
///   vectors.
///
/// The test `the_budget_bounds_the_measured_peak` (crate `ibps-web`, `tests/budget.rs`) compares
/// it with the peak resident memory of a session's requests.
pub fn estimate_bytes(settings: &Settings, mdp: &Mdp, demos: usize, speculate: bool) -> usize {
    let f = std::mem::size_of::<f64>();
    let dim = mdp.dim();
    let copies = if speculate { 5 } else { 2 };
    let particles = (settings.posterior.particles)
        .saturating_mul(dim + 1)
        .saturating_mul(f)
        .saturating_mul(copies);
    let searches = if speculate { 4 } else { 1 };
    let search = selection_bytes(settings, mdp).saturating_mul(searches);
    let n_sa = mdp.n_states().saturating_mul(mdp.n_actions());
    let transitions: usize = (0..mdp.n_states())
        .flat_map(|s| (0..mdp.n_actions()).map(move |a| (s, a)))
        .map(|(s, a)| mdp.transitions(s, a).0.len())
        .sum();
    let model = transitions
        .saturating_mul(16)
        .saturating_add(n_sa.saturating_mul(4 * f))
        .saturating_add(match mdp.features() {
            ibps::mdp::Features::OneHot => 0,
            ibps::mdp::Features::Dense { .. } => mdp.n_states().saturating_mul(dim * f),
        });
    let archive = demos.saturating_add(1).saturating_mul(dim * f);
    particles
        .saturating_add(search)
        .saturating_add(model)
        .saturating_add(archive)
        .saturating_add(64 << 10)
}

/// An upper bound on the working memory of one selection (query iteration with restarts,
/// `ibps::select`): the scorer's copy of the particles in columns (`particles x (D + 2)`
/// numbers), and for each policy the iteration visits, at most `restarts x k_max` of them, the
/// particles' utilities of it (`particles` numbers), its feature vector, the policy itself
/// (twice: it keys two caches) and its solve's warm start; plus Policy Iteration's dense tables.
pub fn selection_bytes(settings: &Settings, mdp: &Mdp) -> usize {
    let f = std::mem::size_of::<f64>();
    let (dim, n) = (mdp.dim(), mdp.n_states());
    let (particles, select) = (settings.posterior.particles, &settings.select);
    let scorer = particles.saturating_mul(dim + 2).saturating_mul(f);
    let policies = select.restarts.saturating_mul(select.k_max).max(1);
    let per_policy = particles
        .saturating_add(3 * dim)
        .saturating_add(3 * n)
        .saturating_mul(f)
        .saturating_add(256);
    let solver = if n <= ibps::mdp::DENSE_LIMIT {
        n.saturating_mul(n).saturating_mul(f)
    } else {
        n.saturating_mul(8 * f)
    };
    scorer
        .saturating_add(policies.saturating_mul(per_policy))
        .saturating_add(solver)
}
