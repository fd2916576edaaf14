//! The SIMD leaf of the posterior: arithmetic on eight `f64` lanes for the vectorised sampler
//! (`sampler = "lanes"`: the chain of [`super::kernel`], the importance update of
//! [`super::update`]). It imports nothing from the rest of the posterior.
//!
//! - [`F8`], eight lanes, and the [`Backend`] trait: the hot operations on eight lanes, in two
//!   implementations with the same results bit for bit. [`Portable`] runs the scalar reference
//!   functions of [`scalar`] lane by lane, on any processor; [`Avx2`] (x86-64 with AVX2 and FMA,
//!   detected at run time) writes the same operations with explicit 256-bit vector instructions
//!   through `pulp`'s safe `V3` token, two registers of four lanes side by side (two independent
//!   dependency chains, so that the long polynomial chains of the logarithm and the sine overlap).
//!   The compiler does not vectorise the portable code reliably (a logarithm's bit manipulation
//!   and its selects stay scalar), so the sampler's speed rests on the explicit one.
//! - [`Job`] and [`dispatch`]: work written once for every backend, run with the fastest one this
//!   processor has, compiled for its instruction set so that the loops the compiler can vectorise
//!   are vectorised (also the scorer's loops over the particles, `criteria::scorer`).
//! - [`scalar`]: the functions that replace library calls that do not vectorise (`ln`, `exp`,
//!   `sin`/`cos` of turns), each for one value and without branches; the constants of their
//!   series.
//! - [`models`]: the noise models' `P(z)` on lanes ([`LaneP`]), tested against
//!   [`crate::noise::Noise::p`], the reference.
//! - [`rng`]: eight xoshiro256++ generators side by side and the Gaussian draws made from them.
//!
//! Both backends perform the same correctly rounded IEEE operations in the same order (`+ - * /`,
//! `sqrt`, fused multiply-add, exact bit operations, exact negation), and every sum has a fixed
//! order, so a run gives the same numbers on every processor, with or without vector units. The
//! tests compare the backends bit for bit.

#[cfg(target_arch = "x86_64")]
mod avx2;
pub(crate) mod models;
pub(crate) mod rng;
pub(crate) mod scalar;

#[cfg(target_arch = "x86_64")]
pub(crate) use avx2::Avx2;
pub(crate) use models::LaneP;
pub(crate) use rng::Normals;

use crate::sphere;

/// The logical lane count.
pub(crate) const W: usize = 8;

/// Eight lanes of `f64`.
pub(crate) type F8 = [f64; W];

/// Eight xoshiro256++ generators side by side: `s[word][lane]`.
pub(crate) type Xoshiro8 = [[u64; W]; 4];

/// The operations the vectorised sampler needs on eight lanes.
pub(crate) trait Backend: Copy {
    /// Natural logarithm ([`scalar::ln1`]).
    fn ln(self, x: F8) -> F8;
    /// `(sin 2 pi t, cos 2 pi t)` ([`scalar::sin_cos_turns1`]).
    fn sin_cos_turns(self, t: F8) -> (F8, F8);
    /// The `ridge-integrated` model's `P(z)` ([`models::ridge_integrated_p1`]).
    fn ridge_integrated_p(self, z: F8, m: f64, inv_m: f64) -> F8;
    /// One step of eight xoshiro256++ generators: their eight outputs.
    fn xoshiro(self, s: &mut Xoshiro8) -> [u64; W];
    /// Eight uniform draws in `[0, 1)`, multiples of `2^-52`, from one step of the generators.
    #[inline(always)]
    fn uniform(self, s: &mut Xoshiro8) -> F8 {
        let bits = self.xoshiro(s);
        let mut o = [0.0; W];
        for l in 0..W {
            o[l] = f64::from_bits((bits[l] >> 12) | 0x3FF0_0000_0000_0000) - 1.0;
        }
        o
    }
    /// The Box-Muller transform of `u1` in `[0, 1)` and `u2` in `[0, 1)`:
    /// `rho = sqrt(-2 ln(1 - u1))`, returns `(rho cos 2 pi u2, rho sin 2 pi u2)`.
    #[inline(always)]
    fn box_muller(self, u1: F8, u2: F8) -> (F8, F8) {
        let mut one_minus = [0.0; W];
        for l in 0..W {
            one_minus[l] = 1.0 - u1[l];
        }
        let lnv = self.ln(one_minus);
        let (s, c) = self.sin_cos_turns(u2);
        let mut x = [0.0; W];
        let mut y = [0.0; W];
        for l in 0..W {
            let rho = (-2.0 * lnv[l]).sqrt();
            x[l] = rho * c[l];
            y[l] = rho * s[l];
        }
        (x, y)
    }
    /// `a * b + c` fused, lane by lane.
    fn fma(self, a: F8, b: F8, c: F8) -> F8;
    /// `a * b + c` fused, with `a` one value for every lane.
    fn fma_splat(self, a: f64, b: F8, c: F8) -> F8;
    /// The margins `z_i = <row_i, d>` of the first rows of `rows` (`dim` numbers each), as many
    /// as this backend computes in groups (`z.len()` rows at most), each bit for bit as
    /// [`crate::sphere::dot`] computes it; returns how many it computed ([`margins`] does the
    /// rest). The portable backend computes none.
    #[inline(always)]
    fn margins_head(self, rows: &[f64], dim: usize, d: &[f64], z: &mut [f64]) -> usize {
        let _ = (rows, dim, d, z);
        0
    }
}

/// Work written once for every [`Backend`].
pub(crate) trait Job {
    /// What the work returns.
    type Output;
    /// Does the work; must be `#[inline(always)]` (and so must what it calls in its loops) for
    /// the vector instructions to inline.
    fn run<B: Backend>(self, be: B) -> Self::Output;
}

/// Runs `job` with the AVX2 backend when the processor has it, else with the portable one
/// compiled for the widest instruction set there is (the same results either way).
pub(crate) fn dispatch<J: Job>(job: J) -> J::Output {
    #[cfg(target_arch = "x86_64")]
    if let Some(fast) = Avx2::detect() {
        return fast.run_job(job);
    }
    struct OnPortable<J>(J);
    impl<J: Job> pulp::WithSimd for OnPortable<J> {
        type Output = J::Output;
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, _simd: S) -> J::Output {
            self.0.run(Portable)
        }
    }
    pulp::Arch::new().dispatch(OnPortable(job))
}

/// `z_i = <row_i, d>` for the `z.len()` rows of `rows` (`dim` numbers each), each bit for bit
/// as [`crate::sphere::dot`] computes it: four rows at a time on 256-bit vectors with the AVX2
/// backend ([`Backend::margins_head`]), one at a time otherwise.
#[inline(always)]
pub(crate) fn margins<B: Backend>(be: B, rows: &[f64], dim: usize, d: &[f64], z: &mut [f64]) {
    let done = be.margins_head(rows, dim, d, z);
    for (zi, p) in z[done..]
        .iter_mut()
        .zip(rows[done * dim..].chunks_exact(dim))
    {
        *zi = sphere::dot(p, d);
    }
}

/// One xoshiro256++ step of one generator; `s` holds its four words.
#[inline(always)]
fn xoshiro1(s: [&mut u64; 4]) -> u64 {
    let [s0, s1, s2, s3] = s;
    let out = s0.wrapping_add(*s3).rotate_left(23).wrapping_add(*s0);
    let t = *s1 << 17;
    *s2 ^= *s0;
    *s3 ^= *s1;
    *s1 ^= *s2;
    *s0 ^= *s3;
    *s2 ^= t;
    *s3 = s3.rotate_left(45);
    out
}

/// The portable implementation: the scalar functions, lane by lane.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Portable;

impl Backend for Portable {
    #[inline(always)]
    fn ln(self, x: F8) -> F8 {
        x.map(scalar::ln1)
    }
    #[inline(always)]
    fn sin_cos_turns(self, t: F8) -> (F8, F8) {
        let mut s = [0.0; W];
        let mut c = [0.0; W];
        for l in 0..W {
            (s[l], c[l]) = scalar::sin_cos_turns1(t[l]);
        }
        (s, c)
    }
    #[inline(always)]
    fn ridge_integrated_p(self, z: F8, m: f64, inv_m: f64) -> F8 {
        z.map(|z| models::ridge_integrated_p1(z, m, inv_m))
    }
    #[inline(always)]
    fn xoshiro(self, s: &mut Xoshiro8) -> [u64; W] {
        let [s0, s1, s2, s3] = s;
        let mut out = [0; W];
        for l in 0..W {
            out[l] = xoshiro1([&mut s0[l], &mut s1[l], &mut s2[l], &mut s3[l]]);
        }
        out
    }
    #[inline(always)]
    fn fma(self, a: F8, b: F8, c: F8) -> F8 {
        let mut o = [0.0; W];
        for l in 0..W {
            o[l] = a[l].mul_add(b[l], c[l]);
        }
        o
    }
    #[inline(always)]
    fn fma_splat(self, a: f64, b: F8, c: F8) -> F8 {
        let mut o = [0.0; W];
        for l in 0..W {
            o[l] = a.mul_add(b[l], c[l]);
        }
        o
    }
}

#[cfg(test)]
mod tests;
