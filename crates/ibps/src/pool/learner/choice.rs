//! The choice of the best of several candidates shown together, over a pool
//! (docs/algorithm.md §11): the set greedy on its set `EUS` among the candidates query iteration
//! finds, the choice told as its pairwise tells.

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::PoolLearner;
use crate::criteria::Scorer;
use crate::error::{Error, Result};
use crate::expert::Choice;
use crate::pool::Pool;
use crate::pool::select::{PoolSelection, select_pool_avoiding};
use crate::posterior::{Posterior, UpdateReport};
use crate::select::{SelectOptions, Strategy, avoided, check_choice, equivalent};
use rand::RngExt;

/// The outcome of [`select_pool_set`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoolSetSelection {
    /// The candidates to show, in order (at most `K`, at least one).
    pub indices: Vec<usize>,
    /// The set `EUS` of the first `k + 1` members, for each `k`.
    pub set_eus: Vec<f64>,
    /// The selection of the first member.
    pub first: PoolSelection,
}

/// Up to `k` candidates to show together: the first is [`select_pool_avoiding`]'s choice (with
/// the same random numbers), each further one the candidate that raises the set `EUS` most
/// among those query iteration found, then (when fewer than `k - 1` are left) the argmaxes of
/// `restarts` more particles drawn by weight, and when those run out too, the candidates of the
/// whole pool; none [`equivalent`] to another or to one of `avoid` (docs/algorithm.md §11). The
/// set has fewer than `k` members only when the pool has fewer usable candidates.
///
/// # Errors
/// [`Error::Config`] for `k` out of range; the errors of [`select_pool_avoiding`].
#[allow(clippy::too_many_arguments)]
pub fn select_pool_set<R: Rng + ?Sized>(
    strategy: Strategy,
    pool: &Pool,
    post: &Posterior,
    u_best: &[f64],
    opts: &SelectOptions,
    avoid: &[Vec<f64>],
    k: usize,
    rng: &mut R,
) -> Result<PoolSetSelection> {
    check_choice(k)?;
    let first = select_pool_avoiding(strategy, pool, post, u_best, opts, avoid, rng)?;
    let scorer = Scorer::new(post, u_best);
    let mut top = scorer.best_utilities().to_vec();
    scorer.raise(&mut top, &scorer.utilities(pool.row(first.index)));
    let mut out = PoolSetSelection {
        indices: vec![first.index],
        set_eus: vec![scorer.expect(&top)],
        first,
    };
    if k == 1 {
        return Ok(out);
    }
    let usable = |c: usize, members: &[usize], found: &[usize]| {
        let u = pool.row(c);
        !avoided(u, avoid)
            && !members
                .iter()
                .chain(found)
                .any(|&m| equivalent(u, pool.row(m)))
    };
    let mut found: Vec<usize> = Vec::new();
    for c in &out.first.candidates {
        if usable(c.index, &out.indices, &found) {
            found.push(c.index);
        }
    }
    if found.len() < k - 1 {
        let ws: Vec<Vec<f64>> = (0..opts.restarts)
            .map(|_| post.point(post.sample_index(rng)).to_vec())
            .collect();
        let refs: Vec<&[f64]> = ws.iter().map(Vec::as_slice).collect();
        for c in pool.argmax_many(&refs)? {
            if usable(c, &out.indices, &found) {
                found.push(c);
            }
        }
    }
    let utilities: Vec<Vec<f64>> = found
        .iter()
        .map(|&c| scorer.utilities(pool.row(c)))
        .collect();
    let mut taken = vec![false; found.len()];
    while out.indices.len() < k {
        let best = (0..found.len())
            .filter(|&i| !taken[i])
            .map(|i| (i, scorer.expect_raised(&top, &utilities[i])))
            .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)));
        if let Some((i, eus)) = best {
            taken[i] = true;
            scorer.raise(&mut top, &utilities[i]);
            out.indices.push(found[i]);
            out.set_eus.push(eus);
            continue;
        }
        // Nothing left that query iteration or the argmaxes found: the candidate of the whole
        // pool that raises the set EUS most (one pass over the pool, the lowest index among
        // ties), as `select_pool_avoiding` falls back on the whole pool.
        let mut best: Option<(usize, f64, Vec<f64>)> = None;
        for c in 0..pool.len() {
            if !usable(c, &out.indices, &[]) {
                continue;
            }
            let b = scorer.utilities(pool.row(c));
            let eus = scorer.expect_raised(&top, &b);
            if best.as_ref().is_none_or(|(_, e, _)| eus > *e) {
                best = Some((c, eus, b));
            }
        }
        let Some((c, eus, b)) = best else {
            break;
        };
        scorer.raise(&mut top, &b);
        out.indices.push(c);
        out.set_eus.push(eus);
    }
    Ok(out)
}

impl PoolLearner {
    /// The candidates to show together for a choice of the best of them and the best so far:
    /// before the first demonstration, [`PoolLearner::ask`]'s uniform draw alone (told alone,
    /// with no verdict); then those of [`select_pool_set`], at most `k`. Changes nothing; `k = 1`
    /// gives `[ask()]`.
    ///
    /// # Errors
    /// [`Error::Config`] for `k` out of range; the errors of [`select_pool_set`].
    pub fn ask_set(&self, k: usize) -> Result<Vec<usize>> {
        check_choice(k)?;
        let Some(u_best) = self.u_best() else {
            return Ok(vec![self.step_stream().random_range(0..self.pool.len())]);
        };
        Ok(select_pool_set(
            self.settings.strategy,
            &self.pool,
            self.posterior(),
            u_best,
            &self.settings.select,
            &self.dead_ends(),
            k,
            &mut self.step_stream(),
        )?
        .indices)
    }

    /// Records that the candidates `indices` were shown together and the choice among them and
    /// the best so far, as the pairwise tells of [`Choice::tells`] (each one demonstration, in
    /// that order). All or nothing: on an error the learner is unchanged.
    ///
    /// # Errors
    /// [`Error::Invalid`] naming `indices[j]` for an index that is not a candidate;
    /// [`Error::Config`] for too many ([`check_choice`]); the errors of
    /// [`crate::belief::Belief::tell_choice`].
    pub fn tell_choice(
        &mut self,
        indices: &[usize],
        choice: Choice,
    ) -> Result<Vec<Option<UpdateReport>>> {
        check_choice(indices.len())?;
        let us = indices
            .iter()
            .enumerate()
            .map(|(j, &c)| {
                self.pool.get(c).map(<[f64]>::to_vec).ok_or_else(|| {
                    Error::invalid(
                        format!("indices[{j}]"),
                        format!("{c} is not a candidate (the pool has {})", self.pool.len()),
                    )
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let tells = choice.tells(indices.len())?;
        let reports = self.belief.tell_choice(&us, choice)?;
        self.shown
            .extend(tells.into_iter().map(|(j, _)| Some(indices[j])));
        Ok(reports)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::expert::{Expert, Shown, SimulatedExpert, Verdict};
    use crate::learner::Settings;
    use crate::noise::Noise;
    use crate::rng::stream;

    fn pool() -> Pool {
        let rows: Vec<Vec<f64>> = (0..40)
            .map(|i| {
                let t = i as f64 * 0.157;
                vec![t.cos(), t.sin(), 0.1 * (i % 3) as f64]
            })
            .collect();
        Pool::new(&rows).unwrap()
    }

    fn settings() -> Settings {
        let mut s = Settings::default();
        s.posterior.particles = 500;
        s.select.restarts = 10;
        s.select.no_dead_ends = true;
        s
    }

    #[test]
    fn a_pool_choice_is_a_greedy_distinct_set_told_as_its_pairwise_tells() {
        let w_star = [0.3, 0.9, 0.1];
        let mut learner = PoolLearner::new(pool(), settings(), 4).unwrap();
        let first = learner.ask_set(3).unwrap();
        assert_eq!(first, vec![learner.ask().unwrap()]);
        learner.tell(first[0], None).unwrap();
        let mut expert = SimulatedExpert::new(&w_star, Noise::Noiseless, stream(1, &[])).unwrap();
        for _ in 0..4 {
            assert_eq!(learner.ask_set(1).unwrap(), vec![learner.ask().unwrap()]);
            let set = learner.ask_set(3).unwrap();
            assert_eq!(set, learner.ask_set(3).unwrap(), "asking changes nothing");
            assert_eq!(set.len(), 3);
            for (i, &a) in set.iter().enumerate() {
                for &b in &set[i + 1..] {
                    assert!(!equivalent(learner.pool().row(a), learner.pool().row(b)));
                }
            }
            let shown: Vec<Shown<'_>> = set
                .iter()
                .map(|&c| Shown {
                    states: &[],
                    u: learner.pool().row(c),
                })
                .collect();
            let best = Shown {
                states: &[],
                u: learner.u_best().unwrap(),
            };
            let choice = expert.choose(&shown, best);
            let n = learner.n_demonstrations();
            learner.tell_choice(&set, choice).unwrap();
            assert_eq!(learner.n_demonstrations(), n + 3);
            if let Choice::New(j) = choice {
                assert_eq!(learner.best_shown(), Some(set[j]));
                assert_eq!(learner.belief().archive().verdicts[n - 1], Verdict::Better);
            }
        }
        // replaying the history gives the same learner
        let again = PoolLearner::replay(
            learner.pool().clone(),
            *learner.settings(),
            learner.seed(),
            &learner.history(),
        )
        .unwrap();
        assert_eq!(again.ask_set(3).unwrap(), learner.ask_set(3).unwrap());
        assert_eq!(again.posterior_mean(), learner.posterior_mean());
        // bad indices or choices change nothing
        let n = learner.n_demonstrations();
        assert!(learner.tell_choice(&[0, 999], Choice::Kept).is_err());
        assert!(learner.tell_choice(&[0, 1], Choice::New(2)).is_err());
        assert!(learner.ask_set(0).is_err());
        assert_eq!(learner.n_demonstrations(), n);
    }
}
