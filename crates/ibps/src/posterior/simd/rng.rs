//! Random numbers on eight lanes: [`LaneRng`], eight xoshiro256++ generators side by side,
//! seeded from one chain's stream, and [`Normals`], which turns them into standard Gaussian draws
//! by the Box-Muller transform, eight pairs at a time.

use rand::Rng;

use super::{Backend, F8, W, Xoshiro8};

/// Eight xoshiro256++ generators in lock-step, one per lane.
#[derive(Debug, Clone)]
struct LaneRng {
    s: Xoshiro8,
}

impl LaneRng {
    /// Seeds the eight generators from `rng`, four 64-bit words each.
    fn from_rng<R: Rng + ?Sized>(rng: &mut R) -> Self {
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

    /// Eight uniform draws in `[0, 1)`, multiples of `2^-52`.
    #[inline(always)]
    fn uniform<B: Backend>(&mut self, b: B) -> F8 {
        b.uniform(&mut self.s)
    }
}

/// Standard Gaussian and uniform draws from a [`LaneRng`], made in batches.
#[derive(Debug, Clone)]
pub(crate) struct Normals {
    rng: LaneRng,
    normals: Vec<f64>,
    next_normal: usize,
    uniforms: F8,
    next_uniform: usize,
}

/// Box-Muller vectors per refill (each gives 16 draws).
const BATCH: usize = 8;

impl Normals {
    /// A source seeded from `rng`.
    pub(crate) fn from_rng<R: Rng + ?Sized>(rng: &mut R) -> Self {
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
    pub(crate) fn fill<B: Backend>(&mut self, b: B, out: &mut [f64]) {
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
    pub(crate) fn uniform<B: Backend>(&mut self, b: B) -> f64 {
        if self.next_uniform == W {
            self.uniforms = self.rng.uniform(b);
            self.next_uniform = 0;
        }
        self.next_uniform += 1;
        self.uniforms[self.next_uniform - 1]
    }
}
