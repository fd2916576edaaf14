//! The posterior over the expert's utility `w` on the unit sphere (paper section 2.4,
//! docs/algorithm.md §3).
//!
//! `n` particles `w_i` with log-weights. The prior is uniform on the sphere. After a judgment
//! `winner > loser` every log-weight gains `ln P_A(<w_i, winner - loser>)`. When the effective
//! sample size `1 / sum omega_i^2` falls below `n / r`, the particles are rejuvenated by a
//! random-walk Metropolis chain on the full posterior (`mcmc`), started at the highest-weight
//! particle; the new particles' weights are reset to uniform, and later updates only add the
//! judgments made after the rejuvenation (the importance weight `p(w; U_k') / p(w; U_k)`).
//!
//! With a learnt competence ([`PosteriorConfig::competence_prior`]) each particle also carries
//! its own noise parameter `M_i` (the ridge's `M`, or `delta`, `sigma`, `tau`), drawn from a
//! log-uniform prior; the particles are then draws of the joint posterior of `(w, M)`, each
//! judgment's importance weight uses the particle's own `M_i`, and rejuvenation runs the joint chain
//! of `joint`. "Can't tell" answers enter the likelihood through the three-answer model of
//! [`crate::noise`] when the abstention propensity [`PosteriorConfig::cant_tell`] is positive.
//!
//! When every weight is zero (each particle contradicts some judgment by more than the model
//! tolerates) the posterior is recovered from a point of positive density found by
//! `mcmc::find_feasible`; if no such point exists the update reports [`Error::Inconsistent`].

pub(crate) mod adapt;
pub(crate) mod early;
pub(crate) mod engine;
pub(crate) mod joint;
pub(crate) mod kernel;
pub(crate) mod mcmc;
pub(crate) mod simd;
pub(crate) mod smc;
pub(crate) mod update;

/// The posterior's parts that the crate's own benchmarks and studies (`benches/`, `examples/`)
/// time or call one at a time, under their modules' names. Not part of the API: hidden from the
/// documentation, and free to change with the implementation; everything else of those modules
/// is private to the crate.
#[doc(hidden)]
pub mod study {
    /// The paper's rejuvenation, split over threads.
    pub mod engine {
        pub use crate::posterior::engine::rejuvenate_with_threads;
    }
    /// The joint `(w, M)` chain.
    pub mod joint {
        pub use crate::posterior::joint::rejuvenate;
    }
    /// The vectorised chain's probes.
    pub mod kernel {
        pub use crate::posterior::kernel::{acceptance_rate, profile_parts};
    }
    /// The scalar chain's probes and the reference chain.
    pub mod mcmc {
        pub use crate::posterior::mcmc::{acceptance_rate, chain_scale, reference_chain};
    }
    /// Resample-move.
    pub mod smc {
        pub use crate::posterior::smc::{Start, Target, rejuvenate_with_threads};
    }
    /// The vectorised importance update's passes.
    pub mod update {
        pub use crate::posterior::update::{
            add_ln_p, add_ln_p_and_scale, margins, max, normalize, scale, sum_sq,
        };
    }
}

use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::expert::Grade;
use crate::named::named;
use crate::noise::{AnswerModel, Noise};
use crate::rng::Rng64;
use crate::sphere;

/// Settings of the particle posterior, the posterior's part of [`crate::Settings`]; `DEFAULT`
/// holds the paper's values but the rejuvenation (resample-move), [`PosteriorConfig::PAPER`] the
/// paper's exactly. A file without a field means the paper's value.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PosteriorConfig {
    /// Number of particles `n`.
    pub particles: usize,
    /// Rejuvenate when ESS falls below `n / ess_ratio` (the paper's `r`, > 1).
    pub ess_ratio: f64,
    /// Chain length per kept particle (`thin`; the chain runs `thin * n` steps).
    pub thin: usize,
    /// Smallest proposal radius.
    pub d_min: f64,
    /// Largest proposal radius.
    pub d_max: f64,
    /// Independent parallel chains (the result depends on this number, never on the thread count).
    pub chains: usize,
    /// Whether to rejuvenate at all (the paper's reaching robot ran without MCMC).
    pub rejuvenate: bool,
    /// `Some([lo, hi])`: the noise parameter is unknown, log-uniform on `[lo, hi]`, and inferred
    /// jointly with `w` (`MODEL:learn` on the command line sets
    /// [`crate::noise::DEFAULT_COMPETENCE_PRIOR`]); `None`: it is the noise model's own parameter.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub competence_prior: Option<[f64; 2]>,
    /// Abstention propensity `c` of the three-answer model (`noise` module docs), in `[0, 1)`:
    /// the chance that a teacher who cannot tell two demonstrations apart says so rather than
    /// guesses. 0 (the paper's, and what a file without the field means): "can't tell" answers
    /// are recorded but carry no information (the binary model).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub cant_tell: f64,
    /// The ratio `k` of graded answers (docs/algorithm.md §2, "Graded answers"): 0 (the default,
    /// and what a file without the field means) reads a graded verdict as the plain one; `k >= 1`
    /// reads "much better" as a margin of at least `k` times the judge's threshold. Needs a
    /// threshold model.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub much: f64,
    /// Lapse rate `epsilon` of the answer model ([`AnswerModel`]), in `[0, 1)`: the chance that
    /// an answer is "better" or "worse" at random; 0 (the default, and what a file without the
    /// field means): no lapse.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub lapse: f64,
    /// How the chain and the importance update are computed ([`Sampler`]).
    #[serde(skip_serializing_if = "Sampler::is_scalar")]
    pub sampler: Sampler,
    /// The Metropolis proposal's radius ([`Proposal`]).
    #[serde(skip_serializing_if = "Proposal::is_paper")]
    pub proposal: Proposal,
    /// How the particles are renewed ([`Rejuvenation`]); a file without the field means the
    /// paper's chain.
    #[serde(
        default = "Rejuvenation::paper",
        skip_serializing_if = "Rejuvenation::is_paper"
    )]
    pub rejuvenation: Rejuvenation,
    /// Moves per particle of `rejuvenation = "resample-move"` (unused by the paper's chain).
    #[serde(default = "default_moves", skip_serializing_if = "is_default_moves")]
    pub moves: usize,
    /// Where `resample-move`'s ellipses come from ([`Ellipses`]); a file without the field means
    /// `fitted`, the only way before the choice existed.
    #[serde(
        default = "Ellipses::fitted",
        skip_serializing_if = "Ellipses::is_fitted"
    )]
    pub ellipses: Ellipses,
}

/// Where the elliptical slice moves of `rejuvenation = "resample-move"` draw their ellipses
/// from (docs/algorithm.md §3). Either way every move leaves the posterior unchanged; they
/// differ in how far a move goes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Ellipses {
    /// Every move from the Gaussian fitted to the cloud, its covariance doubled. When the
    /// posterior is nearly as wide as the prior (a teacher modelled as very noisy), the doubled
    /// covariance makes the slices shrink hard and the moves short.
    #[default]
    Fitted,
    /// Each move from the fitted Gaussian or from the prior `N(0, I)`, with probability 1/2 each
    /// (a mixture of two kernels that each leave the posterior invariant): the fitted one moves
    /// far when the posterior is narrow, the prior's when it is wide.
    Mixed,
}

named!(Ellipses, "ellipses", [Fitted => "fitted", Mixed => "mixed"]);

impl Ellipses {
    /// `fitted` (the meaning of a file without the field).
    pub fn fitted() -> Self {
        Ellipses::Fitted
    }
    /// Whether this is `fitted`.
    pub fn is_fitted(&self) -> bool {
        *self == Ellipses::Fitted
    }
    /// The chance that a move draws its ellipse from the prior.
    pub(crate) fn prior_share(&self) -> f64 {
        match self {
            Ellipses::Fitted => 0.0,
            Ellipses::Mixed => 0.5,
        }
    }
}

/// The default [`PosteriorConfig::moves`].
pub const DEFAULT_MOVES: usize = 5;

fn default_moves() -> usize {
    DEFAULT_MOVES
}

fn is_default_moves(m: &usize) -> bool {
    *m == DEFAULT_MOVES
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

/// How the particles are renewed when the effective sample size falls below `n / r`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Rejuvenation {
    /// The paper's: one Metropolis chain of `thin * n` steps from the highest-weight particle
    /// (`mcmc`, `joint`), every `thin`-th state kept.
    #[default]
    Paper,
    /// Resample the weighted particles, then move each by `moves` elliptical slice steps on the
    /// full posterior (`smc`): `moves * n` moves instead of `thin * n` steps.
    ResampleMove,
}

impl Rejuvenation {
    /// The paper's chain (the meaning of a file without the field).
    pub fn paper() -> Self {
        Rejuvenation::Paper
    }
    /// Whether this is the paper's chain.
    pub fn is_paper(&self) -> bool {
        *self == Rejuvenation::Paper
    }
}

named!(Rejuvenation, "rejuvenation", [Paper => "paper", ResampleMove => "resample-move"]);

/// The radius of the Metropolis proposal of `mcmc` and `joint`. A results header without the
/// field means `paper`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Proposal {
    /// The paper's radius `d ~ U[d_min, d_max]` at every step; the default.
    #[default]
    Paper,
    /// The radius `s d`, `d ~ U[d_min, d_max]`, with a scale `s` in `(0, 1]` adapted per chain
    /// before sampling: each chain first runs `mcmc::ADAPT_STEPS` steps in which `ln s` follows a
    /// Robbins-Monro recursion towards the acceptance rate `mcmc::TARGET_ACCEPTANCE`, then
    /// freezes `s` and keeps states of the ordinary Metropolis chain with that proposal.
    Adaptive,
}

impl Proposal {
    /// Whether this is the default, the paper's proposal.
    pub fn is_paper(&self) -> bool {
        *self == Proposal::Paper
    }
}

named!(Proposal, "proposal", [Paper => "paper", Adaptive => "adaptive"]);

/// How the posterior is computed. Every choice samples the same posterior; they differ in speed
/// and in their random streams, so a study's results are reproduced only with the sampler that
/// made them (a results header without the field means `scalar`). Each is an implementation of
/// one trait in `engine`, side by side there.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Sampler {
    /// The paper's chain, one scalar step at a time (`mcmc`); the default.
    #[default]
    Scalar,
    /// The same chain and proposal vectorised (`kernel`): judgments in blocks of eight lanes,
    /// batched Gaussian draws, vectorised `P` and `ln P`; also the vectorised importance update
    /// (`update`).
    /// Used for the binary model with a fixed noise parameter; a learnt parameter or "can't
    /// tell" answers run the joint chain of `joint` as with `scalar`.
    Lanes,
}

impl Sampler {
    /// Whether this is the default, the scalar chain.
    pub fn is_scalar(&self) -> bool {
        *self == Sampler::Scalar
    }
}

named!(Sampler, "sampler", [Scalar => "scalar", Lanes => "lanes"]);

impl Default for PosteriorConfig {
    fn default() -> Self {
        PosteriorConfig::DEFAULT
    }
}

impl PosteriorConfig {
    /// The posterior's defaults: the paper's (n = 10,000, r = 5, thin 500, d in [0.4, 3], one
    /// chain, the binary model with the noise parameter fixed) but the rejuvenation, resample-move
    /// with [`DEFAULT_MOVES`] moves; [`crate::Settings::DEFAULT`] is made of these and
    /// [`SelectOptions::DEFAULT`](crate::select::SelectOptions::DEFAULT).
    pub const DEFAULT: PosteriorConfig = PosteriorConfig {
        particles: 10_000,
        ess_ratio: 5.0,
        thin: 500,
        d_min: 0.4,
        d_max: 3.0,
        chains: 1,
        rejuvenate: true,
        competence_prior: None,
        cant_tell: 0.0,
        much: 0.0,
        lapse: 0.0,
        sampler: Sampler::Scalar,
        proposal: Proposal::Paper,
        rejuvenation: Rejuvenation::ResampleMove,
        moves: DEFAULT_MOVES,
        ellipses: Ellipses::Mixed,
    };

    /// The paper's posterior exactly: [`PosteriorConfig::DEFAULT`] with the paper's Metropolis
    /// chain (the preset `paper`'s part).
    pub const PAPER: PosteriorConfig = PosteriorConfig {
        rejuvenation: Rejuvenation::Paper,
        ellipses: Ellipses::Fitted,
        ..PosteriorConfig::DEFAULT
    };

    /// The answer model: the three-answer model's `cant_tell` and the `lapse`.
    pub fn answers(&self) -> AnswerModel {
        AnswerModel::new(self.cant_tell, self.lapse).with_much(self.much)
    }

    /// Whether the answers are read with the three-answer model's scalar code (the joint chain,
    /// `add_judgments_joint`) rather than a sampler's binary fast path: a learnt parameter, a
    /// positive `cant_tell` or a positive `lapse` (the vectorised paths of `sampler = "lanes"`
    /// know only the binary model without a lapse, so a lapse falls back to the scalar code).
    fn needs_answer_model(&self) -> bool {
        self.competence_prior.is_some() || self.cant_tell > 0.0 || self.lapse > 0.0
    }

    /// Checks every field and that the noise model the answers are read with fits them: a
    /// parameter to learn when `competence_prior` is set, a threshold when `cant_tell > 0`.
    ///
    /// # Errors
    /// [`Error::Config`] naming the first field out of range.
    pub fn validate_with(&self, noise: Noise) -> Result<()> {
        self.validate()?;
        noise.checked()?;
        if self.competence_prior.is_some() && noise.param().is_none() {
            return Err(Error::Config {
                name: "competence_prior",
                message: format!("`{}` has no parameter to learn", noise.name()),
            });
        }
        if self.much > 0.0 && !noise.has_threshold() {
            return Err(Error::Config {
                name: "much",
                message: format!(
                    "graded answers need a threshold model (ridge-integrated or ridge), not `{}`",
                    noise.name()
                ),
            });
        }
        if self.cant_tell > 0.0 && !noise.has_threshold() {
            return Err(Error::Config {
                name: "cant_tell",
                message: format!(
                    "\"can't tell\" answers need a threshold model (ridge-integrated or ridge), not `{}`",
                    noise.name()
                ),
            });
        }
        Ok(())
    }

    /// Checks every field.
    ///
    /// # Errors
    /// [`Error::Config`] naming the first field out of range.
    pub fn validate(&self) -> Result<()> {
        let bad = |name, message: String| Err(Error::Config { name, message });
        if self.particles == 0 {
            return bad("particles", "needs at least one particle".into());
        }
        if !(self.ess_ratio > 1.0 && self.ess_ratio.is_finite()) {
            return bad(
                "ess_ratio",
                format!("r must be finite and > 1, got {}", self.ess_ratio),
            );
        }
        if self.thin == 0 {
            return bad("thin", "must be at least 1".into());
        }
        if !(self.d_min.is_finite()
            && self.d_max.is_finite()
            && 0.0 < self.d_min
            && self.d_min <= self.d_max)
        {
            return bad(
                "d_min",
                format!(
                    "need 0 < d_min <= d_max, got {} and {}",
                    self.d_min, self.d_max
                ),
            );
        }
        if let Some([lo, hi]) = self.competence_prior
            && !(lo.is_finite() && hi.is_finite() && 0.0 < lo && lo < hi)
        {
            return bad(
                "competence_prior",
                format!("need 0 < lo < hi, both finite, got [{lo}, {hi}]"),
            );
        }
        if !(0.0..1.0).contains(&self.cant_tell) {
            return bad(
                "cant_tell",
                format!(
                    "the abstention propensity must lie in [0, 1), got {}",
                    self.cant_tell
                ),
            );
        }
        if !(self.much == 0.0 || (self.much >= 1.0 && self.much.is_finite())) {
            return bad(
                "much",
                format!(
                    "the ratio of graded answers must be 0 (not read) or a finite number >= 1, got {}",
                    self.much
                ),
            );
        }
        if !(0.0..1.0).contains(&self.lapse) {
            return bad(
                "lapse",
                format!(
                    "the lapse rate must be a number in [0, 1), got {}",
                    self.lapse
                ),
            );
        }
        if self.rejuvenation == Rejuvenation::ResampleMove && self.moves == 0 {
            return bad(
                "moves",
                "resample-move needs at least one move per particle".into(),
            );
        }
        if self.chains == 0 || self.chains > self.particles {
            return bad(
                "chains",
                format!("need 1 <= chains <= particles, got {}", self.chains),
            );
        }
        Ok(())
    }
}

/// The judgments as flat difference vectors `winner - loser`, `D` numbers each.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Diffs {
    /// Feature dimension.
    pub dim: usize,
    /// `len * dim` numbers.
    pub data: Vec<f64>,
    /// Indices of the entries that are "can't tell" answers on `new - best` (the others are
    /// preferences `winner - loser`), increasing.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cant_tell: Vec<usize>,
    /// Indices of the preferences graded "much" (docs/algorithm.md §2, "Graded answers"),
    /// increasing.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub much: Vec<usize>,
    /// Indices of the preferences graded "slightly", increasing.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub slightly: Vec<usize>,
}

impl Diffs {
    /// An empty set of dimension `dim`.
    pub fn new(dim: usize) -> Self {
        Diffs {
            dim,
            data: Vec::new(),
            cant_tell: Vec::new(),
            much: Vec::new(),
            slightly: Vec::new(),
        }
    }
    /// Number of judgments.
    pub fn len(&self) -> usize {
        self.data.len().checked_div(self.dim).unwrap_or(0)
    }
    /// Whether there is none.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
    /// The `i`-th difference.
    pub fn get(&self, i: usize) -> &[f64] {
        &self.data[i * self.dim..(i + 1) * self.dim]
    }
    /// Appends `winner - loser`.
    pub fn push(&mut self, winner: &[f64], loser: &[f64]) {
        self.data
            .extend(winner.iter().zip(loser).map(|(a, b)| a - b));
    }
    /// Appends a "can't tell" answer on `new` against `best`.
    pub fn push_cant_tell(&mut self, new: &[f64], best: &[f64]) {
        self.cant_tell.push(self.len());
        self.push(new, best);
    }
    /// Whether entry `i` is a "can't tell" answer.
    pub fn is_cant_tell(&self, i: usize) -> bool {
        self.cant_tell.binary_search(&i).is_ok()
    }
    /// Whether any entry is a "can't tell" answer.
    pub fn has_cant_tell(&self) -> bool {
        !self.cant_tell.is_empty()
    }
    /// Appends `winner - loser` graded `grade`.
    pub fn push_graded(&mut self, winner: &[f64], loser: &[f64], grade: Grade) {
        match grade {
            Grade::Much => self.much.push(self.len()),
            Grade::Slightly => self.slightly.push(self.len()),
        }
        self.push(winner, loser);
    }
    /// The grade of entry `i`, when it is a graded preference.
    pub fn grade(&self, i: usize) -> Option<Grade> {
        if self.much.binary_search(&i).is_ok() {
            Some(Grade::Much)
        } else if self.slightly.binary_search(&i).is_ok() {
            Some(Grade::Slightly)
        } else {
            None
        }
    }
    /// Whether some entry is more than a plain preference ("can't tell" or graded), so that the
    /// answer model's scalar code reads the entries.
    pub fn has_special(&self) -> bool {
        !(self.cant_tell.is_empty() && self.much.is_empty() && self.slightly.is_empty())
    }
    /// `P(answer_i | z)` of entry `i` at the margin `z = <w, d_i>` under the answer model
    /// `answers` (the three-answer model with its lapse): the one place an entry's likelihood is
    /// written, which every scalar sampler reads.
    pub fn p_entry(&self, noise: &Noise, answers: AnswerModel, z: f64, i: usize) -> f64 {
        if self.is_cant_tell(i) {
            return answers.p_cant_tell(noise, z);
        }
        match self.grade(i) {
            None => answers.p_better(noise, z),
            Some(Grade::Much) => answers.p_much_better(noise, z),
            Some(Grade::Slightly) => answers.p_slightly_better(noise, z),
        }
    }
    /// `ln P(answer_i | z)` of entry `i` at the margin `z` (see [`Diffs::p_entry`]).
    pub fn ln_p_entry_at(&self, noise: &Noise, answers: AnswerModel, z: f64, i: usize) -> f64 {
        if self.is_cant_tell(i) {
            return answers.ln_p_cant_tell(noise, z);
        }
        match self.grade(i) {
            None => answers.ln_p_better(noise, z),
            Some(Grade::Much) => answers.ln_p_much_better(noise, z),
            Some(Grade::Slightly) => answers.ln_p_slightly_better(noise, z),
        }
    }
    /// `ln P(answer_i | <w, d_i>)` of entry `i` under the answer model `answers`.
    pub fn ln_p_entry(&self, noise: &Noise, answers: AnswerModel, w: &[f64], i: usize) -> f64 {
        self.ln_p_entry_at(noise, answers, sphere::dot(w, self.get(i)), i)
    }
    /// The log-likelihood of the entries from `from` on under the answer model `answers`.
    pub fn ln_likelihood3(
        &self,
        noise: &Noise,
        answers: AnswerModel,
        w: &[f64],
        from: usize,
    ) -> f64 {
        (from..self.len())
            .map(|i| self.ln_p_entry(noise, answers, w, i))
            .sum()
    }
    /// `sum_i ln P(<w, d_i>)` over the judgments from `from` on, every entry read as a preference
    /// (the binary model).
    pub fn ln_likelihood(&self, noise: &Noise, w: &[f64], from: usize) -> f64 {
        (from..self.len())
            .map(|i| noise.ln_p(sphere::dot(w, self.get(i))))
            .sum()
    }
}

/// What one update did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct UpdateReport {
    /// ESS after the update (and after any rejuvenation).
    pub ess: f64,
    /// Whether the particles were rejuvenated.
    pub rejuvenated: bool,
    /// Whether every weight had fallen to zero before rejuvenation.
    pub degenerate: bool,
}

/// The posterior of the noise parameter (`M` for the ridge): mean and 90% interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Competence {
    /// Posterior mean.
    pub mean: f64,
    /// 5% quantile.
    pub lo: f64,
    /// 95% quantile.
    pub hi: f64,
}

/// Weighted particles on the unit sphere.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Posterior {
    config: PosteriorConfig,
    noise: Noise,
    dim: usize,
    /// `n * dim` coordinates.
    points: Vec<f64>,
    ln_weights: Vec<f64>,
    /// Normalised weights, kept in step with `ln_weights` (with `sampler = "lanes"` they are
    /// updated by multiplying with each judgment's `P` between recomputations, see
    /// `update::add_ln_p_and_scale`).
    weights: Vec<f64>,
    /// Each particle's noise parameter, when it is learnt.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    params: Option<Vec<f64>>,
    /// Judgments already reflected by the current particles and weights.
    n_seen: usize,
    /// Index of the first judgment whose likelihood the weights carry (the last rejuvenation).
    since: usize,
}

impl Posterior {
    /// `n` particles uniform on the sphere of `R^dim`, equal weights.
    ///
    /// # Errors
    /// [`Error::Config`] for an invalid configuration, noise model or `dim = 0`.
    pub fn prior<R: Rng + ?Sized>(
        dim: usize,
        config: PosteriorConfig,
        noise: Noise,
        rng: &mut R,
    ) -> Result<Self> {
        config.validate_with(noise)?;
        Posterior::prior_valid(dim, config, noise, rng)
    }

    /// [`Posterior::prior`] for a configuration already checked with its noise model
    /// ([`PosteriorConfig::validate_with`], as [`crate::ValidSettings`] are).
    pub(crate) fn prior_valid<R: Rng + ?Sized>(
        dim: usize,
        config: PosteriorConfig,
        noise: Noise,
        rng: &mut R,
    ) -> Result<Self> {
        if dim == 0 {
            return Err(Error::Config {
                name: "dim",
                message: "the feature dimension must be at least 1".into(),
            });
        }
        let n = config.particles;
        let mut points = vec![0.0; n * dim];
        for p in points.chunks_exact_mut(dim) {
            sphere::sample_uniform(rng, p);
        }
        let params = config
            .competence_prior
            .map(|prior| (0..n).map(|_| joint::sample_prior(prior, rng)).collect());
        Ok(Posterior {
            config,
            noise,
            dim,
            points,
            ln_weights: vec![0.0; n],
            weights: vec![1.0 / n as f64; n],
            params,
            n_seen: 0,
            since: 0,
        })
    }

    /// Builds a posterior from explicit points and log-weights (for tests and quadrature checks).
    ///
    /// # Errors
    /// [`Error::Dimension`] for mismatched lengths, [`Error::Invalid`] for a point off the sphere
    /// or a NaN log-weight.
    pub fn from_points(
        dim: usize,
        points: Vec<f64>,
        ln_weights: Vec<f64>,
        noise: Noise,
    ) -> Result<Self> {
        let n = ln_weights.len();
        if points.len() != n * dim || n == 0 {
            return Err(Error::Dimension {
                what: "points",
                got: points.len(),
                expected: n * dim,
            });
        }
        if let Some(i) = points
            .chunks_exact(dim)
            .position(|p| (sphere::norm(p) - 1.0).abs() > 1e-9)
        {
            return Err(Error::invalid(
                format!("points[{i}]"),
                "not on the unit sphere",
            ));
        }
        if let Some(i) = ln_weights.iter().position(|x| x.is_nan()) {
            return Err(Error::invalid(format!("ln_weights[{i}]"), "NaN"));
        }
        let config = PosteriorConfig {
            particles: n,
            ..PosteriorConfig::default()
        };
        let mut post = Posterior {
            config,
            noise,
            dim,
            points,
            ln_weights,
            weights: vec![0.0; n],
            params: None,
            n_seen: 0,
            since: 0,
        };
        post.normalize();
        Ok(post)
    }

    /// Recomputes the normalised weights; returns false when every weight is zero.
    fn normalize(&mut self) -> bool {
        self.engine().normalize(&self.ln_weights, &mut self.weights)
    }

    /// How the sampler computes ([`PosteriorConfig::sampler`]).
    fn engine(&self) -> &'static dyn engine::Engine {
        self.config.sampler.engine()
    }

    /// Number of particles.
    pub fn n_particles(&self) -> usize {
        self.ln_weights.len()
    }
    /// Dimension `D`.
    pub fn dim(&self) -> usize {
        self.dim
    }
    /// The agent's noise model.
    pub fn noise(&self) -> &Noise {
        &self.noise
    }
    /// The noise model of particle `i`: the agent's, with the particle's own parameter when it is
    /// learnt.
    pub fn noise_at(&self, i: usize) -> Noise {
        match &self.params {
            Some(p) => self.noise.with_param(p[i]),
            None => self.noise,
        }
    }
    /// Each particle's noise parameter, when it is learnt.
    pub fn params(&self) -> Option<&[f64]> {
        self.params.as_deref()
    }
    /// Whether the noise parameter is learnt.
    pub fn learns_competence(&self) -> bool {
        self.params.is_some()
    }
    /// The abstention propensity of the three-answer model.
    pub fn cant_tell(&self) -> f64 {
        self.config.cant_tell
    }
    /// The lapse rate of the answer model.
    pub fn lapse(&self) -> f64 {
        self.config.lapse
    }
    /// The answer model (the three-answer model's `c` and the lapse).
    pub fn answers(&self) -> AnswerModel {
        self.config.answers()
    }
    /// `P(better | z)` for particle `i` (its own noise model, the answer model's `c` and lapse).
    pub fn p_better_at(&self, i: usize, z: f64) -> f64 {
        self.config.answers().p_better(&self.noise_at(i), z)
    }
    /// The posterior of the noise parameter: its mean and 90% interval (the weighted 5% and 95%
    /// quantiles of the particles' parameters); the fixed parameter three times when it is not
    /// learnt; `None` for a model without one.
    pub fn competence(&self) -> Option<Competence> {
        let Some(params) = &self.params else {
            return self.noise.param().map(|m| Competence {
                mean: m,
                lo: m,
                hi: m,
            });
        };
        let mean = params.iter().zip(&self.weights).map(|(m, w)| m * w).sum();
        let mut order: Vec<usize> = (0..params.len())
            .filter(|&i| self.weights[i] > 0.0)
            .collect();
        order.sort_by(|&a, &b| params[a].total_cmp(&params[b]));
        let quantile = |q: f64| {
            let mut acc = 0.0;
            for &i in &order {
                acc += self.weights[i];
                if acc >= q {
                    return params[i];
                }
            }
            order.last().map_or(f64::NAN, |&i| params[i])
        };
        Some(Competence {
            mean,
            lo: quantile(0.05),
            hi: quantile(0.95),
        })
    }
    /// The configuration.
    pub fn config(&self) -> &PosteriorConfig {
        &self.config
    }
    /// The `i`-th particle.
    pub fn point(&self, i: usize) -> &[f64] {
        &self.points[i * self.dim..(i + 1) * self.dim]
    }
    /// All coordinates, `n * D`, row-major.
    pub fn points(&self) -> &[f64] {
        &self.points
    }
    /// Normalised weights `omega_i` (sum 1).
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }
    /// Log-weights (unnormalised).
    pub fn ln_weights(&self) -> &[f64] {
        &self.ln_weights
    }
    /// The first judgment whose likelihood the weights still carry (the last rejuvenation's).
    pub fn since(&self) -> usize {
        self.since
    }
    /// How many judgments the posterior reflects.
    pub fn n_seen(&self) -> usize {
        self.n_seen
    }

    /// Effective sample size `1 / sum omega_i^2`, in `[1, n]` (with `sampler = "lanes"` the sum
    /// is taken over eight partial sums).
    pub fn ess(&self) -> f64 {
        1.0 / self.engine().sum_sq(&self.weights)
    }

    /// The posterior mean `w_bar = sum omega_i w_i` (not normalised).
    pub fn mean(&self) -> Vec<f64> {
        let mut m = vec![0.0; self.dim];
        for (p, &w) in self.points.chunks_exact(self.dim).zip(&self.weights) {
            if w != 0.0 {
                m.iter_mut().zip(p).for_each(|(a, x)| *a += w * x);
            }
        }
        m
    }

    /// The per-coordinate posterior standard deviation.
    pub fn spread(&self) -> Vec<f64> {
        let mean = self.mean();
        let mut v = vec![0.0; self.dim];
        for (p, &w) in self.points.chunks_exact(self.dim).zip(&self.weights) {
            v.iter_mut()
                .zip(p)
                .zip(&mean)
                .for_each(|((a, x), m)| *a += w * (x - m) * (x - m));
        }
        v.into_iter().map(f64::sqrt).collect()
    }

    /// A particle index drawn by weight.
    pub fn sample_index<R: Rng + ?Sized>(&self, rng: &mut R) -> usize {
        let mut u: f64 = rng.random();
        for (i, &w) in self.weights.iter().enumerate() {
            if u < w {
                return i;
            }
            u -= w;
        }
        self.weights.iter().rposition(|&w| w > 0.0).unwrap_or(0)
    }

    /// The highest-weight particle.
    pub fn best_index(&self) -> usize {
        self.ln_weights
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map_or(0, |(i, _)| i)
    }

    /// The resample-move rejuvenation of [`smc`]: from the weighted cloud, or from one point of
    /// positive density when every weight is zero.
    fn resample_move<R: Rng + Send, F: Fn(usize) -> R + Sync>(
        &mut self,
        diffs: &Diffs,
        degenerate: bool,
        joint: bool,
        rng_for_chain: F,
    ) -> Result<()> {
        let n = self.n_particles();
        let feasible;
        let start = if degenerate {
            feasible = if joint {
                joint::find_feasible(self, diffs)?
            } else {
                (
                    mcmc::find_feasible(self, diffs)?,
                    self.noise.param().unwrap_or(0.0),
                )
            };
            smc::Start::Point(&feasible.0, feasible.1)
        } else {
            smc::Start::Cloud {
                points: &self.points,
                weights: &self.weights,
                params: self.params.as_deref(),
            }
        };
        let target = smc::Target {
            n,
            dim: self.dim,
            diffs,
            noise: &self.noise,
            cfg: &self.config,
            three: joint,
        };
        let (points, params) = smc::rejuvenate(start, target, rng_for_chain);
        self.points = points;
        if self.params.is_some() {
            self.params = Some(params);
        }
        Ok(())
    }

    /// The importance update of the judgments `diffs[n_seen..]` under the three-answer model, each
    /// particle with its own noise parameter when it is learnt (the same code for every sampler);
    /// returns false when every weight is zero.
    fn add_judgments_joint(&mut self, diffs: &Diffs) -> bool {
        let answers = self.config.answers();
        for j in self.n_seen..diffs.len() {
            for i in 0..self.ln_weights.len() {
                if self.ln_weights[i] != f64::NEG_INFINITY {
                    let noise = self.noise_at(i);
                    self.ln_weights[i] += diffs.ln_p_entry(&noise, answers, self.point(i), j);
                }
            }
        }
        self.normalize()
    }

    /// Brings the posterior up to date with every judgment in `diffs`: importance updates for
    /// the new ones, then a rejuvenation when ESS < n / r or when every weight is zero.
    /// `rng_for_chain(c)` gives chain `c`'s generator (derive it from the run's seed).
    ///
    /// # Errors
    /// [`Error::Inconsistent`] when no point of the sphere has positive posterior density;
    /// [`Error::Dimension`] for a dimension mismatch.
    pub fn observe<F: Fn(usize) -> Rng64 + Sync>(
        &mut self,
        diffs: &Diffs,
        rng_for_chain: F,
    ) -> Result<UpdateReport> {
        if diffs.dim != self.dim {
            return Err(Error::Dimension {
                what: "judgment",
                got: diffs.dim,
                expected: self.dim,
            });
        }
        let joint =
            self.params.is_some() || self.config.needs_answer_model() || diffs.has_special();
        let alive = if joint {
            self.add_judgments_joint(diffs)
        } else {
            self.engine().add_judgments(
                &self.points,
                self.dim,
                diffs,
                self.n_seen,
                &self.noise,
                &mut self.ln_weights,
                &mut self.weights,
            )
        };
        self.n_seen = diffs.len();
        let threshold = self.n_particles() as f64 / self.config.ess_ratio;
        let degenerate = !alive;
        if degenerate || (self.config.rejuvenate && self.ess() < threshold) {
            if self.config.rejuvenation == Rejuvenation::ResampleMove {
                self.resample_move(diffs, degenerate, joint, rng_for_chain)?;
            } else if joint {
                let (start, param) = if degenerate {
                    joint::find_feasible(self, diffs)?
                } else {
                    let b = self.best_index();
                    (
                        self.point(b).to_vec(),
                        self.noise_at(b).param().unwrap_or(0.0),
                    )
                };
                let (points, params) = joint::rejuvenate(
                    &start,
                    param,
                    diffs,
                    &self.noise,
                    &self.config,
                    rng_for_chain,
                );
                self.points = points;
                if self.params.is_some() {
                    self.params = Some(params);
                }
            } else {
                let start = if degenerate {
                    mcmc::find_feasible(self, diffs)?
                } else {
                    self.point(self.best_index()).to_vec()
                };
                self.points =
                    engine::rejuvenate(&start, diffs, &self.noise, &self.config, rng_for_chain);
            }
            self.ln_weights.iter_mut().for_each(|l| *l = 0.0);
            self.since = diffs.len();
            self.normalize();
            return Ok(UpdateReport {
                ess: self.ess(),
                rejuvenated: true,
                degenerate,
            });
        }
        Ok(UpdateReport {
            ess: self.ess(),
            rejuvenated: false,
            degenerate: false,
        })
    }
}

#[cfg(test)]
mod tests;
