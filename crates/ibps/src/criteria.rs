//! Selection criteria (paper section 2.2, SPEC 4), estimated with the weighted particles.
//!
//! - `EU(u) = sum omega_i <w_i, u> = <w_bar, u>`;
//! - `EUS_NL(u; u_best) = sum omega_i max(<w_i, u>, <w_i, u_best>)`;
//! - `EUS_N(u; u_best) = sum omega_i [<w_i, u> P(z_i) + <w_i, u_best> (1 - P(z_i))]`, `z_i = <w_i, u - u_best>`;
//! - `EPU_N({u, u'})` (eq. 2): the expected best expected utility after the expert's answer.
//!
//! Lemma 1: `EUS_NL - L_N <= EUS_N <= EUS_NL` for the `ridge-integrated` model. Theorem 1:
//! `max EUS_N >= max EPU_N - L_N`.

use crate::mdp::{Mdp, PiOptions, expected_features, policy_iteration};
use crate::noise::{Noise, NoiseModel};
use crate::posterior::Posterior;
use crate::sphere::dot;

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
        .map(|(p, &w)| {
            if w == 0.0 {
                return 0.0;
            }
            let (a, b) = (dot(p, u), dot(p, u_best));
            let pz = noise.p(a - b);
            w * (a * pz + b * (1.0 - pz))
        })
        .sum()
}

/// `P_N(u > u' | U_t) = sum omega_i P(<w_i, u - u'>)`.
pub fn prob_prefer(post: &Posterior, noise: &Noise, u: &[f64], u2: &[f64]) -> f64 {
    post.points()
        .chunks_exact(post.dim())
        .zip(post.weights())
        .map(|(p, &w)| w * noise.p(dot(p, u) - dot(p, u2)))
        .sum()
}

/// `EPU_N({u1, u2})` (eq. 2): `sum over answers of P_N(answer | U_t) * EU*(U_t + answer)`, where
/// `eu_star(w_bar)` returns `max_u <w_bar, u>` for an (unnormalised) posterior mean. Each answer
/// re-weights the particles by `P(answer | w_i)`.
pub fn epu_n(
    post: &Posterior,
    noise: &Noise,
    u1: &[f64],
    u2: &[f64],
    eu_star: impl Fn(&[f64]) -> f64,
) -> f64 {
    let dim = post.dim();
    let mut total = 0.0;
    for (a, b) in [(u1, u2), (u2, u1)] {
        let mut mass = 0.0;
        let mut mean = vec![0.0; dim];
        for (p, &w) in post.points().chunks_exact(dim).zip(post.weights()) {
            let q = w * noise.p(dot(p, a) - dot(p, b));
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
