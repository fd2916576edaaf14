//! Resample-move rejuvenation with elliptical slice moves (docs/algorithm.md §3,
//! `rejuvenation = "resample-move"`).
//!
//! When the effective sample size falls below `n / r`, the weighted particles are first
//! resampled (systematic resampling, one uniform), which leaves `n` equally weighted draws of the
//! current posterior with repeats; each particle is then moved by `moves` steps of a Markov chain
//! that leaves the posterior of every judgment so far invariant (Chopin 2002). The repeats fan
//! out, and the cloud keeps every mode it had instead of restarting from one point.
//!
//! The moves are elliptical slice sampling (Murray, Adams and MacKay 2010) on the Gaussian lift of
//! the sphere: if `x ~ N(0, I_D)` then `w = x / |x|` is uniform on the sphere, so the posterior
//! of `w` is the direction of `x` under the density `pi(x) = N(x; 0, I) L(x / |x|)`. A particle
//! `w` is lifted exactly by drawing `|x|` from its conditional law given the direction (chi with
//! `D` degrees of freedom, independent of `w`). The slice sampler is the generalised one: `pi` is
//! written as `N(x; mu, S) L'(x)` with `L' = pi / N(mu, S)`, `mu` and `S` the mean and covariance
//! of the lifted cloud ([`Frame::fit`], inflated by [`INFLATE`]), so that the ellipses follow the
//! posterior's shape instead of the prior's; the target is unchanged, whatever `mu` and `S`. One
//! move draws `nu ~ N(0, S)`, a level `ln y = ln L'(x) + ln U`, and looks along the ellipse
//! `mu + (x - mu) cos t + nu sin t` for a point with `ln L' >= ln y`, shrinking the bracket of `t`
//! towards 0 after each miss. It never rejects and needs no step size. Along the ellipse the
//! margin of judgment `j` is `(<mu, d_j> (1 - cos t) + a_j cos t + b_j sin t) / |x(t)|` with
//! `a_j = <x, d_j>` and `b_j = <nu, d_j>`: after the `O(J D)` products of `nu`, each point tried
//! costs `O(J)`, and an accepted point updates `a` in `O(J)`. A point is dismissed as soon as the
//! running product of the likelihood's factors (each at most 1) falls below the level.
//!
//! With `ellipses = "mixed"` (the default; [`super::Ellipses`]) each move first picks its frame:
//! the prior `N(0, I)` with probability 1/2, the fitted Gaussian otherwise. Each frame's move
//! leaves the posterior invariant, so their mixture does too. The fitted frame moves far when
//! the posterior is narrow; when it is nearly as wide as the prior, the doubled covariance makes
//! `L'` fall along the ellipse (as `exp(-|x|^2 / 4)` for a flat likelihood, `|x|^2` swinging by
//! about `D`) and its slices shrink hard, while the prior's ellipses are then nearly exact
//! draws. With `ellipses = "fitted"` every move uses the fitted frame.
//!
//! With a learnt noise parameter, each move of `x` is followed by the Metropolis move of `ln M`
//! of [`super::joint`] (a symmetric scale mixture, rejected outside the log-uniform prior's
//! range), whose likelihood reuses the margins `a_j / |x|`.
//!
//! The particles are moved in blocks of [`BLOCK`] with one generator per block
//! (`rng_for_chain(b)`, and `rng_for_chain(blocks)` for the resampling uniform); blocks run on
//! the chains' threads (`mcmc::run_chains`), so the result depends on `n`, never on the number
//! of threads.
//!
//! When every weight is zero there is nothing to resample: every particle starts at the point of
//! positive density found by [`super::mcmc::find_feasible`] and makes [`BURN_IN`] more moves.

use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};

use super::{Diffs, PosteriorConfig, early, mcmc};
use crate::noise::{AnswerModel, Noise};

/// Particles per generator (and per unit of work on a thread).
pub const BLOCK: usize = 256;

/// Moves added, per particle, when the particles start from one point (every weight was zero).
pub const BURN_IN: usize = 20;

/// Smallest and largest scale of the `ln M` proposal (as in [`super::joint`]).
const LN_M_STEP: [f64; 2] = [0.05, 1.0];

/// The factor on the fitted covariance: wider than the cloud, so that the ratio `L'` stays
/// bounded where the posterior's tails are heavier than the fit's.
pub const INFLATE: f64 = 2.0;

/// Up to this dimension the fitted covariance is full (a Cholesky factor); above it, diagonal.
pub const FULL_MAX: usize = 64;

/// The Gaussian `N(mu, S)` the ellipses are drawn from: the prior `N(0, I)` when there is no cloud
/// to fit, or the lifted cloud's mean and (inflated) covariance.
#[derive(Debug, Clone)]
pub struct Frame {
    mu: Vec<f64>,
    /// `S = F F^T`: a lower-triangular `D x D` factor (row-major), or its diagonal.
    factor: Factor,
}

#[derive(Debug, Clone)]
enum Factor {
    Identity,
    Diagonal(Vec<f64>),
    Lower(Vec<f64>),
}

impl Frame {
    /// The prior: `mu = 0`, `S = I` (the plain elliptical slice sampler).
    pub fn prior(dim: usize) -> Self {
        Frame {
            mu: vec![0.0; dim],
            factor: Factor::Identity,
        }
    }

    /// The mean and covariance of the lifted posterior `x = r w`, `r ~ chi_D` independent of
    /// `w`, under the weighted cloud: `E x = E[r] w_bar` and `Cov x = D E[w w^T] - E[r]^2 w_bar
    /// w_bar^T`; the covariance times [`INFLATE`], plus a ridge of `10^-3` times its mean variance
    /// (the cloud may hold few distinct points). Full up to [`FULL_MAX`] dimensions, diagonal
    /// above; the prior when the factorisation fails.
    pub fn fit(points: &[f64], weights: &[f64], dim: usize) -> Self {
        let d = dim as f64;
        let mean_r = (std::f64::consts::SQRT_2.ln() + libm::lgamma((d + 1.0) / 2.0)
            - libm::lgamma(d / 2.0))
        .exp();
        let mut w_bar = vec![0.0; dim];
        for (p, &om) in points.chunks_exact(dim).zip(weights) {
            if om > 0.0 {
                w_bar.iter_mut().zip(p).for_each(|(a, x)| *a += om * x);
            }
        }
        let mu: Vec<f64> = w_bar.iter().map(|x| mean_r * x).collect();
        let full = dim <= FULL_MAX;
        let mut cov = vec![0.0; if full { dim * dim } else { dim }];
        for (p, &om) in points.chunks_exact(dim).zip(weights) {
            if om == 0.0 {
                continue;
            }
            if full {
                for i in 0..dim {
                    let f = om * d * p[i];
                    for j in 0..=i {
                        cov[i * dim + j] += f * p[j];
                    }
                }
            } else {
                cov.iter_mut()
                    .zip(p)
                    .for_each(|(c, x)| *c += om * d * x * x);
            }
        }
        let trace: f64;
        if full {
            for i in 0..dim {
                for j in 0..=i {
                    cov[i * dim + j] = INFLATE * (cov[i * dim + j] - mu[i] * mu[j]);
                }
            }
            trace = (0..dim).map(|i| cov[i * dim + i]).sum();
        } else {
            cov.iter_mut()
                .zip(&mu)
                .for_each(|(c, m)| *c = INFLATE * (*c - m * m));
            trace = cov.iter().sum();
        }
        let ridge = 1e-3 * (trace / d).max(1e-12);
        let factor = if full {
            for i in 0..dim {
                cov[i * dim + i] += ridge;
            }
            match cholesky(&mut cov, dim) {
                true => Factor::Lower(cov),
                false => return Frame::prior(dim),
            }
        } else {
            Factor::Diagonal(cov.iter().map(|c| (c + ridge).max(1e-300).sqrt()).collect())
        };
        if mu.iter().any(|x| !x.is_finite()) {
            return Frame::prior(dim);
        }
        Frame { mu, factor }
    }

    /// `nu = F g`.
    fn scale(&self, g: &[f64], nu: &mut [f64]) {
        match &self.factor {
            Factor::Identity => nu.copy_from_slice(g),
            Factor::Diagonal(s) => nu
                .iter_mut()
                .zip(g)
                .zip(s)
                .for_each(|((n, x), s)| *n = s * x),
            Factor::Lower(l) => {
                let dim = g.len();
                for i in 0..dim {
                    nu[i] = crate::sphere::dot(&l[i * dim..i * dim + i + 1], &g[..=i]);
                }
            }
        }
    }

    /// `y = F^-1 (x - mu)` (whitened coordinates).
    fn whiten(&self, x: &[f64], y: &mut [f64]) {
        let dim = x.len();
        for i in 0..dim {
            y[i] = x[i] - self.mu[i];
        }
        match &self.factor {
            Factor::Identity => {}
            Factor::Diagonal(s) => y.iter_mut().zip(s).for_each(|(v, s)| *v /= s),
            Factor::Lower(l) => {
                for i in 0..dim {
                    let mut v = y[i];
                    for j in 0..i {
                        v -= l[i * dim + j] * y[j];
                    }
                    y[i] = v / l[i * dim + i];
                }
            }
        }
    }
}

/// In-place Cholesky factorisation of the symmetric matrix whose lower triangle is in `a`
/// (row-major `n x n`); false when it is not positive definite.
fn cholesky(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut v = a[i * n + j];
            for k in 0..j {
                v -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = v / d;
        }
        for k in j + 1..n {
            a[j * n + k] = 0.0;
        }
    }
    true
}

/// The likelihood of the judgments so far, as the posterior reads them.
#[derive(Clone, Copy)]
struct Likelihood<'a> {
    diffs: &'a Diffs,
    /// Whether the answer model applies (a learnt parameter, a positive `c` or lapse, or a
    /// "can't tell" among the answers); otherwise every entry is a preference under `Noise::p`.
    three: bool,
    /// The three-answer model's `c` and the lapse.
    answers: AnswerModel,
}

impl Likelihood<'_> {
    fn p(&self, noise: &Noise, j: usize, z: f64) -> f64 {
        if self.three {
            self.diffs.p_entry(noise, self.answers, z, j)
        } else {
            noise.p(z)
        }
    }

    fn ln_p(&self, noise: &Noise, j: usize, z: f64) -> f64 {
        if self.three {
            self.diffs.ln_p_entry_at(noise, self.answers, z, j)
        } else {
            noise.ln_p(z)
        }
    }

    /// `ln L` of the margins `z_j = margin(j)`, or `None` as soon as it is certain to fall below
    /// `level` (the factors are probabilities, so the running total only falls). `order` is the
    /// order in which the judgments are tried; one that dismisses a point moves a place forward.
    fn above(
        &self,
        noise: &Noise,
        level: f64,
        order: &mut [usize],
        margin: impl Fn(usize) -> f64,
    ) -> Option<f64> {
        early::above(
            order,
            level,
            |j| self.p(noise, j, margin(j)),
            |j| self.ln_p(noise, j, margin(j)),
        )
    }
}

/// One block's scratch space.
struct Mover<'a> {
    lik: Likelihood<'a>,
    frame: &'a Frame,
    /// `<mu, d_j>`.
    mu_d: &'a [f64],
    /// The other frame and its `<mu, d_j>`: the prior, with `ellipses = "mixed"`.
    other: (&'a Frame, &'a [f64]),
    /// The chance that a move uses the other frame (0: every move uses `frame`).
    other_share: f64,
    template: Noise,
    prior: Option<[f64; 2]>,
    order: Vec<usize>,
    x: Vec<f64>,
    /// `F^-1 (x - mu)`.
    y: Vec<f64>,
    g: Vec<f64>,
    nu: Vec<f64>,
    a: Vec<f64>,
    b: Vec<f64>,
}

/// The current point of a particle's chain: `|x|^2`, `|F^-1 (x - mu)|^2` and the likelihood.
struct State {
    xx: f64,
    yy: f64,
    ln_l: f64,
}

impl State {
    /// `ln L'(x) = ln N(x; 0, I) + ln L - ln N(x; mu, S)`, up to a constant.
    fn ln_target(&self) -> f64 {
        -0.5 * self.xx + 0.5 * self.yy + self.ln_l
    }
}

impl Mover<'_> {
    /// Lifts `w`, makes `moves` moves and writes the new direction back into `w` (and the new
    /// parameter into `m`).
    fn run<R: Rng + ?Sized>(&mut self, w: &mut [f64], m: &mut f64, moves: usize, rng: &mut R) {
        let diffs = self.lik.diffs;
        let dim = w.len();
        // |x| ~ chi_D, independent of the direction
        let r = (0..dim)
            .map(|_| {
                let g: f64 = StandardNormal.sample(rng);
                g * g
            })
            .sum::<f64>()
            .sqrt();
        for (x, &v) in self.x.iter_mut().zip(w.iter()) {
            *x = r * v;
        }
        self.frame.whiten(&self.x, &mut self.y);
        for (j, a) in self.a.iter_mut().enumerate() {
            *a = crate::sphere::dot(&self.x, diffs.get(j));
        }
        let mut noise = self.noise_of(*m);
        let xx = r * r;
        let mut state = State {
            xx,
            yy: self.y.iter().map(|v| v * v).sum(),
            ln_l: {
                let inv = 1.0 / xx.sqrt();
                (0..diffs.len())
                    .map(|j| self.lik.ln_p(&noise, j, self.a[j] * inv))
                    .sum::<f64>()
            },
        };
        let mut on_other = false;
        for _ in 0..moves {
            if self.other_share > 0.0 {
                // A mixture of two kernels, each leaving the posterior invariant: this move's
                // ellipse comes from the other frame with probability `other_share`.
                let want = rng.random::<f64>() < self.other_share;
                if want != on_other {
                    self.swap_frames(&mut state);
                    on_other = want;
                }
            }
            self.slice_move(&noise, &mut state, rng);
            if let Some(prior) = self.prior {
                let inv = 1.0 / state.xx.sqrt();
                let s = LN_M_STEP[0] + (LN_M_STEP[1] - LN_M_STEP[0]) * rng.random::<f64>();
                let g: f64 = StandardNormal.sample(rng);
                let level = state.ln_l + rng.random::<f64>().ln();
                let proposal = (m.ln() + s * g).exp();
                if prior[0] <= proposal && proposal <= prior[1] {
                    let candidate = self.noise_of(proposal);
                    let a = &self.a;
                    if let Some(total) = self
                        .lik
                        .above(&candidate, level, &mut self.order, |j| a[j] * inv)
                    {
                        *m = proposal;
                        noise = candidate;
                        state.ln_l = total;
                    }
                }
            }
        }
        let inv = 1.0 / state.xx.sqrt();
        for (v, &x) in w.iter_mut().zip(&self.x) {
            *v = x * inv;
        }
        if on_other {
            self.swap_frames(&mut state);
        }
    }

    /// Moves to the other frame: the whitened point and its squared norm follow the frame.
    fn swap_frames(&mut self, state: &mut State) {
        let (frame, mu_d) = self.other;
        self.other = (self.frame, self.mu_d);
        self.frame = frame;
        self.mu_d = mu_d;
        self.frame.whiten(&self.x, &mut self.y);
        state.yy = self.y.iter().map(|v| v * v).sum();
    }

    fn noise_of(&self, m: f64) -> Noise {
        if self.prior.is_some() {
            self.template.with_param(m)
        } else {
            self.template
        }
    }

    /// One generalised elliptical slice move of `x` around `mu` (with `a = <x, d_j>`).
    fn slice_move<R: Rng + ?Sized>(&mut self, noise: &Noise, state: &mut State, rng: &mut R) {
        let diffs = self.lik.diffs;
        let mu = &self.frame.mu;
        for g in self.g.iter_mut() {
            *g = StandardNormal.sample(rng);
        }
        self.frame.scale(&self.g, &mut self.nu);
        // the ellipse mu + e cos t + nu sin t, e = x - mu, in dot products
        let (mut mm, mut me, mut mn, mut ee, mut en, mut nn) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        for ((&m, &x), &n) in mu.iter().zip(&self.x).zip(&self.nu) {
            let e = x - m;
            mm += m * m;
            me += m * e;
            mn += m * n;
            ee += e * e;
            en += e * n;
            nn += n * n;
        }
        let (mut gg, mut yg) = (0.0, 0.0);
        for (&g, &y) in self.g.iter().zip(&self.y) {
            gg += g * g;
            yg += y * g;
        }
        let yy = state.yy;
        for (j, b) in self.b.iter_mut().enumerate() {
            *b = crate::sphere::dot(&self.nu, diffs.get(j));
        }
        let level = state.ln_target() + rng.random::<f64>().ln();
        let tau = std::f64::consts::TAU;
        let mut t = tau * rng.random::<f64>();
        let (mut lo, mut hi) = (t - tau, t);
        loop {
            let (s, c) = t.sin_cos();
            let xx = mm + ee * c * c + nn * s * s + 2.0 * (me * c + mn * s + en * c * s);
            let yy_t = yy * c * c + gg * s * s + 2.0 * yg * c * s;
            if xx > 0.0 && xx.is_finite() {
                let inv = 1.0 / xx.sqrt();
                let (a, b, mu_d) = (&self.a, &self.b, self.mu_d);
                // ln L must reach the level less the Gaussian parts of ln L'
                let lik_level = level + 0.5 * xx - 0.5 * yy_t;
                if let Some(total) = self.lik.above(noise, lik_level, &mut self.order, |j| {
                    (mu_d[j] * (1.0 - c) + a[j] * c + b[j] * s) * inv
                }) {
                    for ((x, &n), &m) in self.x.iter_mut().zip(&self.nu).zip(mu) {
                        *x = m + (*x - m) * c + n * s;
                    }
                    for (y, &g) in self.y.iter_mut().zip(&self.g) {
                        *y = *y * c + g * s;
                    }
                    for ((a, &b), &md) in self.a.iter_mut().zip(&self.b).zip(mu_d) {
                        *a = md * (1.0 - c) + *a * c + b * s;
                    }
                    *state = State {
                        xx,
                        yy: yy_t,
                        ln_l: total,
                    };
                    return;
                }
            }
            if t < 0.0 {
                lo = t;
            } else {
                hi = t;
            }
            // The bracket shrinks towards t = 0, the current point, whose target is above the
            // level; a bracket of no width left means rounding, and the point stays.
            if hi - lo < 1e-12 {
                return;
            }
            t = lo + (hi - lo) * rng.random::<f64>();
        }
    }
}

/// Systematic resampling: `n` indices drawn by `weights` (normalised) with one uniform.
pub fn systematic(weights: &[f64], u: f64) -> Vec<usize> {
    let n = weights.len();
    let mut out = Vec::with_capacity(n);
    let mut acc = 0.0;
    let mut i = 0;
    for k in 0..n {
        let target = (k as f64 + u) / n as f64;
        while i + 1 < n && acc + weights[i] <= target {
            acc += weights[i];
            i += 1;
        }
        // never pick a particle of weight zero (rounding at the end of the cumulative sum)
        let mut pick = i;
        while weights[pick] == 0.0 && pick > 0 {
            pick -= 1;
        }
        out.push(pick);
    }
    out
}

/// What the particles are moved from: the weighted cloud (resampled first), or one point of
/// positive density for every particle.
pub enum Start<'a> {
    /// The current particles (`n * D` coordinates), their normalised weights and their noise
    /// parameters when learnt.
    Cloud {
        /// Coordinates.
        points: &'a [f64],
        /// Normalised weights.
        weights: &'a [f64],
        /// Noise parameters, when learnt.
        params: Option<&'a [f64]>,
    },
    /// One point `(w, M)` for all `n` particles.
    Point(&'a [f64], f64),
}

/// What to renew: `n` particles in `R^dim`, the judgments, the agent's noise model and the
/// posterior's settings.
#[derive(Clone, Copy)]
pub struct Target<'a> {
    /// Number of particles.
    pub n: usize,
    /// Dimension.
    pub dim: usize,
    /// Every judgment so far.
    pub diffs: &'a Diffs,
    /// The agent's noise model (its parameter is a placeholder when it is learnt).
    pub noise: &'a Noise,
    /// The posterior's settings (`moves`, `cant_tell`, `competence_prior`).
    pub cfg: &'a PosteriorConfig,
    /// Whether the three-answer model applies (a learnt parameter, a positive `c`, or a "can't
    /// tell" among the answers).
    pub three: bool,
}

/// Resamples and moves: returns `n * D` coordinates and `n` noise parameters (the agent's own
/// parameter, or 0 for a model without one, when it is not learnt).
pub fn rejuvenate<R: Rng + Send, F: Fn(usize) -> R + Sync>(
    start: Start<'_>,
    target: Target<'_>,
    rng_for_chain: F,
) -> (Vec<f64>, Vec<f64>) {
    let threads = std::thread::available_parallelism().map_or(1, usize::from);
    rejuvenate_with_threads(start, target, rng_for_chain, threads)
}

/// `rejuvenate` on at most `threads` threads (the result is the same for every thread count).
pub fn rejuvenate_with_threads<R: Rng + Send, F: Fn(usize) -> R + Sync>(
    start: Start<'_>,
    target: Target<'_>,
    rng_for_chain: F,
    threads: usize,
) -> (Vec<f64>, Vec<f64>) {
    let Target {
        n,
        dim,
        diffs,
        noise: template,
        cfg,
        three,
    } = target;
    let blocks = n.div_ceil(BLOCK);
    let fixed = template.param().unwrap_or(0.0);
    let (points, params, moves, frame, other_share) = match start {
        Start::Cloud {
            points,
            weights,
            params,
        } => {
            let u: f64 = rng_for_chain(blocks).random();
            let picks = systematic(weights, u);
            let mut out = Vec::with_capacity(n * dim);
            for &i in &picks {
                out.extend_from_slice(&points[i * dim..(i + 1) * dim]);
            }
            let ms = match params {
                Some(p) => picks.iter().map(|&i| p[i]).collect(),
                None => vec![fixed; n],
            };
            (
                out,
                ms,
                cfg.moves,
                Frame::fit(points, weights, dim),
                cfg.ellipses.prior_share(),
            )
        }
        // The prior is the only frame when there is no cloud.
        Start::Point(w, m) => (
            w.repeat(n),
            vec![m; n],
            cfg.moves + BURN_IN,
            Frame::prior(dim),
            0.0,
        ),
    };
    let prior = Frame::prior(dim);
    let prior_d = vec![0.0; diffs.len()];
    let mu_d: Vec<f64> = (0..diffs.len())
        .map(|j| crate::sphere::dot(&frame.mu, diffs.get(j)))
        .collect();
    let lik = Likelihood {
        diffs,
        three,
        answers: cfg.answers(),
    };
    // Block `b` moves particles `b * BLOCK ..` with generator `b`; `run_chains` returns the
    // blocks in order, whatever the number of threads.
    let run = |b: usize| {
        let (lo, hi) = (b * BLOCK, ((b + 1) * BLOCK).min(n));
        let mut w = points[lo * dim..hi * dim].to_vec();
        let mut m = params[lo..hi].to_vec();
        let mut rng = rng_for_chain(b);
        let mut mover = Mover {
            lik,
            frame: &frame,
            mu_d: &mu_d,
            other: (&prior, &prior_d),
            other_share,
            template: *template,
            prior: cfg.competence_prior,
            order: (0..diffs.len()).collect(),
            x: vec![0.0; dim],
            y: vec![0.0; dim],
            g: vec![0.0; dim],
            nu: vec![0.0; dim],
            a: vec![0.0; diffs.len()],
            b: vec![0.0; diffs.len()],
        };
        for (p, m) in w.chunks_exact_mut(dim).zip(m.iter_mut()) {
            mover.run(p, m, moves, &mut rng);
        }
        (w, m)
    };
    let mut out_points = Vec::with_capacity(n * dim);
    let mut out_params = Vec::with_capacity(n);
    for (w, m) in mcmc::run_chains(blocks, threads, run) {
        out_points.extend(w);
        out_params.extend(m);
    }
    (out_points, out_params)
}
