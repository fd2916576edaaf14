//! The AVX2 + FMA backend (x86-64, detected at run time): the operations of [`Backend`] with
//! explicit 256-bit instructions through `pulp`'s safe `V3` token, two registers of four lanes
//! side by side, bit for bit the portable backend's results.

use core::arch::x86_64::__m256d;
use pulp::x86::V3;
use pulp::{cast, f64x4, m64x4, u64x4};

use super::models::ATANH_TAIL;
use super::scalar::{ATANH, COS, LN2_HI, LN2_LO, MAGIC, SIN};
use super::{Backend, F8, Job, Xoshiro8};

/// Eight lanes as two registers.
type D = [f64x4; 2];
type U = [u64x4; 2];
type M = [m64x4; 2];

/// The AVX2 + FMA implementation (a `pulp` token proves the instructions are available).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Avx2(V3);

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

/// Four lanes of a row as one register.
#[inline(always)]
fn load4(x: &[f64; 4]) -> __m256d {
    pulp::cast(*x)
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
    pub(crate) fn detect() -> Option<Self> {
        V3::try_new().map(Avx2)
    }

    /// Runs `job` compiled with AVX2 and FMA enabled, so that the instructions inline.
    #[inline(always)]
    pub(crate) fn run_job<J: Job>(self, job: J) -> J::Output {
        struct Op<J>(J, Avx2);
        impl<J: Job> pulp::WithSimd for Op<J> {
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

    /// [`super::scalar::ln1`] on eight lanes.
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
        // f(u) = 1 - u + u ln u (models::one_minus_u_plus_u_ln_u): the series near u = 1,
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

    /// The margins of the first `4 * (z.len() / 4)` rows, four rows at a time; returns how many
    /// it computed. Lane `k` of row `i`'s accumulator is [`crate::sphere::dot`]'s `acc[k]`: the same
    /// products and sums in the same order, then `(acc[0] + acc[1]) + (acc[2] + acc[3])` for four
    /// rows at once by a horizontal add and a swap of halves, then the scalar tail.
    #[inline(always)]
    fn margins_head(self, rows: &[f64], dim: usize, d: &[f64], z: &mut [f64]) -> usize {
        let avx = self.0.avx;
        let (dc, d_rest) = d.as_chunks::<4>();
        let (z4, _) = z.as_chunks_mut::<4>();
        for (q, zq) in z4.iter_mut().enumerate() {
            let block = &rows[4 * q * dim..4 * (q + 1) * dim];
            let (r0, rest) = block.split_at(dim);
            let (r1, rest) = rest.split_at(dim);
            let (r2, r3) = rest.split_at(dim);
            let rs = [r0, r1, r2, r3];
            let chunks = rs.map(|r| r.as_chunks::<4>().0);
            let zero: __m256d = pulp::cast([0.0f64; 4]);
            let mut acc = [zero; 4];
            for (c, dv) in dc.iter().enumerate() {
                let dv = load4(dv);
                for i in 0..4 {
                    let x = load4(&chunks[i][c]);
                    acc[i] = avx._mm256_add_pd(acc[i], avx._mm256_mul_pd(x, dv));
                }
            }
            let h01 = avx._mm256_hadd_pd(acc[0], acc[1]);
            let h23 = avx._mm256_hadd_pd(acc[2], acc[3]);
            let lo = avx._mm256_permute2f128_pd::<0x20>(h01, h23);
            let hi = avx._mm256_permute2f128_pd::<0x31>(h01, h23);
            let s: [f64; 4] = pulp::cast(avx._mm256_add_pd(lo, hi));
            for i in 0..4 {
                let tail: f64 = rs[i][4 * dc.len()..]
                    .iter()
                    .zip(d_rest)
                    .map(|(x, y)| x * y)
                    .sum();
                zq[i] = s[i] + tail;
            }
        }
        4 * z4.len()
    }
}
