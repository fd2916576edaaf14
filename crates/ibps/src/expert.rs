//! The expert who judges demonstrations: a trait, so that a simulation, a person at a web page
//! and a robot's remote client share one learner.

use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use crate::noise::Noise;
use crate::rng::Rng64;
use crate::sphere::dot;

/// The expert's answer to "is the new demonstration better than the best so far?".
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// The new demonstration is better: it becomes the best so far.
    Better,
    /// The new demonstration is worse.
    Worse,
    /// The expert cannot tell: recorded, adds no preference.
    CantTell,
}

impl std::str::FromStr for Verdict {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "better" => Ok(Verdict::Better),
            "worse" => Ok(Verdict::Worse),
            "cant_tell" | "cant-tell" => Ok(Verdict::CantTell),
            other => Err(format!(
                "unknown verdict `{other}`; expected better, worse or cant_tell"
            )),
        }
    }
}

/// How much better (or worse) a "better" (or "worse") verdict says the new demonstration is: a
/// graded answer (docs/algorithm.md §2, "Graded answers"). The learner reads it only when
/// [`crate::PosteriorConfig::much`] is positive; otherwise a graded verdict is the plain one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Grade {
    /// "Much better" / "much worse".
    Much,
    /// "Slightly better" / "slightly worse".
    Slightly,
}

/// The answer to a choice among several demonstrations: which of the best so far and the new
/// ones shown with it is best (docs/algorithm.md §11).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Choice {
    /// The best so far stays the best: every new demonstration is worse.
    Kept,
    /// The new demonstration of this index (0-based, in the order shown) is the best.
    New(usize),
    /// The expert cannot tell which is best.
    CantTell,
}

impl Choice {
    /// The choice as a verdict on a single new demonstration: `New(0)` is "better", `Kept`
    /// "worse" (a choice between the best so far and one new demonstration is a pairwise
    /// verdict).
    pub fn of_verdict(v: Verdict) -> Choice {
        match v {
            Verdict::Better => Choice::New(0),
            Verdict::Worse => Choice::Kept,
            Verdict::CantTell => Choice::CantTell,
        }
    }
}

impl Choice {
    /// The pairwise tells a choice among the best so far and `k` new demonstrations stands for
    /// (docs/algorithm.md §11, the rank-breaking approximation), in the order to tell them, as
    /// (index of the new demonstration, verdict against the best so far at that point):
    /// `New(c)` is `(c, Better)` then `(j, Worse)` for every other `j` (each then against `c`);
    /// `Kept` is `(j, Worse)` for every `j`; `CantTell` is `(j, CantTell)` for every `j` (with
    /// [`crate::SelectOptions::cant_tell_newer`] each becomes the best in turn, so the last
    /// shown ends as the best so far).
    ///
    /// # Errors
    /// [`crate::Error::Invalid`] naming `choice` when `New(c)` has `c >= k`, or when `k = 0`.
    pub fn tells(&self, k: usize) -> crate::Result<Vec<(usize, Verdict)>> {
        if k == 0 {
            return Err(crate::Error::invalid(
                "choice",
                "a choice needs at least one new demonstration",
            ));
        }
        Ok(match *self {
            Choice::New(c) if c >= k => {
                return Err(crate::Error::invalid(
                    "choice",
                    format!("new demonstration {c} (0-based) of only {k} shown"),
                ));
            }
            Choice::New(c) => std::iter::once((c, Verdict::Better))
                .chain((0..k).filter(|&j| j != c).map(|j| (j, Verdict::Worse)))
                .collect(),
            Choice::Kept => (0..k).map(|j| (j, Verdict::Worse)).collect(),
            Choice::CantTell => (0..k).map(|j| (j, Verdict::CantTell)).collect(),
        })
    }
}

impl std::str::FromStr for Choice {
    type Err = String;
    /// `kept` (the best so far), `0` ... `K - 1` (the new demonstrations, 0-based in the order
    /// shown), `cant_tell`.
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "kept" => Ok(Choice::Kept),
            "cant_tell" | "cant-tell" => Ok(Choice::CantTell),
            other => other.parse::<usize>().map(Choice::New).map_err(|_| {
                format!(
                    "unknown choice `{other}`; expected kept, the 0-based index of a new \
                     demonstration, or cant_tell"
                )
            }),
        }
    }
}

/// A demonstration as the expert sees it: the visited states and their feature vector.
#[derive(Debug, Clone, Copy)]
pub struct Shown<'a> {
    /// Visited model states `s_0 ... s_{H-1}` (empty when only features are known).
    pub states: &'a [usize],
    /// The trajectory's feature vector `u`.
    pub u: &'a [f64],
}

/// Someone who compares a new demonstration with the best so far.
pub trait Expert {
    /// Judges `new` against `best`.
    fn judge(&mut self, new: Shown<'_>, best: Shown<'_>) -> Verdict;
    /// Names the best of `best` and the demonstrations `new` shown together. The default is a
    /// tournament of [`Expert::judge`]: each new demonstration in turn is judged against the
    /// current winner (the best so far first) and becomes the winner when "better"; the answer
    /// is the last winner, or "can't tell" when every judgment was "can't tell".
    fn choose(&mut self, new: &[Shown<'_>], best: Shown<'_>) -> Choice {
        let mut winner: Option<usize> = None;
        let mut told = false;
        for (j, &shown) in new.iter().enumerate() {
            let against = winner.map_or(best, |w| new[w]);
            match self.judge(shown, against) {
                Verdict::Better => {
                    winner = Some(j);
                    told = true;
                }
                Verdict::Worse => told = true,
                Verdict::CantTell => {}
            }
        }
        match winner {
            Some(j) => Choice::New(j),
            None if told => Choice::Kept,
            None => Choice::CantTell,
        }
    }
    /// The expert's true utility, when known (simulation), for the metrics (docs/algorithm.md §7).
    fn true_utility(&self) -> Option<&[f64]> {
        None
    }
}

/// A simulated expert: true utility `w*` (unit norm) and its own noise model, answering
/// "better" with probability `P_E(<w*, u_new - u_best>)`.
#[derive(Debug, Clone)]
pub struct SimulatedExpert {
    w_star: Vec<f64>,
    noise: Noise,
    rng: Rng64,
}

impl SimulatedExpert {
    /// An expert with utility `w_star` (normalised here), noise model `noise` and its own random stream.
    ///
    /// # Errors
    /// Errors of [`crate::sphere::unit`] for a zero or non-finite `w_star`, or an invalid noise parameter.
    pub fn new(w_star: &[f64], noise: Noise, rng: Rng64) -> crate::Result<Self> {
        Ok(SimulatedExpert {
            w_star: crate::sphere::unit(w_star, w_star.len(), "w_star")?,
            noise: noise.checked()?,
            rng,
        })
    }

    /// The expert's noise model.
    pub fn noise(&self) -> &Noise {
        &self.noise
    }

    /// Draws a verdict for the margin `z = <w*, u_new - u_best>`.
    pub fn answer<R: Rng + ?Sized>(noise: &Noise, z: f64, rng: &mut R) -> Verdict {
        if rng.random::<f64>() < noise.p(z) {
            Verdict::Better
        } else {
            Verdict::Worse
        }
    }
}

impl Expert for SimulatedExpert {
    fn judge(&mut self, new: Shown<'_>, best: Shown<'_>) -> Verdict {
        let z = dot(&self.w_star, new.u) - dot(&self.w_star, best.u);
        Self::answer(&self.noise, z, &mut self.rng)
    }
    fn true_utility(&self) -> Option<&[f64]> {
        Some(&self.w_star)
    }
}

/// Whether `verdict` contradicts the sign of `<w*, u_new - u_best>` (ties and "can't tell" are no error).
pub fn is_error(w_star: &[f64], new: &[f64], best: &[f64], verdict: Verdict) -> bool {
    let z = dot(w_star, new) - dot(w_star, best);
    matches!(
        (verdict, z.partial_cmp(&0.0)),
        (Verdict::Better, Some(std::cmp::Ordering::Less))
            | (Verdict::Worse, Some(std::cmp::Ordering::Greater))
    )
}
