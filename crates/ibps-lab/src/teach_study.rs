//! The teach study (docs/teach.md, "Teach in ten: the study"): scripted persons teach the 5 x 5
//! grid world a goal cell, and the study counts the demonstrations they watch until the
//! learner's answer leads to the goal.
//!
//! A person sees whole demonstrations (the visited cells), not the learner's features, so the
//! persons judge by what they see, whatever the learner's discount:
//!
//! - **careful**: the demonstration's mean utility over its steps, `w(s) = 2^-d(s)` with `d` the
//!   Manhattan distance to the goal (the grid world's true utility, undiscounted): "better" when
//!   the new one's is higher, "worse" when lower, "can't tell" when equal;
//! - **naive**: "better" when the new demonstration ends closer to the goal than the best so
//!   far, "can't tell" otherwise (never "worse");
//! - **mistaken**: careful, but "better" and "worse" are swapped with probability 1/10.
//!
//! Shown `K` new demonstrations at once and asked which of them and the best so far is best
//! (docs/algorithm.md §11), the persons answer by the same scores ([`ScriptedPerson`]'s
//! [`Expert::choose`]): careful names the highest mean utility (the best so far when it ties
//! for the highest, "can't tell" when all are equal); naive names the one that ends closest to
//! the goal if it ends closer than the best so far, "can't tell" otherwise; mistaken answers
//! as careful but, with probability 1/10, names one of the `K` other demonstrations, uniformly
//! (a careful "can't tell" stays one). With `K = 1` these are the pairwise answers.
//!
//! The learner's answer [`leads_to_goal`] when following its policy's intended moves from the
//! start reaches the goal cell and its action there keeps the robot in the cell.

use anyhow::{Context, Result};
use ibps::env::GridWorld;
use ibps::mdp::{Behaviour, Mdp, Policy, sample_trajectory};
use ibps::rng::{Rng64, demonstration, derive, role, stream};
use ibps::{Choice, Expert, Grade, Learner, Pointing, Settings, Shown, Verdict};
use rand::RngExt;
use rayon::prelude::*;

/// How a scripted person judges.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Person {
    /// By the mean true utility of the cells visited.
    Careful,
    /// By how close the demonstration ends to the goal; "can't tell" otherwise.
    Naive,
    /// Careful, with "better" and "worse" swapped one time in ten.
    Mistaken,
}

impl Person {
    /// The three persons of the study.
    pub const ALL: [Person; 3] = [Person::Careful, Person::Naive, Person::Mistaken];

    /// The person's name in tables.
    pub fn name(&self) -> &'static str {
        match self {
            Person::Careful => "careful",
            Person::Naive => "naive",
            Person::Mistaken => "mistaken",
        }
    }
}

/// The chance that the mistaken person swaps "better" and "worse".
pub const MISTAKE_RATE: f64 = 0.1;

/// A scripted person teaching `world.goal`.
#[derive(Debug, Clone)]
pub struct ScriptedPerson {
    person: Person,
    world: GridWorld,
    rng: Rng64,
    /// The mistaken person's pointing mistakes (a stream of its own, so that pointing leaves
    /// the verdicts' draws as they are).
    point_rng: Rng64,
}

impl ScriptedPerson {
    /// A person of kind `person` with the goal of `world` in mind; `rng` draws the mistakes.
    pub fn new(person: Person, world: GridWorld, rng: Rng64) -> ScriptedPerson {
        let point_rng = stream(rng.clone().random::<u64>(), &[role::EXPERT]);
        ScriptedPerson {
            person,
            world,
            rng,
            point_rng,
        }
    }

    /// Where the person points as the step a demonstration went wrong, if anywhere: careful
    /// (and mistaken) at the step where holding the robot would have scored best, when that
    /// beats the whole demonstration (the first such step); naive at the first step of its
    /// closest approach to the goal, when it ends farther away. The mistaken person points at
    /// a step drawn uniformly instead one time in ten (one with a step after it). Never at the
    /// last step.
    pub fn point(&mut self, states: &[usize]) -> Option<usize> {
        if states.len() < 2 {
            return None;
        }
        let t = match self.person {
            Person::Naive => {
                let (t, d) = states
                    .iter()
                    .map(|&s| self.distance(s))
                    .enumerate()
                    .min_by_key(|&(t, d)| (d, t))?;
                (self.distance(*states.last()?) > d).then_some(t)?
            }
            Person::Careful | Person::Mistaken => {
                let whole = self.utility(states);
                let (mut best_t, mut best) = (None, whole);
                let mut held = states.to_vec();
                for t in 0..states.len() {
                    held[t..].fill(states[t]);
                    let score = self.utility(&held);
                    if score > best + 1e-12 {
                        (best_t, best) = (Some(t), score);
                    }
                    held[t..].copy_from_slice(&states[t..]);
                }
                best_t?
            }
        };
        if self.person == Person::Mistaken && self.point_rng.random::<f64>() < MISTAKE_RATE {
            return Some(self.point_rng.random_range(0..states.len() - 1));
        }
        Some(t)
    }

    fn distance(&self, s: usize) -> usize {
        let (r, c) = (s / self.world.cols, s % self.world.cols);
        r.abs_diff(self.world.goal.0) + c.abs_diff(self.world.goal.1)
    }

    /// The mean of `2^-d(s)` over the visited cells.
    fn utility(&self, states: &[usize]) -> f64 {
        let total: f64 = states
            .iter()
            .map(|&s| 0.5f64.powi(self.distance(s) as i32))
            .sum();
        total / states.len().max(1) as f64
    }

    fn careful(&self, new: &[usize], best: &[usize]) -> Verdict {
        let (a, b) = (self.utility(new), self.utility(best));
        if (a - b).abs() <= 1e-12 {
            Verdict::CantTell
        } else if a > b {
            Verdict::Better
        } else {
            Verdict::Worse
        }
    }
}

impl ScriptedPerson {
    /// The verdict of [`Expert::judge`] with a grade: "much" when the careful person's scores
    /// of the two demonstrations differ by at least `much`, "slightly" otherwise. The careful
    /// and the mistaken person grade (the mistaken one's swap turns the direction, not the
    /// grade); the naive person, who judges where a demonstration ends, does not.
    pub fn judge_graded(
        &mut self,
        new: Shown<'_>,
        best: Shown<'_>,
        much: f64,
    ) -> (Verdict, Option<Grade>) {
        let verdict = self.judge(new, best);
        let graded =
            self.person != Person::Naive && matches!(verdict, Verdict::Better | Verdict::Worse);
        let grade = graded.then(|| {
            let gap = (self.utility(new.states) - self.utility(best.states)).abs();
            if gap >= much {
                Grade::Much
            } else {
                Grade::Slightly
            }
        });
        (verdict, grade)
    }

    /// Careful's choice: the highest score, the best so far when it ties for the highest,
    /// "can't tell" when every score is equal.
    fn careful_choice(&self, new: &[Shown<'_>], best: Shown<'_>) -> Choice {
        let b = self.utility(best.states);
        let scores: Vec<f64> = new.iter().map(|s| self.utility(s.states)).collect();
        let same = |x: f64, y: f64| (x - y).abs() <= 1e-12;
        if scores.iter().all(|&a| same(a, b)) {
            return Choice::CantTell;
        }
        let (j, top) =
            scores
                .iter()
                .copied()
                .enumerate()
                .fold((0, f64::NEG_INFINITY), |acc, (j, a)| {
                    if a > acc.1 && !same(a, acc.1) {
                        (j, a)
                    } else {
                        acc
                    }
                });
        if top > b && !same(top, b) {
            Choice::New(j)
        } else {
            Choice::Kept
        }
    }
}

impl Expert for ScriptedPerson {
    fn choose(&mut self, new: &[Shown<'_>], best: Shown<'_>) -> Choice {
        match self.person {
            Person::Careful => self.careful_choice(new, best),
            Person::Naive => {
                let end = |xs: &[usize]| xs.last().map_or(usize::MAX, |&s| self.distance(s));
                let (j, closest) = new
                    .iter()
                    .enumerate()
                    .map(|(j, s)| (j, end(s.states)))
                    .min_by_key(|&(j, d)| (d, j))
                    .unwrap_or((0, usize::MAX));
                if closest < end(best.states) {
                    Choice::New(j)
                } else {
                    Choice::CantTell
                }
            }
            Person::Mistaken => {
                let c = self.careful_choice(new, best);
                if c == Choice::CantTell || self.rng.random::<f64>() >= MISTAKE_RATE {
                    return c;
                }
                // one of the K other options (the best so far counts as option K), uniformly
                let own = match c {
                    Choice::New(j) => j,
                    _ => new.len(),
                };
                let mut other = self.rng.random_range(0..new.len());
                if other >= own {
                    other += 1;
                }
                if other == new.len() {
                    Choice::Kept
                } else {
                    Choice::New(other)
                }
            }
        }
    }

    fn judge(&mut self, new: Shown<'_>, best: Shown<'_>) -> Verdict {
        match self.person {
            Person::Careful => self.careful(new.states, best.states),
            Person::Naive => {
                let end = |xs: &[usize]| xs.last().map_or(usize::MAX, |&s| self.distance(s));
                if end(new.states) < end(best.states) {
                    Verdict::Better
                } else {
                    Verdict::CantTell
                }
            }
            Person::Mistaken => {
                let v = self.careful(new.states, best.states);
                let wrong = self.rng.random::<f64>() < MISTAKE_RATE;
                match (v, wrong) {
                    (Verdict::Better, true) => Verdict::Worse,
                    (Verdict::Worse, true) => Verdict::Better,
                    (v, _) => v,
                }
            }
        }
    }
}

/// Where an intended move leads in `world` (up, down, left, right, stay; a wall keeps the robot
/// in place), without the slips of the dynamics.
fn intended(world: &GridWorld, s: usize, action: usize) -> usize {
    let (r, c) = (s / world.cols, s % world.cols);
    let (r, c) = match action {
        0 => (r.saturating_sub(1), c),
        1 => ((r + 1).min(world.rows - 1), c),
        2 => (r, c.saturating_sub(1)),
        3 => (r, (c + 1).min(world.cols - 1)),
        _ => (r, c),
    };
    world.state(r, c)
}

/// Whether following `policy`'s intended moves from the start reaches the goal and stays there
/// (the goal's action keeps the robot in the goal cell).
pub fn leads_to_goal(world: &GridWorld, policy: &Policy) -> bool {
    let goal = world.goal_state();
    let mut s = world.state(world.start.0, world.start.1);
    for _ in 0..world.rows * world.cols {
        if s == goal {
            break;
        }
        s = intended(world, s, policy.0[s]);
    }
    s == goal && intended(world, goal, policy.0[goal]) == goal
}

/// One teaching session: the number of demonstrations `person` watched (the first included)
/// when the learner's answer first led to `goal`, or `None` if it did not within `max_shown`.
///
/// # Errors
/// Errors of the grid world and of the learner (for example judgments it cannot reconcile).
pub fn teach(
    person: Person,
    goal: (usize, usize),
    settings: Settings,
    seed: u64,
    max_shown: usize,
) -> Result<Option<usize>> {
    teach_setting(
        person,
        goal,
        &StudySetting::pairwise("", settings),
        seed,
        max_shown,
    )
}

/// Where a session's demonstrations take their randomness (the slips of the grid's dynamics and
/// the uniformly random first behaviour's actions).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Draws {
    /// One stream for the whole session, `(seed, WORLD)`, drawn in order: the study's.
    #[default]
    Session,
    /// A stream per demonstration, [`ibps::rng::demonstration`], as the web page renders them,
    /// so that a session is the page's session with that seed, settings and grid.
    Page,
}

impl Draws {
    fn trajectory(
        &self,
        session: &mut Rng64,
        seed: u64,
        mdp: &Mdp,
        (behaviour, horizon): (&Behaviour, usize),
        (step, j): (usize, Option<usize>),
    ) -> Vec<usize> {
        match self {
            Draws::Session => sample_trajectory(mdp, behaviour, horizon, session),
            Draws::Page => {
                sample_trajectory(mdp, behaviour, horizon, &mut demonstration(seed, step, j))
            }
        }
    }
}

/// [`teach`] as the web page runs it ([`Draws::Page`]): the page's session with this seed, its
/// settings and the grid world (its nearness features when `nearness` is given), judged by
/// `person`. The browser test plays the careful person on the page and asserts this count.
///
/// # Errors
/// As [`teach`].
pub fn teach_as_the_page(
    person: Person,
    goal: (usize, usize),
    (settings, nearness): (Settings, Option<f64>),
    seed: u64,
    max_shown: usize,
) -> Result<Option<usize>> {
    let setting = StudySetting {
        nearness,
        ..StudySetting::page("", settings)
    };
    teach_setting(person, goal, &setting, seed, max_shown)
}

/// [`teach`] with the person shown `choose` new demonstrations at once and naming the best of
/// them and the best so far ([`Learner::ask_set`], [`Expert::choose`], [`Learner::tell_choice`]);
/// `choose = 1` is [`teach`]'s pairwise session exactly. Every demonstration shown counts as
/// one watched; the answer is checked after each choice, and the last choice shows no more
/// than the limit leaves.
///
/// # Errors
/// As [`teach`]; `choose` out of range.
pub fn teach_choosing(
    person: Person,
    goal: (usize, usize),
    settings: Settings,
    choose: usize,
    seed: u64,
    max_shown: usize,
) -> Result<Option<usize>> {
    let setting = StudySetting {
        choose,
        ..StudySetting::pairwise("", settings)
    };
    teach_setting(person, goal, &setting, seed, max_shown)
}

/// One session under `setting`: its learner settings, `choose` new demonstrations at a time,
/// the demonstrations drawn as `draws` says, pairwise verdicts graded by
/// [`ScriptedPerson::judge_graded`] at `grading` when it is given, and the person pointing
/// ([`ScriptedPerson::point`], [`Learner::tell_pointed`]) read as `pointing` says when it is
/// given, on the grid's nearness features when `nearness` is given (its label is not read):
/// the count of demonstrations watched, as [`teach`].
///
/// # Errors
/// As [`teach`].
pub fn teach_setting(
    person: Person,
    goal: (usize, usize),
    setting: &StudySetting,
    seed: u64,
    max_shown: usize,
) -> Result<Option<usize>> {
    let StudySetting {
        settings,
        choose,
        draws,
        grading,
        pointing,
        nearness,
        ..
    } = *setting;
    let world = GridWorld {
        goal,
        ..GridWorld::paper()
    };
    let mdp = match nearness {
        None => world.build()?,
        Some(decay) => world.build_nearness(decay)?,
    };
    let mut judge = ScriptedPerson::new(person, world.clone(), stream(seed, &[role::EXPERT]));
    let mut learner = Learner::new(mdp.clone(), settings, seed)?;
    let mut rng = stream(seed, &[role::WORLD]);
    let horizon = settings.select.horizon;
    let draw = |rng: &mut Rng64, learner: &Learner, behaviour: &Behaviour, j: Option<usize>| {
        let step = learner.n_demonstrations();
        draws.trajectory(rng, seed, &mdp, (behaviour, horizon), (step, j))
    };
    let mut best = draw(&mut rng, &learner, &Behaviour::UniformRandom, None);
    learner.tell(&learner.features(&best)?, None)?;
    let mut shown = 1;
    loop {
        if leads_to_goal(&world, &learner.best_policy()) {
            return Ok(Some(shown));
        }
        if shown >= max_shown {
            return Ok(None);
        }
        if choose > 1 {
            let k = choose.min(max_shown - shown);
            let behaviours = learner.ask_set(k)?;
            let states: Vec<Vec<usize>> = behaviours
                .iter()
                .enumerate()
                .map(|(j, b)| draw(&mut rng, &learner, b, Some(j)))
                .collect();
            let shown_now: Vec<Shown<'_>> =
                states.iter().map(|s| Shown { states: s, u: &[] }).collect();
            let choice = judge.choose(
                &shown_now,
                Shown {
                    states: &best,
                    u: &[],
                },
            );
            let us = states
                .iter()
                .map(|s| learner.features(s))
                .collect::<ibps::Result<Vec<_>>>()?;
            learner.tell_choice(&us, choice)?;
            shown += us.len();
            match choice {
                Choice::New(j) => best = states[j].clone(),
                // every one told "can't tell" in turn: the last becomes the best
                Choice::CantTell if settings.select.cant_tell_newer => {
                    best = states.last().cloned().unwrap_or(best)
                }
                _ => {}
            }
            continue;
        }
        let behaviour = learner.ask()?;
        let states = draw(&mut rng, &learner, &behaviour, None);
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
        let (verdict, grade) = match grading {
            None => (judge.judge(new, old), None),
            Some(much) => judge.judge_graded(new, old, much),
        };
        match pointing.and_then(|r| Some((r, judge.point(&states)?))) {
            Some((reading, t)) => learner.tell_pointed(&states, Some(verdict), t, reading)?,
            None => learner.tell_graded(&learner.features(&states)?, Some(verdict), grade)?,
        };
        shown += 1;
        if learner.belief().takes_best(verdict) {
            best = states;
        }
    }
}

/// One setting of the study.
#[derive(Debug, Clone)]
pub struct StudySetting {
    /// Its label in tables and figures.
    pub label: String,
    /// The learner's settings.
    pub settings: Settings,
    /// New demonstrations shown at once for a choice (1: the pairwise verdict).
    pub choose: usize,
    /// Where the demonstrations take their randomness.
    pub draws: Draws,
    /// With `Some(much)`, the persons grade their pairwise verdicts
    /// ([`ScriptedPerson::judge_graded`]); the learner reads the grades when its settings'
    /// `posterior.much` is positive.
    pub grading: Option<f64>,
    /// With `Some(reading)`, the persons also point at where a demonstration went wrong
    /// ([`ScriptedPerson::point`]), read by the learner as `reading` says.
    pub pointing: Option<Pointing>,
    /// With `Some(decay)`, the learner's features are the grid's nearness features
    /// ([`GridWorld::build_nearness`]) instead of one per cell.
    pub nearness: Option<f64>,
}

impl StudySetting {
    /// A setting with pairwise verdicts.
    pub fn pairwise(label: impl Into<String>, settings: Settings) -> StudySetting {
        StudySetting {
            label: label.into(),
            settings,
            choose: 1,
            draws: Draws::Session,
            grading: None,
            pointing: None,
            nearness: None,
        }
    }

    /// A setting with pairwise verdicts, each session the web page's ([`Draws::Page`]).
    pub fn page(label: impl Into<String>, settings: Settings) -> StudySetting {
        StudySetting {
            draws: Draws::Page,
            ..StudySetting::pairwise(label, settings)
        }
    }
}

/// One session of the study.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// Index of the setting.
    pub setting: usize,
    /// The person.
    pub person: Person,
    /// The goal cell `(row, col)`.
    pub goal: (usize, usize),
    /// Which repetition for this goal (0-based).
    pub repeat: usize,
    /// Demonstrations watched until the answer led to the goal (`None`: stuck, not within the
    /// limit).
    pub shown: Option<usize>,
    /// The learner's error, when the session stopped on one (counted as stuck).
    pub error: Option<String>,
}

/// The seed of a session: one per goal and repetition, shared by every setting and person, so
/// the settings are compared on the same first demonstrations and prior particles.
pub fn session_seed(master: u64, goal: (usize, usize), repeat: usize) -> u64 {
    derive(master, &[goal.0 as u64, goal.1 as u64, repeat as u64])
}

/// Every setting x person x goal cell of the 5 x 5 grid x repetition, in parallel (results do
/// not depend on the number of threads), in that order.
pub fn run_study(
    settings: &[StudySetting],
    master: u64,
    repeats: usize,
    max_shown: usize,
) -> Vec<Outcome> {
    let mut jobs = Vec::new();
    for s in 0..settings.len() {
        for person in Person::ALL {
            for row in 0..5 {
                for col in 0..5 {
                    for repeat in 0..repeats {
                        jobs.push((s, person, (row, col), repeat));
                    }
                }
            }
        }
    }
    jobs.into_par_iter()
        .map(|(s, person, goal, repeat)| {
            let seed = session_seed(master, goal, repeat);
            let setting = &settings[s];
            let result = teach_setting(person, goal, setting, seed, max_shown)
                .with_context(|| format!("goal {goal:?}, seed {seed}"));
            let (shown, error) = match result {
                Ok(shown) => (shown, None),
                Err(e) => (None, Some(format!("{e:#}"))),
            };
            Outcome {
                setting: s,
                person,
                goal,
                repeat,
                shown,
                error,
            }
        })
        .collect()
}

/// Quartiles of the demonstrations watched, a stuck session counting as more than any limit.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// Sessions.
    pub n: usize,
    /// Sessions that did not reach the goal within the limit (errors included).
    pub stuck: usize,
    /// Sessions that stopped on a learner error.
    pub errors: usize,
    /// 25%, 50% and 75% quantiles (`None`: above the limit, more than that share being stuck).
    pub quartiles: [Option<f64>; 3],
}

/// The `q`-quantile of sorted values by linear interpolation between order statistics
/// (Hyndman and Fan's type 7, R's default); `None` when it involves a stuck session.
fn quantile(sorted: &[Option<usize>], q: f64) -> Option<f64> {
    let h = (sorted.len() - 1) as f64 * q;
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    let (a, b) = (sorted[lo]? as f64, sorted[hi]? as f64);
    Some(a + (h - lo as f64) * (b - a))
}

/// The summary of `outcomes` (at least one).
pub fn summarize(outcomes: &[&Outcome]) -> Summary {
    let mut v: Vec<Option<usize>> = outcomes.iter().map(|o| o.shown).collect();
    // reached sessions first, in order; stuck ones (None) after every number
    v.sort_by_key(|x| (x.is_none(), *x));
    Summary {
        n: v.len(),
        stuck: v.iter().filter(|x| x.is_none()).count(),
        errors: outcomes.iter().filter(|o| o.error.is_some()).count(),
        quartiles: [0.25, 0.5, 0.75].map(|q| if v.is_empty() { None } else { quantile(&v, q) }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings() -> Settings {
        let mut s = Settings::default();
        s.select.cant_tell_newer = false;
        s.posterior.particles = 300;
        s.posterior.thin = 10;
        s.select.restarts = 5;
        s.select.samples = 2;
        s.select.horizon = 40;
        s
    }

    #[test]
    fn the_answer_leads_to_the_goal_only_along_the_arrows_and_stays_there() {
        let world = GridWorld::paper(); // start C3 (12), goal E1 (4)
        let mut pi = Policy(vec![4; 25]);
        assert!(!leads_to_goal(&world, &pi), "staying at the start");
        // up, up from 12 reaches 2; right, right reaches 4
        pi.0[12] = 0;
        pi.0[7] = 0;
        pi.0[2] = 3;
        pi.0[3] = 3;
        assert!(leads_to_goal(&world, &pi), "stay at the goal");
        pi.0[4] = 0; // up into the wall: still there
        assert!(leads_to_goal(&world, &pi));
        pi.0[4] = 2; // left: leaves the goal
        assert!(!leads_to_goal(&world, &pi));
        let centre = GridWorld {
            goal: (2, 2),
            ..GridWorld::paper()
        };
        assert!(!leads_to_goal(&centre, &Policy(vec![0; 25])));
        assert!(leads_to_goal(&centre, &Policy(vec![4; 25])));
    }

    #[test]
    fn the_persons_judge_as_described() {
        let world = GridWorld::paper();
        let rng = || stream(1, &[]);
        let shown = |states: &'static [usize]| Shown { states, u: &[] };
        let mut careful = ScriptedPerson::new(Person::Careful, world.clone(), rng());
        let mut naive = ScriptedPerson::new(Person::Naive, world.clone(), rng());
        // [12, 7, 2, 3] ends next to the goal; [12, 12, 12, 13] ends one cell closer than 12
        let near: &[usize] = &[12, 7, 2, 3];
        let far: &[usize] = &[12, 12, 12, 13];
        assert_eq!(careful.judge(shown(near), shown(far)), Verdict::Better);
        assert_eq!(careful.judge(shown(far), shown(near)), Verdict::Worse);
        assert_eq!(careful.judge(shown(far), shown(far)), Verdict::CantTell);
        assert_eq!(naive.judge(shown(near), shown(far)), Verdict::Better);
        assert_eq!(naive.judge(shown(far), shown(near)), Verdict::CantTell);
        // the mistaken person is wrong about one time in ten
        let mut mistaken = ScriptedPerson::new(Person::Mistaken, world, rng());
        let wrong = (0..2000)
            .filter(|_| mistaken.judge(shown(near), shown(far)) == Verdict::Worse)
            .count();
        assert!((140..260).contains(&wrong), "{wrong} of 2000");
    }

    #[test]
    fn the_persons_grade_by_the_gap_between_the_careful_scores() {
        let world = GridWorld::paper(); // goal E1 (4)
        let shown = |states: &'static [usize]| Shown { states, u: &[] };
        // scores (1/16 + 1/8 + 1/4 + 1/2) / 4 = 0.234 and (3/16 + 1/8) / 4 = 0.078: a gap of 0.156
        let near: &[usize] = &[12, 7, 2, 3];
        let far: &[usize] = &[12, 12, 12, 13];
        let mut careful = ScriptedPerson::new(Person::Careful, world.clone(), stream(1, &[]));
        let graded = |p: &mut ScriptedPerson, a, b, gap| p.judge_graded(shown(a), shown(b), gap);
        assert_eq!(
            graded(&mut careful, near, far, 0.1),
            (Verdict::Better, Some(Grade::Much))
        );
        assert_eq!(
            graded(&mut careful, far, near, 0.2),
            (Verdict::Worse, Some(Grade::Slightly))
        );
        assert_eq!(
            graded(&mut careful, far, far, 0.1),
            (Verdict::CantTell, None)
        );
        let mut naive = ScriptedPerson::new(Person::Naive, world.clone(), stream(1, &[]));
        assert_eq!(graded(&mut naive, near, far, 0.1), (Verdict::Better, None));
        // the mistaken person's swap keeps the grade, and grading draws what judging draws
        let mut a = ScriptedPerson::new(Person::Mistaken, world.clone(), stream(1, &[]));
        let mut b = ScriptedPerson::new(Person::Mistaken, world, stream(1, &[]));
        for _ in 0..200 {
            let (v, g) = graded(&mut a, near, far, 0.1);
            assert_eq!(v, b.judge(shown(near), shown(far)));
            assert_eq!(g, Some(Grade::Much));
        }
    }

    #[test]
    fn the_persons_point_where_holding_would_have_been_best() {
        let world = GridWorld::paper(); // goal E1 (4)
        // through 3 (next to the goal) and back to 12: holding at 3 (step 3) scores best
        let away: &[usize] = &[12, 7, 2, 3, 2, 7, 12];
        let mut careful = ScriptedPerson::new(Person::Careful, world.clone(), stream(1, &[]));
        assert_eq!(careful.point(away), Some(3));
        // a demonstration that only gets closer: nothing to point at
        assert_eq!(careful.point(&[12, 7, 2, 3, 4]), None);
        // naive: the first step of the closest approach when it ends farther
        let mut naive = ScriptedPerson::new(Person::Naive, world.clone(), stream(1, &[]));
        assert_eq!(naive.point(away), Some(3));
        assert_eq!(naive.point(&[12, 7, 2, 3, 3]), None);
        // mistaken: careful's step, but about one time in ten another one
        let mut mistaken = ScriptedPerson::new(Person::Mistaken, world, stream(1, &[]));
        let other = (0..2000)
            .filter(|_| mistaken.point(away) != Some(3))
            .count();
        assert!((100..300).contains(&other), "{other} of 2000");
    }

    #[test]
    fn the_persons_choose_as_described() {
        let world = GridWorld::paper(); // goal E1 (4)
        let rng = || stream(2, &[]);
        let shown = |states: &'static [usize]| Shown { states, u: &[] };
        let mut careful = ScriptedPerson::new(Person::Careful, world.clone(), rng());
        let mut naive = ScriptedPerson::new(Person::Naive, world.clone(), rng());
        let near: &[usize] = &[12, 7, 2, 3]; // ends next to the goal
        let mid: &[usize] = &[12, 12, 12, 13];
        let far: &[usize] = &[12, 12, 12, 11];
        let (n, m, f) = (shown(near), shown(mid), shown(far));
        assert_eq!(careful.choose(&[f, n], m), Choice::New(1));
        assert_eq!(careful.choose(&[n, f], m), Choice::New(0));
        assert_eq!(careful.choose(&[f, f], m), Choice::Kept);
        // a tie with the best so far keeps it; all equal is "can't tell"
        assert_eq!(careful.choose(&[f, n], n), Choice::Kept);
        assert_eq!(careful.choose(&[f, f], f), Choice::CantTell);
        // one new demonstration: the pairwise verdict
        for (a, b) in [(n, m), (m, n), (m, m)] {
            let v = careful.judge(a, b);
            assert_eq!(careful.choose(&[a], b), Choice::of_verdict(v));
        }
        assert_eq!(naive.choose(&[f, n], m), Choice::New(1));
        assert_eq!(naive.choose(&[f, m], n), Choice::CantTell);
        assert_eq!(naive.choose(&[m, m], f), Choice::New(0));
        // mistaken: careful nine times in ten, otherwise one of the others uniformly
        let mut mistaken = ScriptedPerson::new(Person::Mistaken, world, rng());
        let mut counts = [0usize; 3];
        for _ in 0..3000 {
            match mistaken.choose(&[f, n], m) {
                Choice::New(j) => counts[j] += 1,
                Choice::Kept => counts[2] += 1,
                Choice::CantTell => panic!("careful can tell these"),
            }
        }
        assert!((2600..2800).contains(&counts[1]), "{counts:?}");
        assert!(
            (100..200).contains(&counts[0]) && (100..200).contains(&counts[2]),
            "{counts:?}"
        );
        assert_eq!(mistaken.choose(&[f, f], f), Choice::CantTell);
    }

    #[test]
    fn a_choosing_session_counts_every_demonstration_and_is_reproducible() {
        let a = teach_choosing(Person::Careful, (0, 4), settings(), 2, 3, 40).unwrap();
        assert_eq!(
            a,
            teach_choosing(Person::Careful, (0, 4), settings(), 2, 3, 40).unwrap()
        );
        assert!(
            a.is_some(),
            "a careful person teaches the corner choosing among 2"
        );
        // one new demonstration at a time is the pairwise session
        assert_eq!(
            teach_choosing(Person::Careful, (0, 4), settings(), 1, 3, 40).unwrap(),
            teach(Person::Careful, (0, 4), settings(), 3, 40).unwrap()
        );
        // the limit is never passed
        for k in [2, 3] {
            if let Some(n) = teach_choosing(Person::Naive, (4, 0), settings(), k, 4, 5).unwrap() {
                assert!(n <= 5, "{n}");
            }
        }
    }

    #[test]
    fn quartiles_count_stuck_sessions_as_above_the_limit() {
        let o = |shown| Outcome {
            setting: 0,
            person: Person::Careful,
            goal: (0, 0),
            repeat: 0,
            shown,
            error: None,
        };
        let xs = [o(Some(4)), o(None), o(Some(2)), o(Some(10)), o(Some(6))];
        let s = summarize(&xs.iter().collect::<Vec<_>>());
        assert_eq!(s.stuck, 1);
        // sorted: 2, 4, 6, 10, stuck
        assert_eq!(s.quartiles, [Some(4.0), Some(6.0), Some(10.0)]);
        let ys = [o(None), o(None), o(Some(3))];
        let s = summarize(&ys.iter().collect::<Vec<_>>());
        assert_eq!(s.quartiles, [None, None, None]);
    }

    #[test]
    fn a_careful_person_teaches_the_corner_and_sessions_are_reproducible() {
        let a = teach(Person::Careful, (0, 4), settings(), 3, 40).unwrap();
        let b = teach(Person::Careful, (0, 4), settings(), 3, 40).unwrap();
        assert_eq!(a, b);
        assert!(
            a.is_some(),
            "a careful person teaches the corner within 40 demonstrations"
        );
        // Before any judgment the answer follows the prior's mean, which rarely leads to a
        // goal: over the 25 goals, most sessions need judgments.
        let at_once = (0..25)
            .filter(|k| teach(Person::Naive, (k / 5, k % 5), settings(), 5, 1).unwrap() == Some(1))
            .count();
        assert!(
            at_once <= 5,
            "{at_once} of 25 goals taught by the prior alone"
        );
    }
}
