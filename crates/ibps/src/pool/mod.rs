//! Behaviours from anywhere: a finite pool of candidate behaviours, each described by its
//! feature vector `u` in `R^D` (docs/algorithm.md §10).
//!
//! A tabular world computes a behaviour's `u` from a policy; a pool is given the `u` of each
//! candidate as it is: trajectories a simulator rolled out, a robot's logged runs, clips a
//! designer recorded. The learner's mathematics is unchanged (the posterior, the noise models,
//! the criteria, "can't tell"); only the behaviour search of query iteration becomes an argmax
//! over the pool ([`Pool::argmax`], [`select`]), and the learner's answer the candidate of
//! highest expected utility ([`PoolLearner`]).
//!
//! - [`Pool`]: the candidates (row `c` is candidate `c`'s `u`), with optional ids, media and
//!   feature names; candidates can be appended, never removed, so an index names one candidate
//!   for the life of a session.
//! - [`mod@file`]: the `ibps-pool/1` JSON format and `.npy` arrays, validated before allocation.
//! - [`argmax`]: the exact argmax of `<w, u_c>` for many `w` at once, a blocked matrix product.
//! - [`select`]: query iteration over the pool and every strategy.
//! - [`PoolLearner`]: ask / tell / best, replay and history.

pub mod argmax;
pub mod file;
mod learner;
pub mod select;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::mdp::MAX_FEATURE;

pub use argmax::Blocks;
pub use file::{POOL_FORMAT, PoolFile, load_pool};
pub use learner::{
    PoolDemo, PoolLearner, PoolRecorder, PoolSetSelection, PoolStep, run_pool_recorded,
    run_pool_simulated, select_pool_set,
};
pub use select::{PoolCandidate, PoolSelection, select_pool, select_pool_avoiding};

/// The most features a candidate may have (`D`).
pub const MAX_DIM: usize = 10_000;
/// The most numbers (`N x D`) a pool may hold: 400 MB of features.
pub const MAX_NUMBERS: usize = 50_000_000;
/// The most 2-D points one candidate's animation may hold.
pub const MAX_MEDIA_POINTS: usize = 100_000;
/// The longest id, media URL or feature name, in characters.
pub const MAX_TEXT: usize = 4_096;

/// What a person is shown of a candidate: a clip or picture, or positions to animate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Media {
    /// A URL or file name of a video, GIF or image.
    Url(String),
    /// A path of 2-D positions `[x, y]`, drawn as an animation.
    Path(Vec<[f64; 2]>),
}

/// A pool of `N` candidate behaviours in `R^D`.
#[derive(Debug, Clone, PartialEq)]
pub struct Pool {
    dim: usize,
    /// Row-major `N x D`.
    features: Vec<f64>,
    ids: Option<Vec<String>>,
    media: Option<Vec<Media>>,
    feature_names: Option<Vec<String>>,
    blocks: Blocks,
}

/// Checks one candidate's features: length `dim`, every number finite and at most
/// [`MAX_FEATURE`] in magnitude; `place` names it in errors.
pub(crate) fn check_row(place: &str, row: &[f64], dim: usize) -> Result<()> {
    if row.len() != dim {
        return Err(Error::invalid(
            place,
            format!(
                "{} features, expected {dim} (every candidate has D features)",
                row.len()
            ),
        ));
    }
    if let Some(j) = row.iter().position(|x| !x.is_finite()) {
        return Err(Error::invalid(
            format!("{place}[{j}]"),
            format!("{} is not a finite number", row[j]),
        ));
    }
    if let Some(j) = row.iter().position(|x| x.abs() > MAX_FEATURE) {
        return Err(Error::invalid(
            format!("{place}[{j}]"),
            format!(
                "{:e} is too large: features must be at most {MAX_FEATURE:e} in magnitude",
                row[j]
            ),
        ));
    }
    Ok(())
}

/// The list `old` with `new` appended, for a pool's optional per-candidate lists (`what`):
/// both or neither.
fn grown_list<T: Clone>(
    what: &str,
    old: &Option<Vec<T>>,
    new: Option<Vec<T>>,
) -> Result<Option<Vec<T>>> {
    match (old, new) {
        (None, None) => Ok(None),
        (Some(old), Some(new)) => Ok(Some(old.iter().cloned().chain(new).collect())),
        (None, Some(_)) => Err(Error::invalid(
            what,
            format!("the pool's candidates have no {what}"),
        )),
        (Some(_), None) => Err(Error::invalid(
            what,
            format!("the pool's candidates have {what}: give the new ones theirs"),
        )),
    }
}

fn check_size(n: usize, dim: usize) -> Result<()> {
    if dim == 0 {
        return Err(Error::invalid(
            "features",
            "candidates need at least one feature (D = 0)",
        ));
    }
    if dim > MAX_DIM {
        return Err(Error::invalid(
            "features",
            format!("D = {dim} features: more than the {MAX_DIM} a pool may have"),
        ));
    }
    if n.checked_mul(dim).is_none_or(|k| k > MAX_NUMBERS) {
        return Err(Error::invalid(
            "features",
            format!(
                "{n} candidates x D = {dim} is more than the {MAX_NUMBERS} numbers a pool may hold"
            ),
        ));
    }
    Ok(())
}

fn check_text(place: String, s: &str) -> Result<()> {
    if s.chars().count() > MAX_TEXT {
        return Err(Error::invalid(
            place,
            format!("longer than {MAX_TEXT} characters"),
        ));
    }
    Ok(())
}

fn check_media(place: String, m: &Media) -> Result<()> {
    match m {
        Media::Url(s) => check_text(place, s),
        Media::Path(points) => {
            if points.len() > MAX_MEDIA_POINTS {
                return Err(Error::invalid(
                    place,
                    format!("{} positions: more than {MAX_MEDIA_POINTS}", points.len()),
                ));
            }
            match points
                .iter()
                .position(|p| !(p[0].is_finite() && p[1].is_finite()))
            {
                Some(k) => Err(Error::invalid(
                    format!("{place}[{k}]"),
                    "positions must be finite numbers",
                )),
                None => Ok(()),
            }
        }
    }
}

impl Pool {
    /// A pool of the given rows (`rows[c]` is candidate `c`'s `u`).
    ///
    /// # Errors
    /// [`Error::Invalid`] naming the place: no candidate, `D = 0` or above [`MAX_DIM`], too many
    /// numbers ([`MAX_NUMBERS`]), ragged rows, a number that is not finite or above
    /// [`MAX_FEATURE`] in magnitude.
    pub fn new(rows: &[Vec<f64>]) -> Result<Pool> {
        let dim = rows.first().map_or(0, Vec::len);
        if rows.is_empty() {
            return Err(Error::invalid(
                "features",
                "a pool needs at least one candidate (N = 0)",
            ));
        }
        check_size(rows.len(), dim)?;
        let mut features = Vec::with_capacity(rows.len() * dim);
        for (c, row) in rows.iter().enumerate() {
            check_row(&format!("features[{c}]"), row, dim)?;
            features.extend_from_slice(row);
        }
        Pool::from_flat(features, dim)
    }

    /// A pool from `N x D` numbers in row-major order.
    ///
    /// # Errors
    /// As [`Pool::new`]; [`Error::Invalid`] when the length is not a multiple of `dim`.
    pub fn from_flat(features: Vec<f64>, dim: usize) -> Result<Pool> {
        if dim == 0 {
            return Err(Error::invalid(
                "features",
                "candidates need at least one feature (D = 0)",
            ));
        }
        if !features.len().is_multiple_of(dim) {
            return Err(Error::invalid(
                "features",
                format!(
                    "{} numbers are not a whole number of rows of D = {dim}",
                    features.len()
                ),
            ));
        }
        let n = features.len() / dim;
        if n == 0 {
            return Err(Error::invalid(
                "features",
                "a pool needs at least one candidate (N = 0)",
            ));
        }
        check_size(n, dim)?;
        for (c, row) in features.chunks_exact(dim).enumerate() {
            check_row(&format!("features[{c}]"), row, dim)?;
        }
        let blocks = Blocks::new(&features, dim);
        Ok(Pool {
            dim,
            features,
            ids: None,
            media: None,
            feature_names: None,
            blocks,
        })
    }

    /// Names the candidates (one id each, all different).
    ///
    /// # Errors
    /// [`Error::Invalid`] for a wrong count, an id too long or used twice.
    pub fn with_ids(mut self, ids: Vec<String>) -> Result<Pool> {
        if ids.len() != self.len() {
            return Err(Error::invalid(
                "ids",
                format!("{} ids for {} candidates", ids.len(), self.len()),
            ));
        }
        let mut seen = std::collections::HashMap::with_capacity(ids.len());
        for (c, id) in ids.iter().enumerate() {
            check_text(format!("ids[{c}]"), id)?;
            if let Some(first) = seen.insert(id.as_str(), c) {
                return Err(Error::invalid(
                    format!("ids[{c}]"),
                    format!("`{id}` is already the id of candidate {first}"),
                ));
            }
        }
        self.ids = Some(ids);
        Ok(self)
    }

    /// Gives each candidate its media.
    ///
    /// # Errors
    /// [`Error::Invalid`] for a wrong count, a URL too long, a path too long or not finite.
    pub fn with_media(mut self, media: Vec<Media>) -> Result<Pool> {
        if media.len() != self.len() {
            return Err(Error::invalid(
                "media",
                format!("{} media for {} candidates", media.len(), self.len()),
            ));
        }
        for (c, m) in media.iter().enumerate() {
            check_media(format!("media[{c}]"), m)?;
        }
        self.media = Some(media);
        Ok(self)
    }

    /// Names the features (one name per feature).
    ///
    /// # Errors
    /// [`Error::Invalid`] for a wrong count or a name too long.
    pub fn with_feature_names(mut self, names: Vec<String>) -> Result<Pool> {
        if names.len() != self.dim {
            return Err(Error::invalid(
                "feature_names",
                format!("{} names for D = {} features", names.len(), self.dim),
            ));
        }
        for (j, s) in names.iter().enumerate() {
            check_text(format!("feature_names[{j}]"), s)?;
        }
        self.feature_names = Some(names);
        Ok(self)
    }

    /// Appends candidates (a robot that keeps exploring); returns the index of the first new
    /// one. Ids and media, when the pool has them, must come with the new rows, and only then.
    ///
    /// # Errors
    /// As [`Pool::new`] for the rows; [`Error::Invalid`] for ids or media that do not match.
    /// On error the pool is unchanged.
    pub fn append(
        &mut self,
        rows: &[Vec<f64>],
        ids: Option<Vec<String>>,
        media: Option<Vec<Media>>,
    ) -> Result<usize> {
        let first = self.len();
        check_size(first + rows.len(), self.dim)?;
        for (k, row) in rows.iter().enumerate() {
            check_row(&format!("features[{}]", first + k), row, self.dim)?;
        }
        let new_ids = grown_list("ids", &self.ids, ids)?;
        let new_media = grown_list("media", &self.media, media)?;
        let mut grown = self.clone();
        grown.ids = None;
        grown.media = None;
        for row in rows {
            grown.features.extend_from_slice(row);
        }
        if let Some(ids) = new_ids {
            grown = grown.with_ids(ids)?;
        }
        if let Some(media) = new_media {
            grown = grown.with_media(media)?;
        }
        grown.blocks = Blocks::new(&grown.features, self.dim);
        *self = grown;
        Ok(first)
    }

    /// Number of candidates `N`.
    pub fn len(&self) -> usize {
        self.features.len() / self.dim
    }
    /// Always false: a pool has at least one candidate.
    pub fn is_empty(&self) -> bool {
        self.features.is_empty()
    }
    /// Features per candidate `D`.
    pub fn dim(&self) -> usize {
        self.dim
    }
    /// Candidate `c`'s features `u_c`.
    ///
    /// # Panics
    /// When `c >= len()`.
    pub fn row(&self, c: usize) -> &[f64] {
        &self.features[c * self.dim..(c + 1) * self.dim]
    }
    /// Candidate `c`'s features, or `None` out of range.
    pub fn get(&self, c: usize) -> Option<&[f64]> {
        (c < self.len()).then(|| self.row(c))
    }
    /// Every candidate's features, row-major `N x D`.
    pub fn features(&self) -> &[f64] {
        &self.features
    }
    /// The candidates' ids, when given.
    pub fn ids(&self) -> Option<&[String]> {
        self.ids.as_deref()
    }
    /// The candidates' media, when given.
    pub fn media(&self) -> Option<&[Media]> {
        self.media.as_deref()
    }
    /// The features' names, when given.
    pub fn feature_names(&self) -> Option<&[String]> {
        self.feature_names.as_deref()
    }
    /// The index of the candidate with id `id`.
    pub fn position(&self, id: &str) -> Option<usize> {
        self.ids.as_ref()?.iter().position(|x| x == id)
    }

    /// The candidate of highest `<w, u_c>` (the lowest index among ties), exactly as the
    /// candidate-by-candidate loop [`argmax::utility`] computes it.
    ///
    /// # Errors
    /// [`Error::Dimension`] when `w` does not have `D` numbers.
    pub fn argmax(&self, w: &[f64]) -> Result<usize> {
        self.check_dim(w, "w")?;
        Ok(self.blocks.argmax_many(&[w])[0])
    }

    /// [`Pool::argmax`] for many `w` at once, in one pass over the pool.
    ///
    /// # Errors
    /// [`Error::Dimension`] when some `w` does not have `D` numbers.
    pub fn argmax_many(&self, ws: &[&[f64]]) -> Result<Vec<usize>> {
        for w in ws {
            self.check_dim(w, "w")?;
        }
        Ok(self.blocks.argmax_many(ws))
    }

    /// `<w, u_c>` for every candidate, computed as [`argmax::utility`] does.
    ///
    /// # Errors
    /// [`Error::Dimension`] when `w` does not have `D` numbers.
    pub fn utilities(&self, w: &[f64]) -> Result<Vec<f64>> {
        self.check_dim(w, "w")?;
        Ok(self
            .features
            .chunks_exact(self.dim)
            .map(|u| argmax::utility(w, u))
            .collect())
    }

    fn check_dim(&self, w: &[f64], what: &'static str) -> Result<()> {
        if w.len() != self.dim {
            return Err(Error::Dimension {
                what,
                got: w.len(),
                expected: self.dim,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests;
