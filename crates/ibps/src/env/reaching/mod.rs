//! The reaching robot of the paper's section 3.1 (docs/algorithm.md §8): a 2-D simulator of a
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

use rand::Rng;
use serde::{Deserialize, Serialize};

#[cfg(doc)]
use crate::mdp::Environment;
use crate::mdp::{Behaviour, Layout};

mod camera;
mod model;
mod motion;

pub use camera::Camera;
pub use model::ReachingWorld;
pub use motion::Motion;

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

/// The reaching robot's states on a grid, to draw them: the distance bins as rows (closest at
/// the top), the orientation bins as columns, "no target in sight" below.
pub fn layout() -> Layout {
    let cells = (0..N_STATES)
        .map(|s| {
            if s == NO_TARGET {
                (5, 1)
            } else {
                (4 - s / 3, s % 3)
            }
        })
        .collect();
    Layout {
        rows: 6,
        cols: 3,
        cells,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mdp::{Environment, PiOptions, policy_iteration};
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
        use crate::learner::{Learner, Settings, Step, run_simulated};
        use crate::metrics::Recorder;
        use crate::noise::Noise;
        use crate::rng::role;
        use crate::teacher::TeacherSpec;
        let r = ReachingRobot::paper();
        let world = r.world(5_000, &mut stream(3, &[role::WORLD])).unwrap();
        let mut settings = Settings::reaching();
        settings.posterior.particles = 500;
        settings.select.restarts = 5;
        settings.select.samples = 2;
        let mut learner = Learner::new(world.model().clone(), settings, 3).unwrap();
        let teacher = TeacherSpec::Noisy {
            noise: Noise::RidgeIntegrated(0.5),
        };
        let mut expert = teacher
            .build(&ReachingRobot::true_utility(), stream(3, &[role::EXPERT]))
            .unwrap();
        let mut visits = Vec::new();
        let mut metric_rng = stream(3, &[role::WORLD, 1]);
        let recorder = Recorder::new(&learner, &ReachingRobot::true_utility()).unwrap();
        let mut records = Vec::new();
        let mut observe = |l: &Learner, step: &Step<'_>| {
            let answer = Behaviour::Policy(l.best_policy());
            visits.push(r.goal_visits(&answer, 80, 2, &mut metric_rng));
            records.push(recorder.record(l, step));
        };
        run_simulated(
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
