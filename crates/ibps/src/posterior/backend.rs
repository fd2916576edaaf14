//! The hot functions of the lane sampler on eight lanes, in two implementations with the same
//! results bit for bit:
//!
//! - [`Portable`]: lane by lane, with the scalar functions of [`super::lanes`] (`ln1`,
//!   `sin_cos_turns1`, `ridge_integrated_p1`, one xoshiro256++ step per lane); any processor.
//! - [`Avx2`] (x86-64 with AVX2 and FMA, detected at run time): the same operations written with
//!   explicit 256-bit vector instructions through `pulp`'s safe `V3` token, two registers of four
//!   lanes side by side (two independent dependency chains, so that the long polynomial chains of
//!   the logarithm and the sine overlap). The compiler does not vectorise the portable code
//!   reliably (a logarithm's bit manipulation and its selects stay scalar), so the sampler's speed
//!   rests on this one.
//!
//! Both perform the same correctly rounded IEEE operations in the same order (`+ - * /`, `sqrt`,
//! fused multiply-add, exact bit operations, exact negation), so a run gives the same numbers on
//! every processor. The tests compare them bit for bit.

use super::lanes::{self, ATANH, ATANH_TAIL, COS, LN2_HI, LN2_LO, MAGIC, SIN};

/// Eight lanes of `f64`.
pub type F8 = [f64; 8];

/// Eight xoshiro256++ generators side by side: `s[word][lane]`.
pub type Xoshiro8 = [[u64; 8]; 4];

/// The operations the lane sampler needs on eight lanes.
pub trait Backend: Copy {
    /// Natural logarithm ([`lanes::ln1`]).
    fn ln(self, x: F8) -> F8;
    /// `(sin 2 pi t, cos 2 pi t)` ([`lanes::sin_cos_turns1`]).
    fn sin_cos_turns(self, t: F8) -> (F8, F8);
    /// The `ridge-integrated` model's `P(z)` ([`lanes::ridge_integrated_p1`]).
    fn ridge_integrated_p(self, z: F8, m: f64, inv_m: f64) -> F8;
    /// One step of eight xoshiro256++ generators: their eight outputs.
    fn xoshiro(self, s: &mut Xoshiro8) -> [u64; 8];
    /// Eight uniform draws in `[0, 1)`, multiples of `2^-52`, from one step of the generators.
    #[inline(always)]
    fn uniform(self, s: &mut Xoshiro8) -> F8 {
        let bits = self.xoshiro(s);
        let mut o = [0.0; 8];
        for l in 0..8 {
            o[l] = f64::from_bits((bits[l] >> 12) | 0x3FF0_0000_0000_0000) - 1.0;
        }
        o
    }
    /// The Box-Muller transform of `u1` in `[0, 1)` and `u2` in `[0, 1)`:
    /// `rho = sqrt(-2 ln(1 - u1))`, returns `(rho cos 2 pi u2, rho sin 2 pi u2)`.
    #[inline(always)]
    fn box_muller(self, u1: F8, u2: F8) -> (F8, F8) {
        let mut one_minus = [0.0; 8];
        for l in 0..8 {
            one_minus[l] = 1.0 - u1[l];
        }
        let lnv = self.ln(one_minus);
        let (s, c) = self.sin_cos_turns(u2);
        let mut x = [0.0; 8];
        let mut y = [0.0; 8];
        for l in 0..8 {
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
}

/// Work written once for every [`Backend`].
pub trait BackendJob {
    /// What the work returns.
    type Output;
    /// Does the work; must be `#[inline(always)]` (and so must what it calls in its loops) for
    /// the vector instructions to inline.
    fn run<B: Backend>(self, be: B) -> Self::Output;
}

/// Runs `job` with the AVX2 backend when the processor has it, else with the portable one
/// compiled for the widest instruction set there is (the same results either way).
pub fn run_fastest<J: BackendJob>(job: J) -> J::Output {
    #[cfg(target_arch = "x86_64")]
    if let Some(fast) = Avx2::detect() {
        return fast.run_job(job);
    }
    lanes::dispatch(OnPortable(job))
}

struct OnPortable<J>(J);

impl<J: BackendJob> lanes::Job for OnPortable<J> {
    type Output = J::Output;
    #[inline(always)]
    fn run(self) -> J::Output {
        self.0.run(Portable)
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
pub struct Portable;

impl Backend for Portable {
    #[inline(always)]
    fn ln(self, x: F8) -> F8 {
        x.map(lanes::ln1)
    }
    #[inline(always)]
    fn sin_cos_turns(self, t: F8) -> (F8, F8) {
        let mut s = [0.0; 8];
        let mut c = [0.0; 8];
        for l in 0..8 {
            (s[l], c[l]) = lanes::sin_cos_turns1(t[l]);
        }
        (s, c)
    }
    #[inline(always)]
    fn ridge_integrated_p(self, z: F8, m: f64, inv_m: f64) -> F8 {
        z.map(|z| lanes::ridge_integrated_p1(z, m, inv_m))
    }
    #[inline(always)]
    fn xoshiro(self, s: &mut Xoshiro8) -> [u64; 8] {
        let [s0, s1, s2, s3] = s;
        let mut out = [0; 8];
        for l in 0..8 {
            out[l] = xoshiro1([&mut s0[l], &mut s1[l], &mut s2[l], &mut s3[l]]);
        }
        out
    }
    #[inline(always)]
    fn fma(self, a: F8, b: F8, c: F8) -> F8 {
        let mut o = [0.0; 8];
        for l in 0..8 {
            o[l] = a[l].mul_add(b[l], c[l]);
        }
        o
    }
    #[inline(always)]
    fn fma_splat(self, a: f64, b: F8, c: F8) -> F8 {
        let mut o = [0.0; 8];
        for l in 0..8 {
            o[l] = a.mul_add(b[l], c[l]);
        }
        o
    }
}

#[cfg(target_arch = "x86_64")]
pub use x86::Avx2;

#[cfg(target_arch = "x86_64")]
mod x86 {
    use pulp::x86::V3;
    use pulp::{cast, f64x4, m64x4, u64x4};

    use super::{
        ATANH, ATANH_TAIL, Backend, BackendJob, COS, F8, LN2_HI, LN2_LO, MAGIC, SIN, Xoshiro8,
    };

    /// Eight lanes as two registers.
    type D = [f64x4; 2];
    type U = [u64x4; 2];
    type M = [m64x4; 2];

    /// The AVX2 + FMA implementation (a `pulp` token proves the instructions are available).
    #[derive(Debug, Clone, Copy)]
    pub struct Avx2(V3);

    /// Whether every lane of a mask is set.
    #[inline(always)]
    fn all(m: M) -> bool {
        let a: [u64; 4] = cast(m[0]);
        let b: [u64; 4] = cast(m[1]);
        (a[0] & a[1] & a[2] & a[3] & b[0] & b[1] & b[2] & b[3]) != 0
    }

    /// Whether some lane of a mask is set.
    #[inline(always)]
    fn any(m: M) -> bool {
        let a: [u64; 4] = cast(m[0]);
        let b: [u64; 4] = cast(m[1]);
        (a[0] | a[1] | a[2] | a[3] | b[0] | b[1] | b[2] | b[3]) != 0
    }

    #[inline(always)]
    fn load(x: F8) -> D {
        cast(x)
    }

    #[inline(always)]
    fn store(x: D) -> F8 {
        cast(x)
    }

    /// One operation on both registers, the first then the second (two independent chains).
    macro_rules! both {
        ($s:expr, $op:ident, $($a:expr),+) => {{
            let s = $s;
            [s.$op($($a[0]),+), s.$op($($a[1]),+)]
        }};
    }

    impl Avx2 {
        /// The implementation, when this processor has AVX2 and FMA.
        pub fn detect() -> Option<Self> {
            V3::try_new().map(Avx2)
        }

        /// Runs `job` compiled with AVX2 and FMA enabled, so that the instructions inline.
        #[inline(always)]
        pub fn run_job<J: BackendJob>(self, job: J) -> J::Output {
            struct Op<J>(J, Avx2);
            impl<J: BackendJob> pulp::WithSimd for Op<J> {
                type Output = J::Output;
                #[inline(always)]
                fn with_simd<S: pulp::Simd>(self, _: S) -> J::Output {
                    self.0.run(self.1)
                }
            }
            pulp::Simd::vectorize(self.0, Op(job, self))
        }

        #[inline(always)]
        fn k(self, x: f64) -> D {
            let v = self.0.splat_f64x4(x);
            [v, v]
        }
        #[inline(always)]
        fn ku(self, x: u64) -> U {
            let v = self.0.splat_u64x4(x);
            [v, v]
        }
        #[inline(always)]
        fn add(self, a: D, b: D) -> D {
            both!(self.0, add_f64x4, a, b)
        }
        #[inline(always)]
        fn sub(self, a: D, b: D) -> D {
            both!(self.0, sub_f64x4, a, b)
        }
        #[inline(always)]
        fn mul(self, a: D, b: D) -> D {
            both!(self.0, mul_f64x4, a, b)
        }
        #[inline(always)]
        fn div(self, a: D, b: D) -> D {
            both!(self.0, div_f64x4, a, b)
        }
        #[inline(always)]
        fn fmadd(self, a: D, b: D, c: D) -> D {
            both!(self.0, mul_add_f64x4, a, b, c)
        }
        #[inline(always)]
        fn lt(self, a: D, b: D) -> M {
            both!(self.0, cmp_lt_f64x4, a, b)
        }
        #[inline(always)]
        fn le(self, a: D, b: D) -> M {
            both!(self.0, cmp_le_f64x4, a, b)
        }
        #[inline(always)]
        fn gt(self, a: D, b: D) -> M {
            both!(self.0, cmp_gt_f64x4, a, b)
        }
        #[inline(always)]
        fn ge(self, a: D, b: D) -> M {
            both!(self.0, cmp_ge_f64x4, a, b)
        }
        #[inline(always)]
        fn eq(self, a: D, b: D) -> M {
            both!(self.0, cmp_eq_f64x4, a, b)
        }
        #[inline(always)]
        fn and_m(self, a: M, b: M) -> M {
            both!(self.0, and_m64x4, a, b)
        }
        #[inline(always)]
        fn not_m(self, a: M) -> M {
            both!(self.0, not_m64x4, a)
        }
        #[inline(always)]
        fn sel(self, m: M, a: D, b: D) -> D {
            both!(self.0, select_f64x4, m, a, b)
        }
        #[inline(always)]
        fn abs(self, a: D) -> D {
            both!(self.0, abs_f64x4, a)
        }
        #[inline(always)]
        fn bits(self, a: D) -> U {
            [cast(a[0]), cast(a[1])]
        }
        #[inline(always)]
        fn float(self, a: U) -> D {
            [cast(a[0]), cast(a[1])]
        }
        #[inline(always)]
        fn or_u(self, a: U, b: U) -> U {
            both!(self.0, or_u64x4, a, b)
        }
        #[inline(always)]
        fn and_u(self, a: U, b: U) -> U {
            both!(self.0, and_u64x4, a, b)
        }
        #[inline(always)]
        fn xor_u(self, a: U, b: U) -> U {
            both!(self.0, xor_u64x4, a, b)
        }
        #[inline(always)]
        fn add_u(self, a: U, b: U) -> U {
            both!(self.0, wrapping_add_u64x4, a, b)
        }
        #[inline(always)]
        fn shr<const N: i32>(self, a: U) -> U {
            let s = self.0;
            [s.shr_const_u64x4::<N>(a[0]), s.shr_const_u64x4::<N>(a[1])]
        }
        #[inline(always)]
        fn shl<const N: i32>(self, a: U) -> U {
            let s = self.0;
            [s.shl_const_u64x4::<N>(a[0]), s.shl_const_u64x4::<N>(a[1])]
        }
        /// Exact negation (the sign bit flipped).
        #[inline(always)]
        fn neg(self, x: D) -> D {
            self.float(self.xor_u(self.bits(x), self.ku(0x8000_0000_0000_0000)))
        }
        #[inline(always)]
        fn horner(self, x: D, c: &[f64]) -> D {
            let mut acc = self.k(c[c.len() - 1]);
            for &k in c[..c.len() - 1].iter().rev() {
                acc = self.fmadd(acc, x, self.k(k));
            }
            acc
        }
        #[inline(always)]
        fn rotl<const L: i32, const R: i32>(self, x: U) -> U {
            self.or_u(self.shl::<L>(x), self.shr::<R>(x))
        }

        /// [`super::lanes::ln1`] on eight lanes.
        #[inline(always)]
        fn ln8(self, x: D) -> D {
            let tiny = self.lt(x, self.k(f64::MIN_POSITIVE));
            let xs = self.sel(tiny, self.mul(x, self.k(18_014_398_509_481_984.0)), x);
            let bits = self.bits(xs);
            let e = self.float(self.or_u(self.ku(0x4330_0000_0000_0000), self.shr::<52>(bits)));
            let e = self.sub(e, self.k(4_503_599_627_370_496.0));
            let mant = self.float(self.or_u(
                self.and_u(bits, self.ku(0x000F_FFFF_FFFF_FFFF)),
                self.ku(0x3FF0_0000_0000_0000),
            ));
            let big = self.gt(mant, self.k(std::f64::consts::SQRT_2));
            let m = self.sel(big, self.mul(mant, self.k(0.5)), mant);
            let k = self.sub(
                self.sub(e, self.sel(big, self.k(1022.0), self.k(1023.0))),
                self.sel(tiny, self.k(54.0), self.k(0.0)),
            );
            let sv = self.div(self.sub(m, self.k(1.0)), self.add(m, self.k(1.0)));
            let p = self.horner(self.mul(sv, sv), &ATANH);
            let two_s_p = self.mul(self.mul(self.k(2.0), sv), p);
            let r = self.add(
                self.fmadd(k, self.k(LN2_LO), two_s_p),
                self.mul(k, self.k(LN2_HI)),
            );
            let r = self.sel(self.eq(x, self.k(f64::INFINITY)), x, r);
            let r = self.sel(self.gt(x, self.k(0.0)), r, self.k(f64::NAN));
            self.sel(self.eq(x, self.k(0.0)), self.k(f64::NEG_INFINITY), r)
        }
    }

    impl Backend for Avx2 {
        #[inline(always)]
        fn ln(self, x: F8) -> F8 {
            store(self.ln8(load(x)))
        }

        #[inline(always)]
        fn sin_cos_turns(self, t: F8) -> (F8, F8) {
            let t = load(t);
            let q = self.sub(
                self.add(self.mul(self.k(4.0), t), self.k(MAGIC)),
                self.k(MAGIC),
            );
            let a = self.mul(
                self.fmadd(q, self.k(-0.25), t),
                self.k(std::f64::consts::TAU),
            );
            let a2 = self.mul(a, a);
            let sa = self.mul(a, self.horner(a2, &SIN));
            let ca = self.horner(a2, &COS);
            let (q1, q2, q3) = (
                self.eq(q, self.k(1.0)),
                self.eq(q, self.k(2.0)),
                self.eq(q, self.k(3.0)),
            );
            let sn = self.sel(q1, ca, sa);
            let sn = self.sel(q2, self.neg(sa), sn);
            let sn = self.sel(q3, self.neg(ca), sn);
            let cs = self.sel(q1, self.neg(sa), ca);
            let cs = self.sel(q2, self.neg(ca), cs);
            let cs = self.sel(q3, sa, cs);
            (store(sn), store(cs))
        }

        #[inline(always)]
        fn ridge_integrated_p(self, z: F8, m: f64, inv_m: f64) -> F8 {
            let z = load(z);
            let a = self.abs(z);
            let pos = self.gt(z, self.k(0.0));
            let outside = self.sel(pos, self.k(1.0), self.k(0.0));
            let out = self.ge(a, self.k(m));
            if all(out) {
                return store(outside);
            }
            let u = self.mul(a, self.k(inv_m));
            let e = self.mul(self.sub(self.k(m), a), self.k(inv_m));
            // f(u) = 1 - u + u ln u (lanes::one_minus_u_plus_u_ln_u): the series near u = 1,
            // the formula elsewhere; a branch no lane needs is not computed.
            let is_near = self.le(e, self.k(0.3));
            let need_near = self.and_m(is_near, self.not_m(out));
            let need_far = self.and_m(self.not_m(is_near), self.not_m(out));
            let far = if any(need_far) {
                let uc = self.sel(self.lt(u, self.k(1e-300)), self.k(1e-300), u);
                self.fmadd(uc, self.ln8(uc), self.sub(self.k(1.0), u))
            } else {
                self.k(0.0)
            };
            let near = if any(need_near) {
                let r = self.div(self.k(1.0), self.sub(self.k(2.0), e));
                let t = self.mul(e, r);
                let t2 = self.mul(t, t);
                let q = self.horner(t2, &ATANH_TAIL);
                let e2 = self.mul(e, e);
                let big_r = self.fmadd(self.mul(self.mul(self.k(2.0), t), t2), q, self.mul(e2, r));
                self.fmadd(self.neg(self.sub(self.k(1.0), e)), big_r, e2)
            } else {
                self.k(0.0)
            };
            let f = self.sel(is_near, near, far);
            let f = self.sel(self.gt(f, self.k(0.0)), f, self.k(0.0));
            let inside = self.sel(
                pos,
                self.fmadd(self.k(-0.5), f, self.k(1.0)),
                self.mul(self.k(0.5), f),
            );
            store(self.sel(out, outside, inside))
        }

        #[inline(always)]
        fn uniform(self, st: &mut Xoshiro8) -> F8 {
            let bits: U = cast(self.xoshiro(st));
            let f = self.float(self.or_u(self.shr::<12>(bits), self.ku(0x3FF0_0000_0000_0000)));
            store(self.sub(f, self.k(1.0)))
        }

        #[inline(always)]
        fn box_muller(self, u1: F8, u2: F8) -> (F8, F8) {
            let lnv = self.ln8(self.sub(self.k(1.0), load(u1)));
            let rho = both!(self.0, sqrt_f64x4, self.mul(self.k(-2.0), lnv));
            let (s, c) = self.sin_cos_turns(u2);
            (store(self.mul(rho, load(c))), store(self.mul(rho, load(s))))
        }

        #[inline(always)]
        fn xoshiro(self, st: &mut Xoshiro8) -> [u64; 8] {
            let [s0, s1, s2, s3] = (*st).map(cast::<[u64; 8], U>);
            let out = self.add_u(self.rotl::<23, 41>(self.add_u(s0, s3)), s0);
            let t = self.shl::<17>(s1);
            let s2 = self.xor_u(s2, s0);
            let s3 = self.xor_u(s3, s1);
            let s1 = self.xor_u(s1, s2);
            let s0 = self.xor_u(s0, s3);
            let s2 = self.xor_u(s2, t);
            let s3 = self.rotl::<45, 19>(s3);
            *st = [s0, s1, s2, s3].map(cast::<U, [u64; 8]>);
            cast(out)
        }

        #[inline(always)]
        fn fma(self, a: F8, b: F8, c: F8) -> F8 {
            store(self.fmadd(load(a), load(b), load(c)))
        }

        #[inline(always)]
        fn fma_splat(self, a: f64, b: F8, c: F8) -> F8 {
            store(self.fmadd(self.k(a), load(b), load(c)))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::stream;
    use rand::RngExt;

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
}
