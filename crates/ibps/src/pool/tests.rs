use proptest::prelude::*;
use rand::RngExt;

use super::argmax::utility;
use super::file::{npy_bytes, parse_pool};
use super::*;
use crate::expert::{SimulatedExpert, Verdict};
use crate::learner::Settings;
use crate::noise::Noise;
use crate::posterior::Posterior;
use crate::rng::{role, stream};
use crate::select::{SelectOptions, Strategy};

/// The argmax by the definition: the first candidate of largest utility.
fn brute_force(pool: &Pool, w: &[f64]) -> usize {
    let mut best = (f64::NEG_INFINITY, 0);
    for c in 0..pool.len() {
        let v = utility(w, pool.row(c));
        if v > best.0 {
            best = (v, c);
        }
    }
    best.1
}

fn random_pool(seed: u64, n: usize, dim: usize) -> Pool {
    let mut rng = stream(seed, &[]);
    let rows: Vec<Vec<f64>> = (0..n)
        .map(|_| (0..dim).map(|_| rng.random::<f64>() * 2.0 - 1.0).collect())
        .collect();
    Pool::new(&rows).unwrap()
}

fn small_settings(strategy: Strategy) -> Settings {
    let mut s = Settings::default();
    s.posterior.particles = 500;
    s.posterior.thin = 5;
    s.select.restarts = 10;
    s.strategy = strategy;
    s
}

proptest! {
    /// The blocked argmax is the brute-force argmax, ties to the lowest index: small integer
    /// features make ties common, duplicated rows make them certain.
    #[test]
    fn blocked_argmax_is_the_brute_force_argmax(
        n in 1usize..60, dim in 1usize..12, seed in any::<u64>(), queries in 1usize..7
    ) {
        let mut rng = stream(seed, &[]);
        let mut rows: Vec<Vec<f64>> = (0..n)
            .map(|_| (0..dim).map(|_| f64::from(rng.random_range(-2i32..3))).collect())
            .collect();
        if n > 2 {
            rows[n - 1] = rows[n / 2].clone();
        }
        let pool = Pool::new(&rows).unwrap();
        let ws: Vec<Vec<f64>> = (0..queries)
            .map(|_| (0..dim).map(|_| f64::from(rng.random_range(-3i32..4)) * 0.5).collect())
            .collect();
        let refs: Vec<&[f64]> = ws.iter().map(Vec::as_slice).collect();
        let many = pool.argmax_many(&refs).unwrap();
        for (w, &got) in ws.iter().zip(&many) {
            prop_assert_eq!(got, brute_force(&pool, w));
            prop_assert_eq!(pool.argmax(w).unwrap(), got);
        }
    }

    /// With real-valued features the blocked product gives the plain loop's utilities bit for
    /// bit, so the argmax agrees with it across block and chunk boundaries.
    #[test]
    fn blocked_argmax_agrees_on_real_features(n in 1usize..3000, dim in 1usize..40, seed in any::<u64>()) {
        let pool = random_pool(seed, n, dim);
        let mut rng = stream(seed, &[1]);
        let w: Vec<f64> = (0..dim).map(|_| rng.random::<f64>() - 0.5).collect();
        prop_assert_eq!(pool.argmax(&w).unwrap(), brute_force(&pool, &w));
    }
}

#[test]
fn utilities_are_the_plain_loop_and_dimensions_are_checked() {
    let pool = random_pool(3, 37, 5);
    let w = [0.3, -0.1, 0.7, 0.2, -0.5];
    let u = pool.utilities(&w).unwrap();
    for c in 0..pool.len() {
        assert_eq!(u[c].to_bits(), utility(&w, pool.row(c)).to_bits());
    }
    assert!(matches!(
        pool.argmax(&[1.0]),
        Err(crate::Error::Dimension { .. })
    ));
}

#[test]
fn a_point_mass_posterior_selects_the_argmax_of_its_utility() {
    let pool = random_pool(5, 400, 6);
    let w = crate::sphere::unit(&[0.2, 0.9, -0.3, 0.1, 0.4, -0.2], 6, "w").unwrap();
    let post =
        Posterior::from_points(6, w.clone(), vec![0.0], Noise::RidgeIntegrated(0.25)).unwrap();
    let u_best = pool.row(0).to_vec();
    let opts = SelectOptions {
        restarts: 5,
        ..SelectOptions::default()
    };
    for s in [Strategy::Eus, Strategy::Thompson, Strategy::EuOptimal] {
        let sel = select_pool(s, &pool, &post, &u_best, &opts, &mut stream(1, &[])).unwrap();
        assert_eq!(sel.index, brute_force(&pool, &w), "{s}");
    }
}

#[test]
fn query_iteration_scores_its_candidates_exactly_and_never_beats_the_pools_best() {
    let pool = random_pool(7, 300, 4);
    let mut learner = PoolLearner::new(pool.clone(), small_settings(Strategy::Eus), 11).unwrap();
    let w_star = [0.5, 0.5, -0.5, 0.5];
    let mut expert = SimulatedExpert::new(
        &w_star,
        Noise::RidgeIntegrated(0.25),
        stream(11, &[role::EXPERT]),
    )
    .unwrap();
    run_pool_simulated(&mut learner, &mut expert, 8, &mut |_, _| {}).unwrap();
    let post = learner.posterior();
    let u_best = learner.u_best().unwrap();
    let scorer = crate::criteria::Scorer::new(post, u_best);
    let exhaustive = (0..pool.len())
        .map(|c| scorer.eus_nl(pool.row(c)))
        .fold(f64::NEG_INFINITY, f64::max);
    let sel = learner.selection().unwrap().unwrap();
    assert!(!sel.candidates.is_empty());
    for c in &sel.candidates {
        let eus = scorer.eus_nl(pool.row(c.index));
        assert!((c.eus_nl - eus).abs() < 1e-12, "{} vs {eus}", c.eus_nl);
        assert!(c.eus_nl <= exhaustive + 1e-12);
    }
    assert_eq!(
        sel.candidates.iter().map(|c| c.restarts).sum::<usize>(),
        learner.settings().select.restarts
    );
    // The chosen one is the best-scored candidate, and asking is deterministic.
    let top = sel
        .candidates
        .iter()
        .map(|c| c.score)
        .fold(f64::NEG_INFINITY, f64::max);
    assert_eq!(sel.score, top);
    assert_eq!(learner.ask().unwrap(), sel.index);
    assert_eq!(learner.ask().unwrap(), sel.index);
}

#[test]
fn every_strategy_picks_a_candidate_of_the_pool_deterministically() {
    let pool = random_pool(9, 200, 3);
    for s in Strategy::ALL {
        let mut a = PoolLearner::new(pool.clone(), small_settings(s), 4).unwrap();
        let first = a.ask().unwrap();
        a.tell(first, None).unwrap();
        let next = a.ask().unwrap();
        assert!(next < pool.len(), "{s}");
        a.tell(next, Some(Verdict::Better)).unwrap();
        let b = PoolLearner::replay(pool.clone(), small_settings(s), 4, &a.history()).unwrap();
        assert_eq!(a.ask().unwrap(), b.ask().unwrap(), "{s}");
    }
}

#[test]
fn the_first_demonstration_is_drawn_uniformly_from_the_pool() {
    let pool = random_pool(1, 10, 2);
    let mut settings = small_settings(Strategy::Eus);
    settings.posterior.particles = 20;
    let mut counts = [0usize; 10];
    for seed in 0..2_000 {
        counts[PoolLearner::new(pool.clone(), settings, seed)
            .unwrap()
            .ask()
            .unwrap()] += 1;
    }
    // 200 expected per candidate; a binomial standard deviation is about 13.4, so +-60 is over
    // 4 standard deviations.
    for (c, &k) in counts.iter().enumerate() {
        assert!(
            (140..=260).contains(&k),
            "candidate {c} drawn {k} times of 2000"
        );
    }
}

#[test]
fn a_learner_rebuilt_from_its_history_is_the_same_learner() {
    let pool = random_pool(13, 500, 5);
    let mut settings = Settings::default();
    settings.posterior.particles = 300;
    settings.posterior.thin = 3;
    settings.select.restarts = 8;
    let mut learner = PoolLearner::new(pool.clone(), settings, 21).unwrap();
    let w_star = [1.0, -0.5, 0.2, 0.0, 0.3];
    let mut expert = SimulatedExpert::new(
        &w_star,
        Noise::RidgeIntegrated(0.25),
        stream(21, &[role::EXPERT]),
    )
    .unwrap();
    run_pool_simulated(&mut learner, &mut expert, 12, &mut |_, _| {}).unwrap();
    // a behaviour from outside the pool, too
    learner
        .tell_features(&[0.1, 0.2, 0.3, 0.4, 0.5], Some(Verdict::Worse))
        .unwrap();
    let history = learner.history();
    assert_eq!(history.len(), 14);
    assert_eq!(history[13].candidate, None);
    let again = PoolLearner::replay(pool.clone(), settings, 21, &history).unwrap();
    assert_eq!(again.posterior().weights(), learner.posterior().weights());
    assert_eq!(again.posterior_mean(), learner.posterior_mean());
    assert_eq!(again.ask().unwrap(), learner.ask().unwrap());
    assert_eq!(again.best(), learner.best());
    assert_eq!(again.history(), history);
    // Undo: the learner of all but the last demonstration asks what it asked then.
    let undone = PoolLearner::replay(pool.clone(), settings, 21, &history[..13]).unwrap();
    let mut redo = undone.clone();
    redo.tell_features(&history[13].features, history[13].verdict)
        .unwrap();
    assert_eq!(redo.posterior_mean(), learner.posterior_mean());
    // A history that names a candidate with other features is refused.
    let mut changed = history.clone();
    changed[2].features[0] += 1.0;
    let e = PoolLearner::replay(pool, settings, 21, &changed)
        .unwrap_err()
        .to_string();
    assert!(e.contains("history[2]"), "{e}");
}

#[test]
fn bad_tells_leave_the_learner_unchanged() {
    let pool = random_pool(2, 50, 3);
    let mut l = PoolLearner::new(pool, small_settings(Strategy::Eus), 1).unwrap();
    let e = l.tell(50, None).unwrap_err().to_string();
    assert!(e.contains("index") && e.contains("50"), "{e}");
    assert!(l.tell(3, Some(Verdict::Better)).is_err());
    l.tell(3, None).unwrap();
    assert!(l.tell(4, None).is_err());
    assert!(
        l.tell_features(&[1.0, f64::NAN, 0.0], Some(Verdict::Better))
            .is_err()
    );
    assert!(
        l.tell_features(&[1.0, 1e300, 0.0], Some(Verdict::Better))
            .is_err()
    );
    assert!(l.tell_features(&[1.0, 0.0], Some(Verdict::Better)).is_err());
    assert_eq!(l.n_demonstrations(), 1);
    assert_eq!(l.shown(), &[Some(3)]);
}

#[test]
fn appended_candidates_are_considered_by_the_next_ask_and_the_answer() {
    let pool = random_pool(4, 100, 3);
    let mut l = PoolLearner::new(pool, small_settings(Strategy::EuOptimal), 3).unwrap();
    let first = l.ask().unwrap();
    l.tell(first, None).unwrap();
    // Far out along the posterior mean: the best candidate for the mean and for EU.
    let mean = l.posterior_mean();
    let far: Vec<f64> = mean.iter().map(|x| x * 1e3).collect();
    let at = l.append(&[far], None, None).unwrap();
    assert_eq!(at, 100);
    assert_eq!(l.pool().len(), 101);
    assert_eq!(l.best(), 100);
    assert_eq!(l.ask().unwrap(), 100);
    // Appending to a pool with ids needs ids, and a bad row changes nothing.
    let mut p = random_pool(5, 3, 2)
        .with_ids(vec!["a".into(), "b".into(), "c".into()])
        .unwrap();
    assert!(p.append(&[vec![0.0, 1.0]], None, None).is_err());
    assert!(
        p.append(&[vec![0.0, 1.0]], Some(vec!["a".into()]), None)
            .is_err()
    );
    assert!(
        p.append(&[vec![0.0, f64::INFINITY]], Some(vec!["d".into()]), None)
            .is_err()
    );
    assert_eq!(p.len(), 3);
    assert_eq!(
        p.append(&[vec![0.0, 1.0]], Some(vec!["d".into()]), None)
            .unwrap(),
        3
    );
    assert_eq!(p.position("d"), Some(3));
    assert_eq!(p.argmax(&[0.0, 1.0]).unwrap(), brute_force(&p, &[0.0, 1.0]));
}

/// The answer's true utility after `judgments` judgments, normalised from the pool's mean (0) to
/// its best (1), averaged over `seeds` runs of a simulated expert with `M_E = 1/4`.
fn normalised_after(
    strategy: Strategy,
    pool: &Pool,
    w_star: &[f64],
    judgments: usize,
    seeds: u64,
) -> f64 {
    let w = crate::sphere::unit(w_star, w_star.len(), "w").unwrap();
    let rec = PoolRecorder::new(pool, &w).unwrap();
    let mut total = 0.0;
    for seed in 0..seeds {
        let mut l = PoolLearner::new(pool.clone(), small_settings(strategy), seed).unwrap();
        let mut expert = SimulatedExpert::new(
            &w,
            Noise::RidgeIntegrated(0.25),
            stream(seed, &[role::EXPERT]),
        )
        .unwrap();
        let rows = run_pool_recorded(&mut l, &mut expert, judgments).unwrap();
        total += (rows.last().unwrap().true_utility - rec.mean) / (rec.optimal - rec.mean);
    }
    total / seeds as f64
}

/// EUS learns on a pool, and faster than random demonstrations: 2,000 random candidates in
/// `R^8`, 12 judgments, 12 runs. Measured when writing this test: EUS 0.967, random 0.643
/// (Thompson 0.874, mutual information 0.967); the bounds ask for 0.85 and a margin of 0.15 over
/// random, half the gap.
#[test]
fn eus_learns_a_utility_from_a_random_pool_faster_than_random_demonstrations() {
    let pool = random_pool(17, 2_000, 8);
    let w_star = [0.6, -0.2, 0.7, 0.3, -0.4, 0.1, 0.5, -0.3];
    let eus = normalised_after(Strategy::Eus, &pool, &w_star, 12, 12);
    let random = normalised_after(Strategy::Random, &pool, &w_star, 12, 12);
    assert!(
        eus > 0.85 && eus > random + 0.15,
        "eus {eus}, random {random}"
    );
}

#[test]
fn pool_files_round_trip_and_bad_ones_name_the_place() {
    let good = r#"{"format": "ibps-pool/1", "features": [[1, 2], [3, 4.5]],
        "ids": ["a", "b"], "media": ["a.gif", [[0, 0], [1, 2]]], "feature_names": ["x", "y"]}"#;
    let pool = parse_pool(good).unwrap();
    assert_eq!((pool.len(), pool.dim()), (2, 2));
    assert_eq!(pool.row(1), &[3.0, 4.5]);
    assert_eq!(pool.media().unwrap()[0], Media::Url("a.gif".into()));
    assert_eq!(parse_pool(&pool.to_json()).unwrap(), pool);
    let bad = |text: &str, want: &[&str]| {
        let e = parse_pool(text).unwrap_err().to_string();
        for w in want {
            assert!(e.contains(w), "`{e}` lacks `{w}` for {text}");
        }
    };
    bad(
        r#"{"format": "ibps-pool/2", "features": [[1]]}"#,
        &["format", "ibps-pool/1"],
    );
    bad(r#"{"format": "ibps-pool/1", "features": []}"#, &["N = 0"]);
    bad(r#"{"format": "ibps-pool/1", "features": [[]]}"#, &["D = 0"]);
    bad(
        r#"{"format": "ibps-pool/1", "features": [[1, 2], [3]]}"#,
        &["features[1]", "1 features"],
    );
    bad(
        r#"{"format": "ibps-pool/1", "features": [[1], [3, 4]]}"#,
        &["features[1]", "same length"],
    );
    bad(
        r#"{"format": "ibps-pool/1", "features": [[1], [1e999]]}"#,
        &["line 1"],
    );
    bad(
        r#"{"format": "ibps-pool/1", "features": [[1], [1e200]]}"#,
        &["features[1][0]", "too large"],
    );
    bad(
        r#"{"format": "ibps-pool/1", "features": [[1], ["x"]]}"#,
        &["line 1"],
    );
    bad(
        r#"{"format": "ibps-pool/1", "features": [[1]], "ids": ["a", "b"]}"#,
        &["ids", "2 ids for 1"],
    );
    bad(
        r#"{"format": "ibps-pool/1", "features": [[1], [2]], "ids": ["a", "a"]}"#,
        &["ids[1]", "already"],
    );
    bad(
        r#"{"format": "ibps-pool/1", "features": [[1]], "feature_names": ["a", "b"]}"#,
        &["feature_names"],
    );
    bad(
        r#"{"format": "ibps-pool/1", "features": [[1]], "media": [7]}"#,
        &["line 1"],
    );
    bad(
        r#"{"format": "ibps-pool/1", "features": [[1]], "color": 1}"#,
        &["color"],
    );
    let wide = format!(
        r#"{{"format": "ibps-pool/1", "features": [[{}]]}}"#,
        vec!["0"; MAX_DIM + 1].join(",")
    );
    bad(&wide, &["features[0]", "10000 features"]);
}

fn npy(descr: &str, fortran: bool, shape: &str, data: &[u8]) -> Vec<u8> {
    let mut header = format!(
        "{{'descr': '{descr}', 'fortran_order': {}, 'shape': {shape}, }}",
        if fortran { "True" } else { "False" }
    );
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(data);
    out
}

#[test]
fn npy_files_load_in_every_layout_and_bad_ones_name_the_place() {
    let dir = std::env::temp_dir().join(format!("ibps-pool-npy-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let load = |name: &str, bytes: &[u8]| {
        let path = dir.join(name);
        std::fs::write(&path, bytes).unwrap();
        load_pool(&path)
    };
    let pool = Pool::new(&[vec![1.0, 2.0, 3.0], vec![4.0, 5.0, 6.5]]).unwrap();
    assert_eq!(load("c.npy", &npy_bytes(&pool)).unwrap(), pool);
    // Fortran order: columns first.
    let f: Vec<u8> = [1.0f64, 4.0, 2.0, 5.0, 3.0, 6.5]
        .iter()
        .flat_map(|x| x.to_le_bytes())
        .collect();
    assert_eq!(
        load("f.npy", &npy("<f8", true, "(2, 3)", &f)).unwrap(),
        pool
    );
    let f32s: Vec<u8> = [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.5]
        .iter()
        .flat_map(|x| x.to_le_bytes())
        .collect();
    assert_eq!(
        load("s.npy", &npy("<f4", false, "(2, 3)", &f32s)).unwrap(),
        pool
    );
    let big: Vec<u8> = [1.0f64, 2.0, 3.0, 4.0, 5.0, 6.5]
        .iter()
        .flat_map(|x| x.to_be_bytes())
        .collect();
    assert_eq!(
        load("b.npy", &npy(">f8", false, "(2, 3)", &big)).unwrap(),
        pool
    );
    let bad = |name: &str, bytes: &[u8], want: &[&str]| {
        let e = load(name, bytes).unwrap_err().to_string();
        assert!(e.contains(name), "{e}");
        for w in want {
            assert!(e.contains(w), "`{e}` lacks `{w}`");
        }
    };
    bad(
        "int.npy",
        &npy("<i8", false, "(2, 3)", &f),
        &["descr", "float64"],
    );
    bad(
        "three.npy",
        &npy("<f8", false, "(1, 2, 3)", &f),
        &["shape", "two dimensions"],
    );
    bad(
        "one.npy",
        &npy("<f8", false, "(6,)", &f),
        &["shape", "two dimensions"],
    );
    bad(
        "short.npy",
        &npy("<f8", false, "(2, 3)", &f[..40]),
        &["data", "40 bytes"],
    );
    bad("empty.npy", &npy("<f8", false, "(0, 3)", &[]), &["N = 0"]);
    // The header's shape is refused before any data is read or allocated.
    bad(
        "huge.npy",
        &npy("<f8", false, "(100000000, 100)", &f),
        &["shape", "numbers a pool may hold"],
    );
    let nan: Vec<u8> = [1.0f64, f64::NAN, 3.0, 4.0, 5.0, 6.5]
        .iter()
        .flat_map(|x| x.to_le_bytes())
        .collect();
    bad(
        "nan.npy",
        &npy("<f8", false, "(2, 3)", &nan),
        &["features[0][1]", "not a finite"],
    );
    bad("text.npy", b"\x93NUMPX", &["UTF-8"]);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn no_dead_ends_skips_the_argmax_and_its_copies_for_every_strategy() {
    // A point mass: every strategy's choice is the argmax of its utility, which has a copy.
    let base = random_pool(5, 200, 6);
    let mut rows: Vec<Vec<f64>> = (0..200).map(|c| base.row(c).to_vec()).collect();
    let w = crate::sphere::unit(&[0.2, 0.9, -0.3, 0.1, 0.4, -0.2], 6, "w").unwrap();
    let pool = Pool::new(&rows).unwrap();
    let top = brute_force(&pool, &w);
    rows.push(rows[top].clone());
    let pool = Pool::new(&rows).unwrap();
    let post =
        Posterior::from_points(6, w.clone(), vec![0.0], Noise::RidgeIntegrated(0.25)).unwrap();
    let u_best = pool.row(0).to_vec();
    let opts = SelectOptions {
        restarts: 5,
        ..SelectOptions::default()
    };
    let avoid = vec![pool.row(top).to_vec()];
    for s in Strategy::ALL {
        let plain = select_pool(s, &pool, &post, &u_best, &opts, &mut stream(1, &[])).unwrap();
        let same = select_pool_avoiding(s, &pool, &post, &u_best, &opts, &[], &mut stream(1, &[]))
            .unwrap();
        assert_eq!(plain, same, "{s}: nothing to avoid changes nothing");
        let sel =
            select_pool_avoiding(s, &pool, &post, &u_best, &opts, &avoid, &mut stream(1, &[]))
                .unwrap();
        assert!(sel.index != top && sel.index != 200, "{s}: {}", sel.index);
        assert!(sel.candidates.iter().any(|c| c.index == sel.index), "{s}");
    }
    // With every candidate to avoid there is nothing else to show: the plain choice.
    let all: Vec<Vec<f64>> = (0..pool.len()).map(|c| pool.row(c).to_vec()).collect();
    let sel = select_pool_avoiding(
        Strategy::Eus,
        &pool,
        &post,
        &u_best,
        &opts,
        &all,
        &mut stream(1, &[]),
    )
    .unwrap();
    assert_eq!(sel.index, top);
}

#[test]
fn a_pool_learner_with_no_dead_ends_never_shows_the_best_again_after_cant_tell() {
    let pool = random_pool(3, 60, 3);
    // Uninformative "can't tell": thirteen of them about arbitrary candidates would otherwise
    // rule out every utility (each says the two are within M of each other).
    let mut settings = small_settings(Strategy::Eus);
    settings.select.no_dead_ends = true;
    settings.posterior.cant_tell = 0.0;
    let mut learner = PoolLearner::new(pool, settings, 4).unwrap();
    let first = learner.ask().unwrap();
    learner.tell(first, None).unwrap();
    let mut seen = vec![first];
    for _ in 0..12 {
        let next = learner.ask().unwrap();
        assert!(!seen.contains(&next), "{next} shown again after {seen:?}");
        seen.push(next);
        learner.tell(next, Some(Verdict::CantTell)).unwrap();
    }
    assert_eq!(learner.dead_ends().len(), 13);
}
