//! The reaching robot at the paper's settings (section 3.1): a simulated expert with
//! `M_E = 1/2` (or the `M_E` environment variable), printing the goal visits of the learner's
//! answer after each interaction (Fig. 1.b) for each run, and their mean over runs.
//! `UTILITY=goal-only` uses [`ReachingRobot::goal_only_utility`] for the expert; `STRATEGY=name`
//! picks a baseline strategy.
//!
//! `cargo run --release -p ibps --example reaching [runs=5] [interactions=15] [particles=50000]`

use ibps::env::reaching::{MODEL_SAMPLES, ReachingRobot};
use ibps::rng::{derive, role, stream};
use ibps::{
    Behaviour, Environment, Learner, Noise, Recorder, Settings, Step, TeacherSpec, run_simulated,
};

fn rounded(xs: &[f64]) -> Vec<f64> {
    xs.iter().map(|x| (x * 100.0).round() / 100.0).collect()
}

fn main() -> ibps::Result<()> {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let runs = args.first().copied().unwrap_or(5);
    let interactions = args.get(1).copied().unwrap_or(15);
    let mut settings = Settings::reaching();
    if let Some(&n) = args.get(2) {
        settings.posterior.particles = n;
    }
    let m_e = std::env::var("M_E")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0.5);
    let teacher = TeacherSpec::Noisy {
        noise: Noise::RidgeIntegrated(m_e),
    };
    if let Ok(s) = std::env::var("STRATEGY") {
        settings.strategy = s.parse()?;
    }
    let seed = 2014;
    let goal_only = std::env::var("UTILITY").is_ok_and(|u| u == "goal-only");
    println!(
        "seed {seed}, M_E = {m_e}, {} particles, strategy {}, utility {}",
        settings.posterior.particles,
        settings.strategy,
        if goal_only { "goal-only" } else { "shaped" }
    );
    let robot = ReachingRobot::paper();
    // one model for all runs, estimated from the simulator on its own stream
    let world = robot.world(MODEL_SAMPLES, &mut stream(seed, &role::MODEL))?;
    let w_star = if goal_only {
        ReachingRobot::goal_only_utility()
    } else {
        ReachingRobot::true_utility()
    };
    let clock = std::time::Instant::now();
    let mut table = vec![vec![0.0; interactions]; runs];
    for (run, row) in table.iter_mut().enumerate() {
        let run_seed = derive(seed, &[role::RUN, run as u64]);
        let mut learner = Learner::new(world.model().clone(), settings, run_seed)?;
        let mut expert = teacher.build(&w_star, stream(run_seed, &[role::EXPERT]))?;
        let mut world_rng = stream(run_seed, &[role::WORLD]);
        let mut metric_rng = stream(run_seed, &[role::WORLD, 1]);
        let recorder = Recorder::new(&learner, &w_star)?;
        let mut errors = 0;
        let mut observe = |l: &Learner, step: &Step<'_>| {
            let answer = Behaviour::Policy(l.best_policy());
            row[step.interaction - 1] = robot.goal_visits(&answer, 80, 5, &mut metric_rng);
            errors += usize::from(recorder.record(l, step).expert_error);
        };
        run_simulated(
            &world,
            &mut learner,
            expert.as_mut(),
            interactions,
            &mut world_rng,
            &mut observe,
        )?;
        println!(
            "run {run}: goal visits {:?}; expert errors {errors}",
            rounded(row)
        );
    }
    let mean: Vec<f64> = (0..interactions)
        .map(|t| table.iter().map(|r| r[t]).sum::<f64>() / runs as f64)
        .collect();
    println!("mean goal visits per interaction: {:?}", rounded(&mean));
    println!("wall time {:.1} s", clock.elapsed().as_secs_f64());
    Ok(())
}
