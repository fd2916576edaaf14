//! The vectorised importance update (`sampler = "lanes"`): `ln P(<w_i, d>)` added to every
//! particle's log-weight and the weights renormalised, eight particles at a time.

use super::lanes::{self, W};
use crate::noise::Noise;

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
