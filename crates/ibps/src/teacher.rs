//! Simulated teachers: the fallible experts of simulation studies, as serialisable settings.
//!
//! [`TeacherSpec::Noisy`] is the simulated expert (docs/algorithm.md §6): `w*` and a noise model
//! (`M_E` for `ridge-integrated`). The others are the "irrational" teachers of B-Pref (Lee et al.,
//! NeurIPS 2021 Datasets and Benchmarks), in the field's vocabulary, each on top of a noise model
//! where that makes sense. With `z = <w*, u_new - u_best>`:
//!
//! | kind | parameters | answer |
//! | --- | --- | --- |
//! | `noisy` | `noise` | "better" with probability `P_E(z)` |
//! | `flip` ("mistake") | `epsilon`, `noise` | as `noisy`, then flipped with probability `epsilon` |
//! | `myopic` | `gamma`, `noise` | as `noisy`, on the utility that weights step `h` of an `H`-step trajectory by `gamma^(H-1-h)` (recent steps count more) |
//! | `abstain` ("equal" / "skip") | `equal`, `skip`, `noise` | "can't tell" when `|z| < equal`, or when both `<w*, u>` are below `skip` (both bad: the paper's "disinterest"); otherwise as `noisy` |
//! | `rational` (Boltzmann) | `beta` | "better" with probability `1 / (1 + exp(-beta z))` (temperature `1 / beta`) |
//!
//! The myopic utility of a trajectory `s_0 ... s_{H-1}` is the weighted mean
//! `sum_h gamma^(H-1-h) r(s_h) / sum_h gamma^(H-1-h)` with `r(s) = <w*, phi(s)>`; with the
//! project's L1-normalised features `<w*, u>` is the same kind of mean (weights `gamma^h`), so the
//! two live on one scale and share noise models. Margins `z` of L1-normalised trajectories are
//! small (at most 2 in absolute value, often below 0.1), so a `rational` teacher needs a large
//! `beta` (tens) to be competent.
//!
//! In a sweep file: `teacher = { kind = "flip", epsilon = 0.1, noise = { model =
//! "ridge-integrated", param = 0.25 } }`; `noise` may be left out (`ridge-integrated`, 0.25).

use rand::RngExt;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::expert::{Expert, Shown, SimulatedExpert, Verdict};
use crate::mdp::Mdp;
use crate::noise::Noise;
use crate::rng::Rng64;
use crate::sphere::dot;

/// A kind of simulated teacher.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum TeacherSpec {
    /// Answers "better" with probability `P_E(<w*, u - u_best>)`.
    Noisy {
        /// The expert's noise model.
        noise: Noise,
    },
    /// Answers as `noisy`, then makes a mistake (flips the answer) with probability `epsilon`.
    Flip {
        /// Probability of flipping, in `[0, 1]`.
        epsilon: f64,
        /// The noise model of the answer before the flip.
        #[serde(default)]
        noise: Noise,
    },
    /// Discounts the early part of each trajectory: step `h` of `H` weighs `gamma^(H-1-h)`.
    Myopic {
        /// Myopia discount in `(0, 1]` (1: not myopic).
        gamma: f64,
        /// The noise model applied to the myopic margin.
        #[serde(default)]
        noise: Noise,
    },
    /// Says "can't tell" when the two are nearly equally good, or both bad.
    Abstain {
        /// Abstains when `|<w*, u - u_best>| < equal` (`>= 0`).
        equal: f64,
        /// Abstains when both `<w*, u>` and `<w*, u_best>` are below `skip` (none: never).
        #[serde(default)]
        skip: Option<f64>,
        /// The noise model of the answers it does give.
        #[serde(default)]
        noise: Noise,
    },
    /// Boltzmann-rational: "better" with probability `1 / (1 + exp(-beta z))`.
    Rational {
        /// Rationality `beta > 0` (temperature `1 / beta`).
        beta: f64,
    },
}

impl Default for TeacherSpec {
    fn default() -> Self {
        TeacherSpec::Noisy {
            noise: Noise::RidgeIntegrated(0.25),
        }
    }
}

impl TeacherSpec {
    /// The kebab-case kind.
    pub fn name(&self) -> &'static str {
        match self {
            TeacherSpec::Noisy { .. } => "noisy",
            TeacherSpec::Flip { .. } => "flip",
            TeacherSpec::Myopic { .. } => "myopic",
            TeacherSpec::Abstain { .. } => "abstain",
            TeacherSpec::Rational { .. } => "rational",
        }
    }

    /// Whether the teacher ever says "can't tell" (only `abstain` does).
    pub fn abstains(&self) -> bool {
        matches!(self, TeacherSpec::Abstain { .. })
    }

    /// The noise model the teacher answers with (before flips and abstentions).
    pub fn noise(&self) -> Noise {
        match *self {
            TeacherSpec::Noisy { noise }
            | TeacherSpec::Flip { noise, .. }
            | TeacherSpec::Myopic { noise, .. }
            | TeacherSpec::Abstain { noise, .. } => noise,
            TeacherSpec::Rational { beta } => Noise::Logistic(1.0 / beta),
        }
    }

    /// Checks every parameter.
    ///
    /// # Errors
    /// [`Error::Config`] naming the first parameter out of range, or the noise model's error.
    pub fn validate(&self) -> Result<()> {
        let bad = |name, message: String| Err(Error::Config { name, message });
        match *self {
            TeacherSpec::Flip { epsilon, .. } if !(0.0..=1.0).contains(&epsilon) => {
                return bad("epsilon", format!("must lie in [0, 1], got {epsilon}"));
            }
            TeacherSpec::Myopic { gamma, .. } if !(gamma > 0.0 && gamma <= 1.0) => {
                return bad("gamma", format!("must lie in (0, 1], got {gamma}"));
            }
            TeacherSpec::Abstain { equal, .. } if !(equal >= 0.0 && equal.is_finite()) => {
                return bad("equal", format!("must be finite and >= 0, got {equal}"));
            }
            TeacherSpec::Abstain { skip: Some(s), .. } if !s.is_finite() => {
                return bad("skip", format!("must be finite, got {s}"));
            }
            TeacherSpec::Rational { beta } if !(beta > 0.0 && beta.is_finite()) => {
                return bad("beta", format!("must be finite and > 0, got {beta}"));
            }
            _ => {}
        }
        self.noise().checked().map(|_| ())
    }

    /// The teacher for true utility `w_star`, drawing from `rng`. The myopic teacher reads the
    /// state utility `r(s) = w*[s]` (one-hot features, as in both of the paper's worlds); use
    /// [`TeacherSpec::build_for`] for other feature maps.
    ///
    /// # Errors
    /// [`TeacherSpec::validate`]'s errors; errors of [`SimulatedExpert::new`].
    pub fn build(&self, w_star: &[f64], rng: Rng64) -> Result<Box<dyn Expert + Send>> {
        match *self {
            TeacherSpec::Noisy { noise } => Ok(Box::new(SimulatedExpert::new(w_star, noise, rng)?)),
            _ => {
                let w = crate::sphere::unit(w_star, w_star.len(), "w_star")?;
                Ok(Box::new(FallibleExpert::new(*self, w.clone(), w, rng)?))
            }
        }
    }

    /// As [`TeacherSpec::build`], with the myopic teacher's state utilities `r(s) = <w*, phi(s)>`
    /// taken from `mdp`'s features.
    ///
    /// # Errors
    /// As [`TeacherSpec::build`]; [`Error::Dimension`] when `w_star` does not fit `mdp`.
    pub fn build_for(
        &self,
        mdp: &Mdp,
        w_star: &[f64],
        rng: Rng64,
    ) -> Result<Box<dyn Expert + Send>> {
        match *self {
            TeacherSpec::Noisy { .. } => self.build(w_star, rng),
            _ => {
                let w = crate::sphere::unit(w_star, mdp.dim(), "w_star")?;
                let r = mdp.reward(&w)?;
                Ok(Box::new(FallibleExpert::new(*self, w, r, rng)?))
            }
        }
    }
}

/// A simulated expert for the teachers other than [`TeacherSpec::Noisy`].
#[derive(Debug, Clone)]
pub struct FallibleExpert {
    teacher: TeacherSpec,
    w_star: Vec<f64>,
    state_utility: Vec<f64>,
    noise: Noise,
    rng: Rng64,
}

impl FallibleExpert {
    /// A teacher of kind `teacher` with unit utility `w_star`, state utilities `state_utility`
    /// (`r(s) = <w*, phi(s)>`, read by the myopic teacher) and its own random stream.
    ///
    /// # Errors
    /// [`TeacherSpec::validate`]'s errors.
    pub fn new(
        teacher: TeacherSpec,
        w_star: Vec<f64>,
        state_utility: Vec<f64>,
        rng: Rng64,
    ) -> Result<Self> {
        teacher.validate()?;
        Ok(FallibleExpert {
            noise: teacher.noise(),
            teacher,
            w_star,
            state_utility,
            rng,
        })
    }

    /// The myopic utility of a demonstration; `<w*, u>` when its states are unknown or out of
    /// range of the state utilities.
    fn myopic_utility(&self, shown: Shown<'_>, gamma: f64) -> f64 {
        let r = &self.state_utility;
        if shown.states.is_empty() || shown.states.iter().any(|&s| s >= r.len()) {
            return dot(&self.w_star, shown.u);
        }
        // weights gamma^(H-1-h): walk the trajectory backwards from weight 1
        let (mut g, mut total, mut mass) = (1.0, 0.0, 0.0);
        for &s in shown.states.iter().rev() {
            total += g * r[s];
            mass += g;
            g *= gamma;
        }
        total / mass
    }

    fn answer(&mut self, z: f64) -> Verdict {
        SimulatedExpert::answer(&self.noise, z, &mut self.rng)
    }
}

impl Expert for FallibleExpert {
    fn judge(&mut self, new: Shown<'_>, best: Shown<'_>) -> Verdict {
        let (a, b) = (dot(&self.w_star, new.u), dot(&self.w_star, best.u));
        match self.teacher {
            TeacherSpec::Noisy { .. } | TeacherSpec::Rational { .. } => self.answer(a - b),
            TeacherSpec::Flip { epsilon, .. } => {
                let v = self.answer(a - b);
                if self.rng.random::<f64>() < epsilon {
                    match v {
                        Verdict::Better => Verdict::Worse,
                        Verdict::Worse => Verdict::Better,
                        Verdict::CantTell => Verdict::CantTell,
                    }
                } else {
                    v
                }
            }
            TeacherSpec::Myopic { gamma, .. } => {
                let z = self.myopic_utility(new, gamma) - self.myopic_utility(best, gamma);
                self.answer(z)
            }
            TeacherSpec::Abstain { equal, skip, .. } => {
                let both_bad = skip.is_some_and(|t| a < t && b < t);
                if (a - b).abs() < equal || both_bad {
                    Verdict::CantTell
                } else {
                    self.answer(a - b)
                }
            }
        }
    }

    fn true_utility(&self) -> Option<&[f64]> {
        Some(&self.w_star)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::stream;

    fn shown<'a>(states: &'a [usize], u: &'a [f64]) -> Shown<'a> {
        Shown { states, u }
    }

    /// Draws `n` verdicts of `teacher` on the same pair and counts them.
    fn counts(
        teacher: TeacherSpec,
        w: &[f64],
        new: Shown<'_>,
        best: Shown<'_>,
        n: usize,
    ) -> [usize; 3] {
        let mut e = teacher
            .build(w, stream(11, &[teacher.name().len() as u64]))
            .unwrap();
        let mut c = [0; 3];
        for _ in 0..n {
            c[match e.judge(new, best) {
                Verdict::Better => 0,
                Verdict::Worse => 1,
                Verdict::CantTell => 2,
            }] += 1;
        }
        c
    }

    #[test]
    fn teachers_parse_from_sweep_style_settings() {
        let t: TeacherSpec = serde_json::from_str(
            r#"{"kind": "flip", "epsilon": 0.1, "noise": {"model": "ridge-integrated", "param": 0.25}}"#,
        )
        .unwrap();
        assert_eq!(
            t,
            TeacherSpec::Flip {
                epsilon: 0.1,
                noise: Noise::RidgeIntegrated(0.25)
            }
        );
        let t: TeacherSpec = serde_json::from_str(r#"{"kind": "abstain", "equal": 0.02}"#).unwrap();
        assert_eq!(
            t,
            TeacherSpec::Abstain {
                equal: 0.02,
                skip: None,
                noise: Noise::default()
            }
        );
        let t: TeacherSpec = serde_json::from_str(r#"{"kind": "rational", "beta": 20}"#).unwrap();
        assert_eq!(t.noise(), Noise::Logistic(0.05));
        for t in [
            TeacherSpec::default(),
            TeacherSpec::Myopic {
                gamma: 0.9,
                noise: Noise::Noiseless,
            },
            TeacherSpec::Abstain {
                equal: 0.0,
                skip: Some(0.1),
                noise: Noise::Gaussian(0.1),
            },
        ] {
            let back: TeacherSpec =
                serde_json::from_str(&serde_json::to_string(&t).unwrap()).unwrap();
            assert_eq!(back, t);
        }
        assert!(
            serde_json::from_str::<TeacherSpec>(r#"{"kind": "flip", "epsilon": 0.1, "eps": 1}"#)
                .is_err()
        );
        assert!(
            TeacherSpec::Flip {
                epsilon: 1.5,
                noise: Noise::Noiseless
            }
            .validate()
            .is_err()
        );
        assert!(
            TeacherSpec::Myopic {
                gamma: 0.0,
                noise: Noise::Noiseless
            }
            .validate()
            .is_err()
        );
        assert!(TeacherSpec::Rational { beta: -1.0 }.validate().is_err());
    }

    /// On a clear comparison (`z = 1 >= M`) the noise model always says "better", so every
    /// "worse" is a flip. With 20,000 draws the flip rate's standard deviation is about 0.002;
    /// the tolerance 0.015 is seven of them.
    #[test]
    fn flip_rate_is_close_to_epsilon_on_clear_comparisons() {
        let w = [1.0, 0.0];
        let (good, bad) = ([1.0, 0.0], [0.0, 1.0]);
        for epsilon in [0.0, 0.1, 0.3] {
            let t = TeacherSpec::Flip {
                epsilon,
                noise: Noise::RidgeIntegrated(0.5),
            };
            let n = 20_000;
            let c = counts(t, &w, shown(&[], &good), shown(&[], &bad), n);
            let rate = c[1] as f64 / n as f64;
            assert!(
                (rate - epsilon).abs() < 0.015,
                "epsilon {epsilon}: rate {rate}"
            );
            assert_eq!(c[2], 0);
        }
    }

    #[test]
    fn myopic_teacher_prefers_the_trajectory_that_ends_well() {
        // state 0 is good, state 1 bad; A starts well and ends badly, B the reverse
        let w = [1.0, 0.0];
        let a: Vec<usize> = [vec![0; 5], vec![1; 15]].concat();
        let b: Vec<usize> = [vec![1; 15], vec![0; 5]].concat();
        let mdp = Mdp::new(
            2,
            1,
            &[vec![vec![(0, 1.0)]], vec![vec![(1, 1.0)]]],
            &[(0, 1.0)],
        )
        .unwrap();
        let (ua, ub) = (
            mdp.trajectory_features(&a, 0.95, true).unwrap(),
            mdp.trajectory_features(&b, 0.95, true).unwrap(),
        );
        assert!(
            dot(&w, &ua) > dot(&w, &ub),
            "the discounted utility prefers A"
        );
        let myopic = TeacherSpec::Myopic {
            gamma: 0.8,
            noise: Noise::Noiseless,
        };
        for build in [
            myopic.build(&w, stream(1, &[])).unwrap(),
            myopic.build_for(&mdp, &w, stream(1, &[])).unwrap(),
        ] {
            let mut e = build;
            assert_eq!(e.judge(shown(&b, &ub), shown(&a, &ua)), Verdict::Better);
            assert_eq!(e.judge(shown(&a, &ua), shown(&b, &ub)), Verdict::Worse);
        }
        // gamma = 1 weighs every step alike: A and B visit the same states, a tie (answered at random)
        let flat = TeacherSpec::Myopic {
            gamma: 1.0,
            noise: Noise::Noiseless,
        };
        let c = counts(flat, &w, shown(&b, &ub), shown(&a, &ua), 2000);
        assert!(c[0] > 800 && c[1] > 800, "{c:?}");
        // the plain noisy teacher prefers A
        let mut noisy = TeacherSpec::Noisy {
            noise: Noise::Noiseless,
        }
        .build(&w, stream(1, &[]))
        .unwrap();
        assert_eq!(noisy.judge(shown(&b, &ub), shown(&a, &ua)), Verdict::Worse);
    }

    #[test]
    fn abstain_teacher_abstains_in_the_window_and_answers_outside_it() {
        let w = [1.0, 0.0];
        let t = TeacherSpec::Abstain {
            equal: 0.05,
            skip: Some(0.2),
            noise: Noise::Noiseless,
        };
        let n = 200;
        let at = |x: f64| [x, 1.0 - x];
        // nearly equal: z = 0.03 < 0.05
        let c = counts(t, &w, shown(&[], &at(0.63)), shown(&[], &at(0.6)), n);
        assert_eq!(c, [0, 0, n]);
        // both bad: utilities 0.15 and 0.0, below skip = 0.2, though z = 0.15 is clear
        let c = counts(t, &w, shown(&[], &at(0.15)), shown(&[], &at(0.0)), n);
        assert_eq!(c, [0, 0, n]);
        // clear and not both bad: answers, correctly (noiseless)
        let c = counts(t, &w, shown(&[], &at(0.5)), shown(&[], &at(0.1)), n);
        assert_eq!(c, [n, 0, 0]);
        let c = counts(t, &w, shown(&[], &at(0.1)), shown(&[], &at(0.5)), n);
        assert_eq!(c, [0, n, 0]);
    }

    /// The rational teacher says "better" at rate `1 / (1 + exp(-beta z))`: with 20,000 draws
    /// the rate's standard deviation is at most 0.0035; the tolerance 0.02 is over five of them.
    #[test]
    fn rational_teacher_answers_at_the_boltzmann_rate() {
        let w = [1.0, 0.0];
        let (u, u2) = ([0.55, 0.45], [0.5, 0.5]); // z = 0.05
        for beta in [1.0, 20.0, 100.0] {
            let n = 20_000;
            let c = counts(
                TeacherSpec::Rational { beta },
                &w,
                shown(&[], &u),
                shown(&[], &u2),
                n,
            );
            let expected = 1.0 / (1.0 + (-beta * 0.05f64).exp());
            let rate = c[0] as f64 / n as f64;
            assert!(
                (rate - expected).abs() < 0.02,
                "beta {beta}: {rate} vs {expected}"
            );
        }
    }

    #[test]
    fn teachers_are_deterministic_given_their_stream() {
        let w = [0.6, 0.8];
        let (u, u2) = ([0.5, 0.5], [0.55, 0.45]);
        for t in [
            TeacherSpec::Flip {
                epsilon: 0.2,
                noise: Noise::RidgeIntegrated(0.5),
            },
            TeacherSpec::Rational { beta: 10.0 },
        ] {
            let run = || {
                let mut e = t.build(&w, stream(5, &[])).unwrap();
                (0..50)
                    .map(|_| e.judge(shown(&[], &u), shown(&[], &u2)))
                    .collect::<Vec<_>>()
            };
            assert_eq!(run(), run());
        }
    }
}
