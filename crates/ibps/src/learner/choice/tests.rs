use super::*;
use crate::env::GridWorld;
use crate::expert::SimulatedExpert;
use crate::learner::Settings;
use crate::noise::Noise;
use crate::rng::stream;
use crate::select::equivalent;
use crate::sphere::dot;

/// Posterior mean on the circle of a likelihood `f(w)` under the uniform prior, by the
/// trapezoid rule in the angle.
fn circle_mean(f: impl Fn(&[f64]) -> f64) -> [f64; 2] {
    let k = 100_000;
    let (mut num, mut den) = ([0.0; 2], 0.0);
    for i in 0..k {
        let t = 2.0 * std::f64::consts::PI * i as f64 / k as f64;
        let w = [t.cos(), t.sin()];
        let p = f(&w);
        num[0] += p * w[0];
        num[1] += p * w[1];
        den += p;
    }
    [num[0] / den, num[1] / den]
}

/// A belief on the circle weighting 40,000 prior particles, never rejuvenated, under the
/// binary answer model (`cant_tell = 0`), whose "better" has probability `P_A(z)`.
fn circle_belief(seed: u64) -> Belief {
    let mut settings = Settings::DEFAULT;
    settings.agent_noise = Noise::RidgeIntegrated(0.5);
    settings.posterior.particles = 40_000;
    settings.posterior.rejuvenate = false;
    settings.posterior.cant_tell = 0.0;
    Belief::new(2, settings, seed).unwrap()
}

/// The choice among the best so far `u_0` and two new demonstrations, told as its pairwise
/// tells, weights the particles by the rank-breaking likelihood: the product, over the others,
/// of the chosen one beating each. Checked against quadrature on the circle for each answer.
#[test]
fn a_choice_weights_the_particles_by_the_rank_breaking_likelihood_on_the_circle() {
    let noise = Noise::RidgeIntegrated(0.5);
    let u = [[0.2, 0.1], [0.9, -0.3], [-0.1, 0.7]];
    let p = |w: &[f64], a: usize, b: usize| noise.p(dot(w, &u[a]) - dot(w, &u[b]));
    type Likelihood<'a> = Box<dyn Fn(&[f64]) -> f64 + 'a>;
    let cases: [(Choice, Likelihood<'_>); 3] = [
        // the second new one (u[2]) beats the best so far and the first new one
        (Choice::New(1), Box::new(|w| p(w, 2, 0) * p(w, 2, 1))),
        (Choice::New(0), Box::new(|w| p(w, 1, 0) * p(w, 1, 2))),
        // the best so far beats both
        (Choice::Kept, Box::new(|w| p(w, 0, 1) * p(w, 0, 2))),
    ];
    for (choice, likelihood) in cases {
        let mut belief = circle_belief(7);
        belief.tell(&u[0], None).unwrap();
        let reports = belief
            .tell_choice(&[u[1].to_vec(), u[2].to_vec()], choice)
            .unwrap();
        assert_eq!(reports.len(), 2);
        assert_eq!(belief.n_demonstrations(), 3);
        let exact = circle_mean(likelihood);
        let mean = belief.posterior().mean();
        for j in 0..2 {
            assert!(
                (mean[j] - exact[j]).abs() < 0.01,
                "{choice:?}, coordinate {j}: particles {} vs quadrature {}",
                mean[j],
                exact[j]
            );
        }
        // the best so far is the chosen one
        let best = belief.u_best().unwrap();
        let want: &[f64] = match choice {
            Choice::New(c) => &u[c + 1],
            _ => &u[0],
        };
        assert_eq!(best, want);
    }
    // the uninformative prior is not the answer: the cases move the mean
    let prior = circle_belief(7).posterior().mean();
    assert!(prior.iter().all(|x| x.abs() < 0.02), "{prior:?}");
}

#[test]
fn a_choice_stands_for_the_pairwise_tells_and_bad_ones_are_refused() {
    use Verdict::*;
    assert_eq!(
        Choice::New(1).tells(3).unwrap(),
        vec![(1, Better), (0, Worse), (2, Worse)]
    );
    assert_eq!(Choice::Kept.tells(2).unwrap(), vec![(0, Worse), (1, Worse)]);
    assert_eq!(
        Choice::CantTell.tells(2).unwrap(),
        vec![(0, CantTell), (1, CantTell)]
    );
    assert_eq!(Choice::New(0).tells(1).unwrap(), vec![(0, Better)]);
    assert!(Choice::New(3).tells(3).is_err());
    assert!(Choice::Kept.tells(0).is_err());
    assert_eq!("1".parse::<Choice>().unwrap(), Choice::New(1));
    assert_eq!("kept".parse::<Choice>().unwrap(), Choice::Kept);
    assert!("-1".parse::<Choice>().is_err());
    assert_eq!("cant_tell".parse::<Choice>().unwrap(), Choice::CantTell);
    assert!("x".parse::<Choice>().is_err());
    assert_eq!(
        serde_json::to_string(&Choice::New(2)).unwrap(),
        r#"{"new":2}"#
    );
    // a bad choice or a bad demonstration leaves the belief as it was
    let mut belief = circle_belief(1);
    assert!(belief.tell_choice(&[vec![0.1, 0.2]], Choice::Kept).is_err());
    belief.tell(&[0.2, 0.1], None).unwrap();
    let before = belief.posterior().mean();
    assert!(
        belief
            .tell_choice(&[vec![0.1, 0.2]], Choice::New(1))
            .is_err()
    );
    assert!(
        belief
            .tell_choice(&[vec![0.1, 0.2], vec![f64::NAN, 0.0]], Choice::Kept)
            .is_err()
    );
    assert_eq!(belief.n_demonstrations(), 1);
    assert_eq!(belief.posterior().mean(), before);
}

/// A noiseless simulated expert's tournament names the demonstration of highest true utility,
/// the best so far when none beats it.
#[test]
fn the_tournament_names_the_best_of_a_noiseless_experts() {
    let mut e = SimulatedExpert::new(&[1.0, 0.0], Noise::Noiseless, stream(1, &[])).unwrap();
    let show = |u: &'static [f64]| Shown { states: &[], u };
    let (lo, mid, hi): (&[f64], &[f64], &[f64]) = (&[0.1, 0.0], &[0.5, 0.0], &[0.9, 0.0]);
    assert_eq!(e.choose(&[show(lo), show(hi)], show(mid)), Choice::New(1));
    assert_eq!(e.choose(&[show(hi), show(lo)], show(mid)), Choice::New(0));
    assert_eq!(e.choose(&[show(lo), show(lo)], show(mid)), Choice::Kept);
    assert_eq!(
        e.choose(&[show(mid), show(hi), show(lo)], show(lo)),
        Choice::New(1)
    );
}

fn small() -> Settings {
    let mut s = Settings::default();
    s.posterior.particles = 400;
    s.posterior.thin = 5;
    s.select.restarts = 8;
    s.select.samples = 2;
    s.select.horizon = 60;
    s.select.no_dead_ends = true;
    s
}

/// A learner on the grid world after a few pairwise interactions.
fn trained(seed: u64) -> Learner {
    let world = GridWorld::paper();
    let mdp = world.build().unwrap();
    let mut learner = Learner::new(mdp.clone(), small(), seed).unwrap();
    let mut expert = SimulatedExpert::new(
        &world.true_utility(),
        Noise::RidgeIntegrated(0.25),
        stream(seed, &[role::EXPERT]),
    )
    .unwrap();
    let mut rng = stream(seed, &[role::WORLD]);
    super::super::run_simulated(&mdp, &mut learner, &mut expert, 3, &mut rng, &mut ()).unwrap();
    learner
}

#[test]
fn a_set_of_one_is_the_pairwise_ask_and_larger_sets_are_distinct_and_greedy() {
    let learner = trained(4);
    assert_eq!(learner.ask_set(1).unwrap(), vec![learner.ask().unwrap()]);
    assert!(learner.ask_set(0).is_err());
    let sel = learner.set_selection(3).unwrap().unwrap();
    assert_eq!(
        sel,
        learner.set_selection(3).unwrap().unwrap(),
        "deterministic"
    );
    assert_eq!(
        sel.policies.len(),
        3,
        "the grid world has behaviours enough"
    );
    assert_eq!(
        Behaviour::Policy(sel.policies[0].clone()),
        learner.ask().unwrap()
    );
    let dead = learner.dead_ends();
    for (i, a) in sel.u_bars.iter().enumerate() {
        assert!(
            !dead.iter().any(|d| equivalent(a, d)),
            "member {i} is a dead end"
        );
        for b in &sel.u_bars[i + 1..] {
            assert!(!equivalent(a, b), "two members are equivalent");
        }
    }
    // the set EUS, recomputed, never decreases as members are added
    let scorer = crate::criteria::Scorer::new(learner.posterior(), learner.u_best().unwrap());
    for k in 1..=3 {
        let members: Vec<&[f64]> = sel.u_bars[..k].iter().map(Vec::as_slice).collect();
        assert!((scorer.eus_set(&members) - sel.set_eus[k - 1]).abs() < 1e-9);
    }
    assert!(sel.set_eus.windows(2).all(|w| w[1] >= w[0] - 1e-12));
}

#[test]
fn telling_a_choice_adds_each_demonstration_and_moves_the_best() {
    let mut learner = trained(5);
    let n = learner.n_demonstrations();
    let sel = learner.set_selection(2).unwrap().unwrap();
    let us = sel.u_bars.clone();
    // an out-of-range choice changes nothing
    assert!(learner.tell_choice(&us, Choice::New(2)).is_err());
    assert_eq!(learner.n_demonstrations(), n);
    let reports = learner.tell_choice(&us, Choice::New(1)).unwrap();
    assert_eq!(reports.len(), 2);
    assert_eq!(learner.n_demonstrations(), n + 2);
    assert_eq!(learner.u_best().unwrap(), us[1].as_slice());
    let verdicts = &learner.archive().verdicts;
    assert_eq!(
        &verdicts[verdicts.len() - 2..],
        &[Verdict::Better, Verdict::Worse]
    );
    // no dead ends: the chosen one is now the best, the other judged worse is not a dead end
    let dead = learner.dead_ends();
    assert!(dead.iter().any(|d| equivalent(d, &us[1])));
    assert!(!dead.iter().any(|d| equivalent(d, &us[0])));
    // replaying the archive gives the same learner
    let again = Learner::replay(
        learner.mdp().clone(),
        *learner.settings(),
        learner.seed(),
        &learner.history(),
    )
    .unwrap();
    assert_eq!(again.posterior().mean(), learner.posterior().mean());
}

#[test]
fn a_simulated_choosing_session_tells_each_demonstration_and_is_reproducible() {
    let world = GridWorld::paper();
    let mdp = world.build().unwrap();
    let session = || {
        let mut learner = Learner::new(mdp.clone(), small(), 9).unwrap();
        let mut expert = SimulatedExpert::new(
            &world.true_utility(),
            Noise::RidgeIntegrated(0.25),
            stream(9, &[role::EXPERT]),
        )
        .unwrap();
        let mut rng = stream(9, &[role::WORLD]);
        let mut steps = Vec::new();
        let mut watch = |l: &Learner, s: &Step<'_>| {
            steps.push((s.interaction, l.n_demonstrations(), s.verdict));
        };
        run_simulated_choosing(&mdp, &mut learner, &mut expert, 3, 11, &mut rng, &mut watch)
            .unwrap();
        (steps, learner.posterior().mean())
    };
    let (steps, mean) = session();
    assert_eq!(session(), (steps.clone(), mean));
    assert_eq!(steps.len(), 11, "11 tells, the last round of 2");
    for (i, &(interaction, shown, _)) in steps.iter().enumerate() {
        assert_eq!(interaction, i + 1);
        assert_eq!(shown, interaction + 1, "one demonstration per tell");
    }
    let mut learner = Learner::new(mdp.clone(), small(), 9).unwrap();
    let mut expert =
        SimulatedExpert::new(&world.true_utility(), Noise::Noiseless, stream(1, &[])).unwrap();
    let err = run_simulated_choosing(
        &mdp,
        &mut learner,
        &mut expert,
        0,
        1,
        &mut stream(1, &[]),
        &mut (),
    );
    assert!(err.is_err());
    // one demonstration at a time is the pairwise session
    let pairwise = |choosing: bool| {
        let mut learner = Learner::new(mdp.clone(), small(), 2).unwrap();
        let mut expert = SimulatedExpert::new(
            &world.true_utility(),
            Noise::RidgeIntegrated(0.25),
            stream(2, &[role::EXPERT]),
        )
        .unwrap();
        let mut rng = stream(2, &[role::WORLD]);
        if choosing {
            run_simulated_choosing(&mdp, &mut learner, &mut expert, 1, 5, &mut rng, &mut ())
        } else {
            super::super::run_simulated(&mdp, &mut learner, &mut expert, 5, &mut rng, &mut ())
        }
        .unwrap();
        learner.history()
    };
    assert_eq!(pairwise(true), pairwise(false));
}
