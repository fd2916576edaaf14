//! How the next policy is chosen: the paper's EUS and the baselines.

use serde::{Deserialize, Serialize};

use crate::criteria::Criterion;
use crate::named::named;

/// How the learner chooses the next policy to demonstrate.
///
/// [`Strategy::Eus`] is the paper's; the others are the baselines a reviewer asks for. Two more
/// baselines need no strategy, only settings: a *noiseless agent* (`agent_noise = noiseless`)
/// and a *mis-specified agent* (for example `agent_noise = logistic` facing a `ridge-integrated`
/// expert). Every strategy is deterministic given the random stream it is handed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Strategy {
    /// The paper's: query iteration on `EUS_NL`, candidates scored by sampled `EUS_NL`
    /// (docs/algorithm.md §5).
    #[default]
    Eus,
    /// The same query iteration, candidates scored by sampled `EUS_N` under the agent's noise model.
    EusN,
    /// The same candidates, scored by APReL's mutual information between the verdict and `w`.
    MutualInformation,
    /// The same candidates, scored by APReL's expected volume removal.
    VolumeRemoval,
    /// Thompson-style: the optimal policy for one utility sampled from the posterior.
    Thompson,
    /// Always the current EU-optimal policy (the learner's answer, [`crate::Learner::best_policy`]).
    EuOptimal,
    /// A uniformly random deterministic policy (one uniform action per state).
    Random,
}

named!(Strategy, "strategy", [
    Eus => "eus",
    EusN => "eus-n",
    MutualInformation => "mutual-information",
    VolumeRemoval => "volume-removal",
    Thompson => "thompson",
    EuOptimal => "eu-optimal",
    Random => "random",
]);

impl Strategy {
    /// The criterion that scores query iteration's candidates, for the strategies that use them.
    pub fn criterion(&self) -> Option<Criterion> {
        match self {
            Strategy::Eus => Some(Criterion::EusNl),
            Strategy::EusN => Some(Criterion::EusN),
            Strategy::MutualInformation => Some(Criterion::MutualInformation),
            Strategy::VolumeRemoval => Some(Criterion::VolumeRemoval),
            Strategy::Thompson | Strategy::EuOptimal | Strategy::Random => None,
        }
    }
}
