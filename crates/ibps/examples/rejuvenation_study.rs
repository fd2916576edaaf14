//! Accuracy per CPU-second of the two rejuvenations (`rejuvenation = paper` and
//! `resample-move` with several numbers of moves) at 10, 60 and 200 judgments of a simulated
//! grid-world session (the paper's grid, `M_E = M_A = 1/4`, learner seed 1, 2,000 particles while
//! the archive is made), with `n = 10,000` particles, the paper's scale.
//!
//! 1. Truth at each `J`: the pooled states of `TRUTH_CHAINS` long Metropolis chains of the
//!    posterior of the first `J` judgments (`TRUTH_STEPS` steps each after `TRUTH_BURN`, every
//!    `TRUTH_THIN`-th kept); with `--joint` the joint posterior of `(w, M)`, `M` log-uniform on
//!    `[1/16, 2]`.
//! 2. For each of `REPS` replicates: a posterior from its own prior draw is told the `J`
//!    judgments one at a time with `resample-move` (renewed whenever ESS < n / 5), which gives the
//!    weighted cloud a session would hold at judgment `J`. Then each method renews it once more,
//!    on one thread, timed by this thread's CPU clock: the paper's chain of `thin * n` steps from
//!    the cloud's highest-weight particle, and resample-move with `moves` moves from the cloud.
//! 3. Per renewal: the angle between the sample's mean direction and the truth's; the mean over
//!    coordinates of the Kolmogorov-Smirnov distance between the sample's marginal and the
//!    truth's; the regret of the answer (Policy Iteration on the sample's mean) under the truth's
//!    mean, `1 - <E w, u(answer)> / <E w, u(truth's answer)>` (0 when the answers are worth the
//!    same);
//!    with `--joint`, the error of the posterior mean of `M` and whether its 90% interval holds
//!    the truth's median. Across replicates, the "mean-direction ESS" is the number of
//!    independent posterior draws whose mean direction would have the replicates' RMS angle.
//!
//! Prints a markdown table of medians; writes every renewal's row to the CSV.
//!
//! Options: `--noise=M` (the teacher's and the learner's `M`, default 1/4), `--moves=2,5,10,20`
//! (the moves compared), `--ellipses=fitted|mixed` (resample-move's ellipses, default `fitted`,
//! as the committed CSVs were made), `--no-paper` (leave out the paper's chain).
//!
//! `cargo run --release -p ibps --example rejuvenation_study [-- [--joint] [OPTIONS] [OUT.csv]]`

use std::io::Write;

use ibps::mdp::policy_iteration;
use ibps::posterior::study::{engine, joint, smc};
use ibps::posterior::{Ellipses, Posterior, PosteriorConfig, Rejuvenation};
use ibps::rng::{role, stream};
use ibps::{GridWorld, Learner, Noise, Settings, SimulatedExpert, run_simulated};

const TRUTH_CHAINS: usize = 4;
const TRUTH_BURN: usize = 100_000;
const TRUTH_STEPS: usize = 1_000_000;
const TRUTH_THIN: usize = 100;
const REPS: usize = 10;
const PARTICLES: usize = 10_000;
const JUDGMENTS: [usize; 3] = [10, 60, 200];
const MOVES: [usize; 4] = [2, 5, 10, 20];

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let joint_mode = args.iter().any(|a| a == "--joint");
    let out = args
        .iter()
        .find(|a| !a.starts_with("--"))
        .cloned()
        .unwrap_or_else(|| {
            if joint_mode {
                "results/rejuvenation-study-joint.csv".into()
            } else {
                "results/rejuvenation-study.csv".into()
            }
        });
    let g = GridWorld::paper();
    let mdp = g.build_tiled(None).expect("grid");
    let value_of = |name: &str| args.iter().find_map(|a| a.strip_prefix(name));
    let noise_m: f64 = value_of("--noise=").map_or(0.25, |v| {
        ibps::noise::parse_number(v).unwrap_or_else(|| panic!("--noise={v}: not a number"))
    });
    let moves_list: Vec<usize> = value_of("--moves=").map_or(MOVES.to_vec(), |v| {
        v.split(',')
            .map(|x| x.trim().parse().unwrap_or_else(|_| panic!("--moves={v}")))
            .collect()
    });
    let ellipses: Ellipses = value_of("--ellipses=")
        .map_or(Ok(Ellipses::Fitted), str::parse)
        .unwrap_or_else(|e| panic!("{e}"));
    let no_paper = args.iter().any(|a| a == "--no-paper");
    let noise = Noise::RidgeIntegrated(noise_m);
    let mut archive_settings = Settings::PAPER;
    archive_settings.posterior.particles = 2_000;
    archive_settings.posterior.rejuvenation = Rejuvenation::ResampleMove;
    let mut learner = Learner::new(mdp.clone(), archive_settings, 1).expect("settings");
    let mut expert =
        SimulatedExpert::new(&g.true_utility(), noise, stream(1, &[role::EXPERT])).expect("expert");
    let mut world = stream(1, &[role::WORLD]);
    let last = *JUDGMENTS.last().expect("judgments");
    eprintln!("making the archive of {last} judgments ...");
    run_simulated(&mdp, &mut learner, &mut expert, last, &mut world, &mut ()).expect("session");
    let all = learner.diffs().clone();
    let dim = all.dim;
    let pi = Settings::PAPER.select.pi();
    let answer = |mean: &[f64]| {
        policy_iteration(&mdp, &mdp.reward(mean).expect("dim"), &pi).expect("policy")
    };
    let s = Settings::PAPER;
    let value = |policy: &ibps::Policy, w: &[f64]| {
        let u = ibps::mdp::expected_features(
            &mdp,
            policy,
            s.select.gamma,
            s.select.horizon,
            s.select.normalize,
        );
        ibps::sphere::dot(&u, w)
    };
    let base = PosteriorConfig {
        particles: PARTICLES,
        competence_prior: joint_mode.then_some(ibps::noise::DEFAULT_COMPETENCE_PRIOR),
        // the sequential clouds too
        ellipses,
        ..PosteriorConfig::default()
    };

    let mut csv = std::fs::File::create(&out).unwrap_or_else(|e| panic!("{out}: {e}"));
    writeln!(
        csv,
        "judgments,method,rep,cpu_s,angle_deg,ks,answer_regret,m_error,m_covered"
    )
    .expect("write");
    println!(
        "| judgments | method | CPU-s per renewal (median) | angle to truth, degrees (median) | RMS angle | mean-direction ESS | marginal KS (median) | answer's regret (median, max) |{}",
        if joint_mode {
            " error of E[M] (median) | 90% interval of M holds the truth's median |"
        } else {
            ""
        }
    );
    println!(
        "|---|---|---|---|---|---|---|---|{}",
        if joint_mode { "---|---|" } else { "" }
    );
    for &j in &JUDGMENTS {
        let mut diffs = ibps::posterior::Diffs::new(dim);
        diffs.data.extend_from_slice(&all.data[..j * dim]);
        eprintln!("truth at {j} judgments ...");
        let truth = Truth::new(&diffs, &noise, &base, joint_mode);
        let truth_value = value(&answer(&truth.mean), &truth.mean);
        let mut methods: Vec<(String, PosteriorConfig)> = vec![(
            "paper (thin 500)".into(),
            PosteriorConfig {
                chains: 1,
                rejuvenation: Rejuvenation::Paper,
                ..base
            },
        )];
        if no_paper {
            methods.clear();
        }
        for &m in &moves_list {
            methods.push((
                format!("resample-move ({m} moves)"),
                PosteriorConfig {
                    rejuvenation: Rejuvenation::ResampleMove,
                    moves: m,
                    ellipses,
                    ..base
                },
            ));
        }
        let mut rows: Vec<Vec<Row>> = vec![Vec::new(); methods.len()];
        for rep in 0..REPS {
            eprintln!("  {j} judgments, replicate {rep} ...");
            let cloud = cloud_at(&diffs, &noise, &base, rep as u64);
            for (k, (_, cfg)) in methods.iter().enumerate() {
                let cpu = cpu_ns();
                let (points, params) = renew(&cloud, &diffs, &noise, cfg, rep as u64);
                let cpu_s = (cpu_ns() - cpu) as f64 * 1e-9;
                let mean = mean_of(&points, dim);
                let dir = unit(&mean);
                let ks = (0..dim)
                    .map(|c| ks(column(&points, dim, c), truth.column(c)))
                    .sum::<f64>()
                    / dim as f64;
                let (m_error, m_covered) = match &params {
                    Some(ms) => {
                        let e = ms.iter().sum::<f64>() / ms.len() as f64;
                        let mut sorted = ms.clone();
                        sorted.sort_by(f64::total_cmp);
                        let lo = sorted[sorted.len() / 20];
                        let hi = sorted[sorted.len() * 19 / 20];
                        (
                            e - truth.m_mean,
                            lo <= truth.m_median && truth.m_median <= hi,
                        )
                    }
                    None => (0.0, true),
                };
                rows[k].push(Row {
                    cpu_s,
                    angle: angle(&dir, &truth.dir),
                    ks,
                    regret: 1.0 - value(&answer(&mean), &truth.mean) / truth_value,
                    m_error,
                    m_covered,
                });
            }
        }
        for (k, (name, _)) in methods.iter().enumerate() {
            let r = &rows[k];
            for (rep, x) in r.iter().enumerate() {
                writeln!(
                    csv,
                    "{j},{name},{rep},{:.6},{:.6},{:.6},{:.6},{:.6},{}",
                    x.cpu_s, x.angle, x.ks, x.regret, x.m_error, x.m_covered
                )
                .expect("write");
            }
            let rms = (r.iter().map(|x| x.angle.powi(2)).sum::<f64>() / r.len() as f64).sqrt();
            let dir_ess = truth.dir_var / rms.to_radians().powi(2);
            let regret = r.iter().map(|x| x.regret).fold(0.0_f64, f64::max);
            let joint_cols = if joint_mode {
                format!(
                    " {:.4} | {}/{} |",
                    median(r.iter().map(|x| x.m_error.abs()).collect()),
                    r.iter().filter(|x| x.m_covered).count(),
                    r.len()
                )
            } else {
                String::new()
            };
            println!(
                "| {j} | {name} | {:.3} | {:.3} | {rms:.3} | {dir_ess:.0} | {:.4} | {:.4}, {regret:.4} |{joint_cols}",
                median(r.iter().map(|x| x.cpu_s).collect()),
                median(r.iter().map(|x| x.angle).collect()),
                median(r.iter().map(|x| x.ks).collect()),
                median(r.iter().map(|x| x.regret).collect()),
            );
        }
    }
    println!("\nwrote {out}");
}

#[derive(Clone)]
struct Row {
    cpu_s: f64,
    angle: f64,
    ks: f64,
    regret: f64,
    m_error: f64,
    m_covered: bool,
}

/// The long chains' pooled states and their summaries.
struct Truth {
    dim: usize,
    points: Vec<f64>,
    mean: Vec<f64>,
    dir: Vec<f64>,
    /// The variance of an i.i.d. sample's mean direction, times its size (to first order).
    dir_var: f64,
    m_mean: f64,
    m_median: f64,
}

impl Truth {
    fn new(
        diffs: &ibps::posterior::Diffs,
        noise: &Noise,
        base: &PosteriorConfig,
        joint_mode: bool,
    ) -> Self {
        let dim = diffs.dim;
        let w0 = unit(&GridWorld::paper().true_utility());
        let mut points = Vec::new();
        let mut params = Vec::new();
        for c in 0..TRUTH_CHAINS {
            let seed = 1000 + c as u64;
            let burn = PosteriorConfig {
                particles: 1,
                thin: TRUTH_BURN,
                chains: 1,
                ..*base
            };
            let keep = PosteriorConfig {
                particles: TRUTH_STEPS / TRUTH_THIN,
                thin: TRUTH_THIN,
                chains: 1,
                ..*base
            };
            if joint_mode {
                let (start, m) =
                    joint::rejuvenate(&w0, 0.25, diffs, noise, &burn, |_| stream(seed, &[0]));
                let (p, ms) =
                    joint::rejuvenate(&start, m[0], diffs, noise, &keep, |_| stream(seed, &[1]));
                points.extend(p);
                params.extend(ms);
            } else {
                let start = engine::rejuvenate_with_threads(
                    &w0,
                    diffs,
                    noise,
                    &burn,
                    |_| stream(seed, &[0]),
                    1,
                );
                points.extend(engine::rejuvenate_with_threads(
                    &start,
                    diffs,
                    noise,
                    &keep,
                    |_| stream(seed, &[1]),
                    1,
                ));
            }
        }
        let n = points.len() / dim;
        let mean = mean_of(&points, dim);
        let dir = unit(&mean);
        let norm2: f64 = mean.iter().map(|x| x * x).sum();
        // tr of the covariance orthogonal to the mean, over |mean|^2
        let mut trace = 0.0;
        let mut along = 0.0;
        for w in points.chunks(dim) {
            let d: Vec<f64> = w.iter().zip(&mean).map(|(a, m)| a - m).collect();
            trace += d.iter().map(|x| x * x).sum::<f64>();
            along += ibps::sphere::dot(&d, &dir).powi(2);
        }
        let dir_var = (trace - along) / n as f64 / norm2;
        let (m_mean, m_median) = if params.is_empty() {
            (0.0, 0.0)
        } else {
            let mut s = params.clone();
            s.sort_by(f64::total_cmp);
            (
                params.iter().sum::<f64>() / params.len() as f64,
                s[s.len() / 2],
            )
        };
        Truth {
            dim,
            points,
            mean,
            dir,
            dir_var,
            m_mean,
            m_median,
        }
    }

    fn column(&self, c: usize) -> Vec<f64> {
        column(&self.points, self.dim, c)
    }
}

/// The weighted cloud a resample-move session holds after the judgments, told one at a time.
fn cloud_at(
    diffs: &ibps::posterior::Diffs,
    noise: &Noise,
    base: &PosteriorConfig,
    rep: u64,
) -> Posterior {
    let cfg = PosteriorConfig {
        rejuvenation: Rejuvenation::ResampleMove,
        ..*base
    };
    let dim = diffs.dim;
    let mut post = Posterior::prior(dim, cfg, *noise, &mut stream(50 + rep, &[])).expect("prior");
    for k in 1..=diffs.len() {
        let mut part = ibps::posterior::Diffs::new(dim);
        part.data.extend_from_slice(&diffs.data[..k * dim]);
        post.observe(&part, |c| stream(60 + rep, &[k as u64, c as u64]))
            .expect("observe");
    }
    post
}

/// One renewal of the cloud by the method of `cfg`, on one thread.
fn renew(
    cloud: &Posterior,
    diffs: &ibps::posterior::Diffs,
    noise: &Noise,
    cfg: &PosteriorConfig,
    rep: u64,
) -> (Vec<f64>, Option<Vec<f64>>) {
    let rng = |c: usize| stream(70 + rep, &[c as u64]);
    let learnt = cfg.competence_prior.is_some();
    match cfg.rejuvenation {
        Rejuvenation::Paper => {
            let b = cloud.best_index();
            if learnt {
                let m = cloud.params().expect("params")[b];
                let (p, ms) = joint::rejuvenate(cloud.point(b), m, diffs, noise, cfg, rng);
                (p, Some(ms))
            } else {
                (
                    engine::rejuvenate_with_threads(cloud.point(b), diffs, noise, cfg, rng, 1),
                    None,
                )
            }
        }
        Rejuvenation::ResampleMove => {
            let target = smc::Target {
                n: cfg.particles,
                dim: diffs.dim,
                diffs,
                noise,
                cfg,
                three: learnt,
            };
            let start = smc::Start::Cloud {
                points: cloud.points(),
                weights: cloud.weights(),
                params: cloud.params(),
            };
            let (p, ms) = smc::rejuvenate_with_threads(start, target, rng, 1);
            (p, learnt.then_some(ms))
        }
    }
}

fn mean_of(points: &[f64], dim: usize) -> Vec<f64> {
    let n = (points.len() / dim) as f64;
    let mut m = vec![0.0; dim];
    for w in points.chunks(dim) {
        m.iter_mut().zip(w).for_each(|(a, b)| *a += b / n);
    }
    m
}

fn unit(v: &[f64]) -> Vec<f64> {
    ibps::sphere::unit(v, v.len(), "mean").expect("a mean")
}

fn column(points: &[f64], dim: usize, c: usize) -> Vec<f64> {
    points.chunks(dim).map(|w| w[c]).collect()
}

/// The angle between two unit vectors, in degrees.
fn angle(a: &[f64], b: &[f64]) -> f64 {
    ibps::sphere::dot(a, b).clamp(-1.0, 1.0).acos().to_degrees()
}

/// The two-sample Kolmogorov-Smirnov distance.
fn ks(mut a: Vec<f64>, mut b: Vec<f64>) -> f64 {
    a.sort_by(f64::total_cmp);
    b.sort_by(f64::total_cmp);
    let (mut i, mut j, mut d) = (0, 0, 0.0_f64);
    while i < a.len() && j < b.len() {
        let x = a[i].min(b[j]);
        while i < a.len() && a[i] <= x {
            i += 1;
        }
        while j < b.len() && b[j] <= x {
            j += 1;
        }
        d = d.max((i as f64 / a.len() as f64 - j as f64 / b.len() as f64).abs());
    }
    d
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// This thread's CPU time in nanoseconds (Linux `schedstat`; 0 elsewhere).
fn cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse().ok())
        .unwrap_or(0)
}
