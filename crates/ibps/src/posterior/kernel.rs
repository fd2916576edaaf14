//! The vectorised Metropolis chain (`sampler = "lanes"`) and the vectorised importance update.
//!
//! The chain is the paper's (the proposal and acceptance rule of [`super::mcmc`]), run as
//! [`LANES`] independent Markov chains advanced in lock-step, one per vector lane:
//!
//! - Every lane draws its own proposal at each step. The coordinates of the states and
//!   proposals are stored lane-major (`w[k][l]` is coordinate `k` of lane `l`'s state), so that
//!   building the proposals, their norms and the margins `z_j = <w', d_j>` are operations on whole
//!   vectors of lanes.
//! - The judgments are laid out in blocks of [`BLOCK`], coordinate-major, so that one pass of `D`
//!   steps gives the margins of a block's judgments for every lane (a small matrix product:
//!   `BLOCK` broadcast judgment coordinates times one vector of lane coordinates per step), and
//!   the model's lane function gives their `P(z_j)` ([`lanes::ridge_integrated_p`] and others).
//! - Early rejection: each lane multiplies its factors into a running product and is done as soon
//!   as the product falls below its acceptance bound `U p(w)`. The group stops summing judgments
//!   when every lane is done (checked after each block). When that happens in a later block, the
//!   block's most rejecting judgment trades places with the previous block's least rejecting one,
//!   so the judgments that reject most move to the front.
//! - The Gaussian and uniform draws come in batches from eight xoshiro256++ generators seeded
//!   from the chain's stream ([`lanes::Normals`], a vectorised Box-Muller transform). A point
//!   uniform in the ball `B(w, d)` is `w + d g_{1..D} / |g|` with `g` a standard Gaussian vector of
//!   `D + 2` coordinates (the first `D` coordinates of a point uniform on the sphere `S^{D+1}` are
//!   uniform in the ball), so no power `U^{1/D}` is needed.
//! - A lane keeps `p(w)` as a probability while `ln p(w) > -650`, so a step takes no logarithm
//!   unless it accepts; a lane below that (rare: a state of tiny density) sums `ln P` with the
//!   scalar model instead.
//!
//! One `chain` of the configuration is therefore [`LANES`] Markov chains here: chain `c` keeps
//! `n_c` states, `n_c / LANES` from each lane (the first `n_c % LANES` lanes one more). The random
//! stream and the chain layout differ from the scalar chain's, so a study run with
//! `sampler = "lanes"` gives other (equally distributed) results than with `"scalar"`; the tests
//! check the distribution against quadrature and against the scalar chain. The results depend on
//! the number of chains, never on the number of threads or on the processor's instruction set.

use rand::Rng;

use super::backend::{Backend, BackendJob, run_fastest};
use super::lanes::{self, Normals, V, W};
use super::{Diffs, PosteriorConfig};
use crate::noise::Noise;

/// Markov chains advanced in lock-step by one chain of the lane sampler.
pub const LANES: usize = 8;

/// Judgments per block of the margin computation.
pub const BLOCK: usize = 4;

/// One value per lane.
type C = [f64; LANES];

/// Below this `ln p(w)` a lane works with logarithms (the probability may not be representable).
const LN_TINY: f64 = -650.0;

/// The judgments in blocks of [`BLOCK`], coordinate-major: `data[b * dim + k][q]` is coordinate
/// `k` of the judgment in slot `q` of block `b`.
#[derive(Debug, Clone)]
struct Blocks {
    dim: usize,
    data: Vec<[f64; BLOCK]>,
    /// Whether a slot holds a judgment (the last block may be partly empty).
    live: Vec<[bool; BLOCK]>,
}

impl Blocks {
    fn new(diffs: &Diffs) -> Self {
        let dim = diffs.dim;
        let nb = diffs.len().div_ceil(BLOCK);
        let mut data = vec![[0.0; BLOCK]; nb * dim];
        let mut live = vec![[false; BLOCK]; nb];
        for j in 0..diffs.len() {
            let (b, q) = (j / BLOCK, j % BLOCK);
            live[b][q] = true;
            for (k, &x) in diffs.get(j).iter().enumerate() {
                data[b * dim + k][q] = x;
            }
        }
        Blocks { dim, data, live }
    }

    fn n_blocks(&self) -> usize {
        self.live.len()
    }

    /// The margins `<p_l, d_j>` of block `b`'s judgments for every lane `l`: `z[q][l]`, summed
    /// over the coordinates in order.
    #[inline(always)]
    fn z<B: Backend>(&self, be: B, b: usize, p: &[C]) -> [C; BLOCK] {
        let col = &self.data[b * self.dim..(b + 1) * self.dim];
        let mut z = [[0.0; LANES]; BLOCK];
        for (c, pk) in col.iter().zip(p) {
            for q in 0..BLOCK {
                z[q] = be.fma_splat(c[q], *pk, z[q]);
            }
        }
        z
    }

    /// `<p, d_j>` for the judgment in slot `q` of block `b` and one point `p`.
    fn z1(&self, b: usize, q: usize, p: impl Fn(usize) -> f64) -> f64 {
        let col = &self.data[b * self.dim..(b + 1) * self.dim];
        col.iter()
            .enumerate()
            .fold(0.0, |acc, (k, c)| c[q].mul_add(p(k), acc))
    }

    /// Swaps slot `q` of block `b` with slot `t` of block `b - 1`.
    fn swap_forward(&mut self, b: usize, q: usize, t: usize) {
        let dim = self.dim;
        for k in 0..dim {
            let x = self.data[b * dim + k][q];
            self.data[b * dim + k][q] = self.data[(b - 1) * dim + k][t];
            self.data[(b - 1) * dim + k][t] = x;
        }
    }
}

/// [`LANES`] Markov chains of the paper's sampler, advanced in lock-step.
struct Group<'a> {
    blocks: Blocks,
    noise: &'a Noise,
    d_min: f64,
    d_max: f64,
    /// Multiplies the proposal radius (1: the paper's proposal).
    scale: f64,
    early: bool,
    /// The states, lane-major: `w[k][l]`.
    w: Vec<C>,
    /// `ln p(w)` per lane.
    lp: C,
    /// `p(w)` per lane while `lp > LN_TINY`, else 0.
    pc: C,
    proposal: Vec<C>,
    /// `D + 2` Gaussian coordinates per lane, `g[k * LANES + l]`.
    g: Vec<f64>,
    src: Normals,
}

impl<'a> Group<'a> {
    fn new<R: Rng + ?Sized>(
        start: &[f64],
        diffs: &Diffs,
        noise: &'a Noise,
        cfg: &PosteriorConfig,
        rng: &mut R,
    ) -> Self {
        let lp = diffs.ln_likelihood(noise, start, 0);
        let pc = if lp > LN_TINY { lp.exp() } else { 0.0 };
        Group {
            blocks: Blocks::new(diffs),
            noise,
            d_min: cfg.d_min,
            d_max: cfg.d_max,
            scale: 1.0,
            early: true,
            w: start.iter().map(|&x| [x; LANES]).collect(),
            lp: [lp; LANES],
            pc: [pc; LANES],
            proposal: vec![[0.0; LANES]; start.len()],
            g: vec![0.0; (start.len() + 2) * LANES],
            src: Normals::from_rng(rng),
        }
    }

    /// Lane `l`'s state.
    fn state(&self, l: usize) -> impl Iterator<Item = f64> + '_ {
        self.w.iter().map(move |x| x[l])
    }

    /// One Metropolis step of every lane; returns which lanes accepted. Every step draws the
    /// same random numbers: per lane a radius and an acceptance uniform, then `D + 2` Gaussians
    /// per lane.
    #[inline(always)]
    fn step<B: Backend>(&mut self, be: B, lane_p: &LaneP) -> [bool; LANES] {
        let mut radius = [0.0; LANES];
        for r in &mut radius {
            *r = self.scale * (self.d_min + (self.d_max - self.d_min) * self.src.uniform(be));
        }
        let mut u = [0.0; LANES];
        for x in &mut u {
            *x = 1.0 - self.src.uniform(be); // in (0, 1]
        }
        self.src.fill(be, &mut self.g);
        let (g, _) = self.g.as_chunks::<LANES>();
        let mut sq = [0.0; LANES];
        for gk in g {
            sq = be.fma(*gk, *gk, sq);
        }
        let mut r = [0.0; LANES];
        for l in 0..LANES {
            r[l] = radius[l] / sq[l].sqrt();
        }
        let mut n2 = [0.0; LANES];
        for ((p, w), gk) in self.proposal.iter_mut().zip(&self.w).zip(g) {
            *p = be.fma(r, *gk, *w);
            n2 = be.fma(*p, *p, n2);
        }
        let mut inv = [0.0; LANES];
        // The acceptance bound of each lane; +inf for a lane that cannot accept here (a
        // degenerate proposal, or a state of tiny density, handled below in logarithms).
        let mut bound = [0.0; LANES];
        let mut tiny = [false; LANES];
        for l in 0..LANES {
            let ok = n2[l] > 0.0 && n2[l].is_finite();
            inv[l] = if ok { 1.0 / n2[l].sqrt() } else { 0.0 };
            tiny[l] = ok && self.lp[l] <= LN_TINY;
            bound[l] = if ok && !tiny[l] {
                self.pc[l] * u[l]
            } else {
                f64::INFINITY
            };
        }
        for p in &mut self.proposal {
            for l in 0..LANES {
                p[l] *= inv[l];
            }
        }
        let nb = self.blocks.n_blocks();
        let mut prod = [1.0; LANES];
        let mut prev = [0.0; BLOCK];
        let mut all_done = false;
        for b in 0..nb {
            let z = self.blocks.z(be, b, &self.proposal);
            let pv = self.block_p(be, b, z, lane_p);
            let mut done = true;
            let mut score = [0.0; BLOCK];
            for q in 0..BLOCK {
                for l in 0..LANES {
                    prod[l] *= pv[q][l];
                    score[q] += pv[q][l];
                }
            }
            for l in 0..LANES {
                done &= prod[l] < bound[l];
            }
            if self.early && done {
                if b > 0 {
                    self.demote(b, &score, &prev);
                }
                all_done = true;
                break;
            }
            prev = score;
        }
        let mut accepted = [false; LANES];
        if !all_done {
            for l in 0..LANES {
                if prod[l] >= bound[l] {
                    accepted[l] = true;
                    self.pc[l] = prod[l];
                    self.lp[l] = prod[l].ln();
                    if self.lp[l] <= LN_TINY {
                        self.pc[l] = 0.0;
                    }
                }
            }
        }
        for l in 0..LANES {
            if tiny[l] && self.accept_in_logs(l, u[l]) {
                accepted[l] = true;
            }
        }
        for (w, p) in self.w.iter_mut().zip(&self.proposal) {
            for l in 0..LANES {
                if accepted[l] {
                    w[l] = p[l];
                }
            }
        }
        accepted
    }

    /// The factors `P(z)` of block `b` (1 in its empty slots).
    #[inline(always)]
    fn block_p<B: Backend>(&self, be: B, b: usize, z: [C; BLOCK], lane_p: &LaneP) -> [C; BLOCK] {
        let mut out = [[1.0; LANES]; BLOCK];
        for q in 0..BLOCK {
            if self.blocks.live[b][q] {
                out[q] = lane_p.p8(be, z[q]);
            }
        }
        out
    }

    /// Lane `l`'s acceptance test summed in logarithms with the scalar model (its state's density
    /// is below `exp(LN_TINY)`); updates its `ln p(w)` when it accepts.
    fn accept_in_logs(&mut self, l: usize, u: f64) -> bool {
        let threshold = self.lp[l] + u.ln();
        let proposal = &self.proposal;
        let mut total = 0.0;
        for b in 0..self.blocks.n_blocks() {
            for q in 0..BLOCK {
                if self.blocks.live[b][q] {
                    let z = self.blocks.z1(b, q, |k| proposal[k][l]);
                    total += self.noise.ln_p(z);
                }
            }
            if self.early && total < threshold {
                return false;
            }
        }
        if total < threshold {
            return false;
        }
        self.lp[l] = total;
        self.pc[l] = if total > LN_TINY { total.exp() } else { 0.0 };
        true
    }

    /// After every lane was rejected in block `b > 0`: the judgment with the smallest summed
    /// factor trades places with the previous block's judgment with the largest.
    fn demote(&mut self, b: usize, score: &[f64; BLOCK], prev: &[f64; BLOCK]) {
        let live = self.blocks.live[b];
        let mut s = 0;
        let mut t = 0;
        for q in 1..BLOCK {
            if live[q] && score[q] < score[s] {
                s = q;
            }
            if prev[q] > prev[t] {
                t = q;
            }
        }
        if score[s] < prev[t] {
            self.blocks.swap_forward(b, s, t);
        }
    }
}

/// The lane function of a noise model: vectorised for `ridge-integrated`, `ridge`, `logistic`
/// and `noiseless`; the scalar `P` lane by lane for `gaussian` (whose `erfc` is not vectorised).
#[derive(Debug, Clone, Copy)]
enum LaneP {
    RidgeIntegrated { m: f64, inv_m: f64 },
    Ridge(f64),
    Logistic { inv_t: f64 },
    Noiseless,
    Scalar(Noise),
}

impl LaneP {
    fn new(noise: &Noise) -> Self {
        match *noise {
            Noise::RidgeIntegrated(m) => LaneP::RidgeIntegrated { m, inv_m: 1.0 / m },
            Noise::Ridge(d) => LaneP::Ridge(d),
            Noise::Logistic(t) => LaneP::Logistic { inv_t: 1.0 / t },
            Noise::Noiseless => LaneP::Noiseless,
            other @ Noise::Gaussian(_) => LaneP::Scalar(other),
        }
    }

    /// `P(z)` for every lane.
    #[inline(always)]
    fn p8<B: Backend>(&self, be: B, z: C) -> C {
        if let LaneP::RidgeIntegrated { m, inv_m } = *self {
            return be.ridge_integrated_p(z, m, inv_m);
        }
        self.p(z)
    }

    #[inline(always)]
    fn p(&self, z: V) -> V {
        match *self {
            LaneP::RidgeIntegrated { m, inv_m } => lanes::ridge_integrated_p(z, m, inv_m),
            LaneP::Ridge(d) => lanes::ridge_p(z, d),
            LaneP::Logistic { inv_t } => lanes::logistic_p(z, inv_t),
            LaneP::Noiseless => lanes::noiseless_p(z),
            LaneP::Scalar(noise) => {
                let mut o = [0.0; W];
                for l in 0..W {
                    o[l] = noise.p(z[l]);
                }
                o
            }
        }
    }
}

/// How many of a chain's `keep` states lane `l` keeps.
fn lane_keep(keep: usize, l: usize) -> usize {
    keep / LANES + usize::from(l < keep % LANES)
}

/// `keep` kept states of a group, every `thin` steps, lane by lane.
struct ChainJob<'c, 'a> {
    group: &'c mut Group<'a>,
    keep: usize,
    thin: usize,
}

impl BackendJob for ChainJob<'_, '_> {
    type Output = Vec<f64>;
    #[inline(always)]
    fn run<B: Backend>(self, be: B) -> Vec<f64> {
        let lane_p = LaneP::new(self.group.noise);
        let dim = self.group.w.len();
        let mut kept: Vec<Vec<f64>> = (0..LANES)
            .map(|l| Vec::with_capacity(lane_keep(self.keep, l) * dim))
            .collect();
        for round in 0..self.keep.div_ceil(LANES) {
            for _ in 0..self.thin {
                self.group.step(be, &lane_p);
            }
            for (l, out) in kept.iter_mut().enumerate() {
                if round < lane_keep(self.keep, l) {
                    out.extend(self.group.state(l));
                }
            }
        }
        kept.concat()
    }
}

/// Steps a group `steps` times and counts the accepted proposals over its lanes.
struct CountJob<'c, 'a> {
    group: &'c mut Group<'a>,
    steps: usize,
}

impl BackendJob for CountJob<'_, '_> {
    type Output = usize;
    #[inline(always)]
    fn run<B: Backend>(self, be: B) -> usize {
        let lane_p = LaneP::new(self.group.noise);
        let mut accepted = 0;
        for _ in 0..self.steps {
            accepted += self.group.step(be, &lane_p).iter().filter(|&&a| a).count();
        }
        accepted
    }
}

/// Runs one chain of the lane sampler ([`LANES`] Markov chains in lock-step) from `start`, with
/// `keep.div_ceil(LANES) * cfg.thin` steps per lane; returns the `keep` kept states (`keep * D`
/// coordinates): lane 0's states in order, then lane 1's, and so on.
pub fn run_chain<R: Rng + ?Sized>(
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
pub fn run_chain_with<R: Rng + ?Sized>(
    start: &[f64],
    diffs: &Diffs,
    noise: &Noise,
    cfg: &PosteriorConfig,
    keep: usize,
    rng: &mut R,
    early: bool,
) -> Vec<f64> {
    let mut group = Group::new(start, diffs, noise, cfg, rng);
    group.early = early;
    run_fastest(ChainJob {
        group: &mut group,
        keep,
        thin: cfg.thin,
    })
}

/// The fraction of accepted proposals of the lane sampler over `steps` steps of each of its
/// lanes (a diagnostic).
pub fn acceptance_rate<R: Rng + ?Sized>(
    start: &[f64],
    diffs: &Diffs,
    noise: &Noise,
    cfg: &PosteriorConfig,
    steps: usize,
    rng: &mut R,
) -> f64 {
    let mut group = Group::new(start, diffs, noise, cfg, rng);
    let accepted = run_fastest(CountJob {
        group: &mut group,
        steps,
    });
    accepted as f64 / (steps.max(1) * LANES) as f64
}

struct AddLnP<'a> {
    points: &'a [f64],
    dim: usize,
    d: &'a [f64],
    noise: &'a Noise,
    ln_w: &'a mut [f64],
}

impl lanes::Job for AddLnP<'_> {
    type Output = ();
    #[inline(always)]
    fn run(self) {
        let dim = self.dim;
        for (c, lw) in self.ln_w.chunks_mut(W).enumerate() {
            let mut z = [0.0; W];
            for l in 0..lw.len() {
                let i = c * W + l;
                z[l] = crate::sphere::dot(&self.points[i * dim..(i + 1) * dim], self.d);
            }
            let lp = match *self.noise {
                Noise::RidgeIntegrated(m) => lanes::ridge_integrated_ln_p(z, m, 1.0 / m),
                other => {
                    let mut o = [0.0; W];
                    for l in 0..W {
                        o[l] = other.ln_p(z[l]);
                    }
                    o
                }
            };
            for l in 0..lw.len() {
                if lw[l] != f64::NEG_INFINITY {
                    lw[l] += lp[l];
                }
            }
        }
    }
}

/// Adds `ln P(<w_i, d>)` to every finite log-weight, eight particles at a time (`points` is
/// `n * dim`, row-major). `ridge-integrated` uses [`lanes::ridge_integrated_ln_p`]; the other
/// models their scalar `ln P`.
pub fn add_ln_p(points: &[f64], dim: usize, d: &[f64], noise: &Noise, ln_w: &mut [f64]) {
    lanes::dispatch(AddLnP {
        points,
        dim,
        d,
        noise,
        ln_w,
    });
}

struct Normalize<'a> {
    ln_w: &'a [f64],
    weights: &'a mut [f64],
    max: f64,
}

impl lanes::Job for Normalize<'_> {
    type Output = ();
    #[inline(always)]
    fn run(self) {
        let mut acc = [0.0; W];
        for (lw, w) in self.ln_w.chunks(W).zip(self.weights.chunks_mut(W)) {
            let mut x = [f64::NEG_INFINITY; W];
            for l in 0..lw.len() {
                x[l] = lw[l] - self.max;
            }
            let e = lanes::exp(x);
            w.copy_from_slice(&e[..lw.len()]);
            for l in 0..lw.len() {
                acc[l] += e[l];
            }
        }
        let sum = ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]));
        let inv = 1.0 / sum;
        self.weights.iter_mut().for_each(|w| *w *= inv);
    }
}

/// `weights_i = exp(ln_w_i - max) / sum`, eight at a time; returns false when every weight is
/// zero. Weights below `exp(-708)` of the largest are 0 (the scalar code keeps subnormals).
pub fn normalize(ln_w: &[f64], weights: &mut [f64]) -> bool {
    let max = ln_w.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if max == f64::NEG_INFINITY {
        weights.iter_mut().for_each(|w| *w = 0.0);
        return false;
    }
    lanes::dispatch(Normalize { ln_w, weights, max });
    true
}

/// Parts of a step timed alone (nanoseconds of CPU per call), for profiling: the Gaussian draws
/// of one lock-step (every lane's proposal), one block's margins for every lane, one block's `P`
/// for every lane.
#[doc(hidden)]
pub fn profile_parts(dim: usize, calls: usize) -> [f64; 3] {
    struct Parts {
        dim: usize,
        calls: usize,
    }
    impl BackendJob for Parts {
        type Output = [f64; 3];
        #[inline(always)]
        fn run<B: Backend>(self, be: B) -> [f64; 3] {
            let cpu = || {
                std::fs::read_to_string("/proc/thread-self/schedstat")
                    .ok()
                    .and_then(|s| s.split_whitespace().next()?.parse::<u64>().ok())
                    .unwrap_or(0)
            };
            let mut src = Normals::from_rng(&mut crate::rng::stream(1, &[]));
            let mut g = vec![0.0; (self.dim + 2) * LANES];
            let t = cpu();
            let mut sink = 0.0;
            for _ in 0..self.calls {
                src.fill(be, &mut g);
                sink += g[0];
            }
            let a = (cpu() - t) as f64 / self.calls as f64;
            let mut diffs = Diffs::new(self.dim);
            diffs.data = (0..BLOCK * self.dim)
                .map(|i| (i as f64 * 0.37).sin() * 0.1)
                .collect();
            let blocks = Blocks::new(&diffs);
            let mut p: Vec<C> = (0..self.dim)
                .map(|i| [(i as f64).cos() * 0.2; LANES])
                .collect();
            let t = cpu();
            let mut zs = [[0.0; LANES]; BLOCK];
            for i in 0..self.calls {
                p[0][0] = i as f64 * 1e-9;
                let z = blocks.z(be, 0, &p);
                for q in 0..BLOCK {
                    for l in 0..LANES {
                        zs[q][l] += z[q][l];
                    }
                }
            }
            let b = (cpu() - t) as f64 / self.calls as f64;
            let lane_p = LaneP::new(&Noise::RidgeIntegrated(0.25));
            let t = cpu();
            let mut acc = [0.0; LANES];
            for i in 0..self.calls {
                for q in 0..BLOCK {
                    let mut v = zs[q];
                    for (l, x) in v.iter_mut().enumerate() {
                        *x = (*x * 1e-6 + (i % 1000) as f64 * 2e-4 - 0.1) + 0.01 * l as f64;
                    }
                    let pv = lane_p.p8(be, v);
                    for l in 0..LANES {
                        acc[l] += pv[l];
                    }
                }
            }
            let c = (cpu() - t) as f64 / self.calls as f64;
            std::hint::black_box((sink, acc, zs));
            [a, b, c]
        }
    }
    run_fastest(Parts { dim, calls })
}
