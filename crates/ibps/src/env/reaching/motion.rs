//! The learner robot's macro-actions, their noise, and demonstrations run in the simulator.

use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use super::{N_ACTIONS, Pose, ReachingRobot};
use crate::mdp::Behaviour;

/// Step sizes and motion noise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Motion {
    /// Length of one translation step (m).
    pub step: f64,
    /// Standard deviation of a translation step's length (m).
    pub sigma_step: f64,
    /// Standard deviation of the heading drift during a translation step (degrees).
    pub sigma_drift_deg: f64,
    /// Angle of one rotation step (degrees).
    pub turn_deg: f64,
    /// Standard deviation of a rotation step's angle (degrees).
    pub sigma_turn_deg: f64,
    /// Half-width of the square arena centred on the target (m).
    pub arena: f64,
    /// Smallest distance between the two robots' centres (m).
    pub min_distance: f64,
}

impl Default for Motion {
    fn default() -> Self {
        Motion {
            step: 0.02,
            sigma_step: 0.003,
            sigma_drift_deg: 1.0,
            turn_deg: 5.0,
            sigma_turn_deg: 1.0,
            arena: 1.0,
            min_distance: 0.075,
        }
    }
}

impl Motion {
    /// The same steps without noise.
    pub fn noiseless(self) -> Self {
        Motion {
            sigma_step: 0.0,
            sigma_drift_deg: 0.0,
            sigma_turn_deg: 0.0,
            ..self
        }
    }
}

fn gauss<R: Rng + ?Sized>(rng: &mut R, sigma: f64) -> f64 {
    if sigma == 0.0 {
        0.0
    } else {
        let g: f64 = StandardNormal.sample(rng);
        sigma * g
    }
}

impl ReachingRobot {
    /// Whether the robot's centre may be at `(x, y)`: inside the arena, not touching the target.
    fn free(&self, x: f64, y: f64) -> bool {
        let m = &self.motion;
        x.abs() <= m.arena && y.abs() <= m.arena && x.hypot(y) >= m.min_distance
    }

    /// One translation step of `sign` (+1 forward, -1 backward).
    fn translate<R: Rng + ?Sized>(&self, p: Pose, sign: f64, rng: &mut R) -> Pose {
        let m = &self.motion;
        let len = sign * (m.step + gauss(rng, m.sigma_step));
        let heading = p.heading + gauss(rng, m.sigma_drift_deg.to_radians());
        let (x, y) = (p.x + len * heading.cos(), p.y + len * heading.sin());
        if self.free(x, y) {
            Pose { x, y, heading }
        } else {
            Pose { heading, ..p }
        }
    }

    /// One rotation step of `sign` (+1 left, counter-clockwise; -1 right).
    fn rotate<R: Rng + ?Sized>(&self, p: Pose, sign: f64, rng: &mut R) -> Pose {
        let m = &self.motion;
        let turn = sign * m.turn_deg.to_radians() + gauss(rng, m.sigma_turn_deg.to_radians());
        Pose {
            heading: p.heading + turn,
            ..p
        }
    }

    /// The pose after macro-action `action` (see [`super::ACTIONS`]) from `pose`.
    ///
    /// # Panics
    /// When `action >= 5`.
    pub fn act<R: Rng + ?Sized>(&self, pose: &Pose, action: usize, rng: &mut R) -> Pose {
        let mut p = *pose;
        match action {
            0 => {}
            1 | 2 => {
                let sign = if action == 1 { 1.0 } else { -1.0 };
                for _ in 0..3 {
                    p = self.translate(p, sign, rng);
                }
            }
            3 => p = self.rotate(p, 1.0, rng),
            4 => p = self.rotate(p, -1.0, rng),
            _ => panic!("macro-action {action} out of range (0..{N_ACTIONS})"),
        }
        p.heading = p.heading.rem_euclid(std::f64::consts::TAU);
        p
    }

    /// A start pose: the expert's placement of the robot at [`ReachingRobot::start`], with its error.
    pub fn start_pose<R: Rng + ?Sized>(&self, rng: &mut R) -> Pose {
        let s = self.start;
        let (x, y) = (
            s.x + gauss(rng, self.start_sigma),
            s.y + gauss(rng, self.start_sigma),
        );
        let (x, y) = if self.free(x, y) { (x, y) } else { (s.x, s.y) };
        Pose {
            x,
            y,
            heading: s.heading + gauss(rng, self.start_sigma_deg.to_radians()),
        }
    }

    /// A pose drawn over the workspace to estimate the model: the centre uniform (by area) in
    /// the ring `0.08 <= r <= 0.9` around the target, kept inside the arena; the heading points
    /// at the target up to a uniform error of +-45 degrees with probability 0.7, and is uniform
    /// otherwise (most uniform headings see nothing, and the "in sight" states need samples).
    pub fn workspace_pose<R: Rng + ?Sized>(&self, rng: &mut R) -> Pose {
        loop {
            let (r_lo, r_hi) = (0.08f64, 0.9f64);
            let r = (r_lo * r_lo + rng.random::<f64>() * (r_hi * r_hi - r_lo * r_lo)).sqrt();
            let a = rng.random::<f64>() * std::f64::consts::TAU;
            let (x, y) = (r * a.cos(), r * a.sin());
            if !self.free(x, y) {
                continue;
            }
            let towards = (-y).atan2(-x);
            let heading = if rng.random::<f64>() < 0.7 {
                towards + (rng.random::<f64>() - 0.5) * std::f64::consts::FRAC_PI_2
            } else {
                rng.random::<f64>() * std::f64::consts::TAU
            };
            return Pose {
                x,
                y,
                heading: heading.rem_euclid(std::f64::consts::TAU),
            };
        }
    }

    /// The poses `p_0 ... p_{H-1}` of `behaviour` run for `horizon` macro-steps in the simulator
    /// from a start placement (for animating a demonstration).
    pub fn demonstrate_poses<R: Rng + ?Sized>(
        &self,
        behaviour: &Behaviour,
        horizon: usize,
        rng: &mut R,
    ) -> Vec<Pose> {
        let mut poses = Vec::with_capacity(horizon);
        if horizon == 0 {
            return poses;
        }
        let mut pose = self.start_pose(rng);
        poses.push(pose);
        for _ in 1..horizon {
            let a = behaviour.act(self.state(&pose), N_ACTIONS, rng);
            pose = self.act(&pose, a, rng);
            poses.push(pose);
        }
        poses
    }

    /// The abstract states `s_0 ... s_{H-1}` of `behaviour` run in the simulator.
    pub fn demonstrate_states<R: Rng + ?Sized>(
        &self,
        behaviour: &Behaviour,
        horizon: usize,
        rng: &mut R,
    ) -> Vec<usize> {
        self.demonstrate_poses(behaviour, horizon, rng)
            .iter()
            .map(|p| self.state(p))
            .collect()
    }
}
