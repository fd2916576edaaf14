//! The exact argmax of `<w, u_c>` over a pool, for many `w` at once.
//!
//! Query iteration asks, at each of its levels, for the best candidate of up to `R` utilities
//! (one per restart). Candidate by candidate that is `R` passes over the pool, each reading
//! `N x D` numbers from memory; here it is one blocked matrix product `W U^T` that reads the pool
//! once per level:
//!
//! - the candidates are stored in blocks of [`BLOCK`] (8), feature-major inside a block
//!   (`block[j][k]` = feature `j` of the block's candidate `k`), so the 8 utilities of a block are
//!   8 independent running sums the compiler keeps in vector registers;
//! - the pool is walked in chunks that stay in the processor's cache while every `w` passes over
//!   them, two `w` at a time (16 sums in registers).
//!
//! **Exact.** Each utility is the same sequence of floating-point operations as the plain loop
//! [`utility`] (`acc += w[j] * u[j]` for `j = 0 .. D`, separate multiply and add), so the values
//! are bit-identical to it on every processor, and the argmax (the lowest index among equal
//! values) is the brute-force argmax. Nothing is approximated or pruned: with `w` anywhere on the
//! sphere no candidate dominates another, and only those off the pool's convex hull could be
//! dropped, which takes a linear program per candidate; the blocked product is fast enough
//! without it (BENCHMARKS.md).

/// Candidates per block.
pub const BLOCK: usize = 8;
/// Numbers of the pool one chunk holds (32 KiB of `f64`): the chunk stays in the level-1 or
/// level-2 cache while every `w` of the batch passes over it.
const CHUNK_NUMBERS: usize = 4_096;

/// `<w, u>` as the argmax computes it: `acc += w[j] * u[j]` in order, from 0.
#[inline]
pub fn utility(w: &[f64], u: &[f64]) -> f64 {
    let mut acc = 0.0;
    for (a, b) in w.iter().zip(u) {
        acc += a * b;
    }
    acc
}

/// The pool's features in blocks of [`BLOCK`] candidates, feature-major inside each block; the
/// last block is padded with zeros (the padding never wins).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Blocks {
    dim: usize,
    n: usize,
    data: Vec<f64>,
}

impl Blocks {
    /// The blocked copy of `N x D` row-major features.
    pub fn new(features: &[f64], dim: usize) -> Blocks {
        let n = features.len().checked_div(dim).unwrap_or(0);
        let n_blocks = n.div_ceil(BLOCK);
        let mut data = vec![0.0; n_blocks * BLOCK * dim];
        for (c, row) in features.chunks_exact(dim).enumerate() {
            let (b, k) = (c / BLOCK, c % BLOCK);
            let block = &mut data[b * BLOCK * dim..(b + 1) * BLOCK * dim];
            for (j, &x) in row.iter().enumerate() {
                block[j * BLOCK + k] = x;
            }
        }
        Blocks { dim, n, data }
    }

    /// For each `w` (of length `D`), the candidate of highest utility, the lowest index among
    /// ties.
    pub fn argmax_many(&self, ws: &[&[f64]]) -> Vec<usize> {
        let mut best: Vec<(f64, usize)> = vec![(f64::NEG_INFINITY, 0); ws.len()];
        if self.n == 0 {
            return vec![0; ws.len()];
        }
        let block_len = BLOCK * self.dim;
        let blocks_per_chunk = (CHUNK_NUMBERS / block_len).max(1);
        for (ci, chunk) in self.data.chunks(blocks_per_chunk * block_len).enumerate() {
            let first_block = ci * blocks_per_chunk;
            let mut q = 0;
            while q + 2 <= ws.len() {
                let (b0, b1) = best.split_at_mut(q + 1);
                self.pair(
                    chunk,
                    first_block,
                    [ws[q], ws[q + 1]],
                    [&mut b0[q], &mut b1[0]],
                );
                q += 2;
            }
            if q < ws.len() {
                self.single(chunk, first_block, ws[q], &mut best[q]);
            }
        }
        best.into_iter().map(|(_, c)| c).collect()
    }

    /// Two `w` over one chunk.
    #[inline]
    fn pair(
        &self,
        chunk: &[f64],
        first_block: usize,
        ws: [&[f64]; 2],
        best: [&mut (f64, usize); 2],
    ) {
        let dim = self.dim;
        let (w0, w1) = (&ws[0][..dim], &ws[1][..dim]);
        let [best0, best1] = best;
        for (bi, block) in chunk.chunks_exact(BLOCK * dim).enumerate() {
            let mut a0 = [0.0f64; BLOCK];
            let mut a1 = [0.0f64; BLOCK];
            for (j, x) in block.chunks_exact(BLOCK).enumerate() {
                let (v0, v1) = (w0[j], w1[j]);
                for k in 0..BLOCK {
                    a0[k] += v0 * x[k];
                    a1[k] += v1 * x[k];
                }
            }
            let c0 = (first_block + bi) * BLOCK;
            let valid = BLOCK.min(self.n - c0);
            keep(&a0[..valid], c0, best0);
            keep(&a1[..valid], c0, best1);
        }
    }

    /// One `w` over one chunk.
    #[inline]
    fn single(&self, chunk: &[f64], first_block: usize, w: &[f64], best: &mut (f64, usize)) {
        let dim = self.dim;
        let w = &w[..dim];
        for (bi, block) in chunk.chunks_exact(BLOCK * dim).enumerate() {
            let mut a = [0.0f64; BLOCK];
            for (j, x) in block.chunks_exact(BLOCK).enumerate() {
                let v = w[j];
                for k in 0..BLOCK {
                    a[k] += v * x[k];
                }
            }
            let c0 = (first_block + bi) * BLOCK;
            let valid = BLOCK.min(self.n - c0);
            keep(&a[..valid], c0, best);
        }
    }
}

/// Keeps the first strictly larger utility of a block.
#[inline]
fn keep(values: &[f64], c0: usize, best: &mut (f64, usize)) {
    for (k, &v) in values.iter().enumerate() {
        if v > best.0 {
            *best = (v, c0 + k);
        }
    }
}
