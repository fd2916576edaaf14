//! The flags shared by every command that runs a learner, and their single conversion into
//! validated [`Settings`].

use clap::Args;
use ibps::{AgentNoise, Proposal, Rejuvenation, Sampler, Settings, Strategy};

/// The defaults of every flag: the learner's one source of defaults.
const DEFAULT: Settings = Settings::DEFAULT;

/// Settings of the learner (defaults: [`Settings::default`], the paper's grid-world study).
#[derive(Args, Debug, Clone)]
pub struct LearnArgs {
    /// The agent's noise model, MODEL or MODEL:PARAM (ridge-integrated:0.25, ridge:0.1, gaussian:0.1, logistic:0.05, noiseless), or MODEL:learn to infer the parameter from the judgments (log-uniform prior on [1/16, 2]).
    #[arg(long, default_value_t = DEFAULT.agent_noise_spec())]
    pub agent_noise: AgentNoise,
    /// Abstention propensity c in [0, 1) of the three-answer model: the chance that a teacher who cannot tell says so rather than guesses (0: "can't tell" carries no information).
    #[arg(long, default_value_t = DEFAULT.cant_tell)]
    pub cant_tell: f64,
    /// How the next policy is chosen.
    #[arg(long, default_value_t = DEFAULT.strategy)]
    pub strategy: Strategy,
    /// Particles n.
    #[arg(long, default_value_t = DEFAULT.particles)]
    pub particles: usize,
    /// Rejuvenate when ESS < n / r.
    #[arg(long, default_value_t = DEFAULT.ess_ratio)]
    pub ess_ratio: f64,
    /// MCMC thinning: the chain runs thin * n steps.
    #[arg(long, default_value_t = DEFAULT.thin)]
    pub thin: usize,
    /// Smallest MCMC proposal radius.
    #[arg(long, default_value_t = DEFAULT.d_min)]
    pub d_min: f64,
    /// Largest MCMC proposal radius.
    #[arg(long, default_value_t = DEFAULT.d_max)]
    pub d_max: f64,
    /// Independent MCMC chains (results depend on this, never on the thread count).
    #[arg(long, default_value_t = DEFAULT.chains)]
    pub chains: usize,
    /// How the posterior is computed: scalar (the paper's chain) or lanes (the same chain
    /// vectorised, with its own random streams; see BENCHMARKS.md for what it gains).
    #[arg(long, default_value_t = DEFAULT.sampler)]
    pub sampler: Sampler,
    /// The Metropolis proposal: paper (the radius d ~ U[d_min, d_max]) or adaptive (the radius
    /// scaled per chain towards an acceptance rate of 0.234 before sampling; either sampler).
    #[arg(long, default_value_t = DEFAULT.proposal)]
    pub proposal: Proposal,
    /// How the particles are renewed: paper (one Metropolis chain of thin * n steps from the
    /// best particle) or resample-move (resampling, then --moves elliptical slice moves per
    /// particle; the same posterior at a fraction of the cost, docs/algorithm.md §3).
    /// [default: resample-move; paper with --preset paper]
    #[arg(long)]
    pub rejuvenation: Option<Rejuvenation>,
    /// Start from a named preset: paper (the paper's settings exactly: its Metropolis chain in
    /// place of resample-move, the only default that is not the paper's) or default. Flags given
    /// with it override it.
    #[arg(long, value_parser = ["paper", "default"])]
    pub preset: Option<String>,
    /// Moves per particle of --rejuvenation resample-move.
    #[arg(long, default_value_t = DEFAULT.moves)]
    pub moves: usize,
    /// Never rejuvenate (importance sampling only).
    #[arg(long)]
    pub no_rejuvenate: bool,
    /// Restarts R of query iteration.
    #[arg(long, default_value_t = DEFAULT.restarts)]
    pub restarts: usize,
    /// Policy Iteration solves per restart, at most.
    #[arg(long, default_value_t = DEFAULT.k_max)]
    pub k_max: usize,
    /// Trajectories m sampled to score a candidate (0: score u_bar).
    #[arg(long, default_value_t = DEFAULT.samples)]
    pub samples: usize,
    /// No dead ends: never show again a behaviour equivalent to the best so far or to one
    /// judged "can't tell" against it (docs/algorithm.md §5; off by default, as in the paper).
    #[arg(long)]
    pub no_dead_ends: bool,
    /// Demonstration horizon H.
    #[arg(long, default_value_t = DEFAULT.horizon)]
    pub horizon: usize,
    /// Discount gamma in (0, 1].
    #[arg(long, default_value_t = DEFAULT.gamma)]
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
            proposal: a.proposal,
            rejuvenation: match a.rejuvenation {
                Some(r) => r,
                None => Settings::preset(a.preset.as_deref().unwrap_or("default"))?.rejuvenation,
            },
            moves: a.moves,
            restarts: a.restarts,
            k_max: a.k_max,
            samples: a.samples,
            no_dead_ends: a.no_dead_ends,
            horizon: a.horizon,
            gamma: a.gamma,
            normalize: !a.no_normalize,
        };
        s.set_agent_noise(a.agent_noise);
        s.validate()?;
        Ok(s)
    }
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use super::*;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        learn: LearnArgs,
    }

    fn parse(args: &[&str]) -> Settings {
        let cli = Cli::try_parse_from(std::iter::once("ibps").chain(args.iter().copied()))
            .expect("flags parse");
        Settings::try_from(&cli.learn).expect("valid settings")
    }

    #[test]
    fn the_flags_defaults_are_the_settings_defaults() {
        assert_eq!(parse(&[]), Settings::default());
        assert_eq!(parse(&["--preset=default"]), Settings::default());
    }

    #[test]
    fn the_paper_preset_is_the_papers_settings_and_flags_override_it() {
        assert_eq!(parse(&["--preset=paper"]), Settings::paper());
        assert_eq!(Settings::paper().rejuvenation, ibps::Rejuvenation::Paper);
        let s = parse(&[
            "--preset=paper",
            "--rejuvenation=resample-move",
            "--particles=7",
        ]);
        assert_eq!(s.rejuvenation, ibps::Rejuvenation::ResampleMove);
        assert_eq!(s.particles, 7);
        let cli = Cli::try_parse_from(["ibps", "--preset=fast"]);
        assert!(cli.is_err(), "an unknown preset is refused");
    }

    #[test]
    fn every_flag_reaches_its_setting() {
        let s = parse(&[
            "--agent-noise=gaussian:learn",
            "--strategy=eus-n",
            "--particles=7",
            "--ess-ratio=3",
            "--thin=9",
            "--d-min=0.5",
            "--d-max=2",
            "--chains=2",
            "--proposal=adaptive",
            "--no-rejuvenate",
            "--restarts=4",
            "--k-max=6",
            "--samples=0",
            "--horizon=11",
            "--gamma=0.9",
            "--no-normalize",
        ]);
        let mut expected = Settings {
            strategy: Strategy::EusN,
            particles: 7,
            ess_ratio: 3.0,
            thin: 9,
            d_min: 0.5,
            d_max: 2.0,
            chains: 2,
            proposal: Proposal::Adaptive,
            rejuvenate: false,
            restarts: 4,
            k_max: 6,
            samples: 0,
            horizon: 11,
            gamma: 0.9,
            normalize: false,
            ..Settings::default()
        };
        expected.set_agent_noise("gaussian:learn".parse().expect("noise parses"));
        assert_eq!(s, expected);
        let c = parse(&["--cant-tell=0.5"]);
        assert_eq!(c.cant_tell, 0.5);
    }

    #[test]
    fn the_adaptive_proposal_reaches_either_sampler_and_a_wrong_name_is_refused() {
        let cli = Cli::try_parse_from(["ibps", "--sampler=lanes", "--proposal=adaptive"])
            .expect("flags parse");
        let s = Settings::try_from(&cli.learn).expect("adaptive with lanes");
        assert_eq!(s.proposal, Proposal::Adaptive);
        assert_eq!(s.sampler, Sampler::Lanes);
        assert!(Cli::try_parse_from(["ibps", "--proposal=wide"]).is_err());
    }
}
