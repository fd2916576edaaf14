//! Whole sessions: determinism, replay, and learning on the grid world.

use ibps::rng::{role, stream};
use ibps::{GridWorld, InteractionRecord, Learner, Noise, Settings, SimulatedExpert, run_recorded};

fn small() -> Settings {
    let mut s = Settings::default();
    s.posterior.particles = 1000;
    s.posterior.thin = 20;
    s.select.restarts = 10;
    s.select.samples = 3;
    s
}

fn session(seed: u64, settings: Settings, t: usize) -> (Learner, Vec<InteractionRecord>) {
    let g = GridWorld::paper();
    let mdp = g.build().unwrap();
    let mut learner = Learner::new(mdp.clone(), settings, seed).unwrap();
    let mut expert = SimulatedExpert::new(
        &g.true_utility(),
        Noise::RidgeIntegrated(0.25),
        stream(seed, &[role::EXPERT]),
    )
    .unwrap();
    let mut world = stream(seed, &[role::WORLD]);
    let recs = run_recorded(&mdp, &mut learner, &mut expert, t, &mut world).unwrap();
    (learner, recs)
}

fn without_timing(recs: &[InteractionRecord]) -> String {
    recs.iter()
        .map(|r| {
            serde_json::to_string(&InteractionRecord {
                select_ms: 0.0,
                update_ms: 0.0,
                ..r.clone()
            })
            .unwrap()
        })
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn the_same_seed_gives_byte_identical_results() {
    let (a, ra) = session(7, small(), 12);
    let (b, rb) = session(7, small(), 12);
    assert_eq!(without_timing(&ra), without_timing(&rb));
    assert_eq!(a.posterior(), b.posterior());
    let (_, rc) = session(8, small(), 12);
    assert_ne!(without_timing(&ra), without_timing(&rc));
}

#[test]
fn results_do_not_depend_on_the_number_of_chain_threads() {
    // Two chains run on two threads here, or one thread on a one-core machine: same particles.
    let mut s = small();
    s.posterior.chains = 2;
    let (a, ra) = session(3, s, 10);
    let (b, rb) = session(3, s, 10);
    assert_eq!(without_timing(&ra), without_timing(&rb));
    assert!(
        ra.iter().any(|r| r.rejuvenated),
        "the test must exercise rejuvenation"
    );
    assert_eq!(a.posterior().points(), b.posterior().points());
}

#[test]
fn replaying_the_archive_rebuilds_the_same_learner() {
    let (a, _) = session(5, small(), 8);
    let b = Learner::replay(a.mdp().clone(), *a.settings(), a.seed(), &a.history()).unwrap();
    assert_eq!(a.posterior(), b.posterior());
    assert_eq!(a.archive(), b.archive());
    assert_eq!(a.ask().unwrap(), b.ask().unwrap());
    // ask changes nothing
    assert_eq!(a.ask().unwrap(), a.ask().unwrap());
}

#[test]
fn tell_rejects_bad_input_and_keeps_the_learner() {
    let (mut a, _) = session(5, small(), 2);
    let before = a.archive().clone();
    assert!(a.tell(&[0.0; 3], Some(ibps::Verdict::Better)).is_err());
    assert!(
        a.tell(&[f64::NAN; 25], Some(ibps::Verdict::Better))
            .is_err()
    );
    assert!(a.tell(&[0.04; 25], None).is_err());
    assert_eq!(a.archive(), &before);
}

#[test]
fn learns_a_near_optimal_grid_world_policy_in_60_interactions() {
    // M_E = M_A = 1/4, the defaults except 2,000 particles and a shorter chain (thin 50)
    // to keep the test fast. Threshold: the paper's Fig. 1.e shows this setting near the optimum
    // after 60 interactions; we ask for 90% of the optimal true utility on average over 4 seeds.
    // A uniformly random policy scores about 30% (checked below), so the bar can fail.
    let mut s = Settings::default();
    s.posterior.particles = 2000;
    s.posterior.thin = 50;
    let mut ratio = 0.0;
    let mut first = 0.0;
    let seeds = [11u64, 12, 13, 14];
    for &seed in &seeds {
        let (_, recs) = session(seed, s, 60);
        let last = recs.last().unwrap();
        ratio += last.true_utility / last.optimal_true_utility / seeds.len() as f64;
        first += recs[0].true_utility / recs[0].optimal_true_utility / seeds.len() as f64;
    }
    assert!(
        ratio >= 0.9,
        "mean fraction of the optimal true utility after 60 interactions: {ratio:.3}"
    );
    assert!(ratio > first, "no progress: {first:.3} -> {ratio:.3}");
    // the bar is meaningful: a random policy is far below it
    let g = GridWorld::paper();
    let mdp = g.build().unwrap();
    let mut rng = stream(1, &[]);
    let w = g.true_utility();
    let opt = {
        let pi = ibps::mdp::policy_iteration(&mdp, &w, &s.select.pi()).unwrap();
        ibps::sphere::dot(
            &w,
            &ibps::mdp::expected_features(&mdp, &pi, s.select.gamma, s.select.horizon, true),
        )
    };
    let random: f64 = (0..20)
        .map(|_| {
            let p = ibps::Policy(
                (0..25)
                    .map(|_| rand::RngExt::random_range(&mut rng, 0..5))
                    .collect(),
            );
            ibps::sphere::dot(
                &w,
                &ibps::mdp::expected_features(&mdp, &p, s.select.gamma, s.select.horizon, true),
            ) / opt
        })
        .sum::<f64>()
        / 20.0;
    assert!(random < 0.6, "random policies score {random:.3} of optimal");
}

#[test]
fn contradictory_verdicts_under_a_noiseless_agent_are_reported_and_lose_nothing() {
    let g = GridWorld::paper();
    let mdp = g.build().unwrap();
    // `noiseless` has no three-answer form
    let mut s = Settings::DEFAULT;
    s.agent_noise = Noise::Noiseless;
    s.posterior.cant_tell = 0.0;
    s.posterior.particles = 300;
    s.posterior.thin = 5;
    s.select.restarts = 3;
    s.select.samples = 1;
    let mut l = Learner::new(mdp, s, 1).unwrap();
    let mut a = vec![0.0; 25];
    a[12] = 1.0;
    let mut b = vec![0.0; 25];
    b[4] = 1.0;
    l.tell(&a, None).unwrap();
    l.tell(&b, Some(ibps::Verdict::Better)).unwrap(); // b > a
    let before = (l.archive().clone(), l.posterior().clone());
    // a again, now said to beat b: no utility explains both under a noiseless model
    let e = l.tell(&a, Some(ibps::Verdict::Better)).unwrap_err();
    assert!(matches!(e, ibps::Error::Inconsistent { .. }), "{e}");
    assert!(e.to_string().contains("noiseless"), "{e}");
    assert_eq!((l.archive().clone(), l.posterior().clone()), before);
    // the session goes on
    l.tell(&a, Some(ibps::Verdict::Worse)).unwrap();
    assert_eq!(l.archive().judgments.len(), 2);
}

#[test]
fn the_learners_judgments_are_its_archive_as_differences() {
    let (learner, _) = session(4, small(), 8);
    let a = learner.archive();
    assert_eq!(a.judgments.len(), 8);
    let mut d = ibps::posterior::Diffs::new(learner.mdp().dim());
    for j in &a.judgments {
        d.push(&a.trajectories[j.winner], &a.trajectories[j.loser]);
    }
    assert_eq!(learner.diffs(), &d);
}

/// Magnitudes a client may post as a trajectory's features: ordinary, tiny, at the bound, above
/// it, overflowing, and not numbers.
const HOSTILE: [f64; 14] = [
    0.0,
    1.0,
    -1.0,
    1e-300,
    5e-324,
    1e50,
    1e100,
    -1e100,
    1e200,
    1.7976931348623157e308,
    -1.7976931348623157e308,
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
];

#[test]
fn no_posted_feature_vector_makes_the_learner_panic_or_stick() {
    let mdp = GridWorld::paper().build().unwrap();
    let mut settings = Settings::default();
    settings.posterior.particles = 50;
    settings.posterior.thin = 2;
    settings.select.restarts = 2;
    settings.select.samples = 2;
    settings.select.horizon = 10;
    let fresh = Learner::new(mdp, settings, 1).unwrap();
    let bound = ibps::mdp::MAX_FEATURE;
    for a in HOSTILE {
        for b in HOSTILE {
            let mut l = fresh.clone();
            let told = l
                .tell(&[a; 25], None)
                .and_then(|_| l.tell(&[b; 25], Some(ibps::Verdict::Better)));
            let usable = |x: f64| x.abs() <= bound;
            match told {
                Ok(_) => assert!(usable(a) && usable(b), "{a} then {b} was accepted"),
                Err(e) => {
                    assert!(!(usable(a) && usable(b)), "{a} then {b}: {e}");
                    assert!(e.to_string().starts_with("u[0]: "), "{e}");
                }
            }
            // Whatever was refused, the learner goes on: the next demonstration and the answer.
            l.ask()
                .unwrap_or_else(|e| panic!("{a} then {b}: ask failed: {e}"));
            assert_eq!(l.best_policy().0.len(), 25);
        }
    }
}

#[test]
fn rows_count_the_demonstrations_shown_and_files_leave_out_what_is_derived() {
    let mut settings = Settings::default();
    settings.posterior.particles = 200;
    settings.posterior.thin = 5;
    settings.select.restarts = 3;
    settings.select.samples = 1;
    settings.select.horizon = 40;
    let (mut learner, recs) = session(4, settings, 3);
    // the first demonstration, then one per judgment
    assert_eq!(
        recs.iter().map(|r| r.shown).collect::<Vec<_>>(),
        vec![2, 3, 4]
    );
    let json = serde_json::to_string(&recs[0]).unwrap();
    assert!(!json.contains("shown"), "{json}");
    let back: InteractionRecord = serde_json::from_str(&json).unwrap();
    assert_eq!(back, recs[0]);
    // A session continued from where it stopped numbers its interactions from 1 again, but
    // the teacher has watched every demonstration: the row says so, and the file keeps it.
    let g = GridWorld::paper();
    let mut expert = SimulatedExpert::new(
        &g.true_utility(),
        Noise::RidgeIntegrated(0.25),
        stream(4, &[role::EXPERT, 1]),
    )
    .unwrap();
    let mdp = learner.mdp().clone();
    let mut world = stream(4, &[role::WORLD, 1]);
    let more = run_recorded(&mdp, &mut learner, &mut expert, 2, &mut world).unwrap();
    assert_eq!(
        more.iter()
            .map(|r| (r.interaction, r.shown))
            .collect::<Vec<_>>(),
        vec![(1, 5), (2, 6)]
    );
    let json = serde_json::to_string(&more[0]).unwrap();
    assert!(json.contains(r#""interaction":1,"shown":5,"#), "{json}");
    let back: InteractionRecord = serde_json::from_str(&json).unwrap();
    assert_eq!(back, more[0]);
}

#[test]
fn grades_are_kept_and_read_only_when_the_model_reads_them() {
    use ibps::{Grade, Verdict};
    let g = GridWorld::paper();
    let mdp = g.build().unwrap();
    let u0 = vec![0.04; 25];
    let mut u1 = vec![0.0; 25];
    u1[12] = 1.0;
    let tell = |settings: Settings, grade: Option<Grade>| {
        let mut l = Learner::new(mdp.clone(), settings, 5).unwrap();
        l.tell(&u0, None).unwrap();
        l.tell_graded(&u1, Some(Verdict::Better), grade).unwrap();
        l
    };
    // without the ratio a grade is recorded and the posterior is the plain verdict's
    let plain = tell(small(), None);
    let graded = tell(small(), Some(Grade::Much));
    assert_eq!(graded.posterior(), plain.posterior());
    assert_eq!(graded.archive().grades, vec![(0, Grade::Much)]);
    assert!(plain.archive().grades.is_empty());
    // with it, "much" and "slightly" give other posteriors
    let mut reads = small();
    reads.posterior.cant_tell = 0.5;
    reads.posterior.much = 2.0;
    let much = tell(reads, Some(Grade::Much));
    let slightly = tell(reads, Some(Grade::Slightly));
    let mean_at = |l: &Learner| l.posterior_mean()[12];
    assert!(
        mean_at(&much) > mean_at(&slightly),
        "{} vs {}",
        mean_at(&much),
        mean_at(&slightly)
    );
    assert_eq!(much.diffs().much, vec![0]);
    assert_eq!(slightly.diffs().slightly, vec![0]);
    // a grade goes with "better" or "worse" only, and a refused call changes nothing
    let mut l = tell(reads, None);
    let before = l.archive().clone();
    assert!(
        l.tell_graded(&u0, Some(Verdict::CantTell), Some(Grade::Much))
            .is_err()
    );
    assert_eq!(l.archive(), &before);
}

#[test]
fn pointing_adds_the_held_demonstration_over_the_whole_and_is_kept() {
    use ibps::learner::held_at;
    use ibps::{Pointing, Verdict};
    assert_eq!(held_at(&[3, 4, 9, 14], 1).unwrap(), vec![3, 4, 4, 4]);
    assert_eq!(held_at(&[3, 4, 9, 14], 3).unwrap(), vec![3, 4, 9, 14]);
    assert!(held_at(&[3, 4], 2).is_err());
    let mdp = GridWorld::paper().build().unwrap();
    let first = [12, 12, 12];
    let states = [12, 7, 2, 3, 8, 13];
    let mut l = Learner::new(mdp.clone(), small(), 5).unwrap();
    l.tell(&l.features(&first).unwrap(), None).unwrap();
    let before = l.diffs().len();
    l.tell_pointed(&states, Some(Verdict::Worse), 3, Pointing::Held)
        .unwrap();
    // the verdict's entry (best - new) and the pointing's (held - new)
    assert_eq!(l.diffs().len(), before + 2);
    let u = l.features(&states).unwrap();
    let held = l.features(&[12, 7, 2, 3, 3, 3]).unwrap();
    let want: Vec<f64> = held.iter().zip(&u).map(|(h, x)| h - x).collect();
    assert_eq!(l.diffs().get(before + 1), &want[..]);
    assert_eq!(l.archive().pointed, vec![(1, held, u.clone())]);
    // the pointing moves the posterior away from the plain verdict's
    let mut plain = Learner::new(mdp, small(), 5).unwrap();
    plain.tell(&plain.features(&first).unwrap(), None).unwrap();
    plain.tell(&u, Some(Verdict::Worse)).unwrap();
    assert_ne!(plain.posterior(), l.posterior());
    // pointing needs a verdict and a step inside the demonstration; a refusal changes nothing
    let archive = l.archive().clone();
    for (t, reading) in [(6, Pointing::Held), (5, Pointing::Step)] {
        assert!(
            l.tell_pointed(&states, Some(Verdict::Better), t, reading)
                .is_err()
        );
        assert_eq!(l.archive(), &archive);
    }
    let mut fresh = Learner::new(GridWorld::paper().build().unwrap(), small(), 5).unwrap();
    assert!(
        fresh
            .tell_pointed(&states, None, 1, Pointing::Held)
            .is_err()
    );
    assert_eq!(fresh.n_demonstrations(), 0);
    // the step reading: the state at t over the state at t + 1, each as a one-state trajectory
    l.tell_pointed(&states, Some(Verdict::Worse), 2, Pointing::Step)
        .unwrap();
    let (a, b) = (l.features(&[2]).unwrap(), l.features(&[3]).unwrap());
    let want: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x - y).collect();
    assert_eq!(l.diffs().get(l.diffs().len() - 1), &want[..]);
    assert_eq!(l.archive().pointed[1], (2, a, b));
}
