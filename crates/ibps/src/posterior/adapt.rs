//! The adaptation phase of `proposal = "adaptive"` (docs/algorithm.md §3): a leaf that the
//! scalar chain ([`super::mcmc`]), the joint chain and the vectorised chain all use.

/// Steps of each chain's adaptation phase with `proposal = adaptive` (not kept, not counted in
/// `thin * n_c`).
pub const ADAPT_STEPS: usize = 2_000;

/// The acceptance rate the adaptation aims at (the optimum of a random walk in many dimensions,
/// Roberts, Gelman and Gilks 1997).
pub const TARGET_ACCEPTANCE: f64 = 0.234;

/// The range of the adapted scale `s`: never larger than the paper's proposal, whose radii already
/// reach across the sphere.
pub const SCALE_RANGE: [f64; 2] = [1e-4, 1.0];

/// The adaptation phase: runs `steps` steps of a chain, calling `step(s)` with the current scale
/// `s` (which must make one Metropolis step with the radius `s d` and return whether it accepted),
/// and returns the frozen scale. From `ln s = 0`, after step `t` (1-based)
/// `ln s += t^-0.6 (accepted - TARGET_ACCEPTANCE)`, clamped to [`SCALE_RANGE`]; the frozen scale
/// is `exp` of the mean of `ln s` over the second half of the steps (1 when `steps` is 0). It
/// draws nothing itself, so the result is a deterministic function of the chain's generator.
#[inline(always)]
pub(crate) fn adapt_scale(steps: usize, mut step: impl FnMut(f64) -> bool) -> f64 {
    let [lo, hi] = SCALE_RANGE.map(f64::ln);
    let mut ln_s = 0.0_f64;
    let mut sum = 0.0;
    let mut count = 0usize;
    for t in 1..=steps {
        let accepted = f64::from(u8::from(step(ln_s.exp())));
        ln_s = (ln_s + (t as f64).powf(-0.6) * (accepted - TARGET_ACCEPTANCE)).clamp(lo, hi);
        if 2 * t > steps {
            sum += ln_s;
            count += 1;
        }
    }
    if count == 0 {
        1.0
    } else {
        (sum / count as f64).exp()
    }
}
