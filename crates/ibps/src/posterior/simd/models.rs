//! The noise models' `P(z)` on eight lanes, for the vectorised chain: SIMD kernels of the
//! formulas whose reference is [`crate::noise::Noise::p`] (the tests compare them with it).
//!
//! - [`ridge_integrated_p1`]: the paper's `P(z)` with relative error below `1e-14` for every `z`,
//!   including the lower tail near `z = -M` where `P` vanishes like `(1 - |z|/M)^2 / 4`; the
//!   backends run it on eight lanes ([`Backend::ridge_integrated_p`]).
//! - [`logistic_p`], [`ridge_p`], [`noiseless_p`]: the other models with a lane version.
//! - [`LaneP`]: a noise model's lane function, picked once per chain; `gaussian` (whose `erfc` is
//!   not vectorised) runs the scalar model lane by lane.

use super::scalar::{exp1, horner, ln1};
use super::{Backend, F8, W};
use crate::noise::Noise;

/// `f` lane by lane.
#[inline(always)]
pub(crate) fn map(a: F8, f: impl Fn(f64) -> f64) -> F8 {
    let mut o = [0.0; W];
    for l in 0..W {
        o[l] = f(a[l]);
    }
    o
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
pub(crate) fn ridge_integrated_p1(z: f64, m: f64, inv_m: f64) -> f64 {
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

/// The `logistic` model's `P(z) = 1 / (1 + exp(-z / tau))`, lane by lane; `inv_t` is `1 / tau`.
#[inline(always)]
pub(crate) fn logistic_p(z: F8, inv_t: f64) -> F8 {
    map(z, |z| {
        let x = z * inv_t;
        let e = exp1(-x.abs());
        let d = 1.0 + e;
        if x >= 0.0 { 1.0 / d } else { e / d }
    })
}

/// The `ridge` model's `P(z) = (z + delta) / (2 delta)` clipped to `[0, 1]`.
#[inline(always)]
pub(crate) fn ridge_p(z: F8, delta: f64) -> F8 {
    map(z, |v| ((v + delta) / (2.0 * delta)).clamp(0.0, 1.0))
}

/// The `noiseless` model: 1 above 0, 0 below, `1/2` at 0.
#[inline(always)]
pub(crate) fn noiseless_p(z: F8) -> F8 {
    map(z, |z| {
        let p = if z > 0.0 { 1.0 } else { 0.5 };
        if z < 0.0 { 0.0 } else { p }
    })
}

/// A noise model's `P(z)` on eight lanes, picked once per chain: vectorised for
/// `ridge-integrated` (by the backend), `ridge`, `logistic` and `noiseless`; the scalar
/// [`Noise::p`] lane by lane for `gaussian` (whose `erfc` is not vectorised).
#[derive(Debug, Clone, Copy)]
pub(crate) enum LaneP {
    /// [`Backend::ridge_integrated_p`] with `M` and `1 / M`.
    RidgeIntegrated { m: f64, inv_m: f64 },
    /// [`ridge_p`] with `delta`.
    Ridge(f64),
    /// [`logistic_p`] with `1 / tau`.
    Logistic { inv_t: f64 },
    /// [`noiseless_p`].
    Noiseless,
    /// The model's own [`Noise::p`], lane by lane.
    Scalar(Noise),
}

impl LaneP {
    /// The lane function of `noise`.
    pub(crate) fn new(noise: &Noise) -> Self {
        match *noise {
            Noise::RidgeIntegrated(m) => LaneP::RidgeIntegrated { m, inv_m: 1.0 / m },
            Noise::Ridge(d) => LaneP::Ridge(d),
            Noise::Logistic(t) => LaneP::Logistic { inv_t: 1.0 / t },
            Noise::Noiseless => LaneP::Noiseless,
            other @ Noise::Gaussian(_) => LaneP::Scalar(other),
        }
    }

    /// `P(z)` for the eight lanes.
    #[inline(always)]
    pub(crate) fn p<B: Backend>(&self, be: B, z: F8) -> F8 {
        match *self {
            LaneP::RidgeIntegrated { m, inv_m } => be.ridge_integrated_p(z, m, inv_m),
            LaneP::Ridge(d) => ridge_p(z, d),
            LaneP::Logistic { inv_t } => logistic_p(z, inv_t),
            LaneP::Noiseless => noiseless_p(z),
            LaneP::Scalar(noise) => map(z, |v| noise.p(v)),
        }
    }
}
