//! Choosing several demonstrations to show together, for a choice of the best among them and
//! the best so far (docs/algorithm.md §11).
//!
//! The set is built greedily on its set `EUS`, `E_w[max(<w, u_best>, <w, u_1>, ..., <w, u_K>)]`
//! (the idea of q-EUBO): the first member is the policy [`select_avoiding`] chooses (with the
//! same random numbers, so a set of one is the pairwise selection); each further member is the
//! candidate whose `u_bar` raises the set `EUS` most. The candidates are those query iteration
//! found, and, when fewer than `K - 1` remain once the members, the behaviours to avoid and
//! their equivalents are set aside, the optimal policies of `restarts` more particles drawn by
//! weight. The set has fewer than `K` members when even these give no more distinct behaviours.

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::{SelectOptions, Selection, Strategy, avoided, equivalent, select_avoiding};
use crate::criteria::Scorer;
use crate::error::{Error, Result};
use crate::mdp::{Mdp, Policy, expected_features, policy_iteration};
use crate::posterior::Posterior;

/// The most demonstrations a choice shows at once.
pub const MAX_CHOICE: usize = 8;

/// The outcome of [`select_set`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SetSelection {
    /// The policies to demonstrate, in the order to show them (at most `K`, at least one).
    pub policies: Vec<Policy>,
    /// Their expected feature vectors `u_bar`.
    pub u_bars: Vec<Vec<f64>>,
    /// The set `EUS` of the first `k + 1` members at `u_bar`, for each `k`.
    pub set_eus: Vec<f64>,
    /// The selection of the first member.
    pub first: Selection,
    /// Policy Iteration solves run for the further members.
    pub solves: usize,
}

/// Checks the number of demonstrations a choice shows.
///
/// # Errors
/// [`Error::Config`] naming `choose` unless `1 <= k <= MAX_CHOICE`.
pub fn check_choice(k: usize) -> Result<()> {
    if (1..=MAX_CHOICE).contains(&k) {
        Ok(())
    } else {
        Err(Error::Config {
            name: "choose",
            message: format!("shows 1 to {MAX_CHOICE} demonstrations at once, not {k}"),
        })
    }
}

/// Chooses up to `k` policies to show together (module docs): greedy on the set `EUS`, the
/// first member [`select_avoiding`]'s choice, no member [`equivalent`] to another or to one of
/// `avoid`.
///
/// # Errors
/// [`Error::Config`] for `k` out of range ([`check_choice`]); the errors of [`select_avoiding`].
#[allow(clippy::too_many_arguments)]
pub fn select_set<R: Rng + ?Sized>(
    strategy: Strategy,
    mdp: &Mdp,
    post: &Posterior,
    u_best: &[f64],
    opts: &SelectOptions,
    avoid: &[Vec<f64>],
    k: usize,
    rng: &mut R,
) -> Result<SetSelection> {
    check_choice(k)?;
    let first = select_avoiding(strategy, mdp, post, u_best, opts, avoid, rng)?;
    let u_of = |p: &Policy| expected_features(mdp, p, opts.gamma, opts.horizon, opts.normalize);
    let u_first = first
        .candidates
        .iter()
        .find(|c| c.policy == first.policy)
        .map(|c| c.u_bar.clone())
        .unwrap_or_else(|| u_of(&first.policy));
    let scorer = Scorer::new(post, u_best);
    let mut top = scorer.best_utilities().to_vec();
    scorer.raise(&mut top, &scorer.utilities(&u_first));
    let mut out = SetSelection {
        policies: vec![first.policy.clone()],
        u_bars: vec![u_first],
        set_eus: vec![scorer.expect(&top)],
        first,
        solves: 0,
    };
    if k == 1 {
        return Ok(out);
    }
    let usable = |u: &[f64], members: &[Vec<f64>]| {
        !avoided(u, avoid) && !members.iter().any(|m| equivalent(u, m))
    };
    // The candidates of query iteration, then (when too few) the optimal policies of more
    // particles.
    let mut pool: Vec<(Policy, Vec<f64>)> = Vec::new();
    for c in &out.first.candidates {
        if usable(&c.u_bar, &out.u_bars) && !pool.iter().any(|(_, u)| equivalent(u, &c.u_bar)) {
            pool.push((c.policy.clone(), c.u_bar.clone()));
        }
    }
    if pool.len() < k - 1 {
        for _ in 0..opts.restarts {
            let w = post.point(post.sample_index(rng));
            let policy = policy_iteration(mdp, &mdp.reward(w)?, &opts.pi())?;
            out.solves += 1;
            let u_bar = u_of(&policy);
            if usable(&u_bar, &out.u_bars) && !pool.iter().any(|(_, u)| equivalent(u, &u_bar)) {
                pool.push((policy, u_bar));
            }
        }
    }
    let utilities: Vec<Vec<f64>> = pool.iter().map(|(_, u)| scorer.utilities(u)).collect();
    let mut taken = vec![false; pool.len()];
    while out.policies.len() < k {
        let best = (0..pool.len())
            .filter(|&i| !taken[i] && usable(&pool[i].1, &out.u_bars))
            .map(|i| (i, scorer.expect_raised(&top, &utilities[i])))
            .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)));
        let Some((i, eus)) = best else {
            break;
        };
        taken[i] = true;
        scorer.raise(&mut top, &utilities[i]);
        out.policies.push(pool[i].0.clone());
        out.u_bars.push(pool[i].1.clone());
        out.set_eus.push(eus);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::noise::Noise;

    #[test]
    fn the_set_eus_is_the_expected_maximum_and_grows_with_the_set() {
        // three particles on the circle, weights 1/2, 1/4, 1/4
        let pts = vec![1.0, 0.0, 0.0, 1.0, -0.6, 0.8];
        let post = Posterior::from_points(
            2,
            pts,
            vec![0.5f64.ln(), 0.25f64.ln(), 0.25f64.ln()],
            Noise::Noiseless,
        )
        .unwrap();
        let best = [0.5, 0.5];
        let scorer = Scorer::new(&post, &best);
        let (a, b) = ([1.0, 0.0], [0.0, 1.0]);
        // utilities of best: .5, .5, .1; of a: 1, 0, -.6; of b: 0, 1, .8
        let one = 0.5 * 1.0 + 0.25 * 0.5 + 0.25 * 0.1;
        let two = 0.5 * 1.0 + 0.25 * 1.0 + 0.25 * 0.8;
        assert!((scorer.eus_set(&[&a]) - one).abs() < 1e-12);
        assert!((scorer.eus_set(&[&a]) - scorer.eus_nl(&a)).abs() < 1e-12);
        assert!((scorer.eus_set(&[&a, &b]) - two).abs() < 1e-12);
        assert!((scorer.eus_set(&[&b, &a]) - two).abs() < 1e-12);
        assert!((scorer.eus_set(&[]) - (0.5 * 0.5 + 0.25 * 0.5 + 0.25 * 0.1)).abs() < 1e-12);
    }

    #[test]
    fn a_choice_of_none_or_too_many_is_refused() {
        assert!(check_choice(0).is_err());
        assert!(check_choice(MAX_CHOICE + 1).is_err());
        assert!(check_choice(3).is_ok());
    }
}
