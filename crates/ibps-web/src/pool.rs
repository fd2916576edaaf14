//! Pool sessions as the API shows them: a candidate ([`Candidate`]), the one to show next
//! ([`PoolNext`]), what the learner believes ([`PoolBelief`]), candidates appended by a robot
//! ([`Candidates`]) and the memory a pool session takes ([`pool_bytes`]).
//!
//! A pool session runs an [`ibps::PoolLearner`]: the server proposes a candidate of the pool
//! (its index, id, media and features), the expert judges it against the best so far, and the
//! learner's answer is the candidate of highest posterior expected utility. Its next candidate is
//! a pure function of the seed, the judgments and the pool, so a session rebuilt from its rows and
//! its appended candidates shows the identical next candidate.

use std::time::Instant;

use ibps::pool::{Media, Pool};
use ibps::{PoolLearner, Settings};
use serde::{Deserialize, Serialize};

use crate::error::{AppError, AppResult};
use crate::render::now_ms;

/// One candidate of a pool, as shown.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Candidate {
    /// Its index in the pool (stable: candidates are appended, never removed).
    pub index: usize,
    /// Its id, when the pool names its candidates.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub id: Option<String>,
    /// What to show of it (a URL of a clip or image, or 2-D positions), when the pool has media.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub media: Option<Media>,
    /// Its features `u`.
    pub features: Vec<f64>,
}

impl Candidate {
    /// Candidate `index` of `pool`.
    ///
    /// # Errors
    /// [`AppError::Invalid`] naming `candidate` when `index` is not a candidate.
    pub fn of(pool: &Pool, index: usize) -> AppResult<Candidate> {
        let features = pool.get(index).ok_or_else(|| {
            AppError::Invalid(format!(
                "`candidate` = {index} is not a candidate: the pool has {} (indices 0 to {})",
                pool.len(),
                pool.len() - 1
            ))
        })?;
        Ok(Candidate {
            index,
            id: pool.ids().map(|ids| ids[index].clone()),
            media: pool.media().map(|m| m[index].clone()),
            features: features.to_vec(),
        })
    }
}

/// The candidate a pool session waits a verdict on.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PoolNext {
    /// Its index in the session (the `step` to post with the verdict).
    pub step: usize,
    /// The candidate to show: the first is drawn uniformly from the pool, the others chosen by
    /// the learner's strategy (EUS by default).
    pub candidate: Candidate,
    /// Whether a verdict is expected (false for the first demonstration).
    pub needs_verdict: bool,
    /// When it was first computed, milliseconds since the Unix epoch.
    pub shown_ms: i64,
    /// Time the learner spent choosing it, in milliseconds.
    pub select_ms: f64,
}

/// The candidate `learner` asks about next.
///
/// # Errors
/// [`AppError::Internal`] if the learner fails to choose.
pub fn render_pool_next(learner: &PoolLearner) -> AppResult<PoolNext> {
    let step = learner.n_demonstrations();
    let clock = Instant::now();
    let index = learner.ask().map_err(AppError::internal)?;
    let select_ms = clock.elapsed().as_secs_f64() * 1e3;
    Ok(PoolNext {
        step,
        candidate: Candidate::of(learner.pool(), index)?,
        needs_verdict: step > 0,
        shown_ms: now_ms(),
        select_ms,
    })
}

/// The candidates a pool session shows together for a choice of the best (docs/algorithm.md
/// §11).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PoolNextSet {
    /// The step of the first of them (the `step` to post with the choice).
    pub step: usize,
    /// How many were asked for; `candidates` has fewer when the pool has fewer worth showing.
    pub k: usize,
    /// The candidates to show, in order (the `choice` that names one best is its place here).
    pub candidates: Vec<Candidate>,
    /// When they were first computed, milliseconds since the Unix epoch.
    pub shown_ms: i64,
    /// Time the learner spent choosing them, in milliseconds.
    pub select_ms: f64,
}

/// The `k` candidates `learner` asks to show together next ([`PoolLearner::ask_set`]).
///
/// # Errors
/// [`AppError::Internal`] if the learner fails to choose.
pub fn render_pool_set(learner: &PoolLearner, k: usize) -> AppResult<PoolNextSet> {
    let step = learner.n_demonstrations();
    let clock = Instant::now();
    let indices = learner.ask_set(k).map_err(AppError::internal)?;
    let select_ms = clock.elapsed().as_secs_f64() * 1e3;
    Ok(PoolNextSet {
        step,
        k,
        candidates: indices
            .into_iter()
            .map(|c| Candidate::of(learner.pool(), c))
            .collect::<AppResult<Vec<_>>>()?,
        shown_ms: now_ms(),
        select_ms,
    })
}

/// Candidates a robot appends to its pool session (`POST /api/sessions/{id}/candidates`): rows of
/// `D` features, with ids and media when the pool has them (and only then).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Candidates {
    /// The new candidates' features, one row of `D` numbers each.
    pub features: Vec<Vec<f64>>,
    /// Their ids (when the pool's candidates have ids), different from every id of the pool.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ids: Option<Vec<String>>,
    /// Their media (when the pool's candidates have media).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub media: Option<Vec<Media>>,
}

impl Candidates {
    /// Checks the batch's shape against a pool of `D = dim` features: at least one row, every row
    /// of `D` finite numbers of magnitude at most [`ibps::mdp::MAX_FEATURE`], as many ids and
    /// media as rows. Ids and media against the pool's own (present or not, unique) are checked
    /// by [`ibps::Pool::append`].
    ///
    /// # Errors
    /// [`AppError::Invalid`] naming the place in the batch (`features[2]`, `ids`).
    pub fn check(&self, dim: usize) -> AppResult<()> {
        if self.features.is_empty() {
            return Err(AppError::Invalid(
                "`features` is empty: append at least one candidate".into(),
            ));
        }
        for (k, row) in self.features.iter().enumerate() {
            if row.len() != dim {
                return Err(AppError::Invalid(format!(
                    "features[{k}]: {} features, but the pool's candidates have D = {dim}",
                    row.len()
                )));
            }
            if let Some(j) = row
                .iter()
                .position(|x| !x.is_finite() || x.abs() > ibps::mdp::MAX_FEATURE)
            {
                return Err(AppError::Invalid(format!(
                    "features[{k}][{j}] = {:e} is not a finite number of magnitude at most {:e}",
                    row[j],
                    ibps::mdp::MAX_FEATURE
                )));
            }
        }
        let n = self.features.len();
        for (what, got) in [
            ("ids", self.ids.as_ref().map(Vec::len)),
            ("media", self.media.as_ref().map(Vec::len)),
        ] {
            if let Some(got) = got
                && got != n
            {
                return Err(AppError::Invalid(format!(
                    "`{what}` has {got} entries for {n} new candidates"
                )));
            }
        }
        Ok(())
    }

    /// Bytes of text and positions the batch's ids and media hold.
    pub fn text_bytes(&self) -> usize {
        text_bytes(self.ids.as_deref(), self.media.as_deref())
    }
}

/// What a pool learner believes now.
#[derive(Debug, Clone, Serialize)]
pub struct PoolBelief {
    /// Better/worse judgments.
    pub n_judgments: usize,
    /// "Can't tell" answers (recorded, no preference).
    pub n_cant_tell: usize,
    /// Particles.
    pub particles: usize,
    /// Effective sample size.
    pub ess: f64,
    /// `|w_bar|`, the posterior mean's length: 0 for a uniform belief, 1 when every particle agrees.
    pub certainty: f64,
    /// Mean per-coordinate posterior standard deviation.
    pub spread: f64,
    /// The posterior mean utility `w_bar`: one weight per feature.
    pub posterior_mean: Vec<f64>,
    /// The features' names, when the pool names them.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub feature_names: Option<Vec<String>>,
    /// The learner's answer: the candidate of highest expected utility `<w_bar, u_c>`.
    pub best: Candidate,
    /// Its expected utility `<w_bar, u_best>`.
    pub expected_utility: f64,
    /// What the last posterior update did.
    pub last_update: Option<ibps::posterior::UpdateReport>,
    /// Time of the last posterior update, ms.
    pub update_ms: Option<f64>,
    /// The learnt competence, when it is learnt.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub competence: Option<ibps::posterior::Competence>,
    /// The competence in words.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub competence_words: Option<String>,
}

/// `GET /api/sessions/{id}/best`: a pool session's answer.
#[derive(Debug, Clone, Serialize)]
pub struct BestCandidate {
    /// The step the session waits for.
    pub step: usize,
    /// The candidate of highest expected utility `<w_bar, u_c>` (the lowest index among ties).
    pub candidate: Candidate,
    /// Its expected utility.
    pub expected_utility: f64,
    /// The posterior mean utility `w_bar`: one weight per feature.
    pub posterior_mean: Vec<f64>,
    /// The features' names, when the pool names them.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub feature_names: Option<Vec<String>>,
}

/// The learner's answer, its expected utility and the posterior mean.
///
/// # Errors
/// [`AppError::Internal`] if the pool and the posterior disagree in dimension (a bug).
pub fn best_candidate(learner: &PoolLearner) -> AppResult<(Candidate, f64, Vec<f64>)> {
    let mean = learner.posterior_mean();
    let index = learner.best();
    let candidate = Candidate::of(learner.pool(), index).map_err(AppError::internal)?;
    let eu = ibps::pool::argmax::utility(&mean, &candidate.features);
    Ok((candidate, eu, mean))
}

/// Bytes of text and positions in ids and media.
pub fn text_bytes(ids: Option<&[String]>, media: Option<&[Media]>) -> usize {
    let ids: usize = ids.map_or(0, |ids| ids.iter().map(|s| s.len() + 24).sum());
    let media: usize = media.map_or(0, |m| {
        m.iter()
            .map(|m| match m {
                Media::Url(s) => s.len() + 32,
                Media::Path(p) => p.len() * 16 + 32,
            })
            .sum()
    });
    ids + media
}

/// An upper bound on the memory a pool session takes, in bytes, with the working memory of its
/// requests: a pool of `n` candidates of `dim` features whose ids and media hold `text` bytes, and
/// `demos` demonstrations.
///
/// - its posterior: `particles x (D + 1)` numbers, twice over during a rejuvenation (pool
///   sessions do not speculate);
/// - a selection (query iteration over the pool): the scorer's copy of the particles
///   (`particles x (D + 2)`), and for each candidate the iteration visits, at most
///   `restarts x k_max` of them, the particles' utilities of it (`particles` numbers) and the
///   utilities `w` it puts through the argmax;
/// - the pool three times over (its rows, their blocked copy for the argmax, the document the
///   session keeps for the store and the export), ids and media twice;
/// - the archive's feature vectors, in the learner and in the session's rows.
pub fn pool_bytes(settings: &Settings, n: usize, dim: usize, text: usize, demos: usize) -> usize {
    let f = std::mem::size_of::<f64>();
    let particles = settings
        .posterior
        .particles
        .saturating_mul(dim + 1)
        .saturating_mul(f)
        .saturating_mul(2);
    let scorer = settings
        .posterior
        .particles
        .saturating_mul(dim + 2)
        .saturating_mul(f);
    let visited = settings
        .select
        .restarts
        .saturating_mul(settings.select.k_max)
        .max(1);
    let per_visit = settings
        .posterior
        .particles
        .saturating_add(2 * dim)
        .saturating_mul(f)
        .saturating_add(256);
    let search = scorer.saturating_add(visited.saturating_mul(per_visit));
    let rows = n
        .div_ceil(ibps::pool::argmax::BLOCK)
        .saturating_mul(ibps::pool::argmax::BLOCK)
        .saturating_mul(dim)
        .saturating_mul(f)
        .saturating_mul(3);
    let archive = demos
        .saturating_add(1)
        .saturating_mul(dim * f)
        .saturating_mul(2);
    particles
        .saturating_add(search)
        .saturating_add(rows)
        .saturating_add(text.saturating_mul(2))
        .saturating_add(archive)
        .saturating_add(64 << 10)
}

/// [`pool_bytes`] of a pool as it is.
pub fn bytes_of(settings: &Settings, pool: &Pool, demos: usize) -> usize {
    pool_bytes(
        settings,
        pool.len(),
        pool.dim(),
        text_bytes(pool.ids(), pool.media()),
        demos,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_batch_is_checked_against_the_pools_dimension() {
        let ok = Candidates {
            features: vec![vec![0.0, 1.0], vec![1.0, 0.0]],
            ids: Some(vec!["a".into(), "b".into()]),
            media: None,
        };
        ok.check(2).unwrap();
        let ragged = Candidates {
            features: vec![vec![0.0, 1.0], vec![1.0]],
            ids: None,
            media: None,
        };
        let e = ragged.check(2).unwrap_err().to_string();
        assert!(e.contains("features[1]") && e.contains("D = 2"), "{e}");
        let huge = Candidates {
            features: vec![vec![0.0, 1e300]],
            ids: None,
            media: None,
        };
        assert!(
            huge.check(2)
                .unwrap_err()
                .to_string()
                .contains("features[0][1]")
        );
        let empty = Candidates {
            features: vec![],
            ids: None,
            media: None,
        };
        assert!(empty.check(2).is_err());
        let few_ids = Candidates {
            ids: Some(vec!["a".into()]),
            ..ok
        };
        assert!(few_ids.check(2).unwrap_err().to_string().contains("`ids`"));
    }

    #[test]
    fn the_estimate_grows_with_the_pool_and_the_particles() {
        let mut s = Settings::default();
        s.posterior.particles = 1000;
        let small = pool_bytes(&s, 100, 4, 0, 0);
        assert!(pool_bytes(&s, 10_000, 4, 0, 0) > small);
        let mut more = s;
        more.posterior.particles = 10_000;
        assert!(pool_bytes(&more, 100, 4, 0, 0) > small);
        // The pool itself: at least its three copies of N x D numbers.
        assert!(pool_bytes(&s, 1_000_000, 10, 0, 0) >= 3 * 8 * 10_000_000);
    }
}
