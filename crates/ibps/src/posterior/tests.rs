use super::*;
use crate::noise::AnswerModel;
use crate::rng::stream;

fn diffs_of(dim: usize, rows: &[&[f64]]) -> Diffs {
    let mut d = Diffs::new(dim);
    for r in rows {
        d.data.extend_from_slice(r);
    }
    d
}

/// `n` particles renewed by the paper's chain with thin 20.
fn config(n: usize) -> PosteriorConfig {
    PosteriorConfig {
        particles: n,
        thin: 20,
        rejuvenation: Rejuvenation::Paper,
        ..PosteriorConfig::default()
    }
}

/// Posterior expectation of `f(w)` on the circle by the trapezoid rule in the angle.
fn circle_expectation(diffs: &Diffs, noise: &Noise, f: impl Fn(&[f64]) -> f64) -> f64 {
    let k = 200_000;
    let (mut num, mut den) = (0.0, 0.0);
    for i in 0..k {
        let t = 2.0 * std::f64::consts::PI * i as f64 / k as f64;
        let w = [t.cos(), t.sin()];
        let p = diffs.ln_likelihood(noise, &w, 0).exp();
        num += p * f(&w);
        den += p;
    }
    num / den
}

/// The same on the 2-sphere, by a midpoint rule in (cos theta, phi) (uniform area element).
fn sphere_expectation(diffs: &Diffs, noise: &Noise, f: impl Fn(&[f64]) -> f64) -> f64 {
    let (kz, kp) = (600, 1200);
    let (mut num, mut den) = (0.0, 0.0);
    for i in 0..kz {
        let z = -1.0 + 2.0 * (i as f64 + 0.5) / kz as f64;
        let r = (1.0 - z * z).sqrt();
        for j in 0..kp {
            let phi = 2.0 * std::f64::consts::PI * (j as f64 + 0.5) / kp as f64;
            let w = [r * phi.cos(), r * phi.sin(), z];
            let p = diffs.ln_likelihood(noise, &w, 0).exp();
            num += p * f(&w);
            den += p;
        }
    }
    num / den
}

#[test]
fn importance_weights_match_quadrature_on_the_circle() {
    let noise = Noise::RidgeIntegrated(0.5);
    let diffs = diffs_of(2, &[&[0.6, -0.2], &[0.1, 0.5], &[-0.3, 0.35]]);
    let cfg = PosteriorConfig {
        rejuvenate: false,
        ..config(40_000)
    };
    let mut post = Posterior::prior(2, cfg, noise, &mut stream(1, &[])).unwrap();
    post.observe(&diffs, |c| stream(2, &[c as u64])).unwrap();
    let mean = post.mean();
    for (j, &m) in mean.iter().enumerate() {
        let exact = circle_expectation(&diffs, &noise, |w| w[j]);
        assert!(
            (m - exact).abs() < 0.01,
            "coordinate {j}: particles {m} vs quadrature {exact}"
        );
    }
    let ess = post.ess();
    assert!(ess >= 1.0 && ess <= post.n_particles() as f64);
    assert!((post.weights().iter().sum::<f64>() - 1.0).abs() < 1e-12);
}

/// 20,000 particles rejuvenated at every update (`n / r` just below `n`), so that they are pure
/// MCMC output: 4 chains, thin 10.
fn pure_mcmc() -> PosteriorConfig {
    PosteriorConfig {
        ess_ratio: 1.0 + 1e-12,
        thin: 10,
        chains: 4,
        ..config(20_000)
    }
}

/// Two judgments on the circle under `ridge-integrated` with `M = 1/2`: the rejuvenated
/// particles' mean is the quadrature's within 0.03 in each coordinate. Returns the posterior.
fn assert_circle_means(cfg: PosteriorConfig) -> Posterior {
    let noise = Noise::RidgeIntegrated(0.5);
    let diffs = diffs_of(2, &[&[0.6, -0.2], &[0.1, 0.5]]);
    let mut post = Posterior::prior(2, cfg, noise, &mut stream(3, &[])).unwrap();
    let report = post.observe(&diffs, |c| stream(4, &[c as u64])).unwrap();
    assert!(report.rejuvenated);
    for (j, &m) in post.mean().iter().enumerate() {
        let exact = circle_expectation(&diffs, &noise, |w| w[j]);
        assert!(
            (m - exact).abs() < 0.03,
            "{} / {}: circle coordinate {j}: chain {m} vs quadrature {exact}",
            cfg.sampler,
            cfg.proposal
        );
    }
    post
}

#[test]
fn metropolis_rejuvenation_samples_the_posterior_on_the_circle_and_sphere() {
    let cfg = pure_mcmc();
    let post = assert_circle_means(cfg);
    assert!((post.ess() - post.n_particles() as f64).abs() < 1e-6);
    let noise = Noise::Gaussian(0.2);
    let diffs = diffs_of(3, &[&[0.5, -0.2, 0.1], &[0.0, 0.3, -0.4], &[0.2, 0.2, 0.2]]);
    let mut post = Posterior::prior(3, cfg, noise, &mut stream(5, &[])).unwrap();
    post.observe(&diffs, |c| stream(6, &[c as u64])).unwrap();
    let mean = post.mean();
    for (j, &m) in mean.iter().enumerate() {
        let exact = sphere_expectation(&diffs, &noise, |w| w[j]);
        assert!(
            (m - exact).abs() < 0.03,
            "sphere coordinate {j}: chain {m} vs quadrature {exact}"
        );
    }
    // second moments too
    let m00: f64 = (0..post.n_particles())
        .map(|i| post.weights()[i] * post.point(i)[0].powi(2))
        .sum();
    let exact = sphere_expectation(&diffs, &noise, |w| w[0] * w[0]);
    assert!(
        (m00 - exact).abs() < 0.03,
        "E[w0^2]: chain {m00} vs quadrature {exact}"
    );
}

#[test]
fn later_updates_only_add_judgments_made_after_rejuvenation() {
    let noise = Noise::RidgeIntegrated(0.5);
    let mut diffs = diffs_of(2, &[&[0.6, -0.2]]);
    let cfg = PosteriorConfig {
        ess_ratio: 1.0 + 1e-12,
        ..config(200)
    };
    let mut post = Posterior::prior(2, cfg, noise, &mut stream(3, &[])).unwrap();
    post.observe(&diffs, |c| stream(4, &[c as u64])).unwrap();
    assert_eq!((post.since(), post.n_seen()), (1, 1));
    assert!(post.ln_weights().iter().all(|&l| l == 0.0));
    let before = post.points().to_vec();
    diffs.data.extend_from_slice(&[0.1, 0.5]);
    let post2 = {
        let mut p = post.clone();
        p.config.ess_ratio = 1e12; // n / r ~ 0: keep the particles
        p.observe(&diffs, |c| stream(4, &[c as u64])).unwrap();
        p
    };
    assert_eq!(post2.points(), &before[..]);
    for i in 0..post2.n_particles() {
        let want = noise.ln_p(crate::sphere::dot(post2.point(i), &[0.1, 0.5]));
        let got = post2.ln_weights()[i];
        assert!(got == want || (got - want).abs() < 1e-12, "{got} vs {want}");
    }
}

#[test]
fn degenerate_weights_are_recovered_from_a_feasible_point() {
    let noise = Noise::RidgeIntegrated(0.25);
    // every particle points away from the judged direction
    let points = vec![-1.0, 0.0, 0.0, -0.8, 0.6, 0.0, -0.8, 0.0, 0.6];
    let mut post = Posterior::from_points(3, points, vec![0.0; 3], noise).unwrap();
    post.config.thin = 50;
    let diffs = diffs_of(3, &[&[1.0, 0.0, 0.0]]);
    let report = post.observe(&diffs, |c| stream(9, &[c as u64])).unwrap();
    assert!(report.degenerate && report.rejuvenated);
    assert!(post.weights().iter().all(|w| w.is_finite()));
    for i in 0..post.n_particles() {
        assert!(
            crate::sphere::dot(post.point(i), &[1.0, 0.0, 0.0]) > -0.25,
            "particle {i} violates the judgment"
        );
    }
}

#[test]
fn contradictory_judgments_are_reported_not_nan() {
    let noise = Noise::RidgeIntegrated(0.25);
    let mut post = Posterior::prior(1, config(10), noise, &mut stream(1, &[])).unwrap();
    let diffs = diffs_of(1, &[&[1.0], &[-1.0]]);
    let e = post
        .observe(&diffs, |c| stream(9, &[c as u64]))
        .unwrap_err();
    assert!(
        matches!(e, Error::Inconsistent { n_judgments: 2, .. }),
        "{e}"
    );
}

#[test]
fn parallel_chains_do_not_depend_on_the_thread_count() {
    let noise = Noise::RidgeIntegrated(0.5);
    let diffs = diffs_of(3, &[&[0.5, -0.2, 0.1], &[0.0, 0.3, -0.4]]);
    let cfg = PosteriorConfig {
        chains: 3,
        thin: 7,
        ..config(100)
    };
    let start = [0.0, 0.0, 1.0];
    let f = |c: usize| stream(11, &[c as u64]);
    let one = engine::rejuvenate_with_threads(&start, &diffs, &noise, &cfg, f, 1);
    let two = engine::rejuvenate_with_threads(&start, &diffs, &noise, &cfg, f, 2);
    let three = engine::rejuvenate_with_threads(&start, &diffs, &noise, &cfg, f, 3);
    assert_eq!(one.len(), 300);
    assert_eq!(one, two);
    assert_eq!(one, three);
}

#[test]
fn early_rejection_gives_the_same_chain_as_the_full_sum() {
    // The chain with early rejection must accept exactly the proposals a full evaluation accepts:
    // compare acceptance counts of a long run with a reference Metropolis written plainly.
    let noise = Noise::RidgeIntegrated(0.3);
    let diffs = diffs_of(
        3,
        &[
            &[0.5, -0.2, 0.1],
            &[0.0, 0.3, -0.4],
            &[0.2, 0.2, 0.2],
            &[-0.1, 0.4, 0.0],
        ],
    );
    let cfg = config(1);
    let start = [0.6, 0.0, 0.8];
    let fast = engine::rejuvenate_with_threads(
        &start,
        &diffs,
        &noise,
        &PosteriorConfig { thin: 5000, ..cfg },
        |_| stream(1, &[]),
        1,
    );
    let slow = mcmc::reference_chain(&start, &diffs, &noise, &cfg, 5000, &mut stream(1, &[]));
    for (a, b) in fast.iter().zip(&slow) {
        assert!((a - b).abs() < 1e-12, "{fast:?} vs {slow:?}");
    }
}

mod props {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn weights_stay_normalised_and_ess_in_range(
            seed in 0u64..1000,
            raw in proptest::collection::vec(-1.0f64..1.0, 3..15),
            m in 0.05f64..2.0,
        ) {
            let dim = 3;
            let rows: Vec<&[f64]> = raw.chunks_exact(dim).collect();
            let diffs = diffs_of(dim, &rows);
            let noise = Noise::RidgeIntegrated(m);
            let cfg = PosteriorConfig { thin: 3, ..config(300) };
            let mut post = Posterior::prior(dim, cfg, noise, &mut stream(seed, &[])).unwrap();
            match post.observe(&diffs, |c| stream(seed, &[1, c as u64])) {
                Ok(r) => {
                    let sum: f64 = post.weights().iter().sum();
                    prop_assert!((sum - 1.0).abs() < 1e-9);
                    prop_assert!(r.ess >= 1.0 - 1e-9 && r.ess <= post.n_particles() as f64 + 1e-9);
                    prop_assert!(post.mean().iter().all(|x| x.is_finite()));
                    for i in 0..post.n_particles() {
                        prop_assert!((crate::sphere::norm(post.point(i)) - 1.0).abs() < 1e-9);
                    }
                }
                Err(e) => prop_assert!(matches!(e, Error::Inconsistent { .. }), "{}", e),
            }
        }
    }
}

/// Joint posterior expectations of `f(w, M)` on the circle with `M` log-uniform on `prior`, by the
/// midpoint rule in the angle and in `ln M`.
fn joint_expectation(
    diffs: &Diffs,
    noise: &Noise,
    answers: AnswerModel,
    prior: [f64; 2],
    f: impl Fn(&[f64], f64) -> f64,
) -> f64 {
    let (kt, km) = (4000, 400);
    let (a, b) = (prior[0].ln(), prior[1].ln());
    let (mut num, mut den) = (0.0, 0.0);
    for j in 0..km {
        let m = (a + (b - a) * (j as f64 + 0.5) / km as f64).exp();
        let model = noise.with_param(m);
        for i in 0..kt {
            let t = 2.0 * std::f64::consts::PI * (i as f64 + 0.5) / kt as f64;
            let w = [t.cos(), t.sin()];
            let p = diffs.ln_likelihood3(&model, answers, &w, 0).exp();
            num += p * f(&w, m);
            den += p;
        }
    }
    num / den
}

/// Judgments on the circle that say something about `M`: two contradict each other a little, one
/// "can't tell" is on a large difference.
fn joint_case() -> (Diffs, PosteriorConfig) {
    let mut diffs = diffs_of(
        2,
        &[&[0.6, -0.2], &[0.1, 0.5], &[-0.45, -0.1], &[0.3, 0.35]],
    );
    diffs.push_cant_tell(&[0.5, 0.1], &[0.0, 0.0]);
    let cfg = PosteriorConfig {
        competence_prior: Some(crate::noise::DEFAULT_COMPETENCE_PRIOR),
        cant_tell: 0.4,
        ..config(40_000)
    };
    (diffs, cfg)
}

fn assert_matches_joint_quadrature(post: &Posterior, diffs: &Diffs, tol_w: f64, tol_m: f64) {
    let noise = *post.noise();
    let c = post.answers();
    let prior = post.config().competence_prior.unwrap();
    let mean = post.mean();
    for (j, &m) in mean.iter().enumerate() {
        let exact = joint_expectation(diffs, &noise, c, prior, |w, _| w[j]);
        assert!(
            (m - exact).abs() < tol_w,
            "w[{j}]: particles {m} vs quadrature {exact}"
        );
    }
    let params = post.params().unwrap();
    let e_m: f64 = params.iter().zip(post.weights()).map(|(m, w)| m * w).sum();
    let exact = joint_expectation(diffs, &noise, c, prior, |_, m| m);
    assert!(
        (e_m - exact).abs() < tol_m,
        "E[M]: particles {e_m} vs quadrature {exact}"
    );
    assert!((post.competence().unwrap().mean - e_m).abs() < 1e-12);
    let below: f64 = params
        .iter()
        .zip(post.weights())
        .filter(|(m, _)| **m < 0.5)
        .map(|(_, w)| w)
        .sum();
    let exact = joint_expectation(diffs, &noise, c, prior, |_, m| f64::from(u8::from(m < 0.5)));
    assert!(
        (below - exact).abs() < tol_m,
        "P(M < 1/2): particles {below} vs quadrature {exact}"
    );
}

#[test]
fn joint_importance_weights_match_quadrature_over_w_and_m() {
    let (diffs, cfg) = joint_case();
    let cfg = PosteriorConfig {
        rejuvenate: false,
        ..cfg
    };
    let noise = Noise::RidgeIntegrated(0.25);
    let mut post = Posterior::prior(2, cfg, noise, &mut stream(11, &[])).unwrap();
    assert!(post.learns_competence());
    let report = post.observe(&diffs, |c| stream(12, &[c as u64])).unwrap();
    assert!(!report.rejuvenated);
    assert_matches_joint_quadrature(&post, &diffs, 0.015, 0.02);
    let c = post.competence().unwrap();
    assert!(c.lo < c.mean && c.mean < c.hi, "{c:?}");
}

#[test]
fn joint_metropolis_rejuvenation_samples_the_joint_posterior() {
    let (diffs, cfg) = joint_case();
    let cfg = PosteriorConfig {
        ess_ratio: 1.0 + 1e-12,
        thin: 10,
        chains: 4,
        ..cfg
    };
    let noise = Noise::RidgeIntegrated(0.25);
    let mut post = Posterior::prior(2, cfg, noise, &mut stream(13, &[])).unwrap();
    let report = post.observe(&diffs, |c| stream(14, &[c as u64])).unwrap();
    assert!(report.rejuvenated);
    let params = post.params().unwrap();
    assert!(params.iter().all(|&m| (0.0625..=2.0).contains(&m)));
    assert_matches_joint_quadrature(&post, &diffs, 0.03, 0.03);
}

#[test]
fn cant_tell_with_a_fixed_m_uses_the_joint_chain_and_matches_quadrature() {
    let noise = Noise::RidgeIntegrated(0.5);
    let mut diffs = diffs_of(2, &[&[0.6, -0.2], &[0.1, 0.5]]);
    diffs.push_cant_tell(&[0.3, 0.3], &[0.0, 0.0]);
    let c = 0.5;
    let cfg = PosteriorConfig {
        ess_ratio: 1.0 + 1e-12,
        thin: 10,
        chains: 2,
        cant_tell: c,
        ..config(20_000)
    };
    let mut post = Posterior::prior(2, cfg, noise, &mut stream(15, &[])).unwrap();
    post.observe(&diffs, |c| stream(16, &[c as u64])).unwrap();
    assert!(!post.learns_competence());
    let k = 200_000;
    for j in 0..2 {
        let (mut num, mut den) = (0.0, 0.0);
        for i in 0..k {
            let t = 2.0 * std::f64::consts::PI * i as f64 / k as f64;
            let w = [t.cos(), t.sin()];
            let p = diffs
                .ln_likelihood3(&noise, AnswerModel::new(c, 0.0), &w, 0)
                .exp();
            num += p * w[j];
            den += p;
        }
        let m = post.mean()[j];
        assert!((m - num / den).abs() < 0.03, "w[{j}]: {m} vs {}", num / den);
    }
    // "can't tell" on (0.3, 0.3) pulls w towards w0 = -w1 compared with discarding it
    let mut without = Posterior::prior(2, cfg, noise, &mut stream(15, &[])).unwrap();
    let plain = diffs_of(2, &[&[0.6, -0.2], &[0.1, 0.5]]);
    without
        .observe(&plain, |c| stream(16, &[c as u64]))
        .unwrap();
    let tie = |p: &Posterior| {
        (0..p.n_particles())
            .map(|i| p.weights()[i] * (p.point(i)[0] + p.point(i)[1]).abs())
            .sum::<f64>()
    };
    assert!(
        tie(&post) < tie(&without),
        "{} vs {}",
        tie(&post),
        tie(&without)
    );
}

#[test]
fn graded_answers_match_quadrature_under_both_rejuvenations() {
    let noise = Noise::RidgeIntegrated(0.5);
    let mut diffs = diffs_of(2, &[&[0.1, 0.5]]);
    diffs.push_graded(&[0.6, -0.2], &[0.0, 0.0], Grade::Much);
    diffs.push_graded(&[0.0, 0.0], &[-0.3, -0.4], Grade::Slightly);
    assert_eq!(diffs.grade(0), None);
    assert_eq!(diffs.grade(1), Some(Grade::Much));
    assert_eq!(diffs.grade(2), Some(Grade::Slightly));
    assert!(diffs.has_special() && !diffs.has_cant_tell());
    let (c, k) = (0.5, 2.0);
    let answers = AnswerModel::new(c, 0.0).with_much(k);
    let quadrature = |diffs: &Diffs| {
        let n = 200_000;
        let (mut num, mut den) = ([0.0; 2], 0.0);
        for i in 0..n {
            let t = std::f64::consts::TAU * i as f64 / n as f64;
            let w = [t.cos(), t.sin()];
            let p = diffs.ln_likelihood3(&noise, answers, &w, 0).exp();
            num[0] += p * w[0];
            num[1] += p * w[1];
            den += p;
        }
        [num[0] / den, num[1] / den]
    };
    let want = quadrature(&diffs);
    // the grades move the mean: read as plain preferences it is elsewhere
    let plain = diffs_of(2, &[&[0.1, 0.5], &[0.6, -0.2], &[0.3, 0.4]]);
    let ungraded = quadrature(&plain);
    assert!(
        (want[0] - ungraded[0]).hypot(want[1] - ungraded[1]) > 0.05,
        "{want:?} vs {ungraded:?}"
    );
    for rejuvenation in [Rejuvenation::Paper, Rejuvenation::ResampleMove] {
        let cfg = PosteriorConfig {
            ess_ratio: 1.0 + 1e-12,
            thin: 10,
            chains: 2,
            cant_tell: c,
            much: k,
            rejuvenation,
            ..config(20_000)
        };
        assert_eq!(cfg.answers(), answers);
        let mut post = Posterior::prior(2, cfg, noise, &mut stream(15, &[])).unwrap();
        let report = post.observe(&diffs, |c| stream(16, &[c as u64])).unwrap();
        assert!(report.rejuvenated);
        let m = post.mean();
        for j in 0..2 {
            assert!(
                (m[j] - want[j]).abs() < 0.03,
                "{rejuvenation:?} w[{j}]: {} vs {}",
                m[j],
                want[j]
            );
        }
    }
    // a ratio below 1, or graded answers under a model without a threshold, are refused
    let bad = PosteriorConfig {
        much: 0.5,
        ..config(10)
    };
    assert!(Posterior::prior(2, bad, noise, &mut stream(1, &[])).is_err());
    let bad = PosteriorConfig {
        much: 2.0,
        ..config(10)
    };
    assert!(Posterior::prior(2, bad, Noise::Gaussian(0.3), &mut stream(1, &[])).is_err());
}

#[test]
fn a_fixed_parameter_reports_itself_as_the_competence() {
    let post = Posterior::prior(
        2,
        config(10),
        Noise::RidgeIntegrated(0.3),
        &mut stream(1, &[]),
    )
    .unwrap();
    let c = post.competence().unwrap();
    assert_eq!((c.mean, c.lo, c.hi), (0.3, 0.3, 0.3));
    let bad = PosteriorConfig {
        competence_prior: Some([1.0, 0.5]),
        ..config(10)
    };
    assert!(Posterior::prior(2, bad, Noise::RidgeIntegrated(0.3), &mut stream(1, &[])).is_err());
    let bad = PosteriorConfig {
        competence_prior: Some([0.1, 1.0]),
        ..config(10)
    };
    assert!(Posterior::prior(2, bad, Noise::Noiseless, &mut stream(1, &[])).is_err());
    let bad = PosteriorConfig {
        cant_tell: 0.5,
        ..config(10)
    };
    assert!(Posterior::prior(2, bad, Noise::Gaussian(0.3), &mut stream(1, &[])).is_err());
}

#[test]
fn learnt_m_converges_to_the_experts_on_a_long_session() {
    use crate::expert::{SimulatedExpert, Verdict};
    use rand_distr::{Distribution, StandardNormal};
    let w_star = crate::sphere::unit(&[0.3, -0.5, 0.8], 3, "w").unwrap();
    for (m_e, seed) in [(0.25, 21), (1.0, 22)] {
        let expert = Noise::RidgeIntegrated(m_e);
        let cfg = PosteriorConfig {
            competence_prior: Some(crate::noise::DEFAULT_COMPETENCE_PRIOR),
            thin: 10,
            ..config(3000)
        };
        let mut post =
            Posterior::prior(3, cfg, Noise::RidgeIntegrated(0.25), &mut stream(seed, &[])).unwrap();
        let mut rng = stream(seed, &[1]);
        let mut diffs = Diffs::new(3);
        for t in 0..400u64 {
            let u: Vec<f64> = (0..3)
                .map(|_| 0.5 * Distribution::<f64>::sample(&StandardNormal, &mut rng))
                .collect();
            let zero = [0.0; 3];
            let z = crate::sphere::dot(&w_star, &u);
            match SimulatedExpert::answer(&expert, z, &mut rng) {
                Verdict::Better => diffs.push(&u, &zero),
                _ => diffs.push(&zero, &u),
            }
            post.observe(&diffs, |c| stream(seed, &[2, t, c as u64]))
                .unwrap();
        }
        let c = post.competence().unwrap();
        assert!(
            c.lo <= m_e && m_e <= c.hi && (c.mean - m_e).abs() < 0.3 * m_e,
            "M_E = {m_e}: learnt {c:?}"
        );
        assert!(c.hi - c.lo < m_e, "M_E = {m_e}: interval too wide, {c:?}");
        let mean = crate::sphere::unit(&post.mean(), 3, "mean").unwrap();
        assert!(crate::sphere::dot(&mean, &w_star) > 0.97);
    }
}

/// A fixed archive of `n` judgments in `R^25` from a simulated teacher (ridge-integrated, M =
/// 1/4) on non-negative L1-normalised feature vectors, as the grid world's are.
fn archive(n: usize) -> Diffs {
    use crate::expert::{SimulatedExpert, Verdict};
    use rand::RngExt;
    let w_star = crate::GridWorld::paper().true_utility();
    let w_star = crate::sphere::unit(&w_star, 25, "w").unwrap();
    let mut rng = stream(77, &[]);
    let teacher = Noise::RidgeIntegrated(0.25);
    let mut diffs = Diffs::new(25);
    let feature = |rng: &mut crate::rng::Rng64| {
        let mut u: Vec<f64> = (0..25).map(|_| rng.random::<f64>().powi(3)).collect();
        let s: f64 = u.iter().sum();
        u.iter_mut().for_each(|x| *x /= s);
        u
    };
    let mut best = feature(&mut rng);
    while diffs.len() < n {
        let u = feature(&mut rng);
        let z = crate::sphere::dot(&w_star, &u) - crate::sphere::dot(&w_star, &best);
        match SimulatedExpert::answer(&teacher, z, &mut rng) {
            Verdict::Better => {
                diffs.push(&u, &best);
                best = u;
            }
            _ => diffs.push(&best, &u),
        }
    }
    diffs
}

// ---- the vectorised chain (`sampler = "lanes"`) ----
mod lane {
    use super::*;

    fn lanes(cfg: PosteriorConfig) -> PosteriorConfig {
        PosteriorConfig {
            sampler: Sampler::Lanes,
            ..cfg
        }
    }

    #[test]
    fn lane_rejuvenation_samples_the_posterior_on_the_circle_and_sphere() {
        let cfg = lanes(pure_mcmc());
        assert_circle_means(cfg);
        // every lane model, on the 2-sphere, with many judgments (several blocks)
        let rows: Vec<[f64; 3]> = (0..19)
            .map(|i| {
                let t = i as f64 * 0.7;
                [0.3 + 0.2 * t.cos(), 0.25 * t.sin(), 0.1 * (2.0 * t).cos()]
            })
            .collect();
        let rows: Vec<&[f64]> = rows.iter().map(|r| &r[..]).collect();
        let diffs = diffs_of(3, &rows);
        for noise in [
            Noise::RidgeIntegrated(0.8),
            Noise::Gaussian(0.2),
            Noise::Logistic(0.1),
            Noise::Ridge(0.6),
        ] {
            let mut post = Posterior::prior(3, cfg, noise, &mut stream(5, &[])).unwrap();
            post.observe(&diffs, |c| stream(6, &[c as u64])).unwrap();
            let mean = post.mean();
            for (j, &m) in mean.iter().enumerate() {
                let exact = sphere_expectation(&diffs, &noise, |w| w[j]);
                assert!((m - exact).abs() < 0.03, "{noise}: w[{j}] {m} vs {exact}");
            }
            let m00: f64 = (0..post.n_particles())
                .map(|i| post.weights()[i] * post.point(i)[0].powi(2))
                .sum();
            let exact = sphere_expectation(&diffs, &noise, |w| w[0] * w[0]);
            assert!(
                (m00 - exact).abs() < 0.03,
                "{noise}: E[w0^2] {m00} vs {exact}"
            );
        }
    }

    #[test]
    fn lane_importance_weights_match_quadrature_and_the_scalar_update() {
        let noise = Noise::RidgeIntegrated(0.5);
        let diffs = diffs_of(2, &[&[0.6, -0.2], &[0.1, 0.5], &[-0.3, 0.35]]);
        let cfg = PosteriorConfig {
            rejuvenate: false,
            ..config(40_000)
        };
        let mut scalar = Posterior::prior(2, cfg, noise, &mut stream(1, &[])).unwrap();
        let mut fast = Posterior::prior(2, lanes(cfg), noise, &mut stream(1, &[])).unwrap();
        scalar.observe(&diffs, |c| stream(2, &[c as u64])).unwrap();
        fast.observe(&diffs, |c| stream(2, &[c as u64])).unwrap();
        assert_eq!(scalar.points(), fast.points());
        for i in 0..fast.n_particles() {
            let (a, b) = (fast.ln_weights()[i], scalar.ln_weights()[i]);
            assert!(
                a == b || (a - b).abs() < 1e-12 * (1.0 + b.abs()),
                "{a} vs {b}"
            );
            let (a, b) = (fast.weights()[i], scalar.weights()[i]);
            assert!((a - b).abs() <= 1e-12 * b, "{a} vs {b}");
        }
        for (j, &m) in fast.mean().iter().enumerate() {
            let exact = circle_expectation(&diffs, &noise, |w| w[j]);
            assert!((m - exact).abs() < 0.01, "w[{j}]: {m} vs {exact}");
        }
    }

    #[test]
    fn lane_update_in_r25_matches_the_scalar_update() {
        // n not a multiple of the block or the lane width; judgments of the paper's scale
        let noise = Noise::RidgeIntegrated(0.25);
        let mut rng = stream(4, &[]);
        let mut diffs = Diffs::new(25);
        for _ in 0..40 {
            let a: Vec<f64> = (0..25).map(|_| rng.random::<f64>() / 5.0).collect();
            let b: Vec<f64> = (0..25).map(|_| rng.random::<f64>() / 5.0).collect();
            diffs.push(&a, &b);
        }
        let cfg = PosteriorConfig {
            rejuvenate: false,
            ..config(1003)
        };
        let mut scalar = Posterior::prior(25, cfg, noise, &mut stream(1, &[])).unwrap();
        let mut fast = Posterior::prior(25, lanes(cfg), noise, &mut stream(1, &[])).unwrap();
        // one particle already ruled out
        scalar.ln_weights[5] = f64::NEG_INFINITY;
        fast.ln_weights[5] = f64::NEG_INFINITY;
        // the judgments one by one (the weights multiplied by P, recomputed from the
        // log-weights at 16 and 32), then some at once (recomputed)
        let steps: Vec<usize> = (1..=30).chain([33, 40]).collect();
        for upto in steps {
            let mut part = Diffs::new(25);
            part.data.extend_from_slice(&diffs.data[..upto * 25]);
            let a = scalar.observe(&part, |c| stream(2, &[c as u64])).unwrap();
            let b = fast.observe(&part, |c| stream(2, &[c as u64])).unwrap();
            assert!(!a.rejuvenated && !b.rejuvenated);
            assert!(
                (a.ess - b.ess).abs() <= 1e-12 * a.ess,
                "{} vs {}",
                a.ess,
                b.ess
            );
            for i in 0..fast.n_particles() {
                let (a, b) = (fast.weights()[i], scalar.weights()[i]);
                assert!(
                    (a - b).abs() <= 1e-12 * b,
                    "{upto} judgments, {i}: {a} vs {b}"
                );
            }
        }
        assert_eq!(fast.ln_weights()[5], f64::NEG_INFINITY);
        assert_eq!(fast.weights()[5], 0.0);
        let dead = scalar
            .ln_weights()
            .iter()
            .filter(|l| l.is_infinite())
            .count();
        assert!(
            dead > 10,
            "the judgments should rule out some particles ({dead})"
        );
        for i in 0..fast.n_particles() {
            let (a, b) = (fast.ln_weights()[i], scalar.ln_weights()[i]);
            assert!(
                a == b || (a - b).abs() < 1e-12 * (1.0 + b.abs()),
                "{i}: {a} vs {b}"
            );
            let (a, b) = (fast.weights()[i], scalar.weights()[i]);
            assert!((a - b).abs() <= 1e-12 * b, "{i}: {a} vs {b}");
        }
    }

    #[test]
    fn lane_weights_lost_to_underflow_are_recovered_from_the_log_weights() {
        // A dominates; B's weight is 0 (exp(-800) of A's) and C's exp(-69); the judgment rules
        // out A, and the multiplied weights no longer hold the posterior: they are recomputed.
        let noise = Noise::RidgeIntegrated(0.25);
        let points = vec![-1.0, 0.0, 1.0, 0.0, 0.6, 0.8];
        let diffs = diffs_of(2, &[&[1.0, 0.0]]);
        for (ln_w, want) in [
            (vec![0.0, -800.0, -69.0], [0.0, 0.0, 1.0]),
            (vec![0.0, -800.0, f64::NEG_INFINITY], [0.0, 1.0, 0.0]),
        ] {
            let mut post = Posterior::from_points(2, points.clone(), ln_w, noise).unwrap();
            post.config = lanes(PosteriorConfig {
                rejuvenate: false,
                ..post.config
            });
            post.normalize();
            assert_eq!(post.weights()[1], 0.0);
            let report = post.observe(&diffs, |c| stream(9, &[c as u64])).unwrap();
            assert!(!report.degenerate && !report.rejuvenated);
            assert_eq!(post.ln_weights()[0], f64::NEG_INFINITY);
            for (got, want) in post.weights().iter().zip(want) {
                assert!((got - want).abs() < 1e-15, "{:?}", post.weights());
            }
            assert!((report.ess - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn lane_degenerate_and_contradictory_updates_are_reported_as_with_scalar() {
        let noise = Noise::RidgeIntegrated(0.25);
        let points = vec![-1.0, 0.0, 0.0, -0.8, 0.6, 0.0, -0.8, 0.0, 0.6];
        let mut post = Posterior::from_points(3, points, vec![0.0; 3], noise).unwrap();
        post.config = lanes(PosteriorConfig {
            thin: 50,
            ..post.config
        });
        let diffs = diffs_of(3, &[&[1.0, 0.0, 0.0]]);
        let report = post.observe(&diffs, |c| stream(9, &[c as u64])).unwrap();
        assert!(report.degenerate && report.rejuvenated);
        assert!(post.weights().iter().all(|w| w.is_finite()));
        assert!((post.weights().iter().sum::<f64>() - 1.0).abs() < 1e-12);
        let mut post = Posterior::prior(1, lanes(config(10)), noise, &mut stream(1, &[])).unwrap();
        let diffs = diffs_of(1, &[&[1.0], &[-1.0]]);
        let e = post
            .observe(&diffs, |c| stream(9, &[c as u64]))
            .unwrap_err();
        assert!(
            matches!(e, Error::Inconsistent { n_judgments: 2, .. }),
            "{e}"
        );
    }

    #[test]
    fn lane_early_rejection_gives_the_same_chain_as_the_full_sum() {
        // 20 judgments: three blocks, the last one partly empty.
        let rows: Vec<Vec<f64>> = (0..20)
            .map(|i| {
                let t = i as f64;
                vec![
                    0.4 * (1.3 * t).cos(),
                    0.3 * (0.7 * t).sin(),
                    0.2,
                    -0.1 * (t * 0.3).cos(),
                ]
            })
            .collect();
        let rows: Vec<&[f64]> = rows.iter().map(Vec::as_slice).collect();
        let diffs = diffs_of(4, &rows);
        let start = [0.5, 0.5, 0.5, 0.5];
        for noise in [Noise::RidgeIntegrated(0.3), Noise::Logistic(0.05)] {
            let cfg = lanes(PosteriorConfig {
                thin: 1,
                ..config(1)
            });
            let fast = kernel::run_chain_with(
                &start,
                &diffs,
                &noise,
                &cfg,
                5000,
                &mut stream(1, &[]),
                true,
            );
            let full = kernel::run_chain_with(
                &start,
                &diffs,
                &noise,
                &cfg,
                5000,
                &mut stream(1, &[]),
                false,
            );
            let moved = fast.chunks(4).filter(|w| w[0] != 0.5).count();
            assert!(moved > 100, "{noise}: the chain hardly moved ({moved})");
            for (a, b) in fast.iter().zip(&full) {
                assert!(
                    (a - b).abs() < 1e-12,
                    "{noise}: early rejection changed the chain"
                );
            }
        }
    }

    #[test]
    fn lane_chains_do_not_depend_on_the_thread_count() {
        let noise = Noise::RidgeIntegrated(0.5);
        let diffs = diffs_of(3, &[&[0.5, -0.2, 0.1], &[0.0, 0.3, -0.4]]);
        let cfg = lanes(PosteriorConfig {
            chains: 3,
            thin: 7,
            ..config(100)
        });
        let start = [0.0, 0.0, 1.0];
        let f = |c: usize| stream(11, &[c as u64]);
        let one = engine::rejuvenate_with_threads(&start, &diffs, &noise, &cfg, f, 1);
        let two = engine::rejuvenate_with_threads(&start, &diffs, &noise, &cfg, f, 2);
        let three = engine::rejuvenate_with_threads(&start, &diffs, &noise, &cfg, f, 3);
        assert_eq!(one.len(), 300);
        assert_eq!(one, two);
        assert_eq!(one, three);
        let scalar = engine::rejuvenate_with_threads(
            &start,
            &diffs,
            &noise,
            &PosteriorConfig {
                sampler: Sampler::Scalar,
                ..cfg
            },
            f,
            1,
        );
        assert_ne!(one, scalar, "the lane chain has its own random stream");
    }

    /// The two-sample Kolmogorov-Smirnov statistic.
    fn ks(mut a: Vec<f64>, mut b: Vec<f64>) -> f64 {
        a.sort_by(f64::total_cmp);
        b.sort_by(f64::total_cmp);
        let (mut i, mut j, mut d) = (0, 0, 0.0f64);
        while i < a.len() && j < b.len() {
            if a[i] <= b[j] {
                i += 1;
            } else {
                j += 1;
            }
            d = d.max((i as f64 / a.len() as f64 - j as f64 / b.len() as f64).abs());
        }
        d
    }

    #[test]
    fn the_lane_chain_matches_the_scalar_chain_in_distribution_on_a_fixed_archive() {
        // 600 independent chains from one start, the last state of each after 1,000 steps: both
        // samplers run the same Markov chain, so these states have the same law (converged or not),
        // and they are independent, so textbook two-sample tests apply.
        let diffs = archive(40);
        let noise = Noise::RidgeIntegrated(0.25);
        let cfg = PosteriorConfig {
            particles: 600,
            chains: 600,
            thin: 1000,
            ..PosteriorConfig::default()
        };
        let start = {
            let mut s = vec![0.0; 25];
            s[4] = 1.0;
            s
        };
        let draw = |sampler, seed| {
            let cfg = PosteriorConfig { sampler, ..cfg };
            engine::rejuvenate_with_threads(
                &start,
                &diffs,
                &noise,
                &cfg,
                |c| stream(seed, &[c as u64]),
                2,
            )
        };
        let a = draw(Sampler::Scalar, 1);
        let b = draw(Sampler::Lanes, 2);
        let n = 600.0;
        let col =
            |x: &[f64], f: &dyn Fn(&[f64]) -> f64| -> Vec<f64> { x.chunks(25).map(f).collect() };
        let mean_sd = |v: &[f64]| {
            let m = v.iter().sum::<f64>() / n;
            (
                m,
                (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt(),
            )
        };
        // marginal means and second moments of every coordinate: |difference| < 4.5 standard errors
        let mut worst: f64 = 0.0;
        for k in 0..25 {
            for power in [1, 2] {
                let fa = col(&a, &|w| w[k].powi(power));
                let fb = col(&b, &|w| w[k].powi(power));
                let ((ma, sa), (mb, sb)) = (mean_sd(&fa), mean_sd(&fb));
                let z = (ma - mb) / ((sa * sa + sb * sb) / n).sqrt().max(1e-12);
                worst = worst.max(z.abs());
                assert!(
                    z.abs() < 4.5,
                    "E[w_{k}^{power}]: scalar {ma} vs lanes {mb} (z = {z})"
                );
            }
        }
        // Kolmogorov-Smirnov on the projections onto the scalar sample's mean direction and onto
        // the first five coordinates: critical value at level 1e-4 per test, 1.95 sqrt(2/n) at 1e-3
        let mut dir = vec![0.0; 25];
        for w in a.chunks(25) {
            dir.iter_mut().zip(w).for_each(|(d, x)| *d += x);
        }
        let dir = crate::sphere::unit(&dir, 25, "mean").unwrap();
        let critical = 2.15 * (2.0 / n).sqrt();
        type Projection<'a> = Box<dyn Fn(&[f64]) -> f64 + 'a>;
        let mut projections: Vec<Projection> =
            vec![Box::new(|w: &[f64]| crate::sphere::dot(w, &dir))];
        for k in 0..5 {
            projections.push(Box::new(move |w: &[f64]| w[k]));
        }
        for (i, f) in projections.iter().enumerate() {
            let d = ks(col(&a, f), col(&b, f));
            assert!(
                d < critical,
                "projection {i}: KS distance {d} >= {critical}"
            );
        }
        // the test has power: the posterior under M = 0.35 instead of 0.25 is told apart
        let other = {
            let cfg = PosteriorConfig {
                sampler: Sampler::Lanes,
                ..cfg
            };
            let noise = Noise::RidgeIntegrated(0.35);
            engine::rejuvenate_with_threads(
                &start,
                &diffs,
                &noise,
                &cfg,
                |c| stream(3, &[c as u64]),
                2,
            )
        };
        let seen = projections
            .iter()
            .map(|f| ks(col(&a, f), col(&other, f)))
            .fold(0.0, f64::max);
        assert!(
            seen > critical,
            "the KS test cannot tell M = 0.25 from 0.35 ({seen})"
        );
        assert!(worst < 4.5);
    }
}

// ---- the adapted proposal (`proposal = "adaptive"`) ----

fn adaptive(cfg: PosteriorConfig) -> PosteriorConfig {
    PosteriorConfig {
        proposal: Proposal::Adaptive,
        ..cfg
    }
}

#[test]
fn adaptive_rejuvenation_samples_the_posterior_on_the_circle_and_sphere() {
    // As the paper proposal's test, and on a concentrated posterior where the adaptation shrinks
    // the radius: the kept states still follow the posterior computed by quadrature.
    let cfg = adaptive(pure_mcmc());
    assert_circle_means(cfg);
    // Twelve judgments on the 2-sphere under a sharp Gaussian model.
    let noise = Noise::Gaussian(0.05);
    let rows: Vec<[f64; 3]> = (0..12)
        .map(|i| {
            let t = i as f64;
            [
                (1.3 * t).sin() + 0.6,
                (0.7 * t + 1.0).cos() - 0.2,
                (2.1 * t).sin() * 0.8 + 0.3,
            ]
        })
        .collect();
    let rows: Vec<&[f64]> = rows.iter().map(|r| &r[..]).collect();
    let diffs = diffs_of(3, &rows);
    let start = {
        // the quadrature's mean direction, a point of high density
        let m: Vec<f64> = (0..3)
            .map(|j| sphere_expectation(&diffs, &noise, |w| w[j]))
            .collect();
        crate::sphere::unit(&m, 3, "mean").unwrap()
    };
    let scale = mcmc::chain_scale(&start, &diffs, &noise, &cfg, &mut stream(7, &[]));
    assert!(
        scale < 0.5,
        "the adaptation did not shrink the radius: {scale}"
    );
    let paper = PosteriorConfig {
        proposal: Proposal::Paper,
        ..cfg
    };
    let acc_paper =
        mcmc::acceptance_rate(&start, &diffs, &noise, &paper, 4000, &mut stream(8, &[]));
    let acc = mcmc::acceptance_rate(&start, &diffs, &noise, &cfg, 4000, &mut stream(8, &[]));
    assert!(
        acc > acc_paper,
        "acceptance {acc} (adaptive) vs {acc_paper} (paper)"
    );
    let points = engine::rejuvenate_with_threads(
        &start,
        &diffs,
        &noise,
        &cfg,
        |c| stream(6, &[c as u64]),
        2,
    );
    let n = cfg.particles as f64;
    let moment = |f: &dyn Fn(&[f64]) -> f64| points.chunks(3).map(f).sum::<f64>() / n;
    for j in 0..3 {
        let (m, exact) = (
            moment(&|w| w[j]),
            sphere_expectation(&diffs, &noise, |w| w[j]),
        );
        assert!(
            (m - exact).abs() < 0.01,
            "sphere coordinate {j}: chain {m} vs quadrature {exact}"
        );
        let (m, exact) = (
            moment(&|w| (w[j] - start[j]).powi(2)),
            sphere_expectation(&diffs, &noise, |w| (w[j] - start[j]).powi(2)),
        );
        assert!(
            (m - exact).abs() < 0.1 * exact + 1e-4,
            "sphere E[(w{j} - m{j})^2]: chain {m} vs quadrature {exact}"
        );
    }
}

#[test]
fn adaptive_joint_rejuvenation_samples_the_joint_posterior() {
    let (diffs, cfg) = joint_case();
    let cfg = adaptive(PosteriorConfig {
        ess_ratio: 1.0 + 1e-12,
        thin: 10,
        chains: 4,
        ..cfg
    });
    let noise = Noise::RidgeIntegrated(0.25);
    let mut post = Posterior::prior(2, cfg, noise, &mut stream(13, &[])).unwrap();
    let report = post.observe(&diffs, |c| stream(14, &[c as u64])).unwrap();
    assert!(report.rejuvenated);
    assert_matches_joint_quadrature(&post, &diffs, 0.03, 0.03);
}

#[test]
fn adaptive_chains_do_not_depend_on_the_thread_count() {
    let noise = Noise::RidgeIntegrated(0.5);
    let diffs = diffs_of(3, &[&[0.5, -0.2, 0.1], &[0.0, 0.3, -0.4]]);
    let cfg = adaptive(PosteriorConfig {
        chains: 3,
        thin: 7,
        ..config(100)
    });
    let start = [0.0, 0.0, 1.0];
    let f = |c: usize| stream(11, &[c as u64]);
    let one = engine::rejuvenate_with_threads(&start, &diffs, &noise, &cfg, f, 1);
    let two = engine::rejuvenate_with_threads(&start, &diffs, &noise, &cfg, f, 2);
    let three = engine::rejuvenate_with_threads(&start, &diffs, &noise, &cfg, f, 3);
    assert_eq!(one.len(), 300);
    assert_eq!(one, two);
    assert_eq!(one, three);
    let paper = PosteriorConfig {
        proposal: Proposal::Paper,
        ..cfg
    };
    let other = engine::rejuvenate_with_threads(&start, &diffs, &noise, &paper, f, 1);
    assert_ne!(one, other, "the adaptation phase changes the chain");
}

#[test]
fn the_adaptation_reaches_the_target_acceptance_on_a_60_judgment_archive() {
    let diffs = archive(60);
    let noise = Noise::RidgeIntegrated(0.25);
    let cfg = PosteriorConfig::default();
    let w_star = crate::GridWorld::paper().true_utility();
    let start = crate::sphere::unit(&w_star, 25, "w").unwrap();
    // burn in with the paper's chain, so both chains start inside the posterior's mass
    let burn = PosteriorConfig {
        particles: 1,
        thin: 20_000,
        ..cfg
    };
    let start =
        engine::rejuvenate_with_threads(&start, &diffs, &noise, &burn, |_| stream(5, &[]), 1);
    let paper = mcmc::acceptance_rate(&start, &diffs, &noise, &cfg, 20_000, &mut stream(6, &[]));
    let cfg = adaptive(cfg);
    let acc = mcmc::acceptance_rate(&start, &diffs, &noise, &cfg, 20_000, &mut stream(6, &[]));
    let scale = mcmc::chain_scale(&start, &diffs, &noise, &cfg, &mut stream(6, &[]));
    // the paper's radii are too large here (about 0.1), and the adapted ones are not
    assert!(
        paper < mcmc::TARGET_ACCEPTANCE / 2.0,
        "the paper's proposal accepts {paper}"
    );
    assert!(
        (acc - mcmc::TARGET_ACCEPTANCE).abs() < 0.06,
        "acceptance {acc} at the adapted scale {scale}, target {}",
        mcmc::TARGET_ACCEPTANCE
    );
    assert!(scale < 1.0 && scale > mcmc::SCALE_RANGE[0], "{scale}");
}

#[test]
fn the_adaptation_follows_the_acceptance_it_is_given() {
    // A step that accepts exactly when its scale is below 0.1: the recursion settles there.
    let s = mcmc::adapt_scale(4000, |s| s < 0.1);
    assert!((0.07..0.13).contains(&s), "{s}");
    // always accepted: the scale stays at its upper bound; never: it falls towards its lower one
    assert_eq!(mcmc::adapt_scale(500, |_| true), mcmc::SCALE_RANGE[1]);
    assert!(mcmc::adapt_scale(4000, |_| false) < 1e-3);
    assert_eq!(mcmc::adapt_scale(0, |_| false), 1.0);
}

#[test]
fn the_paper_proposal_is_the_default_and_a_header_without_the_field_reads_as_it() {
    assert_eq!(PosteriorConfig::default().proposal, Proposal::Paper);
    assert_eq!(crate::Settings::DEFAULT.posterior.proposal, Proposal::Paper);
    let json = serde_json::to_string(&crate::Settings::default()).unwrap();
    assert!(!json.contains("proposal"), "{json}");
    let read: crate::Settings = serde_json::from_str("{}").unwrap();
    assert_eq!(read.posterior.proposal, Proposal::Paper);
    let mut a = crate::Settings::default();
    a.posterior.proposal = Proposal::Adaptive;
    let json = serde_json::to_string(&a).unwrap();
    assert!(json.contains(r#""proposal":"adaptive""#), "{json}");
    assert_eq!(serde_json::from_str::<crate::Settings>(&json).unwrap(), a);
    assert_eq!("adaptive".parse::<Proposal>().unwrap(), Proposal::Adaptive);
    let e = "wide".parse::<Proposal>().unwrap_err();
    assert!(e.to_string().contains("proposal"), "{e}");
    let lanes = PosteriorConfig {
        sampler: Sampler::Lanes,
        proposal: Proposal::Adaptive,
        ..PosteriorConfig::default()
    };
    // the lane chain adapts too
    lanes.validate().unwrap();
}

#[test]
fn the_lane_chain_adapts_like_the_scalar_one() {
    // on the circle, the adapted lane chain's kept states follow the quadrature
    let noise = Noise::RidgeIntegrated(0.5);
    let diffs = diffs_of(2, &[&[0.6, -0.2], &[0.1, 0.5]]);
    let cfg = adaptive(PosteriorConfig {
        ess_ratio: 1.0 + 1e-12,
        thin: 10,
        chains: 4,
        sampler: Sampler::Lanes,
        ..config(20_000)
    });
    let mut post = Posterior::prior(2, cfg, noise, &mut stream(3, &[])).unwrap();
    assert!(
        post.observe(&diffs, |c| stream(4, &[c as u64]))
            .unwrap()
            .rejuvenated
    );
    for (j, &m) in post.mean().iter().enumerate() {
        let exact = circle_expectation(&diffs, &noise, |w| w[j]);
        assert!((m - exact).abs() < 0.03, "w[{j}]: {m} vs {exact}");
    }
    // on a 60-judgment archive in R^25 it reaches the target acceptance, as the scalar chain does
    let diffs = archive(60);
    let noise = Noise::RidgeIntegrated(0.25);
    let w_star = crate::GridWorld::paper().true_utility();
    let start = crate::sphere::unit(&w_star, 25, "w").unwrap();
    let burn = PosteriorConfig {
        particles: 1,
        thin: 20_000,
        ..PosteriorConfig::default()
    };
    let start =
        engine::rejuvenate_with_threads(&start, &diffs, &noise, &burn, |_| stream(5, &[]), 1);
    let lanes = adaptive(PosteriorConfig {
        sampler: Sampler::Lanes,
        ..PosteriorConfig::default()
    });
    let paper = PosteriorConfig {
        proposal: Proposal::Paper,
        ..lanes
    };
    let acc = kernel::acceptance_rate(&start, &diffs, &noise, &lanes, 20_000, &mut stream(6, &[]));
    let acc_paper =
        kernel::acceptance_rate(&start, &diffs, &noise, &paper, 20_000, &mut stream(6, &[]));
    assert!(
        (acc - mcmc::TARGET_ACCEPTANCE).abs() < 0.06,
        "lane acceptance {acc} adapted, {acc_paper} with the paper's radius"
    );
    assert!(acc_paper < mcmc::TARGET_ACCEPTANCE / 2.0, "{acc_paper}");
}

fn resample_move(cfg: PosteriorConfig) -> PosteriorConfig {
    PosteriorConfig {
        rejuvenation: Rejuvenation::ResampleMove,
        ..cfg
    }
}

#[test]
fn systematic_resampling_keeps_each_particle_within_one_of_its_expected_count() {
    let weights = [0.5, 0.0, 0.25, 0.125, 0.125, 0.0];
    for u in [0.0, 0.3, 0.999_999] {
        let picks = smc::systematic(&weights, u);
        assert_eq!(picks.len(), weights.len());
        for (i, &w) in weights.iter().enumerate() {
            let count = picks.iter().filter(|&&p| p == i).count() as f64;
            let expected = w * weights.len() as f64;
            assert!(
                (count - expected).abs() < 1.0 + 1e-9,
                "u = {u}: particle {i} drawn {count} times, expected {expected}"
            );
            if w == 0.0 {
                assert_eq!(count, 0.0, "u = {u}: a weightless particle was drawn");
            }
        }
    }
}

#[test]
fn resample_move_samples_the_posterior_on_the_circle_and_sphere() {
    resample_move_on_the_circle_and_sphere(Ellipses::Mixed);
}

#[test]
fn resample_move_with_fitted_ellipses_samples_the_posterior_on_the_circle_and_sphere() {
    resample_move_on_the_circle_and_sphere(Ellipses::Fitted);
}

fn resample_move_on_the_circle_and_sphere(ellipses: Ellipses) {
    let cfg = PosteriorConfig {
        ellipses,
        ..resample_move(pure_mcmc())
    };
    let post = assert_circle_means(cfg);
    assert!((post.ess() - post.n_particles() as f64).abs() < 1e-6);
    let noise = Noise::Gaussian(0.2);
    let diffs = diffs_of(3, &[&[0.5, -0.2, 0.1], &[0.0, 0.3, -0.4], &[0.2, 0.2, 0.2]]);
    let mut post = Posterior::prior(3, cfg, noise, &mut stream(5, &[])).unwrap();
    let report = post.observe(&diffs, |c| stream(6, &[c as u64])).unwrap();
    assert!(report.rejuvenated);
    for j in 0..3 {
        let m = post.mean()[j];
        let exact = sphere_expectation(&diffs, &noise, |w| w[j]);
        assert!(
            (m - exact).abs() < 0.03,
            "sphere w[{j}]: {m} vs quadrature {exact}"
        );
        let m2: f64 = (0..post.n_particles())
            .map(|i| post.weights()[i] * post.point(i)[j].powi(2))
            .sum();
        let exact = sphere_expectation(&diffs, &noise, |w| w[j] * w[j]);
        assert!(
            (m2 - exact).abs() < 0.03,
            "sphere E[w{j}^2]: {m2} vs {exact}"
        );
    }
    // every particle is on the sphere
    for i in 0..post.n_particles() {
        assert!((sphere::norm(post.point(i)) - 1.0).abs() < 1e-12);
    }
}

#[test]
fn resample_move_samples_the_joint_posterior_and_cant_tell() {
    let (diffs, cfg) = joint_case();
    let cfg = resample_move(PosteriorConfig {
        ess_ratio: 1.0 + 1e-12,
        ..cfg
    });
    let noise = Noise::RidgeIntegrated(0.25);
    let mut post = Posterior::prior(2, cfg, noise, &mut stream(13, &[])).unwrap();
    let report = post.observe(&diffs, |c| stream(14, &[c as u64])).unwrap();
    assert!(report.rejuvenated);
    let params = post.params().unwrap();
    assert!(params.iter().all(|&m| (0.0625..=2.0).contains(&m)));
    assert_matches_joint_quadrature(&post, &diffs, 0.03, 0.03);
}

/// Noisy judgments between random unit vectors of `R^dim` by a teacher with utility `truth`.
fn random_judgments(truth: &[f64], noise: &Noise, count: usize, seed: u64) -> Diffs {
    let dim = truth.len();
    let mut rng = stream(seed, &[]);
    let mut diffs = Diffs::new(dim);
    for _ in 0..count {
        let mut a = vec![0.0; dim];
        let mut b = vec![0.0; dim];
        sphere::sample_uniform(&mut rng, &mut a);
        sphere::sample_uniform(&mut rng, &mut b);
        let z = sphere::dot(truth, &a) - sphere::dot(truth, &b);
        if rng.random::<f64>() < noise.p(z) {
            diffs.push(&a, &b);
        } else {
            diffs.push(&b, &a);
        }
    }
    diffs
}

#[test]
fn resample_move_with_a_diagonal_frame_matches_importance_sampling_in_r80() {
    // above smc::FULL_MAX dimensions the fitted covariance is diagonal
    let dim = 80;
    assert!(dim > smc::FULL_MAX);
    let noise = Noise::RidgeIntegrated(0.5);
    let mut truth = vec![0.0; dim];
    sphere::sample_uniform(&mut stream(41, &[]), &mut truth);
    let diffs = random_judgments(&truth, &noise, 12, 42);
    let cfg = resample_move(config(10_000));
    let mut post = Posterior::prior(dim, cfg, noise, &mut stream(43, &[])).unwrap();
    let mut renewed = 0;
    for k in 1..=diffs.len() {
        let mut part = Diffs::new(dim);
        part.data.extend_from_slice(&diffs.data[..dim * k]);
        let r = post
            .observe(&part, |c| stream(44, &[k as u64, c as u64]))
            .unwrap();
        renewed += usize::from(r.rejuvenated);
    }
    assert!(renewed >= 1, "no rejuvenation");
    let is_cfg = PosteriorConfig {
        rejuvenate: false,
        ..config(200_000)
    };
    let mut is = Posterior::prior(dim, is_cfg, noise, &mut stream(45, &[])).unwrap();
    is.observe(&diffs, |c| stream(46, &[c as u64])).unwrap();
    assert!(is.ess() > 1_000.0, "the reference's ESS is {}", is.ess());
    // the mean's projection on the judgments' directions, where the posterior moved
    for j in 0..diffs.len() {
        let d = diffs.get(j);
        let (m, e) = (sphere::dot(&post.mean(), d), sphere::dot(&is.mean(), d));
        assert!(
            (m - e).abs() < 0.03,
            "<w, d_{j}>: resample-move {m} vs importance sampling {e}"
        );
    }
}

#[test]
fn resample_move_over_a_long_session_matches_importance_sampling_in_r4() {
    long_session_in_r4(Ellipses::Mixed);
}

#[test]
fn resample_move_with_fitted_ellipses_over_a_long_session_matches_importance_sampling_in_r4() {
    long_session_in_r4(Ellipses::Fitted);
}

fn long_session_in_r4(ellipses: Ellipses) {
    // 30 noisy judgments in R^4, told one at a time, renewed by resample-move whenever ESS falls
    // below n / 5; the truth is plain importance sampling from 400,000 prior draws (these
    // judgments leave it an ESS of about 2,000, so its error is about 0.01).
    let noise = Noise::RidgeIntegrated(0.5);
    let mut rng = stream(21, &[]);
    let truth_w = [0.6, -0.5, 0.4, 0.48];
    let mut diffs = Diffs::new(4);
    for _ in 0..30 {
        let mut a = [0.0; 4];
        let mut b = [0.0; 4];
        sphere::sample_uniform(&mut rng, &mut a);
        sphere::sample_uniform(&mut rng, &mut b);
        let z = sphere::dot(&truth_w, &a) - sphere::dot(&truth_w, &b);
        let better = rng.random::<f64>() < noise.p(z);
        if better {
            diffs.push(&a, &b);
        } else {
            diffs.push(&b, &a);
        }
    }
    let cfg = PosteriorConfig {
        ellipses,
        ..resample_move(config(10_000))
    };
    let mut post = Posterior::prior(4, cfg, noise, &mut stream(22, &[])).unwrap();
    let mut renewed = 0;
    for k in 1..=diffs.len() {
        let mut part = Diffs::new(4);
        part.data.extend_from_slice(&diffs.data[..4 * k]);
        let r = post
            .observe(&part, |c| stream(23, &[k as u64, c as u64]))
            .unwrap();
        renewed += usize::from(r.rejuvenated);
    }
    assert!(renewed >= 2, "only {renewed} rejuvenations");
    let is_cfg = PosteriorConfig {
        rejuvenate: false,
        ..config(400_000)
    };
    let mut is = Posterior::prior(4, is_cfg, noise, &mut stream(24, &[])).unwrap();
    is.observe(&diffs, |c| stream(25, &[c as u64])).unwrap();
    assert!(is.ess() > 1_000.0, "the reference's ESS is {}", is.ess());
    for (j, (m, e)) in post.mean().iter().zip(is.mean()).enumerate() {
        assert!(
            (m - e).abs() < 0.03,
            "w[{j}]: resample-move {m} vs importance sampling {e}"
        );
    }
    for (j, (s, e)) in post.spread().iter().zip(is.spread()).enumerate() {
        assert!(
            (s - e).abs() < 0.03,
            "sd of w[{j}]: resample-move {s} vs importance sampling {e}"
        );
    }
}

#[test]
fn resample_move_recovers_degenerate_weights_and_does_not_depend_on_the_thread_count() {
    // a judgment every particle contradicts beyond the ridge: all weights zero
    let noise = Noise::Ridge(0.05);
    let cfg = resample_move(PosteriorConfig {
        rejuvenate: false,
        ..config(64)
    });
    let mut post = Posterior::prior(2, cfg, noise, &mut stream(31, &[])).unwrap();
    // pin the particles where the judgment excludes them
    let diffs = diffs_of(2, &[&[1.0, 0.0], &[0.9, 0.1]]);
    post.points = (0..64).flat_map(|_| [-1.0, 0.0]).collect();
    let report = post.observe(&diffs, |c| stream(32, &[c as u64])).unwrap();
    assert!(report.degenerate && report.rejuvenated);
    for i in 0..post.n_particles() {
        assert!(diffs.ln_likelihood(&noise, post.point(i), 0) > f64::NEG_INFINITY);
    }
    // the same renewal on one thread and on three
    let cfg = resample_move(config(1_000));
    let mut cloud = Posterior::prior(3, cfg, Noise::Gaussian(0.3), &mut stream(33, &[])).unwrap();
    let diffs = diffs_of(3, &[&[0.5, -0.2, 0.1], &[0.0, 0.3, -0.4]]);
    cloud.observe(&diffs, |_| stream(0, &[])).ok();
    let target = smc::Target {
        n: 1_000,
        dim: 3,
        diffs: &diffs,
        noise: &Noise::Gaussian(0.3),
        cfg: &cfg,
        three: false,
    };
    let run = |threads| {
        smc::rejuvenate_with_threads(
            smc::Start::Cloud {
                points: cloud.points(),
                weights: cloud.weights(),
                params: None,
            },
            target,
            |b| stream(34, &[b as u64]),
            threads,
        )
    };
    assert_eq!(run(1), run(3));
}

#[test]
fn a_file_without_rejuvenation_reads_as_the_papers_chain() {
    let cfg: PosteriorConfig = serde_json::from_str("{}").unwrap();
    assert_eq!(cfg.rejuvenation, Rejuvenation::Paper);
    let rm = resample_move(PosteriorConfig::default());
    let text = serde_json::to_string(&rm).unwrap();
    assert!(
        text.contains("\"rejuvenation\":\"resample-move\""),
        "{text}"
    );
    let paper = PosteriorConfig {
        rejuvenation: Rejuvenation::Paper,
        ..rm
    };
    assert!(
        !serde_json::to_string(&paper)
            .unwrap()
            .contains("rejuvenation")
    );
    assert_eq!(
        crate::Settings::DEFAULT.posterior.rejuvenation,
        Rejuvenation::ResampleMove,
        "the learner's default"
    );
    let bad = PosteriorConfig { moves: 0, ..rm };
    assert!(bad.validate().is_err());
}

/// Posterior expectation of `f(w)` on the circle under the answer model `answers`, by the
/// trapezoid rule in the angle.
fn circle_expectation3(
    diffs: &Diffs,
    noise: &Noise,
    answers: AnswerModel,
    f: impl Fn(&[f64]) -> f64,
) -> f64 {
    let k = 200_000;
    let (mut num, mut den) = (0.0, 0.0);
    for i in 0..k {
        let t = 2.0 * std::f64::consts::PI * i as f64 / k as f64;
        let w = [t.cos(), t.sin()];
        let p = diffs.ln_likelihood3(noise, answers, &w, 0).exp();
        num += p * f(&w);
        den += p;
    }
    num / den
}

/// Judgments on the circle pointing at `w = (1, 0)`, one "can't tell", and one clear mistake:
/// a "better" for the side that loses by 0.8 under `(1, 0)`, far above `M = 1/4`.
fn lapse_case() -> Diffs {
    let mut diffs = diffs_of(2, &[&[0.6, -0.2], &[0.5, 0.3], &[0.4, 0.1]]);
    diffs.push_cant_tell(&[0.1, 0.15], &[0.0, 0.0]);
    diffs.data.extend_from_slice(&[-0.8, 0.05]);
    diffs
}

#[test]
fn a_lapse_matches_quadrature_on_the_circle_for_every_sampler() {
    let noise = Noise::RidgeIntegrated(0.25);
    let diffs = lapse_case();
    let answers = AnswerModel::new(0.5, 0.1);
    let exact: Vec<f64> = (0..2)
        .map(|j| circle_expectation3(&diffs, &noise, answers, |w| w[j]))
        .collect();
    let base = PosteriorConfig {
        cant_tell: 0.5,
        lapse: 0.1,
        ..config(20_000)
    };
    let importance = PosteriorConfig {
        rejuvenate: false,
        ..config(40_000)
    };
    let cases = [
        (
            "importance",
            PosteriorConfig {
                cant_tell: 0.5,
                lapse: 0.1,
                ..importance
            },
        ),
        (
            "paper",
            PosteriorConfig {
                ess_ratio: 1.0 + 1e-12,
                thin: 10,
                chains: 2,
                ..base
            },
        ),
        (
            "resample-move",
            resample_move(PosteriorConfig {
                ess_ratio: 1.0 + 1e-12,
                ..base
            }),
        ),
        (
            "lanes",
            PosteriorConfig {
                ess_ratio: 1.0 + 1e-12,
                thin: 10,
                sampler: Sampler::Lanes,
                ..base
            },
        ),
    ];
    for (name, cfg) in cases {
        let mut post = Posterior::prior(2, cfg, noise, &mut stream(21, &[])).unwrap();
        let report = post.observe(&diffs, |c| stream(22, &[c as u64])).unwrap();
        assert!(!report.degenerate, "{name}: the lapse explains the mistake");
        assert_eq!(report.rejuvenated, cfg.rejuvenate, "{name}");
        for j in 0..2 {
            let m = post.mean()[j];
            assert!(
                (m - exact[j]).abs() < 0.02,
                "{name} w[{j}]: particles {m} vs quadrature {}",
                exact[j]
            );
        }
    }
    // the mistake barely moves the posterior: the lapse explains it at any w
    let without: Vec<f64> = {
        let mut d = diffs.clone();
        d.data.truncate(4 * 2);
        (0..2)
            .map(|j| circle_expectation3(&d, &noise, answers, |w| w[j]))
            .collect()
    };
    assert!(
        exact[0] > 0.7 && (exact[0] - without[0]).abs() < 0.1,
        "{exact:?} vs {without:?}"
    );
}

#[test]
fn a_clear_mistake_empties_the_posterior_without_a_lapse_and_not_with_one() {
    let noise = Noise::RidgeIntegrated(0.25);
    let diffs = lapse_case();
    for lapse in [0.0, 0.05] {
        let cfg = PosteriorConfig {
            cant_tell: 0.5,
            lapse,
            ..resample_move(config(2000))
        };
        let mut post = Posterior::prior(2, cfg, noise, &mut stream(23, &[])).unwrap();
        // the judgments one by one, as a session makes them
        let mut seen = Diffs::new(2);
        let mut degenerate = false;
        for i in 0..diffs.len() {
            if diffs.is_cant_tell(i) {
                seen.cant_tell.push(i);
            }
            seen.data.extend_from_slice(diffs.get(i));
            degenerate |= post
                .observe(&seen, |c| stream(24, &[c as u64]))
                .unwrap()
                .degenerate;
        }
        // Without a lapse the mistake leaves weight only where `<w, (-0.8, 0.05)> > -1/4`, far
        // from (1, 0); with one, most of the mass stays near (1, 0) and no update empties it.
        let near: f64 = (0..post.n_particles())
            .filter(|&i| post.point(i)[0] > 0.9)
            .map(|i| post.weights()[i])
            .sum();
        if lapse == 0.0 {
            assert_eq!(near, 0.0);
        } else {
            assert!(!degenerate);
            assert!(near > 0.25, "{near}");
        }
    }
}

#[test]
fn no_lapse_reads_and_writes_as_before_and_a_bad_lapse_is_refused() {
    let cfg: PosteriorConfig = serde_json::from_str("{}").unwrap();
    assert_eq!(cfg.lapse, 0.0);
    let text = serde_json::to_string(&PosteriorConfig::DEFAULT).unwrap();
    assert!(!text.contains("lapse"), "{text}");
    let with = PosteriorConfig {
        lapse: 0.1,
        ..PosteriorConfig::DEFAULT
    };
    let text = serde_json::to_string(&with).unwrap();
    assert!(text.contains("\"lapse\":0.1"), "{text}");
    assert_eq!(
        serde_json::from_str::<PosteriorConfig>(&text).unwrap(),
        with
    );
    for bad in [-0.1, 1.0, 1.5, f64::NAN, f64::INFINITY] {
        let e = PosteriorConfig {
            lapse: bad,
            ..PosteriorConfig::DEFAULT
        }
        .validate()
        .unwrap_err();
        assert!(
            matches!(e, Error::Config { name: "lapse", .. }) && e.to_string().contains("[0, 1)"),
            "{bad}: {e}"
        );
    }
    // a lapse works with a model without a threshold too (no "can't tell" needed)
    assert!(with.validate_with(Noise::Logistic(0.1)).is_ok());
}

#[test]
fn no_lapse_is_the_three_answer_update_bit_for_bit() {
    // with a lapse of 0 the importance update adds exactly the three-answer model's logarithms
    let noise = Noise::RidgeIntegrated(0.25);
    let diffs = lapse_case();
    let cfg = PosteriorConfig {
        cant_tell: 0.5,
        rejuvenate: false,
        ..config(500)
    };
    assert_eq!(cfg.answers(), AnswerModel::new(0.5, 0.0));
    let mut post = Posterior::prior(2, cfg, noise, &mut stream(25, &[])).unwrap();
    let mut seen = Diffs::new(2);
    for i in 0..4 {
        if diffs.is_cant_tell(i) {
            seen.cant_tell.push(i);
        }
        seen.data.extend_from_slice(diffs.get(i));
        post.observe(&seen, |c| stream(26, &[c as u64])).unwrap();
    }
    for i in 0..post.n_particles() {
        let mut want = 0.0;
        for j in 0..seen.len() {
            let z = sphere::dot(post.point(i), seen.get(j));
            want += if seen.is_cant_tell(j) {
                noise.ln_p_cant_tell(z, 0.5)
            } else {
                noise.ln_p_better(z, 0.5)
            };
        }
        assert_eq!(
            post.ln_weights()[i].to_bits(),
            want.to_bits(),
            "particle {i}"
        );
        let z = sphere::dot(post.point(i), diffs.get(4));
        assert_eq!(
            post.p_better_at(i, z).to_bits(),
            noise.p_better(z, 0.5).to_bits()
        );
    }
}

#[test]
fn mixed_ellipses_spread_a_cloud_of_one_point_under_a_flat_likelihood_where_fitted_ones_cannot() {
    // Every weight on one particle: the fitted Gaussian is a thin line along it (the lifted
    // radius' spread, plus a small ridge), so its ellipses barely turn the direction. Under a
    // nearly flat likelihood (one judgment, a very noisy judge) the posterior is nearly the
    // uniform prior; the prior's ellipses, half the moves of `mixed`, spread the cloud over it.
    let dim = 8;
    let noise = Noise::Logistic(50.0);
    let mut d = vec![0.0; dim];
    d[0] = 1.0;
    d[1] = -1.0;
    let diffs = diffs_of(dim, &[&d]);
    let n = 2_000;
    let mut points = vec![0.0; n * dim];
    for p in points.chunks_exact_mut(dim) {
        p[2] = 1.0;
    }
    let mut weights = vec![0.0; n];
    weights[0] = 1.0;
    let resultant = |ellipses: Ellipses| {
        let cfg = PosteriorConfig {
            ellipses,
            moves: 5,
            ..resample_move(config(n))
        };
        let target = smc::Target {
            n,
            dim,
            diffs: &diffs,
            noise: &noise,
            cfg: &cfg,
            three: false,
        };
        let (out, _) = smc::rejuvenate_with_threads(
            smc::Start::Cloud {
                points: &points,
                weights: &weights,
                params: None,
            },
            target,
            |c| stream(41, &[c as u64]),
            1,
        );
        let mut mean = vec![0.0; dim];
        for p in out.chunks_exact(dim) {
            assert!((sphere::norm(p) - 1.0).abs() < 1e-9, "{}", sphere::norm(p));
            mean.iter_mut().zip(p).for_each(|(m, x)| *m += x / n as f64);
        }
        sphere::norm(&mean)
    };
    let (fitted, mixed) = (resultant(Ellipses::Fitted), resultant(Ellipses::Mixed));
    // Uniform directions have a mean resultant length of about 1 / sqrt(n) = 0.02.
    assert!(fitted > 0.9, "fitted: {fitted}");
    assert!(mixed < 0.3, "mixed: {mixed}");
}
