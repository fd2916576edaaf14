//! Preference noise models (paper section 2.1, docs/algorithm.md §2).
//!
//! Every model gives the probability that a judge prefers `u` to `u'` as a function of the true
//! utility margin `z = <w, u - u'>` alone, with `P(-z) = 1 - P(z)`:
//!
//! | model | parameter | `P(z)` |
//! | --- | --- | --- |
//! | `ridge-integrated` (eq. 1) | `M` | `1/2 + z/(2M) (1 + ln(M/|z|))` on `|z| < M`, 1 above, 0 below |
//! | `ridge` | `delta` | `z/(2 delta) + 1/2` clipped to `[0, 1]` |
//! | `gaussian` (probit) | `sigma` | `1/2 + 1/2 erf(z / (sqrt 2 sigma))` |
//! | `logistic` (Bradley-Terry) | `tau` | `1 / (1 + exp(-z / tau))` |
//! | `noiseless` | | `1{z > 0}`, `1/2` at 0 |
//!
//! The `ridge-integrated` model is the fixed-threshold `ridge` model integrated over a threshold
//! uniform on `[0, M]`. Its Lemma 1 constant [`lemma1_constant`] bounds the gap between `EUS_NL`
//! and `EUS_N`.
//!
//! The same object scores verdicts on the agent's side and samples them on the simulated expert's
//! side, so simulation and inference cannot drift apart.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// The five models of how a fallible judge answers a comparison, as one serialisable value.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(
    tag = "model",
    content = "param",
    rename_all = "kebab-case",
    deny_unknown_fields
)]
pub enum Noise {
    /// The paper's model: a ridge whose threshold is uniform on `[0, M]` (eq. 1).
    RidgeIntegrated(f64),
    /// A ridge with a fixed threshold `delta`.
    Ridge(f64),
    /// Probit noise with standard deviation `sigma`.
    Gaussian(f64),
    /// Luce-Shepard / Bradley-Terry noise with temperature `tau`.
    Logistic(f64),
    /// A judge who never errs (ties answered at random).
    Noiseless,
}

impl Noise {
    /// The default model of learners and teachers: `ridge-integrated` with `M = 1/4`.
    pub const DEFAULT: Noise = Noise::RidgeIntegrated(0.25);
}

impl Default for Noise {
    fn default() -> Self {
        Noise::DEFAULT
    }
}

impl Noise {
    /// Builds a model, checking that its parameter is finite and positive.
    ///
    /// # Errors
    /// [`Error::Config`] for a parameter that is not finite and positive.
    pub fn checked(self) -> Result<Self> {
        match self.param() {
            Some(x) if !(x.is_finite() && x > 0.0) => Err(Error::Config {
                name: "noise",
                message: format!(
                    "the parameter of `{}` must be finite and positive, got {x}",
                    self.name()
                ),
            }),
            _ => Ok(self),
        }
    }

    /// The model's name as used on the command line and in files.
    pub fn name(&self) -> &'static str {
        match self {
            Noise::RidgeIntegrated(_) => "ridge-integrated",
            Noise::Ridge(_) => "ridge",
            Noise::Gaussian(_) => "gaussian",
            Noise::Logistic(_) => "logistic",
            Noise::Noiseless => "noiseless",
        }
    }

    /// The model's parameter (`M`, `delta`, `sigma` or `tau`), if it has one.
    pub fn param(&self) -> Option<f64> {
        match *self {
            Noise::RidgeIntegrated(x)
            | Noise::Ridge(x)
            | Noise::Gaussian(x)
            | Noise::Logistic(x) => Some(x),
            Noise::Noiseless => None,
        }
    }
}

impl fmt::Display for Noise {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.param() {
            Some(x) => write!(f, "{}:{}", self.name(), x),
            None => f.write_str(self.name()),
        }
    }
}

impl FromStr for Noise {
    type Err = Error;

    /// Parses `MODEL[:PARAM]`, for example `ridge-integrated:0.25`, `logistic:0.05`, `noiseless`.
    /// A bare `ridge-integrated` takes the default `M = 1/4`. Fractions like `1/4` are accepted.
    fn from_str(s: &str) -> Result<Self> {
        let (name, param) = match s.split_once(':') {
            Some((n, p)) => (n.trim(), Some(p.trim())),
            None => (s.trim(), None),
        };
        let bad = |message: String| Error::Config {
            name: "noise",
            message,
        };
        let value = match param {
            None => None,
            Some(p) => Some(
                parse_number(p).ok_or_else(|| bad(format!("`{p}` in `{s}` is not a number")))?,
            ),
        };
        let need = |default: Option<f64>| {
            value
                .or(default)
                .ok_or_else(|| bad(format!("`{name}` needs a parameter, as in `{name}:0.1`")))
        };
        let model = match name {
            "ridge-integrated" => Noise::RidgeIntegrated(need(Some(0.25))?),
            "ridge" => Noise::Ridge(need(None)?),
            "gaussian" => Noise::Gaussian(need(None)?),
            "logistic" => Noise::Logistic(need(None)?),
            "noiseless" => {
                if value.is_some() {
                    return Err(bad("`noiseless` takes no parameter".into()));
                }
                Noise::Noiseless
            }
            other => {
                return Err(bad(format!(
                    "unknown noise model `{other}`; expected one of ridge-integrated, ridge, gaussian, logistic, noiseless"
                )));
            }
        };
        model.checked()
    }
}

/// Parses a decimal number or a fraction `a/b`.
pub fn parse_number(s: &str) -> Option<f64> {
    match s.split_once('/') {
        Some((a, b)) => Some(a.trim().parse::<f64>().ok()? / b.trim().parse::<f64>().ok()?),
        None => s.trim().parse().ok(),
    }
}

/// `f(x) = 1 - x + x ln x` for `x` in `(0, 1]`, accurate near `x = 1` where it vanishes like
/// `(1 - x)^2 / 2`: there it is summed as `sum_{k >= 2} e^k / (k (k - 1))` with `e = 1 - x`.
pub(crate) fn one_minus_x_plus_x_ln_x(x: f64) -> f64 {
    let e = 1.0 - x;
    if e < 0.125 {
        let mut term = e;
        let mut sum = 0.0;
        for k in 2..40 {
            term *= e;
            let t = term / (k * (k - 1)) as f64;
            sum += t;
            if t < sum * 1e-17 {
                break;
            }
        }
        sum
    } else if x == 0.0 {
        // a margin so small that |z| / M underflows: 0 ln 0 is 0, not NaN
        1.0
    } else {
        1.0 - x + x * x.ln()
    }
}

/// `ln(1 / (1 + exp(-x)))`, stable for every `x`.
fn ln_sigmoid(x: f64) -> f64 {
    if x > 0.0 {
        -(-x).exp().ln_1p()
    } else {
        x - x.exp().ln_1p()
    }
}

/// `ln(erfc(t) / 2)`, accurate for large `t` where `erfc` underflows.
fn ln_half_erfc(t: f64) -> f64 {
    if t < 25.0 {
        (0.5 * libm::erfc(t)).ln()
    } else {
        // erfc(t) ~ exp(-t^2) / (t sqrt(pi)) (1 - 1/(2t^2) + 3/(4t^4) - 15/(8t^6))
        let t2 = t * t;
        let series = 1.0 - 1.0 / (2.0 * t2) + 3.0 / (4.0 * t2 * t2) - 15.0 / (8.0 * t2 * t2 * t2);
        -t2 - (t * std::f64::consts::PI.sqrt()).ln() + series.ln() - std::f64::consts::LN_2
    }
}

impl Noise {
    /// `P(u > u' | z)` with `z = <w, u - u'>`.
    pub fn p(&self, z: f64) -> f64 {
        match *self {
            Noise::RidgeIntegrated(m) => {
                if z >= m {
                    1.0
                } else if z <= -m {
                    0.0
                } else if z == 0.0 {
                    0.5
                } else if z > 0.0 {
                    1.0 - 0.5 * one_minus_x_plus_x_ln_x(z / m)
                } else {
                    0.5 * one_minus_x_plus_x_ln_x(-z / m)
                }
            }
            Noise::Ridge(d) => ((z + d) / (2.0 * d)).clamp(0.0, 1.0),
            Noise::Gaussian(s) => 0.5 * libm::erfc(-z / (std::f64::consts::SQRT_2 * s)),
            Noise::Logistic(t) => {
                let x = z / t;
                if x >= 0.0 {
                    1.0 / (1.0 + (-x).exp())
                } else {
                    x.exp() / (1.0 + x.exp())
                }
            }
            Noise::Noiseless => {
                if z > 0.0 {
                    1.0
                } else if z < 0.0 {
                    0.0
                } else {
                    0.5
                }
            }
        }
    }

    /// `ln P(u > u' | z)`, accurate far into the tails; `-inf` exactly where `p` is 0, never NaN
    /// for a non-NaN `z`.
    pub fn ln_p(&self, z: f64) -> f64 {
        match *self {
            Noise::RidgeIntegrated(m) => {
                if z >= m {
                    0.0
                } else if z <= -m {
                    f64::NEG_INFINITY
                } else if z >= 0.0 {
                    self.p(z).ln()
                } else {
                    one_minus_x_plus_x_ln_x(-z / m).ln() - std::f64::consts::LN_2
                }
            }
            Noise::Ridge(_) => self.p(z).ln(),
            Noise::Gaussian(s) => ln_half_erfc(-z / (std::f64::consts::SQRT_2 * s)),
            Noise::Logistic(t) => ln_sigmoid(z / t),
            Noise::Noiseless => self.p(z).ln(),
        }
    }

    /// The margin below which the probability is exactly zero: `p(z) > 0` iff `z > -margin`
    /// (`Some(0.0)` for the noiseless model means `z >= 0`); `None` when `p > 0` everywhere.
    pub fn zero_below(&self) -> Option<f64> {
        match *self {
            Noise::RidgeIntegrated(m) => Some(m),
            Noise::Ridge(d) => Some(d),
            Noise::Noiseless => Some(0.0),
            Noise::Gaussian(_) | Noise::Logistic(_) => None,
        }
    }
}

/// The three answers of a judge who may say "can't tell" (docs/algorithm.md §2).
///
/// A threshold model (`ridge-integrated`, `ridge`) says the judge cannot discriminate two
/// demonstrations whose margin `|z|` is below its threshold `delta` (uniform on `[0, M]`, or fixed).
/// The binary model makes such a judge guess, "better" with probability `z / (2 delta) + 1/2`. The
/// three-answer model adds the honest option: a judge who cannot tell says so with probability `c`
/// (the *abstention propensity*) and guesses otherwise. With `S(z) = P(delta <= z)` (the judge
/// is sure and right), for one threshold draw:
///
/// - `P(better | z) = (1 - c) P(z) + c S(z)`, `P(worse | z) = P(better | -z)`;
/// - `P(can't tell | z) = c P(delta > |z|)`;
///
/// which sum to 1 because `P(z) + P(-z) = 1` and `S(|z|) + P(delta > |z|) = 1`. For
/// `ridge-integrated(M)`, `S(z) = min(1, z / M)` for `z > 0` (0 below) and
/// `P(can't tell | z) = c (1 - |z| / M)` on `|z| < M`, 0 beyond; for `ridge(delta)`, `S(z) =
/// 1{z >= delta}` and `P(can't tell | z) = c 1{|z| < delta}`. `c = 0` is the binary model, under
/// which "can't tell" has probability 0 and carries no information.
impl Noise {
    /// The same model with its parameter replaced by `param` (`noiseless` has none to replace).
    pub fn with_param(self, param: f64) -> Noise {
        match self {
            Noise::RidgeIntegrated(_) => Noise::RidgeIntegrated(param),
            Noise::Ridge(_) => Noise::Ridge(param),
            Noise::Gaussian(_) => Noise::Gaussian(param),
            Noise::Logistic(_) => Noise::Logistic(param),
            Noise::Noiseless => Noise::Noiseless,
        }
    }

    /// Whether the model has a threshold, and so a three-answer extension.
    pub fn has_threshold(&self) -> bool {
        matches!(self, Noise::RidgeIntegrated(_) | Noise::Ridge(_))
    }

    /// `S(z)`: the probability that the threshold is at most `z` (the judge is sure and right).
    fn sure(&self, z: f64) -> f64 {
        match *self {
            Noise::RidgeIntegrated(m) => (z / m).clamp(0.0, 1.0),
            Noise::Ridge(d) => f64::from(u8::from(z >= d)),
            _ => self.p(z),
        }
    }

    /// `P(better | z)` in the three-answer model with abstention propensity `c` in `[0, 1)`
    /// (`c = 0`: the binary [`Noise::p`]).
    pub fn p_better(&self, z: f64, c: f64) -> f64 {
        if c == 0.0 || !self.has_threshold() {
            return self.p(z);
        }
        (1.0 - c) * self.p(z) + c * self.sure(z)
    }

    /// `ln P(better | z)` in the three-answer model, accurate in the lower tail.
    pub fn ln_p_better(&self, z: f64, c: f64) -> f64 {
        if c == 0.0 || !self.has_threshold() {
            return self.ln_p(z);
        }
        if z <= 0.0 {
            // S(z) = 0 here
            (1.0 - c).ln() + self.ln_p(z)
        } else {
            self.p_better(z, c).ln()
        }
    }

    /// `P(can't tell | z)` in the three-answer model with abstention propensity `c`.
    pub fn p_cant_tell(&self, z: f64, c: f64) -> f64 {
        match *self {
            Noise::RidgeIntegrated(m) => c * (1.0 - z.abs() / m).max(0.0),
            Noise::Ridge(d) => c * f64::from(u8::from(z.abs() < d)),
            _ => 0.0,
        }
    }

    /// `ln P(can't tell | z)`; `-inf` where it is 0.
    pub fn ln_p_cant_tell(&self, z: f64, c: f64) -> f64 {
        self.p_cant_tell(z, c).ln()
    }

    /// `P(much better | z) = S(z / k)`: the judge is sure and the margin is at least `k >= 1`
    /// times its threshold (a guess is never "much"); 0 for `z <= 0` and for a model without a
    /// threshold.
    pub fn p_much(&self, z: f64, k: f64) -> f64 {
        if z <= 0.0 || !self.has_threshold() {
            0.0
        } else {
            self.sure(z / k)
        }
    }
}

/// The learner's model of the answers (docs/algorithm.md §2): the three-answer model of a noise
/// model with abstention propensity `cant_tell` (`c`), and a lapse rate `lapse` (`epsilon`, in
/// `[0, 1)`): with probability `epsilon` the judge answers "better" or "worse" at random, 1/2 each,
/// ignoring the demonstrations; otherwise as the noise model says. So
///
/// - `P_eps(better | z) = eps/2 + (1 - eps) P(better | z)`,
///   `P_eps(worse | z) = P_eps(better | -z)`;
/// - `P_eps(can't tell | z) = (1 - eps) P(can't tell | z)`;
///
/// which sum to 1 as the three-answer model's do. With `eps > 0` neither "better" nor "worse" has
/// probability 0 at any margin: a confident mistake no longer rules out every utility under which
/// it is a mistake. A "can't tell" at a margin beyond the threshold still has probability 0 (a
/// lapse never abstains). `eps = 0` is the three-answer model exactly, computed by the same code
/// as without the lapse. This is the learner's model, not the simulated expert's noise.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AnswerModel {
    /// The abstention propensity `c` of the three-answer model, in `[0, 1)`.
    pub cant_tell: f64,
    /// The lapse rate `epsilon`, in `[0, 1)`.
    pub lapse: f64,
    /// The ratio `k >= 1` of graded answers: "much better" says the margin is at least `k` times
    /// the judge's threshold; 0: grades are not read (a graded answer is a plain one).
    pub much: f64,
}

impl AnswerModel {
    /// The model with abstention propensity `cant_tell` and lapse rate `lapse`.
    pub fn new(cant_tell: f64, lapse: f64) -> Self {
        AnswerModel {
            cant_tell,
            lapse,
            much: 0.0,
        }
    }

    /// The same model reading graded answers with ratio `k` (0: not read).
    pub fn with_much(self, k: f64) -> Self {
        AnswerModel { much: k, ..self }
    }

    /// `eps/2 + (1 - eps) p`: a probability of "better" (or "worse") with the lapse mixed in;
    /// `p` itself when `eps = 0`.
    pub fn lapsed(&self, p: f64) -> f64 {
        if self.lapse == 0.0 {
            p
        } else {
            0.5 * self.lapse + (1.0 - self.lapse) * p
        }
    }

    /// `P_eps(better | z)` under `noise` (`noise.p_better(z, c)` when `eps = 0`).
    pub fn p_better(&self, noise: &Noise, z: f64) -> f64 {
        self.lapsed(noise.p_better(z, self.cant_tell))
    }

    /// `ln P_eps(better | z)`; at least `ln(eps/2)` when `eps > 0`, never NaN for a non-NaN `z`.
    pub fn ln_p_better(&self, noise: &Noise, z: f64) -> f64 {
        if self.lapse == 0.0 {
            noise.ln_p_better(z, self.cant_tell)
        } else {
            // eps/2 > 0 bounds the sum away from 0, so the logarithm of the sum is accurate.
            self.p_better(noise, z).ln()
        }
    }

    /// `P_eps(can't tell | z)` under `noise`.
    pub fn p_cant_tell(&self, noise: &Noise, z: f64) -> f64 {
        let p = noise.p_cant_tell(z, self.cant_tell);
        if self.lapse == 0.0 {
            p
        } else {
            (1.0 - self.lapse) * p
        }
    }

    /// `P_eps(much better | z) = eps/4 + (1 - eps) S(z / k)`: a lapse is graded "much" or
    /// "slightly" at random. Meaningful when [`AnswerModel::much`] is positive.
    pub fn p_much_better(&self, noise: &Noise, z: f64) -> f64 {
        let p = noise.p_much(z, self.much);
        if self.lapse == 0.0 {
            p
        } else {
            0.25 * self.lapse + (1.0 - self.lapse) * p
        }
    }

    /// `P_eps(slightly better | z) = eps/4 + (1 - eps) (P(better | z) - S(z / k))`: what is left
    /// of "better" when it is not "much". The two graded answers sum to `P_eps(better | z)`.
    pub fn p_slightly_better(&self, noise: &Noise, z: f64) -> f64 {
        let p = (noise.p_better(z, self.cant_tell) - noise.p_much(z, self.much)).max(0.0);
        if self.lapse == 0.0 {
            p
        } else {
            0.25 * self.lapse + (1.0 - self.lapse) * p
        }
    }

    /// `ln P_eps(much better | z)`; `-inf` where it is 0.
    pub fn ln_p_much_better(&self, noise: &Noise, z: f64) -> f64 {
        self.p_much_better(noise, z).ln()
    }

    /// `ln P_eps(slightly better | z)`, accurate in the lower tail, where it is the three-answer
    /// model's `P(better | z)` (`S = 0` for `z <= 0`).
    pub fn ln_p_slightly_better(&self, noise: &Noise, z: f64) -> f64 {
        if self.lapse == 0.0 && z <= 0.0 {
            noise.ln_p_better(z, self.cant_tell)
        } else {
            self.p_slightly_better(noise, z).ln()
        }
    }

    /// `ln P_eps(can't tell | z)`; `-inf` where it is 0.
    pub fn ln_p_cant_tell(&self, noise: &Noise, z: f64) -> f64 {
        if self.lapse == 0.0 {
            noise.ln_p_cant_tell(z, self.cant_tell)
        } else {
            self.p_cant_tell(noise, z).ln()
        }
    }
}

/// The agent's noise model as written on the command line and in files: `MODEL[:PARAM]`, or
/// `MODEL:learn` for a parameter the learner infers from the judgments.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentNoise {
    /// The model; with `learn`, its parameter is only a placeholder.
    pub noise: Noise,
    /// Whether the parameter is learnt (see [`crate::learner::Settings`]'s `posterior.competence_prior`).
    pub learn: bool,
}

impl FromStr for AgentNoise {
    type Err = Error;

    /// Parses what [`Noise`] parses, and `MODEL:learn` (`noiseless` has nothing to learn).
    fn from_str(s: &str) -> Result<Self> {
        match s.split_once(':') {
            Some((name, p)) if p.trim() == "learn" => {
                let name = name.trim();
                if name == "noiseless" {
                    return Err(Error::Config {
                        name: "noise",
                        message: "`noiseless` has no parameter to learn".into(),
                    });
                }
                let noise: Noise = format!("{name}:1").parse()?;
                Ok(AgentNoise {
                    noise: noise.with_param(DEFAULT_COMPETENCE_PRIOR_MEDIAN),
                    learn: true,
                })
            }
            _ => Ok(AgentNoise {
                noise: s.parse()?,
                learn: false,
            }),
        }
    }
}

impl fmt::Display for AgentNoise {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.learn {
            write!(f, "{}:learn", self.noise.name())
        } else {
            self.noise.fmt(f)
        }
    }
}

/// The default prior range of a learnt noise parameter: log-uniform over `[1/16, 2]`.
pub const DEFAULT_COMPETENCE_PRIOR: [f64; 2] = [0.0625, 2.0];

/// The median of [`DEFAULT_COMPETENCE_PRIOR`], `sqrt(1/16 * 2)`, a learnt model's placeholder
/// parameter.
pub const DEFAULT_COMPETENCE_PRIOR_MEDIAN: f64 = 0.353_553_390_593_273_8;

/// The `lambda` of Lemma 1: `exp(-1/2 - W_{-1}(-(1/2) e^{-1/2}))` (about 3.5129).
pub fn lemma1_lambda() -> f64 {
    let w = lambert_w::lambert_wm1(-0.5 * (-0.5f64).exp());
    (-0.5 - w).exp()
}

/// Lemma 1's constant `L_N(M) = M/(2 lambda) (1 - (1 + ln lambda)/lambda)`, about `M / 19.6433`:
/// the largest gap between `EUS_NL` and `EUS_N` under the `ridge-integrated` model with parameter `M`.
pub fn lemma1_constant(m: f64) -> f64 {
    let lambda = lemma1_lambda();
    m / (2.0 * lambda) * (1.0 - (1.0 + lambda.ln()) / lambda)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn models() -> Vec<Noise> {
        vec![
            Noise::RidgeIntegrated(0.25),
            Noise::RidgeIntegrated(1.0),
            Noise::Ridge(0.1),
            Noise::Gaussian(0.1),
            Noise::Logistic(0.05),
            Noise::Noiseless,
        ]
    }

    #[test]
    fn ridge_integrated_matches_equation_one() {
        let m = 0.5;
        let model = Noise::RidgeIntegrated(m);
        for &z in &[-0.49, -0.3, -0.01, 0.001, 0.2, 0.4999] {
            let direct: f64 = 0.5 + z / (2.0 * m) * (1.0 + (m / f64::abs(z)).ln());
            assert!((model.p(z) - direct).abs() < 1e-12, "z = {z}");
        }
        assert_eq!(model.p(0.0), 0.5);
        assert_eq!(model.p(0.5), 1.0);
        assert_eq!(model.p(0.7), 1.0);
        assert_eq!(model.p(-0.5), 0.0);
        assert_eq!(model.ln_p(-0.5), f64::NEG_INFINITY);
        assert_eq!(model.ln_p(0.5), 0.0);
    }

    #[test]
    fn ridge_integrated_is_the_ridge_averaged_over_its_threshold() {
        // P_N(z) = (1/M) * integral_0^M P_ridge(z | delta) d delta, by the midpoint rule.
        let m = 0.8;
        for &z in &[-0.6, -0.2, 0.05, 0.3, 0.79] {
            let k = 200_000;
            let avg: f64 = (0..k)
                .map(|i| Noise::Ridge((i as f64 + 0.5) / k as f64 * m).p(z))
                .sum::<f64>()
                / k as f64;
            assert!(
                (avg - Noise::RidgeIntegrated(m).p(z)).abs() < 1e-6,
                "z = {z}"
            );
        }
    }

    #[test]
    fn ln_p_is_accurate_in_the_tails() {
        let ri = Noise::RidgeIntegrated(1.0);
        // Near z = -M, p ~ (1 - x)^2 / 4 with x = |z|/M.
        let e = 1e-6;
        let want = (e * e / 4.0f64).ln();
        assert!((ri.ln_p(-(1.0 - e)) - want).abs() < 1e-5);
        assert!(ri.ln_p(-(1.0 - 1e-12)).is_finite());
        // Gaussian and logistic far tails: finite and matching asymptotics.
        let g = Noise::Gaussian(0.1);
        let t: f64 = 40.0 / std::f64::consts::SQRT_2;
        let asym = -t * t - (t * std::f64::consts::PI.sqrt()).ln() - std::f64::consts::LN_2;
        assert!((g.ln_p(-4.0) - asym).abs() < 1e-3);
        assert!(g.ln_p(-100.0).is_finite());
        let l = Noise::Logistic(0.05);
        assert!((l.ln_p(-50.0) - (-1000.0)).abs() < 1e-9);
        // Continuity of the gaussian across the branch at t = 25.
        let s = std::f64::consts::SQRT_2 * 0.1;
        assert!((g.ln_p(-25.0 * s * (1.0 - 1e-9)) - g.ln_p(-25.0 * s * (1.0 + 1e-9))).abs() < 1e-5);
    }

    #[test]
    fn parses_cli_names() {
        assert_eq!(
            "ridge-integrated:0.25".parse::<Noise>().unwrap(),
            Noise::RidgeIntegrated(0.25)
        );
        assert_eq!(
            "ridge-integrated:1/4".parse::<Noise>().unwrap(),
            Noise::RidgeIntegrated(0.25)
        );
        assert_eq!("ridge:0.1".parse::<Noise>().unwrap(), Noise::Ridge(0.1));
        assert_eq!(
            "gaussian:0.1".parse::<Noise>().unwrap(),
            Noise::Gaussian(0.1)
        );
        assert_eq!(
            "logistic:0.05".parse::<Noise>().unwrap(),
            Noise::Logistic(0.05)
        );
        assert_eq!("noiseless".parse::<Noise>().unwrap(), Noise::Noiseless);
        for bad in [
            "ridge",
            "ridge:-1",
            "ridge:nan",
            "gauss:1",
            "noiseless:1",
            "logistic:abc",
            "ridge:0",
        ] {
            assert!(bad.parse::<Noise>().is_err(), "{bad}");
        }
        for m in models() {
            assert_eq!(m.to_string().parse::<Noise>().unwrap(), m);
        }
    }

    #[test]
    fn lemma1_constant_is_m_over_19_6433_and_the_max_of_z_times_one_minus_p() {
        let lambda = lemma1_lambda();
        assert!(
            (1.0 / lambda - 0.2847).abs() < 1e-4,
            "maximiser z = M/lambda = {}",
            1.0 / lambda
        );
        for &m in &[0.25, 0.5, 1.0, 3.0] {
            let l = lemma1_constant(m);
            assert!((l - m / 19.6433).abs() < 1e-5 * m, "L_N({m}) = {l}");
            let model = Noise::RidgeIntegrated(m);
            let k = 100_000;
            let max = (1..k)
                .map(|i| {
                    let z = m * i as f64 / k as f64;
                    z * (1.0 - model.p(z))
                })
                .fold(0.0, f64::max);
            assert!(
                (max - l).abs() < 1e-8 * m.max(1.0),
                "grid max {max} vs L_N {l}"
            );
        }
    }

    #[test]
    fn agent_noise_parses_learn() {
        let a: AgentNoise = "ridge-integrated:learn".parse().unwrap();
        assert!(a.learn);
        assert_eq!(a.noise.name(), "ridge-integrated");
        assert_eq!(a.to_string(), "ridge-integrated:learn");
        let b: AgentNoise = "logistic:0.05".parse().unwrap();
        assert_eq!(
            b,
            AgentNoise {
                noise: Noise::Logistic(0.05),
                learn: false
            }
        );
        assert!("noiseless:learn".parse::<AgentNoise>().is_err());
        assert!("gauss:learn".parse::<AgentNoise>().is_err());
        assert!(
            (DEFAULT_COMPETENCE_PRIOR_MEDIAN
                - (DEFAULT_COMPETENCE_PRIOR[0] * DEFAULT_COMPETENCE_PRIOR[1]).sqrt())
            .abs()
                < 1e-15
        );
    }

    #[test]
    fn three_answer_ridge_integrated_in_closed_form() {
        let (m, c) = (0.5, 0.4);
        let n = Noise::RidgeIntegrated(m);
        for &z in &[0.01, 0.2, 0.45] {
            let binary = 0.5 + z / (2.0 * m) * (1.0 + (m / z).ln());
            assert!((n.p_better(z, c) - ((1.0 - c) * binary + c * z / m)).abs() < 1e-12);
            assert!((n.p_better(-z, c) - (1.0 - c) * (1.0 - binary)).abs() < 1e-12);
            assert!((n.p_cant_tell(z, c) - c * (1.0 - z / m)).abs() < 1e-12);
        }
        assert_eq!(n.p_cant_tell(0.6, c), 0.0);
        assert_eq!(n.ln_p_cant_tell(-0.6, c), f64::NEG_INFINITY);
        assert_eq!(n.p_better(0.7, c), 1.0);
        assert_eq!(n.p_better(-0.7, c), 0.0);
        // c = 0 is the binary model
        assert_eq!(n.p_better(0.2, 0.0), n.p(0.2));
        assert_eq!(n.p_cant_tell(0.2, 0.0), 0.0);
    }

    #[test]
    fn three_answer_model_is_the_threshold_mechanism_averaged() {
        // Monte Carlo over delta ~ U[0, M] by the midpoint rule: below the threshold the judge
        // abstains with probability c, else guesses with the ridge's ramp.
        let (m, c) = (0.8, 0.3);
        for &z in &[-0.5f64, -0.1, 0.05, 0.4, 0.79] {
            let k = 200_000;
            let (mut better, mut cant) = (0.0, 0.0);
            for i in 0..k {
                let d = (i as f64 + 0.5) / k as f64 * m;
                if z.abs() >= d {
                    better += f64::from(u8::from(z > 0.0));
                } else {
                    cant += c;
                    better += (1.0 - c) * (z / (2.0 * d) + 0.5);
                }
            }
            let n = Noise::RidgeIntegrated(m);
            assert!(
                (better / k as f64 - n.p_better(z, c)).abs() < 1e-5,
                "z = {z}"
            );
            assert!(
                (cant / k as f64 - n.p_cant_tell(z, c)).abs() < 1e-5,
                "z = {z}"
            );
        }
    }

    proptest! {
        #[test]
        fn symmetric_monotone_and_consistent(z in -3.0f64..3.0, dz in 0.0f64..0.5, i in 0usize..6) {
            let m = models()[i];
            let p = m.p(z);
            prop_assert!((0.0..=1.0).contains(&p));
            prop_assert!((p + m.p(-z) - 1.0).abs() < 1e-12);
            prop_assert!(m.p(z + dz) >= p - 1e-15);
            let lp = m.ln_p(z);
            prop_assert!(!lp.is_nan());
            prop_assert!(lp <= 0.0);
            if p > 1e-300 {
                prop_assert!((lp - p.ln()).abs() < 1e-9 * (1.0 + p.ln().abs()), "{} vs {}", lp, p.ln());
            }
            if p == 0.0 { prop_assert_eq!(lp, f64::NEG_INFINITY); }
            prop_assert_eq!(m.p(0.0), 0.5);
            // zero_below agrees with where p vanishes
            match m.zero_below() {
                Some(margin) => prop_assert_eq!(p > 0.0, z > -margin || (margin == 0.0 && z >= 0.0)),
                None => prop_assert!(lp.is_finite()),
            }
        }
    }

    proptest! {
        #[test]
        fn three_answers_sum_to_one(z in -3.0f64..3.0, c in 0.0f64..0.999, m in 0.01f64..3.0, ridge in proptest::bool::ANY) {
            let n = if ridge { Noise::Ridge(m) } else { Noise::RidgeIntegrated(m) };
            let (b, w, t) = (n.p_better(z, c), n.p_better(-z, c), n.p_cant_tell(z, c));
            for p in [b, w, t] {
                prop_assert!((0.0..=1.0).contains(&p));
            }
            prop_assert!((b + w + t - 1.0).abs() < 1e-12, "{} + {} + {}", b, w, t);
            // better grows with z, can't tell peaks at z = 0
            prop_assert!(n.p_better(z + 0.01, c) >= b - 1e-15);
            prop_assert!(n.p_cant_tell(0.0, c) >= t);
            prop_assert_eq!(n.p_cant_tell(z, c), n.p_cant_tell(-z, c));
            let lb = n.ln_p_better(z, c);
            prop_assert!(!lb.is_nan());
            if b > 1e-300 {
                prop_assert!((lb - b.ln()).abs() < 1e-9 * (1.0 + b.ln().abs()));
            } else {
                prop_assert!(b == 0.0 || lb < -600.0);
            }
        }
    }

    proptest! {
        #[test]
        fn lapsed_answers_sum_to_one_and_none_is_impossible(
            z in -3.0f64..3.0, c in 0.0f64..0.999, eps in 0.0f64..0.999, i in 0usize..6,
        ) {
            let n = models()[i];
            // the three-answer model needs a threshold; the others have c = 0
            let c = if n.has_threshold() { c } else { 0.0 };
            let a = AnswerModel::new(c, eps);
            let (b, w, t) = (a.p_better(&n, z), a.p_better(&n, -z), a.p_cant_tell(&n, z));
            for p in [b, w, t] {
                prop_assert!((0.0..=1.0).contains(&p));
            }
            prop_assert!((b + w + t - 1.0).abs() < 1e-12, "{} + {} + {}", b, w, t);
            prop_assert!(b >= eps / 2.0 && w >= eps / 2.0);
            prop_assert!((b - (eps / 2.0 + (1.0 - eps) * n.p_better(z, c))).abs() < 1e-15);
            prop_assert!((t - (1.0 - eps) * n.p_cant_tell(z, c)).abs() < 1e-15);
            let (lb, lt) = (a.ln_p_better(&n, z), a.ln_p_cant_tell(&n, z));
            prop_assert!(!lb.is_nan() && !lt.is_nan());
            if eps > 0.0 {
                prop_assert!(lb >= (eps / 2.0).ln() - 1e-12);
                prop_assert!((lb - b.ln()).abs() < 1e-12);
            }
            if t > 0.0 {
                prop_assert!((lt - t.ln()).abs() < 1e-12);
            } else {
                prop_assert_eq!(lt, f64::NEG_INFINITY);
            }
        }
    }

    proptest! {
        #[test]
        fn graded_answers_split_better_and_the_five_sum_to_one(
            z in -3.0f64..3.0, c in 0.0f64..0.999, eps in 0.0f64..0.999, k in 1.0f64..6.0,
            m in 0.01f64..3.0, ridge in proptest::bool::ANY,
        ) {
            let n = if ridge { Noise::Ridge(m) } else { Noise::RidgeIntegrated(m) };
            let a = AnswerModel::new(c, eps).with_much(k);
            let (mb, sb) = (a.p_much_better(&n, z), a.p_slightly_better(&n, z));
            let (mw, sw) = (a.p_much_better(&n, -z), a.p_slightly_better(&n, -z));
            for p in [mb, sb, mw, sw] {
                prop_assert!((0.0..=1.0).contains(&p));
            }
            // "much" and "slightly" are the two halves of "better"
            prop_assert!((mb + sb - a.p_better(&n, z)).abs() < 1e-12);
            prop_assert!((mb + sb + mw + sw + a.p_cant_tell(&n, z) - 1.0).abs() < 1e-12);
            // a guess is never "much": without a lapse, "much better" needs z > 0, and z >= k M
            // makes it certain among the sure answers
            if eps == 0.0 {
                prop_assert_eq!(mb > 0.0, z > 0.0 && (!ridge || z >= k * m));
                if z >= k * m {
                    prop_assert_eq!(mb, 1.0);
                }
            }
            // "much" grows with the margin
            prop_assert!(a.p_much_better(&n, z + 0.01) >= mb);
            for (p, lp) in [(mb, a.ln_p_much_better(&n, z)), (sb, a.ln_p_slightly_better(&n, z))] {
                prop_assert!(!lp.is_nan());
                if p > 1e-300 {
                    prop_assert!((lp - p.ln()).abs() < 1e-9 * (1.0 + p.ln().abs()), "{} vs {}", lp, p.ln());
                } else {
                    prop_assert!(p == 0.0 || lp < -600.0);
                }
            }
        }
    }

    #[test]
    fn much_better_under_ridge_integrated_is_the_chance_that_the_threshold_is_below_z_over_k() {
        // delta ~ U[0, M]: P(k delta <= z) = z / (k M) below k M; by hand at M = 1/4, k = 2
        let n = Noise::RidgeIntegrated(0.25);
        let a = AnswerModel::new(0.5, 0.0).with_much(2.0);
        assert!((a.p_much_better(&n, 0.1) - 0.2).abs() < 1e-15);
        assert_eq!(a.p_much_better(&n, 0.5), 1.0);
        assert_eq!(a.p_much_better(&n, -0.1), 0.0);
        // "slightly better" at z = 0.1: (1 - c) P(0.1) + c S(0.1) - 0.2, S(0.1) = 0.4
        let x: f64 = 0.4;
        let p = 1.0 - (1.0 - x + x * x.ln()) / 2.0;
        let want = 0.5 * p + 0.5 * 0.4 - 0.2;
        assert!((a.p_slightly_better(&n, 0.1) - want).abs() < 1e-15);
        // a model without a threshold has no "much"
        assert_eq!(Noise::Gaussian(0.3).p_much(1.0, 1.0), 0.0);
    }

    proptest! {
        #[test]
        fn no_lapse_is_the_three_answer_model_bit_for_bit(
            z in -3.0f64..3.0, c in 0.0f64..0.999, i in 0usize..6,
        ) {
            let n = models()[i];
            let a = AnswerModel::new(c, 0.0);
            prop_assert_eq!(a.p_better(&n, z).to_bits(), n.p_better(z, c).to_bits());
            prop_assert_eq!(a.ln_p_better(&n, z).to_bits(), n.ln_p_better(z, c).to_bits());
            prop_assert_eq!(a.p_cant_tell(&n, z).to_bits(), n.p_cant_tell(z, c).to_bits());
            prop_assert_eq!(a.ln_p_cant_tell(&n, z).to_bits(), n.ln_p_cant_tell(z, c).to_bits());
            prop_assert_eq!(a.lapsed(n.p(z)).to_bits(), n.p(z).to_bits());
        }
    }

    #[test]
    fn a_lapse_leaves_room_for_a_clear_mistake() {
        let n = Noise::RidgeIntegrated(0.25);
        let a = AnswerModel::new(0.5, 0.1);
        // a "worse" at a margin above M: impossible without the lapse, eps/2 with it
        assert_eq!(n.p_better(-0.6, 0.5), 0.0);
        assert_eq!(a.p_better(&n, -0.6), 0.05);
        assert!((a.p_better(&n, 0.6) - 0.95).abs() < 1e-15);
        assert_eq!(a.p_cant_tell(&n, 0.6), 0.0);
        assert!((a.ln_p_better(&n, -0.6) - 0.05f64.ln()).abs() < 1e-15);
    }
}
