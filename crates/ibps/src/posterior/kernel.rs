//! The vectorised Metropolis chain (`sampler = "lanes"`; the vectorised importance update is
//! in [`super::update`]).
//!
//! The chain is the paper's (the proposal and acceptance rule of [`super::mcmc`]), computed
//! differently:
//!
//! - The judgments are laid out in blocks of eight, coordinate-major, so that one pass of `D`
//!   fused multiply-adds over eight lanes gives eight margins `z_j = <w', d_j>`, and
//!   the backend's `ridge_integrated_p` (or the model's own lane function) gives their eight `P(z_j)`.
//! - Early rejection is kept at the granularity of a block: the proposal is rejected as soon as
//!   the running product of the blocks falls below the acceptance bound `U p(w)`. A rejection in
//!   a later block swaps that block's smallest factor with the previous block's largest, so the
//!   judgments that reject most move to the front.
//! - The Gaussian and uniform draws come in batches from eight xoshiro256++ generators seeded
//!   from the chain's stream (`simd::Normals`). A point uniform in the ball `B(w, d)` is
//!   `w + d g_{1..D} / |g|` with `g` a standard Gaussian vector of `D + 2` coordinates (the
//!   first `D` coordinates of a point uniform on the sphere `S^{D+1}` are uniform in the ball),
//!   so no power `U^{1/D}` is needed.
//! - The chain keeps `p(w)` as a probability while `ln p(w) > -650`, so a step takes no logarithm
//!   unless it accepts; below that it sums `ln P` lane by lane with the scalar model.
//!
//! The hot functions (the margins' multiply-adds, `P` of `ridge-integrated`, the generators and
//! the Box-Muller transform) come from a `simd::Backend`: explicit AVX2 + FMA
//! instructions where the processor has them, else portable code with the same results bit for
//! bit. Other models use their lane functions in `simd::models`.
//!
//! The random stream differs from the scalar chain's, so a study run with `sampler = "lanes"`
//! gives other (equally distributed) results than with `"scalar"`; the tests check the
//! distribution against quadrature and against the scalar chain.

use rand::Rng;

use super::simd::{self, Backend, F8, Job, LaneP, Normals, W};
use super::{Diffs, PosteriorConfig, Proposal, adapt};
use crate::noise::Noise;

/// Below this `ln p(w)` the chain works with logarithms (the probability may not be representable).
const LN_TINY: f64 = -650.0;

/// The judgments in blocks of [`W`], coordinate-major: `data[b * dim + k][slot]` is coordinate
/// `k` of the judgment in `slot` of block `b`.
#[derive(Debug, Clone)]
struct Blocks {
    dim: usize,
    data: Vec<F8>,
    /// Whether a slot holds a judgment (the last block may be partly empty).
    live: Vec<[bool; W]>,
}

impl Blocks {
    fn new(diffs: &Diffs) -> Self {
        let dim = diffs.dim;
        let nb = diffs.len().div_ceil(W);
        let mut data = vec![[0.0; W]; nb * dim];
        let mut live = vec![[false; W]; nb];
        for j in 0..diffs.len() {
            let (b, s) = (j / W, j % W);
            live[b][s] = true;
            for (k, &x) in diffs.get(j).iter().enumerate() {
                data[b * dim + k][s] = x;
            }
        }
        Blocks { dim, data, live }
    }

    fn n_blocks(&self) -> usize {
        self.live.len()
    }

    /// The margins `<p, d_j>` of block `b`'s judgments (four partial sums per lane).
    #[inline(always)]
    fn z<B: Backend>(&self, be: B, b: usize, p: &[f64]) -> F8 {
        let col = &self.data[b * self.dim..(b + 1) * self.dim];
        let mut a = [[0.0; W]; 4];
        let (cols, col_rest) = col.as_chunks::<4>();
        let (ps, p_rest) = p.as_chunks::<4>();
        for (c, q) in cols.iter().zip(ps) {
            for i in 0..4 {
                a[i] = be.fma_splat(q[i], c[i], a[i]);
            }
        }
        for (c, &q) in col_rest.iter().zip(p_rest) {
            a[0] = be.fma_splat(q, *c, a[0]);
        }
        let mut z = [0.0; W];
        for l in 0..W {
            z[l] = (a[0][l] + a[1][l]) + (a[2][l] + a[3][l]);
        }
        z
    }

    /// Swaps slot `s` of block `b` with slot `t` of block `b - 1`.
    fn swap_forward(&mut self, b: usize, s: usize, t: usize) {
        let dim = self.dim;
        for k in 0..dim {
            let x = self.data[b * dim + k][s];
            self.data[b * dim + k][s] = self.data[(b - 1) * dim + k][t];
            self.data[(b - 1) * dim + k][t] = x;
        }
    }
}

/// `sum x_i^2` with eight partial sums (a fixed order, so every instruction set agrees).
#[inline(always)]
fn sum_sq(x: &[f64]) -> f64 {
    let mut acc = [0.0; W];
    let (chunks, rest) = x.as_chunks::<W>();
    for c in chunks {
        for l in 0..W {
            acc[l] = c[l].mul_add(c[l], acc[l]);
        }
    }
    let mut tail = 0.0;
    for &v in rest {
        tail = v.mul_add(v, tail);
    }
    ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7])) + tail
}

/// The product of the eight lanes, in a fixed tree order.
#[inline(always)]
fn product(v: F8) -> f64 {
    ((v[0] * v[1]) * (v[2] * v[3])) * ((v[4] * v[5]) * (v[6] * v[7]))
}

/// One chain of the blocked Metropolis sampler.
struct BlockChain<'a> {
    blocks: Blocks,
    noise: &'a Noise,
    d_min: f64,
    d_max: f64,
    /// Multiplies the proposal radius (1: the paper's proposal).
    scale: f64,
    /// `proposal = adaptive`: the scale is adapted before the chain's states are kept.
    adaptive: bool,
    early: bool,
    w: Vec<f64>,
    /// `ln p(w)`.
    lp: f64,
    /// `p(w)` while `lp > LN_TINY`.
    pc: f64,
    proposal: Vec<f64>,
    g: Vec<f64>,
    src: Normals,
}

impl<'a> BlockChain<'a> {
    fn new<R: Rng + ?Sized>(
        start: &[f64],
        diffs: &Diffs,
        noise: &'a Noise,
        cfg: &PosteriorConfig,
        rng: &mut R,
    ) -> Self {
        let lp = diffs.ln_likelihood(noise, start, 0);
        BlockChain {
            blocks: Blocks::new(diffs),
            noise,
            d_min: cfg.d_min,
            d_max: cfg.d_max,
            scale: 1.0,
            adaptive: cfg.proposal == Proposal::Adaptive,
            early: true,
            w: start.to_vec(),
            lp,
            pc: if lp > LN_TINY { lp.exp() } else { 0.0 },
            proposal: vec![0.0; start.len()],
            g: vec![0.0; start.len() + 2],
            src: Normals::from_rng(rng),
        }
    }

    /// One Metropolis step; returns whether the proposal was accepted. Every step draws the same
    /// number of random numbers: a radius, an acceptance uniform and `D + 2` Gaussians.
    #[inline(always)]
    fn step<B: Backend>(&mut self, be: B, lane_p: &LaneP) -> bool {
        let d = self.scale * (self.d_min + (self.d_max - self.d_min) * self.src.uniform(be));
        let u = 1.0 - self.src.uniform(be); // in (0, 1]
        self.src.fill(be, &mut self.g);
        let r = d / sum_sq(&self.g).sqrt();
        for (p, (&w, &g)) in self.proposal.iter_mut().zip(self.w.iter().zip(&self.g)) {
            *p = r.mul_add(g, w);
        }
        let n2 = sum_sq(&self.proposal);
        if !(n2 > 0.0 && n2.is_finite()) {
            return false;
        }
        let inv = 1.0 / n2.sqrt();
        self.proposal.iter_mut().for_each(|p| *p *= inv);
        let nb = self.blocks.n_blocks();
        if self.lp > LN_TINY {
            let bound = self.pc * u;
            let mut prod = 1.0;
            let mut prev = [1.0; W];
            for b in 0..nb {
                let z = self.blocks.z(be, b, &self.proposal);
                let raw = lane_p.p(be, z);
                let live = self.blocks.live[b];
                let mut pv = [1.0; W];
                for l in 0..W {
                    pv[l] = if live[l] { raw[l] } else { 1.0 };
                }
                prod *= product(pv);
                if self.early && prod < bound {
                    if b > 0 {
                        self.demote(b, &pv, &prev);
                    }
                    return false;
                }
                prev = pv;
            }
            if prod < bound {
                return false;
            }
            std::mem::swap(&mut self.w, &mut self.proposal);
            self.pc = prod;
            self.lp = prod.ln();
            true
        } else {
            let threshold = self.lp + u.ln();
            let mut total = 0.0;
            for b in 0..nb {
                let z = self.blocks.z(be, b, &self.proposal);
                for l in 0..W {
                    if self.blocks.live[b][l] {
                        total += self.noise.ln_p(z[l]);
                    }
                }
                if self.early && total < threshold {
                    return false;
                }
            }
            if total < threshold {
                return false;
            }
            std::mem::swap(&mut self.w, &mut self.proposal);
            self.lp = total;
            self.pc = if total > LN_TINY { total.exp() } else { 0.0 };
            true
        }
    }

    /// With `proposal = adaptive`, the adaptation phase of [`adapt::adapt_scale`] from the current
    /// state (the scalar chain's recursion, on this chain's steps); then the scale stays frozen.
    #[inline(always)]
    fn adapt<B: Backend>(&mut self, be: B, lane_p: &LaneP) {
        if self.adaptive {
            let scale = adapt::adapt_scale(adapt::ADAPT_STEPS, |s| {
                self.scale = s;
                self.step(be, lane_p)
            });
            self.scale = scale;
        }
    }

    /// After a rejection in block `b > 0`: its smallest factor trades places with the largest
    /// factor of block `b - 1`.
    fn demote(&mut self, b: usize, pv: &F8, prev: &F8) {
        let mut s = 0;
        let mut t = 0;
        for l in 1..W {
            if pv[l] < pv[s] {
                s = l;
            }
            if prev[l] > prev[t] {
                t = l;
            }
        }
        if pv[s] < prev[t] {
            self.blocks.swap_forward(b, s, t);
        }
    }
}

/// `keep` kept states of a chain, every `thin` steps.
struct ChainJob<'c, 'a> {
    chain: &'c mut BlockChain<'a>,
    keep: usize,
    thin: usize,
}

impl Job for ChainJob<'_, '_> {
    type Output = Vec<f64>;
    #[inline(always)]
    fn run<B: Backend>(self, be: B) -> Vec<f64> {
        let lane_p = LaneP::new(self.chain.noise);
        self.chain.adapt(be, &lane_p);
        let mut out = Vec::with_capacity(self.keep * self.chain.w.len());
        for _ in 0..self.keep {
            for _ in 0..self.thin {
                self.chain.step(be, &lane_p);
            }
            out.extend_from_slice(&self.chain.w);
        }
        out
    }
}

/// Steps a chain `steps` times and counts the accepted proposals.
struct CountJob<'c, 'a> {
    chain: &'c mut BlockChain<'a>,
    steps: usize,
}

impl Job for CountJob<'_, '_> {
    type Output = usize;
    #[inline(always)]
    fn run<B: Backend>(self, be: B) -> usize {
        let lane_p = LaneP::new(self.chain.noise);
        self.chain.adapt(be, &lane_p);
        let mut accepted = 0;
        for _ in 0..self.steps {
            accepted += usize::from(self.chain.step(be, &lane_p));
        }
        accepted
    }
}

/// Runs one blocked chain from `start` for `keep * cfg.thin` steps and returns the `keep` states
/// kept after every `thin` steps (`keep * D` coordinates).
pub(crate) fn run_chain<R: Rng + ?Sized>(
    start: &[f64],
    diffs: &Diffs,
    noise: &Noise,
    cfg: &PosteriorConfig,
    keep: usize,
    rng: &mut R,
) -> Vec<f64> {
    run_chain_with(start, diffs, noise, cfg, keep, rng, true)
}

/// [`run_chain`], with (`early = true`) or without early rejection (every judgment summed, the
/// order never changed: for the tests).
pub(crate) fn run_chain_with<R: Rng + ?Sized>(
    start: &[f64],
    diffs: &Diffs,
    noise: &Noise,
    cfg: &PosteriorConfig,
    keep: usize,
    rng: &mut R,
    early: bool,
) -> Vec<f64> {
    let mut chain = BlockChain::new(start, diffs, noise, cfg, rng);
    chain.early = early;
    simd::dispatch(ChainJob {
        chain: &mut chain,
        keep,
        thin: cfg.thin,
    })
}

/// The fraction of accepted proposals of the blocked chain over `steps` steps (a diagnostic); with
/// `proposal = adaptive`, of the steps after the adaptation phase, at the frozen scale.
pub fn acceptance_rate<R: Rng + ?Sized>(
    start: &[f64],
    diffs: &Diffs,
    noise: &Noise,
    cfg: &PosteriorConfig,
    steps: usize,
    rng: &mut R,
) -> f64 {
    let mut chain = BlockChain::new(start, diffs, noise, cfg, rng);
    let accepted = simd::dispatch(CountJob {
        chain: &mut chain,
        steps,
    });
    accepted as f64 / steps.max(1) as f64
}

/// Parts of a step timed alone (nanoseconds of CPU per call), for profiling: Gaussian draws for
/// one proposal, one block's margins, one block's `P`; and, for scale, one eight-lane fused
/// multiply-add among independent ones (the machine's peak rate). `clock` is the caller's CPU
/// clock in nanoseconds (the library reads none).
#[doc(hidden)]
pub fn profile_parts(dim: usize, calls: usize, clock: fn() -> u64) -> [f64; 4] {
    struct Parts {
        dim: usize,
        calls: usize,
        clock: fn() -> u64,
    }
    impl Job for Parts {
        type Output = [f64; 4];
        #[inline(always)]
        fn run<B: Backend>(self, be: B) -> [f64; 4] {
            let cpu = self.clock;
            let mut src = Normals::from_rng(&mut crate::rng::stream(1, &[]));
            let mut g = vec![0.0; self.dim + 2];
            let t = cpu();
            let mut sink = 0.0;
            for _ in 0..self.calls {
                src.fill(be, &mut g);
                sink += g[0];
            }
            let a = (cpu() - t) as f64 / self.calls as f64;
            let mut diffs = Diffs::new(self.dim);
            diffs.data = (0..8 * self.dim)
                .map(|i| (i as f64 * 0.37).sin() * 0.1)
                .collect();
            let blocks = Blocks::new(&diffs);
            let mut p: Vec<f64> = (0..self.dim).map(|i| (i as f64).cos() * 0.2).collect();
            let t = cpu();
            let mut zs = [0.0; W];
            for i in 0..self.calls {
                p[0] = i as f64 * 1e-9;
                let z = blocks.z(be, 0, &p);
                for l in 0..W {
                    zs[l] += z[l];
                }
            }
            let b = (cpu() - t) as f64 / self.calls as f64;
            let lane_p = LaneP::new(&Noise::RidgeIntegrated(0.25));
            let t = cpu();
            let mut acc = [0.0; W];
            for i in 0..self.calls {
                let mut z = zs;
                z[0] = i as f64 * 1e-9 - 0.1;
                let pv = lane_p.p(be, z);
                for l in 0..W {
                    acc[l] += pv[l];
                }
            }
            let c = (cpu() - t) as f64 / self.calls as f64;
            // the machine's rate of independent eight-lane multiply-adds, for scale
            let mut chains = [[1.0; W]; 4];
            let (m, k) = (std::hint::black_box([0.999_999; W]), [1e-9; W]);
            let t = cpu();
            for _ in 0..self.calls {
                for x in &mut chains {
                    *x = be.fma(*x, m, k);
                }
            }
            let d = (cpu() - t) as f64 / (4 * self.calls) as f64;
            std::hint::black_box((sink, acc, zs, chains));
            [a, b, c, d]
        }
    }
    simd::dispatch(Parts { dim, calls, clock })
}
