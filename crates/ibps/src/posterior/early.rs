//! Early rejection: the one accumulator every scalar sampler scores a proposal with
//! (docs/algorithm.md §3).
//!
//! A proposal is kept when its log-likelihood reaches a level known before it is scored (the
//! Metropolis threshold `ln p(w) + ln U`, or a slice's `ln y`). Every factor of the likelihood is
//! a probability, at most 1, so the running total only falls: the proposal is dismissed as soon as
//! it drops below the level. The total is kept as a product of probabilities while the level is
//! above [`LN_FLOOR`] (one logarithm per proposal instead of one per judgment), as a sum of
//! logarithms below. The judgment that dismissed a proposal moves one place to the front of the
//! order in which judgments are scored (a transpose heuristic), so most dismissals cost one or two
//! factors.

/// Below this level the likelihood is summed in logarithms, above it multiplied.
pub const LN_FLOOR: f64 = -700.0;

/// The log-likelihood `sum_j ln p(j)`, or `None` as soon as it is certain to fall below `level`.
/// `p(j)` and `ln_p(j)` are judgment `j`'s factor and its logarithm; `order` is the order in which
/// judgments are scored, updated by the transpose heuristic.
#[inline(always)]
pub fn above(
    order: &mut [usize],
    level: f64,
    p: impl Fn(usize) -> f64,
    ln_p: impl Fn(usize) -> f64,
) -> Option<f64> {
    let dismissed = |order: &mut [usize], k: usize| {
        if k > 0 {
            order.swap(k, k - 1);
        }
        None
    };
    let total = if level > LN_FLOOR {
        let bound = level.exp();
        let mut prod = 1.0;
        for (k, &j) in order.iter().enumerate() {
            prod *= p(j);
            if prod < bound {
                return dismissed(order, k);
            }
        }
        // the one logarithm, for a proposal that is kept (or all but kept)
        prod.ln()
    } else {
        let mut total = 0.0;
        for (k, &j) in order.iter().enumerate() {
            total += ln_p(j);
            if total < level {
                return dismissed(order, k);
            }
        }
        total
    };
    (total >= level).then_some(total)
}
