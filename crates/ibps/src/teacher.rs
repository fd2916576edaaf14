//! Simulated teachers: the fallible experts of simulation studies, as serialisable settings.
//!
//! [`Teacher::Noisy`] is the SPEC's simulated expert: true utility `w*` and a noise model
//! (`M_E` for `ridge-integrated`).

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::expert::{Expert, SimulatedExpert};
use crate::noise::Noise;
use crate::rng::Rng64;

/// A kind of simulated teacher.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Teacher {
    /// Answers "better" with probability `P_E(<w*, u - u_best>)`.
    Noisy {
        /// The expert's noise model.
        noise: Noise,
    },
}

impl Default for Teacher {
    fn default() -> Self {
        Teacher::Noisy {
            noise: Noise::RidgeIntegrated(0.25),
        }
    }
}

impl Teacher {
    /// The teacher for true utility `w_star`, drawing from `rng`.
    ///
    /// # Errors
    /// Errors of [`SimulatedExpert::new`].
    pub fn build(&self, w_star: &[f64], rng: Rng64) -> Result<Box<dyn Expert + Send>> {
        match *self {
            Teacher::Noisy { noise } => Ok(Box::new(SimulatedExpert::new(w_star, noise, rng)?)),
        }
    }
}
