//! One session of the teach study (docs/teach.md), step by step: what the learner asked for,
//! what the person saw and said, and what the posterior made of it. For looking at a stuck
//! session the study's stuck list names (goal row and column, repeat).
//!
//! ```sh
//! cargo run --release -p ibps-lab --example stuck_trace -- --person naive --goal 0,4 --repeat 1
//! ```
//!
//! Per demonstration it prints the verdict; where the demonstration ended (cell `r,c`, its
//! distance to the goal) and the careful person's score of it (the mean of `2^-d` over its
//! cells); the same for the best so far; where the asked policy's arrows lead from the start
//! and, over 400 fresh runs of it, the chance that the person would call it better than the
//! best so far; the same chance for the policy optimal for the true utility (the one a person
//! wants taught); the posterior's ESS, its mean utility's top cell and the goal's rank in it;
//! and whether the answer (`best_policy`) leads to the goal. `--quick` takes the page's Quick
//! preset (`gamma = 0.95`) instead of the default, `--feature-candidates` turns them on, `--lapse
//! EPS` gives the learner's answer model a lapse rate (docs/algorithm.md §2), `--nearness
//! DECAY` the grid's nearness features, `--ellipses mixed` the default's ellipses,
//! `--cant-tell-newer` makes the newer demonstration the best on "can't tell", and
//! `--dump N` prints the posterior after the N-th demonstration.
//!
//! With `--stuck FILE` (the teach study's stuck lines, `stuck: ... / PERSON / goal (row R, col
//! C) / repeat K`) it replays each session listed and sums it up in one row of a markdown
//! table, with the kind of stall it shows (docs/teach.md, "Why sessions get stuck"), then
//! counts the kinds.

use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use ibps::env::GridWorld;
use ibps::mdp::{Behaviour, Policy, policy_iteration, sample_trajectory};
use ibps::rng::{role, stream};
use ibps::{Expert, Learner, Settings, Shown, Verdict};
use ibps_lab::teach_study::{
    Person, ScriptedPerson, StudySetting, leads_to_goal, session_seed, teach_setting,
};

/// Where following the policy's intended moves from the start stops (a cell it stays in), or
/// `None` when the arrows go round in a loop.
fn destination(world: &GridWorld, policy: &Policy) -> Option<usize> {
    let mut s = world.state(world.start.0, world.start.1);
    for _ in 0..=world.rows * world.cols {
        let (r, c) = (s / world.cols, s % world.cols);
        let next = match policy.0[s] {
            0 => world.state(r.saturating_sub(1), c),
            1 => world.state((r + 1).min(world.rows - 1), c),
            2 => world.state(r, c.saturating_sub(1)),
            3 => world.state(r, (c + 1).min(world.cols - 1)),
            _ => s,
        };
        if next == s {
            return Some(s);
        }
        s = next;
    }
    None
}

fn distance(world: &GridWorld, s: usize) -> usize {
    (s / world.cols).abs_diff(world.goal.0) + (s % world.cols).abs_diff(world.goal.1)
}

fn score(world: &GridWorld, states: &[usize]) -> f64 {
    states
        .iter()
        .map(|&s| 0.5f64.powi(distance(world, s) as i32))
        .sum::<f64>()
        / states.len().max(1) as f64
}

fn cell(world: &GridWorld, s: Option<usize>) -> String {
    s.map_or("loop".into(), |s| {
        format!(
            "{},{} (d {})",
            s / world.cols,
            s % world.cols,
            distance(world, s)
        )
    })
}

/// The chance, over `n` fresh runs of `policy`, that `person` (careful or naive rule, no
/// mistakes) calls a run better than `best`.
fn p_better(
    world: &GridWorld,
    mdp: &ibps::Mdp,
    person: Person,
    policy: &Policy,
    best: &[usize],
    horizon: usize,
    n: usize,
) -> f64 {
    let mut rng = stream(99, &[policy.0.iter().map(|&a| a as u64).sum()]);
    let behaviour = Behaviour::Policy(policy.clone());
    let rule = if person == Person::Naive {
        Person::Naive
    } else {
        Person::Careful
    };
    let mut judge = ScriptedPerson::new(rule, world.clone(), stream(1, &[]));
    let better = (0..n)
        .filter(|_| {
            let states = sample_trajectory(mdp, &behaviour, horizon, &mut rng);
            judge.judge(
                Shown {
                    states: &states,
                    u: &[],
                },
                Shown {
                    states: best,
                    u: &[],
                },
            ) == Verdict::Better
        })
        .count();
    better as f64 / n as f64
}

/// The posterior mean and standard deviation per cell (row by row), and the weighted quantiles
/// of the goal's utility minus the best cell's other than the goal.
fn dump(learner: &Learner, goal: usize) {
    let post = learner.posterior();
    let mean = learner.posterior_mean();
    let spread = post.spread();
    println!("posterior mean (sd) per feature (one per cell, row by row):");
    for r in 0..5 {
        let row: Vec<String> = (0..5)
            .map(|c| format!("{:+.3} ({:.3})", mean[r * 5 + c], spread[r * 5 + c]))
            .collect();
        println!("  {}", row.join("  "));
    }
    let total: f64 = post.weights().iter().sum();
    let mut gaps: Vec<(f64, f64)> = (0..post.n_particles())
        .map(|i| {
            let w = post.point(i);
            let other = (0..w.len())
                .filter(|&k| k != goal)
                .map(|k| w[k])
                .fold(f64::NEG_INFINITY, f64::max);
            (w[goal] - other, post.weights()[i] / total)
        })
        .collect();
    gaps.sort_by(|a, b| a.0.total_cmp(&b.0));
    let q = |p: f64| {
        let mut acc = 0.0;
        for &(g, wt) in &gaps {
            acc += wt;
            if acc >= p {
                return g;
            }
        }
        gaps.last().map_or(0.0, |g| g.0)
    };
    let sum_mean: f64 = mean.iter().sum();
    println!(
        "  w(goal) - max other: 5% {:+.3}, 50% {:+.3}, 95% {:+.3}; sum of the mean {:+.3}",
        q(0.05),
        q(0.5),
        q(0.95),
        sum_mean
    );
}

struct Args {
    person: Person,
    goal: (usize, usize),
    repeat: usize,
    seed: u64,
    max_shown: usize,
    quick: bool,
    dump: Option<usize>,
    feature_candidates: bool,
    lapse: f64,
    /// `--nearness DECAY`: the grid's nearness features instead of one per cell.
    nearness: Option<f64>,
    /// `--ellipses NAME`: resample-move's ellipses (the stuck study pinned `fitted`).
    ellipses: ibps::Ellipses,
    /// `--cant-tell-newer`: the newer demonstration becomes the best on "can't tell" (the
    /// default's since the ties study; off, as the stuck study ran, unless given).
    cant_tell_newer: bool,
    stuck: Option<String>,
}

fn parse() -> Result<Args> {
    let mut a = Args {
        person: Person::Careful,
        goal: (0, 4),
        repeat: 0,
        seed: 0,
        max_shown: 60,
        quick: false,
        dump: None,
        feature_candidates: false,
        lapse: 0.0,
        nearness: None,
        ellipses: ibps::Ellipses::Fitted,
        cant_tell_newer: false,
        stuck: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().with_context(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--person" => {
                a.person = match value()?.as_str() {
                    "careful" => Person::Careful,
                    "naive" => Person::Naive,
                    "mistaken" => Person::Mistaken,
                    other => bail!("--person: `{other}` (careful, naive or mistaken)"),
                }
            }
            "--goal" => {
                let v = value()?;
                let (r, c) = v
                    .split_once(',')
                    .with_context(|| format!("--goal: `{v}` is not ROW,COL"))?;
                a.goal = (
                    r.trim().parse().context("--goal: row")?,
                    c.trim().parse().context("--goal: column")?,
                );
                if a.goal.0 > 4 || a.goal.1 > 4 {
                    bail!("--goal: {v} is outside the 5 x 5 grid");
                }
            }
            "--repeat" => a.repeat = value()?.parse().context("--repeat: not an integer")?,
            "--seed" => a.seed = value()?.parse().context("--seed: not an integer")?,
            "--max-shown" => {
                a.max_shown = value()?.parse().context("--max-shown: not an integer")?
            }
            "--quick" => a.quick = true,
            "--feature-candidates" => a.feature_candidates = true,
            "--lapse" => a.lapse = value()?.parse().context("--lapse: not a number")?,
            "--nearness" => {
                a.nearness = Some(value()?.parse().context("--nearness: not a number")?)
            }
            "--ellipses" => a.ellipses = value()?.parse()?,
            "--cant-tell-newer" => a.cant_tell_newer = true,
            "--stuck" => a.stuck = Some(value()?),
            "--dump" => a.dump = Some(value()?.parse().context("--dump: not an integer")?),
            other => bail!(
                "unknown flag `{other}` (flags: --person P, --goal ROW,COL, --repeat K, --seed S, --max-shown M, --quick, --dump N, --feature-candidates, --lapse EPS, --nearness DECAY, --ellipses fitted|mixed, --stuck FILE)"
            ),
        }
    }
    Ok(a)
}

/// What one session showed, summed up for the classification of docs/teach.md.
#[derive(Default)]
struct Summary {
    taught: Option<usize>,
    /// The first demonstration (a random walk) ends at the goal.
    first_ends_at_goal: bool,
    /// Steps of the first demonstration at the goal.
    first_at_goal: usize,
    /// Demonstrations of a policy whose arrows lead to the goal, and their verdicts (better,
    /// worse, can't tell).
    goal_shown: [usize; 3],
    /// Of those, judged "worse" when the careful rule says "better" (the mistaken person's swap).
    goal_flipped: usize,
    /// Verdicts that differ from the careful rule's.
    flips: usize,
    /// "Better" verdicts after the first demonstration.
    betters: usize,
    /// Over the last 30 demonstrations (or all, if fewer): the share asked for a policy whose
    /// arrows end in the cell where the best so far ended, the mean chance that the asked
    /// policy is called better, and the mean EUS of the asked policy minus the optimum's.
    same_end: f64,
    p_asked: f64,
    p_optimum: f64,
    eus_gap: f64,
    /// The smallest ESS after an update, and the rejuvenations.
    min_ess: f64,
    /// At the end: the posterior mean at the goal, its rank among the cells, the weight of the
    /// particles whose highest cell is the goal.
    goal_mean: f64,
    goal_rank: usize,
    p_goal_top: f64,
}

impl Summary {
    /// The stall's kind, from the numbers (docs/teach.md, "Why sessions get stuck").
    fn kind(&self, person: Person) -> &'static str {
        if person == Person::Naive && self.first_ends_at_goal {
            "first ends at the goal: never better"
        } else if self.goal_flipped > 0 {
            "goal shown, judged worse by a swap"
        } else if person == Person::Naive && self.first_at_goal > 0 && self.goal_rank >= 20 {
            "naive better read against a goal visit"
        } else if self.same_end >= 0.5 {
            "settled next to it: near-duplicates"
        } else {
            "other"
        }
    }
}

#[allow(clippy::too_many_lines)]
fn session(args: &Args, print: bool) -> Result<Summary> {
    // the learner's default on the grid (its 60 steps, the discount fitted to them); with
    // --quick the study's "quick, no dead ends, c = 1/2" (gamma = 0.95, the page's)
    let mut settings = Settings::DEFAULT;
    settings.select.horizon = 60;
    settings.select.samples = 10;
    // `fitted` as the stuck study ran, unless told otherwise
    settings.posterior.ellipses = args.ellipses;
    // the discount the default fitted to the horizon when the study ran, max(0.95, 1 - 2/H)
    settings.select.gamma = (1.0 - 2.0 / settings.select.horizon as f64).max(0.95);
    if args.quick {
        settings.select.gamma = 0.95;
    }
    settings.select.feature_candidates = args.feature_candidates;
    settings.select.cant_tell_newer = args.cant_tell_newer;
    settings.posterior.lapse = args.lapse;
    let seed = session_seed(args.seed, args.goal, args.repeat);
    let world = GridWorld {
        goal: args.goal,
        ..GridWorld::paper()
    };
    let cells = world.build()?;
    let mdp = match args.nearness {
        None => cells.clone(),
        Some(decay) => world.build_nearness(decay)?,
    };
    let horizon = settings.select.horizon;
    let optimal = policy_iteration(
        &cells,
        &cells.reward(&world.true_utility())?,
        &settings.select.pi(),
    )?;
    let mut judge = ScriptedPerson::new(args.person, world.clone(), stream(seed, &[role::EXPERT]));
    let careful = ScriptedPerson::new(Person::Careful, world.clone(), stream(seed, &[]));
    let mut learner = Learner::new(mdp.clone(), settings, seed)?;
    let mut rng = stream(seed, &[role::WORLD]);
    let mut best = sample_trajectory(&mdp, &Behaviour::UniformRandom, horizon, &mut rng);
    learner.tell(&learner.features(&best)?, None)?;
    let mut shown = 1;
    let mut best_at = 1;
    let goal = world.goal_state();
    let mut sum = Summary {
        first_ends_at_goal: best.last() == Some(&goal),
        first_at_goal: best.iter().filter(|&&s| s == goal).count(),
        min_ess: f64::INFINITY,
        ..Summary::default()
    };
    // per demonstration: (asked ends where the best ended, P(asked better), P(optimum better),
    // EUS gap)
    let mut recent: Vec<(bool, f64, f64, f64)> = Vec::new();
    if print {
        println!(
            "the first demonstration (a random walk) ends at {}, score {:.3}, {} of its {} steps at the goal",
            cell(&world, best.last().copied()),
            score(&world, &best),
            sum.first_at_goal,
            best.len()
        );
        println!(
            "goal {:?}, repeat {}, person {}, gamma {:.4}; the true optimum's arrows end at {}",
            args.goal,
            args.repeat,
            args.person.name(),
            settings.select.gamma,
            cell(&world, destination(&world, &optimal))
        );
        println!(
            "n | verdict | demo end, score | best (#) end, score | asked ends at, leads, P(better) | optimum P(better) | EUS asked, optimum; candidates (to the goal) | P(goal top) | ESS | mean's top cell, goal rank, mean at goal | answer ends at"
        );
    }
    // a particle's utility of each cell (its weights themselves for one feature per cell)
    let of_cells = |w: &[f64]| -> Result<Vec<f64>> { Ok(mdp.reward(w)?) };
    let p_goal_top = |post: &ibps::Posterior| -> Result<f64> {
        let mut top = Vec::with_capacity(post.n_particles());
        for i in 0..post.n_particles() {
            let r = of_cells(post.point(i))?;
            top.push((0..r.len()).all(|k| r[k] <= r[goal]));
        }
        Ok((0..post.n_particles())
            .filter(|&i| top[i])
            .map(|i| post.weights()[i])
            .sum::<f64>()
            / post.weights().iter().sum::<f64>())
    };
    sum.taught = loop {
        let answer = learner.best_policy();
        if leads_to_goal(&world, &answer) {
            break Some(shown);
        }
        if shown >= args.max_shown {
            break None;
        }
        let Some(sel) = learner.selection()? else {
            bail!("no selection after the first demonstration");
        };
        let behaviour = Behaviour::Policy(sel.policy.clone());
        let asked = &sel.policy;
        // the selection's view: EUS_NL of the chosen policy and of the optimum
        let post = learner.posterior();
        let u_best = learner.u_best().context("no best so far")?.to_vec();
        let eus_asked = ibps::criteria::eus_nl(post, &learner.expected_features(asked), &u_best);
        let eus_opt = ibps::criteria::eus_nl(post, &learner.expected_features(&optimal), &u_best);
        let to_goal = sel
            .candidates
            .iter()
            .filter(|c| destination(&world, &c.policy) == Some(goal))
            .count();
        let top_before = p_goal_top(post)?;
        let p_asked = p_better(&world, &mdp, args.person, asked, &best, horizon, 400);
        let p_opt = p_better(&world, &mdp, args.person, &optimal, &best, horizon, 400);
        let states = sample_trajectory(&mdp, &behaviour, horizon, &mut rng);
        let (new, old) = (
            Shown {
                states: &states,
                u: &[],
            },
            Shown {
                states: &best,
                u: &[],
            },
        );
        let verdict = judge.judge(new, old);
        let rule = careful.clone().judge(new, old);
        let leads = leads_to_goal(&world, asked);
        if args.person != Person::Naive && verdict != rule {
            sum.flips += 1;
        }
        if leads {
            let k = match verdict {
                Verdict::Better => 0,
                Verdict::Worse => 1,
                Verdict::CantTell => 2,
            };
            sum.goal_shown[k] += 1;
            if args.person == Person::Mistaken
                && rule == Verdict::Better
                && verdict == Verdict::Worse
            {
                sum.goal_flipped += 1;
            }
        }
        if verdict == Verdict::Better {
            sum.betters += 1;
        }
        recent.push((
            destination(&world, asked) == best.last().copied(),
            p_asked,
            p_opt,
            eus_asked - eus_opt,
        ));
        let report = learner.tell(&learner.features(&states)?, Some(verdict))?;
        if let Some(r) = report {
            sum.min_ess = sum.min_ess.min(r.ess);
        }
        shown += 1;
        let mean = of_cells(&learner.posterior_mean())?;
        let top = (0..mean.len())
            .max_by(|&a, &b| mean[a].total_cmp(&mean[b]))
            .unwrap_or(0);
        let rank = 1 + mean.iter().filter(|&&x| x > mean[goal]).count();
        sum.goal_mean = mean[goal];
        sum.goal_rank = rank;
        if print {
            println!(
                "{shown} | {verdict:?} | {}, {:.3} | ({best_at}) {}, {:.3} | {}, {leads}, {:.2} | {:.2} | {eus_asked:.3}, {eus_opt:.3}; {} ({to_goal}) | {top_before:.3} | {} | {}, {rank}, {:+.3} | {}",
                cell(&world, states.last().copied()),
                score(&world, &states),
                cell(&world, best.last().copied()),
                score(&world, &best),
                cell(&world, destination(&world, asked)),
                p_asked,
                p_opt,
                sel.candidates.len(),
                report.map_or("-".into(), |r| format!(
                    "{:.0}{}",
                    r.ess,
                    if r.rejuvenated { " r" } else { "" }
                )),
                cell(&world, Some(top)),
                mean[goal],
                cell(&world, destination(&world, &learner.best_policy())),
            );
        }
        if args.dump == Some(shown) {
            dump(&learner, goal);
        }
        if learner.belief().takes_best(verdict) {
            best = states;
            best_at = shown;
        }
    };
    sum.p_goal_top = p_goal_top(learner.posterior())?;
    let tail = &recent[recent.len().saturating_sub(30)..];
    let n = tail.len().max(1) as f64;
    sum.same_end = tail.iter().filter(|x| x.0).count() as f64 / n;
    sum.p_asked = tail.iter().map(|x| x.1).sum::<f64>() / n;
    sum.p_optimum = tail.iter().map(|x| x.2).sum::<f64>() / n;
    sum.eus_gap = tail.iter().map(|x| x.3).sum::<f64>() / n;
    let setting = StudySetting {
        nearness: args.nearness,
        ..StudySetting::pairwise("", settings)
    };
    let study = teach_setting(args.person, args.goal, &setting, seed, args.max_shown)?;
    if sum.taught != study {
        bail!(
            "the trace ({:?}) does not follow the study's session ({study:?})",
            sum.taught
        );
    }
    Ok(sum)
}

/// A listed session: the person, the goal `(row, col)` and the repeat.
type Listed = (Person, (usize, usize), usize);

/// The sessions of a stuck list as the teach study prints it (`stuck: LABEL / PERSON / goal
/// (row R, col C) / repeat K`), each line's person, goal and repeat.
fn read_stuck(path: &str) -> Result<Vec<Listed>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {path}"))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let Some(rest) = line.strip_prefix("stuck: ") else {
            continue;
        };
        let bad = || format!("{path}:{}: not a stuck line: {line}", i + 1);
        let parts: Vec<&str> = rest.split(" / ").collect();
        let [.., person, goal, repeat] = parts.as_slice() else {
            bail!(bad());
        };
        let person = match *person {
            "careful" => Person::Careful,
            "naive" => Person::Naive,
            "mistaken" => Person::Mistaken,
            _ => bail!(bad()),
        };
        let nums: Vec<usize> = goal
            .split(|c: char| !c.is_ascii_digit())
            .filter(|t| !t.is_empty())
            .map(|t| t.parse())
            .collect::<Result<_, _>>()
            .with_context(bad)?;
        let [row, col] = nums.as_slice() else {
            bail!(bad());
        };
        let repeat = repeat
            .strip_prefix("repeat ")
            .with_context(bad)?
            .parse()
            .with_context(bad)?;
        out.push((person, (*row, *col), repeat));
    }
    Ok(out)
}

fn run() -> Result<()> {
    let args = parse()?;
    let Some(path) = &args.stuck else {
        let sum = session(&args, true)?;
        println!("taught at: {:?}", sum.taught);
        return Ok(());
    };
    println!(
        "| person | goal | repeat | taught | kind | first ends at goal, steps at goal | goal shown (better, worse, can't tell) | swaps on the goal, all | betters | last 30: ends where best did, P(asked better), P(optimum better), EUS asked - optimum | min ESS | goal: mean, rank, P(top) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mut kinds: Vec<(String, usize)> = Vec::new();
    for (person, goal, repeat) in read_stuck(path)? {
        let one = Args {
            person,
            goal,
            repeat,
            stuck: None,
            ..args
        };
        let s = session(&one, false)?;
        let kind = s.kind(person);
        let label = format!("{} / {kind}", person.name());
        match kinds.iter_mut().find(|k| k.0 == label) {
            Some(k) => k.1 += 1,
            None => kinds.push((label, 1)),
        }
        println!(
            "| {} | {},{} | {repeat} | {:?} | {kind} | {}, {} | {}, {}, {} | {}, {} | {} | {:.2}, {:.2}, {:.2}, {:+.4} | {:.0} | {:+.3}, {}, {:.3} |",
            person.name(),
            goal.0,
            goal.1,
            s.taught,
            s.first_ends_at_goal,
            s.first_at_goal,
            s.goal_shown[0],
            s.goal_shown[1],
            s.goal_shown[2],
            s.goal_flipped,
            s.flips,
            s.betters,
            s.same_end,
            s.p_asked,
            s.p_optimum,
            s.eus_gap,
            s.min_ess,
            s.goal_mean,
            s.goal_rank,
            s.p_goal_top,
        );
    }
    println!();
    for (k, n) in kinds {
        println!("{n} x {k}");
    }
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("stuck_trace: {e:#}");
            ExitCode::FAILURE
        }
    }
}
