//! Arithmetic on eight `f64` lanes for the vectorised chain of [`super::kernel`].
//!
//! A lane vector is a plain `[f64; 8]`, and every operation is a loop over the eight lanes that
//! the compiler turns into vector instructions (two AVX2 or one AVX-512 instruction) when the code
//! runs under [`dispatch`], which compiles it for the widest instruction set the processor has,
//! chosen at run time. The logical width is always eight, and every lane follows the same
//! sequence of correctly rounded operations (`+ - * /`, `sqrt`, fused `mul_add`) whatever the
//! instruction set, so the results are the same on every x86-64 processor, with or without
//! vector units.
//!
//! The functions here replace library calls that do not vectorise. Each is written for one value,
//! without branches; [`super::backend`] runs them on eight lanes (portably, lane by lane, or as
//! explicit AVX2 instructions with the same results bit for bit):
//!
//! - [`ln1`]: relative error below `1e-15` on every positive normal or subnormal number; `-inf` at 0.
//! - [`exp1`] (and [`exp`] on lanes): relative error below `4e-16` on `[-708, 0]`; 0 below `-745`.
//! - [`sin_cos_turns1`]: `sin` and `cos` of `2 pi t` with absolute error below `1e-15`.
//! - [`ridge_integrated_p1`] and [`ridge_integrated_ln_p1`]: the paper's `P(z)` and `ln P(z)` with
//!   relative error below `1e-14` for every `z`, including the lower tail near `z = -M` where
//!   `P` vanishes like `(1 - |z|/M)^2 / 4` (see the tests).
//!
//! The random numbers come from [`LaneRng`], eight xoshiro256++ generators side by side, seeded
//! from one chain's stream; [`Normals`] turns them into standard Gaussian draws by the Box-Muller
//! transform, eight pairs at a time.

use rand::Rng;

use super::backend::{Backend, Xoshiro8};

/// The logical lane count.
pub const W: usize = 8;

/// Eight `f64` lanes.
pub type V = [f64; W];

/// Work to be compiled for the widest vector instruction set: `run` must be `#[inline(always)]`,
/// and so must everything it calls in its loops, for the compiler to vectorise it.
pub trait Job {
    /// What the work returns.
    type Output;
    /// Does the work.
    fn run(self) -> Self::Output;
}

struct Vectorized<J>(J);

impl<J: Job> pulp::WithSimd for Vectorized<J> {
    type Output = J::Output;
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> J::Output {
        self.0.run()
    }
}

/// Runs `job` compiled for the widest vector instruction set this processor has (the result
/// does not depend on which: see the module docs).
pub fn dispatch<J: Job>(job: J) -> J::Output {
    pulp::Arch::new().dispatch(Vectorized(job))
}

/// A closure as a [`Job`] (for the tests: a closure's body is not always inlined, so it may run
/// without vector instructions; the result is the same).
pub struct Closure<F>(pub F);

impl<R, F: FnOnce() -> R> Job for Closure<F> {
    type Output = R;
    #[inline(always)]
    fn run(self) -> R {
        (self.0)()
    }
}

/// `f` lane by lane.
#[inline(always)]
pub fn map(a: V, f: impl Fn(f64) -> f64) -> V {
    let mut o = [0.0; W];
    for l in 0..W {
        o[l] = f(a[l]);
    }
    o
}

/// A polynomial `c[0] + c[1] x + ...` by Horner's rule with fused steps.
#[inline(always)]
fn horner(x: f64, c: &[f64]) -> f64 {
    let mut acc = c[c.len() - 1];
    for &k in c[..c.len() - 1].iter().rev() {
        acc = acc.mul_add(x, k);
    }
    acc
}

/// `1 / (2n + 1)` for `n = 0..=10`: the series of `atanh(s) / s` in `s^2`.
pub(crate) const ATANH: [f64; 11] = [
    1.0,
    1.0 / 3.0,
    1.0 / 5.0,
    1.0 / 7.0,
    1.0 / 9.0,
    1.0 / 11.0,
    1.0 / 13.0,
    1.0 / 15.0,
    1.0 / 17.0,
    1.0 / 19.0,
    1.0 / 21.0,
];

/// `ln 2` split in a part exact in few bits and the rest.
pub(crate) const LN2_HI: f64 = f64::from_bits(0x3FE6_2E42_FEE0_0000);
pub(crate) const LN2_LO: f64 = f64::from_bits(0x3DEA_39EF_3579_3C76);
/// `2^52 + 2^51`: adding it rounds to an integer held in the low mantissa bits.
pub(crate) const MAGIC: f64 = 6_755_399_441_055_744.0;

/// Natural logarithm: `ln x = k ln 2 + 2 atanh((m - 1) / (m + 1))` with `x = 2^k m`, `m` in
/// `[sqrt(1/2), sqrt 2)`, the series summed to `s^21` (`|s| < 0.1716`). `-inf` at 0, NaN for
/// negative or NaN input, `+inf` at `+inf`. Written without branches, so that loops over it
/// vectorise.
#[inline(always)]
pub fn ln1(x: f64) -> f64 {
    // Subnormals are scaled up by 2^54 first.
    let tiny = x < f64::MIN_POSITIVE;
    let xs = if tiny {
        x * 18_014_398_509_481_984.0
    } else {
        x
    };
    let bits = xs.to_bits();
    // The biased exponent as a float, exactly: 2^52 + e - 2^52.
    let e = f64::from_bits(0x4330_0000_0000_0000 | (bits >> 52)) - 4_503_599_627_370_496.0;
    let mant = f64::from_bits((bits & 0x000F_FFFF_FFFF_FFFF) | 0x3FF0_0000_0000_0000);
    let big = mant > std::f64::consts::SQRT_2;
    let m = if big { mant * 0.5 } else { mant };
    let k = e - if big { 1022.0 } else { 1023.0 } - if tiny { 54.0 } else { 0.0 };
    let s = (m - 1.0) / (m + 1.0);
    let p = horner(s * s, &ATANH);
    let r = k.mul_add(LN2_LO, 2.0 * s * p) + k * LN2_HI;
    let r = if x == f64::INFINITY { x } else { r };
    let r = if x > 0.0 { r } else { f64::NAN };
    if x == 0.0 { f64::NEG_INFINITY } else { r }
}

/// `1 / n!` for `n = 0..=13`.
const EXP: [f64; 14] = [
    1.0,
    1.0,
    1.0 / 2.0,
    1.0 / 6.0,
    1.0 / 24.0,
    1.0 / 120.0,
    1.0 / 720.0,
    1.0 / 5040.0,
    1.0 / 40320.0,
    1.0 / 362_880.0,
    1.0 / 3_628_800.0,
    1.0 / 39_916_800.0,
    1.0 / 479_001_600.0,
    1.0 / 6_227_020_800.0,
];

/// `exp x` for `x <= 0`, lane by lane ([`exp1`]).
#[inline(always)]
pub fn exp(x: V) -> V {
    map(x, exp1)
}

/// `exp x` for `x <= 0`: `2^n exp(r)`, `|r| <= ln 2 / 2`, the Taylor series to `r^13`; 0 below
/// `-708` (where the result would be subnormal).
#[inline(always)]
pub fn exp1(x: f64) -> f64 {
    let xc = if x < -708.0 { -708.0 } else { x };
    let n = (xc * std::f64::consts::LOG2_E + MAGIC) - MAGIC;
    let r = (-n).mul_add(LN2_LO, (-n).mul_add(LN2_HI, xc));
    let p = horner(r, &EXP);
    // n is an integer in [-1022, 0]: 2^n is built from its biased exponent.
    let biased = (n + 1023.0 + 4_503_599_627_370_496.0).to_bits() & 0x7FF;
    let v = p * f64::from_bits(biased << 52);
    if x < -708.0 { 0.0 } else { v }
}

/// `(-1)^n / (2n + 1)!` for `n = 0..=8`: `sin(a) / a` in `a^2`.
pub(crate) const SIN: [f64; 9] = [
    1.0,
    -1.0 / 6.0,
    1.0 / 120.0,
    -1.0 / 5040.0,
    1.0 / 362_880.0,
    -1.0 / 39_916_800.0,
    1.0 / 6_227_020_800.0,
    -1.0 / 1_307_674_368_000.0,
    1.0 / 355_687_428_096_000.0,
];
/// `(-1)^n / (2n)!` for `n = 0..=9`: `cos(a)` in `a^2`.
pub(crate) const COS: [f64; 10] = [
    1.0,
    -1.0 / 2.0,
    1.0 / 24.0,
    -1.0 / 720.0,
    1.0 / 40_320.0,
    -1.0 / 3_628_800.0,
    1.0 / 479_001_600.0,
    -1.0 / 87_178_291_200.0,
    1.0 / 20_922_789_888_000.0,
    -1.0 / 6_402_373_705_728_000.0,
];

/// `(sin 2 pi t, cos 2 pi t)` for `t` in `[0, 1]`: `t = q/4 + r`, `|r| <= 1/8`, Taylor series
/// in `a = 2 pi r`, `|a| <= pi/4`, rotated by the quadrant `q`.
#[inline(always)]
pub fn sin_cos_turns1(t: f64) -> (f64, f64) {
    let q = (4.0 * t + MAGIC) - MAGIC;
    let a = q.mul_add(-0.25, t) * std::f64::consts::TAU;
    let a2 = a * a;
    let sa = a * horner(a2, &SIN);
    let ca = horner(a2, &COS);
    // the quadrant q is 0, 1, 2, 3 or 4 (the same as 0)
    let s = if q == 1.0 { ca } else { sa };
    let s = if q == 2.0 { -sa } else { s };
    let s = if q == 3.0 { -ca } else { s };
    let c = if q == 1.0 { -sa } else { ca };
    let c = if q == 2.0 { -ca } else { c };
    let c = if q == 3.0 { sa } else { c };
    (s, c)
}

/// The series of `atanh(t) / t - 1` divided by `t^2`, in `t^2`: `1/3, 1/5, ..., 1/23`.
pub(crate) const ATANH_TAIL: [f64; 11] = [
    1.0 / 3.0,
    1.0 / 5.0,
    1.0 / 7.0,
    1.0 / 9.0,
    1.0 / 11.0,
    1.0 / 13.0,
    1.0 / 15.0,
    1.0 / 17.0,
    1.0 / 19.0,
    1.0 / 21.0,
    1.0 / 23.0,
];

/// `f(u) = 1 - u + u ln u` for `u = |z| / M` in `[0, 1]`, given also `e = (M - |z|) / M`
/// (computed without cancellation by the caller). Near `u = 1`, where `f ~ e^2 / 2`, it is
/// `e^2 - (1 - e) R` with `R = -ln(1 - e) - e = e^2 / (2 - e) + 2 t^3 Q(t^2)`, `t = e / (2 - e)`
/// and `Q` the tail of the `atanh` series: no term cancels. Elsewhere (`u < 0.7`) the formula
/// as written.
#[inline(always)]
fn one_minus_u_plus_u_ln_u(u: f64, e: f64) -> f64 {
    let uc = if u < 1e-300 { 1e-300 } else { u };
    let far = uc.mul_add(ln1(uc), 1.0 - u);
    let r = 1.0 / (2.0 - e);
    let t = e * r;
    let t2 = t * t;
    let q = horner(t2, &ATANH_TAIL);
    let e2 = e * e;
    let big_r = (2.0 * t * t2).mul_add(q, e2 * r);
    let near = (-(1.0 - e)).mul_add(big_r, e2);
    let f = if e <= 0.3 { near } else { far };
    if f > 0.0 { f } else { 0.0 }
}

/// The `ridge-integrated` model's `P(z)` for one `z`.
#[inline(always)]
pub fn ridge_integrated_p1(z: f64, m: f64, inv_m: f64) -> f64 {
    let a = z.abs();
    let f = one_minus_u_plus_u_ln_u(a * inv_m, (m - a) * inv_m);
    let inside = if z > 0.0 {
        (-0.5f64).mul_add(f, 1.0)
    } else {
        0.5 * f
    };
    let outside = if z > 0.0 { 1.0 } else { 0.0 };
    if a >= m { outside } else { inside }
}

/// The `ridge-integrated` model's `ln P(z)`, accurate in both tails: `ln(f / 2)` below 0, and
/// `ln(1 - f/2) = -2 atanh(f / (4 - f))` above (no rounding of `1 - f/2`); `-inf` for
/// `z <= -M`, 0 for `z >= M`.
#[inline(always)]
pub fn ridge_integrated_ln_p1(z: f64, m: f64, inv_m: f64) -> f64 {
    let a = z.abs();
    let f = one_minus_u_plus_u_ln_u(a * inv_m, (m - a) * inv_m);
    let lo = ln1(f) - std::f64::consts::LN_2;
    let s = f / (4.0 - f);
    let hi = -2.0 * s * horner(s * s, &ATANH_LONG);
    let inside = if z > 0.0 { hi } else { lo };
    let outside = if z > 0.0 { 0.0 } else { f64::NEG_INFINITY };
    if a >= m { outside } else { inside }
}

/// `1 / (2n + 1)` for `n = 0..=17`: the `atanh` series for `s^2 <= 1/9`.
const ATANH_LONG: [f64; 18] = [
    1.0,
    1.0 / 3.0,
    1.0 / 5.0,
    1.0 / 7.0,
    1.0 / 9.0,
    1.0 / 11.0,
    1.0 / 13.0,
    1.0 / 15.0,
    1.0 / 17.0,
    1.0 / 19.0,
    1.0 / 21.0,
    1.0 / 23.0,
    1.0 / 25.0,
    1.0 / 27.0,
    1.0 / 29.0,
    1.0 / 31.0,
    1.0 / 33.0,
    1.0 / 35.0,
];

/// The `logistic` model's `P(z) = 1 / (1 + exp(-z / tau))`, lane by lane; `inv_t` is `1 / tau`.
#[inline(always)]
pub fn logistic_p(z: V, inv_t: f64) -> V {
    map(z, |z| {
        let x = z * inv_t;
        let e = exp1(-x.abs());
        let d = 1.0 + e;
        if x >= 0.0 { 1.0 / d } else { e / d }
    })
}

/// The `ridge` model's `P(z) = (z + delta) / (2 delta)` clipped to `[0, 1]`.
#[inline(always)]
pub fn ridge_p(z: V, delta: f64) -> V {
    map(z, |v| ((v + delta) / (2.0 * delta)).clamp(0.0, 1.0))
}

/// The `noiseless` model: 1 above 0, 0 below, `1/2` at 0.
#[inline(always)]
pub fn noiseless_p(z: V) -> V {
    map(z, |z| {
        let p = if z > 0.0 { 1.0 } else { 0.5 };
        if z < 0.0 { 0.0 } else { p }
    })
}

/// Eight xoshiro256++ generators in lock-step, one per lane.
#[derive(Debug, Clone)]
pub struct LaneRng {
    s: Xoshiro8,
}

impl LaneRng {
    /// Seeds the eight generators from `rng`, four 64-bit words each.
    pub fn from_rng<R: Rng + ?Sized>(rng: &mut R) -> Self {
        let mut s = [[0u64; W]; 4];
        for l in 0..W {
            for word in s.iter_mut() {
                word[l] = rng.next_u64();
            }
            if (0..4).all(|i| s[i][l] == 0) {
                s[0][l] = 1; // the one state xoshiro cannot leave
            }
        }
        LaneRng { s }
    }

    /// Eight 64-bit outputs.
    #[inline(always)]
    pub fn next_u64s<B: Backend>(&mut self, b: B) -> [u64; W] {
        b.xoshiro(&mut self.s)
    }

    /// Eight uniform draws in `[0, 1)`, multiples of `2^-52`.
    #[inline(always)]
    pub fn uniform<B: Backend>(&mut self, b: B) -> V {
        b.uniform(&mut self.s)
    }
}

/// Standard Gaussian and uniform draws from a [`LaneRng`], made in batches.
#[derive(Debug, Clone)]
pub struct Normals {
    rng: LaneRng,
    normals: Vec<f64>,
    next_normal: usize,
    uniforms: V,
    next_uniform: usize,
}

/// Box-Muller vectors per refill (each gives 16 draws).
const BATCH: usize = 8;

impl Normals {
    /// A source seeded from `rng`.
    pub fn from_rng<R: Rng + ?Sized>(rng: &mut R) -> Self {
        Normals {
            rng: LaneRng::from_rng(rng),
            normals: vec![0.0; 2 * W * BATCH],
            next_normal: 2 * W * BATCH,
            uniforms: [0.0; W],
            next_uniform: W,
        }
    }

    /// `BATCH` Box-Muller transforms of eight lanes: the cosines fill the first half of the
    /// buffer, the sines the second.
    #[inline(always)]
    fn refill_normals<B: Backend>(&mut self, b: B) {
        const N: usize = W * BATCH;
        let (cos_half, sin_half) = self.normals.split_at_mut(N);
        for i in 0..BATCH {
            let u1 = self.rng.uniform(b);
            let u2 = self.rng.uniform(b);
            let (x, y) = b.box_muller(u1, u2);
            cos_half[W * i..W * (i + 1)].copy_from_slice(&x);
            sin_half[W * i..W * (i + 1)].copy_from_slice(&y);
        }
        self.next_normal = 0;
    }

    /// Fills `out` with standard Gaussian draws.
    #[inline(always)]
    pub fn fill<B: Backend>(&mut self, b: B, out: &mut [f64]) {
        let mut done = 0;
        while done < out.len() {
            if self.next_normal == self.normals.len() {
                self.refill_normals(b);
            }
            let take = (out.len() - done).min(self.normals.len() - self.next_normal);
            out[done..done + take]
                .copy_from_slice(&self.normals[self.next_normal..self.next_normal + take]);
            self.next_normal += take;
            done += take;
        }
    }

    /// One uniform draw in `[0, 1)`.
    #[inline(always)]
    pub fn uniform<B: Backend>(&mut self, b: B) -> f64 {
        if self.next_uniform == W {
            self.uniforms = self.rng.uniform(b);
            self.next_uniform = 0;
        }
        self.next_uniform += 1;
        self.uniforms[self.next_uniform - 1]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::noise::Noise;
    use crate::posterior::backend::Portable;

    fn lanes(xs: &[f64]) -> Vec<f64> {
        xs.to_vec()
    }

    /// Applies a lane function to a list, eight at a time (the last group padded).
    fn apply(xs: &[f64], f: impl Fn(V) -> V) -> Vec<f64> {
        let mut out = Vec::with_capacity(xs.len());
        for chunk in xs.chunks(W) {
            let mut v = [chunk[0]; W];
            v[..chunk.len()].copy_from_slice(chunk);
            out.extend_from_slice(&f(v)[..chunk.len()]);
        }
        out
    }

    fn rel(a: f64, b: f64) -> f64 {
        if a == b {
            0.0
        } else {
            (a - b).abs() / b.abs().max(f64::MIN_POSITIVE)
        }
    }

    #[test]
    fn ln_is_accurate_over_the_whole_range() {
        let mut xs = lanes(&[
            1.0,
            2.0,
            0.5,
            1e-300,
            5e-324,
            1e300,
            f64::MAX,
            0.7,
            1.0 - 1e-16,
        ]);
        let mut x = 1e-310;
        while x < 1e308 {
            xs.push(x);
            x *= 1.37;
        }
        for i in 0..2000 {
            xs.push(0.5 + i as f64 / 1000.0);
        }
        let got = apply(&xs, |v| Portable.ln(v));
        for (&x, &g) in xs.iter().zip(&got) {
            let want = x.ln();
            assert!(
                (g - want).abs() <= 1e-15 * want.abs().max(1e-300) || g == want,
                "ln({x}) = {g}, want {want}"
            );
        }
        let special = Portable.ln([0.0, -1.0, f64::NAN, f64::INFINITY, 1.0, 1.0, 1.0, 1.0]);
        assert_eq!(special[0], f64::NEG_INFINITY);
        assert!(special[1].is_nan() && special[2].is_nan());
        assert_eq!(special[3], f64::INFINITY);
        assert_eq!(special[4], 0.0);
    }

    #[test]
    fn exp_is_accurate_on_the_negative_axis() {
        let xs: Vec<f64> = (0..20_000).map(|i| -(i as f64) * 0.0375).collect();
        let got = apply(&xs, exp);
        for (&x, &g) in xs.iter().zip(&got) {
            let want = x.exp();
            if x >= -708.0 {
                assert!(rel(g, want) < 4e-16, "exp({x}) = {g}, want {want}");
            } else {
                assert_eq!(g, 0.0);
            }
        }
    }

    #[test]
    fn sin_cos_turns_are_accurate() {
        let ts: Vec<f64> = (0..=40_000).map(|i| i as f64 / 40_000.0).collect();
        let s = apply(&ts, |t| Portable.sin_cos_turns(t).0);
        let c = apply(&ts, |t| Portable.sin_cos_turns(t).1);
        for i in 0..ts.len() {
            let a = std::f64::consts::TAU * ts[i];
            assert!((s[i] - a.sin()).abs() < 1e-15, "sin at {}", ts[i]);
            assert!((c[i] - a.cos()).abs() < 1e-15, "cos at {}", ts[i]);
        }
    }

    /// `z` values of every region of a model with threshold `m`, tails included.
    fn zs(m: f64) -> Vec<f64> {
        let mut zs = vec![0.0, m, -m, 2.0 * m, -2.0 * m, 1e-300, -1e-300, 5e-324];
        for k in 1..60 {
            let e = 0.5f64.powi(k);
            zs.extend([m * (1.0 - e), -m * (1.0 - e), m * e, -m * e]);
        }
        for i in 0..4000 {
            zs.push(m * (-1.2 + 2.4 * i as f64 / 4000.0));
        }
        zs
    }

    #[test]
    fn ridge_integrated_p_and_ln_p_match_the_scalar_model_to_1e_14() {
        for m in [0.25, 0.5, 1.0, 0.3, 3.0] {
            let noise = Noise::RidgeIntegrated(m);
            let pow2 = m.log2().fract() == 0.0;
            let z = zs(m);
            let p = apply(&z, |v| Portable.ridge_integrated_p(v, m, 1.0 / m));
            let lp = apply(&z, |v| v.map(|z| ridge_integrated_ln_p1(z, m, 1.0 / m)));
            for i in 0..z.len() {
                // With M a power of two z / M is exact and both sides agree to rounding. Otherwise
                // the scalar model rounds z / M before taking 1 - |z| / M, an error of relative size
                // 1e-16 / (1 - |z| / M) in P below 0 that the lane code avoids.
                let gap = 1.0 - z[i].abs() / m;
                let slack = if pow2 { 0.0 } else { 2e-15 / gap.max(1e-300) };
                let tol = 1e-14 + if z[i] < 0.0 { slack } else { 0.0 };
                let want_p = noise.p(z[i]);
                assert!(
                    rel(p[i], want_p) < tol,
                    "M = {m}: P({}) = {} vs {}",
                    z[i],
                    p[i],
                    want_p
                );
                assert!((0.0..=1.0).contains(&p[i]));
                // Above 0 the scalar ln P rounds P = 1 - f/2 first; compare with ln_1p(-f/2).
                let want_lp = if z[i] > 0.0 && z[i] < m {
                    (-0.5 * crate::noise::one_minus_x_plus_x_ln_x(z[i] / m)).ln_1p()
                } else {
                    noise.ln_p(z[i])
                };
                if want_lp.is_finite() {
                    assert!(
                        (lp[i] - want_lp).abs() <= (1e-14 + slack) * want_lp.abs(),
                        "M = {m}: ln P({}) = {} vs {}",
                        z[i],
                        lp[i],
                        want_lp
                    );
                } else {
                    assert_eq!(lp[i], want_lp, "M = {m}: ln P({})", z[i]);
                }
            }
        }
        // the tail near -M: P = f / 2, f = sum_{j >= 2} e^j / (j (j - 1)) with e = 1 - |z|/M
        for k in [10, 20, 30, 40, 50] {
            let e = 0.5f64.powi(k);
            let f: f64 = (2..30).map(|j| e.powi(j) / (j * (j - 1)) as f64).sum();
            let v = ridge_integrated_ln_p1(-(1.0 - e), 1.0, 1.0);
            assert!((v - (f / 2.0).ln()).abs() < 1e-14 * v.abs(), "e = {e}: {v}");
            let p = Portable.ridge_integrated_p([-(1.0 - e); W], 1.0, 1.0)[0];
            assert!(rel(p, f / 2.0) < 1e-14, "e = {e}: {p}");
        }
    }

    #[test]
    fn the_other_models_match_the_scalar_ones() {
        let mut z = zs(0.1);
        z.extend([-50.0, 50.0, -30.0, -36.0, -37.0]);
        for noise in [
            Noise::Logistic(0.05),
            Noise::Logistic(1.0),
            Noise::Ridge(0.1),
            Noise::Noiseless,
        ] {
            let p = apply(&z, |v| match noise {
                Noise::Logistic(t) => logistic_p(v, 1.0 / t),
                Noise::Ridge(d) => ridge_p(v, d),
                _ => noiseless_p(v),
            });
            for i in 0..z.len() {
                let want = noise.p(z[i]);
                let tol = if matches!(noise, Noise::Ridge(_)) {
                    1e-15
                } else {
                    2e-15
                };
                assert!(
                    rel(p[i], want) < tol || (want < 1e-300 && p[i] < 1e-300),
                    "{noise}: P({}) = {} vs {}",
                    z[i],
                    p[i],
                    want
                );
            }
        }
    }

    #[test]
    fn normals_have_the_moments_of_a_standard_gaussian() {
        let mut rng = crate::rng::stream(5, &[]);
        let mut src = Normals::from_rng(&mut rng);
        let n = 400_000;
        let mut g = vec![0.0; n];
        src.fill(Portable, &mut g);
        let mean = g.iter().sum::<f64>() / n as f64;
        let var = g.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        let kurt = g.iter().map(|x| (x - mean).powi(4)).sum::<f64>() / n as f64 / (var * var);
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.01, "variance {var}");
        assert!((kurt - 3.0).abs() < 0.05, "kurtosis {kurt}");
        // tail mass beyond 3 sigma: 0.0027
        let tail = g.iter().filter(|x| x.abs() > 3.0).count() as f64 / n as f64;
        assert!((tail - 0.0027).abs() < 0.0005, "tail {tail}");
        let u: Vec<f64> = (0..100_000).map(|_| src.uniform(Portable)).collect();
        assert!(u.iter().all(|x| (0.0..1.0).contains(x)));
        assert!((u.iter().sum::<f64>() / 1e5 - 0.5).abs() < 0.005);
    }

    #[test]
    fn dispatched_and_plain_code_agree_bit_for_bit() {
        let z = zs(0.25);
        let plain = apply(&z, |v| Portable.ridge_integrated_p(v, 0.25, 4.0));
        let fast = dispatch(Closure(|| {
            apply(&z, |v| Portable.ridge_integrated_p(v, 0.25, 4.0))
        }));
        assert_eq!(plain, fast);
        let mut a = Normals::from_rng(&mut crate::rng::stream(1, &[]));
        let mut b = a.clone();
        let mut ga = vec![0.0; 1000];
        let mut gb = vec![0.0; 1000];
        a.fill(Portable, &mut ga);
        dispatch(Closure(|| b.fill(Portable, &mut gb)));
        assert_eq!(ga, gb);
        #[cfg(target_arch = "x86_64")]
        if let Some(fast) = super::super::backend::Avx2::detect() {
            let mut c = Normals::from_rng(&mut crate::rng::stream(1, &[]));
            let mut gc = vec![0.0; 1000];
            c.fill(fast, &mut gc);
            assert_eq!(ga, gc);
        }
    }
}
