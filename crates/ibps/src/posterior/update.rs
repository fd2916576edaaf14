//! The vectorised importance update (`sampler = "lanes"`): `ln P(<w_i, d>)` added to every
//! particle's log-weight, the weights renormalised, and the effective sample size.
//!
//! Three passes over the particles, each compiled for the widest instruction set by
//! `simd::dispatch` (the SIMD leaf's dispatcher):
//!
//! 1. [`add_ln_p`], by blocks of [`BLOCK`] particles: the margins `z_i = <w_i, d>`, four rows
//!    at a time on 256-bit vectors with the products and sums of [`crate::sphere::dot`] in its
//!    order, so the margins are the scalar update's to the bit; then, in one branch-free loop
//!    over the block that the compiler runs on vector lanes, `ln P(z_i)` added to the
//!    log-weights; then the running maximum. For `ridge-integrated`,
//!    `ln P = ln1(ridge_integrated_p1(z))` (the SIMD leaf's scalar functions): one logarithm of `P`
//!    (relative error below `1e-14`, tails included) instead of a second series for
//!    `ln(1 - f/2)`; what the weights need is the absolute error of `ln P`, which is that
//!    relative error of `P` plus a rounding (`P = 1 - f/2` is rounded above 0, as the scalar
//!    model rounds it).
//!    For `ridge-integrated` the same pass also multiplies the normalised weights by `P`
//!    ([`add_ln_p_and_scale`]), so that most updates need no exponential: the weights are then
//!    divided by their sum ([`scale`]).
//! 2. For the other models, every [`REFRESH`] judgments and whenever the sum of the multiplied
//!    weights is below [`MIN_SUM`], [`normalize`] instead: `exp(ln_w_i - max)` by
//!    the SIMD leaf's `exp1` (relative error below `4e-16`; 0 below `exp(-708)` of the largest, where
//!    the scalar code keeps subnormals), the sum over eight partial sums, and the division.
//! 3. [`sum_sq`]: `sum omega_i^2` over eight partial sums, for the ESS.
//!
//! Every sum has a fixed order and every element the same sequence of correctly rounded
//! operations, so the results do not depend on the instruction set.

use super::simd::models::ridge_integrated_p1;
use super::simd::scalar::{exp1, ln1};
use super::simd::{self, Backend, Job, W};
use crate::noise::Noise;

/// Particles per block of the first pass: the block's margins stay in the L1 cache between the
/// dot products and the `ln P` loop.
pub const BLOCK: usize = 256;

/// The sum of eight partial sums, in a fixed tree order.
#[inline(always)]
fn total(acc: &[f64; W]) -> f64 {
    ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]))
}

struct Margins<'a>(&'a [f64], usize, &'a [f64], &'a mut [f64]);

impl Job for Margins<'_> {
    type Output = ();
    #[inline(always)]
    fn run<B: Backend>(self, be: B) {
        simd::margins(be, self.0, self.1, self.2, self.3);
    }
}

/// `z_i = <w_i, d>` for the `z.len()` rows of `points` (`dim` numbers each), bit for bit the
/// scalar [`crate::sphere::dot`]: the first step of [`add_ln_p`], alone (for tests and timing).
pub fn margins(points: &[f64], dim: usize, d: &[f64], z: &mut [f64]) {
    simd::dispatch(Margins(points, dim, d, z));
}

/// `ln_w_i += ln P(z_i)` where `ln_w_i` is not `-inf`: for `ridge-integrated`
/// `ln P = ln1(ridge_integrated_p1(z))` (the SIMD leaf's scalar functions), the other models their scalar
/// `ln P`.
#[inline(always)]
fn add_ln_p_block(noise: &Noise, z: &[f64], ln_w: &mut [f64]) {
    match *noise {
        Noise::RidgeIntegrated(m) => {
            let inv_m = 1.0 / m;
            for (w, &z) in ln_w.iter_mut().zip(z) {
                let v = *w + ln1(ridge_integrated_p1(z, m, inv_m));
                *w = if *w == f64::NEG_INFINITY { *w } else { v };
            }
        }
        other => {
            for (w, &z) in ln_w.iter_mut().zip(z) {
                if *w != f64::NEG_INFINITY {
                    *w += other.ln_p(z);
                }
            }
        }
    }
}

/// `max_l = max(max_l, x_i)` for `i = l mod 8`, NaN ignored.
#[inline(always)]
fn max_into(x: &[f64], max: &mut [f64; W]) {
    let (x8, rest) = x.as_chunks::<W>();
    for x in x8 {
        for l in 0..W {
            max[l] = if x[l] > max[l] { x[l] } else { max[l] };
        }
    }
    for (m, &x) in max.iter_mut().zip(rest) {
        *m = if x > *m { x } else { *m };
    }
}

/// A judgment's pass may update the normalised weights multiplicatively only while the sum of
/// the new weights is at least this (see [`add_ln_p_and_scale`]).
pub const MIN_SUM: f64 = 1e-16;

/// The weights are recomputed from the log-weights (by [`normalize`]) whenever the number of
/// judgments crosses a multiple of this, so that the multiplicative updates between two such
/// recomputations are at most this many.
pub const REFRESH: usize = 16;

struct AddLnP<'a> {
    points: &'a [f64],
    dim: usize,
    d: &'a [f64],
    noise: &'a Noise,
    ln_w: &'a mut [f64],
    weights: Option<&'a mut [f64]>,
}

impl Job for AddLnP<'_> {
    type Output = (f64, Option<f64>);
    #[inline(always)]
    fn run<B: Backend>(self, be: B) -> (f64, Option<f64>) {
        let dim = self.dim;
        let mut buf = [0.0; BLOCK];
        let mut max = [f64::NEG_INFINITY; W];
        let mut acc = [0.0; W];
        let ridge = match *self.noise {
            Noise::RidgeIntegrated(m) => Some(m),
            _ => None,
        };
        let mut weights = self.weights.filter(|_| ridge.is_some());
        let scaled = weights.is_some();
        for (b, (rows, lw)) in self
            .points
            .chunks(BLOCK * dim)
            .zip(self.ln_w.chunks_mut(BLOCK))
            .enumerate()
        {
            let z = &mut buf[..lw.len()];
            simd::margins(be, rows, dim, self.d, z);
            match (ridge, weights.as_deref_mut()) {
                (Some(m), Some(all)) => {
                    let om = &mut all[b * BLOCK..b * BLOCK + lw.len()];
                    ridge_integrated_block_scaled(z, m, lw, om);
                    sum_into(om, &mut acc);
                }
                _ => add_ln_p_block(self.noise, z, lw),
            }
            max_into(lw, &mut max);
        }
        let max = max.into_iter().fold(f64::NEG_INFINITY, f64::max);
        (max, scaled.then(|| total(&acc)))
    }
}

/// Adds `ln P(<w_i, d>)` to every log-weight that is not `-inf` (`points` is `n * dim`,
/// row-major) and returns the largest log-weight afterwards (`-inf` when all are, or `n = 0`).
/// `ridge-integrated` is computed on vector lanes; the other models use their scalar `ln P`.
pub fn add_ln_p(points: &[f64], dim: usize, d: &[f64], noise: &Noise, ln_w: &mut [f64]) -> f64 {
    simd::dispatch(AddLnP {
        points,
        dim,
        d,
        noise,
        ln_w,
        weights: None,
    })
    .0
}

/// [`add_ln_p`], and for `ridge-integrated` also `weights_i <- weights_i P(<w_i, d>)` (0 where
/// the log-weight was `-inf`) in the same pass: returns the largest log-weight and, for
/// `ridge-integrated`, the sum of the new weights (other models leave the weights alone and
/// give `None`).
///
/// When the weights were the normalised `exp(ln_w)` before, the new weights divided by their sum
/// are the normalised weights after the judgment, with no exponential: that is what
/// [`super::Posterior::observe`] does with `sampler = "lanes"` (`engine.rs`) while the sum is
/// at least `MIN_SUM` and fewer than `REFRESH` judgments have been applied so since
/// [`normalize`] last ran. A weight that has
/// fallen to 0 (or become subnormal) stays so, where [`normalize`] would recover it from its
/// log-weight; with those two bounds such a weight is below `1e-300 / MIN_SUM^REFRESH`
/// (`1e-44`) of the total when it would matter. The rounding errors of the successive products
/// add up to a few units in the last place per judgment (tested against the scalar update).
pub fn add_ln_p_and_scale(
    points: &[f64],
    dim: usize,
    d: &[f64],
    noise: &Noise,
    ln_w: &mut [f64],
    weights: &mut [f64],
) -> (f64, Option<f64>) {
    simd::dispatch(AddLnP {
        points,
        dim,
        d,
        noise,
        ln_w,
        weights: Some(weights),
    })
}

/// [`ridge_integrated`](add_ln_p_block)'s log-weight update, and `omega_i *= P(z_i)`.
#[inline(always)]
fn ridge_integrated_block_scaled(z: &[f64], m: f64, ln_w: &mut [f64], omega: &mut [f64]) {
    let inv_m = 1.0 / m;
    for ((w, om), &z) in ln_w.iter_mut().zip(omega.iter_mut()).zip(z) {
        let p = ridge_integrated_p1(z, m, inv_m);
        let dead = *w == f64::NEG_INFINITY;
        let v = *w + ln1(p);
        *w = if dead { *w } else { v };
        let o = *om * p;
        *om = if dead { 0.0 } else { o };
    }
}

/// `weights_i *= factor`.
pub fn scale(weights: &mut [f64], factor: f64) {
    struct Scale<'a>(&'a mut [f64], f64);
    impl Job for Scale<'_> {
        type Output = ();
        #[inline(always)]
        fn run<B: Backend>(self, _: B) {
            self.0.iter_mut().for_each(|w| *w *= self.1);
        }
    }
    simd::dispatch(Scale(weights, factor));
}

struct Max<'a>(&'a [f64]);

impl Job for Max<'_> {
    type Output = f64;
    #[inline(always)]
    fn run<B: Backend>(self, _: B) -> f64 {
        let mut max = [f64::NEG_INFINITY; W];
        max_into(self.0, &mut max);
        max.into_iter().fold(f64::NEG_INFINITY, f64::max)
    }
}

/// The largest element, NaN ignored (`-inf` for an empty slice), eight at a time.
pub fn max(x: &[f64]) -> f64 {
    simd::dispatch(Max(x))
}

struct Normalize<'a> {
    ln_w: &'a [f64],
    weights: &'a mut [f64],
    max: f64,
}

impl Job for Normalize<'_> {
    type Output = ();
    #[inline(always)]
    fn run<B: Backend>(self, _: B) {
        let max = self.max;
        for (w, &lw) in self.weights.iter_mut().zip(self.ln_w) {
            *w = exp1(lw - max);
        }
        let inv = 1.0 / sum(self.weights);
        for w in self.weights.iter_mut() {
            *w *= inv;
        }
    }
}

/// `acc_l += x_i` for `i = l mod 8`.
#[inline(always)]
fn sum_into(x: &[f64], acc: &mut [f64; W]) {
    let (x8, rest) = x.as_chunks::<W>();
    for x in x8 {
        for l in 0..W {
            acc[l] += x[l];
        }
    }
    for (a, &x) in acc.iter_mut().zip(rest) {
        *a += x;
    }
}

/// `sum x_i` over eight partial sums (element `i` goes to sum `i mod 8`), in a fixed order.
#[inline(always)]
fn sum(x: &[f64]) -> f64 {
    let mut acc = [0.0; W];
    sum_into(x, &mut acc);
    total(&acc)
}

/// `weights_i = exp(ln_w_i - max) / sum`, with `max` the largest log-weight when known
/// (as [`add_ln_p`] returns it) or `None`; returns false when every weight is zero (they are
/// then all set to 0). Weights below `exp(-708)` of the largest are 0.
pub fn normalize(ln_w: &[f64], weights: &mut [f64], max: Option<f64>) -> bool {
    let max = max.unwrap_or_else(|| self::max(ln_w));
    if max == f64::NEG_INFINITY || max.is_nan() {
        weights.iter_mut().for_each(|w| *w = 0.0);
        return false;
    }
    simd::dispatch(Normalize { ln_w, weights, max });
    true
}

struct SumSq<'a>(&'a [f64]);

impl Job for SumSq<'_> {
    type Output = f64;
    #[inline(always)]
    fn run<B: Backend>(self, _: B) -> f64 {
        let mut acc = [0.0; W];
        let (x8, rest) = self.0.as_chunks::<W>();
        for x in x8 {
            for l in 0..W {
                acc[l] = x[l].mul_add(x[l], acc[l]);
            }
        }
        for &x in rest {
            acc[0] = x.mul_add(x, acc[0]);
        }
        total(&acc)
    }
}

/// `sum x_i^2` over eight partial sums (for the ESS `1 / sum omega_i^2`).
pub fn sum_sq(x: &[f64]) -> f64 {
    simd::dispatch(SumSq(x))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::stream;
    use rand::RngExt;

    /// The margins a scalar loop over [`crate::sphere::dot`] gives.
    fn scalar_margins(points: &[f64], dim: usize, d: &[f64]) -> Vec<f64> {
        points
            .chunks_exact(dim)
            .map(|p| crate::sphere::dot(p, d))
            .collect()
    }

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn margins_are_the_scalar_dot_products_bit_for_bit() {
        let mut rng = stream(11, &[]);
        for dim in [1, 2, 3, 4, 5, 7, 8, 9, 16, 25, 31] {
            for n in [1, 3, 4, 5, 8, 13, 600] {
                let points: Vec<f64> = (0..n * dim).map(|_| rng.random::<f64>() - 0.5).collect();
                let d: Vec<f64> = (0..dim).map(|_| 3.0 * rng.random::<f64>() - 1.5).collect();
                let want = scalar_margins(&points, dim, &d);
                let mut got = vec![f64::NAN; n];
                margins(&points, dim, &d, &mut got);
                assert_eq!(bits(&got), bits(&want), "dim {dim}, n {n}");
            }
        }
    }

    /// Margins of every region of a threshold `m`, tails included.
    fn regions(m: f64) -> Vec<f64> {
        let mut zs = vec![0.0, -0.0, m, -m, 2.0 * m, -2.0 * m, 1e-300, -1e-300, 5e-324];
        for k in 1..60 {
            let e = 0.5f64.powi(k);
            zs.extend([m * (1.0 - e), -m * (1.0 - e), m * e, -m * e]);
        }
        for i in 0..3001 {
            zs.push(m * (-1.2 + 2.4 * i as f64 / 3000.0));
        }
        zs
    }

    #[test]
    fn ridge_integrated_lanes_are_the_lane_formula_bit_for_bit() {
        // Every block (3,246 margins: 12 full blocks and a part) gives `ln1(ridge_integrated_p1(z))`
        // exactly, and `omega * P` in the scaled pass.
        for m in [0.25, 0.5, 1.0] {
            let z = regions(m);
            let n = z.len();
            assert_ne!(n % W, 0, "the test needs a partial group of eight");
            let start: Vec<f64> = (0..n)
                .map(|i| {
                    if i % 5 == 0 {
                        f64::NEG_INFINITY
                    } else {
                        -0.5 * (i % 3) as f64
                    }
                })
                .collect();
            let omega0: Vec<f64> = (0..n).map(|i| 1.0 / (1 + i % 11) as f64).collect();
            let p = |z: f64| ridge_integrated_p1(z, m, 1.0 / m);
            let want_ln: Vec<u64> = (0..n)
                .map(|i| match start[i] {
                    f64::NEG_INFINITY => f64::NEG_INFINITY,
                    w => w + ln1(p(z[i])),
                })
                .map(f64::to_bits)
                .collect();
            let want_omega: Vec<u64> = (0..n)
                .map(|i| match start[i] {
                    f64::NEG_INFINITY => 0.0,
                    _ => omega0[i] * p(z[i]),
                })
                .map(f64::to_bits)
                .collect();
            let noise = Noise::RidgeIntegrated(m);
            let mut got = start.clone();
            add_ln_p(&z, 1, &[1.0], &noise, &mut got);
            assert_eq!(bits(&got), want_ln, "m {m}: add_ln_p");
            let mut got = start.clone();
            let mut omega = omega0.clone();
            let (_, sum) = add_ln_p_and_scale(&z, 1, &[1.0], &noise, &mut got, &mut omega);
            assert_eq!(bits(&got), want_ln, "m {m}: add_ln_p_and_scale");
            assert_eq!(bits(&omega), want_omega, "m {m}: the weights");
            let mut acc = [0.0; W];
            sum_into(&omega, &mut acc);
            assert_eq!(sum, Some(total(&acc)));
        }
    }

    #[test]
    fn ln_p_matches_the_scalar_model_and_keeps_dead_particles_dead() {
        let models = [
            Noise::RidgeIntegrated(0.25),
            Noise::RidgeIntegrated(0.5),
            Noise::RidgeIntegrated(1.0),
            Noise::Logistic(0.05),
            Noise::Gaussian(0.1),
            Noise::Ridge(0.2),
            Noise::Noiseless,
        ];
        for noise in models {
            // one coordinate, d = 1: the margins are the points themselves
            let z = regions(noise.zero_below().filter(|&m| m > 0.0).unwrap_or(0.25));
            let n = z.len();
            let start: Vec<f64> = (0..n)
                .map(|i| match i % 7 {
                    0 => f64::NEG_INFINITY,
                    1 => -3.5,
                    _ => 0.0,
                })
                .collect();
            let mut got = start.clone();
            let max = add_ln_p(&z, 1, &[1.0], &noise, &mut got);
            let mut worst: f64 = 0.0;
            for i in 0..n {
                let want = if start[i] == f64::NEG_INFINITY {
                    f64::NEG_INFINITY
                } else {
                    start[i] + noise.ln_p(z[i])
                };
                if want.is_finite() {
                    let err = (got[i] - want).abs();
                    worst = worst.max(err);
                    assert!(err <= 1e-14, "{noise}: z = {}: {} vs {want}", z[i], got[i]);
                } else {
                    assert_eq!(got[i], want, "{noise}: z = {}", z[i]);
                }
                if !matches!(noise, Noise::RidgeIntegrated(_)) {
                    assert_eq!(got[i].to_bits(), want.to_bits(), "{noise}: the scalar ln P");
                }
            }
            assert!(worst <= 1e-14, "{noise}: {worst}");
            assert_eq!(max, got.iter().copied().fold(f64::NEG_INFINITY, f64::max));
        }
        // nothing alive: the largest log-weight is -inf
        let mut dead = vec![f64::NEG_INFINITY; 9];
        let max = add_ln_p(
            &[0.1; 9],
            1,
            &[1.0],
            &Noise::RidgeIntegrated(0.25),
            &mut dead,
        );
        assert_eq!(max, f64::NEG_INFINITY);
        assert!(dead.iter().all(|&x| x == f64::NEG_INFINITY));
    }

    #[test]
    fn normalize_matches_the_scalar_formula() {
        let mut rng = stream(12, &[]);
        for n in [1, 7, 8, 9, 100, 1001] {
            let ln_w: Vec<f64> = (0..n)
                .map(|i| {
                    if i % 5 == 3 {
                        f64::NEG_INFINITY
                    } else {
                        -40.0 * rng.random::<f64>()
                    }
                })
                .collect();
            let mut w = vec![f64::NAN; n];
            let max = ln_w.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            if max == f64::NEG_INFINITY {
                assert!(!normalize(&ln_w, &mut w, None));
                assert!(w.iter().all(|&x| x == 0.0));
                continue;
            }
            for known in [None, Some(max)] {
                assert!(normalize(&ln_w, &mut w, known));
                let sum: f64 = ln_w.iter().map(|l| (l - max).exp()).sum();
                for (&l, &got) in ln_w.iter().zip(&w) {
                    let want = (l - max).exp() / sum;
                    assert!((got - want).abs() <= 1e-14 * want, "n {n}: {got} vs {want}");
                }
                let ss: f64 = w.iter().map(|x| x * x).sum();
                assert!((sum_sq(&w) - ss).abs() <= 1e-14 * ss);
            }
        }
        // every weight zero
        let mut w = vec![f64::NAN; 3];
        assert!(!normalize(&[f64::NEG_INFINITY; 3], &mut w, None));
        assert_eq!(w, vec![0.0; 3]);
        assert_eq!(max(&[]), f64::NEG_INFINITY);
    }
}
