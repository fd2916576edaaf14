//! The sampler of [`super::Sampler`] as one trait, `Engine`, with its two implementations side
//! by side: how a posterior adds judgments to its weights, normalises them, sums their squares
//! for the ESS, and runs one Metropolis chain of the paper's rejuvenation.
//!
//! - `Scalar` (`sampler = "scalar"`, the default): the paper's code, one particle and one
//!   judgment at a time ([`super::mcmc`]'s chain).
//! - `Lanes` (`sampler = "lanes"`): the same posterior vectorised, the importance update of
//!   [`super::update`] and the chain of [`super::kernel`].
//!
//! `Sampler::engine` is the one place that maps the setting to its implementation; the
//! posterior and the rejuvenation ask it and never look at the setting again. Both samplers share
//! what does not depend on them: the joint `(w, M)` chain, resample-move and the three-answer
//! update are the same code whichever is chosen.
//!
//! [`rejuvenate`] runs the paper's rejuvenation: the chains of the configured engine, split over
//! threads so that the result depends on the number of chains, never on the number of threads.

use super::{Diffs, PosteriorConfig, Sampler, kernel, mcmc, update};
use crate::noise::Noise;
use crate::rng::Rng64;
use crate::sphere;

/// One way of computing the posterior (see the module docs). Every implementation samples the
/// same posterior; they differ in speed and in their random streams.
pub(crate) trait Engine: Sync {
    /// Adds the judgments `diffs[from..]`, read as preferences under `noise` (the binary model
    /// with a fixed noise parameter), to the log-weights `ln_w` of the particles `points`
    /// (`n * dim`, row-major) that are not `-inf`, and brings the normalised weights up to date;
    /// returns false when every weight is zero (they are then all 0).
    #[allow(clippy::too_many_arguments)]
    fn add_judgments(
        &self,
        points: &[f64],
        dim: usize,
        diffs: &Diffs,
        from: usize,
        noise: &Noise,
        ln_w: &mut [f64],
        weights: &mut [f64],
    ) -> bool;

    /// `weights_i = exp(ln_w_i - max) / sum`; returns false when every weight is zero (they are
    /// then all 0).
    fn normalize(&self, ln_w: &[f64], weights: &mut [f64]) -> bool;

    /// `sum omega_i^2`, for the ESS `1 / sum omega_i^2`.
    fn sum_sq(&self, weights: &[f64]) -> f64;

    /// One chain of the paper's rejuvenation from `start`: `keep` states, one after every
    /// `cfg.thin` steps (`keep * D` coordinates), drawn with `rng`.
    fn run_chain(
        &self,
        start: &[f64],
        diffs: &Diffs,
        noise: &Noise,
        cfg: &PosteriorConfig,
        keep: usize,
        rng: &mut Rng64,
    ) -> Vec<f64>;
}

impl Sampler {
    /// This sampler's implementation.
    pub(crate) fn engine(self) -> &'static dyn Engine {
        match self {
            Sampler::Scalar => &Scalar,
            Sampler::Lanes => &Lanes,
        }
    }
}

/// `sampler = "scalar"`: the paper's code.
struct Scalar;

impl Engine for Scalar {
    fn add_judgments(
        &self,
        points: &[f64],
        dim: usize,
        diffs: &Diffs,
        from: usize,
        noise: &Noise,
        ln_w: &mut [f64],
        weights: &mut [f64],
    ) -> bool {
        for j in from..diffs.len() {
            let d = diffs.get(j);
            for (p, lw) in points.chunks_exact(dim).zip(ln_w.iter_mut()) {
                if *lw != f64::NEG_INFINITY {
                    *lw += noise.ln_p(sphere::dot(p, d));
                }
            }
        }
        self.normalize(ln_w, weights)
    }

    fn normalize(&self, ln_w: &[f64], weights: &mut [f64]) -> bool {
        let max = ln_w.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if max == f64::NEG_INFINITY {
            weights.iter_mut().for_each(|w| *w = 0.0);
            return false;
        }
        let mut sum = 0.0;
        for (w, &l) in weights.iter_mut().zip(ln_w) {
            *w = (l - max).exp();
            sum += *w;
        }
        weights.iter_mut().for_each(|w| *w /= sum);
        true
    }

    fn sum_sq(&self, weights: &[f64]) -> f64 {
        weights.iter().map(|w| w * w).sum::<f64>()
    }

    fn run_chain(
        &self,
        start: &[f64],
        diffs: &Diffs,
        noise: &Noise,
        cfg: &PosteriorConfig,
        keep: usize,
        rng: &mut Rng64,
    ) -> Vec<f64> {
        mcmc::run_chain(start, diffs, noise, cfg, keep, rng)
    }
}

/// `sampler = "lanes"`: the vectorised update and chain.
struct Lanes;

impl Engine for Lanes {
    /// Between two multiples of [`update::REFRESH`] judgments, `ridge-integrated` updates the
    /// normalised weights multiplicatively ([`update::add_ln_p_and_scale`]) and divides them by
    /// their sum while it is at least [`update::MIN_SUM`]; otherwise, and for the other models,
    /// the weights are recomputed from the log-weights given their maximum.
    fn add_judgments(
        &self,
        points: &[f64],
        dim: usize,
        diffs: &Diffs,
        from: usize,
        noise: &Noise,
        ln_w: &mut [f64],
        weights: &mut [f64],
    ) -> bool {
        // The largest log-weight, when the update has found it, and the sum of the weights when
        // it has updated them multiplicatively.
        let mut max = None;
        let mut sum: Option<f64> = None;
        let multiply = from / update::REFRESH == diffs.len() / update::REFRESH;
        for j in from..diffs.len() {
            let d = diffs.get(j);
            if multiply {
                let (m, s) = update::add_ln_p_and_scale(points, dim, d, noise, ln_w, weights);
                (max, sum) = (Some(m), s);
            } else {
                max = Some(update::add_ln_p(points, dim, d, noise, ln_w));
            }
        }
        match sum {
            Some(sum) if sum >= update::MIN_SUM && sum.is_finite() => {
                update::scale(weights, 1.0 / sum);
                true
            }
            _ => update::normalize(ln_w, weights, max),
        }
    }

    fn normalize(&self, ln_w: &[f64], weights: &mut [f64]) -> bool {
        update::normalize(ln_w, weights, None)
    }

    /// Over eight partial sums.
    fn sum_sq(&self, weights: &[f64]) -> f64 {
        update::sum_sq(weights)
    }

    fn run_chain(
        &self,
        start: &[f64],
        diffs: &Diffs,
        noise: &Noise,
        cfg: &PosteriorConfig,
        keep: usize,
        rng: &mut Rng64,
    ) -> Vec<f64> {
        kernel::run_chain(start, diffs, noise, cfg, keep, rng)
    }
}

/// The paper's rejuvenation: runs the chains of `cfg.sampler` from `start` and returns the `n`
/// kept states (`n * D` coordinates). Chain `c` keeps `n_c` states (`n / C`, the first `n % C`
/// chains one more) after every `thin` steps and uses the generator `rng_for_chain(c)`; chains
/// run on scoped threads, so the result depends on the number of chains, never on the number of
/// threads.
pub fn rejuvenate<F: Fn(usize) -> Rng64 + Sync>(
    start: &[f64],
    diffs: &Diffs,
    noise: &Noise,
    cfg: &PosteriorConfig,
    rng_for_chain: F,
) -> Vec<f64> {
    let threads = std::thread::available_parallelism().map_or(1, usize::from);
    rejuvenate_with_threads(start, diffs, noise, cfg, rng_for_chain, threads)
}

/// `rejuvenate` on at most `threads` threads (the result is the same for every thread count).
pub fn rejuvenate_with_threads<F: Fn(usize) -> Rng64 + Sync>(
    start: &[f64],
    diffs: &Diffs,
    noise: &Noise,
    cfg: &PosteriorConfig,
    rng_for_chain: F,
    threads: usize,
) -> Vec<f64> {
    let engine = cfg.sampler.engine();
    let n = cfg.particles;
    let c = cfg.chains.clamp(1, n);
    let keep = |i: usize| n / c + usize::from(i < n % c);
    let run = |i: usize| engine.run_chain(start, diffs, noise, cfg, keep(i), &mut rng_for_chain(i));
    mcmc::run_chains(c, threads, run).concat()
}
