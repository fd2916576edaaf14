//! The settings of a learning session (docs/algorithm.md §6): [`Settings`], composed of the
//! posterior's part ([`PosteriorConfig`]) and the selection's ([`SelectOptions`]), each of which
//! owns its parameters and defaults; [`ValidSettings`], settings that passed
//! [`Settings::validate`], which the constructors ([`crate::Learner::new`],
//! [`crate::Belief::new`], [`crate::pool::PoolLearner::new`]) take, so the rules are checked once
//! where settings enter; and [`PartialSettings`], settings a person gave in part (a sweep file's
//! `[learner]` table, the robot API's `settings`, Python's keywords, the command line's flags),
//! which [`PartialSettings::complete`] fills from a preset and fits, the one place every front
//! end does that.

use std::fmt;
use std::ops::Deref;

use serde::de::{self, Deserializer, MapAccess, Visitor};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::noise::{AgentNoise, DEFAULT_COMPETENCE_PRIOR, Noise};
use crate::posterior::{Ellipses, PosteriorConfig, Proposal, Rejuvenation, Sampler};
use crate::select::{SelectOptions, Strategy};

/// Every setting of a learning session: the agent's noise model and the strategy, the
/// posterior's part ([`PosteriorConfig`]) and the selection's ([`SelectOptions`]). Each part owns
/// its parameters, their defaults and their checks; `Settings` composes them and adds the checks
/// that span parts. `Default` ([`Settings::DEFAULT`]) is made for a person teaching (the teach
/// study of docs/teach.md chose it); [`Settings::PAPER`] is the paper's grid-world study with
/// `M_A = 1/4`, the preset `paper`.
///
/// Written to a document (a results header, a stored web session, a pickled learner), the parts'
/// fields stand beside `agent_noise` and `strategy` in one flat object, in the order of the
/// fields here, and a field that is not always written (`competence_prior`, `cant_tell`, `lapse`,
/// `sampler`, `proposal`, `rejuvenation`, `moves`, `ellipses`, `no_dead_ends`,
/// `cant_tell_newer`, `feature_candidates`) is left out when it has the value a file without it means. Read back,
/// a missing field means the paper's value, what files written before those fields existed
/// used; an unknown field is refused. Front ends that read partial settings from a person (sweep
/// files, the robot API, Python keywords) first fill the missing fields from the preset
/// ([`PartialSettings`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default = "Settings::paper", deny_unknown_fields)]
pub struct Settings {
    /// The agent's model of the expert's noise (`M_A` for `ridge-integrated`).
    pub agent_noise: Noise,
    /// How the next policy is chosen (the paper's EUS by default).
    pub strategy: Strategy,
    /// The posterior: particles, rejuvenation, the answer model, a learnt competence.
    #[serde(flatten)]
    pub posterior: PosteriorConfig,
    /// The selection: restarts, Policy Iteration, scoring, the demonstrations' horizon and
    /// discount, no dead ends, feature candidates.
    #[serde(flatten)]
    pub select: SelectOptions,
}

impl Default for Settings {
    fn default() -> Self {
        Settings::DEFAULT
    }
}

impl Settings {
    /// The paper's grid-world settings exactly (the preset `paper`), composed of the parts'
    /// own: [`PosteriorConfig::PAPER`] and [`SelectOptions::DEFAULT`], with the paper's
    /// Metropolis chain: 10,000 particles, thin 500, `R = 50` restarts, "can't tell"
    /// uninformative, the paper's selection.
    pub const PAPER: Settings = Settings {
        agent_noise: Noise::DEFAULT,
        strategy: Strategy::Eus,
        posterior: PosteriorConfig::PAPER,
        select: SelectOptions::DEFAULT,
    };

    /// The defaults, made for a person teaching (the preset `default`; the teach study of
    /// docs/teach.md chose them): the paper's settings with 1,000 particles renewed by
    /// resample-move (docs/algorithm.md §3), `R = 20` restarts, a "can't tell" that says the two
    /// demonstrations are close (`cant_tell = 1/2`) and makes the newer the best so far
    /// (`cant_tell_newer`, docs/algorithm.md §6), no dead ends (docs/algorithm.md §5) and the
    /// discount fitted to the horizon ([`Settings::fit_default_gamma`]: 0.9967 for 300 steps). A
    /// selection then takes tens of milliseconds on the grid world, where the paper's takes
    /// seconds. The command line's flags, sweep files, the web API's settings and Python's
    /// keywords are views of it.
    pub const DEFAULT: Settings = Settings {
        posterior: PosteriorConfig {
            particles: 1000,
            thin: 50,
            cant_tell: 0.5,
            rejuvenation: Rejuvenation::ResampleMove,
            ellipses: Ellipses::Mixed,
            ..PosteriorConfig::PAPER
        },
        select: SelectOptions {
            restarts: 20,
            no_dead_ends: true,
            cant_tell_newer: true,
            // `fit_default_gamma` at the default horizon (300): max(0.95, 1 - 1/H)
            gamma: 1.0 - 1.0 / 300.0,
            ..SelectOptions::DEFAULT
        },
        ..Settings::PAPER
    };

    /// [`Settings::PAPER`].
    pub fn paper() -> Settings {
        Settings::PAPER
    }

    /// A named preset: `paper` ([`Settings::PAPER`]) or `default` ([`Settings::DEFAULT`]).
    ///
    /// # Errors
    /// [`Error::Config`] for another name.
    pub fn preset(name: &str) -> Result<Settings> {
        match name.trim() {
            "paper" => Ok(Settings::PAPER),
            "default" => Ok(Settings::DEFAULT),
            other => Err(Error::Config {
                name: "preset",
                message: format!("unknown preset `{other}`; expected paper or default"),
            }),
        }
    }

    /// Fits the default "can't tell" to the teacher, for front ends to call when `cant_tell` was
    /// not given: it is 0 when the agent's noise model has no threshold (the three-answer model
    /// needs one, so choosing, say, `logistic` does not trip over the default's 1/2), and when
    /// the teacher never says "can't tell" (`teacher_abstains = false`: the paper's simulated
    /// expert), whose answers the three-answer model would misread: a "better" from a teacher
    /// who could have abstained says more than one from a teacher who must guess. A person, or a
    /// simulated teacher that abstains, keeps the preset's value.
    pub fn fit_default_cant_tell(&mut self, teacher_abstains: bool) {
        if !self.agent_noise.has_threshold() || !teacher_abstains {
            self.posterior.cant_tell = 0.0;
        }
    }

    /// Fits the default discount to the horizon, for front ends to call when `gamma` was not given
    /// and the settings start from the default preset (not the paper's): `gamma = max(0.95,
    /// 1 - 1/H)`, so that what a demonstration reaches late still counts (0.983 for the grid's
    /// 60 steps, 0.99 for 100, 0.995 for 200: the last step weighs `1/e` of the first). With the
    /// paper's fixed 0.95, a goal reached after 100 steps weighs 0.6% of one reached at once, and
    /// a teacher who only rewards reaching it teaches little (docs/python.md, the gymnasium
    /// table, where `1 - 1/H` solved FrozenLake 8x8 in 21 of 30 seeds and `1 - 2/H` in 6).
    pub fn fit_default_gamma(&mut self) {
        let from_horizon = 1.0 - 1.0 / self.select.horizon.max(1) as f64;
        self.select.gamma = Settings::PAPER.select.gamma.max(from_horizon);
    }

    /// Fits the default ellipses of resample-move to the posterior, for front ends to call when
    /// `ellipses` was not given and the settings start from the default preset: `fitted` when
    /// the noise parameter is learnt (the joint posterior of `(w, M)`), the preset's `mixed`
    /// otherwise. On the joint posterior `mixed` was measured less accurate than `fitted` (60
    /// judgments: squared angle to the truth +2.75 deg² against the joint chain, `fitted` +1.05)
    /// and its 90% intervals of `M` held the teacher's in fewer runs over two seeds (213 of 252
    /// against 224, not shown to differ);
    /// the page's sessions, which learn `M`, were not shown to teach slower or faster with either
    /// (docs/teach.md, "The page's sessions"). With `M` fixed `mixed` is the measured better one
    /// (docs/reproduction.md).
    pub fn fit_default_ellipses(&mut self) {
        if self.posterior.competence_prior.is_some() {
            self.posterior.ellipses = Ellipses::Fitted;
        }
    }

    /// The paper's learner settings for the reaching robot (section 3.1): `M_A = 1/2`
    /// (`ridge-integrated`), 50,000 particles, no MCMC, `R = 50` restarts, `gamma = .95`, 80-step
    /// demonstrations; the rest at the defaults (`K_max = 20`, `m = 10`). The paper's human
    /// expert is read with `M = 1/2`; a simulated study gives its expert `M_E = 1/2` too and makes
    /// 5 runs.
    pub fn reaching() -> Settings {
        let paper = Settings::PAPER;
        Settings {
            agent_noise: Noise::RidgeIntegrated(0.5),
            posterior: PosteriorConfig {
                particles: 50_000,
                rejuvenate: false,
                ..paper.posterior
            },
            select: SelectOptions {
                restarts: 50,
                gamma: 0.95,
                horizon: 80,
                ..paper.select
            },
            ..paper
        }
    }

    /// The agent's noise model as written on the command line (`MODEL:learn` when learnt).
    pub fn agent_noise_spec(&self) -> AgentNoise {
        AgentNoise {
            noise: self.agent_noise,
            learn: self.posterior.competence_prior.is_some(),
        }
    }

    /// Sets the agent's noise model from its command-line form: `MODEL:learn` learns the
    /// parameter under [`DEFAULT_COMPETENCE_PRIOR`] (an existing prior range is kept).
    pub fn set_agent_noise(&mut self, spec: AgentNoise) {
        self.agent_noise = spec.noise;
        self.posterior.competence_prior = if spec.learn {
            Some(
                self.posterior
                    .competence_prior
                    .unwrap_or(DEFAULT_COMPETENCE_PRIOR),
            )
        } else {
            None
        };
    }

    /// Checks every setting: each part's own checks, and the posterior's against the noise
    /// model the answers are read with.
    ///
    /// # Errors
    /// [`Error::Config`] naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        self.posterior.validate_with(self.agent_noise)?;
        self.select.validate()
    }
}

/// [`Settings`] that passed [`Settings::validate`]. Constructors take it (or plain [`Settings`],
/// which they validate, through [`IntoValidSettings`]), so settings are checked once, where they
/// enter, and the parts built from them need not check again. It reads as [`Settings`]
/// (`Deref`), serialises as them, and deserialising one validates it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(transparent)]
pub struct ValidSettings(Settings);

impl ValidSettings {
    /// The settings.
    pub fn get(&self) -> &Settings {
        &self.0
    }

    /// The settings, to change them (they must then be validated again).
    pub fn into_inner(self) -> Settings {
        self.0
    }
}

impl Deref for ValidSettings {
    type Target = Settings;

    fn deref(&self) -> &Settings {
        &self.0
    }
}

impl PartialEq<Settings> for ValidSettings {
    fn eq(&self, other: &Settings) -> bool {
        self.0 == *other
    }
}

impl Default for ValidSettings {
    fn default() -> Self {
        ValidSettings(Settings::DEFAULT)
    }
}

impl Settings {
    /// These settings, checked ([`Settings::validate`]).
    ///
    /// # Errors
    /// [`Error::Config`] naming the first bad setting.
    pub fn validated(self) -> Result<ValidSettings> {
        self.validate()?;
        Ok(ValidSettings(self))
    }
}

impl TryFrom<Settings> for ValidSettings {
    type Error = Error;

    fn try_from(s: Settings) -> Result<ValidSettings> {
        s.validated()
    }
}

impl<'de> Deserialize<'de> for ValidSettings {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<ValidSettings, D::Error> {
        Settings::deserialize(d)?
            .validated()
            .map_err(de::Error::custom)
    }
}

/// What the constructors take: [`ValidSettings`] as they are, or [`Settings`], which are
/// validated first.
pub trait IntoValidSettings {
    /// The settings, validated.
    ///
    /// # Errors
    /// [`Error::Config`] naming the first bad setting.
    fn into_valid(self) -> Result<ValidSettings>;
}

impl IntoValidSettings for ValidSettings {
    fn into_valid(self) -> Result<ValidSettings> {
        Ok(self)
    }
}

impl IntoValidSettings for Settings {
    fn into_valid(self) -> Result<ValidSettings> {
        self.validated()
    }
}

/// The agent's noise model as a person writes it: the command line's `"MODEL[:PARAM]"` or
/// `"MODEL:learn"` ([`AgentNoise`]), or the serde form `{"model": ..., "param": ...}` of a
/// results header ([`Noise`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GivenNoise {
    /// The command line's form.
    Spec(AgentNoise),
    /// The serde form.
    Model(Noise),
}

impl<'de> Deserialize<'de> for GivenNoise {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<GivenNoise, D::Error> {
        struct Form;
        impl<'de> Visitor<'de> for Form {
            type Value = GivenNoise;

            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str(
                    "a noise model: a string MODEL, MODEL:PARAM or MODEL:learn (as in \
                     \"ridge-integrated:0.25\"), or {\"model\": ..., \"param\": ...}",
                )
            }

            fn visit_str<E: de::Error>(self, s: &str) -> std::result::Result<GivenNoise, E> {
                s.parse::<AgentNoise>()
                    .map(GivenNoise::Spec)
                    .map_err(|e| E::custom(format!("\"{s}\": {e}")))
            }

            fn visit_map<A: MapAccess<'de>>(
                self,
                map: A,
            ) -> std::result::Result<GivenNoise, A::Error> {
                Noise::deserialize(de::value::MapAccessDeserializer::new(map))
                    .map(GivenNoise::Model)
            }
        }
        d.deserialize_any(Form)
    }
}

/// Settings a person gave in part, with the preset they start from: a sweep file's `[learner]`
/// table, the robot API's `settings`, Python's keywords, the command line's flags. Every field is
/// optional (absent or `null`: not given); unknown fields are refused. [`PartialSettings::complete`]
/// makes them whole, the same way for every front end.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct PartialSettings {
    /// The preset the missing fields come from: `paper` or `default` (the default).
    pub preset: Option<String>,
    pub agent_noise: Option<GivenNoise>,
    pub strategy: Option<Strategy>,
    pub particles: Option<usize>,
    pub ess_ratio: Option<f64>,
    pub thin: Option<usize>,
    pub d_min: Option<f64>,
    pub d_max: Option<f64>,
    pub chains: Option<usize>,
    pub rejuvenate: Option<bool>,
    pub competence_prior: Option<[f64; 2]>,
    pub cant_tell: Option<f64>,
    pub lapse: Option<f64>,
    pub sampler: Option<Sampler>,
    pub proposal: Option<Proposal>,
    pub rejuvenation: Option<Rejuvenation>,
    pub moves: Option<usize>,
    pub ellipses: Option<Ellipses>,
    pub restarts: Option<usize>,
    pub k_max: Option<usize>,
    pub samples: Option<usize>,
    pub no_dead_ends: Option<bool>,
    pub cant_tell_newer: Option<bool>,
    pub feature_candidates: Option<bool>,
    pub horizon: Option<usize>,
    pub gamma: Option<f64>,
    pub normalize: Option<bool>,
}

impl PartialSettings {
    /// The whole settings: the preset's, with every given field over them, then fitted and
    /// validated. The fitting is the defaults' ([`Settings::fit_default_cant_tell`] when
    /// `cant_tell` is not given, with `teacher_abstains` saying whether the teacher ever says
    /// "can't tell"; [`Settings::fit_default_gamma`] and [`Settings::fit_default_ellipses`] when
    /// `gamma` or `ellipses` is not given and the preset is not the paper's). The noise parameter is learnt when `competence_prior` is given (a range,
    /// whatever form `agent_noise` takes: a pickled or stored learner writes its learnt model
    /// that way) or when `agent_noise` is `MODEL:learn` (under [`DEFAULT_COMPETENCE_PRIOR`] when
    /// no range is given).
    ///
    /// # Errors
    /// [`Error::Config`] for an unknown preset or a bad setting.
    pub fn complete(&self, teacher_abstains: bool) -> Result<ValidSettings> {
        let preset = match &self.preset {
            None => Settings::DEFAULT,
            Some(name) => Settings::preset(name)?,
        };
        let mut s = preset;
        macro_rules! over {
            ($part:ident: $($field:ident),*) => {
                $( if let Some(v) = self.$field { s.$part.$field = v; } )*
            };
        }
        if let Some(strategy) = self.strategy {
            s.strategy = strategy;
        }
        over!(
            posterior: particles,
            ess_ratio,
            thin,
            d_min,
            d_max,
            chains,
            rejuvenate,
            cant_tell,
            lapse,
            sampler,
            proposal,
            rejuvenation,
            moves,
            ellipses
        );
        over!(
            select: restarts,
            k_max,
            samples,
            no_dead_ends,
            cant_tell_newer,
            feature_candidates,
            horizon,
            gamma,
            normalize
        );
        if let Some(range) = self.competence_prior {
            s.posterior.competence_prior = Some(range);
        }
        match self.agent_noise {
            Some(GivenNoise::Spec(spec)) => {
                s.agent_noise = spec.noise;
                if spec.learn && s.posterior.competence_prior.is_none() {
                    s.posterior.competence_prior = Some(DEFAULT_COMPETENCE_PRIOR);
                }
            }
            Some(GivenNoise::Model(noise)) => s.agent_noise = noise,
            None => {}
        }
        if self.cant_tell.is_none() {
            s.fit_default_cant_tell(teacher_abstains);
        }
        if self.gamma.is_none() && preset != Settings::PAPER {
            s.fit_default_gamma();
        }
        if self.ellipses.is_none() && preset != Settings::PAPER {
            s.fit_default_ellipses();
        }
        s.validated()
    }
}

impl From<&Settings> for PartialSettings {
    /// Every field given, as in `settings`: completing it gives `settings` back (validated),
    /// whatever the preset, but for `much` (graded answers, which no front end reads yet). The destructuring names every field of [`Settings`] and its parts,
    /// so a field added there and forgotten here does not compile.
    fn from(settings: &Settings) -> Self {
        let Settings {
            agent_noise,
            strategy,
            posterior:
                PosteriorConfig {
                    particles,
                    ess_ratio,
                    thin,
                    d_min,
                    d_max,
                    chains,
                    rejuvenate,
                    competence_prior,
                    cant_tell,
                    // Graded answers are read only through `Learner::tell_graded`, which no
                    // front end offers yet: partial settings do not carry their ratio.
                    much: _,
                    lapse,
                    sampler,
                    proposal,
                    rejuvenation,
                    moves,
                    ellipses,
                },
            select:
                SelectOptions {
                    restarts,
                    k_max,
                    samples,
                    no_dead_ends,
                    cant_tell_newer,
                    feature_candidates,
                    horizon,
                    gamma,
                    normalize,
                },
        } = *settings;
        PartialSettings {
            preset: None,
            agent_noise: Some(GivenNoise::Model(agent_noise)),
            strategy: Some(strategy),
            particles: Some(particles),
            ess_ratio: Some(ess_ratio),
            thin: Some(thin),
            d_min: Some(d_min),
            d_max: Some(d_max),
            chains: Some(chains),
            rejuvenate: Some(rejuvenate),
            competence_prior,
            cant_tell: Some(cant_tell),
            lapse: Some(lapse),
            sampler: Some(sampler),
            proposal: Some(proposal),
            rejuvenation: Some(rejuvenation),
            moves: Some(moves),
            ellipses: Some(ellipses),
            restarts: Some(restarts),
            k_max: Some(k_max),
            samples: Some(samples),
            no_dead_ends: Some(no_dead_ends),
            cant_tell_newer: Some(cant_tell_newer),
            feature_candidates: Some(feature_candidates),
            horizon: Some(horizon),
            gamma: Some(gamma),
            normalize: Some(normalize),
        }
    }
}

impl PartialSettings {
    /// A warning for a discount given explicitly that makes the second half of a demonstration
    /// count for little ([`discount_warning`]), unless the preset is the paper's (whose 0.95 is
    /// reproduced on purpose); `None` otherwise, and always when `gamma` was left to be fitted.
    pub fn discount_warning(&self, settings: &Settings) -> Option<String> {
        let paper = self.preset.as_deref().map(str::trim) == Some("paper");
        if self.gamma.is_none() || paper {
            return None;
        }
        discount_warning(settings.select.gamma, settings.select.horizon)
    }
}

/// Returns a warning when the discount `gamma` weighs the middle of an `horizon`-step
/// demonstration at less than 1% of its first step and is below the default's fit to the horizon
/// ([`Settings::fit_default_gamma`]); `None` otherwise. Under such a discount what a
/// demonstration reaches late (a goal, a sparse reward) barely enters its features, and a teacher
/// who judges by it teaches little: the gymnasium table of docs/python.md went wrong that way.
pub fn discount_warning(gamma: f64, horizon: usize) -> Option<String> {
    let mid = horizon / 2;
    let weight = gamma.powi(i32::try_from(mid).unwrap_or(i32::MAX));
    let mut fitted = Settings::DEFAULT;
    fitted.select.horizon = horizon;
    fitted.fit_default_gamma();
    if mid == 0 || weight >= 0.01 || gamma >= fitted.select.gamma {
        return None;
    }
    let percent = if weight * 100.0 < 0.01 {
        "less than 0.01%".to_string()
    } else {
        format!("{:.2}%", weight * 100.0)
    };
    Some(format!(
        "gamma = {gamma:?} weighs step {mid} of a {horizon}-step demonstration at {percent} of its \
         first step, so what a demonstration reaches late (a goal, a sparse reward) barely counts \
         and a teacher who judges by it teaches little; leave gamma out to fit it to the horizon \
         ({:.4} here), or raise it",
        fitted.select.gamma
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn given(json: &str) -> PartialSettings {
        serde_json::from_str(json).unwrap()
    }

    #[test]
    fn nothing_given_is_the_default_preset_fitted_to_the_teacher() {
        let person = given("{}").complete(true).unwrap();
        assert_eq!(person, Settings::DEFAULT);
        // A teacher who never abstains: "can't tell" is uninformative.
        let expert = given("{}").complete(false).unwrap();
        assert_eq!(expert.posterior.cant_tell, 0.0);
        assert_eq!(
            expert.posterior.particles,
            Settings::DEFAULT.posterior.particles
        );
    }

    #[test]
    fn the_paper_preset_is_the_paper_exactly_and_fits_nothing() {
        let paper = given(r#"{"preset": "paper"}"#).complete(true).unwrap();
        assert_eq!(paper, Settings::PAPER);
        // Not even the discount to a longer horizon.
        let long = given(r#"{"preset": "paper", "horizon": 600}"#)
            .complete(true)
            .unwrap();
        assert_eq!(long.select.gamma, Settings::PAPER.select.gamma);
        assert_eq!(long.select.horizon, 600);
    }

    #[test]
    fn every_field_given_completes_to_itself_under_either_preset() {
        // Every field away from both presets (no `..`: a new field must be listed here), so a
        // field that `complete` forgets to carry over shows as a difference.
        let all = Settings {
            agent_noise: Noise::Logistic(0.3),
            strategy: Strategy::MutualInformation,
            posterior: PosteriorConfig {
                particles: 1_234,
                ess_ratio: 3.5,
                thin: 17,
                d_min: 0.3,
                d_max: 2.5,
                chains: 3,
                rejuvenate: false,
                competence_prior: Some([0.2, 1.5]),
                cant_tell: 0.0,
                // not carried by partial settings (no front end reads graded answers)
                much: 0.0,
                lapse: 0.07,
                sampler: Sampler::Lanes,
                proposal: Proposal::Adaptive,
                rejuvenation: Rejuvenation::ResampleMove,
                moves: 7,
                ellipses: Ellipses::Fitted,
            },
            select: SelectOptions {
                restarts: 9,
                k_max: 11,
                samples: 5,
                no_dead_ends: true,
                cant_tell_newer: true,
                feature_candidates: true,
                horizon: 77,
                gamma: 0.9,
                normalize: !Settings::PAPER.select.normalize,
            },
        };
        assert_ne!(all, Settings::PAPER);
        assert_ne!(all, Settings::DEFAULT);
        for preset in [None, Some("paper"), Some("default")] {
            for abstains in [false, true] {
                let given = PartialSettings {
                    preset: preset.map(String::from),
                    ..PartialSettings::from(&all)
                };
                assert_eq!(given.complete(abstains).unwrap(), all, "{preset:?}");
            }
        }
        // And the presets themselves.
        for s in [Settings::PAPER, Settings::DEFAULT] {
            assert_eq!(PartialSettings::from(&s).complete(true).unwrap(), s);
        }
    }

    #[test]
    fn given_fields_override_and_are_not_fitted() {
        let s = given(r#"{"particles": 77, "gamma": 0.9, "cant_tell": 0.25, "horizon": 40}"#)
            .complete(false)
            .unwrap();
        assert_eq!(
            (s.posterior.particles, s.select.gamma, s.posterior.cant_tell),
            (77, 0.9, 0.25)
        );
        // Without `gamma`, the default's discount follows the given horizon.
        let fitted = given(r#"{"horizon": 200}"#).complete(true).unwrap();
        assert!((fitted.select.gamma - 0.995).abs() < 1e-12);
        // `null` is not given.
        let null = given(r#"{"gamma": null, "cant_tell": null}"#)
            .complete(false)
            .unwrap();
        assert_eq!(null.posterior.cant_tell, 0.0);
        assert_eq!(null.select.gamma, Settings::DEFAULT.select.gamma);
    }

    #[test]
    fn a_lapse_is_given_or_zero_and_a_file_without_it_reads_as_none() {
        assert_eq!(
            (
                Settings::DEFAULT.posterior.lapse,
                Settings::PAPER.posterior.lapse
            ),
            (0.0, 0.0)
        );
        let s = given(r#"{"lapse": 0.05}"#).complete(true).unwrap();
        assert_eq!(s.posterior.lapse, 0.05);
        assert_eq!(s.posterior.lapse, 0.05);
        assert_eq!(
            given(r#"{"lapse": null}"#)
                .complete(true)
                .unwrap()
                .posterior
                .lapse,
            0.0
        );
        // written only when positive, so files from before the field read and write unchanged
        let text = serde_json::to_string(&Settings::DEFAULT).unwrap();
        assert!(!text.contains("lapse"), "{text}");
        let back: Settings = serde_json::from_str(&text).unwrap();
        assert_eq!(back, Settings::DEFAULT);
        let with = serde_json::to_string(&*s).unwrap();
        assert!(with.contains(r#""lapse":0.05"#), "{with}");
        assert_eq!(serde_json::from_str::<Settings>(&with).unwrap(), *s);
        // a lapse needs no threshold
        let logistic = given(r#"{"agent_noise": "logistic:0.1", "lapse": 0.1}"#)
            .complete(true)
            .unwrap();
        assert_eq!(
            (logistic.posterior.lapse, logistic.posterior.cant_tell),
            (0.1, 0.0)
        );
    }

    #[test]
    fn agent_noise_takes_both_forms_and_learn_brings_a_prior() {
        let learn = given(r#"{"agent_noise": "ridge-integrated:learn"}"#)
            .complete(true)
            .unwrap();
        assert_eq!(
            learn.posterior.competence_prior,
            Some(DEFAULT_COMPETENCE_PRIOR)
        );
        let ranged =
            given(r#"{"agent_noise": "ridge-integrated:learn", "competence_prior": [0.1, 1.0]}"#)
                .complete(true)
                .unwrap();
        assert_eq!(ranged.posterior.competence_prior, Some([0.1, 1.0]));
        // A range alone learns too (how a stored learner writes its learnt model).
        let stored =
            given(r#"{"agent_noise": "ridge-integrated:0.25", "competence_prior": [0.1, 1.0]}"#)
                .complete(true)
                .unwrap();
        assert_eq!(stored.posterior.competence_prior, Some([0.1, 1.0]));
        assert_eq!(stored.agent_noise, Noise::RidgeIntegrated(0.25));
        let fixed = given(r#"{"agent_noise": "ridge:0.1"}"#)
            .complete(true)
            .unwrap();
        assert_eq!(fixed.posterior.competence_prior, None);
        let model = given(r#"{"agent_noise": {"model": "logistic", "param": 0.5}}"#)
            .complete(true)
            .unwrap();
        assert_eq!(model.agent_noise, Noise::Logistic(0.5));
        // A model without a threshold: the default's "can't tell" is fitted away.
        assert_eq!(model.posterior.cant_tell, 0.0);
    }

    #[test]
    fn contradictions_and_bad_values_are_refused_with_their_name() {
        // A range with a noise model that has no parameter to learn.
        let err = given(r#"{"agent_noise": "noiseless", "competence_prior": [0.1, 1.0]}"#)
            .complete(false)
            .unwrap_err()
            .to_string();
        assert!(err.contains("competence_prior"), "{err}");
        let err = given(r#"{"particles": 0}"#)
            .complete(true)
            .unwrap_err()
            .to_string();
        assert!(err.contains("particles"), "{err}");
        let err = given(r#"{"preset": "fast"}"#)
            .complete(true)
            .unwrap_err()
            .to_string();
        assert!(err.contains("preset"), "{err}");
        let err = given(r#"{"cant_tell": 0.5, "agent_noise": "logistic:1"}"#)
            .complete(true)
            .unwrap_err()
            .to_string();
        assert!(err.contains("cant_tell"), "{err}");
        for bad in ["1", "1.5", "-0.01"] {
            let err = given(&format!(r#"{{"lapse": {bad}}}"#))
                .complete(true)
                .unwrap_err()
                .to_string();
            assert!(
                err.contains("lapse") && err.contains("[0, 1)"),
                "{bad}: {err}"
            );
        }
        let mut nan = Settings::DEFAULT;
        nan.posterior.lapse = f64::NAN;
        assert!(nan.validate().unwrap_err().to_string().contains("lapse"));
        let unknown = serde_json::from_str::<PartialSettings>(r#"{"particle": 3}"#);
        assert!(unknown.unwrap_err().to_string().contains("particle"));
        let noise = serde_json::from_str::<PartialSettings>(r#"{"agent_noise": "ridge-ish"}"#);
        assert!(noise.unwrap_err().to_string().contains("ridge-ish"));
    }

    #[test]
    fn a_short_discount_given_explicitly_is_warned_of() {
        // The gymnasium table's case: 0.95 over 300 steps weighs step 150 at 0.05%.
        let short = given(r#"{"gamma": 0.95, "horizon": 300}"#);
        let w = short
            .discount_warning(&short.complete(true).unwrap())
            .expect("a warning");
        assert!(w.contains("step 150") && w.contains("0.9967"), "{w}");
        // Not when fitted, not under the paper's preset, not for a short horizon or a long
        // discount.
        for quiet in [
            r#"{"horizon": 300}"#,
            r#"{"preset": "paper", "gamma": 0.95, "horizon": 300}"#,
            r#"{"gamma": 0.95, "horizon": 60}"#,
            r#"{"gamma": 0.999, "horizon": 300}"#,
        ] {
            let g = given(quiet);
            assert_eq!(
                g.discount_warning(&g.complete(true).unwrap()),
                None,
                "{quiet}"
            );
        }
        assert_eq!(discount_warning(0.5, 1), None);
        assert!(
            discount_warning(0.5, 40)
                .unwrap()
                .contains("less than 0.01%")
        );
    }

    #[test]
    fn a_learnt_competence_fits_the_default_ellipses_to_fitted_unless_given() {
        let learnt = given(r#"{"agent_noise": "ridge-integrated:learn"}"#)
            .complete(true)
            .unwrap();
        assert_eq!(learnt.posterior.ellipses, Ellipses::Fitted);
        let ranged = given(r#"{"competence_prior": [0.1, 1.0]}"#)
            .complete(true)
            .unwrap();
        assert_eq!(ranged.posterior.ellipses, Ellipses::Fitted);
        // Fixed: the preset's mixed.
        assert_eq!(
            given("{}").complete(true).unwrap().posterior.ellipses,
            Ellipses::Mixed
        );
        // Given, or under the paper's preset: kept.
        let kept = given(r#"{"agent_noise": "ridge-integrated:learn", "ellipses": "mixed"}"#)
            .complete(true)
            .unwrap();
        assert_eq!(kept.posterior.ellipses, Ellipses::Mixed);
        let paper = given(r#"{"preset": "paper", "agent_noise": "ridge-integrated:learn"}"#)
            .complete(true)
            .unwrap();
        assert_eq!(paper.posterior.ellipses, Settings::PAPER.posterior.ellipses);
    }

    #[test]
    fn the_parts_write_as_one_flat_object_and_read_back_strictly() {
        // Flat, in the fields' order: `agent_noise`, `strategy`, the posterior's, the
        // selection's; the fields a file without them means are left out.
        let text = serde_json::to_string(&Settings::PAPER).unwrap();
        assert_eq!(
            text,
            r#"{"agent_noise":{"model":"ridge-integrated","param":0.25},"strategy":"eus","particles":10000,"ess_ratio":5.0,"thin":500,"d_min":0.4,"d_max":3.0,"chains":1,"rejuvenate":true,"restarts":50,"k_max":20,"samples":10,"horizon":300,"gamma":0.95,"normalize":true}"#
        );
        // The defaults' fields beyond the paper's are written; the paper's are left out.
        let text = serde_json::to_string(&Settings::DEFAULT).unwrap();
        assert!(text.contains(r#""cant_tell_newer":true"#), "{text}");
        for s in [Settings::PAPER, Settings::DEFAULT, Settings::reaching()] {
            let text = serde_json::to_string(&s).unwrap();
            assert_eq!(
                serde_json::from_str::<Settings>(&text).unwrap(),
                s,
                "{text}"
            );
        }
        // A missing field means the paper's value, in either part and at the top.
        let sparse: Settings = serde_json::from_str(r#"{"particles": 7, "restarts": 3}"#).unwrap();
        let mut want = Settings::PAPER;
        want.posterior.particles = 7;
        want.select.restarts = 3;
        assert_eq!(sparse, want);
        // An unknown field is refused by name, wherever it would have gone.
        for bad in [r#"{"particle": 3}"#, r#"{"restarts": 3, "k_maxx": 1}"#] {
            let e = serde_json::from_str::<Settings>(bad)
                .unwrap_err()
                .to_string();
            assert!(e.contains("unknown field"), "{bad}: {e}");
        }
        let e = serde_json::from_str::<ValidSettings>(r#"{"posterior": {}}"#).unwrap_err();
        assert!(e.to_string().contains("posterior"), "{e}");
    }

    #[test]
    fn valid_settings_are_checked_when_made_and_when_read() {
        let mut bad = Settings::DEFAULT;
        bad.posterior.thin = 0;
        assert!(bad.validated().is_err());
        let good = Settings::DEFAULT.validated().unwrap();
        let text = serde_json::to_string(&good).unwrap();
        assert_eq!(text, serde_json::to_string(&Settings::DEFAULT).unwrap());
        assert_eq!(serde_json::from_str::<ValidSettings>(&text).unwrap(), good);
        let bad_text = serde_json::to_string(&bad).unwrap();
        assert!(serde_json::from_str::<ValidSettings>(&bad_text).is_err());
    }
}
