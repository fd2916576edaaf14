//! How surprising the mistaken person's answers are to the learner (docs/teach.md, "Why sessions
//! get stuck"): for each answer of the teach study's mistaken person, the posterior predictive
//! probability of that answer just before it is told, `sum_i omega_i P_A(answer | <w_i, u - u_best>)`,
//! for the swapped answers and the others. Would a learner that asks again when an answer
//! surprises it catch the swaps that stick? The learner is the stuck study's default on the grid
//! as it is (`fitted` ellipses), its seeds (25 goals x 12 repeats).
//!
//! ```sh
//! cargo run --release -p ibps-lab --example answer_surprise
//! ```

use anyhow::Result;
use ibps::env::GridWorld;
use ibps::mdp::{Behaviour, sample_trajectory};
use ibps::rng::{role, stream};
use ibps::{Ellipses, Expert, Learner, Settings, Shown, Verdict};
use ibps_lab::teach_study::{Person, ScriptedPerson, leads_to_goal, session_seed};
use rayon::prelude::*;

/// The posterior predictive probability of `verdict` on `u` against the best so far.
fn predictive(learner: &Learner, u: &[f64], verdict: Verdict) -> f64 {
    let post = learner.posterior();
    let best = learner.u_best().expect("after the first demonstration");
    let d: Vec<f64> = u.iter().zip(best).map(|(x, y)| x - y).collect();
    (0..post.n_particles())
        .filter(|&i| post.weights()[i] > 0.0)
        .map(|i| {
            let z = ibps::sphere::dot(post.point(i), &d);
            post.weights()[i]
                * match verdict {
                    Verdict::Better => post.p_better_at(i, z),
                    Verdict::Worse => post.p_better_at(i, -z),
                    Verdict::CantTell => post.answers().p_cant_tell(&post.noise_at(i), z),
                }
        })
        .sum()
}

/// One answer: swapped or not, told on a demonstration of a policy leading to the goal or not,
/// its verdict and predictive probability.
struct Answer {
    swapped: bool,
    of_the_goal: bool,
    verdict: Verdict,
    p: f64,
}

fn session(settings: Settings, goal: (usize, usize), repeat: usize) -> Result<(Vec<Answer>, bool)> {
    let seed = session_seed(0, goal, repeat);
    let world = GridWorld {
        goal,
        ..GridWorld::paper()
    };
    let mdp = world.build()?;
    let horizon = settings.select.horizon;
    let person = |p| ScriptedPerson::new(p, world.clone(), stream(seed, &[role::EXPERT]));
    let (mut judge, mut careful) = (person(Person::Mistaken), person(Person::Careful));
    let mut learner = Learner::new(mdp.clone(), settings, seed)?;
    let mut rng = stream(seed, &[role::WORLD]);
    let mut best = sample_trajectory(&mdp, &Behaviour::UniformRandom, horizon, &mut rng);
    learner.tell(&learner.features(&best)?, None)?;
    let mut out = Vec::new();
    for _ in 1..60 {
        if leads_to_goal(&world, &learner.best_policy()) {
            return Ok((out, false));
        }
        let behaviour = learner.ask()?;
        let of_the_goal = matches!(&behaviour, Behaviour::Policy(p) if leads_to_goal(&world, p));
        let states = sample_trajectory(&mdp, &behaviour, horizon, &mut rng);
        let (a, b) = (
            Shown {
                states: &states,
                u: &[],
            },
            Shown {
                states: &best,
                u: &[],
            },
        );
        let verdict = judge.judge(a, b);
        let swapped = verdict != careful.judge(a, b);
        let u = learner.features(&states)?;
        let p = predictive(&learner, &u, verdict);
        learner.tell(&u, Some(verdict))?;
        out.push(Answer {
            swapped,
            of_the_goal,
            verdict,
            p,
        });
        if verdict == Verdict::Better {
            best = states;
        }
    }
    let stuck = !leads_to_goal(&world, &learner.best_policy());
    Ok((out, stuck))
}

fn main() -> Result<()> {
    let mut settings = Settings::DEFAULT;
    settings.select.horizon = 60;
    settings.select.samples = 10;
    settings.posterior.ellipses = Ellipses::Fitted;
    // the best so far kept on "can't tell", as when the table was made
    settings.select.cant_tell_newer = false;
    // the discount the default fitted to the horizon when the study ran, max(0.95, 1 - 2/H)
    settings.select.gamma = (1.0 - 2.0 / settings.select.horizon as f64).max(0.95);
    let jobs: Vec<((usize, usize), usize)> = (0..25)
        .flat_map(|g| (0..12).map(move |r| ((g / 5, g % 5), r)))
        .collect();
    let sessions = jobs
        .par_iter()
        .map(|&(goal, repeat)| session(settings, goal, repeat))
        .collect::<Result<Vec<_>>>()?;
    let all: Vec<&Answer> = sessions.iter().flat_map(|(a, _)| a).collect();
    let stuck: Vec<&Vec<Answer>> = sessions.iter().filter(|s| s.1).map(|s| &s.0).collect();
    let swaps = all.iter().filter(|a| a.swapped).count();
    println!(
        "{} sessions, {} stuck; {} answers, {swaps} swapped",
        sessions.len(),
        stuck.len(),
        all.len()
    );
    println!("| predictive probability below | swapped answers | other answers |");
    println!("|---|---|---|");
    for t in [0.01, 0.05, 0.1, 0.2, 0.5] {
        let below = |swapped: bool| {
            all.iter()
                .filter(|a| a.swapped == swapped && a.p < t)
                .count()
        };
        println!(
            "| {t} | {} of {swaps} | {} of {} |",
            below(true),
            below(false),
            all.len() - swaps
        );
    }
    // The swaps that stick: a "worse" on a demonstration of a policy leading to the goal.
    let mut ps: Vec<f64> = stuck
        .iter()
        .flat_map(|s| s.iter())
        .filter(|a| a.swapped && a.of_the_goal && a.verdict == Verdict::Worse)
        .map(|a| a.p)
        .collect();
    ps.sort_by(f64::total_cmp);
    let shown: Vec<String> = ps.iter().map(|p| format!("{p:.2}")).collect();
    println!(
        "stuck sessions: {} swapped \"worse\" on a policy leading to the goal, predictive probability {}",
        ps.len(),
        shown.join(", ")
    );
    Ok(())
}
