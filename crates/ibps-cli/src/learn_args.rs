//! The flags shared by every command that runs a learner, and their single conversion into
//! validated [`Settings`].

use clap::Args;
use ibps::{AgentNoise, Sampler, Settings, Strategy};

/// Settings of the learner (defaults: the paper's grid-world study).
#[derive(Args, Debug, Clone)]
pub struct LearnArgs {
    /// The agent's noise model, MODEL or MODEL:PARAM (ridge-integrated:0.25, ridge:0.1, gaussian:0.1, logistic:0.05, noiseless), or MODEL:learn to infer the parameter from the judgments (log-uniform prior on [1/16, 2]).
    #[arg(long, default_value = "ridge-integrated:0.25")]
    pub agent_noise: AgentNoise,
    /// Abstention propensity c in [0, 1) of the three-answer model: the chance that a teacher who cannot tell says so rather than guesses (0: "can't tell" carries no information).
    #[arg(long, default_value_t = 0.0)]
    pub cant_tell: f64,
    /// How the next policy is chosen.
    #[arg(long, default_value = "eus")]
    pub strategy: Strategy,
    /// Particles n.
    #[arg(long, default_value_t = 10_000)]
    pub particles: usize,
    /// Rejuvenate when ESS < n / r.
    #[arg(long, default_value_t = 5.0)]
    pub ess_ratio: f64,
    /// MCMC thinning: the chain runs thin * n steps.
    #[arg(long, default_value_t = 500)]
    pub thin: usize,
    /// Smallest MCMC proposal radius.
    #[arg(long, default_value_t = 0.4)]
    pub d_min: f64,
    /// Largest MCMC proposal radius.
    #[arg(long, default_value_t = 3.0)]
    pub d_max: f64,
    /// Independent MCMC chains (results depend on this, never on the thread count).
    #[arg(long, default_value_t = 1)]
    pub chains: usize,
    /// How the posterior is computed: scalar (the paper's chain) or lanes (the same chain
    /// vectorised, several times faster, with other random streams).
    #[arg(long, default_value = "scalar")]
    pub sampler: Sampler,
    /// Never rejuvenate (importance sampling only).
    #[arg(long)]
    pub no_rejuvenate: bool,
    /// Restarts R of query iteration.
    #[arg(long, default_value_t = 50)]
    pub restarts: usize,
    /// Policy Iteration solves per restart, at most.
    #[arg(long, default_value_t = 20)]
    pub k_max: usize,
    /// Trajectories m sampled to score a candidate (0: score u_bar).
    #[arg(long, default_value_t = 10)]
    pub samples: usize,
    /// Demonstration horizon H.
    #[arg(long, default_value_t = 300)]
    pub horizon: usize,
    /// Discount gamma in (0, 1].
    #[arg(long, default_value_t = 0.95)]
    pub gamma: f64,
    /// Do not L1-normalise trajectory features.
    #[arg(long)]
    pub no_normalize: bool,
}

impl TryFrom<&LearnArgs> for Settings {
    type Error = anyhow::Error;

    fn try_from(a: &LearnArgs) -> anyhow::Result<Settings> {
        let mut s = Settings {
            agent_noise: a.agent_noise.noise,
            strategy: a.strategy,
            particles: a.particles,
            ess_ratio: a.ess_ratio,
            thin: a.thin,
            d_min: a.d_min,
            d_max: a.d_max,
            chains: a.chains,
            rejuvenate: !a.no_rejuvenate,
            competence_prior: None,
            cant_tell: a.cant_tell,
            sampler: a.sampler,
            restarts: a.restarts,
            k_max: a.k_max,
            samples: a.samples,
            horizon: a.horizon,
            gamma: a.gamma,
            normalize: !a.no_normalize,
        };
        s.set_agent_noise(a.agent_noise);
        s.validate()?;
        Ok(s)
    }
}
