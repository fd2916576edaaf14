//! The flags shared by every command that runs a learner, and their single conversion into
//! validated [`Settings`].

use clap::Args;
use ibps::learner::GivenNoise;
use ibps::{
    AgentNoise, Ellipses, PartialSettings, Proposal, Rejuvenation, Sampler, Settings, Strategy,
    ValidSettings,
};

/// The defaults of every flag: the learner's one source of defaults.
const DEFAULT: Settings = Settings::DEFAULT;

/// Settings of the learner. The defaults are [`Settings::DEFAULT`] (made for people), or those
/// of `--preset paper` ([`Settings::PAPER`]); the flags where the two differ are optional and say
/// both values in their help.
#[derive(Args, Debug, Clone)]
pub struct LearnArgs {
    /// The agent's noise model, MODEL or MODEL:PARAM (ridge-integrated:0.25, ridge:0.1, gaussian:0.1, logistic:0.05, noiseless), or MODEL:learn to infer the parameter from the judgments (log-uniform prior on [1/16, 2]).
    #[arg(long, default_value_t = DEFAULT.agent_noise_spec())]
    pub agent_noise: AgentNoise,
    /// Abstention propensity c in [0, 1) of the three-answer model: the chance that a teacher who cannot tell says so rather than guesses (0: "can't tell" carries no information). [default: 0.5 for a teacher who may say "can't tell"; 0 for `ibps run`'s simulated expert, which never does, and for a noise model without a threshold; --preset paper: 0]
    #[arg(long)]
    pub cant_tell: Option<f64>,
    /// Lapse rate in [0, 1) of the learner's answer model: the chance that the teacher answers "better" or "worse" at random, whatever the demonstrations, so that one mistaken answer at a clear margin does not rule out every utility under which it is a mistake (docs/algorithm.md §2; 0: no lapse).
    #[arg(long, default_value_t = DEFAULT.posterior.lapse)]
    pub lapse: f64,
    /// How the next policy is chosen.
    #[arg(long, default_value_t = DEFAULT.strategy)]
    pub strategy: Strategy,
    /// Particles n. [default: 1000; --preset paper: 10000]
    #[arg(long)]
    pub particles: Option<usize>,
    /// Rejuvenate when ESS < n / r.
    #[arg(long, default_value_t = DEFAULT.posterior.ess_ratio)]
    pub ess_ratio: f64,
    /// MCMC thinning: the paper's chain runs thin * n steps. [default: 50; --preset paper: 500]
    #[arg(long)]
    pub thin: Option<usize>,
    /// Smallest MCMC proposal radius.
    #[arg(long, default_value_t = DEFAULT.posterior.d_min)]
    pub d_min: f64,
    /// Largest MCMC proposal radius.
    #[arg(long, default_value_t = DEFAULT.posterior.d_max)]
    pub d_max: f64,
    /// Independent MCMC chains (results depend on this, never on the thread count).
    #[arg(long, default_value_t = DEFAULT.posterior.chains)]
    pub chains: usize,
    /// How the posterior is computed: scalar (the paper's chain) or lanes (the same chain
    /// vectorised, with its own random streams; see BENCHMARKS.md for what it gains).
    #[arg(long, default_value_t = DEFAULT.posterior.sampler)]
    pub sampler: Sampler,
    /// The Metropolis proposal: paper (the radius d ~ U[d_min, d_max]) or adaptive (the radius
    /// scaled per chain towards an acceptance rate of 0.234 before sampling; either sampler).
    #[arg(long, default_value_t = DEFAULT.posterior.proposal)]
    pub proposal: Proposal,
    /// How the particles are renewed: paper (one Metropolis chain of thin * n steps from the
    /// best particle) or resample-move (resampling, then --moves elliptical slice moves per
    /// particle; the same posterior at a fraction of the cost, docs/algorithm.md §3).
    /// [default: resample-move; --preset paper: paper]
    #[arg(long)]
    pub rejuvenation: Option<Rejuvenation>,
    /// Start from a named preset: default (made for people: 1,000 particles renewed by
    /// resample-move, 20 restarts, an informative "can't tell", no dead ends) or paper (the
    /// paper's settings exactly). Flags given with it override it.
    #[arg(long, value_parser = ["paper", "default"])]
    pub preset: Option<String>,
    /// Moves per particle of --rejuvenation resample-move.
    #[arg(long, default_value_t = DEFAULT.posterior.moves)]
    pub moves: usize,
    /// Where resample-move's ellipses come from: mixed (each move from the prior or from the
    /// Gaussian fitted to the particles, half and half) or fitted (every move from the fitted
    /// Gaussian, as before the choice existed; docs/algorithm.md §3).
    /// [default: mixed; with MODEL:learn or --preset paper: fitted]
    #[arg(long)]
    pub ellipses: Option<Ellipses>,
    /// Never rejuvenate (importance sampling only).
    #[arg(long)]
    pub no_rejuvenate: bool,
    /// Restarts R of query iteration. [default: 20; --preset paper: 50]
    #[arg(long)]
    pub restarts: Option<usize>,
    /// Policy Iteration solves per restart, at most.
    #[arg(long, default_value_t = DEFAULT.select.k_max)]
    pub k_max: usize,
    /// Trajectories m sampled to score a candidate (0: score u_bar).
    #[arg(long, default_value_t = DEFAULT.select.samples)]
    pub samples: usize,
    /// No dead ends: never show again a behaviour equivalent to the best so far or to one
    /// judged "can't tell" against it (docs/algorithm.md §5); --no-dead-ends=false is the
    /// paper's selection. [default: true; --preset paper: false]
    #[arg(long, num_args = 0..=1, default_missing_value = "true", require_equals = true)]
    pub no_dead_ends: Option<bool>,
    /// After "can't tell", the newer demonstration becomes the best so far, the one the next is
    /// judged against (docs/algorithm.md §6, "Ties"); --cant-tell-newer=false keeps the older,
    /// as the paper does. [default: true; --preset paper: false]
    #[arg(long, num_args = 0..=1, default_missing_value = "true", require_equals = true)]
    pub cant_tell_newer: Option<bool>,
    /// Feature candidates: the selection also scores, for each feature, the policy heading for it
    /// (docs/algorithm.md §5; docs/teach.md "Why sessions get stuck" measures it). Off in both
    /// presets.
    #[arg(long)]
    pub feature_candidates: bool,
    /// Demonstration horizon H.
    #[arg(long, default_value_t = DEFAULT.select.horizon)]
    pub horizon: usize,
    /// Discount gamma in (0, 1]. [default: max(0.95, 1 - 1/H) for the horizon H; --preset paper: 0.95]
    #[arg(long)]
    pub gamma: Option<f64>,
    /// Do not L1-normalise trajectory features.
    #[arg(long)]
    pub no_normalize: bool,
}

impl TryFrom<&LearnArgs> for ValidSettings {
    type Error = anyhow::Error;

    /// The settings for a person teaching ([`LearnArgs::settings_for`] with a teacher who may say
    /// "can't tell").
    fn try_from(a: &LearnArgs) -> anyhow::Result<ValidSettings> {
        a.settings_for(true)
    }
}

impl LearnArgs {
    /// The validated settings; a `--cant-tell` not given is fitted to the teacher
    /// ([`Settings::fit_default_cant_tell`]: 0 for one that never says "can't tell").
    ///
    /// # Errors
    /// An invalid setting, named.
    pub fn settings_for(&self, teacher_abstains: bool) -> anyhow::Result<ValidSettings> {
        let a = self;
        let given = PartialSettings {
            preset: a.preset.clone(),
            agent_noise: Some(GivenNoise::Spec(a.agent_noise)),
            strategy: Some(a.strategy),
            particles: a.particles,
            ess_ratio: Some(a.ess_ratio),
            thin: a.thin,
            d_min: Some(a.d_min),
            d_max: Some(a.d_max),
            chains: Some(a.chains),
            rejuvenate: Some(!a.no_rejuvenate),
            competence_prior: None,
            cant_tell: a.cant_tell,
            lapse: Some(a.lapse),
            sampler: Some(a.sampler),
            proposal: Some(a.proposal),
            rejuvenation: a.rejuvenation,
            moves: Some(a.moves),
            ellipses: a.ellipses,
            restarts: a.restarts,
            k_max: Some(a.k_max),
            samples: Some(a.samples),
            no_dead_ends: a.no_dead_ends,
            cant_tell_newer: a.cant_tell_newer,
            feature_candidates: Some(a.feature_candidates),
            horizon: Some(a.horizon),
            gamma: a.gamma,
            normalize: Some(!a.no_normalize),
        };
        let settings = given.complete(teacher_abstains)?;
        if let Some(w) = given.discount_warning(&settings) {
            eprintln!("warning: {w}");
        }
        Ok(settings)
    }
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use super::*;
    use ibps::{PosteriorConfig, SelectOptions};

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        learn: LearnArgs,
    }

    fn parse(args: &[&str]) -> Settings {
        let cli = Cli::try_parse_from(std::iter::once("ibps").chain(args.iter().copied()))
            .expect("flags parse");
        ValidSettings::try_from(&cli.learn)
            .expect("valid settings")
            .into_inner()
    }

    #[test]
    fn the_flags_defaults_are_the_settings_defaults() {
        assert_eq!(parse(&[]), Settings::default());
        assert_eq!(parse(&["--preset=default"]), Settings::default());
    }

    #[test]
    fn feature_candidates_is_a_switch_off_by_default_under_either_preset() {
        assert!(!parse(&[]).select.feature_candidates);
        assert!(!parse(&["--preset=paper"]).select.feature_candidates);
        assert!(parse(&["--feature-candidates"]).select.feature_candidates);
        assert!(
            parse(&["--preset=paper", "--feature-candidates"])
                .select
                .feature_candidates
        );
    }

    /// The flags with a fixed default set the same value under either preset, so the presets
    /// must agree there; the help states both values of the others.
    #[test]
    fn the_presets_differ_only_where_the_flags_are_optional_and_the_help_says_both() {
        let (d, p) = (Settings::DEFAULT, Settings::PAPER);
        let mut same = d;
        same.posterior.particles = p.posterior.particles;
        same.posterior.thin = p.posterior.thin;
        same.posterior.cant_tell = p.posterior.cant_tell;
        same.posterior.rejuvenation = p.posterior.rejuvenation;
        same.posterior.ellipses = p.posterior.ellipses;
        same.select.restarts = p.select.restarts;
        same.select.no_dead_ends = p.select.no_dead_ends;
        same.select.cant_tell_newer = p.select.cant_tell_newer;
        same.select.gamma = p.select.gamma;
        assert_eq!(same, p, "the presets differ in a flag with a fixed default");
        let help = <Cli as clap::CommandFactory>::command()
            .render_long_help()
            .to_string();
        let both = |f: fn(&Settings) -> String| (f(&d), f(&p));
        for (flag, (dv, pv)) in [
            ("particles", both(|s| s.posterior.particles.to_string())),
            ("thin", both(|s| s.posterior.thin.to_string())),
            ("restarts", both(|s| s.select.restarts.to_string())),
            ("cant-tell", both(|s| s.posterior.cant_tell.to_string())),
            ("no-dead-ends", both(|s| s.select.no_dead_ends.to_string())),
            (
                "cant-tell-newer",
                both(|s| s.select.cant_tell_newer.to_string()),
            ),
            ("ellipses", both(|s| s.posterior.ellipses.to_string())),
        ] {
            let want = format!("[default: {dv}");
            let at = help
                .find(&format!("--{flag}"))
                .expect("the flag is in the help");
            let text = &help[at..];
            let start = text.find("[default:").expect("the help states its default");
            let end = start + text[start..].find(']').expect("a closing bracket");
            let said = text[start..=end]
                .split_whitespace()
                .collect::<Vec<_>>()
                .join(" ");
            assert!(
                said.contains(&want) && said.contains(&format!("paper: {pv}")),
                "--{flag}'s help says {said:?}, not {want} and paper: {pv}"
            );
        }
    }

    #[test]
    fn a_noise_model_without_a_threshold_drops_the_default_cant_tell_but_not_a_given_one() {
        assert_eq!(
            parse(&["--agent-noise=logistic:0.05"]).posterior.cant_tell,
            0.0
        );
        let cli = Cli::try_parse_from(["ibps", "--agent-noise=logistic:0.05", "--cant-tell=0.5"])
            .expect("flags parse");
        assert!(ValidSettings::try_from(&cli.learn).is_err());
        assert!(!parse(&["--no-dead-ends=false"]).select.no_dead_ends);
        assert!(parse(&[]).select.cant_tell_newer);
        assert!(!parse(&["--cant-tell-newer=false"]).select.cant_tell_newer);
        assert!(!parse(&["--preset=paper"]).select.cant_tell_newer);
        assert!(
            parse(&["--preset=paper", "--cant-tell-newer"])
                .select
                .cant_tell_newer
        );
        assert!(
            parse(&["--preset=paper", "--no-dead-ends"])
                .select
                .no_dead_ends
        );
        // the discount follows the horizon unless given, or under the paper's preset
        assert_eq!(parse(&["--horizon=100"]).select.gamma, 0.99);
        assert_eq!(parse(&["--horizon=20"]).select.gamma, 0.95);
        assert_eq!(parse(&["--horizon=100", "--gamma=0.9"]).select.gamma, 0.9);
        assert_eq!(
            parse(&["--horizon=100", "--preset=paper"]).select.gamma,
            0.95
        );
    }

    #[test]
    fn the_paper_preset_is_the_papers_settings_and_flags_override_it() {
        assert_eq!(parse(&["--preset=paper"]), Settings::paper());
        assert_eq!(
            Settings::paper().posterior.rejuvenation,
            ibps::Rejuvenation::Paper
        );
        let s = parse(&[
            "--preset=paper",
            "--rejuvenation=resample-move",
            "--particles=7",
        ]);
        assert_eq!(s.posterior.rejuvenation, ibps::Rejuvenation::ResampleMove);
        assert_eq!(s.posterior.particles, 7);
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
            "--lapse=0.05",
        ]);
        let d = Settings::default();
        let mut expected = Settings {
            strategy: Strategy::EusN,
            posterior: PosteriorConfig {
                particles: 7,
                ess_ratio: 3.0,
                thin: 9,
                d_min: 0.5,
                d_max: 2.0,
                chains: 2,
                proposal: Proposal::Adaptive,
                rejuvenate: false,
                lapse: 0.05,
                // `gaussian` has no threshold: the default "can't tell" is dropped.
                cant_tell: 0.0,
                ..d.posterior
            },
            select: SelectOptions {
                restarts: 4,
                k_max: 6,
                samples: 0,
                horizon: 11,
                gamma: 0.9,
                normalize: false,
                ..d.select
            },
            ..d
        };
        expected.set_agent_noise("gaussian:learn".parse().expect("noise parses"));
        // A learnt parameter: the default's ellipses are fitted (`Settings::fit_default_ellipses`).
        expected.posterior.ellipses = Ellipses::Fitted;
        assert_eq!(s, expected);
        let given = parse(&["--agent-noise=gaussian:learn", "--ellipses=mixed"]);
        assert_eq!(
            given.posterior.ellipses,
            Ellipses::Mixed,
            "a given one is kept"
        );
        let c = parse(&["--cant-tell=0.25"]);
        assert_eq!(c.posterior.cant_tell, 0.25);
    }

    #[test]
    fn a_lapse_out_of_range_is_refused_by_name() {
        assert_eq!(parse(&["--lapse=0.1"]).posterior.lapse, 0.1);
        assert_eq!(parse(&["--preset=paper"]).posterior.lapse, 0.0);
        for bad in ["--lapse=1", "--lapse=-0.1", "--lapse=NaN"] {
            let cli = Cli::try_parse_from(["ibps", bad]).expect("flags parse");
            let e = ValidSettings::try_from(&cli.learn).expect_err(bad);
            assert!(e.to_string().contains("lapse"), "{bad}: {e}");
        }
    }

    #[test]
    fn the_adaptive_proposal_reaches_either_sampler_and_a_wrong_name_is_refused() {
        let cli = Cli::try_parse_from(["ibps", "--sampler=lanes", "--proposal=adaptive"])
            .expect("flags parse");
        let s = ValidSettings::try_from(&cli.learn).expect("adaptive with lanes");
        assert_eq!(s.posterior.proposal, Proposal::Adaptive);
        assert_eq!(s.posterior.sampler, Sampler::Lanes);
        assert!(Cli::try_parse_from(["ibps", "--proposal=wide"]).is_err());
    }
}
