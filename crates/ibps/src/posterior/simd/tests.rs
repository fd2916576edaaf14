//! The SIMD leaf's tests: the lane functions against the library's and the noise models'
//! references, and the AVX2 backend against the portable one, bit for bit.

use super::models::LaneP;
use super::scalar::exp1;
use super::*;
use crate::noise::Noise;
use crate::rng::stream;
use rand::RngExt;

/// A job that runs a closure under [`dispatch`], with the portable backend (a closure's body is
/// not always inlined, so it may run without vector instructions; the result is the same).
struct Closure<F>(F);

impl<R, F: FnOnce() -> R> Job for Closure<F> {
    type Output = R;
    #[inline(always)]
    fn run<B: Backend>(self, _: B) -> R {
        (self.0)()
    }
}

fn same(a: F8, b: F8, what: &str, x: F8) {
    for l in 0..8 {
        assert!(
            a[l].to_bits() == b[l].to_bits() || (a[l].is_nan() && b[l].is_nan()),
            "{what}({}): {} vs {}",
            x[l],
            a[l],
            b[l]
        );
    }
}

/// Inputs over the whole range the sampler meets, and the edges.
fn inputs() -> Vec<F8> {
    let mut rng = stream(5, &[]);
    let mut out = vec![
        [
            0.0,
            -0.0,
            f64::INFINITY,
            f64::NAN,
            f64::MIN_POSITIVE,
            5e-324,
            1e-310,
            -1.0,
        ],
        [
            1.0,
            2.0,
            std::f64::consts::SQRT_2,
            std::f64::consts::FRAC_1_SQRT_2,
            0.25,
            -0.25,
            0.2499999999999,
            -0.2500000001,
        ],
        [0.3; 8],
        [-0.3; 8],
    ];
    for _ in 0..20_000 {
        let mut x = [0.0; 8];
        for v in &mut x {
            *v = match rng.random_range(0..4) {
                0 => rng.random::<f64>(),
                1 => rng.random::<f64>() * 2.0 - 1.0,
                2 => (rng.random::<f64>() - 0.5) * 0.6,
                _ => 10f64.powf(rng.random::<f64>() * 40.0 - 30.0),
            };
        }
        out.push(x);
    }
    out
}

#[cfg(target_arch = "x86_64")]
#[test]
fn the_avx2_functions_equal_the_portable_ones_bit_for_bit() {
    let Some(fast) = Avx2::detect() else {
        eprintln!("this processor has no AVX2: nothing to compare");
        return;
    };
    {
        for x in inputs() {
            let pos = x.map(f64::abs);
            same(fast.ln(pos), Portable.ln(pos), "ln", pos);
            same(fast.ln(x), Portable.ln(x), "ln", x);
            let t = x.map(|v| v.abs().fract());
            let (a, b) = (fast.sin_cos_turns(t), Portable.sin_cos_turns(t));
            same(a.0, b.0, "sin", t);
            same(a.1, b.1, "cos", t);
            for (m, inv_m) in [(0.25, 4.0), (0.8, 1.25), (1.0 / 3.0, 3.0)] {
                same(
                    fast.ridge_integrated_p(x, m, inv_m),
                    Portable.ridge_integrated_p(x, m, inv_m),
                    "P",
                    x,
                );
            }
            let c = x.map(|v| v * 0.5);
            let (a, b) = (fast.box_muller(t, c), Portable.box_muller(t, c));
            same(a.0, b.0, "box-muller x", t);
            same(a.1, b.1, "box-muller y", t);
            same(fast.fma(x, t, c), Portable.fma(x, t, c), "fma", x);
            same(
                fast.fma_splat(0.3, x, c),
                Portable.fma_splat(0.3, x, c),
                "fma",
                x,
            );
        }
        let mut a: Xoshiro8 = [
            [1, 2, 3, 4, 5, 6, 7, 8],
            [9, 10, 11, 12, 13, 14, 15, 16],
            [17, 18, 19, 20, 21, 22, 23, 24],
            [25, 26, 27, 28, 29, 30, 31, 32],
        ];
        let mut b = a;
        for _ in 0..10_000 {
            assert_eq!(fast.xoshiro(&mut a), Portable.xoshiro(&mut b));
            let (x, y) = (fast.uniform(&mut a), Portable.uniform(&mut b));
            assert_eq!(x.map(f64::to_bits), y.map(f64::to_bits));
        }
        assert_eq!(a, b);
    }
}

#[test]
fn the_portable_xoshiro_is_xoshiro256_plus_plus() {
    // rand_xoshiro's generator from the same four words gives the same outputs
    use rand::{Rng, SeedableRng};
    let words = [0x0123_4567_89ab_cdef_u64, 42, 7, 0xdead_beef];
    let mut seed = [0u8; 32];
    for (i, w) in words.iter().enumerate() {
        seed[8 * i..8 * i + 8].copy_from_slice(&w.to_le_bytes());
    }
    let mut reference = rand_xoshiro::Xoshiro256PlusPlus::from_seed(seed);
    let mut s: Xoshiro8 = [[words[0]; 8], [words[1]; 8], [words[2]; 8], [words[3]; 8]];
    for _ in 0..100 {
        let out = Portable.xoshiro(&mut s);
        let expected = reference.next_u64();
        assert_eq!(out, [expected; 8]);
    }
}

fn lanes(xs: &[f64]) -> Vec<f64> {
    xs.to_vec()
}

/// Applies a lane function to a list, eight at a time (the last group padded).
fn apply(xs: &[f64], f: impl Fn(F8) -> F8) -> Vec<f64> {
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
    let got = apply(&xs, |v| v.map(exp1));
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
fn ridge_integrated_p_matches_the_scalar_model_to_1e_14() {
    for m in [0.25, 0.5, 1.0, 0.3, 3.0] {
        let noise = Noise::RidgeIntegrated(m);
        let pow2 = m.log2().fract() == 0.0;
        let z = zs(m);
        let p = apply(&z, |v| Portable.ridge_integrated_p(v, m, 1.0 / m));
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
        }
    }
    // the tail near -M: P = f / 2, f = sum_{j >= 2} e^j / (j (j - 1)) with e = 1 - |z|/M
    for k in [10, 20, 30, 40, 50] {
        let e = 0.5f64.powi(k);
        let f: f64 = (2..30).map(|j| e.powi(j) / (j * (j - 1)) as f64).sum();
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
        Noise::Gaussian(0.1),
    ] {
        let lane = LaneP::new(&noise);
        let p = apply(&z, |v| lane.p(Portable, v));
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
    if let Some(fast) = Avx2::detect() {
        let mut c = Normals::from_rng(&mut crate::rng::stream(1, &[]));
        let mut gc = vec![0.0; 1000];
        c.fill(fast, &mut gc);
        assert_eq!(ga, gc);
    }
}
