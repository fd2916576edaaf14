//! Selection criteria (paper section 2.2, docs/algorithm.md §4), estimated with the weighted
//! particles.
//!
//! - `EU(u) = sum omega_i <w_i, u> = <w_bar, u>`;
//! - `EUS_NL(u; u_best) = sum omega_i max(<w_i, u>, <w_i, u_best>)`;
//! - `EUS_N(u; u_best) = sum omega_i [<w_i, u> P(z_i) + <w_i, u_best> (1 - P(z_i))]`, `z_i = <w_i, u - u_best>`;
//! - `EPU_N({u, u'})` (eq. 2): the expected best expected utility after the expert's answer.
//!
//! Two acquisition functions of APReL (Biyik et al.), for the pairwise query "is `u` better than
//! `u_best`?" with `p_i = P_A(z_i)` and `p_bar = sum omega_i p_i`, used as baselines:
//! - mutual information `I(answer; w) = H(p_bar) - sum omega_i H(p_i)` in bits, `H` the binary
//!   entropy (APReL's `mutual_information`, with weighted particles);
//! - expected volume removal `E[1 - P(answer)] = 1 - p_bar^2 - (1 - p_bar)^2 = 2 p_bar (1 - p_bar)`
//!   (APReL's `volume_removal` returns `sum_q P(q)^2`, which its optimiser minimises; this is one
//!   minus that, maximised). Both are non-negative; volume removal is largest for an
//!   uninformative query (`u = u_best`), the ill-posedness APReL's docs warn about.
//!
//! With a learnt competence each particle `i` judges with its own noise parameter `M_i`, so
//! every `P(z_i)` below is `P_{M_i}(z_i)` (the `noise` argument then names only the model); with
//! the three-answer model (`cant_tell > 0`) `P(z_i)` is `P(better | z_i)`, and "can't tell" keeps
//! `u_best` as the best; with a lapse rate `eps > 0` every answer probability is the lapsed one of
//! [`crate::noise::AnswerModel`] (`eps/2 + (1 - eps) P`).
//!
//! Lemma 1: `EUS_NL - L_N <= EUS_N <= EUS_NL` for the `ridge-integrated` model. Theorem 1:
//! `max EUS_N >= max EPU_N - L_N`.

use crate::mdp::{Mdp, PiOptions, expected_features, policy_iteration};
use crate::noise::Noise;
use crate::posterior::Posterior;
use crate::sphere::dot;

pub mod scorer;

pub use scorer::{Criterion, Scorer};

/// The noise model of particle `i`: `noise`, with the particle's own parameter when it is learnt.
fn particle_noise(post: &Posterior, noise: &Noise, i: usize) -> Noise {
    post.params().map_or(*noise, |p| noise.with_param(p[i]))
}

/// `<w_i, u>` for every particle.
pub fn utilities(post: &Posterior, u: &[f64]) -> Vec<f64> {
    post.points()
        .chunks_exact(post.dim())
        .map(|p| dot(p, u))
        .collect()
}

/// Expected utility `EU(u)`.
pub fn eu(post: &Posterior, u: &[f64]) -> f64 {
    dot(&post.mean(), u)
}

/// `EUS_NL(u; u_best)`.
pub fn eus_nl(post: &Posterior, u: &[f64], u_best: &[f64]) -> f64 {
    post.points()
        .chunks_exact(post.dim())
        .zip(post.weights())
        .map(|(p, &w)| {
            if w == 0.0 {
                0.0
            } else {
                w * dot(p, u).max(dot(p, u_best))
            }
        })
        .sum()
}

/// `EUS_N(u; u_best)` under the agent's noise model `noise`.
pub fn eus_n(post: &Posterior, noise: &Noise, u: &[f64], u_best: &[f64]) -> f64 {
    post.points()
        .chunks_exact(post.dim())
        .zip(post.weights())
        .enumerate()
        .map(|(i, (p, &w))| {
            if w == 0.0 {
                return 0.0;
            }
            let (a, b) = (dot(p, u), dot(p, u_best));
            let pz = post
                .answers()
                .p_better(&particle_noise(post, noise, i), a - b);
            w * (a * pz + b * (1.0 - pz))
        })
        .sum()
}

/// Binary entropy in bits, `0 ln 0 = 0`.
pub fn binary_entropy(p: f64) -> f64 {
    let h = |x: f64| if x > 0.0 { -x * x.log2() } else { 0.0 };
    h(p) + h(1.0 - p)
}

/// Mutual information (bits) between the answer to "`u` better than `u2`?" and `w`, from
/// `(omega_i, p_i)` pairs with weights summing to 1.
pub fn mutual_information_of(pairs: impl IntoIterator<Item = (f64, f64)>) -> f64 {
    let (mut p_bar, mut h_cond) = (0.0, 0.0);
    for (w, p) in pairs {
        p_bar += w * p;
        h_cond += w * binary_entropy(p);
    }
    (binary_entropy(p_bar.clamp(0.0, 1.0)) - h_cond).max(0.0)
}

/// Expected volume removed by the answer, `2 p_bar (1 - p_bar)`, from `(omega_i, p_i)` pairs.
pub fn volume_removal_of(pairs: impl IntoIterator<Item = (f64, f64)>) -> f64 {
    let p_bar: f64 = pairs
        .into_iter()
        .map(|(w, p)| w * p)
        .sum::<f64>()
        .clamp(0.0, 1.0);
    2.0 * p_bar * (1.0 - p_bar)
}

/// The `(omega_i, P(<w_i, u - u2>))` pairs of the particles of positive weight.
fn answer_probabilities<'a>(
    post: &'a Posterior,
    noise: &'a Noise,
    u: &'a [f64],
    u2: &'a [f64],
) -> impl Iterator<Item = (f64, f64)> + 'a {
    post.points()
        .chunks_exact(post.dim())
        .zip(post.weights())
        .enumerate()
        .filter(|(_, (_, w))| **w > 0.0)
        .map(move |(i, (p, &w))| {
            let z = dot(p, u) - dot(p, u2);
            (
                w,
                post.answers().lapsed(particle_noise(post, noise, i).p(z)),
            )
        })
}

/// APReL's mutual information for the query "`u` better than `u2`?" under `noise`, in bits.
pub fn mutual_information(post: &Posterior, noise: &Noise, u: &[f64], u2: &[f64]) -> f64 {
    mutual_information_of(answer_probabilities(post, noise, u, u2))
}

/// APReL's expected volume removal for the query "`u` better than `u2`?" under `noise`.
pub fn volume_removal(post: &Posterior, noise: &Noise, u: &[f64], u2: &[f64]) -> f64 {
    volume_removal_of(answer_probabilities(post, noise, u, u2))
}

/// `P_N(u > u' | U_t) = sum omega_i P(<w_i, u - u'>)` (the lapsed `P` with a lapse).
pub fn prob_prefer(post: &Posterior, noise: &Noise, u: &[f64], u2: &[f64]) -> f64 {
    post.points()
        .chunks_exact(post.dim())
        .zip(post.weights())
        .enumerate()
        .map(|(i, (p, &w))| {
            let z = dot(p, u) - dot(p, u2);
            w * post.answers().lapsed(particle_noise(post, noise, i).p(z))
        })
        .sum()
}

/// `EPU_N({u1, u2})` (eq. 2): `sum over answers of P_N(answer | U_t) * EU*(U_t + answer)`, where
/// `eu_star(w_bar)` returns `max_u <w_bar, u>` for an (unnormalised) posterior mean. Each answer
/// re-weights the particles by `P(answer | w_i)`; the three-answer model adds "can't tell".
pub fn epu_n(
    post: &Posterior,
    noise: &Noise,
    u1: &[f64],
    u2: &[f64],
    eu_star: impl Fn(&[f64]) -> f64,
) -> f64 {
    let dim = post.dim();
    let c = post.cant_tell();
    let answers = post.answers();
    let mut total = 0.0;
    // answers: u1 better, u2 better, can't tell (only in the three-answer model)
    for answer in 0..3 {
        let tie = answer == 2;
        if tie && c == 0.0 {
            continue;
        }
        let (a, b) = if answer == 1 { (u2, u1) } else { (u1, u2) };
        let mut mass = 0.0;
        let mut mean = vec![0.0; dim];
        for (i, (p, &w)) in post
            .points()
            .chunks_exact(dim)
            .zip(post.weights())
            .enumerate()
        {
            let n = particle_noise(post, noise, i);
            let z = dot(p, a) - dot(p, b);
            let q = w * if tie {
                answers.p_cant_tell(&n, z)
            } else {
                answers.p_better(&n, z)
            };
            mass += q;
            mean.iter_mut().zip(p).for_each(|(m, x)| *m += q * x);
        }
        if mass > 0.0 {
            // P(answer) * EU*(posterior after answer) = EU* evaluated on the unnormalised mean
            total += eu_star(&mean);
        }
    }
    total
}

/// `EU*` over a finite set of candidate feature vectors.
pub fn eu_star_over(candidates: &[Vec<f64>]) -> impl Fn(&[f64]) -> f64 + '_ {
    move |w| {
        candidates
            .iter()
            .map(|u| dot(w, u))
            .fold(f64::NEG_INFINITY, f64::max)
    }
}

/// `EU*` over the policies of an MDP: Policy Iteration for the reward `<w_bar, phi(s)>`.
pub fn eu_star_mdp<'a>(
    mdp: &'a Mdp,
    opts: &'a PiOptions,
    normalize: bool,
) -> impl Fn(&[f64]) -> f64 + 'a {
    move |w| {
        let reward = mdp
            .reward(w)
            .expect("posterior mean has the MDP's dimension");
        let pi = policy_iteration(mdp, &reward, opts).expect("validated options");
        dot(
            w,
            &expected_features(mdp, &pi, opts.gamma, opts.horizon, normalize),
        )
    }
}
