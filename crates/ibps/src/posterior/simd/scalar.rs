//! The scalar reference functions of the SIMD leaf: replacements for library calls that do not
//! vectorise, each written for one value and without branches, so that a loop over them
//! vectorises and the [`Portable`](super::Portable) backend runs them lane by lane; the
//! [`Avx2`](super::Avx2) backend computes the same operations in the same order.
//!
//! - [`ln1`]: relative error below `1e-15` on every positive normal or subnormal number; `-inf`
//!   at 0.
//! - [`exp1`]: relative error below `4e-16` on `[-708, 0]`; 0 below `-708`.
//! - [`sin_cos_turns1`]: `sin` and `cos` of `2 pi t` with absolute error below `1e-15`.

/// A polynomial `c[0] + c[1] x + ...` by Horner's rule with fused steps.
#[inline(always)]
pub(crate) fn horner(x: f64, c: &[f64]) -> f64 {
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
pub(crate) fn ln1(x: f64) -> f64 {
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

/// `exp x` for `x <= 0`: `2^n exp(r)`, `|r| <= ln 2 / 2`, the Taylor series to `r^13`; 0 below
/// `-708` (where the result would be subnormal).
#[inline(always)]
pub(crate) fn exp1(x: f64) -> f64 {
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
pub(crate) fn sin_cos_turns1(t: f64) -> (f64, f64) {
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
