//! No dead ends (docs/algorithm.md §5): after a "can't tell", the learner does not show the
//! same behaviour again; and ties (docs/algorithm.md §6): with `cant_tell_newer` the best so
//! far moves along "can't tell", and the dead ends follow it.

use ibps::belief::Belief;
use ibps::mdp::{Behaviour, sample_trajectory};
use ibps::rng::{role, stream};
use ibps::select::equivalent;
use ibps::{GridWorld, Learner, Settings, Verdict};

/// The web page's quick preset on the grid world.
fn quick(no_dead_ends: bool) -> Settings {
    // "can't tell" uninformative: the paper's selection then repeats itself
    let mut s = Settings::default();
    s.posterior.particles = 1000;
    s.select.restarts = 20;
    s.posterior.thin = 50;
    s.select.horizon = 60;
    s.select.no_dead_ends = no_dead_ends;
    s.select.cant_tell_newer = false;
    s.posterior.cant_tell = 0.0;
    s
}

/// A naive person: "better" when the new demonstration ends closer to the goal cell E1 than
/// the best so far, "can't tell" otherwise. Returns, per judgment, whether the learner showed
/// a policy equivalent to the one behind the best so far or to one judged "can't tell"
/// against it (a dead end), and the verdicts.
fn naive_session(settings: Settings, seed: u64, judgments: usize) -> (Vec<bool>, Vec<Verdict>) {
    let world = GridWorld::paper();
    let mdp = world.build().unwrap();
    let distance = |s: usize| (s / 5).abs_diff(0) + (s % 5).abs_diff(4);
    let mut learner = Learner::new(mdp.clone(), settings, seed).unwrap();
    let mut rng = stream(seed, &[role::WORLD]);
    let best_states = sample_trajectory(&mdp, &Behaviour::UniformRandom, 60, &mut rng);
    learner
        .tell(&learner.features(&best_states).unwrap(), None)
        .unwrap();
    let mut best_end = *best_states.last().unwrap();
    // the u_bar of the policy behind the best (none: the random walk), and those judged equal
    let (mut best_policy_u, mut judged_equal): (Option<Vec<f64>>, Vec<Vec<f64>>) = (None, vec![]);
    let (mut repeats, mut verdicts) = (Vec::new(), Vec::new());
    for _ in 0..judgments {
        let Behaviour::Policy(pi) = learner.ask().unwrap() else {
            panic!("a policy after the first demonstration")
        };
        let u_bar = learner.expected_features(&pi);
        repeats.push(
            best_policy_u
                .iter()
                .chain(&judged_equal)
                .any(|e| equivalent(e, &u_bar)),
        );
        let states = sample_trajectory(&mdp, &Behaviour::Policy(pi), 60, &mut rng);
        let end = *states.last().unwrap();
        let verdict = if distance(end) < distance(best_end) {
            Verdict::Better
        } else {
            Verdict::CantTell
        };
        learner
            .tell(&learner.features(&states).unwrap(), Some(verdict))
            .unwrap();
        if verdict == Verdict::Better {
            best_end = end;
            best_policy_u = Some(u_bar);
            judged_equal.clear();
        } else {
            // a "can't tell": with `cant_tell_newer` the new one is the best the person sees
            // next, and still tied to the ones before
            if settings.select.cant_tell_newer {
                best_end = end;
            }
            judged_equal.push(u_bar);
        }
        verdicts.push(verdict);
    }
    (repeats, verdicts)
}

#[test]
fn a_naive_person_is_never_shown_an_equal_demonstration_again() {
    let mut repeats_without = 0;
    for seed in 0..3 {
        let (without, _) = naive_session(quick(false), seed, 25);
        repeats_without += without.iter().filter(|&&r| r).count();
        let (with, verdicts) = naive_session(quick(true), seed, 25);
        assert!(
            with.iter().all(|&r| !r),
            "seed {seed}: a dead end at judgment {:?} ({verdicts:?})",
            with.iter().position(|&r| r)
        );
    }
    // The paper's selection, facing the same person, does repeat itself: what the switch is for
    // (61 of the 75 judgments when this test was written).
    assert!(repeats_without >= 20, "{repeats_without} repeats without");
}

#[test]
fn no_dead_ends_changes_nothing_while_nothing_would_repeat_and_replays_exactly() {
    // Without a "can't tell" and before any repeat, the two selections agree.
    let (a, _) = naive_session(quick(false), 1, 1);
    let (b, _) = naive_session(quick(true), 1, 1);
    assert_eq!(a, b);
    // A learner with the switch rebuilt from its history asks what the original asks.
    let world = GridWorld::paper();
    let mdp = world.build().unwrap();
    let mut l = Learner::new(mdp.clone(), quick(true), 3).unwrap();
    let mut rng = stream(3, &[role::WORLD]);
    for k in 0..6 {
        let b = l.ask().unwrap();
        let states = sample_trajectory(&mdp, &b, 60, &mut rng);
        let verdict = (k > 0).then_some(Verdict::CantTell);
        l.tell(&l.features(&states).unwrap(), verdict).unwrap();
    }
    let r = Learner::replay(mdp, *l.settings(), l.seed(), &l.history()).unwrap();
    assert_eq!(r.dead_ends(), l.dead_ends());
    assert_eq!(
        l.dead_ends().len(),
        5,
        "five can't-tells, the best a random walk"
    );
    assert_eq!(r.ask().unwrap(), l.ask().unwrap());
}

#[test]
fn with_the_newer_made_best_a_naive_person_still_meets_no_dead_end() {
    for seed in 0..3 {
        let mut s = quick(true);
        s.select.cant_tell_newer = true;
        let (with, verdicts) = naive_session(s, seed, 25);
        assert!(
            with.iter().all(|&r| !r),
            "seed {seed}: a dead end at judgment {:?} ({verdicts:?})",
            with.iter().position(|&r| r)
        );
    }
}

#[test]
fn cant_tell_moves_the_best_only_when_asked_and_the_ties_follow_it() {
    use Verdict::{Better, CantTell, Worse};
    // Verdicts on demonstrations 1 to 5. Kept: 2 beats 0, and 3 and 5 tie with 2. Newer: 1
    // ties with 0 and becomes the best, 2 beats 1, 3 ties with 2 and becomes the best, 4 loses
    // to 3, 5 ties with 3 and becomes the best: 5, 3 and 2 are tied; 1 and 0 are tied with
    // each other, not with the best (2 beat 1).
    let verdicts = [CantTell, Better, CantTell, Worse, CantTell];
    let u = |k: usize| vec![k as f64 / 10.0, 0.5, 1.0 - k as f64 / 10.0];
    for (newer, best, tied) in [(false, 2, vec![2, 3, 5]), (true, 5, vec![5, 2, 3])] {
        let mut s = Settings::DEFAULT;
        s.select.cant_tell_newer = newer;
        let mut b = Belief::new(3, s, 1).unwrap();
        assert!(b.tied_to_best().is_empty(), "nothing shown yet");
        b.tell(&u(0), None).unwrap();
        assert_eq!(b.tied_to_best(), vec![0]);
        for (k, &v) in verdicts.iter().enumerate() {
            b.tell(&u(k + 1), Some(v)).unwrap();
        }
        assert_eq!(b.archive().best, best, "newer = {newer}");
        assert_eq!(b.u_best().unwrap(), &u(best)[..]);
        assert_eq!(b.tied_to_best(), tied, "newer = {newer}");
    }
    // A choice answered "can't tell" tells each shown one "can't tell" in turn: the last shown
    // becomes the best.
    let mdp = GridWorld::paper().build().unwrap();
    let mut s = quick(true);
    s.select.cant_tell_newer = true;
    let mut l = Learner::new(mdp, s, 2).unwrap();
    let us: Vec<Vec<f64>> = (0..3)
        .map(|k| l.features(&[k, k + 1, k + 2]).unwrap())
        .collect();
    l.tell(&us[0], None).unwrap();
    l.tell_choice(&us[1..], ibps::Choice::CantTell).unwrap();
    assert_eq!(l.archive().best, 2);
    assert_eq!(l.belief().tied_to_best(), vec![2, 0, 1]);
}
