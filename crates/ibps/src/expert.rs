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
