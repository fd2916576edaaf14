//! The criteria of [`super`] re-implemented for speed on the particles: the live particles in
//! columns, `<w_i, u_best>` computed once, so scoring many candidates against one posterior
//! costs a few AXPYs each.

use crate::posterior::Posterior;
use crate::posterior::simd::{self, Backend, Job};

/// What scores the candidates of query iteration for the final choice (averaged over the `m`
/// sampled trajectories, or taken at `u_bar` when `m = 0`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Criterion {
    /// `EUS_NL(u; u_best)` (the paper's).
    EusNl,
    /// `EUS_N(u; u_best)` under the agent's noise model.
    EusN,
    /// Mutual information (bits) between the verdict on `(u, u_best)` and `w`.
    MutualInformation,
    /// Expected volume removal `2 p_bar (1 - p_bar)`.
    VolumeRemoval,
}

/// Scores feature vectors against the posterior with `<w_i, u_best>` precomputed, skipping
/// particles of zero weight. The live particles are stored column by column (`D` columns of
/// `n` numbers), so `<w_i, u>` for every particle is a sum of `nnz(u)` vectorisable AXPYs.
pub struct Scorer<'a> {
    post: &'a Posterior,
    /// Normalised weights of the live particles.
    weights: Vec<f64>,
    /// `columns[j * n_alive + k]` = coordinate `j` of the `k`-th live particle.
    columns: Vec<f64>,
    n_alive: usize,
    /// Indices of the live particles in the posterior.
    alive: Vec<usize>,
    /// Each live particle's noise model (its own parameter when the competence is learnt).
    noises: Vec<crate::noise::Noise>,
    best: Vec<f64>,
}

impl<'a> Scorer<'a> {
    /// Prepares scoring against `u_best`.
    pub fn new(post: &'a Posterior, u_best: &[f64]) -> Self {
        let alive: Vec<usize> = (0..post.n_particles())
            .filter(|&i| post.weights()[i] > 0.0)
            .collect();
        let n_alive = alive.len();
        let dim = post.dim();
        let mut columns = vec![0.0; dim * n_alive];
        for (k, &i) in alive.iter().enumerate() {
            for (j, &x) in post.point(i).iter().enumerate() {
                columns[j * n_alive + k] = x;
            }
        }
        let weights = alive.iter().map(|&i| post.weights()[i]).collect();
        let noises = alive.iter().map(|&i| post.noise_at(i)).collect();
        let mut scorer = Scorer {
            post,
            weights,
            columns,
            n_alive,
            alive,
            noises,
            best: Vec::new(),
        };
        scorer.best = scorer.utilities(u_best);
        scorer
    }

    /// `<w_i, u>` for the live particles.
    pub fn utilities(&self, u: &[f64]) -> Vec<f64> {
        let mut out = Vec::with_capacity(self.n_alive);
        simd::dispatch(Axpys {
            out: &mut out,
            n: self.n_alive,
            u,
            columns: &self.columns,
        });
        out
    }

    /// `EUS_NL(u; u_best)`.
    pub fn eus_nl(&self, u: &[f64]) -> f64 {
        self.utilities(u)
            .iter()
            .zip(&self.best)
            .zip(&self.weights)
            .map(|((&b, &a), &w)| w * b.max(a))
            .sum()
    }

    /// `(omega_i, P_A(<w_i, u - u_best>))` for the live particles, under the posterior's noise
    /// model (each particle's own parameter when it is learnt) with the answer model's lapse.
    fn answer_probabilities(&self, u: &[f64]) -> impl Iterator<Item = (f64, f64)> + '_ {
        let answers = self.post.answers();
        self.utilities(u)
            .into_iter()
            .zip(&self.best)
            .zip(&self.weights)
            .zip(&self.noises)
            .map(move |(((a, &b), &w), noise)| (w, answers.lapsed(noise.p(a - b))))
    }

    /// `EUS_N(u; u_best)` under the posterior's (the agent's) noise model, each particle with its
    /// own parameter when it is learnt, `P(better)` of the answer model (the three-answer model
    /// when `cant_tell > 0`, with the lapse when `lapse > 0`).
    pub fn eus_n(&self, u: &[f64]) -> f64 {
        let answers = self.post.answers();
        self.utilities(u)
            .iter()
            .zip(&self.best)
            .zip(&self.weights)
            .zip(&self.noises)
            .map(|(((&a, &b), &w), noise)| {
                let p = answers.p_better(noise, a - b);
                w * (a * p + b * (1.0 - p))
            })
            .sum()
    }

    /// `criterion` at `u`.
    pub fn score(&self, criterion: Criterion, u: &[f64]) -> f64 {
        match criterion {
            Criterion::EusNl => self.eus_nl(u),
            Criterion::EusN => self.eus_n(u),
            Criterion::MutualInformation => {
                crate::criteria::mutual_information_of(self.answer_probabilities(u))
            }
            Criterion::VolumeRemoval => {
                crate::criteria::volume_removal_of(self.answer_probabilities(u))
            }
        }
    }

    /// `EUS_NL` from the live particles' utilities `b_i = <w_i, u>`.
    pub(crate) fn eus_nl_of(&self, b: &[f64]) -> f64 {
        b.iter()
            .zip(&self.best)
            .zip(&self.weights)
            .map(|((&b, &a), &w)| w * b.max(a))
            .sum()
    }

    /// `w_next = sum omega_i w_i 1{b_i > <w_i, u_best>}` from the utilities `b_i = <w_i, u>`,
    /// summing only the rows that count.
    pub(crate) fn next_of(&self, b: &[f64]) -> Vec<f64> {
        let mut next = vec![0.0; self.post.dim()];
        simd::dispatch(Winners {
            next: &mut next,
            b,
            best: &self.best,
            weights: &self.weights,
            alive: &self.alive,
            points: self.post.points(),
        });
        next
    }

    /// The set `EUS` of several demonstrations shown together,
    /// `E_w[max(<w, u_best>, <w, u_1>, ..., <w, u_K>)]` (docs/algorithm.md §11); `EUS_NL(u)` for
    /// one.
    pub fn eus_set(&self, us: &[&[f64]]) -> f64 {
        let mut top = self.best.clone();
        for u in us {
            self.raise(&mut top, &self.utilities(u));
        }
        self.expect(&top)
    }

    /// `top_i = max(top_i, b_i)`.
    pub(crate) fn raise(&self, top: &mut [f64], b: &[f64]) {
        top.iter_mut().zip(b).for_each(|(t, &x)| *t = t.max(x));
    }

    /// `sum omega_i max(top_i, b_i)`: the set `EUS` of the set whose per-particle maximum is
    /// `top`, with one more demonstration of utilities `b` added.
    pub(crate) fn expect_raised(&self, top: &[f64], b: &[f64]) -> f64 {
        top.iter()
            .zip(b)
            .zip(&self.weights)
            .map(|((&t, &x), &w)| w * t.max(x))
            .sum()
    }

    /// `sum omega_i top_i`.
    pub(crate) fn expect(&self, top: &[f64]) -> f64 {
        top.iter().zip(&self.weights).map(|(&t, &w)| w * t).sum()
    }

    /// `<w_i, u_best>` for the live particles.
    pub(crate) fn best_utilities(&self) -> &[f64] {
        &self.best
    }

    /// `EUS_NL(u; u_best)` and `w_next = sum omega_i w_i 1{<w_i, u - u_best> > 0}`.
    pub fn eus_nl_and_next(&self, u: &[f64]) -> (f64, Vec<f64>) {
        let b = self.utilities(u);
        (self.eus_nl_of(&b), self.next_of(&b))
    }
}

/// `out = 0 + sum_j u_j column_j` over the `u_j != 0`, compiled for the widest instruction set
/// there is ([`simd::dispatch`]); each element's sum in the same order (`0.0 + u_j x` first, then
/// `+= u_j x` in `j` order), so the same bits everywhere. The particles go in blocks of
/// [`AXPY_BLOCK`], each block's sums kept in the first-level cache while every column passes
/// over it, and `out` is written as it grows, never zeroed first.
struct Axpys<'a> {
    out: &'a mut Vec<f64>,
    n: usize,
    u: &'a [f64],
    columns: &'a [f64],
}

/// Particles per block of [`Axpys`]: 4 KiB of sums.
const AXPY_BLOCK: usize = 512;

impl Job for Axpys<'_> {
    type Output = ();
    #[inline(always)]
    fn run<B: Backend>(self, _be: B) {
        let n = self.n;
        for start in (0..n).step_by(AXPY_BLOCK) {
            let end = (start + AXPY_BLOCK).min(n);
            let mut nonzero = self.u.iter().enumerate().filter(|&(_, &uj)| uj != 0.0);
            match nonzero.next() {
                None => self.out.resize(end, 0.0),
                Some((j, &uj)) => {
                    let col = &self.columns[j * n + start..j * n + end];
                    self.out.extend(col.iter().map(|&x| 0.0 + uj * x));
                }
            }
            let block = &mut self.out[start..end];
            for (j, &uj) in nonzero {
                let col = &self.columns[j * n + start..j * n + end];
                block.iter_mut().zip(col).for_each(|(o, &x)| *o += uj * x);
            }
        }
    }
}

/// `next += omega_i w_i` over the live particles with `b_i > <w_i, u_best>`, in particle order
/// (so the same bits everywhere), compiled as [`Axpys`] is.
struct Winners<'a> {
    next: &'a mut [f64],
    b: &'a [f64],
    best: &'a [f64],
    weights: &'a [f64],
    alive: &'a [usize],
    points: &'a [f64],
}

impl Job for Winners<'_> {
    type Output = ();
    #[inline(always)]
    fn run<B: Backend>(self, _be: B) {
        let dim = self.next.len();
        for (((&b, &a), &w), &i) in self
            .b
            .iter()
            .zip(self.best)
            .zip(self.weights)
            .zip(self.alive)
        {
            if b > a {
                self.next
                    .iter_mut()
                    .zip(&self.points[i * dim..(i + 1) * dim])
                    .for_each(|(n, &x)| *n += w * x);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::noise::Noise;
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};

    /// The blocked `utilities` against the plain sum in the same order, over more particles than
    /// one block and a count that does not divide into blocks, with a zero and an all-zero `u`.
    #[test]
    fn utilities_in_blocks_equal_the_plain_sums_bit_for_bit() {
        let (n, dim) = (2 * AXPY_BLOCK + 276, 4);
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(7);
        let mut points = Vec::with_capacity(n * dim);
        for _ in 0..n {
            let g: Vec<f64> = (0..dim).map(|_| StandardNormal.sample(&mut rng)).collect();
            let r = crate::sphere::norm(&g);
            points.extend(g.iter().map(|x| x / r));
        }
        let post = Posterior::from_points(
            dim,
            points.clone(),
            vec![0.0; n],
            Noise::RidgeIntegrated(0.25),
        )
        .unwrap();
        let scorer = Scorer::new(&post, &[0.1, 0.2, 0.3, 0.4]);
        for u in [[0.3, 0.0, -0.7, 0.05], [0.0, 0.0, 0.0, 0.0]] {
            let got = scorer.utilities(&u);
            assert_eq!(got.len(), n);
            for (i, &g) in got.iter().enumerate() {
                let mut want = 0.0;
                for (j, &uj) in u.iter().enumerate().filter(|&(_, &uj)| uj != 0.0) {
                    want += uj * points[i * dim + j];
                }
                assert_eq!(g.to_bits(), want.to_bits(), "particle {i}, u = {u:?}");
            }
        }
    }
}
