//! Rejuvenation of the joint posterior of the utility `w` and the noise parameter `M`
//! (docs/algorithm.md §3).
//!
//! Used when the noise parameter is learnt, or when "can't tell" answers enter the likelihood
//! (then `M` stays fixed and only `w` moves). The prior of `M` is log-uniform on `[lo, hi]`, that
//! is uniform in `ln M`. Each step of a chain alternates two Metropolis moves:
//!
//! - a move of `w` with `M` held, the random walk of [`super::mcmc`]: a radius `d ~ U[d_min,
//!   d_max]`, a point uniform in the ball `B(w, d)`, normalised;
//! - a move of `ln M` with `w` held (when `M` is learnt): `ln M' = ln M + s g`, `g` standard normal,
//!   `s ~ U[1/20, 1]` (a symmetric scale mixture, so narrow and wide posteriors both mix), rejected
//!   outside the prior's range.
//!
//! With `proposal = adaptive` the radius of the move of `w` is `s d`, `s` adapted per chain on the
//! moves of `w` before sampling, as in [`super::mcmc`] (`mcmc::adapt_scale`; the adaptation
//! steps alternate both moves).
//!
//! Both proposals are symmetric and the prior is flat in the moved coordinates, so each move is
//! accepted with probability `min(1, L(w', M') / L(w, M))`, the three-answer likelihood of every
//! answer so far. The early rejection of [`super::mcmc`] applies: every factor is at most 1.

use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};

use super::{Diffs, Posterior, PosteriorConfig, Proposal, early, mcmc};
use crate::error::Result;
use crate::noise::{AnswerModel, Noise};
use crate::sphere;

/// Smallest and largest scale of the `ln M` proposal.
const LN_M_STEP: [f64; 2] = [0.05, 1.0];

/// A draw of the log-uniform prior on `[lo, hi]`.
pub fn sample_prior<R: Rng + ?Sized>(prior: [f64; 2], rng: &mut R) -> f64 {
    let [lo, hi] = prior;
    (lo.ln() + (hi.ln() - lo.ln()) * rng.random::<f64>()).exp()
}

/// One chain of the joint posterior.
struct Chain<'a> {
    diffs: &'a Diffs,
    template: Noise,
    answers: AnswerModel,
    cfg: &'a PosteriorConfig,
    w: Vec<f64>,
    m: f64,
    ln_p: f64,
    proposal: Vec<f64>,
    order: Vec<usize>,
}

impl<'a> Chain<'a> {
    fn new(
        start: &[f64],
        m: f64,
        diffs: &'a Diffs,
        template: Noise,
        cfg: &'a PosteriorConfig,
    ) -> Self {
        let noise = template.with_param(m);
        Chain {
            diffs,
            template,
            answers: cfg.answers(),
            cfg,
            w: start.to_vec(),
            m,
            ln_p: diffs.ln_likelihood3(&noise, cfg.answers(), start, 0),
            proposal: vec![0.0; start.len()],
            order: (0..diffs.len()).collect(),
        }
    }

    /// The likelihood of `(w, m)` if it is at least `exp(threshold)`, with early rejection.
    fn ln_likelihood_above(&mut self, w_is_proposal: bool, m: f64, threshold: f64) -> Option<f64> {
        let noise = self.template.with_param(m);
        let answers = self.answers;
        let w = if w_is_proposal {
            &self.proposal
        } else {
            &self.w
        };
        let diffs = self.diffs;
        early::above(
            &mut self.order,
            threshold,
            |j| diffs.p_entry(&noise, answers, sphere::dot(w, diffs.get(j)), j),
            |j| diffs.ln_p_entry(&noise, answers, w, j),
        )
    }

    /// A Metropolis move of `w` with `m` held, radius `scale * d`; returns whether it accepted.
    fn step_w<R: Rng + ?Sized>(&mut self, scale: f64, rng: &mut R) -> bool {
        let norm2 = mcmc::propose(&self.w, &mut self.proposal, self.cfg, scale, rng);
        let threshold = self.ln_p + rng.random::<f64>().ln();
        if norm2.is_nan() || norm2 <= 0.0 {
            return false;
        }
        let inv = 1.0 / norm2.sqrt();
        self.proposal.iter_mut().for_each(|p| *p *= inv);
        if let Some(total) = self.ln_likelihood_above(true, self.m, threshold) {
            std::mem::swap(&mut self.w, &mut self.proposal);
            self.ln_p = total;
            return true;
        }
        false
    }

    /// One step of the chain: a move of `w`, then one of `ln m` when it is learnt; returns
    /// whether the move of `w` accepted.
    fn step<R: Rng + ?Sized>(&mut self, scale: f64, rng: &mut R) -> bool {
        let accepted = self.step_w(scale, rng);
        if let Some(prior) = self.cfg.competence_prior {
            self.step_m(prior, rng);
        }
        accepted
    }

    /// A Metropolis move of `ln m` with `w` held, inside the prior's range.
    fn step_m<R: Rng + ?Sized>(&mut self, prior: [f64; 2], rng: &mut R) {
        let s = LN_M_STEP[0] + (LN_M_STEP[1] - LN_M_STEP[0]) * rng.random::<f64>();
        let g: f64 = StandardNormal.sample(rng);
        let threshold = self.ln_p + rng.random::<f64>().ln();
        let m = (self.m.ln() + s * g).exp();
        if !(prior[0] <= m && m <= prior[1]) {
            return;
        }
        if let Some(total) = self.ln_likelihood_above(false, m, threshold) {
            self.m = m;
            self.ln_p = total;
        }
    }
}

/// Runs the joint chains from `(start, m)` and returns the `n` kept states: `n * D` coordinates
/// and `n` noise parameters (all `m` when the parameter is not learnt). The chains' layout, their
/// generators and their threads are those of `super::engine::rejuvenate`: the result depends on
/// the number of chains, never on the number of threads.
pub fn rejuvenate<R: Rng + Send, F: Fn(usize) -> R + Sync>(
    start: &[f64],
    m: f64,
    diffs: &Diffs,
    template: &Noise,
    cfg: &PosteriorConfig,
    rng_for_chain: F,
) -> (Vec<f64>, Vec<f64>) {
    let n = cfg.particles;
    let c = cfg.chains.clamp(1, n);
    let keep = |i: usize| n / c + usize::from(i < n % c);
    let run = |i: usize| -> (Vec<f64>, Vec<f64>) {
        let mut rng = rng_for_chain(i);
        let mut chain = Chain::new(start, m, diffs, *template, cfg);
        let scale = match cfg.proposal {
            Proposal::Paper => 1.0,
            Proposal::Adaptive => mcmc::adapt_scale(mcmc::ADAPT_STEPS, |s| chain.step(s, &mut rng)),
        };
        let mut points = Vec::with_capacity(keep(i) * start.len());
        let mut params = Vec::with_capacity(keep(i));
        for _ in 0..keep(i) {
            for _ in 0..cfg.thin {
                chain.step(scale, &mut rng);
            }
            points.extend_from_slice(&chain.w);
            params.push(chain.m);
        }
        (points, params)
    };
    if c == 1 {
        return run(0);
    }
    let threads = std::thread::available_parallelism().map_or(1, usize::from);
    let parts = super::mcmc::run_chains(c, threads, run);
    let mut points = Vec::with_capacity(n * start.len());
    let mut params = Vec::with_capacity(n);
    for (p, m) in parts {
        points.extend(p);
        params.extend(m);
    }
    (points, params)
}

/// A point `(w, M)` of positive joint density when every particle has weight zero. Every answer
/// constrains `w` by the largest admissible `M` (the prior's upper end, or the fixed parameter):
/// a preference asks `<w, d> > -M`, a "can't tell" asks `|<w, d>| < M`, that is `<w, d> > -M` and
/// `<w, -d> > -M`; the perceptron walk of [`mcmc::find_feasible`] solves these. With a lapse
/// (`lapse > 0`) a preference has positive probability at every margin, so only the "can't tell"
/// answers constrain `w`.
///
/// # Errors
/// [`crate::Error::Inconsistent`] when no such point is found.
pub fn find_feasible(post: &Posterior, diffs: &Diffs) -> Result<(Vec<f64>, f64)> {
    let m = match (post.config.competence_prior, post.noise.param()) {
        (Some([_, hi]), _) => hi,
        (None, Some(m)) => m,
        (None, None) => 0.0,
    };
    let lapse = post.config.lapse > 0.0;
    let mut expanded = Diffs::new(diffs.dim);
    for i in 0..diffs.len() {
        let d = diffs.get(i);
        let cant_tell = diffs.is_cant_tell(i);
        if cant_tell || !lapse {
            expanded.data.extend_from_slice(d);
        }
        if cant_tell {
            expanded.data.extend(d.iter().map(|x| -x));
        }
    }
    let mut relaxed = post.clone();
    relaxed.noise = post.noise.with_param(m);
    let w = mcmc::find_feasible(&relaxed, &expanded)?;
    Ok((w, m))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::stream;

    #[test]
    fn prior_draws_are_log_uniform() {
        let mut rng = stream(3, &[]);
        let prior = [1.0 / 16.0, 2.0];
        let draws: Vec<f64> = (0..20_000).map(|_| sample_prior(prior, &mut rng)).collect();
        assert!(draws.iter().all(|&m| prior[0] <= m && m <= prior[1]));
        // the median of a log-uniform is the geometric mean of its ends
        let below = draws
            .iter()
            .filter(|&&m| m < (prior[0] * prior[1]).sqrt())
            .count();
        assert!((below as f64 / 20_000.0 - 0.5).abs() < 0.02);
    }
}
