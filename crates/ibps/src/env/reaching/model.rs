//! The learner's tabular model, estimated from simulated transitions, and the simulator paired
//! with it as an [`Environment`].

use rand::Rng;

use super::{ACTIONS, N_ACTIONS, N_STATES, NO_TARGET, ORIENTATIONS, ReachingRobot};
use crate::error::{Error, Result};
use crate::mdp::{Behaviour, Environment, Mdp};

impl ReachingRobot {
    /// Estimates the learner's tabular model from `samples` simulated transitions: for sample
    /// `k`, a workspace pose ([`ReachingRobot::workspace_pose`]) and macro-action `k mod 5`;
    /// rows are the normalised counts, rows never visited are self-loops. The start
    /// distribution is the empirical state distribution of 1,000 start placements.
    ///
    /// # Errors
    /// [`Error::Config`] when `samples` is 0.
    pub fn estimate_model<R: Rng + ?Sized>(&self, samples: usize, rng: &mut R) -> Result<Mdp> {
        if samples == 0 {
            return Err(Error::Config {
                name: "samples",
                message: "the model needs at least one sample".into(),
            });
        }
        let mut counts = vec![0u64; N_STATES * N_ACTIONS * N_STATES];
        for k in 0..samples {
            let pose = self.workspace_pose(rng);
            let a = k % N_ACTIONS;
            let s = self.state(&pose);
            let next = self.state(&self.act(&pose, a, rng));
            counts[(s * N_ACTIONS + a) * N_STATES + next] += 1;
        }
        let transitions: Vec<Vec<Vec<(usize, f64)>>> = (0..N_STATES)
            .map(|s| {
                (0..N_ACTIONS)
                    .map(|a| {
                        let row = &counts[(s * N_ACTIONS + a) * N_STATES..][..N_STATES];
                        normalised(row).unwrap_or_else(|| vec![(s, 1.0)])
                    })
                    .collect()
            })
            .collect();
        let mut start_counts = [0u64; N_STATES];
        for _ in 0..1000 {
            start_counts[self.state(&self.start_pose(rng))] += 1;
        }
        let start = normalised(&start_counts).expect("1000 start placements");
        let mut state_names: Vec<String> = (0..NO_TARGET)
            .map(|s| format!("distance {} {}", s / 3, ORIENTATIONS[s % 3]))
            .collect();
        state_names.push("no target in sight".into());
        Mdp::new(N_STATES, N_ACTIONS, &transitions, &start)?
            .with_name("reaching-robot")
            .with_names(
                Some(state_names),
                Some(ACTIONS.iter().map(|a| a.to_string()).collect()),
            )
    }

    /// The simulator together with a model estimated from `samples` transitions.
    ///
    /// # Errors
    /// Errors of [`ReachingRobot::estimate_model`].
    pub fn world<R: Rng + ?Sized>(&self, samples: usize, rng: &mut R) -> Result<ReachingWorld> {
        Ok(ReachingWorld {
            robot: *self,
            model: self.estimate_model(samples, rng)?,
        })
    }
}

/// Normalised sparse row of counts, or `None` when all are zero.
fn normalised(counts: &[u64]) -> Option<Vec<(usize, f64)>> {
    let total: u64 = counts.iter().sum();
    (total > 0).then(|| {
        counts
            .iter()
            .enumerate()
            .filter(|(_, c)| **c > 0)
            .map(|(s, &c)| (s, c as f64 / total as f64))
            .collect()
    })
}

/// The reaching simulator paired with the tabular model estimated from it: the learner plans in
/// [`ReachingWorld::model`], demonstrations run in the simulator.
#[derive(Debug, Clone)]
pub struct ReachingWorld {
    /// The simulator.
    pub robot: ReachingRobot,
    /// The estimated model.
    pub model: Mdp,
}

impl Environment for ReachingWorld {
    fn model(&self) -> &Mdp {
        &self.model
    }
    fn demonstrate(&self, behaviour: &Behaviour, horizon: usize, rng: &mut dyn Rng) -> Vec<usize> {
        self.robot.demonstrate_states(behaviour, horizon, rng)
    }
}
