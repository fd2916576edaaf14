//! The reaching robot of the paper's section 3.1 (SPEC 8): a small 2-D simulator of a
//! differential-drive e-puck with a 52 x 39 forward camera, facing a stationary target robot
//! whose LEDs are lit. The full description, with the numbers and why they were chosen, is in
//! `docs/reaching.md`; in short:
//!
//! **Geometry** (metres, radians; the plane is the floor, `z` the height). The target's centre is
//! the origin. Its LEDs are `16` points on a ring of radius `0.035` at height `0.015`; an LED is
//! visible when it faces the camera (the front half of the ring). The learner robot has pose
//! `(x, y, heading)`; its camera sits `0.035` ahead of its centre at height `0.055`, looks along
//! the heading, horizontally, with a horizontal field of view of `56` degrees, so the focal length
//! is `f = 26 / tan(28 deg) ~ 48.9` pixels and the principal point the image centre
//! `(26, 19.5)`. A point at depth `d > 0.01`, lateral offset `l` (to the right) and height `h`
//! projects to `x = 26 + f l / d`, `y = 19.5 + f (0.055 - h) / d` (`y` grows downwards); the
//! pixels `(floor x, floor y)` that fall inside the image are `S_lum`. The arena is the square
//! `[-1, 1]^2`; a move that would leave it, or bring the two robot centres closer than `0.075`
//! (they touch), is not made.
//!
//! **States** (16): with `S_lum` non-empty, the distance bin is `max(y_i)` cut at rows
//! `23, 25, 27, 30` (bin 0 far ... 4 closest; camera-to-LED depths of about `0.56`, `0.36`, `0.26`,
//! `0.19` m, and the LEDs leave the bottom of the image closer than about `0.10` m), the orientation
//! bin is `(min(x_i) + max(x_i)) / 2` cut at columns `20` and `32` (0 left, 1 centre, 2 right,
//! about +-7 degrees around the axis), and the state is `3 * distance + orientation`. State 15 is
//! "no target in sight". The goal (docking) is state 13: closest and centred.
//!
//! **Macro-actions** (5): stay one step (motionless, no noise), forward 3 steps, backward 3 steps,
//! rotate left one step, rotate right one step. A translation step moves `0.02` m plus Gaussian
//! noise of standard deviation `0.003` m along the heading, and turns the heading by Gaussian
//! drift of `1` degree; a rotation step turns `5` degrees plus Gaussian noise of `1` degree.
//!
//! **Start**: the robot at `(0.09, -0.52)` heading `+y`, so the target's centre is about `0.53` m
//! away and `10` degrees to the left (state 3: distance bin 1, left; Fig. 1.a), placed by the
//! expert with Gaussian error `0.01` m in position and `2` degrees in heading.
//!
//! **The learner's model** is estimated from the simulator ([`ReachingRobot::estimate_model`]):
//! poses are drawn over the workspace, each macro-action is simulated once from each, and the
//! counts of `(state, action) -> next state` are normalised; rows never visited are self-loops.
//! Demonstrations run in the simulator itself ([`ReachingWorld`] as an [`Environment`]), so the gap
//! between the tabular model and the world is real.

use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::mdp::{Behaviour, Environment, Mdp};

/// Number of abstract states: 5 distances x 3 orientations, plus "no target in sight".
pub const N_STATES: usize = 16;
/// Number of macro-actions.
pub const N_ACTIONS: usize = 5;
/// The "no target in sight" state.
pub const NO_TARGET: usize = 15;
/// The goal (docking) state: closest distance bin, centred.
pub const GOAL: usize = 13;
/// Macro-action names, in index order.
pub const ACTIONS: [&str; N_ACTIONS] = ["stay", "forward", "backward", "left", "right"];
/// Orientation bin names, in index order.
pub const ORIENTATIONS: [&str; 3] = ["left", "centre", "right"];
/// Samples the paper experiment's model is estimated from.
pub const MODEL_SAMPLES: usize = 200_000;
const START_X: f64 = 0.09;
const START_Y: f64 = -0.52;

/// A pose of the learner robot on the floor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position `x` (m).
    pub x: f64,
    /// Position `y` (m).
    pub y: f64,
    /// Heading (radians, counter-clockwise from `+x`).
    pub heading: f64,
}

/// The camera and the target's LEDs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Camera {
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// Horizontal field of view (degrees).
    pub fov_deg: f64,
    /// Camera height above the floor (m).
    pub height_m: f64,
    /// Camera position ahead of the robot's centre (m).
    pub offset: f64,
    /// Number of LEDs on the target's ring.
    pub n_leds: usize,
    /// Radius of the LED ring (m).
    pub led_radius: f64,
    /// Height of the LEDs (m).
    pub led_height: f64,
    /// Rows of `max(y_i)` where the distance bins 1..4 begin.
    pub distance_rows: [usize; 4],
    /// Columns of `(min x + max x) / 2` where the centre and right bins begin.
    pub orientation_cols: [f64; 2],
}

impl Default for Camera {
    fn default() -> Self {
        Camera {
            width: 52,
            height: 39,
            fov_deg: 56.0,
            height_m: 0.055,
            offset: 0.035,
            n_leds: 16,
            led_radius: 0.035,
            led_height: 0.015,
            distance_rows: [23, 25, 27, 30],
            orientation_cols: [20.0, 32.0],
        }
    }
}

impl Camera {
    /// Focal length in pixels.
    pub fn focal(&self) -> f64 {
        (self.width as f64 / 2.0) / (self.fov_deg.to_radians() / 2.0).tan()
    }
}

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

/// The reaching-robot simulator: camera, motion and start; `Default` is [`ReachingRobot::paper`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReachingRobot {
    /// Camera and LEDs.
    pub camera: Camera,
    /// Steps and noise.
    pub motion: Motion,
    /// Where the expert puts the robot before each demonstration.
    pub start: Pose,
    /// Standard deviation of the expert's placement in position (m).
    pub start_sigma: f64,
    /// Standard deviation of the expert's placement in heading (degrees).
    pub start_sigma_deg: f64,
}

impl Default for ReachingRobot {
    fn default() -> Self {
        ReachingRobot::paper()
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
    /// The setting of this project's reproduction of section 3.1 (see the module docs).
    pub fn paper() -> Self {
        ReachingRobot {
            camera: Camera::default(),
            motion: Motion::default(),
            start: Pose {
                x: START_X,
                y: START_Y,
                heading: std::f64::consts::FRAC_PI_2,
            },
            start_sigma: 0.01,
            start_sigma_deg: 2.0,
        }
    }

    /// The pixels `(column, row)` of the target's visible LEDs in the camera image at `pose`
    /// (`S_lum`), without duplicates, in ring order.
    pub fn led_pixels(&self, pose: &Pose) -> Vec<(usize, usize)> {
        let c = &self.camera;
        let (f, cx, cy) = (c.focal(), c.width as f64 / 2.0, c.height as f64 / 2.0);
        let (sin, cos) = pose.heading.sin_cos();
        let cam = (pose.x + c.offset * cos, pose.y + c.offset * sin);
        let mut out: Vec<(usize, usize)> = Vec::new();
        for k in 0..c.n_leds {
            let a = std::f64::consts::TAU * k as f64 / c.n_leds as f64;
            let (n_x, n_y) = (a.cos(), a.sin());
            let led = (c.led_radius * n_x, c.led_radius * n_y);
            let rel = (led.0 - cam.0, led.1 - cam.1);
            // an LED on the far side of the ring faces away from the camera
            if n_x * rel.0 + n_y * rel.1 >= 0.0 {
                continue;
            }
            let depth = rel.0 * cos + rel.1 * sin;
            if depth <= 0.01 {
                continue;
            }
            let lateral = rel.0 * sin - rel.1 * cos;
            let x = cx + f * lateral / depth;
            let y = cy + f * (c.height_m - c.led_height) / depth;
            if x >= 0.0 && y >= 0.0 && x < c.width as f64 && y < c.height as f64 {
                let p = (x as usize, y as usize);
                if !out.contains(&p) {
                    out.push(p);
                }
            }
        }
        out
    }

    /// The abstract state of a set of LED pixels.
    pub fn state_of_pixels(&self, pixels: &[(usize, usize)]) -> usize {
        let Some(max_y) = pixels.iter().map(|p| p.1).max() else {
            return NO_TARGET;
        };
        let min_x = pixels.iter().map(|p| p.0).min().expect("non-empty");
        let max_x = pixels.iter().map(|p| p.0).max().expect("non-empty");
        let centre = (min_x + max_x) as f64 / 2.0;
        let c = &self.camera;
        let distance = c.distance_rows.iter().filter(|&&r| max_y >= r).count();
        let orientation = c.orientation_cols.iter().filter(|&&x| centre >= x).count();
        3 * distance + orientation
    }

    /// The abstract state at `pose`.
    pub fn state(&self, pose: &Pose) -> usize {
        self.state_of_pixels(&self.led_pixels(pose))
    }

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

    /// The pose after macro-action `action` (see [`ACTIONS`]) from `pose`.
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

    /// The true utility used for the simulated expert: progress towards docking is worth
    /// something at every step, as for a person watching the robot. For distance bin `d` and
    /// orientation bin `o`, `w*(s) ~ (d + 1) / 5`, halved when off-centre (`o != 1`); "no target
    /// in sight" is `-1/5` (losing the target is bad); unit-normalised. The goal is the unique
    /// maximum.
    pub fn true_utility() -> Vec<f64> {
        let w: Vec<f64> = (0..N_STATES)
            .map(|s| {
                if s == NO_TARGET {
                    -0.2
                } else {
                    let (d, o) = (s / 3, s % 3);
                    let centred = if o == 1 { 1.0 } else { 0.5 };
                    (d + 1) as f64 / 5.0 * centred
                }
            })
            .collect();
        let n = crate::sphere::norm(&w);
        w.into_iter().map(|x| x / n).collect()
    }

    /// A goal-only utility (1 at the goal, 0 elsewhere), for robustness studies.
    pub fn goal_only_utility() -> Vec<f64> {
        let mut w = vec![0.0; N_STATES];
        w[GOAL] = 1.0;
        w
    }

    /// The fraction of the `H` states of a trajectory that are the goal.
    pub fn goal_fraction(states: &[usize]) -> f64 {
        if states.is_empty() {
            return 0.0;
        }
        states.iter().filter(|&&s| s == GOAL).count() as f64 / states.len() as f64
    }

    /// The goal-visits metric (Fig. 1.b): the fraction of the `horizon` time steps spent in the
    /// goal state by `behaviour` in the simulator, averaged over `rollouts` demonstrations.
    pub fn goal_visits<R: Rng + ?Sized>(
        &self,
        behaviour: &Behaviour,
        horizon: usize,
        rollouts: usize,
        rng: &mut R,
    ) -> f64 {
        if rollouts == 0 {
            return 0.0;
        }
        (0..rollouts)
            .map(|_| Self::goal_fraction(&self.demonstrate_states(behaviour, horizon, rng)))
            .sum::<f64>()
            / rollouts as f64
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mdp::{PiOptions, policy_iteration};
    use crate::rng::stream;
    use std::f64::consts::FRAC_PI_2;

    /// The robot on the `-y` axis at centre distance `d`, turned `deg` degrees left of the target.
    fn facing(d: f64, deg: f64) -> Pose {
        Pose {
            x: 0.0,
            y: -d,
            heading: FRAC_PI_2 + deg.to_radians(),
        }
    }

    fn noiseless() -> ReachingRobot {
        let mut r = ReachingRobot::paper();
        r.motion = r.motion.noiseless();
        r
    }

    #[test]
    fn state_from_known_poses() {
        let r = ReachingRobot::paper();
        // straight ahead: far -> distance 0, near -> distance 4 (the goal), centred
        assert_eq!(r.state(&facing(0.8, 0.0)), 1);
        assert_eq!(r.state(&facing(0.45, 0.0)), 4);
        assert_eq!(r.state(&facing(0.35, 0.0)), 7);
        assert_eq!(r.state(&facing(0.28, 0.0)), 10);
        assert_eq!(r.state(&facing(0.2, 0.0)), GOAL);
        // too close: the LEDs leave the bottom of the image
        assert_eq!(r.state(&facing(0.1, 0.0)), NO_TARGET);
        // facing away, or the target outside the field of view
        assert_eq!(r.state(&facing(0.5, 180.0)), NO_TARGET);
        assert_eq!(r.state(&facing(0.5, 35.0)), NO_TARGET);
        assert_eq!(r.state(&facing(0.5, -35.0)), NO_TARGET);
        // turned right of the target: it appears on the left of the image, and vice versa
        assert_eq!(r.state(&facing(0.5, -10.0)), 3);
        assert_eq!(r.state(&facing(0.5, 10.0)), 5);
        assert_eq!(r.state(&facing(0.2, -10.0)), 12);
        assert_eq!(r.state(&facing(0.2, 10.0)), 14);
        // the paper-like start: some distance away, target slightly left
        assert_eq!(r.state(&r.start), 3);
        // every pixel is inside the 52 x 39 image; nearer means lower in the image
        let (near, far) = (
            r.led_pixels(&facing(0.3, 0.0)),
            r.led_pixels(&facing(0.6, 0.0)),
        );
        assert!(near.iter().chain(&far).all(|&(x, y)| x < 52 && y < 39));
        let max_y = |p: &[(usize, usize)]| p.iter().map(|q| q.1).max().unwrap();
        assert!(max_y(&near) > max_y(&far));
        assert_eq!(r.state_of_pixels(&[]), NO_TARGET);
    }

    #[test]
    fn macro_actions_move_the_pose_as_specified_without_noise() {
        let r = noiseless();
        let mut rng = stream(0, &[]);
        let p = facing(0.5, 0.0);
        let close = |a: Pose, b: Pose| {
            (a.x - b.x).abs() < 1e-12
                && (a.y - b.y).abs() < 1e-12
                && (a.heading - b.heading).abs() < 1e-12
        };
        assert!(close(r.act(&p, 0, &mut rng), p));
        assert!(close(r.act(&p, 1, &mut rng), Pose { y: -0.44, ..p }));
        assert!(close(r.act(&p, 2, &mut rng), Pose { y: -0.56, ..p }));
        let turn = 5f64.to_radians();
        assert!(close(
            r.act(&p, 3, &mut rng),
            Pose {
                heading: FRAC_PI_2 + turn,
                ..p
            }
        ));
        assert!(close(
            r.act(&p, 4, &mut rng),
            Pose {
                heading: FRAC_PI_2 - turn,
                ..p
            }
        ));
        // blocked by the target (centres at least 0.075 apart) and by the arena's wall
        let touching = facing(0.08, 0.0);
        assert!(close(r.act(&touching, 1, &mut rng), touching));
        let wall = facing(0.99, 0.0);
        assert!(close(r.act(&wall, 2, &mut rng), wall));
        // with noise, the same call moves differently on different draws but stays put on "stay"
        let noisy = ReachingRobot::paper();
        let (a, b) = (noisy.act(&p, 1, &mut rng), noisy.act(&p, 1, &mut rng));
        assert_ne!(a, b);
        assert_eq!(noisy.act(&p, 0, &mut rng), p);
    }

    #[test]
    fn estimated_model_rows_are_distributions_and_unvisited_rows_self_loop() {
        let r = ReachingRobot::paper();
        let m = r.estimate_model(20_000, &mut stream(1, &[])).unwrap();
        assert_eq!((m.n_states(), m.n_actions()), (N_STATES, N_ACTIONS));
        for s in 0..N_STATES {
            for a in 0..N_ACTIONS {
                let (next, prob) = m.transitions(s, a);
                assert!(
                    (prob.iter().sum::<f64>() - 1.0).abs() < 1e-9,
                    "row ({s}, {a})"
                );
                assert!(next.iter().all(|&t| t < N_STATES));
            }
            // "stay" never moves
            assert_eq!(m.transitions(s, 0), (&[s][..], &[1.0][..]));
        }
        let start_sum: f64 = m.start().iter().map(|x| x.1).sum();
        assert!((start_sum - 1.0).abs() < 1e-9);
        // ten samples visit at most ten of the 80 rows; the rest are self-loops
        let sparse = r.estimate_model(10, &mut stream(1, &[])).unwrap();
        let loops = (0..N_STATES)
            .flat_map(|s| (0..N_ACTIONS).map(move |a| (s, a)))
            .filter(|&(s, a)| sparse.transitions(s, a) == (&[s][..], &[1.0][..]))
            .count();
        assert!(loops >= N_STATES * N_ACTIONS - 10, "{loops}");
        assert!(r.estimate_model(0, &mut stream(1, &[])).is_err());
    }

    #[test]
    fn simulator_and_model_are_deterministic_given_a_seed() {
        let r = ReachingRobot::paper();
        let a = r.estimate_model(2_000, &mut stream(4, &[])).unwrap();
        let b = r.estimate_model(2_000, &mut stream(4, &[])).unwrap();
        assert_eq!(a, b);
        let c = r.estimate_model(2_000, &mut stream(5, &[])).unwrap();
        assert_ne!(a, c);
        let poses =
            |seed| r.demonstrate_poses(&Behaviour::UniformRandom, 80, &mut stream(seed, &[]));
        assert_eq!(poses(2), poses(2));
        assert_ne!(poses(2), poses(3));
        // the environment's states are those of the poses of the same draw
        let world = ReachingWorld { robot: r, model: a };
        let states = world.demonstrate(&Behaviour::UniformRandom, 80, &mut stream(2, &[]));
        let from_poses: Vec<usize> = poses(2).iter().map(|p| r.state(p)).collect();
        assert_eq!(states, from_poses);
        assert_eq!(states.len(), 80);
    }

    /// The task is solvable through the estimated model: the policy optimal for the true utility
    /// in the model spends most of an 80-step demonstration docked in the simulator (0.91 when
    /// this test was written; threshold 0.6), a uniformly random behaviour seldom (0.03;
    /// threshold 0.15).
    #[test]
    fn optimal_policy_of_the_estimated_model_docks_in_the_simulator() {
        let r = ReachingRobot::paper();
        let mut rng = stream(7, &[]);
        let world = r.world(20_000, &mut rng).unwrap();
        let w = ReachingRobot::true_utility();
        assert!((crate::sphere::norm(&w) - 1.0).abs() < 1e-12);
        assert!(w[NO_TARGET] < 0.0);
        assert!((0..N_STATES).all(|s| s == GOAL || w[s] < w[GOAL]));
        let opts = PiOptions {
            gamma: 0.95,
            horizon: 80,
            ..PiOptions::default()
        };
        let pi = policy_iteration(world.model(), &w, &opts).unwrap();
        assert_eq!(pi.action(GOAL), 0, "stays docked");
        let docked = r.goal_visits(&Behaviour::Policy(pi), 80, 10, &mut rng);
        let random = r.goal_visits(&Behaviour::UniformRandom, 80, 10, &mut rng);
        assert!(
            docked > 0.6 && random < 0.15,
            "docked {docked}, random {random}"
        );
        assert_eq!(ReachingRobot::goal_fraction(&[GOAL, 0, GOAL, 15]), 0.5);
        crate::learner::Settings::reaching().validate().unwrap();
    }

    #[test]
    fn a_short_ibps_run_in_the_simulator_records_goal_visits() {
        use crate::learner::{Learner, Settings, run_simulated};
        use crate::noise::Noise;
        use crate::rng::role;
        use crate::teacher::TeacherSpec;
        let r = ReachingRobot::paper();
        let world = r.world(5_000, &mut stream(3, &[role::WORLD])).unwrap();
        let settings = Settings {
            particles: 500,
            restarts: 5,
            samples: 2,
            ..Settings::reaching()
        };
        let mut learner = Learner::new(world.model().clone(), settings, 3).unwrap();
        let teacher = TeacherSpec::Noisy {
            noise: Noise::RidgeIntegrated(0.5),
        };
        let mut expert = teacher
            .build(&ReachingRobot::true_utility(), stream(3, &[role::EXPERT]))
            .unwrap();
        let mut visits = Vec::new();
        let mut metric_rng = stream(3, &[role::WORLD, 1]);
        let mut observe = |l: &Learner, _: &crate::learner::InteractionRecord| {
            let answer = Behaviour::Policy(l.best_policy());
            visits.push(r.goal_visits(&answer, 80, 2, &mut metric_rng));
        };
        let records = run_simulated(
            &world,
            &mut learner,
            expert.as_mut(),
            4,
            &mut stream(3, &[role::WORLD]),
            &mut observe,
        )
        .unwrap();
        assert_eq!(records.len(), 4);
        assert_eq!(visits.len(), 4);
        assert!(visits.iter().all(|v| (0.0..=1.0).contains(v)));
        assert!(
            records
                .iter()
                .all(|x| x.true_utility <= x.optimal_true_utility + 1e-9)
        );
    }
}
