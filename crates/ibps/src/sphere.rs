//! Small vector helpers for utilities on the unit sphere `S^{D-1}`.

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::error::{Error, Result};

/// `<a, b>`.
#[inline]
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    // Four accumulators let the compiler keep several FMAs in flight.
    let mut acc = [0.0f64; 4];
    let (ca, ra) = a.as_chunks::<4>();
    let (cb, rb) = b.as_chunks::<4>();
    for (x, y) in ca.iter().zip(cb) {
        for k in 0..4 {
            acc[k] += x[k] * y[k];
        }
    }
    let tail: f64 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// Euclidean norm.
pub fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

/// Checks that `w` has length `dim`, is finite and non-zero, and returns it normalised to unit length.
///
/// # Errors
/// [`Error::Dimension`] or [`Error::Invalid`] (naming `what`).
pub fn unit(w: &[f64], dim: usize, what: &'static str) -> Result<Vec<f64>> {
    if w.len() != dim {
        return Err(Error::Dimension {
            what,
            got: w.len(),
            expected: dim,
        });
    }
    if let Some(i) = w.iter().position(|x| !x.is_finite()) {
        return Err(Error::invalid(
            format!("{what}[{i}]"),
            format!("{} is not finite", w[i]),
        ));
    }
    let n = norm(w);
    if n == 0.0 || !n.is_finite() {
        return Err(Error::invalid(what, "a utility must be a non-zero vector"));
    }
    Ok(w.iter().map(|x| x / n).collect())
}

/// A point uniform on the unit sphere of `R^dim` (a normalised standard Gaussian vector), written into `out`.
pub fn sample_uniform<R: Rng + ?Sized>(rng: &mut R, out: &mut [f64]) {
    loop {
        out.iter_mut().for_each(|x| *x = StandardNormal.sample(rng));
        let n = norm(out);
        if n > 1e-300 {
            out.iter_mut().for_each(|x| *x /= n);
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dot_matches_naive_for_all_tails() {
        for n in 0..11 {
            let a: Vec<f64> = (0..n).map(|i| i as f64 + 0.5).collect();
            let b: Vec<f64> = (0..n).map(|i| 2.0 - i as f64).collect();
            let naive: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
            assert!((dot(&a, &b) - naive).abs() < 1e-12);
        }
    }

    #[test]
    fn uniform_points_have_unit_norm_and_zero_mean() {
        let mut rng = crate::rng::stream(1, &[]);
        let mut mean = [0.0; 3];
        let mut p = [0.0; 3];
        for _ in 0..20_000 {
            sample_uniform(&mut rng, &mut p);
            assert!((norm(&p) - 1.0).abs() < 1e-12);
            mean.iter_mut()
                .zip(&p)
                .for_each(|(m, x)| *m += x / 20_000.0);
        }
        assert!(norm(&mean) < 0.02, "{mean:?}");
    }
}
