//! The scalar random-walk Metropolis chain on the sphere (paper section 2.4, docs/algorithm.md
//! §3): the chain of `sampler = "scalar"` in the paper's rejuvenation
//! ([`super::engine::rejuvenate`], which splits the chains over threads with `run_chains`), and
//! the proposal the joint chain shares.
//!
//! Proposal: a radius `d ~ U[d_min, d_max]`, a point uniform in the ball `B(w, d)`, projected back
//! on the sphere by normalisation. The paper treats the proposal as symmetric, so a move is
//! accepted with probability `min(1, p(w') / p(w))`. Each chain runs `thin * n_c` steps and keeps
//! every `thin`-th state.
//!
//! With `proposal = adaptive` ([`super::Proposal`]) the radius is `s d`: each chain first runs
//! [`ADAPT_STEPS`] steps in which `ln s` follows a Robbins-Monro recursion towards the acceptance
//! rate [`TARGET_ACCEPTANCE`] (`adapt_scale`), then freezes `s` and continues as an ordinary
//! Metropolis chain with the fixed proposal of radius `s d` (still symmetric), from which the
//! states are kept. The adaptation phase is also the chain's burn-in.
//!
//! Every term `ln P(<w', d_i>)` is `<= 0`, so the log-density of a proposal can only fall as the
//! judgments are summed: a proposal is rejected as soon as the partial sum drops below the
//! acceptance threshold `ln p(w) + ln U`. Judgments that cause rejections move towards the front of
//! the order in which they are summed, so most rejections cost one or two dot products.

use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};

use super::{Diffs, Posterior, PosteriorConfig, Proposal, early};
use crate::error::{Error, Result};
use crate::noise::Noise;
use crate::sphere;

pub(crate) use super::adapt::ADAPT_STEPS;
pub(crate) use super::adapt::adapt_scale;
#[cfg(test)]
pub(crate) use super::adapt::{SCALE_RANGE, TARGET_ACCEPTANCE};

/// One Metropolis chain's state and scratch space.
struct Chain<'a> {
    diffs: &'a Diffs,
    noise: &'a Noise,
    cfg: &'a PosteriorConfig,
    w: Vec<f64>,
    ln_p: f64,
    proposal: Vec<f64>,
    order: Vec<usize>,
}

impl<'a> Chain<'a> {
    fn new(start: &[f64], diffs: &'a Diffs, noise: &'a Noise, cfg: &'a PosteriorConfig) -> Self {
        Chain {
            diffs,
            noise,
            cfg,
            w: start.to_vec(),
            ln_p: diffs.ln_likelihood(noise, start, 0),
            proposal: vec![0.0; start.len()],
            order: (0..diffs.len()).collect(),
        }
    }

    /// One Metropolis step with the radius `scale * d`; returns whether the proposal was accepted.
    fn step<R: Rng + ?Sized>(&mut self, scale: f64, rng: &mut R) -> bool {
        let norm2 = propose(&self.w, &mut self.proposal, self.cfg, scale, rng);
        if norm2.is_nan() || norm2 <= 0.0 {
            return false;
        }
        let inv = 1.0 / norm2.sqrt();
        self.proposal.iter_mut().for_each(|p| *p *= inv);
        // Accept when ln p(w') >= ln p(w) + ln U, summing with early rejection.
        let threshold = self.ln_p + rng.random::<f64>().ln();
        let (noise, diffs, proposal) = (self.noise, self.diffs, &self.proposal);
        let Some(total) = early::above(
            &mut self.order,
            threshold,
            |j| noise.p(sphere::dot(proposal, diffs.get(j))),
            |j| noise.ln_p(sphere::dot(proposal, diffs.get(j))),
        ) else {
            return false;
        };
        std::mem::swap(&mut self.w, &mut self.proposal);
        self.ln_p = total;
        true
    }

    /// The scale of the chain's proposal: 1 with `proposal = paper`; with `adaptive`, runs the
    /// adaptation phase ([`adapt_scale`]) from the current state and returns the frozen scale.
    fn scale<R: Rng + ?Sized>(&mut self, rng: &mut R) -> f64 {
        match self.cfg.proposal {
            Proposal::Paper => 1.0,
            Proposal::Adaptive => adapt_scale(ADAPT_STEPS, |s| self.step(s, rng)),
        }
    }
}

/// The paper's proposal around `w`: a point uniform in the ball `B(w, scale * d)`,
/// `d ~ U[d_min, d_max]` (`scale` is 1 for the paper's chain), written into `proposal` before its
/// projection on the sphere; returns its squared norm (the caller normalises). Draws the radius,
/// `D` Gaussians and one uniform, in that order.
pub(crate) fn propose<R: Rng + ?Sized>(
    w: &[f64],
    proposal: &mut [f64],
    cfg: &PosteriorConfig,
    scale: f64,
    rng: &mut R,
) -> f64 {
    let d = scale * (cfg.d_min + (cfg.d_max - cfg.d_min) * rng.random::<f64>());
    let mut sq = 0.0;
    for x in proposal.iter_mut() {
        let g: f64 = StandardNormal.sample(rng);
        *x = g;
        sq += g * g;
    }
    let radius = d * rng.random::<f64>().powf(1.0 / w.len() as f64) / sq.sqrt();
    let mut norm2 = 0.0;
    for (p, &x) in proposal.iter_mut().zip(w) {
        *p = x + radius * *p;
        norm2 += *p * *p;
    }
    norm2
}

/// One scalar chain of the paper's rejuvenation (`sampler = "scalar"`) from `start`: with
/// `proposal = adaptive` the adaptation phase first, then `keep` states, one after every
/// `cfg.thin` steps (`keep * D` coordinates).
pub(crate) fn run_chain<R: Rng + ?Sized>(
    start: &[f64],
    diffs: &Diffs,
    noise: &Noise,
    cfg: &PosteriorConfig,
    keep: usize,
    rng: &mut R,
) -> Vec<f64> {
    let mut chain = Chain::new(start, diffs, noise, cfg);
    let scale = chain.scale(rng);
    let mut out = Vec::with_capacity(keep * start.len());
    for _ in 0..keep {
        for _ in 0..cfg.thin {
            chain.step(scale, rng);
        }
        out.extend_from_slice(&chain.w);
    }
    out
}

/// Runs chains `0..c` on up to `threads` threads and returns their outputs in chain order, so the
/// result never depends on the number of threads.
pub(crate) fn run_chains<T: Send>(
    c: usize,
    threads: usize,
    run: impl Fn(usize) -> T + Sync,
) -> Vec<T> {
    let threads = threads.clamp(1, c.max(1));
    if threads == 1 {
        // On the caller's thread: no thread to start, and its CPU clock counts the work.
        return (0..c).map(run).collect();
    }
    let mut parts: Vec<Option<T>> = (0..c).map(|_| None).collect();
    std::thread::scope(|scope| {
        let run = &run;
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                scope.spawn(move || {
                    (t..c)
                        .step_by(threads)
                        .map(|i| (i, run(i)))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        for h in handles {
            for (i, part) in h.join().expect("a chain thread panicked") {
                parts[i] = Some(part);
            }
        }
    });
    parts
        .into_iter()
        .map(|p| p.expect("every chain ran"))
        .collect()
}

/// A plain Metropolis chain without early rejection, run for `steps` steps; returns its final
/// state. It draws random numbers exactly as the scalar chain of
/// `super::engine::rejuvenate` does with `proposal = paper`, so the two chains must agree.
pub fn reference_chain<R: Rng + ?Sized>(
    start: &[f64],
    diffs: &Diffs,
    noise: &Noise,
    cfg: &PosteriorConfig,
    steps: usize,
    rng: &mut R,
) -> Vec<f64> {
    let dim = start.len();
    let mut w = start.to_vec();
    let mut lp = diffs.ln_likelihood(noise, &w, 0);
    for _ in 0..steps {
        let d = cfg.d_min + (cfg.d_max - cfg.d_min) * rng.random::<f64>();
        let g: Vec<f64> = (0..dim).map(|_| StandardNormal.sample(rng)).collect();
        let radius = d * rng.random::<f64>().powf(1.0 / dim as f64) / sphere::norm(&g);
        let mut p: Vec<f64> = w.iter().zip(&g).map(|(a, b)| a + radius * b).collect();
        let n = sphere::norm(&p);
        if n == 0.0 {
            continue;
        }
        p.iter_mut().for_each(|x| *x /= n);
        let threshold = lp + rng.random::<f64>().ln();
        let lq = diffs.ln_likelihood(noise, &p, 0);
        if lq >= threshold {
            w = p;
            lp = lq;
        }
    }
    w
}

/// The fraction of accepted proposals over `steps` steps from `start` (a diagnostic); with
/// `proposal = adaptive`, of the steps after the adaptation phase, at the frozen scale.
pub fn acceptance_rate<R: Rng + ?Sized>(
    start: &[f64],
    diffs: &Diffs,
    noise: &Noise,
    cfg: &PosteriorConfig,
    steps: usize,
    rng: &mut R,
) -> f64 {
    let mut chain = Chain::new(start, diffs, noise, cfg);
    let scale = chain.scale(rng);
    (0..steps).filter(|_| chain.step(scale, rng)).count() as f64 / steps.max(1) as f64
}

/// The scale a chain started at `start` uses: 1 with `proposal = paper`, the result of the
/// adaptation phase with `adaptive` (a diagnostic; `super::engine::rejuvenate` computes it per
/// chain).
pub fn chain_scale<R: Rng + ?Sized>(
    start: &[f64],
    diffs: &Diffs,
    noise: &Noise,
    cfg: &PosteriorConfig,
    rng: &mut R,
) -> f64 {
    Chain::new(start, diffs, noise, cfg).scale(rng)
}

/// A point of positive posterior density, for the degenerate case where every particle has
/// weight zero. Under a model with `P(z) = 0` for `z <= -m`, each judgment asks `<w, d_i> > -m`;
/// starting from the particles that violate the judgments least, a perceptron walk on the sphere
/// pushes `w` along the violated `d_i` until none is violated.
///
/// # Errors
/// [`Error::Inconsistent`] when no such point is found.
pub fn find_feasible(post: &Posterior, diffs: &Diffs) -> Result<Vec<f64>> {
    let noise = *post.noise();
    let Some(margin) = noise.zero_below() else {
        // full support: every point has positive density
        return Ok(post.point(post.best_index()).to_vec());
    };
    // Aim a little inside the feasible set.
    let target = -margin + 1e-9_f64.max(margin * 1e-6);
    let violation = |w: &[f64]| -> f64 {
        (0..diffs.len())
            .map(|i| (target - sphere::dot(w, diffs.get(i))).max(0.0))
            .sum()
    };
    let mut ranked: Vec<(f64, usize)> = (0..post.n_particles())
        .map(|i| (violation(post.point(i)), i))
        .collect();
    ranked.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let norms: Vec<f64> = (0..diffs.len())
        .map(|i| sphere::norm(diffs.get(i)).max(1e-300))
        .collect();
    for &(_, i) in ranked.iter().take(16) {
        let mut w = post.point(i).to_vec();
        for it in 0..20_000 {
            let mut step = vec![0.0; w.len()];
            let mut any = false;
            for j in 0..diffs.len() {
                let d = diffs.get(j);
                if sphere::dot(&w, d) <= target {
                    any = true;
                    step.iter_mut().zip(d).for_each(|(s, x)| *s += x / norms[j]);
                }
            }
            if !any {
                if diffs.ln_likelihood(&noise, &w, 0) > f64::NEG_INFINITY {
                    return Ok(w);
                }
                break;
            }
            let eta = 0.5 / (1.0 + it as f64).sqrt();
            let sn = sphere::norm(&step);
            if sn == 0.0 {
                break;
            }
            w.iter_mut()
                .zip(&step)
                .for_each(|(a, s)| *a += eta * s / sn);
            let wn = sphere::norm(&w);
            if wn == 0.0 {
                break;
            }
            w.iter_mut().for_each(|a| *a /= wn);
        }
    }
    Err(Error::Inconsistent {
        n_judgments: diffs.len(),
        noise: noise.to_string(),
    })
}
